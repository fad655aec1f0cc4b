//! `--detector MODEL.pt`: a user TorchScript detector following torchvision's output convention,
//! here a tiny scripted module with torchvision's exact interface (assets/test/models, made by
//! tools/make_tiny_detector.py) that returns fixed boxes, labels, scores and keypoints.

use svm_insert_torch::detect::torchvision::{parse_output, TorchvisionDetector};
use svm_insert_torch::detect::{Detector, DetectorOptions, ObjectClass, PoseMode};
use tch::{CModule, IValue, Kind, Tensor};

fn tiny_path() -> std::path::PathBuf {
    std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("assets/test/models/tiny-torchvision-detector.pt")
}

#[test]
fn scripted_module_through_detector_options() {
    let det = Detector::new(&DetectorOptions {
        custom_model: Some(tiny_path()),
        pose: PoseMode::Off,
        ..Default::default()
    })
    .unwrap();
    let img = image::RgbImage::new(160, 120);
    let dets = det.detect(&img).unwrap();
    assert_eq!(dets.len(), 2, "{dets:?}");
    let p = dets
        .iter()
        .find(|d| d.class == ObjectClass::Person)
        .unwrap();
    assert_eq!(p.bbox_px, [10.0, 20.0, 40.0, 110.0]);
    assert!((p.score - 0.9).abs() < 1e-6);
    let k = p.keypoints.as_ref().unwrap();
    assert_eq!(k.len(), 17);
    // keypoint scores are the logistic of keypoints_scores (logits ±5)
    assert!(
        k[16][2] > 0.99 && k[15][2] < 0.01,
        "{:?} {:?}",
        k[15],
        k[16]
    );
    assert_eq!([k[16][0], k[16][1]], [25.0, 105.0]);
    assert!(p.usable, "{}", p.reason);
    assert!(p.upright_ratio.unwrap() > 0.99);
    // the car box is placed relative to the image size: the image reached the module
    let c = dets.iter().find(|d| d.class == ObjectClass::Car).unwrap();
    assert_eq!(c.bbox_px, [100.0, 60.0, 150.0, 100.0]);
    assert!(c.keypoints.is_none());
    let other = det.detect(&image::RgbImage::new(200, 150)).unwrap();
    let c = other.iter().find(|d| d.class == ObjectClass::Car).unwrap();
    assert_eq!(c.bbox_px, [140.0, 90.0, 190.0, 130.0]);
}

#[test]
fn score_threshold_applies() {
    let m = CModule::load(tiny_path()).unwrap();
    let det = TorchvisionDetector::from_module(m);
    assert_eq!(
        det.detect(&image::RgbImage::new(160, 120), 0.5)
            .unwrap()
            .len(),
        2
    );
    assert_eq!(
        det.detect(&image::RgbImage::new(160, 120), 0.85)
            .unwrap()
            .len(),
        1
    );
}

#[test]
fn traced_tuple_output_form() {
    // (boxes, labels, scores) as a module traced in Python returns
    let out = IValue::Tuple(vec![
        IValue::Tensor(
            Tensor::from_slice(&[1.0f32, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0]).view([2, 4]),
        ),
        IValue::Tensor(Tensor::from_slice(&[1i64, 3])),
        IValue::Tensor(Tensor::from_slice(&[0.3f32, 0.6]).to_kind(Kind::Float)),
    ]);
    let b = parse_output(out, 0.5).unwrap();
    assert_eq!(b.len(), 1);
    assert_eq!(b[0].class, ObjectClass::Car);
    assert_eq!(b[0].bbox, [5.0, 6.0, 7.0, 8.0]);
}

#[test]
fn scripted_torchvision_output_form() {
    // (losses, [ {boxes, labels, scores, keypoints_scores} ]) as a scripted torchvision model returns
    let d = IValue::GenericDict(vec![
        (
            IValue::String("boxes".into()),
            IValue::Tensor(Tensor::from_slice(&[1.0f32, 2.0, 3.0, 4.0]).view([1, 4])),
        ),
        (
            IValue::String("labels".into()),
            IValue::Tensor(Tensor::from_slice(&[3i64])),
        ),
        (
            IValue::String("scores".into()),
            IValue::Tensor(Tensor::from_slice(&[0.7f32])),
        ),
    ]);
    let out = IValue::Tuple(vec![
        IValue::GenericDict(vec![]),
        IValue::GenericList(vec![d]),
    ]);
    let b = parse_output(out, 0.5).unwrap();
    assert_eq!(b.len(), 1);
    assert_eq!(b[0].class, ObjectClass::Car);
    assert_eq!(b[0].bbox, [1.0, 2.0, 3.0, 4.0]);
}

#[test]
fn missing_model_file_gives_install_hint() {
    let err = Detector::new(&DetectorOptions {
        custom_model: Some("/nonexistent/model.pt".into()),
        ..Default::default()
    })
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("custom detector") && err.contains("install-libtorch"),
        "{err}"
    );
}
