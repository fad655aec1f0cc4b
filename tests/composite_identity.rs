//! The photo comes out bit-identical wherever no prop and no shadow is drawn: the whole main
//! pipeline through the library (estimate, place, render, composite, encode, write), its PNG output
//! decoded and compared pixel by pixel with the decoded input, against the composited frame's own
//! float coverage (the render blurred to the photo's sharpness, issue 17; not its 8-bit layers,
//! which round faint edges to zero). A JPEG output of a JPEG photo is spliced into the photo's
//! file: there every MCU without prop or shadow decodes to the input's pixels.

mod common;

use common::{root, scratch};
use svm_insert::app::insert::{Inserter, JobOptions};
use svm_insert::app::options::InsertOptions;
use svm_insert::prop::PropScale;

/// Runs the main pipeline on the demo with long hard shadows into `out`; returns the composited
/// frame.
fn insert_demo(out: &std::path::Path) -> svm_insert::render::Frame {
    insert_demo_from(&root().join("assets/demo/vtest.jpg"), out)
}

/// [`insert_demo`] on `photo`, a file that shows the demo upright.
fn insert_demo_from(photo: &std::path::Path, out: &std::path::Path) -> svm_insert::render::Frame {
    let mut opts = InsertOptions::new(photo, &root().join("assets/props/chair.glb"));
    opts.camera.objects = Some(root().join("assets/demo/vtest.objects.json"));
    opts.height = PropScale::Height(1.0);
    // Long, hard shadows from a low sun: more of the photo is touched, and faint matte edges too.
    opts.sun_elevation = Some(25.0);
    opts.shadow_softness = Some(0.0);
    opts.output = Some(out.to_owned());
    let inserter = Inserter::new().unwrap();
    let p = inserter.prepare(&opts, JobOptions::default()).unwrap();
    let (rendered, ms) = inserter.render(&p).unwrap();
    let frame = inserter.composite(&p, &rendered).unwrap().frame;
    inserter.finish(p, &rendered, ms).unwrap();
    frame
}

/// The largest horizontal and vertical sampling factors of a baseline JPEG (its SOF0): the MCU
/// is 8 times them.
fn mcu_size(jpeg: &[u8]) -> (u32, u32) {
    let i = jpeg.windows(2).position(|w| w == [0xFF, 0xC0]).unwrap();
    let n = usize::from(jpeg[i + 9]);
    let (mut h, mut v) = (1, 1);
    for k in 0..n {
        let f = jpeg[i + 11 + 3 * k];
        h = h.max(u32::from(f >> 4));
        v = v.max(u32::from(f & 15));
    }
    (8 * h, 8 * v)
}

/// Checks `output` against `input` block by block (`mw × mh` blocks): a block may decode to
/// other pixels only where the frame draws prop or shadow in it. Returns the blocks with prop or
/// shadow, those that changed, and all blocks.
fn check_blocks(
    frame: &svm_insert::render::Frame,
    input: &image::RgbImage,
    output: &image::RgbImage,
    (mw, mh): (u32, u32),
) -> (usize, usize, usize) {
    assert_eq!(input.dimensions(), output.dimensions());
    let (w, h) = input.dimensions();
    let (mut touched, mut changed) = (0usize, 0usize);
    for by in (0..h).step_by(mh as usize) {
        for bx in (0..w).step_by(mw as usize) {
            let (x1, y1) = ((bx + mw).min(w), (by + mh).min(h));
            let drawn = (by..y1).any(|y| {
                (bx..x1).any(|x| frame.prop_at(x, y)[3] > 0.0 || frame.shadow_at(x, y) > 0.0)
            });
            let differs =
                (by..y1).any(|y| (bx..x1).any(|x| input.get_pixel(x, y) != output.get_pixel(x, y)));
            touched += usize::from(drawn);
            changed += usize::from(differs);
            assert!(
                drawn || !differs,
                "block at ({bx}, {by}) changed without prop or shadow in it"
            );
        }
    }
    assert!(
        touched > 20 && changed > 20,
        "touched {touched}, changed {changed} blocks"
    );
    (touched, changed, (w.div_ceil(mw) * h.div_ceil(mh)) as usize)
}

#[test]
fn jpeg_output_keeps_the_photos_blocks_outside_prop_and_shadow() {
    let dir = scratch("identity-jpeg");
    let out = dir.join("out.jpg");
    let frame = insert_demo(&out);
    let photo = root().join("assets/demo/vtest.jpg");
    let bytes = std::fs::read(&photo).unwrap();
    let (mw, mh) = mcu_size(&bytes);
    assert_eq!((mw, mh), (8, 8), "the demo photo is 4:4:4");
    let input = image::load_from_memory(&bytes).unwrap().to_rgb8();
    let output = image::open(&out).unwrap().to_rgb8();
    let (touched, changed, blocks) = check_blocks(&frame, &input, &output, (mw, mh));
    println!(
        "{touched} of {blocks} blocks hold prop or shadow, {changed} decode to other pixels than the input's"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The photo as `image` shows it upright: decoded, its EXIF orientation applied.
fn upright(bytes: &[u8]) -> image::RgbImage {
    let mut img = image::load_from_memory(bytes).unwrap();
    let o = svm_insert::io::exif::read_exif(bytes)
        .unwrap()
        .map_or(1, |e| e.orientation);
    img.apply_orientation(image::metadata::Orientation::from_exif(o as u8).unwrap());
    img.into_rgb8()
}

#[test]
fn a_photo_stored_on_its_side_is_spliced_as_stored() {
    // The demo stored as a phone stores a portrait shot: turned 90° anticlockwise, with EXIF
    // orientation 6 (turn 90° clockwise to view); 4:4:4, so every block is its own pixels.
    let dir = scratch("identity-rotated");
    let demo = image::open(root().join("assets/demo/vtest.jpg"))
        .unwrap()
        .to_rgb8();
    let stored = image::imageops::rotate270(&demo);
    let mut bytes = Vec::new();
    let mut e = jpeg_encoder::Encoder::new(&mut bytes, 92);
    e.set_sampling_factor(jpeg_encoder::SamplingFactor::F_1_1);
    let six = svm_insert::io::jpeg_splice::Orientation::from_exif(6).unwrap();
    e.add_app_segment(1, six.exif_segment()[4..].to_vec())
        .unwrap();
    let (w, h) = (stored.width() as u16, stored.height() as u16);
    e.encode(stored.as_raw(), w, h, jpeg_encoder::ColorType::Rgb)
        .unwrap();
    let photo = dir.join("portrait.jpg");
    std::fs::write(&photo, &bytes).unwrap();
    let input = upright(&bytes);
    assert_eq!(input.dimensions(), demo.dimensions());

    let out = dir.join("out.jpg");
    let frame = insert_demo_from(&photo, &out);
    let out_bytes = std::fs::read(&out).unwrap();
    let output = upright(&out_bytes);
    assert_eq!(output.dimensions(), input.dimensions());
    // The output keeps the photo's blocks as stored: turned like the input, not re-encoded upright.
    assert_eq!(
        image::load_from_memory(&out_bytes).unwrap().width(),
        u32::from(w)
    );
    check_blocks(&frame, &input, &output, (8, 8));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn pixels_without_prop_or_shadow_are_copied_bit_for_bit() {
    let dir = scratch("identity");
    let photo = root().join("assets/demo/vtest.jpg");
    let out = dir.join("out.png");
    let frame = insert_demo(&out);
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
