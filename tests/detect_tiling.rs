//! Tiled detection (`svm_insert::detect::tiling`) on a wide frame composed from a committed test
//! photo: a small person far from the centre of a 2000×420 frame is found with tiling and not by
//! the whole-photo pass alone, with one box, judged on the frame's own borders.

use std::path::PathBuf;

use svm_insert::detect::tiling::{plan_tiles, Tiling};
use svm_insert::detect::{iou, Detector, DetectorOptions, ObjectClass};

/// The person of `assets/test/photos/person.jpg` (annotations.json).
const PERSON: [f64; 4] = [190.0, 100.0, 275.0, 373.0];
/// The crop of person.jpg pasted into the frame: the person with some of its background.
const CROP: [u32; 4] = [150, 70, 315, 400];
/// Scale of the pasted crop: the person 273 px → 82 px tall.
const SCALE: f64 = 0.3;
/// Frame size and where the crop goes (near the right end, 1500 px from the centre... of 2000).
const FRAME: (u32, u32) = (2000, 420);
const AT: (u32, u32) = (1850, 250);
/// Matching as tests/detect_photos.rs.
const MATCH_IOU: f64 = 0.4;

fn frame() -> (image::RgbImage, [f64; 4]) {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("assets/test/photos");
    let photo = image::open(dir.join("person.jpg")).unwrap().to_rgb8();
    let crop = image::imageops::crop_imm(
        &photo,
        CROP[0],
        CROP[1],
        CROP[2] - CROP[0],
        CROP[3] - CROP[1],
    )
    .to_image();
    let (cw, ch) = (
        (f64::from(crop.width()) * SCALE).round() as u32,
        (f64::from(crop.height()) * SCALE).round() as u32,
    );
    let small = image::imageops::resize(&crop, cw, ch, image::imageops::FilterType::Triangle);
    // a plain grey frame with a gentle gradient (nothing to detect in it)
    let mut img = image::RgbImage::from_fn(FRAME.0, FRAME.1, |x, y| {
        let v = 110 + ((x / 40 + y / 30) % 20) as u8;
        image::Rgb([v, v, v + 5])
    });
    image::imageops::overlay(
        &mut img,
        &small,
        i64::from(AT.0),
        i64::from(AT.1) - i64::from(ch),
    );
    let (ox, oy) = (f64::from(AT.0), f64::from(AT.1 - ch));
    let map =
        |v: f64, c: u32, o: f64| o + (v - f64::from(c)) * f64::from(cw) / f64::from(crop.width());
    let truth = [
        map(PERSON[0], CROP[0], ox),
        map(PERSON[1], CROP[1], oy),
        map(PERSON[2], CROP[0], ox),
        map(PERSON[3], CROP[1], oy),
    ];
    (img, truth)
}

fn people_at(det: &Detector, img: &image::RgbImage, truth: &[f64; 4]) -> Vec<[f64; 4]> {
    det.detect(img)
        .unwrap()
        .into_iter()
        .filter(|d| d.class == ObjectClass::Person && iou(&d.bbox_px, truth) > 0.1)
        .map(|d| {
            assert!(
                !d.reason.contains("truncated"),
                "{:?}: {}",
                d.bbox_px,
                d.reason
            );
            d.bbox_px
        })
        .collect()
}

#[test]
fn a_small_person_far_from_the_centre_is_found_only_with_tiling() {
    let (img, truth) = frame();
    assert!(!plan_tiles(img.width(), img.height(), &Tiling::default()).is_empty());
    let tiled = Detector::new(&DetectorOptions {
        threads: 2,
        ..DetectorOptions::default()
    })
    .unwrap();
    let found = people_at(&tiled, &img, &truth);
    assert_eq!(
        found.len(),
        1,
        "one box for the person {truth:?}: {found:?}"
    );
    assert!(
        iou(&found[0], &truth) >= MATCH_IOU,
        "{found:?} vs {truth:?}"
    );
    let whole = Detector::new(&DetectorOptions {
        threads: 2,
        tiling: Tiling::off(),
        ..DetectorOptions::default()
    })
    .unwrap();
    let found = people_at(&whole, &img, &truth);
    assert!(
        found.iter().all(|b| iou(b, &truth) < MATCH_IOU),
        "the whole-photo pass found it too: {found:?}"
    );
}

#[test]
fn small_photos_are_not_tiled_and_wide_ones_are() {
    let t = Tiling::default();
    assert!(plan_tiles(640, 480, &t).is_empty());
    assert_eq!(plan_tiles(1242, 375, &t).len(), 4);
    assert_eq!(plan_tiles(1920, 1080, &t).len(), 2);
    assert_eq!(plan_tiles(4000, 3000, &t).len(), 4);
}
