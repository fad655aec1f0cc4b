//! End to end (issue 17): a JPEG output is re-encoded at the input's quality.

mod common;
use common::{assert_ok, bin, root, scratch};
use svm_insert::io::jpeg_quality::estimate_quality;

#[test]
fn a_jpeg_output_keeps_the_inputs_quality() {
    let dir = scratch("insert-jpeg-quality");
    let photo = root().join("assets/demo/vtest.jpg");
    // The demo is quality 92 (assets/README.md).
    assert_eq!(estimate_quality(&std::fs::read(&photo).unwrap()), Some(92));
    // A copy at quality 60: the output follows the input, not a fixed default.
    let img = image::open(&photo).unwrap().to_rgb8();
    let low = dir.join("low.jpg");
    let mut bytes = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut bytes, 60)
        .encode_image(&img)
        .unwrap();
    std::fs::write(&low, &bytes).unwrap();
    for (input, q) in [(photo, 92u8), (low, 60)] {
        let out = dir.join(format!("out-{q}.jpg"));
        let st = bin()
            .arg(&input)
            .arg("--objects")
            .arg(root().join("assets/demo/vtest.objects.json"))
            .arg("--prop")
            .arg(root().join("assets/props/chair.glb"))
            .args(["--height", "1.0", "-o"])
            .arg(&out)
            .output()
            .unwrap();
        assert_ok(&st);
        assert_eq!(estimate_quality(&std::fs::read(&out).unwrap()), Some(q));
    }
}
