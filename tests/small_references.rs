//! Small references (issue 15): cars under 25 px and box-only people are usable; every detected box
//! carries a box-edge noise (its model's own σ, or
//! [`svm_insert::detect::usability::fallback_edge_noise_px`]), which the estimator adds to its
//! relative term; small cars are a fallback where no full-size reference is in view. Zoomed-band
//! boxes that are parts of a nearer car or mostly hidden are dropped.

use svm_insert::camera::{self, Camera};
use svm_insert::detect::tiling::{merge, ViewBox};
use svm_insert::detect::usability::{
    fallback_edge_noise_px, judge, UsabilityOptions, DETECTOR_EDGE_NOISE_NET_PX,
    SMALL_CAR_FALLBACK_REASON,
};
use svm_insert::detect::{ObjectClass, RawBox};
use svm_insert::estimate::{estimate, CameraKnowledge, EstimateOptions, Knowledge, Source};
use svm_insert::objects::{self, EdgeNoise, Object};

fn rb(class: ObjectClass, bbox: [f64; 4], score: f64) -> RawBox {
    RawBox {
        class,
        bbox,
        score,
        keypoints: None,
        edge_sigma_px: None,
    }
}

#[test]
fn small_cars_are_usable_with_the_larger_noise_as_a_fallback() {
    let o = UsabilityOptions::default();
    // an 18 px car alone: usable, with the small-reference noise
    let small = rb(ObjectClass::Car, [600.0, 180.0, 628.0, 198.0], 0.6);
    let d = judge(std::slice::from_ref(&small), 1242, 375, &o);
    assert!(d[0].usable, "{}", d[0].reason);
    // no σ of its own: the whole frame's 416-row view, 375 / 416 photo px per network px
    let at_frame = EdgeNoise::both(DETECTOR_EDGE_NOISE_NET_PX * 375.0 / 416.0);
    assert_eq!(d[0].box_noise_px, Some(at_frame));
    assert_eq!(d[0].to_object().box_noise_px, Some(at_frame));
    // below the small-car minimum: too small
    let tiny = rb(ObjectClass::Car, [600.0, 180.0, 615.0, 190.0], 0.6);
    let d = judge(&[tiny], 1242, 375, &o);
    assert!(!d[0].usable && d[0].reason.contains("too small"));
    // with a full-size car in view the small one is left out
    let big = rb(ObjectClass::Car, [100.0, 180.0, 200.0, 240.0], 0.7);
    let d = judge(&[big, small.clone()], 1242, 375, &o);
    assert!(d[0].usable && d[0].box_noise_px == Some(at_frame));
    assert!(!d[1].usable && d[1].box_noise_px == Some(at_frame));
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
    assert_eq!(
        d[0].box_noise_px,
        Some(EdgeNoise::both(DETECTOR_EDGE_NOISE_NET_PX * 400.0 / 416.0))
    );
}

#[test]
fn a_box_carries_its_models_edge_sigma_else_the_fallback() {
    // a box with its model's own σ keeps it, usable or not
    let own = RawBox {
        edge_sigma_px: Some(EdgeNoise {
            top: 4.2,
            bottom: 5.1,
        }),
        ..rb(ObjectClass::Car, [100.0, 1500.0, 400.0, 2200.0], 0.7)
    };
    let cut = RawBox {
        edge_sigma_px: Some(EdgeNoise::both(6.5)),
        ..rb(ObjectClass::Car, [3990.0, 100.0, 4000.0, 400.0], 0.7)
    };
    // none (a user's model), or not a usable number: the fallback, at the photo's resolution
    let none = rb(ObjectClass::Car, [1000.0, 1500.0, 1300.0, 2200.0], 0.7);
    let bad = RawBox {
        edge_sigma_px: Some(EdgeNoise {
            top: 3.0,
            bottom: f64::NAN,
        }),
        ..rb(ObjectClass::Car, [2000.0, 1500.0, 2300.0, 2200.0], 0.7)
    };
    let d = judge(
        &[own, cut, none, bad],
        4000,
        3000,
        &UsabilityOptions::default(),
    );
    assert!(
        d[0].usable && !d[1].usable,
        "{} / {}",
        d[0].reason,
        d[1].reason
    );
    let fallback = DETECTOR_EDGE_NOISE_NET_PX * 3000.0 / 416.0;
    assert!((fallback_edge_noise_px(3000) - fallback).abs() < 1e-9);
    let fallback = EdgeNoise::both(fallback);
    let noise: Vec<_> = d.iter().map(|d| d.box_noise_px).collect();
    assert_eq!(
        noise,
        [
            Some(EdgeNoise {
                top: 4.2,
                bottom: 5.1
            }),
            Some(EdgeNoise::both(6.5)),
            Some(fallback),
            Some(fallback)
        ]
    );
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
            box_noise_px: Some(EdgeNoise::both(DETECTOR_EDGE_NOISE_NET_PX)),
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
        box_noise_px: Some(EdgeNoise::both(f64::NAN)),
        ..boxes[0].clone()
    };
    assert!(bad.validate(1242.0, 375.0).is_err());
}

#[test]
fn the_edge_noise_keeps_two_inconsistent_boxes_from_dragging_the_horizon() {
    // A dash-cam frame (KITTI-like: 1242 × 375, f 720 px, level, 1.65 m), the calibration's horizon
    // at its true row with σ 1.5°. Two cars side by side 30 m ahead; the second box sits 13 px
    // too high (its wheels hidden by a kerb, as on KITTI dev frame 009). With the relative term
    // alone the estimate raises the horizon until both boxes agree; with the detector's edge
    // noise they are less certain evidence and the horizon stays nearer the calibration's
    // (here 11.5 against 13.5 px off).
    let f = 720.0;
    let cam = Camera::new(1242.0, 375.0, f, 0.0, 0.0, 1.65).unwrap();
    let car = |x: f64, shift: f64| {
        let foot = cam.project(glam::DVec3::new(x, 0.0, -30.0)).unwrap();
        let top = cam.project(glam::DVec3::new(x, 1.59, -30.0)).unwrap();
        let w = 1.1 * (foot.y - top.y);
        Object::new(
            objects::ObjectClass::Car,
            [foot.x - w, top.y - shift, foot.x + w, foot.y - shift],
        )
    };
    let boxes = vec![car(-6.0, 0.0), car(-9.0, 13.0)];
    let known = CameraKnowledge {
        pitch: Knowledge::Prior {
            mean: 0.0,
            sigma: 1.5f64.to_radians(),
            source: Source::VanishingPoints,
        },
        roll: fixed(0.0),
        focal_px: fixed(f),
        ..Default::default()
    };
    let opts = EstimateOptions::default();
    let horizon_error = |boxes: &[Object]| {
        let e = estimate(1242.0, 375.0, boxes, &known, &opts).unwrap();
        (e.camera.camera.horizon_row() - cam.horizon_row()).abs()
    };
    let plain = horizon_error(&boxes);
    let noisy: Vec<Object> = boxes
        .iter()
        .map(|o| Object {
            box_noise_px: Some(EdgeNoise::both(DETECTOR_EDGE_NOISE_NET_PX * 375.0 / 416.0)),
            ..o.clone()
        })
        .collect();
    let with_noise = horizon_error(&noisy);
    assert!(
        with_noise + 1.0 < plain,
        "horizon {with_noise:.1} px off with the edge noise, {plain:.1} px without"
    );
}

#[test]
fn each_edge_noise_counts_by_how_much_its_edge_moves_the_height() {
    // a car as tall as the camera is high has its top on the horizon whatever its distance: its
    // implied height h·g = h·(1 − tan α_t / tan α_b) does not depend on the bottom row there, so
    // noise on the bottom edge must leave the camera height's σ as it is, noise on the top must not
    let f = camera::focal_from_vfov(50f64.to_radians(), 375.0).unwrap();
    let cam = Camera::new(1242.0, 375.0, f, 0.0, 0.0, 1.59).unwrap();
    let foot = cam.project(glam::DVec3::new(2.0, 0.0, -20.0)).unwrap();
    let top = cam.project(glam::DVec3::new(2.0, 1.59, -20.0)).unwrap();
    assert!((top.y - cam.horizon_row()).abs() < 1e-6);
    let car = Object::new(
        objects::ObjectClass::Car,
        [foot.x - 40.0, top.y, foot.x + 40.0, foot.y],
    );
    let known = CameraKnowledge {
        pitch: fixed(0.0),
        roll: fixed(0.0),
        focal_px: fixed(f),
        ..Default::default()
    };
    let sigma = |noise: Option<EdgeNoise>| {
        let o = Object {
            box_noise_px: noise,
            ..car.clone()
        };
        let e = estimate(1242.0, 375.0, &[o], &known, &EstimateOptions::default()).unwrap();
        assert!((e.camera.camera.height_m - 1.59).abs() < 0.05);
        e.camera.height_sigma_m
    };
    let plain = sigma(None);
    let bottom = sigma(Some(EdgeNoise {
        top: 0.0,
        bottom: 8.0,
    }));
    let top_only = sigma(Some(EdgeNoise {
        top: 8.0,
        bottom: 0.0,
    }));
    assert!((bottom - plain).abs() < 1e-3 * plain, "{bottom} vs {plain}");
    assert!(top_only > 1.2 * plain, "{top_only} vs {plain}");
}
