//! The bf16 copies of the detector's networks (`assets/models/*-bf16.pt`, `tools/bf16_models.sh`)
//! find what the f32 networks find: on the committed test photos and the demo, the same people and
//! cars (every box scoring 0.45 or more under one precision is found by the other at IoU ≥ 0.9,
//! its edges within 1 px), the same usability verdicts, and skeletons whose visible keypoints lie
//! within 1.5 px of each other (median) and 5 px (worst). Both precisions are forced, so the test
//! runs the same on a CPU without native bf16 (there, slower), and some score or edge must move
//! (bit-identical outputs would mean the bf16 models never ran). Measured: edges within 0.2 px,
//! keypoint medians up to 0.6 px and worst 2.7 px (docs/speed.md, "The whole command against its floor").

mod common;

use common::test_photos_dir;

use svm_insert::detect::{iou, Detection, Detector, DetectorOptions, Precision};

/// Boxes scoring less than this may fall on either side of the detector's 0.4 threshold in one
/// precision and not the other; they are not compared.
const COMPARED_SCORE: f64 = 0.45;
const MATCH_IOU: f64 = 0.9;
const MAX_EDGE_PX: f64 = 1.0;
const MAX_MEDIAN_KEYPOINT_PX: f64 = 1.5;
const MAX_KEYPOINT_PX: f64 = 5.0;
/// A keypoint is compared when both skeletons see it (the usability checks' visibility score).
const VISIBLE: f64 = 0.3;

fn detector(precision: Precision) -> Detector {
    Detector::new(&DetectorOptions {
        threads: 2,
        precision,
        ..DetectorOptions::default()
    })
    .unwrap()
}

/// The detection of `others` of `d`'s class that overlaps it most, with the IoU.
fn partner<'a>(d: &Detection, others: &'a [Detection]) -> Option<(&'a Detection, f64)> {
    others
        .iter()
        .filter(|o| o.class == d.class)
        .map(|o| (o, iou(&d.bbox_px, &o.bbox_px)))
        .max_by(|a, b| a.1.total_cmp(&b.1))
}

/// Differences between two detections of one object; empty when they agree.
fn disagreements(a: &Detection, b: &Detection) -> Vec<String> {
    let mut out = Vec::new();
    let edge = a
        .bbox_px
        .iter()
        .zip(&b.bbox_px)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max);
    if edge > MAX_EDGE_PX {
        out.push(format!("edges {edge:.2} px apart"));
    }
    if a.usable != b.usable {
        out.push(format!("usable {} against {}", a.usable, b.usable));
    }
    if let (Some(ka), Some(kb)) = (&a.keypoints, &b.keypoints) {
        let mut d: Vec<f64> = ka
            .iter()
            .zip(kb)
            .filter(|(p, q)| p[2] >= VISIBLE && q[2] >= VISIBLE)
            .map(|(p, q)| (p[0] - q[0]).hypot(p[1] - q[1]))
            .collect();
        d.sort_by(f64::total_cmp);
        if let (Some(median), Some(worst)) = (d.get(d.len() / 2), d.last()) {
            if *median > MAX_MEDIAN_KEYPOINT_PX || *worst > MAX_KEYPOINT_PX {
                out.push(format!(
                    "keypoints {median:.2} px apart (median), {worst:.2} px (worst)"
                ));
            }
        }
    } else if a.keypoints.is_some() != b.keypoints.is_some() {
        out.push("a skeleton in one precision only".into());
    }
    out
}

#[test]
fn bf16_networks_find_what_f32_networks_find() {
    let (f32_det, bf16_det) = (detector(Precision::F32), detector(Precision::Bf16));
    let photos = test_photos_dir();
    let demo = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/demo/vtest.jpg");
    let mut failures = Vec::new();
    let mut compared = 0;
    // bf16 rounds every weight: some score or edge must move, or the bf16 models did not run.
    let mut moved = false;
    for path in ["kite.jpg", "person.jpg", "vtest-0060.jpg", "vtest-0400.jpg"]
        .iter()
        .map(|n| photos.join(n))
        .chain([demo])
    {
        let img = image::open(&path).unwrap().to_rgb8();
        let a = f32_det.detect(&img).unwrap();
        let b = bf16_det.detect(&img).unwrap();
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        moved |= a.len() != b.len()
            || a.iter()
                .zip(&b)
                .any(|(x, y)| x.score != y.score || x.bbox_px != y.bbox_px);
        for (this, that, which) in [(&a, &b, "f32"), (&b, &a, "bf16")] {
            for d in this.iter().filter(|d| d.score >= COMPARED_SCORE) {
                compared += 1;
                match partner(d, that) {
                    Some((o, v)) if v >= MATCH_IOU => {
                        for why in disagreements(d, o) {
                            failures.push(format!(
                                "{name}: {which} {:?} {:?}: {why}",
                                d.class, d.bbox_px
                            ));
                        }
                    }
                    _ => failures.push(format!(
                        "{name}: {which} {:?} {:?} (score {:.2}) has no partner",
                        d.class, d.bbox_px, d.score
                    )),
                }
            }
        }
    }
    assert!(compared >= 40, "only {compared} detections compared");
    assert!(
        moved,
        "bf16 gave the f32 networks' outputs bit for bit: it did not run"
    );
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
