//! Benchmark of the whole `svm-insert` process, as a user runs it, against the floor of the same
//! photo's decode + encode.
//!
//! ```sh
//! cargo build --release && cargo run --release --example bench_command -- [--runs N] [--only TEXT] [--extra ARG]… [--exe PATH] [--versus PATH] [--versus-env KEY=VALUE]… [--keep]
//! ```
//! `--only TEXT` keeps the configurations whose name contains TEXT; each `--extra ARG` is appended
//! to every photo command (e.g. `--extra --threads --extra 2` to compare a setting); `--exe PATH`
//! times another `svm-insert` binary (an older build, for a before/after under the same load);
//! `--versus PATH` times another binary too, its runs alternating with this build's run by run
//! (rows marked `[versus]`), so that both see the same moments of a shared machine's load;
//! `--versus-env KEY=VALUE` (repeatable) sets an environment variable for the `[versus]` runs,
//! whose binary is this build's unless `--versus` names another (e.g. `--versus-env
//! SVM_INSERT_NO_FORK=1`: the command in one process against the forked worker, `src/cli/detach.rs`);
//! `--keep` keeps the generated photos and outputs (for profiling one command by hand).
//!
//! Generates a 1920×1080 and a 4000×3000 (12 MP) JPEG from the demo photo (`assets/demo/vtest.jpg`,
//! cropped to the aspect ratio, resized, with seeded sensor-like noise so that the JPEG and PNG
//! encoders work as hard as on a real photo; quality 90) and its objects file (the boxes moved
//! with the pixels), then times the release `svm-insert` beside this example (`target/release/`)
//! inserting `assets/props/chair.glb` at 1.0 m:
//! - per photo, output JPEG and PNG, with detection and with `--objects … --method map`;
//! - a 1920×1080 JPEG of a photo with nobody in it (`assets/test/photos/dog.jpg`, made the same
//!   way), JPEG out with detection and the prop at a ground point (`--at`);
//! - `svm-insert --version` (process start-up alone).
//!
//! Each configuration runs once to warm the file cache, then `--runs` times (default 5), each run
//! after a pause of [`BETWEEN_RUNS`]; the table shows the median and the range of the whole
//! command's wall-clock time (spawn to exit of the process started, which returns when its
//! worker reports, `svm_insert::cli::detach`).
//! The floor is measured in this process on the same photo with the same decode and encode calls
//! the command makes (`svm_insert::io::decode_rgb`, then `svm_insert::io::encode_image_at` with the
//! output's format and settings: a JPEG at the input's quality, as the command writes it), median of the same number of runs; the ratio is command ÷ floor. The per-stage breakdown comes from the command's own stage lines
//! (`SVM_INSERT_TIMINGS=1`, `svm_insert::timing`), medians over the runs: `start-up` is the time
//! from the spawn to `main` (the dynamic loader and static initialisers), `exit` the time from
//! the end of `main` to the parent seeing the exit.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use image::imageops::FilterType;
use rand::{Rng, SeedableRng};

/// Runs per configuration after the warm-up run.
const DEFAULT_RUNS: usize = 5;
/// Pause before each run: a command returns before its worker's memory is released
/// (`svm_insert::cli::detach`; ~50 ms at 12 MP), and the pause keeps that release out of the next
/// run's time, as for a user who runs one command.
const BETWEEN_RUNS: Duration = Duration::from_millis(150);
/// The photo sizes of the issue: 1080p and a 12-megapixel camera's 4:3 frame.
const SIZES: [(u32, u32); 2] = [(1920, 1080), (4000, 3000)];
/// Quality of the generated input JPEGs: a camera's usual setting.
const INPUT_JPEG_QUALITY: u8 = 90;
/// Amplitude of the added noise (± grey levels): about the sensor noise of a phone photo at ISO
/// 100–400, so that the encoders see real-photo entropy rather than smooth upscaled pixels.
const NOISE: i16 = 6;
/// Seed of the noise.
const SEED: u64 = 18;
/// Stages in pipeline order (the names of `svm_insert::timing`), the breakdown's columns.
const STAGES: &[&str] = &[
    "start-up",
    "read",
    "decode",
    "detector-load",
    "detect",
    "calibrate",
    "estimate",
    "prop-load",
    "verticals",
    "light",
    "gpu-wait",
    "render",
    "composite",
    "encode",
    "write",
    "exit",
];
/// Sub-stages of `render` and `composite` (a second table).
const SUB_STAGES: &[&str] = &[
    "occlusion-map",
    "render-gpu",
    "look-measure",
    "look-blur",
    "occlusion",
    "blend",
    "grain",
];

/// One row per command, one column per stage: the stage's median over the runs.
fn print_stage_table(rows: &mut [Row], stages: &[&str]) {
    let mut header = "| command |".to_owned();
    let mut rule = "|---|".to_owned();
    for st in stages {
        header.push_str(&format!(" {st} |"));
        rule.push_str("---:|");
    }
    println!("{header}\n{rule}");
    for r in rows {
        let mut line = format!("| {} |", r.name);
        for st in stages {
            match r.stages.get_mut(*st) {
                Some(v) => line.push_str(&format!(" {:.0} |", median(v))),
                None => line.push_str(" — |"),
            }
        }
        println!("{line}");
    }
}

fn fail(msg: String) -> ! {
    eprintln!("bench_command: {msg}");
    std::process::exit(1);
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        return f64::NAN;
    }
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn unix_ms() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64() * 1e3)
}

/// The photo `rel` (under the repository root) cropped to `w:h` about its centre, resized to
/// `w×h`, with noise; and the crop's `(x, y, width, height)` in its pixels.
fn resized_photo(root: &Path, rel: &str, w: u32, h: u32) -> (image::RgbImage, [f64; 4]) {
    let src = image::open(root.join(rel))
        .unwrap_or_else(|e| fail(format!("{rel}: {e}")))
        .into_rgb8();
    let (sw, sh) = (f64::from(src.width()), f64::from(src.height()));
    let aspect = f64::from(w) / f64::from(h);
    // The largest centred crop of that aspect (the demo's people stand in the middle rows).
    let (cw, ch) = if sw / sh > aspect {
        (sh * aspect, sh)
    } else {
        (sw, sw / aspect)
    };
    let (cx, cy) = ((sw - cw) / 2.0, (sh - ch) / 2.0);
    let crop = image::imageops::crop_imm(
        &src,
        cx.round() as u32,
        cy.round() as u32,
        cw.round() as u32,
        ch.round() as u32,
    )
    .to_image();
    let mut img = image::imageops::resize(&crop, w, h, FilterType::CatmullRom);
    let mut rng = rand::rngs::StdRng::seed_from_u64(SEED);
    for p in img.pixels_mut() {
        for c in p.0.iter_mut() {
            let n: i16 = rng.random_range(-NOISE..=NOISE);
            *c = (i16::from(*c) + n).clamp(0, 255) as u8;
        }
    }
    (img, [cx, cy, cw, ch])
}

/// Writes `img` to `path` as the benchmark's input JPEG; its bytes.
fn write_input_jpeg(img: &image::RgbImage, path: &Path) -> Vec<u8> {
    let mut jpeg = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, INPUT_JPEG_QUALITY)
        .encode_image(img)
        .unwrap_or_else(|e| fail(e.to_string()));
    std::fs::write(path, &jpeg).unwrap_or_else(|e| fail(e.to_string()));
    jpeg
}

/// The main command's arguments: `photo`, the prop at 1.0 m, `output` (overwritten).
fn insert_args(photo: &Path, prop: &Path, output: &Path) -> Vec<String> {
    let s = |p: &Path| p.to_string_lossy().into_owned();
    vec![
        s(photo),
        "--prop".into(),
        s(prop),
        "--height".into(),
        "1.0".into(),
        "-o".into(),
        s(output),
        "--force".into(),
    ]
}

/// The demo photo cropped to `w:h`, resized to `w×h`, with noise; and its boxes moved along.
fn make_photo(root: &Path, w: u32, h: u32) -> (image::RgbImage, Vec<serde_json::Value>) {
    let (img, [cx, cy, cw, _]) = resized_photo(root, "assets/demo/vtest.jpg", w, h);
    let text = std::fs::read_to_string(root.join("assets/demo/vtest.objects.json"))
        .unwrap_or_else(|e| fail(format!("demo objects: {e}")));
    let objects: Vec<serde_json::Value> =
        serde_json::from_str(&text).unwrap_or_else(|e| fail(format!("demo objects: {e}")));
    let s = f64::from(w) / cw;
    let moved = objects
        .into_iter()
        .filter_map(|mut o| {
            let b: Vec<f64> = o["bbox"]
                .as_array()?
                .iter()
                .filter_map(serde_json::Value::as_f64)
                .collect();
            let bb = [
                (b[0] - cx) * s,
                (b[1] - cy) * s,
                (b[2] - cx) * s,
                (b[3] - cy) * s,
            ];
            let inside =
                bb[0] >= 0.0 && bb[1] >= 0.0 && bb[2] <= f64::from(w) && bb[3] <= f64::from(h);
            o["bbox"] = serde_json::json!(bb);
            inside.then_some(o)
        })
        .collect();
    (img, moved)
}

/// A binary to time, with the environment variables its runs get.
struct Variant<'a> {
    exe: &'a Path,
    env: &'a [(String, String)],
}

/// One timed run of the command: wall ms and the stage timings (summed per stage).
fn run_once(v: &Variant, args: &[String]) -> (f64, BTreeMap<String, f64>) {
    let exe = v.exe;
    std::thread::sleep(BETWEEN_RUNS);
    let spawn_unix = unix_ms();
    let t0 = Instant::now();
    let out = Command::new(exe)
        .args(args)
        .envs(v.env.iter().map(|(k, x)| (k, x)))
        .env(svm_insert::timing::ENV, "1")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .output()
        .unwrap_or_else(|e| fail(format!("{}: {e}", exe.display())));
    let wall = t0.elapsed().as_secs_f64() * 1e3;
    let stderr = String::from_utf8_lossy(&out.stderr);
    if !out.status.success() {
        fail(format!("svm-insert {} failed: {stderr}", args.join(" ")));
    }
    let mut stages = BTreeMap::new();
    for (stage, ms) in stderr.lines().filter_map(svm_insert::timing::parse_line) {
        *stages.entry(stage.to_owned()).or_insert(0.0) += ms;
    }
    if let Some(entry) = stages.remove("main-entry") {
        stages.insert("start-up".into(), (entry - spawn_unix).max(0.0));
    }
    if let (Some(total), Some(start)) = (stages.get("main-total"), stages.get("start-up")) {
        stages.insert("exit".into(), (wall - start - total).max(0.0));
    }
    (wall, stages)
}

struct Row {
    name: String,
    wall: Vec<f64>,
    stages: BTreeMap<String, Vec<f64>>,
    floor_ms: Option<f64>,
}

/// `runs` timed runs of each of `exes` (after one warm-up run each), alternating run by run; one
/// row per variant, the first named `name`, the others `name [versus]`.
fn bench(
    exes: &[Variant],
    name: String,
    args: &[String],
    runs: usize,
    floor_ms: Option<f64>,
) -> Vec<Row> {
    eprintln!("bench_command: {name}");
    let mut rows: Vec<Row> = (0..exes.len())
        .map(|i| Row {
            name: if i == 0 {
                name.clone()
            } else {
                format!("{name} [versus]")
            },
            wall: Vec::new(),
            stages: BTreeMap::new(),
            floor_ms,
        })
        .collect();
    for exe in exes {
        run_once(exe, args); // warm the file cache and the driver's shader cache
    }
    for _ in 0..runs {
        for (exe, row) in exes.iter().zip(&mut rows) {
            let (wall, stages) = run_once(exe, args);
            row.wall.push(wall);
            for (k, v) in stages {
                row.stages.entry(k).or_default().push(v);
            }
        }
    }
    rows
}

/// Decode + encode of `input` into `format` as the command does it, median ms over `runs`.
fn floor_ms(input: &Path, format: image::ImageFormat, runs: usize) -> (f64, usize) {
    let bytes = std::fs::read(input).unwrap_or_else(|e| fail(e.to_string()));
    let mut times = Vec::new();
    let mut size = 0;
    for _ in 0..runs + 1 {
        let t0 = Instant::now();
        let img = svm_insert::io::decode_rgb(input, &bytes, svm_insert::io::DEFAULT_MAX_PIXELS)
            .unwrap_or_else(|e| fail(e.to_string()));
        // The command re-encodes a JPEG at the input's quality (estimated from its tables): so
        // does the floor.
        let quality = svm_insert::io::jpeg_quality::estimate_quality(&bytes)
            .unwrap_or(svm_insert::io::JPEG_QUALITY);
        let out =
            svm_insert::io::encode_image_at(&img, format, quality).unwrap_or_else(|e| fail(e));
        times.push(t0.elapsed().as_secs_f64() * 1e3);
        size = out.len();
    }
    times.remove(0); // the warm-up
    (median(&mut times), size)
}

/// PSNR (dB) of `b` against `a`, over all channels.
fn psnr(a: &image::RgbImage, b: &image::RgbImage) -> f64 {
    let se: f64 = a
        .as_raw()
        .iter()
        .zip(b.as_raw())
        .map(|(&x, &y)| (f64::from(x) - f64::from(y)).powi(2))
        .sum();
    let mse = se / a.as_raw().len() as f64;
    10.0 * (255.0f64 * 255.0 / mse.max(1e-12)).log10()
}

/// Runs `write` `runs` times: its median ms, the last JPEG it wrote, and that JPEG decoded.
fn timed_jpeg(runs: usize, write: impl Fn() -> Vec<u8>) -> (f64, Vec<u8>, image::RgbImage) {
    let mut times = Vec::new();
    let mut bytes = Vec::new();
    for _ in 0..runs {
        let t0 = Instant::now();
        bytes = write();
        times.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    let back = image::load_from_memory(&bytes)
        .unwrap_or_else(|e| fail(e.to_string()))
        .to_rgb8();
    (median(&mut times), bytes, back)
}

/// The output JPEG encoder against the `image` crate's, on `img`: median ms, size, PSNR.
fn compare_jpeg_encoders(name: &str, img: &image::RgbImage, runs: usize) -> Vec<String> {
    let mut lines = Vec::new();
    type Encode = dyn Fn(&image::RgbImage) -> Vec<u8>;
    let ours: &Encode =
        &|i| svm_insert::io::encode_image(i, image::ImageFormat::Jpeg).unwrap_or_else(|e| fail(e));
    let image_crate: &Encode = &|i| {
        let mut v = Vec::new();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut v, svm_insert::io::JPEG_QUALITY)
            .encode_image(i)
            .unwrap_or_else(|e| fail(e.to_string()));
        v
    };
    for (label, enc) in [
        ("image crate JpegEncoder", image_crate),
        ("svm_insert::io::encode_image (jpeg-encoder)", ours),
    ] {
        let (ms, bytes, back) = timed_jpeg(runs, || enc(img));
        lines.push(format!(
            "| {name} | {label} | {ms:.1} | {} | {:.2} |",
            bytes.len() / 1000,
            psnr(img, &back)
        ));
    }
    lines
}

/// The main command's two ways to write a JPEG output of a JPEG photo, on the photo decoded
/// with a prop-sized rectangle changed (a fifth of each side, at the centre): re-encoding the
/// whole composite at the photo's quality (`io::encode_image_at`, the path before the splice and
/// the fallback) and splicing the changed blocks into the photo's own file (`io::jpeg_splice`).
/// PSNR against the composite outside the rectangle: what the photo loses where nothing changed.
fn compare_output_paths(name: &str, jpeg: &[u8], runs: usize) -> Vec<String> {
    let mut composite = image::load_from_memory(jpeg)
        .unwrap_or_else(|e| fail(e.to_string()))
        .to_rgb8();
    let (w, h) = composite.dimensions();
    let rect = [w * 2 / 5, h * 2 / 5, w * 3 / 5, h * 3 / 5];
    for y in rect[1]..rect[3] {
        for x in rect[0]..rect[2] {
            composite.put_pixel(x, y, image::Rgb([200, (x % 256) as u8, 60]));
        }
    }
    let quality = svm_insert::io::jpeg_quality::estimate_quality(jpeg)
        .unwrap_or(svm_insert::io::JPEG_QUALITY);
    let reencode = |i: &image::RgbImage| {
        svm_insert::io::encode_image_at(i, image::ImageFormat::Jpeg, quality)
            .unwrap_or_else(|e| fail(e))
    };
    let splice = |i: &image::RgbImage| {
        let stored = svm_insert::io::jpeg_splice::Orientation::UPRIGHT;
        svm_insert::io::jpeg_splice::splice(jpeg, i, stored, |x0, y0, x1, y1| {
            x0 < rect[2] && rect[0] < x1 && y0 < rect[3] && rect[1] < y1
        })
        .unwrap_or_else(|e| fail(e.to_string()))
    };
    type Write<'a> = &'a dyn Fn(&image::RgbImage) -> Vec<u8>;
    let paths: [(String, Write); 2] = [
        (
            format!("composite re-encoded at the photo's quality {quality} (4:4:4)"),
            &reencode,
        ),
        (
            "composite spliced into the photo's JPEG (io::jpeg_splice)".to_string(),
            &splice,
        ),
    ];
    let outside = |a: &image::RgbImage, b: &image::RgbImage| {
        let mut m = (0.0f64, 0usize);
        for (x, y, p) in a.enumerate_pixels() {
            // A block's margin around the rectangle is left out: the splice re-codes its blocks.
            if x + 16 >= rect[0] && x < rect[2] + 16 && y + 16 >= rect[1] && y < rect[3] + 16 {
                continue;
            }
            let q = b.get_pixel(x, y);
            for c in 0..3 {
                let d = f64::from(p[c]) - f64::from(q[c]);
                m.0 += d * d;
                m.1 += 1;
            }
        }
        let mse = m.0 / m.1.max(1) as f64;
        if mse == 0.0 {
            "∞ (identical)".to_string()
        } else {
            format!("{:.2}", 10.0 * (255.0f64 * 255.0 / mse).log10())
        }
    };
    let mut lines = Vec::new();
    for (label, write) in paths {
        let (ms, bytes, back) = timed_jpeg(runs, || write(&composite));
        lines.push(format!(
            "| {name} | {label} | {ms:.1} | {} | {} outside the changed blocks |",
            bytes.len() / 1000,
            outside(&composite, &back)
        ));
    }
    lines
}

fn main() {
    let mut runs = DEFAULT_RUNS;
    let mut only: Option<String> = None;
    let mut extra: Vec<String> = Vec::new();
    let mut exe: Option<PathBuf> = None;
    let mut versus: Option<PathBuf> = None;
    let mut versus_env: Vec<(String, String)> = Vec::new();
    let mut keep = false;
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut it = args.iter();
    while let Some(a) = it.next() {
        let mut value = || {
            it.next()
                .cloned()
                .unwrap_or_else(|| fail(format!("{a} needs a value")))
        };
        match a.as_str() {
            "--runs" => {
                runs = value()
                    .parse()
                    .ok()
                    .filter(|&n| n > 0)
                    .unwrap_or_else(|| fail("--runs takes a positive number".into()))
            }
            "--only" => only = Some(value()),
            "--extra" => extra.push(value()),
            "--exe" => exe = Some(PathBuf::from(value())),
            "--versus" => versus = Some(PathBuf::from(value())),
            "--versus-env" => {
                let v = value();
                let (k, x) = v
                    .split_once('=')
                    .filter(|(k, _)| !k.is_empty())
                    .unwrap_or_else(|| fail(format!("--versus-env takes KEY=VALUE, got {v:?}")));
                versus_env.push((k.to_owned(), x.to_owned()));
            }
            "--keep" => keep = true,
            s => fail(format!(
                "unknown argument {s} (--runs N, --only TEXT, --extra ARG, --exe PATH, \
                 --versus PATH, --versus-env KEY=VALUE, --keep)"
            )),
        }
    }
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let exe = exe
        .or_else(|| {
            std::env::current_exe()
                .ok()
                .and_then(|e| Some(e.parent()?.parent()?.join("svm-insert")))
        })
        .filter(|e| e.is_file())
        .unwrap_or_else(|| {
            fail("no svm-insert beside this example: run `cargo build --release` first".into())
        });
    if let Some(v) = &versus {
        if !v.is_file() {
            fail(format!("--versus {}: no such file", v.display()));
        }
    }
    let mut exes = vec![Variant {
        exe: exe.as_path(),
        env: &[],
    }];
    if versus.is_some() || !versus_env.is_empty() {
        exes.push(Variant {
            exe: versus.as_deref().unwrap_or(exe.as_path()),
            env: &versus_env,
        });
    }
    let dir = std::env::temp_dir().join(format!("svm-bench-command-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| fail(e.to_string()));
    let prop = root.join("assets/props/chair.glb");
    let s = |p: &Path| p.to_string_lossy().into_owned();
    let wanted = |name: &str| only.as_deref().is_none_or(|o| name.contains(o));

    let mut rows = Vec::new();
    let mut sizes = Vec::new();
    let mut encoders = Vec::new();
    if wanted("encoders") {
        // The output paths on the committed JPEG photos too: real cameras' and encoders' files
        // (4:2:0 and other samplings, their own tables), which a re-encode does not reproduce.
        let mut photos = vec![root.join("assets/demo/vtest.jpg")];
        let mut test_photos: Vec<PathBuf> = std::fs::read_dir(root.join("assets/test/photos"))
            .unwrap_or_else(|e| fail(e.to_string()))
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "jpg"))
            .collect();
        test_photos.sort();
        photos.extend(test_photos);
        for p in photos {
            let jpeg = std::fs::read(&p).unwrap_or_else(|e| fail(e.to_string()));
            let name = p.strip_prefix(&root).unwrap_or(&p).display().to_string();
            encoders.extend(compare_output_paths(&name, &jpeg, runs));
        }
    }
    let name = "svm-insert --version".to_owned();
    if wanted(&name) {
        rows.extend(bench(&exes, name, &["--version".into()], runs, None));
    }
    for (w, h) in SIZES {
        let (img, objects) = make_photo(&root, w, h);
        let photo = dir.join(format!("photo-{w}x{h}.jpg"));
        let objects_file = dir.join(format!("photo-{w}x{h}.objects.json"));
        let jpeg = write_input_jpeg(&img, &photo);
        std::fs::write(
            &objects_file,
            serde_json::to_string(&objects).unwrap_or_else(|e| fail(e.to_string())),
        )
        .unwrap_or_else(|e| fail(e.to_string()));
        if wanted("encoders") {
            encoders.extend(compare_jpeg_encoders(&format!("{w}×{h}"), &img, runs));
            encoders.extend(compare_output_paths(&format!("{w}×{h}"), &jpeg, runs));
        }
        for (ext, label, format) in [
            ("jpg", "JPEG", image::ImageFormat::Jpeg),
            ("png", "PNG", image::ImageFormat::Png),
        ] {
            let mut floor = None;
            for objects_given in [false, true] {
                let name = format!(
                    "{w}×{h} JPEG → {label}, {}",
                    if objects_given {
                        "--objects --method map"
                    } else {
                        "detection"
                    }
                );
                if !wanted(&name) {
                    continue;
                }
                let (floor_ms, out_size) =
                    *floor.get_or_insert_with(|| floor_ms(&photo, format, runs));
                let output = dir.join(format!("out-{w}x{h}.{ext}"));
                let mut args = insert_args(&photo, &prop, &output);
                if objects_given {
                    args.extend(["--objects".into(), s(&objects_file)]);
                    args.extend(["--method".into(), "map".into()]);
                }
                args.extend(extra.iter().cloned());
                rows.extend(bench(&exes, name.clone(), &args, runs, Some(floor_ms)));
                let command_size = std::fs::metadata(&output).map_or(0, |m| m.len());
                sizes.push(format!(
                    "{name}: input {} kB, the floor's encode {} kB, the command's output {} kB",
                    jpeg.len() / 1000,
                    out_size / 1000,
                    command_size / 1000
                ));
            }
        }
    }

    // A photo with nobody in it (a dog, a bicycle and a van): the prop stands at a ground point,
    // and the detector finds no person to crop.
    let name = format!(
        "{}×{} JPEG → JPEG, detection, no people (--at)",
        SIZES[0].0, SIZES[0].1
    );
    if wanted(&name) {
        let (w, h) = SIZES[0];
        let (img, _) = resized_photo(&root, "assets/test/photos/dog.jpg", w, h);
        let photo = dir.join(format!("nobody-{w}x{h}.jpg"));
        write_input_jpeg(&img, &photo);
        let (floor_ms, _) = floor_ms(&photo, image::ImageFormat::Jpeg, runs);
        let output = dir.join(format!("out-nobody-{w}x{h}.jpg"));
        let mut args = insert_args(&photo, &prop, &output);
        args.extend(["--at".into(), format!("{},{}", w / 2, h * 9 / 10)]);
        args.extend(extra.iter().cloned());
        rows.extend(bench(&exes, name, &args, runs, Some(floor_ms)));
    }

    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!();
    println!(
        "svm-insert whole process, release, {} cores, load average {}; median of {runs} runs (range)",
        std::thread::available_parallelism().map_or(1, |c| c.get()),
        load.split_whitespace().take(3).collect::<Vec<_>>().join(" ")
    );
    if let Some(v) = exes.get(1) {
        let env: Vec<String> = v.env.iter().map(|(k, x)| format!("{k}={x}")).collect();
        println!(
            "`[versus]` rows: {}{}{}",
            v.exe.display(),
            if env.is_empty() { "" } else { " with " },
            env.join(" ")
        );
    }
    println!();
    println!("| command | whole s: median (min–max) | floor s (decode + encode) | ratio |");
    println!("|---|---|---:|---:|");
    for r in &mut rows {
        let (lo, hi) = r
            .wall
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(a, b), &x| (a.min(x), b.max(x)));
        let med = median(&mut r.wall);
        let (floor, ratio) = match r.floor_ms {
            Some(f) => (format!("{:.3}", f / 1e3), format!("{:.1}×", med / f)),
            None => ("—".into(), "—".into()),
        };
        println!(
            "| {} | **{:.3}** ({:.3}–{:.3}) | {floor} | {ratio} |",
            r.name,
            med / 1e3,
            lo / 1e3,
            hi / 1e3
        );
    }
    println!();
    println!("Per-stage medians (ms; `gpu-wait`: the main thread waiting for the GPU start-up, which runs beside decode, detection and estimation):");
    println!();
    print_stage_table(&mut rows, STAGES);
    println!();
    println!("Inside `render` and `composite` (ms; `occlusion-map`: the prop's contact-shadow map, once per prop; `render-gpu`: submit to read-back):");
    println!();
    print_stage_table(&mut rows, SUB_STAGES);
    println!();
    for s in &sizes {
        println!("- {s}");
    }
    if !encoders.is_empty() {
        println!();
        println!("JPEG encoders at quality {} (4:4:4), median of {runs} (`--only encoders` for these alone):", svm_insert::io::JPEG_QUALITY);
        println!();
        println!("| photo | encoder | ms | kB | PSNR dB |");
        println!("|---|---|---:|---:|---:|");
        for l in &encoders {
            println!("{l}");
        }
    }
    if keep {
        println!();
        println!(
            "generated photos, objects files and outputs kept in {}",
            dir.display()
        );
    } else {
        let _ = std::fs::remove_dir_all(&dir);
    }
}
