//! People the box detector leaves in doubt are confirmed only by a whole upright MoveNet skeleton
//! (`DetectorOptions::pose_check`, `movenet::confirm_people`), checked on the committed test photos
//! (assets/test/photos, hand annotations in annotations.json): with the box thresholds raised so
//! that every box is in doubt, the confirmed people are real standing people and nothing else.

mod common;

use common::{annotated_test_photos, annotation_bbox};

use svm_insert::detect::{iou, nanodet::PoseCheck, tiling::Tiling, Detector, DetectorOptions};

/// Box thresholds no NanoDet-m box reaches on these photos: every box is in doubt.
const NOTHING_SURE: f64 = 0.99;

fn detector(pose_check: Option<PoseCheck>) -> Detector {
    Detector::new(&DetectorOptions {
        threads: 2,
        score_threshold: NOTHING_SURE,
        tiling: Tiling {
            score_threshold: NOTHING_SURE,
            ..Tiling::default()
        },
        pose_check,
        ..DetectorOptions::default()
    })
    .unwrap()
}

#[test]
fn only_whole_upright_skeletons_confirm_doubtful_people() {
    let with = detector(DetectorOptions::default().pose_check);
    let without = detector(None);
    let (mut confirmed, mut failures) = (0, Vec::new());
    for (name, a, img) in annotated_test_photos() {
        assert!(
            without.detect(&img).unwrap().is_empty(),
            "{name}: a box passed the raised thresholds"
        );
        let people: Vec<&serde_json::Value> = a["people"].as_array().unwrap().iter().collect();
        for d in with.detect(&img).unwrap() {
            let on_adult = people.iter().any(|p| {
                p["standing_adult"].as_bool().unwrap_or(false)
                    && iou(&annotation_bbox(p), &d.bbox_px) >= 0.5
            });
            if on_adult && d.keypoints.is_some() {
                confirmed += 1;
            } else {
                failures.push(format!(
                    "{name}: {:?} box {:?} (score {:.2}) confirmed on no standing adult",
                    d.class, d.bbox_px, d.score
                ));
            }
        }
    }
    println!("doubtful people confirmed on standing adults: {confirmed}");
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    assert!(confirmed >= 3, "only {confirmed} standing adults confirmed");
}

/// On the demo photo NanoDet-m puts a second, 0.32 box on a person it already boxed at 0.79
/// (IoU 0.51, under the NMS's 0.6); that person's skeleton would confirm it, and it would stand
/// in the way of a prop. A doubtful box a kept person box covers in part is not a candidate.
#[test]
fn no_doubtful_second_box_on_a_boxed_person() {
    let photo = common::root().join("assets/demo/vtest.jpg");
    let img = image::open(photo).unwrap().to_rgb8();
    let det = Detector::new(&DetectorOptions {
        threads: 2,
        ..DetectorOptions::default()
    })
    .unwrap();
    let dets = det.detect(&img).unwrap();
    let people: Vec<_> = dets
        .iter()
        .filter(|d| d.class == svm_insert::detect::ObjectClass::Person)
        .collect();
    assert!(people.len() >= 4, "{} people", people.len());
    for d in people
        .iter()
        .filter(|d| d.score < svm_insert::detect::DEFAULT_SCORE_THRESHOLD)
    {
        for o in people
            .iter()
            .filter(|o| o.score >= d.score && o.bbox_px != d.bbox_px)
        {
            let covered = svm_insert::detect::intersection(&o.bbox_px, &d.bbox_px)
                / svm_insert::detect::area(&d.bbox_px);
            assert!(
                covered <= svm_insert::detect::nanodet::DOUBTFUL_MAX_COVERED,
                "doubtful box {:?} (score {:.2}) {:.0} % under {:?}",
                d.bbox_px,
                d.score,
                100.0 * covered,
                o.bbox_px
            );
        }
    }
}
