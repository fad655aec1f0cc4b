//! End-to-end tests of `svm-insert batch` and `merge-reports` on copies of the shipped demo photo
//! (lavapipe in CI): manifests (JSON Lines, CSV), globs with sidecar objects, per-row failures,
//! resume and `--force`, shards and their merge, and an interrupted run (kill -9).

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use serde_json::Value;

mod common;
use common::{assert_ok, bin, root, scratch};

/// `n` copies of the demo photo with sidecar objects files in `dir`.
fn photos(dir: &Path, n: usize) -> Vec<PathBuf> {
    std::fs::create_dir_all(dir).unwrap();
    (0..n)
        .map(|i| {
            let p = dir.join(format!("img{i:02}.jpg"));
            std::fs::copy(root().join("assets/demo/vtest.jpg"), &p).unwrap();
            std::fs::copy(
                root().join("assets/demo/vtest.objects.json"),
                dir.join(format!("img{i:02}.objects.json")),
            )
            .unwrap();
            p
        })
        .collect()
}

fn report(path: &Path) -> Vec<Value> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

fn statuses(rows: &[Value]) -> Vec<String> {
    rows.iter()
        .map(|r| r["status"].as_str().unwrap().to_owned())
        .collect()
}

fn chair() -> PathBuf {
    root().join("assets/props/chair.glb")
}

#[test]
fn jsonl_manifest_failures_resume_and_force() {
    let dir = scratch("batch-jsonl");
    let ph = photos(&dir.join("in"), 2);
    std::fs::write(dir.join("in/junk.jpg"), b"not a photo").unwrap();
    std::fs::write(dir.join("in/nobody.json"), "[]").unwrap();
    std::fs::write(dir.join("in/broken.glb"), b"glTF but not really").unwrap();
    let objects = root().join("assets/demo/vtest.objects.json");
    let crate_glb = root().join("assets/props/crate.glb");
    let lines = [
        // 0: fine, defaults from the command line.
        r#"{"photo": "img00.jpg", "objects": "img00.objects.json", "id": "first"}"#.to_owned(),
        // 1: unreadable photo.
        r#"{"photo": "junk.jpg", "objects": "nobody.json"}"#.to_owned(),
        // 2: no people.
        r#"{"photo": "img01.jpg", "objects": "nobody.json", "output": "nobody.png"}"#.to_owned(),
        // 3: bad prop.
        r#"{"photo": "img01.jpg", "objects": "img01.objects.json", "prop": "broken.glb", "output": "broken.png"}"#.to_owned(),
        // 4: overrides: another prop, size, sun, yaw, placement, a JPEG in a subfolder.
        format!(
            r#"{{"photo": "{}", "objects": "{}", "prop": "{}", "height": 0.6, "sun_elevation": 30, "yaw": -20, "place": "largest", "output": "sub/crate.jpg"}}"#,
            ph[1].display(),
            objects.display(),
            crate_glb.display()
        ),
        // 5: not JSON.
        "{oops".to_owned(),
        // 6: a bad value.
        r#"{"photo": "img00.jpg", "objects": "img00.objects.json", "height": -2, "output": "neg.png"}"#.to_owned(),
    ];
    let manifest = dir.join("in/rows.jsonl");
    std::fs::write(&manifest, lines.join("\n") + "\n").unwrap();
    let out = dir.join("out");
    let run = |extra: &[&str]| {
        bin()
            .arg("batch")
            .arg(&manifest)
            .arg("--prop")
            .arg(chair())
            .args(["--height", "1.0", "--jobs", "2", "-o"])
            .arg(&out)
            .args(extra)
            .output()
            .unwrap()
    };
    let st = run(&[]);
    let err = String::from_utf8_lossy(&st.stderr);
    assert_eq!(st.status.code(), Some(2), "{err}");
    // The summary is on standard output, the failed rows and the error on standard error.
    let summary = String::from_utf8_lossy(&st.stdout);
    assert!(summary.contains("5 failed"), "{summary}");
    assert!(err.contains("failed: row"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    let rows = report(&out.join("report.jsonl"));
    assert_eq!(
        statuses(&rows),
        ["ok", "failed", "failed", "failed", "ok", "failed", "failed"]
    );
    assert_eq!(rows[0]["id"], "first");
    assert!(rows[1]["error"].as_str().unwrap().contains("junk.jpg"));
    assert!(rows[2]["error"]
        .as_str()
        .unwrap()
        .contains("no usable person"));
    assert!(rows[3]["error"].as_str().unwrap().contains("broken.glb"));
    assert!(rows[5]["error"].as_str().unwrap().contains("rows.jsonl:6"));
    assert!(rows[6]["error"].as_str().unwrap().contains("height"));
    assert!(rows[0]["camera"]["height_m"].as_f64().unwrap() > 0.5);
    assert!(rows[0]["timings_ms"]["render"].as_f64().unwrap() > 0.0);
    assert_eq!(rows[4]["placed"], 1);
    let a = image::open(out.join("img00.svm.png")).unwrap().to_rgb8();
    let b = image::open(out.join("sub/crate.jpg")).unwrap().to_rgb8();
    assert_eq!(a.dimensions(), (768, 576));
    assert_eq!(b.dimensions(), (768, 576));
    assert!(!out.join("nobody.png").exists() && !out.join("broken.png").exists());
    // The composite equals the single command's.
    let single = dir.join("single.png");
    let st1 = bin()
        .arg(&ph[0])
        .arg("--objects")
        .arg(dir.join("in/img00.objects.json"))
        .arg("--prop")
        .arg(chair())
        .args(["--height", "1.0", "-o"])
        .arg(&single)
        .output()
        .unwrap();
    assert_ok(&st1);
    assert_eq!(image::open(&single).unwrap().to_rgb8(), a);

    // Resume: finished rows are skipped and left alone.
    let before = std::fs::metadata(out.join("img00.svm.png"))
        .unwrap()
        .modified()
        .unwrap();
    let st = run(&[]);
    assert_eq!(st.status.code(), Some(2));
    let rows = report(&out.join("report.jsonl"));
    assert_eq!(
        statuses(&rows),
        ["skipped", "failed", "failed", "failed", "skipped", "failed", "failed"]
    );
    let after = std::fs::metadata(out.join("img00.svm.png"))
        .unwrap()
        .modified()
        .unwrap();
    assert_eq!(before, after);
    // A truncated output is not complete: it is redone.
    let bytes = std::fs::read(out.join("sub/crate.jpg")).unwrap();
    std::fs::write(out.join("sub/crate.jpg"), &bytes[..bytes.len() / 2]).unwrap();
    let st = run(&[]);
    assert_eq!(st.status.code(), Some(2));
    assert_eq!(report(&out.join("report.jsonl"))[4]["status"], "ok");
    assert!(image::open(out.join("sub/crate.jpg")).is_ok());
    // --force redoes everything.
    let st = run(&["--force"]);
    assert_eq!(st.status.code(), Some(2));
    let rows = report(&out.join("report.jsonl"));
    assert_eq!(rows[0]["status"], "ok");
    assert_eq!(rows[4]["status"], "ok");
}

#[test]
fn csv_glob_shards_and_merge() {
    let dir = scratch("batch-shards");
    let ph = photos(&dir.join("in"), 5);
    // CSV: relative paths to the manifest's folder, `at` points, an empty cell.
    let csv = dir.join("in/rows.csv");
    // The prop comes from the rows only.
    let c = chair();
    std::fs::write(
        &csv,
        format!(
            "photo,objects,height,at,sun_azimuth,output,prop\n\
             img00.jpg,img00.objects.json,0.8,,,a.png,{c}\n\
             img01.jpg,,1.0,\"300,420;600,470\",-60,b.jpg,{c}\n",
            c = c.display()
        ),
    )
    .unwrap();
    let out = dir.join("csv-out");
    let st = bin()
        .arg("batch")
        .arg(&csv)
        .args(["--camera-height", "3.0", "--progress", "plain", "-o"])
        .arg(&out)
        .output()
        .unwrap();
    assert_ok(&st);
    let rows = report(&out.join("report.jsonl"));
    assert_eq!(statuses(&rows), ["ok", "ok"]);
    assert_eq!(rows[1]["placed"], 2);
    assert!((rows[1]["camera"]["height_m"].as_f64().unwrap() - 3.0).abs() < 1e-9);

    // A glob, in two shards: every row exactly once, then merged.
    let pattern = dir.join("in/*.jpg").to_string_lossy().into_owned();
    let out = dir.join("glob-out");
    for i in 0..2 {
        let st = bin()
            .arg("batch")
            .arg(&pattern)
            .arg("--prop")
            .arg(chair())
            .args(["--height", "1.0", "--shard", &format!("{i}/2"), "-o"])
            .arg(&out)
            .output()
            .unwrap();
        assert_ok(&st);
    }
    let r0 = report(&out.join("report-0-of-2.jsonl"));
    let r1 = report(&out.join("report-1-of-2.jsonl"));
    let rows0: Vec<u64> = r0.iter().map(|r| r["row"].as_u64().unwrap()).collect();
    let rows1: Vec<u64> = r1.iter().map(|r| r["row"].as_u64().unwrap()).collect();
    assert_eq!(rows0, [0, 2, 4]);
    assert_eq!(rows1, [1, 3]);
    for p in &ph {
        let stem = p.file_stem().unwrap().to_string_lossy();
        assert!(out.join(format!("{stem}.svm.png")).is_file(), "{stem}");
    }
    let merged = out.join("report.jsonl");
    let st = bin()
        .arg("merge-reports")
        .arg(out.join("report-0-of-2.jsonl"))
        .arg(out.join("report-1-of-2.jsonl"))
        .arg("-o")
        .arg(&merged)
        .output()
        .unwrap();
    assert_ok(&st);
    let m = report(&merged);
    assert_eq!(
        m.iter()
            .map(|r| r["row"].as_u64().unwrap())
            .collect::<Vec<_>>(),
        [0, 1, 2, 3, 4]
    );
    // One shard alone is incomplete: merge-reports says so.
    let st = bin()
        .arg("merge-reports")
        .arg(out.join("report-1-of-2.jsonl"))
        .arg("-o")
        .arg(dir.join("partial.jsonl"))
        .output()
        .unwrap();
    assert_ne!(st.status.code(), Some(0));
    // The summary (standard output) counts them; the error (standard error) says so too.
    assert!(String::from_utf8_lossy(&st.stdout).contains("3 missing"));
    assert!(String::from_utf8_lossy(&st.stderr).contains("3 are missing"));
    // Bad shard specs and a glob that matches nothing are input errors.
    for args in [vec!["--shard", "2/2"], vec!["--shard", "x"]] {
        let st = bin()
            .arg("batch")
            .arg(&pattern)
            .arg("--prop")
            .arg(chair())
            .args(&args)
            .arg("-o")
            .arg(&out)
            .output()
            .unwrap();
        assert_eq!(st.status.code(), Some(2));
    }
    let st = bin()
        .arg("batch")
        .arg(dir.join("nothing/*.jpg"))
        .arg("--prop")
        .arg(chair())
        .arg("-o")
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(st.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&st.stderr).contains("no file matches"));
}

#[test]
fn killed_run_leaves_no_partial_output_and_resumes() {
    let dir = scratch("batch-kill");
    let n = 12;
    photos(&dir.join("in"), n);
    let pattern = dir.join("in/*.jpg").to_string_lossy().into_owned();
    let out = dir.join("out");
    let cmd = || {
        let mut c = bin();
        c.arg("batch")
            .arg(&pattern)
            .arg("--prop")
            .arg(chair())
            .args(["--height", "1.0", "--jobs", "1", "-o"])
            .arg(&out);
        c
    };
    let outputs = || -> Vec<PathBuf> {
        std::fs::read_dir(&out)
            .map(|rd| {
                rd.flatten()
                    .map(|e| e.path())
                    .filter(|p| p.extension().is_some_and(|x| x == "png"))
                    .collect()
            })
            .unwrap_or_default()
    };
    let report_path = out.join("report.jsonl");
    let ok_lines = || {
        std::fs::read_to_string(&report_path)
            .unwrap_or_default()
            .lines()
            .filter(|l| l.contains(r#""status":"ok""#))
            .count()
    };
    let mut child = cmd().stderr(std::process::Stdio::null()).spawn().unwrap();
    let t0 = Instant::now();
    // Kill it once a row is finished and in the report (appended as rows finish).
    while (outputs().is_empty() || ok_lines() == 0) && t0.elapsed() < Duration::from_secs(120) {
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let done = outputs();
    assert!(!done.is_empty());
    eprintln!("killed after {} of {n} outputs", done.len());
    // Whatever is there is complete.
    for p in &done {
        let img = image::open(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        assert_eq!(img.width(), 768);
    }
    // The killed run left a valid partial report: every line parses, and every row it calls ok
    // has its complete output.
    let partial = report(&report_path);
    let partial_ok: Vec<&Value> = partial.iter().filter(|r| r["status"] == "ok").collect();
    assert!(!partial_ok.is_empty() && partial.len() < n, "{partial:?}");
    for r in partial_ok {
        let p = PathBuf::from(r["output"].as_str().unwrap());
        assert!(
            svm_insert::app::batch::output_is_complete(&p),
            "{}",
            p.display()
        );
    }
    // The rerun finishes the rest and cleans up leftovers of interrupted writes.
    let st = cmd().output().unwrap();
    assert_ok(&st);
    let rows = report(&out.join("report.jsonl"));
    assert_eq!(rows.len(), n);
    let skipped = rows.iter().filter(|r| r["status"] == "skipped").count();
    let ok = rows.iter().filter(|r| r["status"] == "ok").count();
    assert!(
        skipped >= done.len(),
        "{skipped} skipped, {} were done",
        done.len()
    );
    assert_eq!(skipped + ok, n);
    assert_eq!(outputs().len(), n);
    let leftovers: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp-"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

/// A glob batch over `n` copies of the demo photo, one worker (rows render in order), with the
/// test-only GPU fault `fault` (see `src/render/fault.rs`) when given.
fn faulty_batch(dir: &Path, n: usize) -> impl Fn(Option<&str>) -> std::process::Output {
    photos(&dir.join("in"), n);
    let pattern = dir.join("in/*.jpg").to_string_lossy().into_owned();
    let out = dir.join("out");
    move |fault| {
        let mut c = bin();
        c.arg("batch")
            .arg(&pattern)
            .arg("--prop")
            .arg(chair())
            .args(["--height", "1.0", "--jobs", "1", "--progress", "none", "-o"])
            .arg(&out);
        match fault {
            Some(f) => c.env("SVM_INSERT_TEST_FAULT", f),
            None => c.env_remove("SVM_INSERT_TEST_FAULT"),
        };
        c.output().unwrap()
    }
}

fn png_outputs(out: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(out)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "png"))
        .collect();
    v.sort();
    v
}

#[test]
fn no_gpu_adapter_fails_every_row_in_the_report_and_rerun_resumes() {
    let dir = scratch("batch-no-adapter");
    let run = faulty_batch(&dir, 2);
    let st = run(Some("no-adapter"));
    let err = String::from_utf8_lossy(&st.stderr);
    assert_eq!(st.status.code(), Some(1), "{err}");
    assert!(err.contains("no GPU adapter found"), "{err}");
    assert!(err.contains("rerun the same command to resume"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    let rows = report(&dir.join("out/report.jsonl"));
    assert_eq!(statuses(&rows), ["failed", "failed"]);
    for r in &rows {
        let e = r["error"].as_str().unwrap();
        assert!(e.starts_with("not rendered: no GPU adapter found"), "{e}");
    }
    assert!(png_outputs(&dir.join("out")).is_empty());
    // With a GPU back, the rerun does every row.
    let st = run(None);
    assert_ok(&st);
    assert_eq!(
        statuses(&report(&dir.join("out/report.jsonl"))),
        ["ok", "ok"]
    );
}

#[test]
fn device_lost_mid_batch_keeps_finished_outputs_and_rerun_resumes() {
    let dir = scratch("batch-device-lost");
    let n = 5;
    let run = faulty_batch(&dir, n);
    let st = run(Some("device-lost-after=2"));
    let err = String::from_utf8_lossy(&st.stderr);
    assert_eq!(st.status.code(), Some(1), "{err}");
    assert!(err.contains("the GPU device was lost at row 2"), "{err}");
    assert!(err.contains("2 rows done"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    let out = dir.join("out");
    let rows = report(&out.join("report.jsonl"));
    assert_eq!(statuses(&rows), ["ok", "ok", "failed", "failed", "failed"]);
    assert!(rows[2]["error"]
        .as_str()
        .unwrap()
        .contains("the GPU device was lost"));
    for r in &rows[3..] {
        let e = r["error"].as_str().unwrap();
        assert!(
            e.starts_with("not rendered: the GPU device was lost at row 2"),
            "{e}"
        );
    }
    // The two finished outputs are there and complete; nothing else was written.
    let done = png_outputs(&out);
    assert_eq!(done.len(), 2, "{done:?}");
    for (p, r) in done.iter().zip(&rows) {
        assert_eq!(Path::new(r["output"].as_str().unwrap()), p);
        assert!(svm_insert::app::batch::output_is_complete(p));
        assert_eq!(image::open(p).unwrap().width(), 768);
    }
    let before: Vec<std::time::SystemTime> = done
        .iter()
        .map(|p| std::fs::metadata(p).unwrap().modified().unwrap())
        .collect();
    // The rerun skips the finished rows (untouched) and does the rest.
    let st = run(None);
    assert_ok(&st);
    let rows = report(&out.join("report.jsonl"));
    assert_eq!(statuses(&rows), ["skipped", "skipped", "ok", "ok", "ok"]);
    assert_eq!(png_outputs(&out).len(), n);
    for (p, t) in done.iter().zip(before) {
        assert_eq!(std::fs::metadata(p).unwrap().modified().unwrap(), t);
    }
}

#[test]
fn gpu_out_of_memory_fails_those_rows_and_the_batch_goes_on() {
    let dir = scratch("batch-oom");
    let run = faulty_batch(&dir, 3);
    let st = run(Some("oom-after=1"));
    let err = String::from_utf8_lossy(&st.stderr);
    assert_eq!(st.status.code(), Some(2), "{err}");
    assert!(err.contains("2 of 3 rows failed"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    let rows = report(&dir.join("out/report.jsonl"));
    assert_eq!(statuses(&rows), ["ok", "failed", "failed"]);
    for r in &rows[1..] {
        let e = r["error"].as_str().unwrap();
        assert!(e.contains("the GPU ran out of memory"), "{e}");
    }
    assert_eq!(png_outputs(&dir.join("out")).len(), 1);
    let st = run(None);
    assert_ok(&st);
    assert_eq!(
        statuses(&report(&dir.join("out/report.jsonl"))),
        ["skipped", "ok", "ok"]
    );
}

#[test]
fn a_misspelt_fault_is_an_error_not_a_silent_pass() {
    let dir = scratch("batch-bad-fault");
    let run = faulty_batch(&dir, 1);
    let st = run(Some("device-lost"));
    let err = String::from_utf8_lossy(&st.stderr);
    assert_ne!(st.status.code(), Some(0), "{err}");
    assert!(err.contains("SVM_INSERT_TEST_FAULT"), "{err}");
}
