//! Metrology test of issue 3: a thin vertical 1.0 m pole rendered at a known ground point has its
//! top and bottom where the camera model says (`Camera::project_object`), within 1 px, for a
//! range of pitches, focal lengths, camera heights and rolls. Runs on any adapter (lavapipe in CI).

mod render_support;

use glam::{DVec2, Mat4, Vec3};
use render_support::{box_prop, renderer};
use svm_insert::camera::{focal_from_vfov, Camera};
use svm_insert::render::{Instance, Lighting};

const W: u32 = 640;
const H: u32 = 480;
/// Pole height (metres).
const POLE_M: f64 = 1.0;
/// Pole width in pixels at its distance (thin, but wide enough to cover pixel centres).
const POLE_WIDTH_PX: f64 = 3.0;

fn check_pole(pitch_deg: f64, vfov_deg: f64, h_cam: f64, roll_deg: f64, lateral_m: f64) {
    let f = focal_from_vfov(vfov_deg.to_radians(), f64::from(H)).unwrap();
    let cam = Camera::new(
        f64::from(W),
        f64::from(H),
        f,
        pitch_deg.to_radians(),
        roll_deg.to_radians(),
        h_cam,
    )
    .unwrap();
    // Put the foot at rectified row 0.75 H, or lower if needed for the top to stay in view.
    let mut v_b_target = 0.75 * f64::from(H);
    let (distance, v_t, v_b) = loop {
        let z = cam.distance_of_bottom_row(v_b_target).unwrap();
        let (v_t, v_b) = cam.project_object(z, POLE_M).unwrap();
        if v_t > 20.0 || v_b_target > 0.95 * f64::from(H) {
            break (z, v_t, v_b);
        }
        v_b_target += 10.0;
    };
    let width_m = (POLE_WIDTH_PX * distance / f) as f32;
    let pole = box_prop(
        Vec3::new(-0.5 * width_m, 0.0, -0.0005),
        Vec3::new(0.5 * width_m, POLE_M as f32, 0.0005),
        [0.8, 0.8, 0.8, 1.0],
    );
    let r = renderer();
    let gpu = r.upload(&pole).unwrap();
    let model = Mat4::from_translation(Vec3::new(lateral_m as f32, 0.0, -distance as f32));
    let frame = r
        .render(
            &cam,
            &[Instance { prop: &gpu, model }],
            &Lighting::default(),
        )
        .unwrap();

    let mut top = f64::INFINITY;
    let mut bottom = f64::NEG_INFINITY;
    let mut count = 0;
    for y in 0..H {
        for x in 0..W {
            if frame.prop_at(x, y)[3] > 0.5 {
                let c = cam.rectify(DVec2::new(f64::from(x) + 0.5, f64::from(y) + 0.5));
                top = top.min(c.y);
                bottom = bottom.max(c.y);
                count += 1;
            }
        }
    }
    let label = format!(
        "pitch {pitch_deg}° vfov {vfov_deg}° h {h_cam} m roll {roll_deg}° Z {distance:.2} m"
    );
    assert!(count > 10, "{label}: pole not rendered ({count} px)");
    // Edge = outermost covered pixel centre ± half a pixel.
    let top_edge = top - 0.5;
    let bottom_edge = bottom + 0.5;
    assert!(
        (top_edge - v_t).abs() <= 1.0,
        "{label}: top row {top_edge:.2} vs camera model v_t {v_t:.2}"
    );
    assert!(
        (bottom_edge - v_b).abs() <= 1.0,
        "{label}: bottom row {bottom_edge:.2} vs camera model v_b {v_b:.2}"
    );
    // And the pole stands where `Camera::project` puts its foot horizontally.
    let foot = cam
        .project(glam::DVec3::new(lateral_m, 0.0, -distance))
        .unwrap();
    let foot_r = cam.rectify(foot);
    let mut xs = Vec::new();
    for y in 0..H {
        for x in 0..W {
            if frame.prop_at(x, y)[3] > 0.5 {
                let c = cam.rectify(DVec2::new(f64::from(x) + 0.5, f64::from(y) + 0.5));
                if (c.y - v_b).abs() < 3.0 {
                    xs.push(c.x);
                }
            }
        }
    }
    let mean_x = xs.iter().sum::<f64>() / xs.len().max(1) as f64;
    assert!(
        (mean_x - foot_r.x).abs() <= 1.0,
        "{label}: foot x {mean_x:.2} vs {:.2}",
        foot_r.x
    );
}

#[test]
fn pole_rows_match_camera_model_over_pitch() {
    for pitch in [-10.0, 0.0, 5.0, 15.0, 30.0] {
        check_pole(pitch, 55.0, 1.6, 0.0, 0.0);
    }
}

#[test]
fn pole_rows_match_camera_model_over_focal() {
    for vfov in [25.0, 40.0, 70.0, 100.0] {
        check_pole(8.0, vfov, 1.6, 0.0, 0.4);
    }
}

#[test]
fn pole_rows_match_camera_model_over_camera_height() {
    for h in [0.8, 1.6, 3.0, 8.0] {
        check_pole(10.0, 55.0, h, 0.0, -0.3);
    }
}

#[test]
fn pole_rows_match_camera_model_with_roll() {
    for (roll, pitch) in [(5.0, 8.0), (-10.0, 3.0), (15.0, 20.0)] {
        check_pole(pitch, 60.0, 1.7, roll, 0.2);
    }
}
