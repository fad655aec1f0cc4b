//! The committed TorchScript models, run through tch, reproduce onnxruntime's raw outputs of the
//! converted ONNX graphs on a committed photo (assets/test/reference, made by tools/make_reference.py).

use std::path::PathBuf;

use svm_insert_torch::detect::{movenet, nanodet};
use tch::{Kind, Tensor};

fn asset(p: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("assets")
        .join(p)
}

fn read_f32(p: &str) -> Vec<f32> {
    let b = std::fs::read(asset(p)).unwrap();
    b.chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect()
}

fn load(p: &str) -> tch::CModule {
    let mut m = tch::CModule::load(asset(p)).unwrap();
    m.to(tch::Device::Cpu, Kind::Float, false);
    m.set_eval();
    m
}

fn png_nhwc(p: &str) -> (Tensor, i64, i64) {
    let img = image::open(asset(p)).unwrap().to_rgb8();
    let (w, h) = (i64::from(img.width()), i64::from(img.height()));
    (Tensor::from_slice(img.as_raw()).view([1, h, w, 3]), w, h)
}

/// Tolerance: onnxruntime and libtorch order float sums differently; the conversion check measured
/// max |diff| ≤ 7e-6 on these outputs (assets/models/conversion-check.jsonl). A wrong conversion
/// (e.g. a misconverted Resize) changes outputs by ≥ 1e-2.
const TOL: f32 = 1e-3;

#[test]
fn nanodet_matches_onnxruntime_reference() {
    tch::set_num_threads(1);
    let _g = tch::no_grad_guard();
    let (x, w, h) = png_nhwc("test/reference/nanodet-416-input.png");
    assert_eq!((w, h), (416, 416));
    let input = nanodet::normalize(&x.permute([0, 3, 1, 2]).to_kind(Kind::Float)).unwrap();
    let det = nanodet::NanoDet::new(load("models/nanodet-416.pt"));
    let (scores, boxes) = det.forward_raw(&input).unwrap();
    let reference = read_f32("test/reference/nanodet-416-output.bin");
    let n = nanodet::num_anchors();
    assert_eq!(reference.len(), n * 46);
    let mut max_diff = 0f32;
    for i in 0..n {
        let r = &reference[i * 46..(i + 1) * 46];
        let got = [scores[i * 80], scores[i * 80 + 2]];
        for k in 0..2 {
            max_diff = max_diff.max((got[k] - r[k]).abs());
        }
        for k in 0..44 {
            max_diff = max_diff.max((boxes[i * 44 + k] - r[2 + k]).abs());
        }
    }
    println!("nanodet max |tch - onnxruntime| = {max_diff:e}");
    assert!(max_diff < TOL, "max diff {max_diff}");
    // the reference is not trivial: some anchor is confident about a person
    assert!((0..n).any(|i| reference[i * 46] > 0.5));
}

#[test]
fn movenet_matches_onnxruntime_reference() {
    tch::set_num_threads(1);
    let _g = tch::no_grad_guard();
    let (x, w, h) = png_nhwc("test/reference/movenet-256-input.png");
    assert_eq!((w, h), (256, 256));
    let m = movenet::MoveNet::new(load("models/movenet-multipose-256.pt"));
    let out = m.forward_raw(&x.to_kind(Kind::Int)).unwrap();
    let reference = read_f32("test/reference/movenet-256-output.bin");
    assert_eq!(reference.len(), out.len());
    let max_diff = out
        .iter()
        .zip(&reference)
        .map(|(a, b)| (a - b).abs())
        .fold(0f32, f32::max);
    println!("movenet max |tch - onnxruntime| = {max_diff:e}");
    assert!(max_diff < TOL, "max diff {max_diff}");
    assert!(reference.chunks_exact(56).any(|p| p[55] > 0.3));
}
