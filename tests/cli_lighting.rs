//! The light of the main command (issue 16), end to end on synthetic street photos with a known
//! sun (`lighting::synth`) and a known camera: the sun measured from the cast shadows,
//! `--sun-from-shadow`, "no sun" under an overcast sky, and the JSON (`--json` and the
//! `--layers` camera file) recording lighting and placements so that they read back.

use std::path::{Path, PathBuf};

use glam::DVec3;
use svm_insert::app::light::lighting_from_json;
use svm_insert::lighting::shadow_direction;
use svm_insert::lighting::synth::{scene, Light, Scene};
use svm_insert::report::RunJson;

mod common;
use common::{assert_ok, insert_command, root, scratch, write_people};

/// The synthetic camera (`lighting::synth`): 1.6 m, pitch 12°, vfov 55°.
const CAMERA: [&str; 6] = ["--camera-height", "1.6", "--pitch", "12", "--vfov", "55"];

/// The shipped chair.
fn chair() -> PathBuf {
    root().join("assets/props/chair.glb")
}

fn write_scene(dir: &Path, s: &Scene) -> (PathBuf, PathBuf) {
    let photo = dir.join("photo.png");
    s.photo.save(&photo).unwrap();
    (photo, write_people(dir, s.casters.iter().map(|c| c.bbox)))
}

fn run(dir: &Path, s: &Scene, extra: &[&str]) -> serde_json::Value {
    let (photo, objects) = write_scene(dir, s);
    let json = dir.join("run.json");
    let st = insert_command(&photo, &objects, &chair(), "0.9")
        .args(["--force", "-o"])
        .arg(dir.join("out.png"))
        .arg("--json")
        .arg(&json)
        .arg("--layers")
        .arg(dir.join("layers"))
        .args(CAMERA)
        .args(extra)
        .output()
        .unwrap();
    assert_ok(&st);
    serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap()
}

fn angle_diff_deg(a: f64, b: f64) -> f64 {
    (a - b + 540.0).rem_euclid(360.0) - 180.0
}

#[test]
fn the_sun_is_measured_from_the_photo_and_recorded() {
    let dir = scratch("light-shadows");
    let s = scene(640, 480, 4, &Light::sunny(-70.0, 35.0), 31).unwrap();
    let j = run(&dir, &s, &[]);
    let l = &j["lighting"];
    assert_eq!(l["source"], "shadows", "{l}");
    let az = l["sun"]["azimuth_deg"].as_f64().unwrap();
    let el = l["sun"]["elevation_deg"].as_f64().unwrap();
    assert!(angle_diff_deg(az, -70.0).abs() <= 10.0, "{az}");
    assert!((el - 35.0).abs() <= 10.0, "{el}");
    let density = l["shadow_density"].as_f64().unwrap();
    assert!(density > 0.3 && density < 0.9, "{density}");

    // The JSON reads back: lighting and placements, the same in the --layers camera file.
    let text = std::fs::read_to_string(dir.join("run.json")).unwrap();
    let back = RunJson::parse(&text).unwrap();
    let again: svm_insert::report::LightingJson =
        serde_json::from_str(&serde_json::to_string(&back.lighting).unwrap()).unwrap();
    assert_eq!(again, back.lighting);
    assert_eq!(back.lighting.source, "shadows");
    assert!((f64::from(back.lighting.shadow_density) - density).abs() < 1e-6);
    assert_eq!(
        back.placements.len(),
        j["placements"].as_array().unwrap().len()
    );
    assert!(!back.placements.is_empty());
    for p in &back.placements {
        assert_eq!(p.position_m[1], 0.0);
        assert!(p.position_m[2] < 0.0 && p.scale > 0.0 && p.yaw_deg.is_finite());
    }
    let layers = std::fs::read_to_string(dir.join("layers/camera.json")).unwrap();
    assert_eq!(RunJson::parse(&layers).unwrap(), back);
    // The renderer's lighting from the JSON is the run's.
    let lighting = lighting_from_json(&back.lighting);
    assert!((lighting.sun_azimuth.to_degrees() - az).abs() < 1e-9);
    assert!((f64::from(lighting.shadow_opacity) - density).abs() < 1e-6);
}

#[test]
fn sun_from_shadow_reproduces_a_known_sun() {
    let dir = scratch("light-sfs");
    // Overcast photo, so nothing in it competes; the sun is the user's.
    let s = scene(640, 480, 2, &Light::overcast(), 5).unwrap();
    let (az, el) = (120f64, 30f64);
    let c = &s.casters[0];
    let foot = s.camera.ground_point(c.foot_px).unwrap();
    let d = shadow_direction(az.to_radians()) * (c.height_m / el.to_radians().tan());
    let tip = s.camera.project(foot + DVec3::new(d.x, 0.0, d.y)).unwrap();
    let arg = format!(
        "{},{},{},{},{}",
        c.foot_px.x, c.foot_px.y, tip.x, tip.y, c.height_m
    );
    let j = run(&dir, &s, &["--sun-from-shadow", &arg]);
    let l = &j["lighting"];
    assert_eq!(l["source"], "user", "{l}");
    let got_az = l["sun"]["azimuth_deg"].as_f64().unwrap();
    let got_el = l["sun"]["elevation_deg"].as_f64().unwrap();
    assert!(angle_diff_deg(got_az, az).abs() < 0.5, "{got_az}");
    assert!((got_el - el).abs() < 0.5, "{got_el}");
    // Without the height, the person standing at the foot gives it.
    let arg4 = format!("{},{},{},{}", c.foot_px.x, c.foot_px.y, tip.x, tip.y);
    let j = run(&dir, &s, &["--sun-from-shadow", &arg4]);
    let got_el = j["lighting"]["sun"]["elevation_deg"].as_f64().unwrap();
    assert!((got_el - el).abs() < 3.0, "{got_el}");
}

#[test]
fn an_overcast_photo_gets_no_sun() {
    let dir = scratch("light-overcast");
    let s = scene(640, 480, 4, &Light::overcast(), 77).unwrap();
    let j = run(&dir, &s, &[]);
    let l = &j["lighting"];
    assert_eq!(l["source"], "default", "{l}");
    assert!(l["sun"].is_null(), "{l}");
    assert_eq!(l["shadow_density"], 0.0);
    assert!(l["note"].as_str().unwrap().starts_with("no sun"), "{l}");
}

#[test]
fn bad_sun_from_shadow_values_are_one_line_errors() {
    let dir = scratch("light-bad");
    let s = scene(320, 240, 1, &Light::overcast(), 9).unwrap();
    let (photo, objects) = write_scene(&dir, &s);
    for (arg, want) in [
        ("1,2,3", "expected FOOT_X,FOOT_Y,TIP_X,TIP_Y"),
        ("10,200,10,200,1.5", "the same ground point"),
        ("10,200,30,220,-2", "the height must be"),
    ] {
        let st = insert_command(&photo, &objects, &chair(), "0.9")
            .args(["--force", "-o"])
            .arg(dir.join("out.png"))
            .args(CAMERA)
            .args(["--sun-from-shadow", arg])
            .output()
            .unwrap();
        assert!(!st.status.success(), "{arg}");
        let err = String::from_utf8_lossy(&st.stderr);
        assert!(err.contains(want), "{arg}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{err}");
    }
}
