//! Tiled detection (`svm_insert::detect::tiling`) on a wide frame composed from a committed test
//! photo: a small person far from the centre of a 2000×420 frame is found with tiling and not by
//! the whole-photo pass alone, with one box, judged on the frame's own borders.
//! A distant car about 19 px tall near the middle of a 1242×375 frame is found only with the
//! zoomed horizon band (`Tiling::with_zoomed_band`), and is a small reference with the larger box
//! noise.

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

/// The car of `assets/test/photos/vtest-0060.jpg` (annotations.json, 43 px tall) and the crop of
/// it pasted, scaled, into a dash-cam-sized frame.
const CAR: [f64; 4] = [733.0, 52.0, 768.0, 95.0];
const CAR_CROP: [u32; 4] = [723, 42, 778, 105];
/// The pasted car is about 19 px tall: a distant car in a 1242×375 frame.
const CAR_SCALE: f64 = 0.44;
/// Where the crop's top-left corner goes: near the middle of the frame, where the zoomed horizon
/// band is.
const CAR_AT: (u32, u32) = (560, 170);

fn small_car_frame() -> (image::RgbImage, [f64; 4]) {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("assets/test/photos");
    let photo = image::open(dir.join("vtest-0060.jpg")).unwrap().to_rgb8();
    let [cx0, cy0, cx1, cy1] = CAR_CROP;
    let crop = image::imageops::crop_imm(&photo, cx0, cy0, cx1 - cx0, cy1 - cy0).to_image();
    let (cw, ch) = (
        (f64::from(crop.width()) * CAR_SCALE).round() as u32,
        (f64::from(crop.height()) * CAR_SCALE).round() as u32,
    );
    let small = image::imageops::resize(&crop, cw, ch, image::imageops::FilterType::Triangle);
    let mut img = image::RgbImage::from_fn(1242, 375, |x, y| {
        let v = 110 + ((x / 40 + y / 30) % 20) as u8;
        image::Rgb([v, v, v + 5])
    });
    image::imageops::overlay(&mut img, &small, i64::from(CAR_AT.0), i64::from(CAR_AT.1));
    let s = f64::from(cw) / f64::from(crop.width());
    let truth = [
        f64::from(CAR_AT.0) + (CAR[0] - f64::from(cx0)) * s,
        f64::from(CAR_AT.1) + (CAR[1] - f64::from(cy0)) * s,
        f64::from(CAR_AT.0) + (CAR[2] - f64::from(cx0)) * s,
        f64::from(CAR_AT.1) + (CAR[3] - f64::from(cy0)) * s,
    ];
    (img, truth)
}

#[test]
fn a_distant_car_is_found_in_the_zoomed_band_and_is_a_small_reference() {
    let (img, truth) = small_car_frame();
    assert!(truth[3] - truth[1] < 20.0, "{truth:?}");
    let det = Detector::new(&DetectorOptions {
        threads: 2,
        tiling: Tiling::with_zoomed_band(),
        ..DetectorOptions::default()
    })
    .unwrap();
    let cars: Vec<_> = det
        .detect(&img)
        .unwrap()
        .into_iter()
        .filter(|d| d.class == ObjectClass::Car && iou(&d.bbox_px, &truth) >= MATCH_IOU)
        .collect();
    assert_eq!(cars.len(), 1, "one box for the car {truth:?}: {cars:?}");
    assert!(cars[0].usable, "{}", cars[0].reason);
    // its edge noise is the box model's own σ of its edges (a few pixels on a car this small)
    let noise = cars[0].box_noise_px.unwrap();
    let raw: Vec<_> = det
        .detect_raw(&img)
        .unwrap()
        .into_iter()
        .filter(|b| b.bbox == cars[0].bbox_px)
        .collect();
    assert_eq!(raw.len(), 1, "{raw:?}");
    assert_eq!(raw[0].edge_sigma_px, Some(noise));
    for s in [noise.top, noise.bottom] {
        assert!((0.5..10.0).contains(&s), "{noise:?}");
    }
    let unzoomed = Detector::new(&DetectorOptions {
        threads: 2,
        ..DetectorOptions::default()
    })
    .unwrap();
    let found: Vec<_> = unzoomed
        .detect(&img)
        .unwrap()
        .into_iter()
        .filter(|d| d.class == ObjectClass::Car && iou(&d.bbox_px, &truth) >= MATCH_IOU)
        .map(|d| (d.bbox_px, d.score))
        .collect();
    assert!(found.is_empty(), "found without the zoomed band: {found:?}");
}

#[test]
fn wide_frames_get_the_zoomed_horizon_band() {
    use svm_insert::detect::tiling::{plan_zoom_tiles, BAND_ZOOM_TILES};
    let t = Tiling::with_zoomed_band();
    assert!(plan_zoom_tiles(1242, 375, &Tiling::default()).is_empty());
    let z = plan_zoom_tiles(1242, 375, &t);
    assert_eq!(z.len(), BAND_ZOOM_TILES, "{z:?}");
    let row = plan_tiles(1242, 375, &t)[0];
    for r in &z {
        let side = r[3] - r[1];
        // square, twice as fine as the row of tiles, around the middle row
        assert_eq!(r[2] - r[0], side);
        assert!(
            (side as f64 - (row[3] - row[1]) as f64 / 2.0).abs() <= 1.0,
            "{r:?}"
        );
        assert!(
            r[1] > 0 && r[3] < 375 && (r[1] + r[3] - 375).abs() <= 1,
            "{r:?}"
        );
    }
    // side by side with the least overlap, centred on the middle column
    for p in z.windows(2) {
        assert!(
            p[0][2] - p[1][0] >= (0.2 * (p[0][2] - p[0][0]) as f64) as i64,
            "{z:?}"
        );
    }
    assert!((z[0][0] + z[z.len() - 1][2] - 1242).abs() <= 1, "{z:?}");
    // a 20 px car at the horizon, 160 px off the centre column, is inside one tile
    let car = [621.0 - 160.0 - 14.0, 180.0, 621.0 - 160.0 + 14.0, 200.0];
    assert!(z.iter().any(|r| r[0] as f64 <= car[0]
        && car[2] <= r[2] as f64
        && r[1] as f64 <= car[1]
        && car[3] <= r[3] as f64));
    // a panorama gets them; photos that are no forward road view, small photos and no tiling don't
    assert_eq!(plan_zoom_tiles(4000, 500, &t).len(), BAND_ZOOM_TILES);
    for (w, h) in [(1920u32, 1080u32), (4000, 3000), (640, 480), (800, 300)] {
        assert!(plan_zoom_tiles(w, h, &t).is_empty(), "{w}×{h}");
    }
    assert!(plan_zoom_tiles(1242, 375, &Tiling::off()).is_empty());
}
