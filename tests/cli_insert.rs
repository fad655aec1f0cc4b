//! End-to-end tests of the main command on the shipped demo photo and props (lavapipe in CI).

use std::path::{Path, PathBuf};

mod common;
use common::{assert_ok, bin, root, scratch};

fn demo() -> (PathBuf, PathBuf) {
    (
        root().join("assets/demo/vtest.jpg"),
        root().join("assets/demo/vtest.objects.json"),
    )
}

/// The main command on `photo` with `objects`, the shipped chair and output `out`; callers add
/// the rest.
fn chair(photo: &Path, objects: &Path, out: &Path) -> std::process::Command {
    let mut cmd = bin();
    cmd.arg(photo)
        .arg("--objects")
        .arg(objects)
        .arg("--prop")
        .arg(root().join("assets/props/chair.glb"))
        .arg("-o")
        .arg(out);
    cmd
}

#[test]
fn demo_composite_changes_only_pixels_near_people() {
    let dir = scratch("demo");
    let (photo, objects) = demo();
    let out = dir.join("out.png");
    let layers = dir.join("layers");
    let overlay = dir.join("overlay.png");
    let st = chair(&photo, &objects, &out)
        .args(["--height", "1.0"])
        .arg("--layers")
        .arg(&layers)
        .arg("--overlay")
        .arg(&overlay)
        .output()
        .unwrap();
    assert_ok(&st);
    // The summary is a result: standard output, like `estimate` and `detect`.
    let stdout = String::from_utf8_lossy(&st.stdout);
    assert!(stdout.contains("placed"), "{stdout}");
    let input = image::open(&photo).unwrap().to_rgb8();
    let result = image::open(&out).unwrap().to_rgb8();
    assert_eq!(input.dimensions(), result.dimensions());
    // The chairs stand on the plaza between the people (rows ~180–380 of the demo), not in the
    // sky or on the lawn at the bottom.
    let changed: Vec<(u32, u32)> = input
        .enumerate_pixels()
        .filter(|(x, y, p)| *p != result.get_pixel(*x, *y))
        .map(|(x, y, _)| (x, y))
        .collect();
    assert!(changed.len() > 500, "only {} pixels changed", changed.len());
    assert!(changed.iter().all(|&(_, y)| (150..420).contains(&y)));
    // Layers and the camera JSON are written.
    let prop = image::open(layers.join("prop.png")).unwrap().to_rgba8();
    assert!(prop.pixels().any(|p| p.0[3] == 255));
    assert!(image::open(layers.join("shadow.png")).is_ok());
    let cam: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(layers.join("camera.json")).unwrap())
            .unwrap();
    assert_eq!(cam["schema"], "svm-insert/estimate@1");
    assert!(image::open(&overlay).is_ok());

    // A second run refuses to overwrite without --force, and leaves the file alone.
    let before = std::fs::read(&out).unwrap();
    let st = chair(&photo, &objects, &out).output().unwrap();
    assert_eq!(st.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&st.stderr).contains("--force"));
    assert_eq!(std::fs::read(&out).unwrap(), before);
}

#[test]
fn glb_and_obj_chairs_composite_alike() {
    let dir = scratch("glbobj");
    let (photo, objects) = demo();
    let mut outs = Vec::new();
    for prop in ["chair.glb", "chair.obj"] {
        let out = dir.join(format!("{prop}.png"));
        let st = bin()
            .arg(&photo)
            .arg("--objects")
            .arg(&objects)
            .arg("--prop")
            .arg(root().join("assets/props").join(prop))
            .args(["--height", "1.0", "--place", "largest", "-o"])
            .arg(&out)
            .output()
            .unwrap();
        assert_ok(&st);
        outs.push(image::open(&out).unwrap().to_rgb8());
    }
    let (a, b) = (&outs[0], &outs[1]);
    let mut sum = 0.0;
    let mut max = 0u8;
    for (p, q) in a.pixels().zip(b.pixels()) {
        for k in 0..3 {
            let d = p.0[k].abs_diff(q.0[k]);
            sum += f64::from(d);
            max = max.max(d);
        }
    }
    let mean = sum / (3.0 * f64::from(a.width() * a.height()));
    assert!(mean < 0.05, "mean abs difference {mean}");
    assert!(max < 40, "max abs difference {max}");
}

#[test]
fn bad_inputs_fail_cleanly() {
    let dir = scratch("bad");
    let (photo, objects) = demo();
    let chair = root().join("assets/props/chair.glb");
    let broken_prop = dir.join("broken.glb");
    std::fs::write(&broken_prop, b"glTF but not really").unwrap();
    let nobody = dir.join("nobody.json");
    std::fs::write(&nobody, "[]").unwrap();
    let out = dir.join("out.png");
    let p = |x: &Path| x.to_str().unwrap().to_owned();
    let base = |prop: &Path, objs: &Path| {
        vec![
            p(&photo),
            "--objects".into(),
            p(objs),
            "--prop".into(),
            p(prop),
            "-o".into(),
            p(&out),
        ]
    };
    let mut cases: Vec<(Vec<String>, &str)> = vec![
        (base(&broken_prop, &objects), "broken.glb"),
        (base(&dir.join("missing.obj"), &objects), "missing.obj"),
        (base(&chair, &nobody), "no usable person"),
    ];
    let mut c = base(&chair, &objects);
    c.extend(["--height".into(), "-1".into()]);
    cases.push((c, "height"));
    let mut c = base(&chair, &objects);
    c.extend(["--height".into(), "NaN".into()]);
    cases.push((c, "height"));
    // A ground point above the horizon (given, so that the case does not depend on the
    // calibration).
    let mut c = base(&chair, &objects);
    c.extend([
        "--at".into(),
        "100,10".into(),
        "--horizon-y".into(),
        "300".into(),
    ]);
    cases.push((c, "horizon"));
    let mut c = base(&chair, &objects);
    c.extend(["--sun-elevation".into(), "120".into()]);
    cases.push((c, "sun-elevation"));
    // No usable person, but a camera height: the same message, naming --at.
    let mut c = base(&chair, &nobody);
    c.extend([
        "--camera-height".into(),
        "4".into(),
        "--pitch".into(),
        "20".into(),
    ]);
    cases.push((c, "--at"));
    for (args, needle) in cases {
        let st = bin().args(&args).output().unwrap();
        let err = String::from_utf8_lossy(&st.stderr);
        assert_eq!(st.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
        assert!(!out.exists(), "{args:?} left an output");
    }
    // Never overwrite the input photo, even with --force.
    let copy = dir.join("photo.jpg");
    std::fs::copy(&photo, &copy).unwrap();
    let before = std::fs::read(&copy).unwrap();
    let st = bin()
        .arg(&copy)
        .arg("--objects")
        .arg(&objects)
        .arg("--prop")
        .arg(&chair)
        .arg("-o")
        .arg(&copy)
        .arg("--force")
        .output()
        .unwrap();
    assert_eq!(st.status.code(), Some(2));
    assert_eq!(std::fs::read(&copy).unwrap(), before);
}

#[test]
fn detect_command_and_automatic_detection() {
    let dir = scratch("detect");
    let (photo, _) = demo();
    let st = bin()
        .arg("detect")
        .arg(&photo)
        .args(["--json", "-"])
        .output()
        .unwrap();
    assert_ok(&st);
    let v: serde_json::Value = serde_json::from_slice(&st.stdout).unwrap();
    assert_eq!(v["schema"], "svm-insert/detect@1");
    assert_eq!(v["image"]["width"], 768);
    let objs = v["objects"].as_array().unwrap();
    let usable_people = objs
        .iter()
        .filter(|o| o["class"] == "person" && o["usable"] == true)
        .count();
    assert!(usable_people >= 4, "{usable_people} usable people");
    for o in objs {
        assert_eq!(o["bbox_px"].as_array().unwrap().len(), 4);
        assert!(o["reason"].is_string());
        assert!(o["keypoints"].is_null() || o["keypoints"].as_array().unwrap().len() == 17);
    }
    // The main command with no --objects detects the people itself.
    let out = dir.join("auto.png");
    let st = bin()
        .arg(&photo)
        .arg("--prop")
        .arg(root().join("assets/props/cone.glb"))
        .args(["--height", "0.7", "--json"])
        .arg(dir.join("cam.json"))
        .arg("-o")
        .arg(&out)
        .output()
        .unwrap();
    assert_ok(&st);
    let cam: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("cam.json")).unwrap()).unwrap();
    assert_eq!(cam["camera"]["sources"]["height"], "objects");
    let h = cam["camera"]["height_m"].as_f64().unwrap();
    // The plaza camera is mounted on a first floor: a few metres up.
    assert!((2.5..7.0).contains(&h), "camera height {h}");
    assert!(image::open(&out).is_ok());
}

/// Issue 14: a place to stand is not a scale reference. With a camera height forced far below
/// the truth (the demo camera is ~5 m up, pitched 16° down), every person measures well under a
/// metre and is an outlier of the height model, yet props still stand beside them.
#[test]
fn outlier_people_still_anchor_props() {
    let dir = scratch("outlier-anchor");
    let (photo, objects) = demo();
    let out = dir.join("out.png");
    let st = bin()
        .arg(&photo)
        .arg("--objects")
        .arg(&objects)
        .arg("--prop")
        .arg(root().join("assets/props/cone.glb"))
        .args([
            "--height",
            "0.5",
            "--camera-height",
            "1.2",
            "--pitch",
            "16",
            "--json",
        ])
        .arg(dir.join("cam.json"))
        .arg("-o")
        .arg(&out)
        .output()
        .unwrap();
    assert_ok(&st);
    let cam: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("cam.json")).unwrap()).unwrap();
    let people: Vec<&serde_json::Value> = cam["objects"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|o| o["class"] == "person" && o["usable"] == true)
        .collect();
    assert!(!people.is_empty());
    for p in &people {
        assert_eq!(p["inlier"], false, "{p}");
        assert!(p["height_m"].as_f64().unwrap() < 1.0, "{p}");
    }
    let err = String::from_utf8_lossy(&st.stdout);
    let placed: usize = err
        .split("placed ")
        .nth(1)
        .and_then(|s| s.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .unwrap_or(0);
    assert!(placed >= 1, "{err}");
    let (a, b) = (
        image::open(&photo).unwrap().to_rgb8(),
        image::open(&out).unwrap().to_rgb8(),
    );
    assert!(a.pixels().zip(b.pixels()).any(|(p, q)| p != q));
}

/// Issue 19: a normal run prints nothing of the Vulkan stack's on standard error, even without
/// `XDG_RUNTIME_DIR` (servers, containers): only our own `note:`/`warning:` lines.
#[test]
fn a_demo_run_prints_no_third_party_lines() {
    let dir = scratch("quiet-stack");
    let (photo, objects) = demo();
    for runtime_dir in [None, Some("relative/not-a-dir")] {
        let mut cmd = chair(&photo, &objects, &dir.join("out.png"));
        cmd.args(["--height", "1.0", "--force"]);
        match runtime_dir {
            None => cmd.env_remove("XDG_RUNTIME_DIR"),
            Some(v) => cmd.env("XDG_RUNTIME_DIR", v),
        };
        let st = cmd.output().unwrap();
        assert_ok(&st);
        let err = String::from_utf8_lossy(&st.stderr);
        for line in err.lines() {
            assert!(
                line.starts_with("note: ") || line.starts_with("warning: "),
                "a line that is not ours on stderr: {line:?}\n{err}"
            );
        }
        assert!(String::from_utf8_lossy(&st.stdout).contains("placed"));
        // `--quiet`: nothing at all on either stream.
        let st = cmd.arg("--quiet").output().unwrap();
        assert_ok(&st);
        assert!(
            st.stdout.is_empty(),
            "{}",
            String::from_utf8_lossy(&st.stdout)
        );
        assert!(
            st.stderr.is_empty(),
            "{}",
            String::from_utf8_lossy(&st.stderr)
        );
    }
}

/// A street with cars and nobody in it: the camera height is measured from the cars, so the
/// refusal asks only for a ground point (`--at`), naming what measured the height, and does not
/// send the user to `--camera-height`.
#[test]
fn the_refusal_with_a_measured_camera_asks_only_for_a_ground_point() {
    let dir = scratch("refused-cars");
    let (photo, _) = demo();
    let cars = dir.join("cars.json");
    std::fs::write(
        &cars,
        r#"[{"class": "car", "bbox": [300, 260, 420, 330]},
            {"class": "car", "bbox": [520, 330, 700, 440]}]"#,
    )
    .unwrap();
    let out = dir.join("out.png");
    let st = chair(&photo, &cars, &out).output().unwrap();
    let err = String::from_utf8_lossy(&st.stderr);
    assert_eq!(st.status.code(), Some(2), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("no usable person"), "{err}");
    assert!(err.contains("measured from 2 cars"), "{err}");
    assert!(
        err.contains("--at") && !err.contains("--camera-height"),
        "{err}"
    );
    assert!(!out.exists());
}

/// Issue 19: when the main command refuses (nothing to stand beside), `--overlay` is written all
/// the same, showing the camera and why; the composite is not.
#[test]
fn the_overlay_is_written_when_the_command_refuses() {
    let dir = scratch("refused-overlay");
    let (photo, _) = demo();
    let nobody = dir.join("nobody.json");
    std::fs::write(&nobody, "[]").unwrap();
    let (out, overlay) = (dir.join("out.png"), dir.join("overlay.png"));
    let st = chair(&photo, &nobody, &out)
        .arg("--overlay")
        .arg(&overlay)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&st.stderr);
    assert_eq!(st.status.code(), Some(2), "{err}");
    // One line: the refusal names both ways out; the prior-height warning is not repeated.
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("no usable person"), "{err}");
    assert!(
        err.contains("--camera-height") && err.contains("--at"),
        "{err}"
    );
    assert!(!out.exists());
    let img = image::open(&overlay).unwrap().to_rgb8();
    let input = image::open(&photo).unwrap().to_rgb8();
    assert_eq!(img.dimensions(), input.dimensions());
    // The reason is written on a red band across the bottom.
    let bottom = img.height() - 3;
    let reddish = (0..img.width())
        .filter(|&x| {
            let p = img.get_pixel(x, bottom).0;
            p[0] > 80 && p[0] > 2 * p[1] && p[0] > 2 * p[2]
        })
        .count();
    assert!(reddish > img.width() as usize / 2, "{reddish}");
}

/// Issue 19: every clap error names the argument, on one line.
#[test]
fn argument_errors_name_the_argument() {
    let (photo, _) = demo();
    let cases: Vec<(Vec<std::ffi::OsString>, &str)> = vec![
        (vec![photo.clone().into()], "--prop"),
        (vec!["--prop".into(), "x.glb".into()], "PHOTO"),
        (vec!["ab-report".into(), "answers.csv".into()], "--key"),
        (
            vec![
                "estimate".into(),
                photo.clone().into(),
                "--vfov".into(),
                "x".into(),
            ],
            "--vfov",
        ),
    ];
    for (args, needle) in cases {
        let st = bin().args(&args).output().unwrap();
        let err = String::from_utf8_lossy(&st.stderr);
        assert_eq!(st.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(err.lines().count(), 1, "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
    }
}

#[test]
fn the_cached_contact_shadow_map_gives_the_same_image() {
    // The prop's contact-shadow map is kept in the on-disk cache by the prop's content; a run
    // that finds it there, one that finds a damaged file (and rewrites it) and one with the
    // cache off all write the same bytes.
    let dir = scratch("cache");
    let cache = dir.join("cache");
    let (photo, objects) = demo();
    let run = |env: &[(&str, &Path)], out: &str| {
        let out = dir.join(out);
        let st = chair(&photo, &objects, &out)
            .envs(env.iter().copied())
            .args(["--height", "1.0", "--force"])
            .output()
            .unwrap();
        assert_ok(&st);
        std::fs::read(out).unwrap()
    };
    let cached = [("SVM_INSERT_CACHE_DIR", cache.as_path())];
    let first = run(&cached, "first.png");
    let entries: Vec<PathBuf> = std::fs::read_dir(cache.join("occlusion-maps"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(entries.len(), 1, "{entries:?}");
    let stored = std::fs::read(&entries[0]).unwrap();
    assert!(stored.starts_with(b"SVMOCC"), "not a cached map");
    assert_eq!(run(&cached, "cached.png"), first);
    // A torn file is not used, and is replaced by a whole one.
    std::fs::write(&entries[0], &stored[..stored.len() / 2]).unwrap();
    assert_eq!(run(&cached, "torn.png"), first);
    assert_eq!(std::fs::read(&entries[0]).unwrap(), stored);
    // Off (an empty folder name): the same image, and the default folder is not used.
    let off = dir.join("off");
    std::fs::create_dir_all(&off).unwrap();
    let env = [
        ("SVM_INSERT_CACHE_DIR", Path::new("")),
        ("XDG_CACHE_HOME", off.as_path()),
    ];
    assert_eq!(run(&env, "off.png"), first);
    assert!(!off.join("svm-insert").exists());
}
