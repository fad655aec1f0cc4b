//! The photo comes out bit-identical wherever no prop and no shadow is drawn: the whole main
//! pipeline through the library (estimate, place, render, composite, encode, write), its PNG output
//! decoded and compared pixel by pixel with the decoded input, against the composited frame's own
//! float coverage (the render blurred to the photo's sharpness, issue 17; not its 8-bit layers,
//! which round faint edges to zero).

mod common;

use common::{root, scratch};
use svm_insert::app::insert::{Inserter, JobOptions};
use svm_insert::app::options::InsertOptions;
use svm_insert::prop::PropScale;

#[test]
fn pixels_without_prop_or_shadow_are_copied_bit_for_bit() {
    let dir = scratch("identity");
    let photo = root().join("assets/demo/vtest.jpg");
    let mut opts = InsertOptions::new(&photo, &root().join("assets/props/chair.glb"));
    opts.camera.objects = Some(root().join("assets/demo/vtest.objects.json"));
    opts.height = PropScale::Height(1.0);
    // Long, hard shadows from a low sun: more of the photo is touched, and faint matte edges too.
    opts.sun_elevation = Some(25.0);
    opts.shadow_softness = Some(0.0);
    let out = dir.join("out.png");
    opts.output = Some(out.clone());
    let inserter = Inserter::new().unwrap();
    let p = inserter.prepare(&opts, JobOptions::default()).unwrap();
    let (rendered, ms) = inserter.render(&p).unwrap();
    let frame = inserter.composite(&p, &rendered).unwrap().frame;
    inserter.finish(p, &rendered, ms).unwrap();

    let input = image::open(&photo).unwrap().to_rgb8();
    let output = image::open(&out).unwrap().to_rgb8();
    assert_eq!(input.dimensions(), output.dimensions());
    let (mut covered, mut changed) = (0usize, 0usize);
    for (x, y, px) in input.enumerate_pixels() {
        let drawn = frame.prop_at(x, y)[3] > 0.0 || frame.shadow_at(x, y) > 0.0;
        covered += usize::from(drawn);
        if px != output.get_pixel(x, y) {
            changed += 1;
            assert!(
                drawn,
                "pixel ({x}, {y}) changed without prop or shadow there"
            );
        }
    }
    // The check is not vacuous: props and shadows were drawn and changed pixels.
    assert!(
        covered > 1000 && changed > 1000,
        "covered {covered}, changed {changed}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
