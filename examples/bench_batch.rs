//! Benchmark of `svm-insert batch`: images per second at 1 and 2 jobs, and the speed-up over the
//! single command run once per photo in a loop (a fresh renderer each time, as the command does).
//!
//! ```sh
//! cargo build --release --bin svm-insert     # optional: also time a loop of real processes
//! cargo run --release --example bench_batch -- [N] [--width W --height H] [--format png|jpg]
//! ```
//! Generates N (default 50) synthetic 1920×1080 photos with 3–5 people each (boxes projected
//! from a known camera; objects files beside the photos) under the system's temporary folder,
//! inserts `assets/props/chair.glb` at 1.0 m beside every person, and prints a table.
//! `BENCH_BATCH_KEEP=DIR` works in DIR and keeps the photos and outputs.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use clap::Parser;
use rand::{Rng, SeedableRng};
use svm_insert::camera::Camera;
use svm_insert::cli::{self, Cli};

/// Default number of photos: the issue asks for at least 50.
const DEFAULT_PHOTOS: usize = 50;
/// 1080p.
const DEFAULT_SIZE: (u32, u32) = (1920, 1080);
/// Camera of the generated photos: 28 mm-equivalent-ish focal length at 1080p, a slight
/// downward pitch, eye height.
const FOCAL_PX: f64 = 1400.0;
const PITCH_DEG: f64 = 4.0;
const CAMERA_HEIGHT_M: f64 = 1.6;
/// People's heights (metres): ±1σ around the prior's 1.70 m.
const PERSON_HEIGHTS_M: (f64, f64) = (1.61, 1.79);
/// Distances of the people from the camera (metres).
const DISTANCES_M: (f64, f64) = (5.0, 14.0);
/// Box width as a fraction of box height (a standing adult).
const PERSON_ASPECT: f64 = 0.3;

fn fail(msg: String) -> ! {
    eprintln!("bench_batch: {msg}");
    std::process::exit(1);
}

/// One synthetic photo: sky, horizon, textured ground, dark figures where the boxes are.
fn make_photo(path: &Path, objects: &Path, w: u32, h: u32, rng: &mut rand::rngs::StdRng) {
    let cam = Camera::new(
        f64::from(w),
        f64::from(h),
        FOCAL_PX,
        PITCH_DEG.to_radians(),
        0.0,
        CAMERA_HEIGHT_M,
    )
    .unwrap_or_else(|e| fail(e.to_string()));
    let horizon = cam.horizon_row();
    let mut img = image::RgbImage::new(w, h);
    for (x, y, p) in img.enumerate_pixels_mut() {
        let yf = f64::from(y);
        let n: u8 = rng.random_range(0..24);
        *p = if yf < horizon {
            let t = (yf / horizon.max(1.0)).clamp(0.0, 1.0);
            image::Rgb([(120.0 + 80.0 * t) as u8, (160.0 + 60.0 * t) as u8, 230])
        } else {
            let c = 90 + ((x / 40 + y / 40) % 2) as u8 * 20 + n;
            image::Rgb([c, c - 10, c - 25])
        };
    }
    let count = rng.random_range(3..=5);
    let mut boxes = Vec::new();
    for k in 0..count {
        let d = rng.random_range(DISTANCES_M.0..DISTANCES_M.1);
        let hp = rng.random_range(PERSON_HEIGHTS_M.0..PERSON_HEIGHTS_M.1);
        let (vt, vb) = cam
            .project_object(d, hp)
            .unwrap_or_else(|e| fail(e.to_string()));
        let bw = PERSON_ASPECT * (vb - vt);
        // Spread the people across the width.
        let slot = f64::from(w) / f64::from(count);
        let cx = slot * (f64::from(k) + 0.5);
        let x1 = (cx - 0.5 * bw).max(1.0);
        let x2 = (cx + 0.5 * bw).min(f64::from(w) - 2.0);
        for y in vt.max(0.0) as u32..(vb as u32).min(h) {
            for x in x1 as u32..x2 as u32 {
                img.put_pixel(x, y, image::Rgb([40, 35, 50]));
            }
        }
        boxes.push(serde_json::json!({"class": "person", "bbox": [x1, vt, x2, vb]}));
    }
    img.save(path)
        .unwrap_or_else(|e| fail(format!("{}: {e}", path.display())));
    let text = serde_json::to_string(&boxes).unwrap_or_else(|e| fail(e.to_string()));
    std::fs::write(objects, text).unwrap_or_else(|e| fail(e.to_string()));
}

fn run_cli(argv: &[String]) -> Result<(), cli::CliError> {
    let c = Cli::try_parse_from(argv).unwrap_or_else(|e| fail(e.to_string()));
    cli::run(c)
}

fn main() {
    // As `svm-insert`'s main does, before any thread: a private XDG_RUNTIME_DIR where the
    // environment has none, so that the in-process batches' Vulkan stack prints nothing of its own.
    let _runtime_dir = svm_insert::render::ensure_runtime_dir().unwrap_or(None);
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut n = DEFAULT_PHOTOS;
    let (mut w, mut h) = DEFAULT_SIZE;
    let mut format = "png".to_owned();
    let mut it = args.iter();
    while let Some(a) = it.next() {
        let mut next = || {
            it.next()
                .cloned()
                .unwrap_or_else(|| fail(format!("{a} needs a value")))
        };
        match a.as_str() {
            "--width" => {
                w = next()
                    .parse()
                    .unwrap_or_else(|_| fail("bad --width".into()))
            }
            "--height" => {
                h = next()
                    .parse()
                    .unwrap_or_else(|_| fail("bad --height".into()))
            }
            "--format" => format = next(),
            s => {
                n = s
                    .parse()
                    .unwrap_or_else(|_| fail(format!("unknown argument {s}")))
            }
        }
    }
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let prop = root.join("assets/props/chair.glb");
    // BENCH_BATCH_KEEP=DIR: work in DIR and keep the photos and outputs (to profile a batch).
    let keep = std::env::var_os("BENCH_BATCH_KEEP").map(PathBuf::from);
    let dir = keep.clone().unwrap_or_else(|| {
        std::env::temp_dir().join(format!("svm-bench-batch-{}", std::process::id()))
    });
    let photos = dir.join("photos");
    std::fs::create_dir_all(&photos).unwrap_or_else(|e| fail(e.to_string()));
    let mut rng = rand::rngs::StdRng::seed_from_u64(1);
    let mut list = Vec::new();
    for i in 0..n {
        let p = photos.join(format!("photo{i:03}.jpg"));
        let o = photos.join(format!("photo{i:03}.objects.json"));
        make_photo(&p, &o, w, h, &mut rng);
        list.push((p, o));
    }
    eprintln!("bench_batch: {n} photos of {w}×{h} in {}", photos.display());
    let s = |p: &Path| p.to_string_lossy().into_owned();
    let mut results: Vec<(String, usize, f64)> = Vec::new();

    // 1. The single command in a loop, in this process (a new renderer per photo).
    let out = dir.join("loop");
    std::fs::create_dir_all(&out).unwrap_or_else(|e| fail(e.to_string()));
    let t0 = Instant::now();
    for (i, (p, o)) in list.iter().enumerate() {
        let argv: Vec<String> = vec![
            "svm-insert".into(),
            s(p),
            "--objects".into(),
            s(o),
            "--prop".into(),
            s(&prop),
            "--height".into(),
            "1.0".into(),
            "-o".into(),
            s(&out.join(format!("photo{i:03}.svm.{format}"))),
            "--force".into(),
        ];
        run_cli(&argv).unwrap_or_else(|e| fail(e.to_string()));
    }
    results.push((
        "single command, loop (in-process)".into(),
        1,
        t0.elapsed().as_secs_f64(),
    ));

    // 1b. The same as real processes, when the release binary is there.
    let exe = std::env::current_exe().ok().and_then(|e| {
        e.parent()
            .and_then(|d| d.parent())
            .map(|d| d.join("svm-insert"))
    });
    if let Some(exe) = exe.filter(|e| e.is_file()) {
        let t0 = Instant::now();
        for (i, (p, o)) in list.iter().enumerate() {
            let st = Command::new(&exe)
                .arg(p)
                .arg("--objects")
                .arg(o)
                .arg("--prop")
                .arg(&prop)
                .args(["--height", "1.0", "--force", "-o"])
                .arg(out.join(format!("photo{i:03}.svm.{format}")))
                .stderr(std::process::Stdio::null())
                .status()
                .unwrap_or_else(|e| fail(e.to_string()));
            if !st.success() {
                fail(format!("{} failed on photo {i}", exe.display()));
            }
        }
        results.push((
            "single command, loop (processes)".into(),
            1,
            t0.elapsed().as_secs_f64(),
        ));
    } else {
        eprintln!("bench_batch: no release svm-insert binary beside the example; skipping the process loop (cargo build --release --bin svm-insert)");
    }

    // 2. batch at 1 and 2 jobs.
    for jobs in [1usize, 2] {
        let out = dir.join(format!("batch{jobs}"));
        let argv: Vec<String> = vec![
            "svm-insert".into(),
            "batch".into(),
            s(&photos.join("*.jpg")),
            "--prop".into(),
            s(&prop),
            "--height".into(),
            "1.0".into(),
            "--format".into(),
            format.clone(),
            "--jobs".into(),
            jobs.to_string(),
            "--force".into(),
            "--progress".into(),
            "none".into(),
            "-o".into(),
            s(&out),
        ];
        let t0 = Instant::now();
        run_cli(&argv).unwrap_or_else(|e| fail(e.to_string()));
        results.push((
            format!("batch --jobs {jobs}"),
            jobs,
            t0.elapsed().as_secs_f64(),
        ));
    }

    let loop_secs = results[0].2;
    let process_secs = results
        .iter()
        .find(|r| r.0.contains("processes"))
        .map(|r| r.2);
    println!();
    println!(
        "{n} photos, {w}×{h}, {format} output, chair.glb beside every person; {} cores",
        std::thread::available_parallelism().map_or(1, |c| c.get())
    );
    println!("| mode | jobs | seconds | images/s | speed-up vs in-process loop | speed-up vs process loop |");
    println!("|---|---:|---:|---:|---:|---:|");
    for (name, jobs, secs) in &results {
        let vs_proc = process_secs.map_or("—".to_owned(), |p| format!("{:.2}×", p / secs));
        println!(
            "| {name} | {jobs} | {secs:.2} | {:.2} | {:.2}× | {vs_proc} |",
            n as f64 / secs,
            loop_secs / secs
        );
    }
    if keep.is_none() {
        let _ = std::fs::remove_dir_all(&dir);
    }
}
