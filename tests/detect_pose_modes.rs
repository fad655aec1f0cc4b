//! MoveNet coordinate mapping: the whole-image pass, a single letterboxed crop and the grid
//! crop mosaic put the keypoints of the same person at the same image positions.

use std::path::PathBuf;

use svm_insert_torch::detect::{nanodet, Detector, DetectorOptions, ObjectClass, PoseMode};

fn photo(name: &str) -> image::RgbImage {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("assets/test/photos")
        .join(name);
    image::open(p).unwrap().to_rgb8()
}

fn person(det: &Detector, img: &image::RgbImage) -> Vec<[f64; 3]> {
    let d = det.detect(img).unwrap();
    let p = d
        .iter()
        .find(|d| d.class == ObjectClass::Person)
        .expect("a person");
    p.keypoints.clone().expect("keypoints")
}

/// Keypoints of a 270 px tall person found by two different passes agree to within this many pixels
/// (median over the confident keypoints; MoveNet's own jitter between input scales is a few px, a
/// mapping error — a wrong scale or offset — moves them by tens).
const AGREE_PX: f64 = 8.0;

/// The shipped MoveNet model through the public API (for single-crop reference runs).
fn movenet() -> svm_insert_torch::detect::movenet::MoveNet {
    let mut m = tch::CModule::load(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("assets/models/movenet-multipose-256.pt"),
    )
    .unwrap();
    m.to(tch::Device::Cpu, tch::Kind::Float, false);
    svm_insert_torch::detect::movenet::MoveNet::new(m)
}

#[test]
fn whole_image_and_crop_passes_agree() {
    let img = photo("person.jpg");
    let mk = |pose| {
        Detector::new(&DetectorOptions {
            pose,
            ..DetectorOptions::default()
        })
        .unwrap()
    };
    let whole = person(&mk(PoseMode::WholeImage), &img);
    let crops = person(&mk(PoseMode::Crops), &img);
    let mut d: Vec<f64> = whole
        .iter()
        .zip(&crops)
        .filter(|(a, b)| a[2] > 0.5 && b[2] > 0.5)
        .map(|(a, b)| (a[0] - b[0]).hypot(a[1] - b[1]))
        .collect();
    assert!(d.len() >= 8, "too few confident keypoints: {}", d.len());
    d.sort_by(f64::total_cmp);
    let med = d[d.len() / 2];
    println!(
        "median keypoint distance whole vs mosaic crop: {med:.1} px over {} keypoints",
        d.len()
    );
    assert!(med < AGREE_PX, "median {med}");
}

#[test]
fn single_crop_matches_mosaic() {
    let img = photo("person.jpg");
    let det = Detector::new(&DetectorOptions {
        pose: PoseMode::Crops,
        ..DetectorOptions::default()
    })
    .unwrap();
    let boxes = det.detect_boxes(&img).unwrap();
    let b = boxes
        .iter()
        .find(|b| b.class == ObjectClass::Person)
        .unwrap();
    let mosaic = person(&det, &img);
    // a single crop through the public MoveNet API
    let mv = movenet();
    let _g = tch::no_grad_guard();
    let full = nanodet::image_tensor(&img).unwrap();
    let poses = mv
        .run_tensor(
            &full,
            img.width(),
            img.height(),
            Some(svm_insert_torch::detect::movenet::crop_around(&b.bbox)),
        )
        .unwrap();
    let single = &poses
        .iter()
        .max_by(|a, b| a.score.total_cmp(&b.score))
        .unwrap()
        .keypoints;
    let mut d: Vec<f64> = single
        .iter()
        .zip(&mosaic)
        .filter(|(a, b)| a[2] > 0.5 && b[2] > 0.5)
        .map(|(a, b)| (a[0] - b[0]).hypot(a[1] - b[1]))
        .collect();
    assert!(d.len() >= 8);
    d.sort_by(f64::total_cmp);
    let med = d[d.len() / 2];
    println!("median keypoint distance single crop vs mosaic: {med:.1} px");
    assert!(med < AGREE_PX, "median {med}");
    // keypoints lie on the person
    for k in mosaic.iter().filter(|k| k[2] > 0.5) {
        assert!(
            k[0] >= b.bbox[0] - 10.0
                && k[0] <= b.bbox[2] + 10.0
                && k[1] >= b.bbox[1] - 10.0
                && k[1] <= b.bbox[3] + 10.0
        );
    }
}

/// Every cell of a 2 × 3 mosaic maps back to the image: the same person cropped six times and tiled
/// into one pass gives, in each cell that finds them, the keypoints of the single-crop pass.
#[test]
fn grid_mosaic_cells_map_back_to_the_image() {
    let img = photo("person.jpg");
    let det = Detector::new(&DetectorOptions::default()).unwrap();
    let boxes = det.detect_boxes(&img).unwrap();
    let b = boxes
        .iter()
        .find(|b| b.class == ObjectClass::Person)
        .unwrap();
    let crop = svm_insert_torch::detect::movenet::crop_around(&b.bbox);
    let (w, h) = (crop[2] - crop[0], crop[3] - crop[1]);
    assert_eq!(
        svm_insert_torch::detect::movenet::mosaic_grid(&[(w, h); 6]),
        Some((2, 3)),
        "a person crop tiles 2 × 3"
    );
    let mv = movenet();
    let _g = tch::no_grad_guard();
    let full = nanodet::image_tensor(&img).unwrap();
    let single = mv
        .run_tensor(&full, img.width(), img.height(), Some(crop))
        .unwrap();
    let single = &single
        .iter()
        .max_by(|a, b| a.score.total_cmp(&b.score))
        .unwrap()
        .keypoints;
    let cells = mv
        .run_mosaic(&full, img.width(), img.height(), &[crop; 6], 6)
        .unwrap();
    assert_eq!(cells.len(), 6);
    let mut agreeing = 0;
    for (c, poses) in cells.iter().enumerate() {
        let Some(p) = poses.iter().max_by(|a, b| a.score.total_cmp(&b.score)) else {
            continue;
        };
        let mut d: Vec<f64> = single
            .iter()
            .zip(&p.keypoints)
            .filter(|(a, b)| a[2] > 0.5 && b[2] > 0.5)
            .map(|(a, b)| (a[0] - b[0]).hypot(a[1] - b[1]))
            .collect();
        if d.len() < 6 {
            continue;
        }
        d.sort_by(f64::total_cmp);
        let med = d[d.len() / 2];
        println!("cell {c}: median keypoint distance to the single crop {med:.1} px");
        // half the input resolution of the single crop: twice its jitter
        assert!(med < 2.0 * AGREE_PX, "cell {c}: median {med}");
        agreeing += 1;
    }
    assert!(agreeing >= 4, "only {agreeing} of 6 cells found the person");
}
