//! The photo's white balance and exposure on the props (issue 17 item 3), end to end: the same
//! synthetic street photo (`lighting::synth`, known camera) as shot, with a +20 % red cast, and
//! half a stop darker; a neutral grey chair (the shipped chair's shape, `Kd 0.25`: bright enough to show the cast, dark enough that no channel clips) composited into
//! each. The chair picks up the cast (its red/green ratio rises by the cast's 1.2, within 0.04)
//! under a sun found in the shadows and under an overcast sky, and gets darker in the darker
//! photo; the JSON records the exposure, the white balance and the ambient's spherical harmonics,
//! and they read back into the renderer's lighting.

use std::path::{Path, PathBuf};

use image::RgbImage;
use svm_insert::app::light::lighting_from_json;
use svm_insert::color::{decode_lut, encode_u8};
use svm_insert::lighting::synth::{scene, Light, Scene};
use svm_insert::report::RunJson;

mod common;
use common::{assert_ok, insert_command, root, scratch, write_people};

/// The synthetic camera (`lighting::synth`): 1.6 m, pitch 12°, vfov 55°.
const CAMERA: [&str; 6] = ["--camera-height", "1.6", "--pitch", "12", "--vfov", "55"];
/// The cast: +20 % red in linear light.
const CAST: [f32; 3] = [1.2, 1.0, 1.0];
/// Tolerance on the chair's red/green ratio against the cast's.
const CAST_TOLERANCE: f64 = 0.04;

/// A neutral grey chair: the shipped chair's shape with a diffuse albedo of 0.25 (no channel clips).
fn grey_chair(dir: &Path) -> PathBuf {
    std::fs::copy(root().join("assets/props/chair.obj"), dir.join("chair.obj")).unwrap();
    std::fs::write(
        dir.join("chair.mtl"),
        "newmtl wood\nKd 0.25 0.25 0.25\nillum 1\n",
    )
    .unwrap();
    dir.join("chair.obj")
}

/// The photo with every pixel's linear value scaled per channel.
fn graded(photo: &RgbImage, gains: [f32; 3]) -> RgbImage {
    let lut = decode_lut();
    let mut out = photo.clone();
    for p in out.pixels_mut() {
        for c in 0..3 {
            p.0[c] = encode_u8(lut[p.0[c] as usize] * gains[c]);
        }
    }
    out
}

/// Run the main command on `photo` with the scene's people and a chair at the bottom centre;
/// returns the chair's mean linear colour (its opaque pixels in the `--layers` prop layer) and
/// the JSON.
fn run(dir: &Path, s: &Scene, photo: &RgbImage) -> ([f64; 3], serde_json::Value) {
    std::fs::create_dir_all(dir).unwrap();
    let path = dir.join("photo.png");
    photo.save(&path).unwrap();
    let obj = write_people(dir, s.casters.iter().map(|c| c.bbox));
    let json = dir.join("run.json");
    let (w, h) = (photo.width(), photo.height());
    let st = insert_command(&path, &obj, &grey_chair(dir), "0.9")
        .args(["--force", "--at"])
        .arg(format!("{},{}", w / 2, h * 9 / 10))
        .arg("-o")
        .arg(dir.join("out.png"))
        .arg("--json")
        .arg(&json)
        .arg("--layers")
        .arg(dir.join("layers"))
        .args(CAMERA)
        .output()
        .unwrap();
    assert_ok(&st);
    let layer = image::open(dir.join("layers/prop.png")).unwrap().to_rgba8();
    let lut = decode_lut();
    let (mut sum, mut n) = ([0.0f64; 3], 0usize);
    for p in layer.pixels().filter(|p| p.0[3] == 255) {
        for c in 0..3 {
            sum[c] += f64::from(lut[p.0[c] as usize]);
        }
        n += 1;
    }
    assert!(n > 500, "only {n} opaque chair pixels");
    let j = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    (sum.map(|s| s / n as f64), j)
}

fn red_green(c: [f64; 3]) -> f64 {
    c[0] / c[1]
}

fn luminance(c: [f64; 3]) -> f64 {
    0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]
}

fn check_cast(name: &str, light: &Light, source: &str) {
    let dir = scratch(name);
    let s = scene(640, 480, 4, light, 31).unwrap();
    let (plain, j) = run(&dir.join("plain"), &s, &s.photo);
    assert_eq!(j["lighting"]["source"], source, "{}", j["lighting"]);
    let (cast, jc) = run(&dir.join("cast"), &s, &graded(&s.photo, CAST));
    let rise = red_green(cast) / red_green(plain);
    eprintln!(
        "{name}: chair r/g {:.3} → {:.3} with the cast: ×{rise:.3} (cast ×1.2); white balance {} → {}",
        red_green(plain),
        red_green(cast),
        j["lighting"]["white_balance"],
        jc["lighting"]["white_balance"]
    );
    assert!(
        (rise - f64::from(CAST[0])).abs() <= CAST_TOLERANCE,
        "{name}: the chair's red/green rose ×{rise:.3}, the photo's ×1.2"
    );
}

#[test]
fn the_chair_picks_up_a_red_cast_under_the_sun() {
    check_cast("exposure-cast-sun", &Light::sunny(-70.0, 35.0), "shadows");
}

#[test]
fn the_chair_picks_up_a_red_cast_under_an_overcast_sky() {
    check_cast("exposure-cast-overcast", &Light::overcast(), "default");
}

#[test]
fn a_darker_photo_gives_a_darker_chair_and_the_json_reads_back() {
    let dir = scratch("exposure-dark");
    let s = scene(640, 480, 4, &Light::sunny(-70.0, 35.0), 31).unwrap();
    let (plain, j) = run(&dir.join("plain"), &s, &s.photo);
    // Half a stop darker (darker, not brighter: the sunlit ground would clip).
    let gain = 0.5f32.sqrt();
    let (dark, jd) = run(&dir.join("dark"), &s, &graded(&s.photo, [gain; 3]));
    let ratio = luminance(dark) / luminance(plain);
    let (e0, e1) = (
        j["lighting"]["exposure"].as_f64().unwrap(),
        jd["lighting"]["exposure"].as_f64().unwrap(),
    );
    eprintln!("half a stop darker: chair ×{ratio:.3}, exposure {e0:.3} → {e1:.3}");
    // At least half of the darkening reaches the chair (the exposure's share; the rest is put
    // down to a darker ground, `lighting::exposure`), at most all of it.
    assert!(e1 < e0 * 0.95, "{e0} {e1}");
    let g = f64::from(gain);
    assert!(ratio < g.sqrt() * 1.03 && ratio > g * 0.95, "{ratio}");

    // The record reads back: exposure, white balance and the ambient's coefficients.
    let text = std::fs::read_to_string(dir.join("dark/run.json")).unwrap();
    let back = RunJson::parse(&text).unwrap();
    let sh = back.lighting.ambient_sh.expect("ambient_sh in the JSON");
    assert!(sh[0].iter().all(|v| *v > 0.0), "{sh:?}");
    let l = lighting_from_json(&back.lighting);
    assert_eq!(l.ambient_sh, Some(sh));
    for c in 0..3 {
        let want = back.lighting.exposure * back.lighting.white_balance[c];
        assert!((l.exposure[c] - want).abs() < 1e-6);
    }
    let again: svm_insert::report::LightingJson =
        serde_json::from_str(&serde_json::to_string(&back.lighting).unwrap()).unwrap();
    assert_eq!(again, back.lighting);
}
