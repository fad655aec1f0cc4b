//! The committed person-segmentation model, run through tch, reproduces TensorFlow.js's output of
//! the original TFJS graph (assets/test/reference/selfie-256-*, made by
//! tools/convert_segmentation.sh), and its masks cover the hand-annotated people of the committed
//! photos.

use std::path::PathBuf;

use svm_insert_torch::detect::segment::{Segmenter, INPUT_SIZE};
use tch::{Kind, Tensor};

fn asset(p: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("assets")
        .join(p)
}

/// Tolerance: TensorFlow.js and libtorch order float sums differently; the conversion check
/// measured max |diff| ≤ 7e-5 (assets/models/conversion-check.jsonl). A misconverted op (padding
/// on the wrong side, a constant in the wrong layout) changes these probabilities by ≥ 0.1.
const TOL: f32 = 1e-3;

#[test]
fn segmentation_matches_tensorflow_js_reference() {
    tch::set_num_threads(1);
    let img = image::open(asset("test/reference/selfie-256-input.png"))
        .unwrap()
        .to_rgb8();
    let n = INPUT_SIZE;
    assert_eq!((img.width(), img.height()), (n as u32, n as u32));
    let x = Tensor::from_slice(img.as_raw())
        .view([1, n, n, 3])
        .permute([0, 3, 1, 2])
        .to_kind(Kind::Float)
        / 255.0;
    let out = Segmenter::new(1).unwrap().forward(&x).unwrap();
    let b = std::fs::read(asset("test/reference/selfie-256-output.bin")).unwrap();
    let reference: Vec<f32> = b
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    assert_eq!(out.len(), reference.len());
    let worst = out
        .iter()
        .zip(&reference)
        .map(|(a, b)| (a - b).abs())
        .fold(0f32, f32::max);
    eprintln!("segmentation vs TensorFlow.js: max |diff| {worst:.2e}");
    assert!(worst < TOL, "max |diff| {worst}");
    // Not a trivial output: the photo's person is there.
    assert!(reference.iter().filter(|&&v| v > 0.5).count() > 1000);
}

#[test]
fn masks_cover_the_annotated_people() {
    tch::set_num_threads(1);
    let ann: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(asset("test/photos/annotations.json")).unwrap(),
    )
    .unwrap();
    let seg = Segmenter::new(1).unwrap();
    for photo in ["person.jpg", "vtest-0060.jpg", "vtest-0400.jpg"] {
        let img = image::open(asset(&format!("test/photos/{photo}")))
            .unwrap()
            .to_rgb8();
        let boxes: Vec<[f64; 4]> = ann[photo]["people"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|p| p["usable"].as_bool() == Some(true))
            .map(|p| {
                let b: Vec<f64> = p["bbox"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|v| v.as_f64().unwrap())
                    .collect();
                [b[0], b[1], b[2], b[3]]
            })
            .collect();
        assert!(!boxes.is_empty(), "{photo}");
        let masks = seg.segment(&img, &boxes).unwrap();
        for m in &masks {
            let b = m.bbox;
            // Inside the box a person covers a good part of it (a standing person fills ~40–60 %
            // of their box); the margin strip above the head is mostly background.
            let (mut inside, mut n_in) = (0.0f32, 0u32);
            for y in b[1] as u32..b[3] as u32 {
                for x in b[0] as u32..b[2] as u32 {
                    inside += m.at(x, y);
                    n_in += 1;
                }
            }
            let cover = inside / n_in as f32;
            assert!((0.25..0.9).contains(&cover), "{photo} {b:?}: cover {cover}");
            // The centre of the torso (between the box's 30 % and 50 % rows) is the person.
            let (cx, cy) = (0.5 * (b[0] + b[2]), b[1] + 0.4 * (b[3] - b[1]));
            assert!(m.at(cx as u32, cy as u32) > 0.5, "{photo} {b:?}: torso");
            // The box's top corners are background.
            assert!(
                m.at(b[0] as u32 + 1, b[1] as u32 + 1) < 0.5,
                "{photo} {b:?}: corner"
            );
        }
    }
}
