//! Tests of the automatic calibration: synthetic line drawings of known scenes seen by a known
//! camera (projected with `camera::Camera::project`), no-line images, user values, EXIF focal and
//! orientation on the committed JPEGs of `assets/test/calibrate/` (regenerate them with
//! `cargo test --test calibrate -- --ignored generate_assets`).

use std::path::PathBuf;

use glam::{DVec2, DVec3};
use image::{DynamicImage, GrayImage, Luma, Rgb, RgbImage};
use svm_insert::calibrate::{
    calibrate, decode_oriented, load_oriented, read_exif, Calibration, FocalFrom, Source,
    UserCamera,
};
use svm_insert::camera::Camera;

mod common;

fn assets() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("assets/test/calibrate")
}

/// Draw 3-D segments seen by `cam` as dark anti-aliased lines (2 px wide) on a light background.
fn render(cam: &Camera, segs: &[(DVec3, DVec3)]) -> DynamicImage {
    let (w, h) = (cam.width as u32, cam.height as u32);
    let mut img = GrayImage::from_pixel(w, h, Luma([220]));
    let near = 0.05;
    for &(a, b) in segs {
        // Clip to the half-space in front of the camera (camera z < −near).
        let (ca, cb) = (cam.world_to_camera(a), cam.world_to_camera(b));
        let (mut a, mut b) = (a, b);
        if ca.z > -near && cb.z > -near {
            continue;
        }
        if ca.z > -near {
            a = a + (b - a) * ((ca.z + near) / (ca.z - cb.z));
        } else if cb.z > -near {
            b = b + (a - b) * ((cb.z + near) / (cb.z - ca.z));
        }
        let (Ok(p), Ok(q)) = (cam.project(a), cam.project(b)) else {
            continue;
        };
        let d = q - p;
        let len2 = d.length_squared().max(1e-9);
        let (x0, x1) = (p.x.min(q.x).floor() - 2.0, p.x.max(q.x).ceil() + 2.0);
        let (y0, y1) = (p.y.min(q.y).floor() - 2.0, p.y.max(q.y).ceil() + 2.0);
        let (x0, x1) = (x0.max(0.0) as u32, x1.min(w as f64 - 1.0).max(0.0) as u32);
        let (y0, y1) = (y0.max(0.0) as u32, y1.min(h as f64 - 1.0).max(0.0) as u32);
        for y in y0..=y1 {
            for x in x0..=x1 {
                let c = DVec2::new(x as f64 + 0.5, y as f64 + 0.5);
                let t = ((c - p).dot(d) / len2).clamp(0.0, 1.0);
                let dist = (c - (p + d * t)).length();
                let cover = (1.5 - dist).clamp(0.0, 1.0);
                if cover > 0.0 {
                    let px = img.get_pixel_mut(x, y);
                    let v = px.0[0] as f64 * (1.0 - cover) + 30.0 * cover;
                    px.0[0] = px.0[0].min(v as u8);
                }
            }
        }
    }
    let img = DynamicImage::ImageLuma8(img);
    // Debug aid: CALIBRATE_SAVE_RENDER=dir writes the drawings there.
    if let Some(dir) = std::env::var_os("CALIBRATE_SAVE_RENDER") {
        let name = format!(
            "render_{}x{}_{:.0}.png",
            w,
            h,
            cam.pitch.to_degrees() * 10.0
        );
        let _ = img.save(PathBuf::from(dir).join(name));
    }
    img
}

/// Axis-aligned box edges (x, z footprint, height) with a grid of window lines on its faces.
fn building(x0: f64, x1: f64, z0: f64, z1: f64, top: f64, manhattan: bool) -> Vec<(DVec3, DVec3)> {
    let mut s = Vec::new();
    let corners = [(x0, z0), (x1, z0), (x1, z1), (x0, z1)];
    for &(x, z) in &corners {
        s.push((DVec3::new(x, 0.0, z), DVec3::new(x, top, z)));
    }
    // Faces facing the camera at the origin: the front (z1) face always, side faces if Manhattan.
    let mut faces = vec![((x0, z1), (x1, z1))];
    if manhattan {
        faces.push(((x0, z0), (x0, z1)));
        faces.push(((x1, z0), (x1, z1)));
    }
    for &((ax, az), (bx, bz)) in &faces {
        for k in 0..=6 {
            let y = top * k as f64 / 6.0;
            s.push((DVec3::new(ax, y, az), DVec3::new(bx, y, bz)));
        }
        for k in 1..6 {
            let t = k as f64 / 6.0;
            let (x, z) = (ax + (bx - ax) * t, az + (bz - az) * t);
            s.push((DVec3::new(x, 0.0, z), DVec3::new(x, top, z)));
        }
    }
    s
}

/// A street of buildings on both sides (Manhattan) or a row of facades facing the camera only.
fn scene(manhattan: bool) -> Vec<(DVec3, DVec3)> {
    let mut s = Vec::new();
    if manhattan {
        for k in 0..4 {
            let z = -8.0 - 12.0 * k as f64;
            s.extend(building(
                -14.0,
                -5.0,
                z - 10.0,
                z,
                8.0 + 3.0 * k as f64,
                true,
            ));
            s.extend(building(5.0, 13.0, z - 9.0, z, 12.0 - 2.0 * k as f64, true));
        }
    } else {
        // Facades along one horizontal direction, 40° from the image plane: a single finite
        // horizontal VP plus the zenith.
        let (c, sn) = (40f64.to_radians().cos(), 40f64.to_radians().sin());
        let along = DVec3::new(c, 0.0, -sn);
        for k in 0..6 {
            let base = DVec3::new(-12.0, 0.0, -14.0) + along * (7.0 * k as f64);
            let (a, b) = (base, base + along * 5.5);
            let top = 5.0 + 2.0 * (k % 3) as f64;
            for j in 0..=5 {
                let y = DVec3::Y * (top * j as f64 / 5.0);
                s.push((a + y, b + y));
            }
            for j in 0..=5 {
                let p = a + (b - a) * (j as f64 / 5.0);
                s.push((p, p + DVec3::Y * top));
            }
        }
    }
    s
}

/// The larger of the two image-edge distances (pixels) between `truth`'s horizon and the
/// calibration's.
fn horizon_error_px(truth: &Camera, cal: &Calibration) -> f64 {
    let est = cal.camera(truth.height_m).expect("camera");
    let (a, b) = (truth.horizon_line(), est.horizon_line());
    (a.y_at_left - b.y_at_left)
        .abs()
        .max((a.y_at_right - b.y_at_right).abs())
}

fn check(cam: &Camera, manhattan: bool, tol_horizon_frac: f64, tol_f: f64) {
    check_drawing(cam, &scene(manhattan), tol_horizon_frac, tol_f);
}

fn check_drawing(cam: &Camera, drawing: &[(DVec3, DVec3)], tol_horizon_frac: f64, tol_f: f64) {
    let img = render(cam, drawing);
    let cal = calibrate(&img, None, &UserCamera::default()).expect("calibrate");
    let err = horizon_error_px(cam, &cal) / cam.height;
    assert!(err < tol_horizon_frac, "horizon error {err}: {cal:#?}");
    assert!(
        (cal.roll.value - cam.roll).abs() < 0.3f64.to_radians(),
        "{cal:#?}"
    );
    let rel_f = (cal.focal_px.value / cam.focal_px - 1.0).abs();
    assert!(rel_f < tol_f, "focal error {rel_f}: {cal:#?}");
    assert_eq!(cal.focal_px.source, Source::VanishingPoints);
    assert_eq!(cal.pitch.source, Source::VanishingPoints);
    // The streets these checks draw are seen at 28–32 mm equivalent: the main camera's prior.
    assert!(!cal.telephoto_prior, "{cal:#?}");
    // The sigmas are honest: the errors are within 4 sigma.
    assert!(
        (cal.pitch.value - cam.pitch).abs() < 4.0 * cal.pitch.sigma + 1e-3,
        "{cal:#?}"
    );
    assert!(cal.vps_found && cal.vanishing_points.zenith.is_some());
    // Horizontal vanishing points fix the horizon line whatever the principal point: the line's
    // sigma leaves out the principal point's term, and is honest too.
    assert!(!cal.vanishing_points.horizontal.is_empty(), "{cal:#?}");
    assert!(
        cal.horizon_line_sigma > 0.0 && cal.horizon_line_sigma < cal.pitch.sigma,
        "{cal:#?}"
    );
    assert!(
        (cal.pitch.value - cam.pitch).abs() < 4.0 * cal.horizon_line_sigma + 1e-3,
        "{cal:#?}"
    );
}

/// The 640 × 480 camera looking down 6° with a 3° roll that the street tests draw.
fn looking_down_with_roll() -> Camera {
    Camera::new(
        640.0,
        480.0,
        600.0,
        6f64.to_radians(),
        3f64.to_radians(),
        1.6,
    )
    .unwrap()
}

#[test]
fn manhattan_street_looking_down_with_roll() {
    check(&looking_down_with_roll(), true, 0.005, 0.03);
}

#[test]
fn manhattan_street_looking_up_portrait_strong_roll() {
    let cam = Camera::new(
        480.0,
        640.0,
        520.0,
        (-10f64).to_radians(),
        (-15f64).to_radians(),
        1.6,
    )
    .unwrap();
    check(&cam, true, 0.005, 0.03);
}

/// A thumbnail: the Manhattan street drawn at 640 × 480 and shrunk to 160 × 120 and 256 × 192
/// (thin, low-contrast lines, as in a web thumbnail). LSD reads such a photo up-sampled to 400 px
/// on its long side rather than sub-sampled by its usual 0.8 (`calibrate::LSD_MIN_SIDE`).
#[test]
fn a_thumbnail_keeps_its_vanishing_points() {
    let full = looking_down_with_roll();
    let drawn = render(&full, &scene(true)).to_luma8();
    // (size, focal tolerance). Read at LSD's 0.8 the focal was 14 % short at 160 × 120 (and left
    // to the prior) and 6.4 % at 256 × 192; read at 400 px, 7.9 % and 2.1 %.
    for (w, h, tol_f) in [(160u32, 120u32, 0.10), (256, 192, 0.04)] {
        let small = DynamicImage::ImageLuma8(image::imageops::resize(
            &drawn,
            w,
            h,
            image::imageops::FilterType::Triangle,
        ));
        let s = f64::from(w) / 640.0;
        let (fw, fh) = (f64::from(w), f64::from(h));
        let cam = Camera::new(fw, fh, 600.0 * s, full.pitch, full.roll, 1.6).unwrap();
        let cal = calibrate(&small, None, &UserCamera::default()).unwrap();
        let err = horizon_error_px(&cam, &cal);
        assert!(err < 0.015 * fh, "{w}x{h}: horizon {err} px: {cal:#?}");
        assert_eq!(cal.focal_px.source, Source::VanishingPoints, "{w}x{h}");
        let rel_f = (cal.focal_px.value / cam.focal_px - 1.0).abs();
        assert!(rel_f < tol_f, "{w}x{h}: focal error {rel_f}: {cal:#?}");
    }
}

/// Telephoto photos without EXIF: the Manhattan street turned 35° and seen from 45 m further
/// back at 76 mm equivalent (a phone's 3× camera), its world lines' endpoints jittered by up to
/// 10 cm (imperfect facades), six draws. Such lines converge too weakly to overrule the main
/// camera's 26 mm prior 3σ away: under it alone the median focal error was 17.8 % and the median
/// horizon error 15 px. The generic prior's telephoto component
/// (`calibrate::TELEPHOTO_FOCAL_35MM`) lets the lines decide: 4.6 % and 6 px.
#[test]
fn telephoto_photos_get_their_focal_from_the_lines() {
    use rand::{Rng, SeedableRng};
    let cam = Camera::new(
        640.0,
        480.0,
        1400.0,
        (-2f64).to_radians(),
        2f64.to_radians(),
        1.6,
    )
    .unwrap();
    let (c, s) = (35f64.to_radians().cos(), 35f64.to_radians().sin());
    let far = |p: DVec3| {
        let p = p + DVec3::new(0.0, 0.0, 20.0);
        DVec3::new(c * p.x + s * p.z, p.y, -s * p.x + c * p.z) - DVec3::new(0.0, 0.0, 65.0)
    };
    let (mut focal_errors, mut horizon_errors) = (Vec::new(), Vec::new());
    let mut telephoto = 0;
    for seed in 1..=6 {
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let mut jitter = || {
            DVec3::new(
                rng.random_range(-0.1..0.1),
                rng.random_range(-0.1..0.1),
                rng.random_range(-0.1..0.1),
            )
        };
        let street: Vec<(DVec3, DVec3)> = scene(true)
            .into_iter()
            .map(|(a, b)| (far(a) + jitter(), far(b) + jitter()))
            .collect();
        let cal = calibrate(&render(&cam, &street), None, &UserCamera::default()).unwrap();
        horizon_errors.push(horizon_error_px(&cam, &cal));
        focal_errors.push((cal.focal_px.value / cam.focal_px - 1.0).abs());
        telephoto += usize::from(cal.telephoto_prior);
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        0.5 * (v[2] + v[3])
    };
    let (f, h) = (median(&mut focal_errors), median(&mut horizon_errors));
    assert!(
        telephoto >= 4,
        "{telephoto} of 6 fits under the telephoto prior"
    );
    assert!(f < 0.08, "median focal error {f}: {focal_errors:?}");
    assert!(
        h < 0.02 * cam.height,
        "median horizon error {h} px: {horizon_errors:?}"
    );
}

#[test]
fn single_horizontal_direction_non_manhattan() {
    // Facades facing the camera only: one horizontal VP (near infinity) plus the zenith.
    let cam = Camera::new(
        800.0,
        600.0,
        700.0,
        (-8f64).to_radians(),
        1f64.to_radians(),
        1.6,
    )
    .unwrap();
    let img = render(&cam, &scene(false));
    let cal = calibrate(&img, None, &UserCamera::default()).unwrap();
    let est = cal.camera(1.6).unwrap();
    let err = (est.horizon_line().y_at_left - cam.horizon_line().y_at_left).abs() / cam.height;
    assert!(err < 0.01, "horizon error {err}: {cal:#?}");
    assert!(
        (cal.roll.value - cam.roll).abs() < 0.3f64.to_radians(),
        "{cal:#?}"
    );
}

/// A corridor seen from inside: floor, ceiling and wall edges plus door frames and floor tiles.
fn corridor() -> Vec<(DVec3, DVec3)> {
    let (hw, ceil, len) = (1.5, 2.8, 40.0);
    let mut s = Vec::new();
    for &(x, y) in &[(-hw, 0.0), (hw, 0.0), (-hw, ceil), (hw, ceil)] {
        s.push((DVec3::new(x, y, 0.5), DVec3::new(x, y, -len)));
    }
    for k in 1..20 {
        let z = -2.0 * k as f64;
        // Cross lines on floor and ceiling, door frames on alternate walls.
        s.push((DVec3::new(-hw, 0.0, z), DVec3::new(hw, 0.0, z)));
        s.push((DVec3::new(-hw, ceil, z), DVec3::new(hw, ceil, z)));
        let x = if k % 2 == 0 { -hw } else { hw };
        s.push((DVec3::new(x, 0.0, z), DVec3::new(x, 2.1, z)));
        s.push((DVec3::new(x, 0.0, z - 0.9), DVec3::new(x, 2.1, z - 0.9)));
        s.push((DVec3::new(x, 2.1, z), DVec3::new(x, 2.1, z - 0.9)));
    }
    for k in 1..4 {
        let x = -hw + 0.75 * k as f64;
        s.push((DVec3::new(x, 0.0, 0.5), DVec3::new(x, 0.0, -len)));
    }
    s
}

#[test]
fn indoor_corridor() {
    // The corridor's own axis is slightly rotated from the optical axis (yaw 10°): rotate the
    // scene instead of the camera, which has no yaw.
    let cam = Camera::new(
        640.0,
        480.0,
        500.0,
        3f64.to_radians(),
        (-2f64).to_radians(),
        1.5,
    )
    .unwrap();
    let yaw = glam::DMat3::from_rotation_y(10f64.to_radians());
    let segs: Vec<_> = corridor()
        .into_iter()
        .map(|(a, b)| (yaw * a, yaw * b))
        .collect();
    let img = render(&cam, &segs);
    let cal = calibrate(&img, None, &UserCamera::default()).unwrap();
    let est = cal.camera(1.5).unwrap();
    let err = (est.horizon_line().y_at_left - cam.horizon_line().y_at_left)
        .abs()
        .max((est.horizon_line().y_at_right - cam.horizon_line().y_at_right).abs())
        / cam.height;
    assert!(err < 0.01, "horizon error {err}: {cal:#?}");
    assert!(
        (cal.roll.value - cam.roll).abs() < 0.5f64.to_radians(),
        "{cal:#?}"
    );
}

#[test]
fn ground_lines_only_no_zenith() {
    // A tiled plaza seen looking down 20°: two horizontal VPs, no vertical lines.
    let cam = Camera::new(
        640.0,
        480.0,
        550.0,
        20f64.to_radians(),
        2f64.to_radians(),
        1.6,
    )
    .unwrap();
    let yaw = glam::DMat3::from_rotation_y(35f64.to_radians());
    let mut segs = Vec::new();
    for k in -15..=15 {
        let t = k as f64;
        segs.push((
            yaw * DVec3::new(t, 0.0, 2.0),
            yaw * DVec3::new(t, 0.0, -40.0),
        ));
        segs.push((
            yaw * DVec3::new(-40.0, 0.0, t),
            yaw * DVec3::new(40.0, 0.0, t),
        ));
    }
    let img = render(&cam, &segs);
    let cal = calibrate(&img, None, &UserCamera::default()).unwrap();
    let est = cal.camera(1.6).unwrap();
    let err = (est.horizon_line().y_at_left - cam.horizon_line().y_at_left)
        .abs()
        .max((est.horizon_line().y_at_right - cam.horizon_line().y_at_right).abs())
        / cam.height;
    assert!(err < 0.01, "horizon error {err}: {cal:#?}");
    assert!(cal.vanishing_points.zenith.is_none());
    let rel_f = (cal.focal_px.value / cam.focal_px - 1.0).abs();
    assert!(rel_f < 0.05, "focal error {rel_f}: {cal:#?}");
}

#[test]
fn user_values_win() {
    let cam = Camera::new(640.0, 480.0, 600.0, 4f64.to_radians(), 0.0, 1.6).unwrap();
    let img = render(&cam, &scene(true));
    let user = UserCamera {
        focal_px: Some(650.0),
        roll: Some(0.01),
        ..UserCamera::default()
    };
    let cal = calibrate(&img, None, &user).unwrap();
    assert_eq!(cal.focal_px.value, 650.0);
    assert_eq!(cal.focal_px.sigma, 0.0);
    assert_eq!(cal.focal_px.source, Source::User);
    assert_eq!(cal.roll.value, 0.01);
    assert_eq!(cal.roll.source, Source::User);
    // Pitch is still measured from the lines given the user's focal.
    assert_eq!(cal.pitch.source, Source::VanishingPoints);
    assert!(
        (cal.pitch.value - cam.pitch).abs() < 0.5f64.to_radians(),
        "{cal:#?}"
    );
}

#[test]
fn no_lines_fall_back_to_priors() {
    use rand::{Rng, SeedableRng};
    let mut rng = rand::rngs::StdRng::seed_from_u64(3);
    // A smooth sky-to-sand gradient with noise: no straight edges.
    let img = RgbImage::from_fn(900, 600, |_, y| {
        let t = y as f64 / 600.0;
        let n: f64 = rng.random_range(-6.0..6.0);
        let v = |a: f64, b: f64| (a + (b - a) * t + n).clamp(0.0, 255.0) as u8;
        Rgb([v(120.0, 210.0), v(170.0, 190.0), v(230.0, 140.0)])
    });
    let cal = calibrate(&DynamicImage::ImageRgb8(img), None, &UserCamera::default()).unwrap();
    assert!(!cal.vps_found, "{cal:#?}");
    assert_eq!(cal.pitch.source, Source::Prior);
    assert_eq!(cal.focal_px.source, Source::Prior);
    assert_eq!(cal.pitch.value, 0.0);
    assert!(cal.pitch.sigma > 10f64.to_radians());
    assert_eq!(cal.horizon_line_sigma, cal.pitch.sigma);
    assert!(cal.ln_focal_sigma > 0.3);
    let f26 = 26.0 * 900f64.hypot(600.0) / svm_insert::camera::FULL_FRAME_DIAGONAL_MM;
    assert!((cal.focal_px.value - f26).abs() < 1e-9);
}

#[test]
fn exif_focal_is_used_as_prior() {
    let bytes = std::fs::read(assets().join("focal35_28mm.jpg")).unwrap();
    let (img, exif) = decode_oriented(&bytes).unwrap();
    let exif = exif.expect("exif");
    assert_eq!(exif.focal_35mm, Some(28.0));
    let cal = calibrate(&img, Some(&exif), &UserCamera::default()).unwrap();
    let (w, h) = (img.width() as f64, img.height() as f64);
    let want = 28.0 * w.hypot(h) / svm_insert::camera::FULL_FRAME_DIAGONAL_MM;
    assert_eq!(cal.focal_px.source, Source::Exif);
    assert!((cal.focal_px.value - want).abs() < 1e-9);
}

#[test]
fn exif_focal_plane_route() {
    let bytes = std::fs::read(assets().join("focalplane.jpg")).unwrap();
    let exif = read_exif(&bytes).unwrap().expect("exif");
    // 5 mm lens, 4000 px over 6.4 mm of sensor (625 px/mm, written as 15875 px/inch);
    // the file is a 40 × 30 downscaled copy of the 4000 × 3000 readout.
    assert_eq!(exif.focal_35mm, None);
    let (f, route) = exif.focal_px(40, 30).expect("focal");
    assert_eq!(route, FocalFrom::FocalPlane);
    assert!((f - 5.0 * 625.0 * 40.0 / 4000.0).abs() < 1e-6, "{f}");
    // Inconsistent aspect ratio → not trusted.
    assert!(exif.focal_px(40, 40).is_none());
}

#[test]
fn no_exif_is_none() {
    let bytes = std::fs::read(assets().join("noexif.jpg")).unwrap();
    assert!(read_exif(&bytes).unwrap().is_none());
}

/// Stored test pattern: 32 × 16, quadrants red, green (top), blue, white (bottom).
fn quadrant_colour(x: u32, y: u32, w: u32, h: u32) -> [u8; 3] {
    match (x >= w / 2, y >= h / 2) {
        (false, false) => [255, 0, 0],
        (true, false) => [0, 255, 0],
        (false, true) => [0, 0, 255],
        (true, true) => [255, 255, 255],
    }
}

/// Where displayed pixel (x, y) comes from in the stored image, per EXIF orientation (CIPA
/// DC-008 tag 0x0112: which visual side the stored 0th row and 0th column are).
fn stored_of_displayed(o: u16, x: u32, y: u32, ws: u32, hs: u32) -> (u32, u32) {
    match o {
        1 => (x, y),
        2 => (ws - 1 - x, y),
        3 => (ws - 1 - x, hs - 1 - y),
        4 => (x, hs - 1 - y),
        5 => (y, x),
        6 => (y, hs - 1 - x),
        7 => (ws - 1 - y, hs - 1 - x),
        8 => (ws - 1 - y, x),
        _ => unreachable!(),
    }
}

#[test]
fn all_eight_orientations_are_applied() {
    let (ws, hs) = (32u32, 16u32);
    for o in 1..=8u16 {
        let (img, exif) = load_oriented(assets().join(format!("orient{o}.jpg"))).unwrap();
        assert_eq!(exif.unwrap().orientation, o);
        let img = img.to_rgb8();
        let (wd, hd) = if o >= 5 { (hs, ws) } else { (ws, hs) };
        assert_eq!((img.width(), img.height()), (wd, hd), "orientation {o}");
        // The header-only size the main command checks `--at` points against is the same.
        let path = assets().join(format!("orient{o}.jpg"));
        let photo = svm_insert::io::read_photo(&path, 1 << 20).unwrap();
        assert_eq!((photo.width, photo.height), (wd, hd), "orientation {o}");
        // Sample the centre of each displayed quadrant (away from JPEG ringing at the seams).
        for (x, y) in [
            (wd / 4, hd / 4),
            (3 * wd / 4, hd / 4),
            (wd / 4, 3 * hd / 4),
            (3 * wd / 4, 3 * hd / 4),
        ] {
            let (sx, sy) = stored_of_displayed(o, x, y, ws, hs);
            let want = quadrant_colour(sx, sy, ws, hs);
            let got = img.get_pixel(x, y).0;
            for c in 0..3 {
                assert!(
                    (got[c] as i32 - want[c] as i32).abs() < 40,
                    "o {o} at ({x},{y}): {got:?} vs {want:?}"
                );
            }
        }
    }
}

// ---- asset generator -------------------------------------------------------------------------

/// A crop that kept its capture's EXIF: the street drawn at 640 × 480, its centre 480 × 480 cut
/// out, with the capture's `FocalLengthIn35mmFilm` (26 mm, for 640 × 480: 408 px over the crop's
/// diagonal, against its true 600 px) and `PixelXDimension` × `PixelYDimension` 640 × 480. The
/// EXIF describes another frame, so its focal is not used and the lines measure it; the same crop
/// whose EXIF states its own size keeps the EXIF focal.
#[test]
fn a_crop_that_kept_its_captures_exif_is_measured_from_its_lines() {
    let drawn = render(&looking_down_with_roll(), &scene(true));
    let square = drawn.crop_imm(80, 0, 480, 480);
    let exif = |w: u32, h: u32| {
        common::exif_app1(
            1,
            &[
                (0xA405, 3, vec![26]),
                (0xA002, 4, vec![w]),
                (0xA003, 4, vec![h]),
            ],
        )
    };
    let (img, info) =
        decode_oriented(&common::jpeg_with_exif(&square, Some(exif(640, 480)))).unwrap();
    let cal = calibrate(&img, info.as_ref(), &UserCamera::default()).unwrap();
    assert_eq!(cal.exif_other_frame, Some([640, 480]));
    assert_eq!(cal.focal_px.source, Source::VanishingPoints, "{cal:#?}");
    let rel_f = (cal.focal_px.value / 600.0 - 1.0).abs();
    assert!(rel_f < 0.05, "focal error {rel_f}: {cal:#?}");
    let (img, info) =
        decode_oriented(&common::jpeg_with_exif(&square, Some(exif(480, 480)))).unwrap();
    let cal = calibrate(&img, info.as_ref(), &UserCamera::default()).unwrap();
    assert_eq!(cal.exif_other_frame, None);
    assert_eq!(cal.focal_px.source, Source::Exif);
}

#[test]
#[ignore = "writes assets/test/calibrate/; run by hand to regenerate"]
fn generate_assets() {
    let dir = assets();
    std::fs::create_dir_all(&dir).unwrap();
    let (ws, hs) = (32, 16);
    let pattern = DynamicImage::ImageRgb8(RgbImage::from_fn(ws, hs, |x, y| {
        Rgb(quadrant_colour(x, y, ws, hs))
    }));
    for o in 1..=8u16 {
        let bytes = common::jpeg_with_exif(&pattern, Some(common::exif_app1(o, &[])));
        std::fs::write(dir.join(format!("orient{o}.jpg")), bytes).unwrap();
    }
    let grey = DynamicImage::ImageLuma8(GrayImage::from_fn(40, 30, |x, y| {
        Luma([(x * 3 + y * 2) as u8])
    }));
    // FocalLength 4.25 mm (RATIONAL 425/100), FocalLengthIn35mmFilm 28.
    let app = common::exif_app1(1, &[(0x920A, 5, vec![425, 100]), (0xA405, 3, vec![28])]);
    std::fs::write(
        dir.join("focal35_28mm.jpg"),
        common::jpeg_with_exif(&grey, Some(app)),
    )
    .unwrap();
    // FocalLength 5 mm, FocalPlaneXResolution 15875 px/inch (= 625 px/mm), unit inch,
    // PixelXDimension 4000, PixelYDimension 3000.
    let app = common::exif_app1(
        1,
        &[
            (0x920A, 5, vec![5, 1]),
            (0xA20E, 5, vec![15875, 1]),
            (0xA210, 3, vec![2]),
            (0xA002, 4, vec![4000]),
            (0xA003, 4, vec![3000]),
        ],
    );
    std::fs::write(
        dir.join("focalplane.jpg"),
        common::jpeg_with_exif(&grey, Some(app)),
    )
    .unwrap();
    std::fs::write(dir.join("noexif.jpg"), common::jpeg_with_exif(&grey, None)).unwrap();
}

#[test]
fn noisy_jpeg_photo_like_input() {
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};
    // The Manhattan street with sensor noise (σ = 8 grey levels) and JPEG quality 75.
    let cam = Camera::new(
        1280.0,
        960.0,
        1100.0,
        4f64.to_radians(),
        (-2f64).to_radians(),
        1.6,
    )
    .unwrap();
    let clean = render(&cam, &scene(true)).to_luma8();
    let mut rng = rand::rngs::StdRng::seed_from_u64(11);
    let noise = Normal::new(0.0, 8.0).unwrap();
    let noisy = GrayImage::from_fn(clean.width(), clean.height(), |x, y| {
        let v = clean.get_pixel(x, y).0[0] as f64 + noise.sample(&mut rng);
        Luma([v.clamp(0.0, 255.0) as u8])
    });
    let mut jpg = Vec::new();
    let enc = image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpg, 75);
    DynamicImage::ImageLuma8(noisy)
        .write_with_encoder(enc)
        .unwrap();
    let (img, _) = decode_oriented(&jpg).unwrap();
    let cal = calibrate(&img, None, &UserCamera::default()).unwrap();
    let est = cal.camera(1.6).unwrap();
    let err = (est.horizon_line().y_at_left - cam.horizon_line().y_at_left)
        .abs()
        .max((est.horizon_line().y_at_right - cam.horizon_line().y_at_right).abs())
        / cam.height;
    assert!(err < 0.01, "horizon error {err}: {cal:#?}");
    let rel_f = (cal.focal_px.value / cam.focal_px - 1.0).abs();
    assert!(rel_f < 0.05, "focal error {rel_f}: {cal:#?}");
}

#[test]
fn sources_serialise_as_documented() {
    let names: Vec<String> = [
        Source::VanishingPoints,
        Source::Exif,
        Source::Prior,
        Source::User,
    ]
    .iter()
    .map(|s| serde_json::to_string(s).unwrap())
    .collect();
    assert_eq!(
        names,
        ["\"vanishing-points\"", "\"exif\"", "\"prior\"", "\"user\""]
    );
}

#[test]
fn tiny_and_extreme_aspect_images_do_not_fail() {
    for (w, h) in [(8u32, 8u32), (9000, 12), (12, 3000)] {
        let img =
            DynamicImage::ImageLuma8(GrayImage::from_fn(w, h, |x, _| Luma([(x % 200) as u8])));
        let cal = calibrate(&img, None, &UserCamera::default()).unwrap();
        assert!(
            cal.focal_px.value > 0.0 && cal.pitch.sigma > 0.0,
            "{w}x{h}: {cal:#?}"
        );
    }
    let img = DynamicImage::ImageLuma8(GrayImage::new(4, 4));
    assert!(calibrate(&img, None, &UserCamera::default()).is_err());
}

/// The Manhattan street of [`scene`] on a paved ground (2 m × 1.5 m tiles) with a tower closing the
/// street, turned 25° about the vertical so that no VP sits at a degenerate position.
fn paved_street() -> Vec<(DVec3, DVec3)> {
    let mut segs = scene(true);
    for k in -20..=20 {
        let x = 2.0 * k as f64;
        let z = -1.5 * (k + 20) as f64;
        segs.push((DVec3::new(x, 0.0, 3.0), DVec3::new(x, 0.0, -60.0)));
        segs.push((DVec3::new(-40.0, 0.0, z), DVec3::new(40.0, 0.0, z)));
    }
    segs.extend(building(-6.0, 6.0, -75.0, -62.0, 30.0, true));
    let yaw = glam::DMat3::from_rotation_y(25f64.to_radians());
    segs.into_iter().map(|(a, b)| (yaw * a, yaw * b)).collect()
}

/// Calibrate the paved street seen by cameras of focal `fk` × the larger side, landscape and
/// portrait, looking up 25°, level and down 25°, rolled −30° and 20°; return the failures.
/// Tolerances: pitch and roll 0.5° and focal 5 % (0.75° and 15 % for a telephoto, whose VPs are
/// far outside the frame).
fn sweep(fk: f64) -> Vec<String> {
    let scene = paved_street();
    let tele = fk > 2.0;
    let (a_tol, f_tol) = if tele { (0.75, 0.15) } else { (0.5, 0.05) };
    let mut failures = Vec::new();
    for &(w, h) in &[(640.0, 480.0), (480.0, 640.0)] {
        for &p in &[-25.0f64, 0.0, 10.0, 25.0] {
            // The telephoto looking down 25° sees only a handful of ground lines (about 16
            // segments) and cannot tell their one VP from a zenith.
            if tele && p > 20.0 {
                continue;
            }
            for &r in &[-30.0f64, 20.0] {
                let f = fk * f64::max(w, h);
                let cam = Camera::new(w, h, f, p.to_radians(), r.to_radians(), 1.6).unwrap();
                let cal = calibrate(&render(&cam, &scene), None, &UserCamera::default())
                    .expect("calibrate");
                let pe = (cal.pitch.value - cam.pitch).to_degrees().abs();
                let re = (cal.roll.value - cam.roll).to_degrees().abs();
                let fe = (cal.focal_px.value / f - 1.0).abs();
                if pe > a_tol || re > a_tol || fe > f_tol {
                    failures.push(format!(
                        "{w}x{h} f {fk}×side pitch {p}° roll {r}°: errors pitch {pe:.2}°, \
                         roll {re:.2}°, focal {:.1} %",
                        100.0 * fe
                    ));
                }
            }
        }
    }
    failures
}

#[test]
fn camera_sweep_ultra_wide() {
    let f = sweep(0.45);
    assert!(f.is_empty(), "{}", f.join("\n"));
}

#[test]
fn camera_sweep_normal_lens() {
    let f = sweep(1.0);
    assert!(f.is_empty(), "{}", f.join("\n"));
}

#[test]
fn camera_sweep_telephoto() {
    let f = sweep(2.5);
    assert!(f.is_empty(), "{}", f.join("\n"));
}

/// A street receding straight ahead: kerbs, lane marks and facade courses all run along one
/// horizontal direction (one horizontal VP), plus vertical facade edges and poles.
fn straight_street() -> Vec<(DVec3, DVec3)> {
    let mut segs = Vec::new();
    for &x in &[-9.0f64, 9.0] {
        // Facade courses along the street, at several heights.
        for k in 0..6 {
            let y = 0.8 + 1.6 * k as f64;
            segs.push((DVec3::new(x, y, -6.0), DVec3::new(x, y, -90.0)));
        }
        // Vertical facade edges and window columns every 4 m.
        for k in 0..20 {
            let z = -6.0 - 4.0 * k as f64;
            segs.push((DVec3::new(x, 0.0, z), DVec3::new(x, 10.0, z)));
        }
        // Kerb.
        let kx = x.signum() * 5.0;
        segs.push((DVec3::new(kx, 0.0, -3.0), DVec3::new(kx, 0.0, -90.0)));
    }
    // Dashed lane marks.
    for k in 0..15 {
        let z = -4.0 - 6.0 * k as f64;
        segs.push((DVec3::new(0.0, 0.0, z), DVec3::new(0.0, 0.0, z - 3.0)));
    }
    segs
}

#[test]
fn one_horizontal_vp_fixes_the_horizon_whatever_the_principal_point() {
    // A wide street camera whose principal point is 15 px above the centre (the calibration
    // assumes the centre): the horizontal VP lies on the horizon whatever the principal point,
    // so the horizon line must come out right even though the pitch refers to the centre.
    let (w, h) = (1200.0, 400.0);
    let cam = Camera::with_principal_point(
        w,
        h,
        720.0,
        DVec2::new(0.5 * w + 4.0, 0.5 * h - 15.0),
        1f64.to_radians(),
        0.5f64.to_radians(),
        1.6,
    )
    .unwrap();
    let img = render(&cam, &straight_street());
    let cal = calibrate(&img, None, &UserCamera::default()).unwrap();
    assert!(!cal.vanishing_points.horizontal.is_empty(), "{cal:#?}");
    let err = horizon_error_px(&cam, &cal);
    assert!(err < 2.0, "horizon error {err} px: {cal:#?}");
}
