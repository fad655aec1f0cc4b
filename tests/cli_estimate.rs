//! End-to-end tests of `svm-insert estimate`: a synthetic photo whose people were projected with a
//! known camera, the JSON schema, and bad inputs.

use std::path::{Path, PathBuf};

use glam::DVec3;
use svm_insert::camera::{focal_from_vfov, Camera};

mod common;
use common::{assert_ok, assert_ok_for, bin, root, scratch};

fn write_photo(dir: &Path, w: u32, h: u32) -> PathBuf {
    let p = dir.join("photo.png");
    image::RgbImage::from_pixel(w, h, image::Rgb([90, 100, 110]))
        .save(&p)
        .unwrap();
    p
}

/// People at several depths projected with a known camera (1.70 m tall, on the ground).
fn write_objects(dir: &Path, cam: &Camera) -> PathBuf {
    let mut items = Vec::new();
    for (x, z) in [(-1.5, 5.0), (1.0, 8.0), (2.5, 12.0), (-3.0, 18.0)] {
        let foot = cam.project(DVec3::new(x, 0.0, -z)).unwrap();
        let head = cam.project(DVec3::new(x, 1.7, -z)).unwrap();
        let w = 0.2 * (foot.y - head.y);
        items.push(serde_json::json!({
            "class": "person",
            "bbox": [foot.x - w, head.y, foot.x + w, foot.y],
            "score": 0.9
        }));
    }
    let p = dir.join("objects.json");
    std::fs::write(&p, serde_json::to_string(&items).unwrap()).unwrap();
    p
}

#[test]
fn estimate_json_follows_the_schema_and_recovers_the_camera() {
    let dir = scratch("schema");
    let f = focal_from_vfov(55f64.to_radians(), 720.0).unwrap();
    let cam = Camera::new(1280.0, 720.0, f, 6f64.to_radians(), 0.0, 2.2).unwrap();
    let photo = write_photo(&dir, 1280, 720);
    let objects = write_objects(&dir, &cam);
    let out = dir.join("est.json");
    let horizon_y = cam.horizon_row();
    let st = bin()
        .args(["estimate"])
        .arg(&photo)
        .arg("--objects")
        .arg(&objects)
        .args([
            "--vfov",
            "55",
            "--horizon-y",
            &horizon_y.to_string(),
            "--json",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert_ok(&st);
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(v["schema"], "svm-insert/estimate@1");
    assert_eq!(v["image"]["width"], 1280);
    assert_eq!(v["image"]["height"], 720);
    let c = &v["camera"];
    for key in [
        "focal_px",
        "vfov_deg",
        "pitch_deg",
        "roll_deg",
        "height_m",
        "height_sigma_m",
    ] {
        assert!(c[key].is_number(), "camera.{key}");
    }
    assert!(c["principal_point_px"].as_array().unwrap().len() == 2);
    assert!((c["vfov_deg"].as_f64().unwrap() - 55.0).abs() < 1e-6);
    assert!((c["pitch_deg"].as_f64().unwrap() - 6.0).abs() < 1e-6);
    assert!((c["horizon"]["y_at_left_px"].as_f64().unwrap() - horizon_y).abs() < 1e-6);
    assert!((c["horizon"]["y_at_right_px"].as_f64().unwrap() - horizon_y).abs() < 1e-6);
    assert!(
        (c["height_m"].as_f64().unwrap() - 2.2).abs() < 0.03,
        "{}",
        c["height_m"]
    );
    assert_eq!(c["sources"]["horizon"], "user");
    assert_eq!(c["sources"]["focal"], "user");
    assert_eq!(c["sources"]["height"], "objects");
    // A horizon the user gave is the level horizon too.
    assert!(
        (c["level"]["pitch_deg"].as_f64().unwrap() - 6.0).abs() < 1e-6,
        "{c}"
    );
    assert!((c["level"]["horizon"]["y_at_left_px"].as_f64().unwrap() - horizon_y).abs() < 1e-6);
    let objs = v["objects"].as_array().unwrap();
    assert_eq!(objs.len(), 4);
    for o in objs {
        assert_eq!(o["class"], "person");
        assert_eq!(o["bbox_px"].as_array().unwrap().len(), 4);
        assert_eq!(o["inlier"], true);
        assert!((o["height_m"].as_f64().unwrap() - 1.7).abs() < 0.03);
        assert!(o["height_sigma_m"].as_f64().unwrap() > 0.0);
        let top = o["bbox_px"][1].as_f64().unwrap();
        assert!((o["reprojected_top_px"].as_f64().unwrap() - top).abs() < 2.0);
        assert_eq!(o["score"], 0.9);
    }

    // Standard output and the pitch form give the same camera.
    let st = bin()
        .arg("estimate")
        .arg(&photo)
        .arg("--objects")
        .arg(&objects)
        .args(["--focal-px", &f.to_string(), "--pitch", "6", "--json", "-"])
        .output()
        .unwrap();
    assert!(st.status.success());
    let w: serde_json::Value = serde_json::from_slice(&st.stdout).unwrap();
    assert!(
        (w["camera"]["height_m"].as_f64().unwrap() - c["height_m"].as_f64().unwrap()).abs() < 1e-6
    );
}

#[test]
fn horizon_unknown_is_estimated_from_the_people() {
    let dir = scratch("nohorizon");
    let f = focal_from_vfov(55f64.to_radians(), 720.0).unwrap();
    let cam = Camera::new(1280.0, 720.0, f, 10f64.to_radians(), 0.0, 3.0).unwrap();
    let photo = write_photo(&dir, 1280, 720);
    let objects = write_objects(&dir, &cam);
    let st = bin()
        .arg("estimate")
        .arg(&photo)
        .arg("--objects")
        .arg(&objects)
        .args(["--vfov", "55", "--json", "-"])
        .output()
        .unwrap();
    assert_ok(&st);
    let v: serde_json::Value = serde_json::from_slice(&st.stdout).unwrap();
    assert_eq!(v["camera"]["sources"]["horizon"], "objects");
    // The people also refined the measured roll.
    assert_eq!(v["camera"]["sources"]["roll"], "objects", "{v}");
    assert!((v["camera"]["pitch_deg"].as_f64().unwrap() - 10.0).abs() < 1.0);
    assert!((v["camera"]["height_m"].as_f64().unwrap() - 3.0).abs() < 0.15);
    // A blank photo has no lines: the level follows the people's ground, widened by the slope.
    let level = &v["camera"]["level"];
    assert!(
        (level["pitch_deg"].as_f64().unwrap() - 10.0).abs() < 1.5,
        "{level}"
    );
    assert!(
        level["pitch_sigma_deg"].as_f64().unwrap()
            > v["camera"]["pitch_sigma_deg"].as_f64().unwrap(),
        "{v}"
    );
}

#[test]
fn coco_objects_are_read() {
    let dir = scratch("coco");
    let photo = write_photo(&dir, 640, 480);
    let coco = dir.join("coco.json");
    std::fs::write(
        &coco,
        r#"{"annotations":[{"bbox":[100,150,40,150],"category_id":1},{"bbox":[300,200,20,60],"category_id":1},{"bbox":[10,10,5,5],"category_id":44}]}"#,
    )
    .unwrap();
    let st = bin()
        .arg("estimate")
        .arg(&photo)
        .arg("--objects")
        .arg(&coco)
        .args(["--json", "-"])
        .output()
        .unwrap();
    assert_ok(&st);
    let v: serde_json::Value = serde_json::from_slice(&st.stdout).unwrap();
    assert_eq!(v["objects"].as_array().unwrap().len(), 2);
    assert_eq!(v["objects"][0]["bbox_px"][2], 140.0);
}

#[test]
fn bad_inputs_exit_2_with_one_line() {
    let dir = scratch("estimate-bad");
    let photo = write_photo(&dir, 640, 480);
    let good = dir.join("o.json");
    std::fs::write(&good, r#"[{"class":"person","bbox":[100,150,140,300]}]"#).unwrap();
    let text_jpg = dir.join("text.jpg");
    std::fs::write(&text_jpg, "hello, I am not a photo").unwrap();
    let empty = dir.join("empty.png");
    std::fs::write(&empty, "").unwrap();
    let truncated = dir.join("truncated.jpg");
    {
        let mut jpg = Vec::new();
        image::RgbImage::from_pixel(640, 480, image::Rgb([100, 120, 140]))
            .write_to(
                &mut std::io::Cursor::new(&mut jpg),
                image::ImageFormat::Jpeg,
            )
            .unwrap();
        std::fs::write(&truncated, &jpg[..jpg.len() / 3]).unwrap();
    }
    let broken = dir.join("broken.json");
    std::fs::write(&broken, "[{\"class\": ").unwrap();
    let outside = dir.join("outside.json");
    std::fs::write(
        &outside,
        r#"[{"class":"person","bbox":[100,150,140,3000]}]"#,
    )
    .unwrap();
    let p = |x: &Path| x.to_str().unwrap().to_owned();
    let cases: Vec<(Vec<String>, &str)> = vec![
        (
            vec![p(&dir.join("missing.png")), "--objects".into(), p(&good)],
            "missing.png",
        ),
        (vec![p(&empty), "--objects".into(), p(&good)], "empty"),
        (vec![p(&text_jpg), "--objects".into(), p(&good)], "text.jpg"),
        (
            vec![p(&truncated), "--objects".into(), p(&good)],
            "truncated.jpg",
        ),
        (
            vec![p(&photo), "--objects".into(), p(&broken)],
            "broken.json",
        ),
        (vec![p(&photo), "--objects".into(), p(&outside)], "outside"),
        (
            vec![p(&photo), "--detector".into(), p(&dir.join("missing.pt"))],
            "missing.pt",
        ),
        (
            vec![p(&photo), "--precision".into(), "f16".into()],
            "expected auto, f32 or bf16",
        ),
        (
            vec![
                p(&photo),
                "--objects".into(),
                p(&good),
                "--camera-height".into(),
                "-3".into(),
            ],
            "camera-height",
        ),
        (
            vec![
                p(&photo),
                "--objects".into(),
                p(&good),
                "--camera-height".into(),
                "NaN".into(),
            ],
            "camera-height",
        ),
        (
            vec![
                p(&photo),
                "--objects".into(),
                p(&good),
                "--vfov".into(),
                "200".into(),
            ],
            "vfov",
        ),
        (
            vec![
                p(&photo),
                "--objects".into(),
                p(&good),
                "--pitch".into(),
                "95".into(),
            ],
            "pitch",
        ),
        (
            vec![
                p(&photo),
                "--objects".into(),
                p(&good),
                "--max-pixels".into(),
                "1000".into(),
            ],
            "limit",
        ),
    ];
    for (args, needle) in cases {
        let st = bin().arg("estimate").args(&args).output().unwrap();
        let err = String::from_utf8_lossy(&st.stderr);
        assert_eq!(st.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(!err.contains("panicked"));
    }
    // --json never overwrites the photo.
    let st = bin()
        .arg("estimate")
        .arg(&photo)
        .arg("--objects")
        .arg(&good)
        .arg("--json")
        .arg(&photo)
        .output()
        .unwrap();
    assert_eq!(st.status.code(), Some(2));
    assert!(image::open(&photo).is_ok());
}

#[test]
fn unusual_pixel_formats_work() {
    let dir = scratch("formats");
    let objects = dir.join("o.json");
    std::fs::write(&objects, r#"[{"class":"person","bbox":[100,150,140,300]},{"class":"person","bbox":[300,200,320,260]}]"#).unwrap();
    let (w, h) = (640, 480);
    let imgs: Vec<(&str, image::DynamicImage)> = vec![
        (
            "grey.png",
            image::DynamicImage::ImageLuma8(image::GrayImage::from_pixel(w, h, image::Luma([90]))),
        ),
        (
            "grey16.png",
            image::DynamicImage::ImageLuma16(image::ImageBuffer::from_pixel(
                w,
                h,
                image::Luma([30000u16]),
            )),
        ),
        (
            "rgb16.png",
            image::DynamicImage::ImageRgb16(image::ImageBuffer::from_pixel(
                w,
                h,
                image::Rgb([1000u16, 20000, 40000]),
            )),
        ),
        (
            "alpha.png",
            image::DynamicImage::ImageRgba8(image::RgbaImage::from_pixel(
                w,
                h,
                image::Rgba([10, 20, 30, 128]),
            )),
        ),
        (
            "grey.jpg",
            image::DynamicImage::ImageLuma8(image::GrayImage::from_pixel(w, h, image::Luma([90]))),
        ),
    ];
    for (name, img) in imgs {
        let path = dir.join(name);
        img.save(&path).unwrap();
        let st = bin()
            .arg("estimate")
            .arg(&path)
            .arg("--objects")
            .arg(&objects)
            .args(["--json", "-"])
            .output()
            .unwrap();
        assert_ok_for(name, &st);
        let v: serde_json::Value = serde_json::from_slice(&st.stdout).unwrap();
        assert_eq!(v["image"]["width"], 640, "{name}");
    }
}

#[test]
fn learned_methods_from_the_command_line() {
    let dir = scratch("learned");
    let f = focal_from_vfov(55f64.to_radians(), 720.0).unwrap();
    let cam = Camera::new(1280.0, 720.0, f, 6f64.to_radians(), 0.0, 2.2).unwrap();
    let photo = write_photo(&dir, 1280, 720);
    let objects = write_objects(&dir, &cam);
    for method in ["learned", "learned-l1"] {
        let st = bin()
            .arg("estimate")
            .arg(&photo)
            .arg("--objects")
            .arg(&objects)
            .args([
                "--vfov", "55", "--pitch", "6", "--method", method, "--json", "-",
            ])
            .output()
            .unwrap();
        assert_ok_for(method, &st);
        let v: serde_json::Value = serde_json::from_slice(&st.stdout).unwrap();
        let c = &v["camera"];
        assert_eq!(c["method"], method);
        let h = c["height_m"].as_f64().unwrap();
        assert!((h - 2.2).abs() < 0.15, "{method}: {h}");
        assert_eq!(c["sources"]["height"], "objects");
    }
    let st = bin()
        .arg("estimate")
        .arg(&photo)
        .args(["--objects"])
        .arg(&objects)
        .args(["--method", "scalenet"])
        .output()
        .unwrap();
    assert_eq!(st.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&st.stderr).contains("learned-l1"));
}

#[test]
fn train_scale_writes_loadable_weights_and_refuses_to_overwrite() {
    let dir = scratch("train");
    let out = dir.join("net.safetensors");
    let run = |force: bool| {
        let mut c = bin();
        c.args([
            "train-scale",
            "--steps",
            "3",
            "--batch",
            "4",
            "--seed",
            "2",
            "-o",
        ])
        .arg(&out);
        if force {
            c.arg("--force");
        }
        c.output().unwrap()
    };
    let st = run(false);
    assert_ok(&st);
    let net = svm_insert::estimate::learned::ScaleNet::load(&out).unwrap();
    assert_eq!(net.provenance.get("seed").map(String::as_str), Some("2"));
    assert!(net.provenance["command"].contains("train-scale --seed 2 --steps 3"));
    let st = run(false);
    assert_eq!(st.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&st.stderr).contains("--force"));
    assert!(run(true).status.success());
}

/// A `w`×`h` palette (indexed, 8-bit) PNG with a transparency chunk: left half palette entry 0
/// (red), right half entry 1 (blue, half transparent).
fn palette_png(w: u32, h: u32) -> Vec<u8> {
    let mut bytes = Vec::new();
    let mut enc = png::Encoder::new(&mut bytes, w, h);
    enc.set_color(png::ColorType::Indexed);
    enc.set_depth(png::BitDepth::Eight);
    enc.set_palette(vec![255, 0, 0, 0, 0, 255]);
    enc.set_trns(vec![255, 128]);
    let mut writer = enc.write_header().unwrap();
    let data: Vec<u8> = (0..h)
        .flat_map(|_| (0..w).map(move |x| u8::from(x >= w / 2)))
        .collect();
    writer.write_image_data(&data).unwrap();
    writer.finish().unwrap();
    bytes
}

#[test]
fn palette_cmyk_grey_alpha_and_rgba16_photos_work_through_estimate_and_insert() {
    let dir = scratch("formats-2");
    let (w, h) = (320u32, 240u32);
    let objects = dir.join("o.json");
    std::fs::write(
        &objects,
        r#"[{"class":"person","bbox":[50,75,70,150]},{"class":"person","bbox":[150,100,160,130]}]"#,
    )
    .unwrap();
    // A CMYK JPEG as Photoshop writes it (Adobe APP14 marker, inverted CMYK): left half red,
    // right half blue, bottom 40 rows green; made by assets/test/formats/README.md's command.
    let cmyk = root().join("assets/test/formats/cmyk.jpg");
    let palette = dir.join("palette.png");
    std::fs::write(&palette, palette_png(w, h)).unwrap();
    let grey_alpha = dir.join("grey-alpha.png");
    image::DynamicImage::ImageLumaA8(image::ImageBuffer::from_pixel(
        w,
        h,
        image::LumaA([90u8, 200]),
    ))
    .save(&grey_alpha)
    .unwrap();
    let rgba16 = dir.join("rgba16.png");
    image::DynamicImage::ImageRgba16(image::ImageBuffer::from_pixel(
        w,
        h,
        image::Rgba([1000u16, 20000, 40000, 50000]),
    ))
    .save(&rgba16)
    .unwrap();

    // The pixels come out as 8-bit RGB with the right colours (CMYK not inverted, palette
    // entries looked up).
    let near = |a: [u8; 3], b: [u8; 3]| a.iter().zip(b).all(|(&x, y)| x.abs_diff(y) <= 40);
    let px = |path: &Path, x: u32, y: u32| {
        let img = svm_insert::io::load_rgb(path, 100_000_000).unwrap();
        assert_eq!(img.dimensions(), (w, h), "{}", path.display());
        img.get_pixel(x, y).0
    };
    for (path, x, y, want) in [
        (&cmyk, 40, 100, [255, 0, 0]),
        (&cmyk, 280, 100, [0, 0, 255]),
        (&cmyk, 160, 230, [0, 255, 0]),
        (&palette, 40, 100, [255, 0, 0]),
        (&palette, 280, 100, [0, 0, 255]),
        (&grey_alpha, 10, 10, [90, 90, 90]),
        (&rgba16, 10, 10, [4, 78, 156]),
    ] {
        let got = px(path, x, y);
        assert!(
            near(got, want),
            "{} at ({x}, {y}): {got:?}, want {want:?}",
            path.display()
        );
    }

    for photo in [&cmyk, &palette, &grey_alpha, &rgba16] {
        let st = bin()
            .arg("estimate")
            .arg(photo)
            .arg("--objects")
            .arg(&objects)
            .args(["--json", "-"])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&st.stderr);
        assert!(st.status.success(), "{}: {err}", photo.display());
        let v: serde_json::Value = serde_json::from_slice(&st.stdout).unwrap();
        assert_eq!(v["image"]["width"], w, "{}", photo.display());

        // The main command composites over it and writes an RGB image of the same size.
        let out = dir.join(format!(
            "{}.svm.png",
            photo.file_stem().unwrap().to_string_lossy()
        ));
        let st = bin()
            .arg(photo)
            .arg("--objects")
            .arg(&objects)
            .arg("--prop")
            .arg(root().join("assets/props/chair.glb"))
            .args(["--height", "1.0", "-o"])
            .arg(&out)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&st.stderr);
        assert!(st.status.success(), "{}: {err}", photo.display());
        let img = image::open(&out).unwrap();
        assert_eq!((img.width(), img.height()), (w, h), "{}", out.display());
    }
}

/// A crop that kept its capture's EXIF (26 mm for a 4032 × 3024 frame, on a 640 × 640 photo):
/// its focal is not used, and one warning line says why and what to pass.
#[test]
fn a_crop_with_its_captures_exif_is_warned_about() {
    let dir = scratch("stale-exif");
    let photo = dir.join("crop.jpg");
    let grey = image::DynamicImage::ImageLuma8(image::GrayImage::from_fn(640, 640, |x, y| {
        image::Luma([((x / 40 + y / 40) % 2 * 120 + 60) as u8])
    }));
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
    let empty = dir.join("empty.json");
    std::fs::write(&empty, "[]").unwrap();
    for ((w, h), warned) in [((4032, 3024), true), ((640, 640), false)] {
        std::fs::write(&photo, common::jpeg_with_exif(&grey, Some(exif(w, h)))).unwrap();
        let st = bin()
            .arg("estimate")
            .arg(&photo)
            .arg("--objects")
            .arg(&empty)
            .args(["--camera-height", "1.6", "--json", "-"])
            .output()
            .unwrap();
        assert_ok(&st);
        let err = String::from_utf8_lossy(&st.stderr);
        let warnings: Vec<&str> = err.lines().filter(|l| l.starts_with("warning:")).collect();
        let v: serde_json::Value = serde_json::from_slice(&st.stdout).unwrap();
        if warned {
            assert_eq!(warnings.len(), 1, "{err}");
            assert!(warnings[0].contains("4032×3024 frame"), "{err}");
            assert!(warnings[0].contains("--focal-35mm"), "{err}");
            assert_ne!(v["camera"]["sources"]["focal"], "exif", "{v}");
        } else {
            assert!(warnings.is_empty(), "{err}");
            assert_eq!(v["camera"]["sources"]["focal"], "exif", "{v}");
        }
    }
}

/// Issue 14: a photo without a usable reference still gets a camera: the measured (here: given)
/// angles, the height from the eye-level prior, `sources.height = "prior"`, a one-line warning, exit 0.
#[test]
fn a_photo_without_references_gets_the_prior_camera() {
    let dir = scratch("noref");
    let photo = write_photo(&dir, 640, 480);
    let nobody = dir.join("nobody.json");
    // A person cut by the frame's bottom edge is no reference.
    std::fs::write(
        &nobody,
        r#"[{"class": "person", "bbox": [100, 200, 140, 480], "usable": false}]"#,
    )
    .unwrap();
    let st = bin()
        .arg("estimate")
        .arg(&photo)
        .arg("--objects")
        .arg(&nobody)
        .args(["--vfov", "50", "--json", "-"])
        .output()
        .unwrap();
    assert_ok(&st);
    let err = String::from_utf8_lossy(&st.stderr);
    let warnings: Vec<&str> = err.lines().filter(|l| l.starts_with("warning:")).collect();
    assert_eq!(warnings.len(), 1, "{err}");
    assert!(warnings[0].contains("--camera-height"), "{err}");
    let v: serde_json::Value = serde_json::from_slice(&st.stdout).unwrap();
    assert_eq!(v["camera"]["sources"]["height"], "prior", "{v}");
    assert_ne!(v["camera"]["sources"]["roll"], "objects", "{v}");
    let h = v["camera"]["height_m"].as_f64().unwrap();
    assert!((h - 1.6).abs() < 0.01, "{h}");
    assert!(v["camera"]["height_sigma_m"].as_f64().unwrap() > 0.5);
    assert_eq!(v["camera"]["sources"]["focal"], "user");
    // An empty list of objects is fine too, and `--camera-height` still wins.
    let empty = dir.join("empty.json");
    std::fs::write(&empty, "[]").unwrap();
    let st = bin()
        .arg("estimate")
        .arg(&photo)
        .arg("--objects")
        .arg(&empty)
        .args(["--camera-height", "2.5", "--json", "-"])
        .output()
        .unwrap();
    assert_ok(&st);
    let v: serde_json::Value = serde_json::from_slice(&st.stdout).unwrap();
    assert_eq!(v["camera"]["sources"]["height"], "user");
    assert_eq!(v["camera"]["height_m"].as_f64().unwrap(), 2.5);
    assert!(!String::from_utf8_lossy(&st.stderr).contains("warning:"));
}

/// Issue 14: `auto` runs the method the README names (map), horizon given or not.
#[test]
fn auto_runs_map() {
    let dir = scratch("auto");
    let f = focal_from_vfov(55f64.to_radians(), 720.0).unwrap();
    let cam = Camera::new(1280.0, 720.0, f, 6f64.to_radians(), 0.0, 2.2).unwrap();
    let photo = write_photo(&dir, 1280, 720);
    let objects = write_objects(&dir, &cam);
    for extra in [
        vec![],
        vec!["--horizon-y".to_owned(), cam.horizon_row().to_string()],
    ] {
        let st = bin()
            .arg("estimate")
            .arg(&photo)
            .arg("--objects")
            .arg(&objects)
            .args(&extra)
            .args(["--json", "-"])
            .output()
            .unwrap();
        assert_ok(&st);
        let v: serde_json::Value = serde_json::from_slice(&st.stdout).unwrap();
        assert_eq!(v["camera"]["method"], "map", "{extra:?}");
    }
}
