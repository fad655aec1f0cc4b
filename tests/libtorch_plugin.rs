//! libtorch stays off the critical path: `svm-insert` does not link it, and loads the plugin (and
//! with it libtorch) only when a model runs (`src/torch/`). Observed with the dynamic loader's own
//! log (`LD_DEBUG=files` lists every shared object a process loads, `dlopen` included), with a
//! positive control, and the one-line error when the plugin cannot be loaded.

mod common;

use common::{assert_ok, bin, root, scratch};

/// Shared objects the process loaded, as the dynamic loader logs them on standard error.
fn loaded_objects(args: &[&str], dir: &std::path::Path) -> (std::process::Output, String) {
    let out = bin()
        .args(args)
        .current_dir(dir)
        .env("LD_DEBUG", "files")
        .output()
        .unwrap();
    let log = String::from_utf8_lossy(&out.stderr).into_owned();
    (out, log)
}

fn demo() -> (String, String, String) {
    let s = |p: &str| root().join(p).to_string_lossy().into_owned();
    (
        s("assets/demo/vtest.jpg"),
        s("assets/demo/vtest.objects.json"),
        s("assets/props/chair.glb"),
    )
}

/// The main command on the demo photo with detection (a 1 m chair into `output`), run in `dir`
/// with one environment variable set.
fn insert_demo_chair(
    dir: &std::path::Path,
    output: &std::path::Path,
    key: &str,
    value: &std::ffi::OsStr,
) -> std::process::Output {
    let (photo, _, prop) = demo();
    bin()
        .args([&photo, "--prop", &prop, "--height", "1.0", "-o"])
        .arg(output)
        .current_dir(dir)
        .env(key, value)
        .output()
        .unwrap()
}

#[test]
fn version_and_objects_with_map_do_not_load_libtorch_but_models_do() {
    let dir = scratch("libtorch-lazy");
    let (photo, objects, prop) = demo();
    let (out, log) = loaded_objects(&["--version"], &dir);
    assert_ok(&out);
    assert!(
        log.contains("file=") && !log.contains("libtorch"),
        "--version loaded libtorch:\n{log}"
    );
    let output = dir.join("out.png");
    let output = output.to_str().unwrap();
    let (out, log) = loaded_objects(
        &[
            &photo,
            "--prop",
            &prop,
            "--height",
            "1.0",
            "--objects",
            &objects,
            "--method",
            "map",
            // On the lawn in front of everyone: a chair beside a person casts its contact
            // shadow over a nearer person's feet, whose occlusion needs the segmentation network.
            "--at",
            "150,450",
            "-o",
            output,
        ],
        &dir,
    );
    assert_ok(&out);
    assert!(
        !log.contains("libtorch") && !log.contains("svm_insert_torch"),
        "--objects --method map loaded libtorch or the plugin"
    );
    // The control: the learned method needs the network, so the plugin and libtorch load.
    let (out, log) = loaded_objects(
        &[
            "estimate",
            &photo,
            "--objects",
            &objects,
            "--method",
            "learned",
        ],
        &dir,
    );
    assert_ok(&out);
    assert!(
        log.contains("libsvm_insert_torch") && log.contains("libtorch_cpu"),
        "the learned method did not load the plugin and libtorch"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_missing_plugin_is_one_clear_line_and_a_failure() {
    let dir = scratch("libtorch-missing");
    let output = dir.join("out.png");
    let missing = dir.join("libsvm_insert_torch.so");
    let out = insert_demo_chair(
        &dir,
        &output,
        svm_insert::torch::PLUGIN_ENV,
        missing.as_os_str(),
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.starts_with("svm-insert: error: could not load the libtorch plugin: no plugin at ")
            && err.contains("tools/setup.sh")
            && err.contains("libtorch 2.13.0"),
        "{err}"
    );
    assert!(!output.exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_bad_photo_prop_or_output_is_refused_before_libtorch_or_the_gpu_driver_loads() {
    // Detection is on (no objects file): before the quick checks, the command started the GPU
    // driver and loaded libtorch and both models (~0.5 s) before reporting the bad input, and an
    // output in a missing folder or of an unknown format was found only when it was written.
    let dir = scratch("refused-early");
    let (photo, _, prop) = demo();
    let garbage = dir.join("not-a-photo.jpg");
    std::fs::write(&garbage, b"not a JPEG").unwrap();
    let garbage = garbage.to_string_lossy().into_owned();
    let missing_prop = dir.join("missing.glb").to_string_lossy().into_owned();
    let missing_photo = dir.join("missing.jpg").to_string_lossy().into_owned();
    let output = dir.join("out.png").to_string_lossy().into_owned();
    let in_missing_folder = dir.join("missing/out.png").to_string_lossy().into_owned();
    let bad_extension = dir.join("out.bmp").to_string_lossy().into_owned();
    let bad_objects = dir.join("objects.json");
    std::fs::write(&bad_objects, br#"[{"class": "person"}]"#).unwrap();
    let bad_objects = bad_objects.to_string_lossy().into_owned();
    for (photo, prop, output, says) in [
        (
            garbage.as_str(),
            prop.as_str(),
            output.as_str(),
            "not a readable image",
        ),
        (
            missing_photo.as_str(),
            prop.as_str(),
            output.as_str(),
            "missing.jpg",
        ),
        (
            photo.as_str(),
            missing_prop.as_str(),
            output.as_str(),
            "missing.glb",
        ),
        (
            photo.as_str(),
            prop.as_str(),
            in_missing_folder.as_str(),
            "does not exist",
        ),
        (
            photo.as_str(),
            prop.as_str(),
            bad_extension.as_str(),
            "unknown output format",
        ),
        // `--at` off the 768 × 576 photo, and an objects file with a box missing (the options
        // are added below).
        (
            photo.as_str(),
            prop.as_str(),
            output.as_str(),
            "--at 900,100: the point is outside the image",
        ),
        (
            photo.as_str(),
            prop.as_str(),
            output.as_str(),
            "object 0: missing field `bbox`",
        ),
    ] {
        let mut args = vec![photo, "--prop", prop, "-o", output];
        if says.starts_with("--at") {
            args.extend(["--at", "900,100"]);
        }
        if says.starts_with("object 0") {
            args.extend(["--objects", &bad_objects]);
        }
        let (out, log) = loaded_objects(&args, &dir);
        assert_eq!(out.status.code(), Some(2), "{photo} {prop}:\n{log}");
        let error: Vec<&str> = log
            .lines()
            .filter(|l| l.starts_with("svm-insert: error: "))
            .collect();
        assert!(
            error.len() == 1 && error[0].contains(says),
            "{photo} {prop}: {error:?}"
        );
        assert!(
            !log.contains("libtorch_cpu") && !log.contains("libsvm_insert_torch"),
            "{photo} {prop}: libtorch or the plugin was loaded"
        );
        assert!(
            !log.contains("libvulkan"),
            "{photo} {prop}: the GPU driver was loaded"
        );
        assert!(!std::path::Path::new(output).exists());
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_models_run_without_the_graph_executors_profiling_on_every_thread() {
    // libtorch keeps the graph executor's optimisation switch per thread: the main command loads
    // the detector on a second thread and detects on the main one, and the segmentation runs on
    // a third. With the switch on there, each model's first call is a profiling run ("Profiled
    // Graph" in libtorch's own JIT log) and the next ones optimise; with it off, every graph is
    // the no-optimisation one ("NoOpt Graph"), as in `svm-insert detect`.
    let dir = scratch("graph-executor");
    let out = insert_demo_chair(
        &dir,
        &dir.join("out.png"),
        "PYTORCH_JIT_LOG_LEVEL",
        std::ffi::OsStr::new("profiling_graph_executor_impl"),
    );
    assert_ok(&out);
    let log = String::from_utf8_lossy(&out.stderr);
    assert!(log.contains("NoOpt Graph"), "no JIT log: {log}");
    assert!(
        !log.contains("Profiled Graph") && !log.contains("Optimized Graph"),
        "a model ran with the graph executor's profiling on"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The stage names of the `SVM_INSERT_TIMINGS=1` lines of `svm-insert detect PHOTO`.
fn detect_stages(photo: &std::path::Path, dir: &std::path::Path) -> Vec<String> {
    let out = bin()
        .arg("detect")
        .arg(photo)
        .current_dir(dir)
        .env("SVM_INSERT_TIMINGS", "1")
        .output()
        .unwrap();
    assert_ok(&out);
    String::from_utf8_lossy(&out.stderr)
        .lines()
        .filter_map(|l| l.strip_prefix("svm-insert-timing\t"))
        .filter_map(|l| l.split('\t').next())
        .map(str::to_owned)
        .collect()
}

#[test]
fn movenet_loads_only_for_a_photo_with_people_to_crop() {
    // MoveNet (detect::movenet::Lazy) loads on the first photo with a person to crop or confirm:
    // a photo of nothing detects without it, the demo's crowd loads it.
    let dir = scratch("movenet-lazy");
    let empty = dir.join("empty.png");
    image::RgbImage::from_fn(640, 480, |x, y| {
        image::Rgb([90 + (x / 8) as u8, 120, 60 + (y / 8) as u8])
    })
    .save(&empty)
    .unwrap();
    let stages = detect_stages(&empty, &dir);
    assert!(
        stages.iter().any(|s| s == "load-boxes"),
        "no timing lines: {stages:?}"
    );
    assert!(
        !stages.iter().any(|s| s == "load-movenet"),
        "MoveNet loaded for a photo without people: {stages:?}"
    );
    let (photo, _, _) = demo();
    let stages = detect_stages(std::path::Path::new(&photo), &dir);
    assert!(
        stages.iter().any(|s| s == "load-movenet"),
        "MoveNet not loaded for the demo's people: {stages:?}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
