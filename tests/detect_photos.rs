//! Built-in detection against hand annotations of the committed test photos
//! (assets/test/photos/annotations.json, README.md there for sources and licences):
//! every clearly visible standing adult is found, those fully visible are judged usable, required
//! cars are found, and no person or car box lies on something that is not a person or a vehicle.

mod common;

use common::{annotated_test_photos, annotation_bbox, test_photos_dir};

use svm_insert::detect::{iou, Detection, Detector, DetectorOptions, ObjectClass};

/// A detection matches an annotated object at IoU ≥ 0.4: hand boxes of 20–60 px wide people are
/// accurate to a few pixels, and NanoDet's boxes of small people often take in a bag or a neighbour.
const MATCH_IOU: f64 = 0.4;
/// A box "lies on" an annotated object when it contains the object's centre and overlaps it at
/// IoU ≥ 0.15 (a box spanning two people in a group still lies on people).
const ON_IOU: f64 = 0.15;

fn lies_on(d: &[f64; 4], objects: &[[f64; 4]]) -> bool {
    objects.iter().any(|o| {
        let (cx, cy) = ((o[0] + o[2]) / 2.0, (o[1] + o[3]) / 2.0);
        cx >= d[0] && cx <= d[2] && cy >= d[1] && cy <= d[3] && iou(d, o) >= ON_IOU
    })
}

fn best<'a>(
    dets: &'a [Detection],
    class: ObjectClass,
    b: &[f64; 4],
) -> Option<(&'a Detection, f64)> {
    dets.iter()
        .filter(|d| d.class == class)
        .map(|d| (d, iou(&d.bbox_px, b)))
        .max_by(|a, b| a.1.total_cmp(&b.1))
}

#[test]
fn detections_agree_with_hand_annotations() {
    let det = Detector::new(&DetectorOptions {
        threads: 2,
        ..DetectorOptions::default()
    })
    .unwrap();
    let mut failures = Vec::new();
    let (mut adults, mut found) = (0, 0);
    for (name, a, img) in annotated_test_photos() {
        let dets = det.detect(&img).unwrap();
        let people: Vec<[f64; 4]> = a["people"]
            .as_array()
            .unwrap()
            .iter()
            .map(annotation_bbox)
            .collect();
        let vehicles: Vec<[f64; 4]> = a["vehicles"]
            .as_array()
            .unwrap()
            .iter()
            .map(annotation_bbox)
            .collect();
        for p in a["people"].as_array().unwrap() {
            if !p["standing_adult"].as_bool().unwrap_or(false) {
                continue;
            }
            adults += 1;
            let b = annotation_bbox(p);
            match best(&dets, ObjectClass::Person, &b) {
                Some((d, v)) if v >= MATCH_IOU => {
                    found += 1;
                    if p["usable"].as_bool().unwrap_or(false) && !d.usable {
                        failures.push(format!(
                            "{name}: adult {b:?} found but judged unusable: {}",
                            d.reason
                        ));
                    }
                }
                other => failures.push(format!(
                    "{name}: adult {b:?} not found (best IoU {:?})",
                    other.map(|o| o.1)
                )),
            }
        }
        for v in a["vehicles"].as_array().unwrap() {
            if v["required"].as_bool().unwrap_or(false) {
                let b = annotation_bbox(v);
                if !matches!(best(&dets, ObjectClass::Car, &b), Some((_, x)) if x >= MATCH_IOU) {
                    failures.push(format!("{name}: car {b:?} not found"));
                }
            }
        }
        for d in &dets {
            let on = match d.class {
                ObjectClass::Person => lies_on(&d.bbox_px, &people),
                ObjectClass::Car => lies_on(&d.bbox_px, &vehicles),
            };
            if !on {
                failures.push(format!(
                    "{name}: {:?} box {:?} (score {:.2}) on no annotated object",
                    d.class, d.bbox_px, d.score
                ));
            }
        }
    }
    println!("standing adults found: {found}/{adults}");
    assert!(adults >= 12, "annotations lost");
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn json_has_the_detect_schema_fields() {
    let det = Detector::new(&DetectorOptions::default()).unwrap();
    let img = image::open(test_photos_dir().join("person.jpg"))
        .unwrap()
        .to_rgb8();
    let dets = det.detect(&img).unwrap();
    let v = serde_json::to_value(&dets).unwrap();
    let o = &v[0];
    assert_eq!(o["class"], "person");
    assert_eq!(o["bbox_px"].as_array().unwrap().len(), 4);
    let k = o["keypoints"].as_array().unwrap();
    assert_eq!(k.len(), 17);
    assert!(k.iter().all(|p| p.as_array().unwrap().len() == 3));
    assert_eq!(o["usable"], true);
    assert_eq!(o["reason"], "ok");
    let r = o["upright_ratio"].as_f64().unwrap();
    assert!(r > 0.9, "standing person upright ratio {r}");
    let amodal = o["amodal_bbox_px"].as_array().unwrap();
    // head top above the detection box's top edge minus a few px, soles near its bottom
    assert!((amodal[3].as_f64().unwrap() - o["bbox_px"][3].as_f64().unwrap()).abs() < 20.0);
}

#[test]
fn empty_image_is_an_error() {
    let det = Detector::new(&DetectorOptions::default()).unwrap();
    assert!(det.detect(&image::RgbImage::new(0, 0)).is_err());
}
