//! The main command segments the people who may stand in front of the props, and measures the
//! photo's edges and noise around them, beside the render (`Inserter::render_and_segment`); its
//! composite is the one the composite's own segmentation and measurement give, byte for byte.

mod common;

use common::{root, scratch};
use svm_insert::app::insert::{Inserter, JobOptions};
use svm_insert::app::options::InsertOptions;
use svm_insert::prop::PropScale;

/// The demo photo with its objects file and a 1 m chair.
fn demo() -> InsertOptions {
    let photo = root().join("assets/demo/vtest.jpg");
    let mut opts = InsertOptions::new(&photo, &root().join("assets/props/chair.glb"));
    opts.camera.objects = Some(root().join("assets/demo/vtest.objects.json"));
    opts.height = PropScale::Height(1.0);
    opts
}

#[test]
fn masks_made_beside_the_render_give_the_same_composite() {
    let dir = scratch("segment-ahead");
    let mut opts = demo();
    // Behind the demo's nearest person (feet above theirs, overlapping their body), and one in
    // the open.
    opts.at = vec![(695.0, 331.0), (300.0, 400.0)];
    let inserter = Inserter::new().unwrap();

    let ahead = dir.join("ahead.png");
    opts.output = Some(ahead.clone());
    let p = inserter.prepare(&opts, JobOptions::default()).unwrap();
    let ((frame, ms), made) = inserter.render_and_segment(&p).unwrap();
    assert!(made.has_masks(), "a person stands in front of a chair");
    let occluded = inserter.composite(&p, &frame).unwrap().occlusion.is_some();
    assert!(occluded, "the composite occludes the chair");
    inserter.finish_with(p, &frame, ms, made).unwrap();

    let after = dir.join("after.png");
    opts.output = Some(after.clone());
    let p = inserter.prepare(&opts, JobOptions::default()).unwrap();
    let (frame, ms) = inserter.render(&p).unwrap();
    inserter.finish(p, &frame, ms).unwrap();

    assert!(std::fs::read(&ahead).unwrap() == std::fs::read(&after).unwrap());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn nobody_in_front_of_the_props_loads_no_network() {
    let dir = scratch("segment-ahead-none");
    let mut opts = demo();
    opts.output = Some(dir.join("out.png"));
    let inserter = Inserter::new().unwrap();
    let p = inserter.prepare(&opts, JobOptions::default()).unwrap();
    let (_, made) = inserter.render_and_segment(&p).unwrap();
    assert!(!made.has_masks(), "chairs beside people: no candidate");
    let _ = std::fs::remove_dir_all(&dir);
}
