//! The seam between the estimator and the renderer, end to end: the main command on a synthetic
//! photo with a given camera (`--horizon-y`, `--focal-px`, `--roll`, `--camera-height`, `--at`,
//! `--yaw 0`) stands a prop whose own size differs from `--height`, and the prop layer's top and
//! bottom rows land where the camera model says (within 1 px + 2 %). A CLI that ignored
//! `--height`, or handed the renderer another camera than the one it was given, fails here.

use std::path::Path;

use glam::{DMat3, DVec2, DVec3};
use svm_insert::camera::{pitch_from_horizon_row, Camera};
use svm_insert::scene::facing_camera_yaw;

mod common;
use common::{assert_ok_for, bin, scratch};

const W: u32 = 640;
const H: u32 = 480;
const FOCAL_PX: f64 = 600.0;
const HORIZON_Y: f64 = 200.0;
/// The image point the prop stands at.
const AT: (f64, f64) = (300.0, 400.0);
/// The prop's own size (metres): a box 0.30 wide, 0.37 tall, 0.20 deep — no `--height` asked
/// for below equals its own height.
const OWN: [f64; 3] = [0.30, 0.37, 0.20];
/// Coverage above which a prop-layer pixel counts as the prop.
const ALPHA_ON: u8 = 128;

/// A box OBJ of the given size standing on y = 0, centred on x and z.
fn write_box_obj(path: &Path) {
    let [w, h, d] = OWN;
    let (x, z) = (0.5 * w, 0.5 * d);
    let mut s = String::new();
    for &(px, py, pz) in &[
        (-x, 0.0, -z),
        (x, 0.0, -z),
        (x, 0.0, z),
        (-x, 0.0, z),
        (-x, h, -z),
        (x, h, -z),
        (x, h, z),
        (-x, h, z),
    ] {
        s.push_str(&format!("v {px} {py} {pz}\n"));
    }
    // Two triangles per face, wound counter-clockwise seen from outside.
    for f in [
        [1, 3, 2],
        [1, 4, 3],
        [5, 6, 7],
        [5, 7, 8],
        [1, 2, 6],
        [1, 6, 5],
        [2, 3, 7],
        [2, 7, 6],
        [3, 4, 8],
        [3, 8, 7],
        [4, 1, 5],
        [4, 5, 8],
    ] {
        s.push_str(&format!("f {} {} {}\n", f[0], f[1], f[2]));
    }
    std::fs::write(path, s).unwrap();
}

/// A plain synthetic photo: sky above the horizon, pavement below, no straight lines to speak of.
fn write_photo(path: &Path) {
    let img = image::RgbImage::from_fn(W, H, |_, y| {
        if f64::from(y) < HORIZON_Y {
            image::Rgb([150, 180, 220])
        } else {
            image::Rgb([110, 105, 100])
        }
    });
    img.save(path).unwrap();
}

/// The prop's top and bottom image rows by the camera model, for a prop of `height` metres.
fn expected_rows(camera_height: f64, height: f64) -> (f64, f64) {
    let pitch = pitch_from_horizon_row(HORIZON_Y, FOCAL_PX, 0.5 * f64::from(H));
    let cam = Camera::new(
        f64::from(W),
        f64::from(H),
        FOCAL_PX,
        pitch,
        0.0,
        camera_height,
    )
    .unwrap();
    let ground = cam.ground_point(DVec2::new(AT.0, AT.1)).unwrap();
    let turn = DMat3::from_rotation_y(facing_camera_yaw(ground, 0.0));
    let s = height / OWN[1];
    let (hx, hz) = (0.5 * OWN[0] * s, 0.5 * OWN[2] * s);
    let (mut top, mut bottom) = (f64::INFINITY, f64::NEG_INFINITY);
    for &(x, z) in &[(-hx, -hz), (hx, -hz), (hx, hz), (-hx, hz)] {
        for y in [0.0, height] {
            let p = cam.project(ground + turn * DVec3::new(x, y, z)).unwrap();
            top = top.min(p.y);
            bottom = bottom.max(p.y);
        }
    }
    (top, bottom)
}

/// The prop layer's top edge (first covered row) and bottom edge (below the last covered row).
fn layer_rows(path: &Path) -> (f64, f64) {
    let img = image::open(path).unwrap().to_rgba8();
    let rows: Vec<u32> = (0..img.height())
        .filter(|&y| (0..img.width()).any(|x| img.get_pixel(x, y).0[3] >= ALPHA_ON))
        .collect();
    assert!(
        !rows.is_empty(),
        "{}: the prop layer is empty",
        path.display()
    );
    (f64::from(rows[0]), f64::from(rows[rows.len() - 1] + 1))
}

#[test]
fn prop_rows_follow_the_given_camera_and_height() {
    let dir = scratch("seam");
    let photo = dir.join("street.png");
    let prop = dir.join("box.obj");
    let objects = dir.join("none.objects.json");
    write_photo(&photo);
    write_box_obj(&prop);
    std::fs::write(&objects, "[]").unwrap();
    for camera_height in [1.6, 3.0] {
        for height in [0.5, 1.0, 2.0] {
            let case = format!("camera {camera_height} m, prop {height} m");
            let layers = dir.join(format!("layers-{camera_height}-{height}"));
            let st = bin()
                .arg(&photo)
                .arg("--prop")
                .arg(&prop)
                .arg("--height")
                .arg(height.to_string())
                .arg("--objects")
                .arg(&objects)
                .arg(format!("--horizon-y={HORIZON_Y}"))
                .arg(format!("--focal-px={FOCAL_PX}"))
                .arg("--roll=0")
                .arg(format!("--camera-height={camera_height}"))
                .arg(format!("--at={},{}", AT.0, AT.1))
                .arg("--yaw=0")
                .arg("-o")
                .arg(dir.join(format!("out-{camera_height}-{height}.png")))
                .arg("--layers")
                .arg(&layers)
                .output()
                .unwrap();
            assert_ok_for(&case, &st);
            let (top, bottom) = layer_rows(&layers.join("prop.png"));
            let (want_top, want_bottom) = expected_rows(camera_height, height);
            let tol = 1.0 + 0.02 * (want_bottom - want_top);
            assert!(
                (top - want_top).abs() <= tol && (bottom - want_bottom).abs() <= tol,
                "{case}: prop rows {top}..{bottom}, the camera model says \
                 {want_top:.1}..{want_bottom:.1} (± {tol:.1} px)"
            );
        }
    }
}
