//! Snapshot tests of issue 3: composites of a few scenes compared with the reference PNGs in
//! `tests/snapshots/` (mean and max error tolerance, like wgpu's example tests). Regenerate with
//! `SVM_UPDATE_SNAPSHOTS=1 cargo test --test render_snapshots`, inspect, commit.

mod render_support;

use std::path::PathBuf;

use glam::{Mat4, Quat, Vec3};
use image::RgbImage;
use render_support::{box_prop, chair, photo, renderer};
use svm_insert::camera::{focal_from_vfov, Camera};
use svm_insert::composite::{ambient_from_photo, composite};
use svm_insert::render::{Instance, Lighting};

// Errors are measured over the pixels that the render touched (where the reference or the actual
// composite differs from the background photo), so that a small prop cannot hide in the
// unchanged background.
/// Mean absolute error allowed over the touched pixels' channels (8-bit levels).
const MAX_MEAN_ERROR: f64 = 2.0;
/// A channel differing by more than this counts as a "bad" pixel…
const BAD_PIXEL_LEVELS: u8 = 24;
/// …and at most this fraction of the touched pixels may be bad (anti-aliased edges differ across
/// drivers).
const MAX_BAD_FRACTION: f64 = 0.02;

fn snapshot_path(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/snapshots")
        .join(format!("{name}.png"))
}

fn compare(name: &str, background: &RgbImage, img: &RgbImage) {
    let path = snapshot_path(name);
    if std::env::var_os("SVM_UPDATE_SNAPSHOTS").is_some() {
        img.save(&path).unwrap();
        eprintln!("wrote {}", path.display());
        return;
    }
    let reference = image::open(&path)
        .unwrap_or_else(|e| {
            panic!(
                "{}: {e}; run with SVM_UPDATE_SNAPSHOTS=1 to create it",
                path.display()
            )
        })
        .to_rgb8();
    assert_eq!(reference.dimensions(), img.dimensions(), "{name}: size");
    let mut sum = 0u64;
    let mut bad = 0usize;
    let mut n = 0usize;
    for ((a, b), bg) in img
        .pixels()
        .zip(reference.pixels())
        .zip(background.pixels())
    {
        if a == bg && b == bg {
            continue;
        }
        n += 1;
        let d = (0..3).map(|k| a.0[k].abs_diff(b.0[k])).max().unwrap_or(0);
        sum += (0..3)
            .map(|k| u64::from(a.0[k].abs_diff(b.0[k])))
            .sum::<u64>();
        if d > BAD_PIXEL_LEVELS {
            bad += 1;
        }
    }
    assert!(n > 100, "{name}: only {n} pixels rendered");
    let mean = sum as f64 / (3 * n) as f64;
    let frac = bad as f64 / n as f64;
    if mean > MAX_MEAN_ERROR || frac > MAX_BAD_FRACTION {
        let fail = std::env::temp_dir().join(format!("{name}.actual.png"));
        let _ = img.save(&fail);
        panic!(
            "{name}: mean error {mean:.3} (max {MAX_MEAN_ERROR}), bad pixels {:.3} % (max {:.3} %); actual image in {}",
            100.0 * frac,
            100.0 * MAX_BAD_FRACTION,
            fail.display()
        );
    }
}

#[test]
fn snapshot_chair_default_light() {
    let (w, h) = (480, 320);
    let f = focal_from_vfov(50f64.to_radians(), f64::from(h)).unwrap();
    let cam = Camera::new(f64::from(w), f64::from(h), f, 8f64.to_radians(), 0.0, 1.6).unwrap();
    let img = photo(&cam);
    let r = renderer();
    let gpu = r.upload(&chair()).unwrap();
    let model = Mat4::from_rotation_translation(
        Quat::from_rotation_y(35f32.to_radians()),
        Vec3::new(-0.3, 0.0, -3.5),
    );
    let lighting = Lighting {
        ambient: ambient_from_photo(&img),
        ..Default::default()
    };
    let frame = r
        .render(&cam, &[Instance { prop: &gpu, model }], &lighting)
        .unwrap();
    compare(
        "chair_default_light",
        &img,
        &composite(&img, &frame).unwrap(),
    );
}

#[test]
fn snapshot_two_props_roll_low_sun() {
    let (w, h) = (480, 320);
    let f = focal_from_vfov(65f64.to_radians(), f64::from(h)).unwrap();
    let cam = Camera::new(
        f64::from(w),
        f64::from(h),
        f,
        15f64.to_radians(),
        6f64.to_radians(),
        2.2,
    )
    .unwrap();
    let img = photo(&cam);
    let r = renderer();
    let crate_prop = r
        .upload(&box_prop(
            Vec3::new(-0.3, 0.0, -0.3),
            Vec3::new(0.3, 0.6, 0.3),
            [0.2, 0.35, 0.7, 1.0],
        ))
        .unwrap();
    let chair_prop = r.upload(&chair()).unwrap();
    let instances = [
        Instance {
            prop: &crate_prop,
            model: Mat4::from_rotation_translation(
                Quat::from_rotation_y(0.4),
                Vec3::new(1.0, 0.0, -6.0),
            ),
        },
        Instance {
            prop: &chair_prop,
            model: Mat4::from_rotation_translation(
                Quat::from_rotation_y(-0.6),
                Vec3::new(-0.8, 0.0, -5.0),
            ),
        },
    ];
    let lighting = Lighting {
        sun_elevation: 25f64.to_radians(),
        sun_azimuth: (-120f64).to_radians(),
        softness: 0.8,
        ..Default::default()
    };
    let frame = r.render(&cam, &instances, &lighting).unwrap();
    compare(
        "two_props_roll_low_sun",
        &img,
        &composite(&img, &frame).unwrap(),
    );
}

/// Std (luma, 8-bit) of the difference of two composites over the prop's fully opaque inside.
fn difference_std(a: &RgbImage, b: &RgbImage, frame: &svm_insert::render::Frame) -> f64 {
    let luma = |img: &RgbImage, x: u32, y: u32| {
        let p = img.get_pixel(x, y).0;
        0.2126 * f64::from(p[0]) + 0.7152 * f64::from(p[1]) + 0.0722 * f64::from(p[2])
    };
    let (mut s, mut s2, mut n) = (0.0f64, 0.0f64, 0.0f64);
    let r = frame.rect;
    for y in r.y..r.y + r.height {
        for x in r.x..r.x + r.width {
            if frame.prop_at(x, y)[3] < 0.999 {
                continue;
            }
            let d = luma(a, x, y) - luma(b, x, y);
            s += d;
            s2 += d * d;
            n += 1.0;
        }
    }
    assert!(n > 1000.0, "only {n} prop pixels");
    (s2 / n - (s / n).powi(2)).max(0.0).sqrt()
}

#[test]
fn snapshot_textured_chair_glb() {
    // The shipped chair (issue 17: an oak texture generated by examples/make_props.rs), close up:
    // its grain shows — against the same chair with its texture replaced by the texture's mean
    // colour, the chair's pixels vary by the grain — and the render matches the snapshot.
    let (w, h) = (480, 320);
    let f = focal_from_vfov(50f64.to_radians(), f64::from(h)).unwrap();
    let cam = Camera::new(f64::from(w), f64::from(h), f, 12f64.to_radians(), 0.0, 1.6).unwrap();
    let img = photo(&cam);
    let r = renderer();
    let chair_path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("assets/props/chair.glb");
    let textured = svm_insert::prop::Prop::load(&chair_path).unwrap();
    assert!(textured.primitives.iter().all(|p| p.texture.is_some()));
    let mut flat = textured.clone();
    for p in &mut flat.primitives {
        let t = p.texture.take().unwrap();
        let n = (t.width * t.height) as f64;
        let mean = |k: usize| {
            t.rgba8
                .chunks_exact(4)
                .map(|c| f64::from(svm_insert::color::srgb_to_linear(f32::from(c[k]) / 255.0)))
                .sum::<f64>()
                / n
        };
        p.base_color = [mean(0) as f32, mean(1) as f32, mean(2) as f32, 1.0];
    }
    let model = Mat4::from_rotation_translation(
        Quat::from_rotation_y(30f32.to_radians()),
        Vec3::new(0.0, 0.0, -2.4),
    );
    let lighting = Lighting {
        ambient: ambient_from_photo(&img),
        ..Default::default()
    };
    let render = |prop: &svm_insert::prop::Prop| {
        let gpu = r.upload(prop).unwrap();
        let frame = r
            .render(&cam, &[Instance { prop: &gpu, model }], &lighting)
            .unwrap();
        (composite(&img, &frame).unwrap(), frame)
    };
    let (out, frame) = render(&textured);
    let (plain, _) = render(&flat);
    // The same geometry and light: what differs is the texture's grain.
    let grain = difference_std(&out, &plain, &frame);
    println!("texture detail over the chair: std {grain:.2} levels");
    assert!(grain > 4.0, "{grain}");
    compare("chair_textured_glb", &img, &out);
}
