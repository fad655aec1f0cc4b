//! Small references (issue 15): cars under 25 px and box-only people are usable with a larger
//! box-edge noise ([`svm_insert::detect::usability::SMALL_REFERENCE_BOX_NOISE_PX`]) that the
//! estimator adds to its relative term; small cars are a fallback where no full-size reference is
//! in view. Zoomed-band boxes that are parts of a nearer car or mostly hidden are dropped.

use svm_insert::camera::{self, Camera};
use svm_insert::detect::tiling::{merge, ViewBox};
use svm_insert::detect::usability::{
    judge, UsabilityOptions, SMALL_CAR_FALLBACK_REASON, SMALL_REFERENCE_BOX_NOISE_PX,
};
use svm_insert::detect::{ObjectClass, RawBox};
use svm_insert::estimate::{estimate, CameraKnowledge, EstimateOptions, Knowledge, Source};
use svm_insert::objects::{self, Object};

fn rb(class: ObjectClass, bbox: [f64; 4], score: f64) -> RawBox {
    RawBox {
        class,
        bbox,
        score,
        keypoints: None,
    }
}

#[test]
fn small_cars_are_usable_with_the_larger_noise_as_a_fallback() {
    let o = UsabilityOptions::default();
    // an 18 px car alone: usable, with the small-reference noise
    let small = rb(ObjectClass::Car, [600.0, 180.0, 628.0, 198.0], 0.6);
    let d = judge(std::slice::from_ref(&small), 1242, 375, &o);
    assert!(d[0].usable, "{}", d[0].reason);
    assert_eq!(d[0].box_noise_px, Some(SMALL_REFERENCE_BOX_NOISE_PX));
    assert_eq!(
        d[0].to_object().box_noise_px,
        Some(SMALL_REFERENCE_BOX_NOISE_PX)
    );
    // below the small-car minimum: too small
    let tiny = rb(ObjectClass::Car, [600.0, 180.0, 615.0, 190.0], 0.6);
    let d = judge(&[tiny], 1242, 375, &o);
    assert!(!d[0].usable && d[0].reason.contains("too small"));
    // with a full-size car in view the small one is left out
    let big = rb(ObjectClass::Car, [100.0, 180.0, 200.0, 240.0], 0.7);
    let d = judge(&[big, small.clone()], 1242, 375, &o);
    assert!(d[0].usable && d[0].box_noise_px.is_none());
    assert!(!d[1].usable && d[1].box_noise_px.is_none());
    assert_eq!(d[1].reason, SMALL_CAR_FALLBACK_REASON);
    // off: not usable
    let off = UsabilityOptions {
        small_cars: false,
        ..UsabilityOptions::default()
    };
    let d = judge(&[small], 1242, 375, &off);
    assert!(!d[0].usable && d[0].reason.contains("too small"));
}

#[test]
fn box_only_people_carry_the_larger_noise() {
    let p = rb(ObjectClass::Person, [100.0, 100.0, 120.0, 160.0], 0.6);
    let on = UsabilityOptions {
        box_only_people: true,
        ..UsabilityOptions::default()
    };
    let d = judge(&[p], 640, 400, &on);
    assert!(d[0].usable && d[0].box_only, "{}", d[0].reason);
    assert_eq!(d[0].box_noise_px, Some(SMALL_REFERENCE_BOX_NOISE_PX));
}

#[test]
fn zoomed_parts_and_hidden_zoomed_boxes_are_dropped() {
    let (w, h) = (1242, 375);
    let zoom = [527, 94, 715, 282];
    // a near car from a regular tile, a wheel of it seen as a small car in the zoomed band
    let near = ViewBox::in_tile(
        rb(ObjectClass::Car, [540.0, 150.0, 700.0, 260.0], 0.6),
        &[578, 0, 953, 375],
        w,
        h,
    );
    let wheel = ViewBox::in_zoom_tile(
        rb(ObjectClass::Car, [560.0, 220.0, 590.0, 250.0], 0.8),
        &zoom,
        w,
        h,
    );
    let kept =
        svm_insert::detect::tiling::drop_zoomed_parts(vec![wheel], std::slice::from_ref(&near));
    assert!(kept.is_empty());
    // a distant car only the zoomed band found, mostly behind a nearer car: dropped; one in the
    // open: kept
    let hidden = ViewBox::in_zoom_tile(
        rb(ObjectClass::Car, [600.0, 170.0, 630.0, 190.0], 0.6),
        &zoom,
        w,
        h,
    );
    let open = ViewBox::in_zoom_tile(
        rb(ObjectClass::Car, [650.0, 170.0, 680.0, 190.0], 0.6),
        &zoom,
        w,
        h,
    );
    let nearer = ViewBox::in_tile(
        rb(ObjectClass::Car, [560.0, 175.0, 625.0, 215.0], 0.7),
        &[289, 0, 664, 375],
        w,
        h,
    );
    let m = merge(vec![hidden, open, nearer], 0.6);
    assert_eq!(m.len(), 2, "{m:?}");
    assert!(m.iter().any(|b| b.bbox[0] == 650.0));
    assert!(m.iter().all(|b| b.bbox[0] != 600.0));
}

fn fixed(v: f64) -> Knowledge {
    Knowledge::Fixed {
        value: v,
        source: Source::User,
    }
}

#[test]
fn small_references_enter_the_estimate_with_the_larger_noise() {
    let f = camera::focal_from_vfov(50f64.to_radians(), 375.0).unwrap();
    let cam = Camera::new(1242.0, 375.0, f, 0.0, 0.0, 1.65).unwrap();
    // two distant cars, 1.59 m tall, 60 and 70 m away: about 10 px tall boxes
    let boxes: Vec<Object> = [(60.0, -3.0), (70.0, 4.0)]
        .iter()
        .map(|&(z, x)| {
            let foot = cam.project(glam::DVec3::new(x, 0.0, -z)).unwrap();
            let top = cam.project(glam::DVec3::new(x, 1.59, -z)).unwrap();
            let w = 0.9 * (foot.y - top.y);
            Object::new(
                objects::ObjectClass::Car,
                [foot.x - w, top.y, foot.x + w, foot.y],
            )
        })
        .collect();
    let known = CameraKnowledge {
        pitch: fixed(0.0),
        roll: fixed(0.0),
        focal_px: fixed(f),
        ..Default::default()
    };
    let opts = EstimateOptions::default();
    let plain = estimate(1242.0, 375.0, &boxes, &known, &opts).unwrap();
    let noisy: Vec<Object> = boxes
        .iter()
        .map(|o| Object {
            box_noise_px: Some(SMALL_REFERENCE_BOX_NOISE_PX),
            ..o.clone()
        })
        .collect();
    let with_noise = estimate(1242.0, 375.0, &noisy, &known, &opts).unwrap();
    for e in [&plain, &with_noise] {
        assert_eq!(e.camera.height_source, Source::Objects);
        assert!(
            (e.camera.camera.height_m - 1.65).abs() < 0.1,
            "{}",
            e.camera.camera.height_m
        );
    }
    assert!(
        with_noise.camera.height_sigma_m > plain.camera.height_sigma_m,
        "{} vs {}",
        with_noise.camera.height_sigma_m,
        plain.camera.height_sigma_m
    );
    // a bad box noise is refused
    let bad = Object {
        box_noise_px: Some(f64::NAN),
        ..boxes[0].clone()
    };
    assert!(bad.validate(1242.0, 375.0).is_err());
}
