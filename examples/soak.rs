//! Soak check: many composites in one process through the library's [`Inserter`], with the
//! process's memory measured at the start, after a warm-up and at the end.
//!
//! ```sh
//! cargo run --release --example soak -- [--n 500] [--warm-up 50] [--max-growth-mib 32]
//! ```
//! Uses the shipped demo photo `assets/demo/vtest.jpg` with its objects file and
//! `assets/props/chair.glb`, varying the chair's height (0.4–1.6 m), yaw and ground points from a
//! fixed seed; every composite is written (over the same file) in the system's temporary folder.
//! Prints a Markdown table of resident memory (`VmRSS`) and its peak (`VmHWM`, from
//! `/proc/self/status`) and the time per composite, and exits with 1 when the resident memory
//! grew by more than the bound between the end of the warm-up and the end.

use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::Parser;
use rand::{Rng, SeedableRng};
use svm_insert::app::insert::{Inserter, JobOptions};
use svm_insert::app::options::InsertOptions;
use svm_insert::prop::PropScale;

/// Composites by default: the issue asks for 500.
const DEFAULT_N: usize = 500;
/// Composites before the reference measurement: enough for the allocator's arenas, the prop
/// and detector caches and the renderer's reused targets to reach their steady size.
const DEFAULT_WARM_UP: usize = 50;
/// Largest allowed growth of the resident memory after the warm-up (MiB). A leak of one decoded
/// demo photo per composite (768 × 576 RGB, 1.3 MB) would grow it by ~580 MiB over 450
/// composites; 32 MiB catches leaks down to ~70 KB per composite while leaving room for
/// allocator noise.
const DEFAULT_MAX_GROWTH_MIB: f64 = 32.0;
/// Seed of the varied heights, yaws and ground points.
const SEED: u64 = 500;
/// Prop heights drawn from this range (metres).
const HEIGHTS_M: (f64, f64) = (0.4, 1.6);
/// Ground points (`--at`) drawn from this pixel range of the 768 × 576 demo photo: below every
/// person's feet (the lowest is at row 371), so on the ground in front of them.
const AT_X: (f64, f64) = (60.0, 700.0);
const AT_Y: (f64, f64) = (390.0, 560.0);

#[derive(Parser)]
struct Args {
    /// Number of composites.
    #[arg(long, default_value_t = DEFAULT_N)]
    n: usize,
    /// Composites before the reference measurement.
    #[arg(long, default_value_t = DEFAULT_WARM_UP)]
    warm_up: usize,
    /// Largest allowed resident-memory growth after the warm-up, MiB.
    #[arg(long, default_value_t = DEFAULT_MAX_GROWTH_MIB)]
    max_growth_mib: f64,
}

/// `VmRSS` and `VmHWM` of this process, MiB (Linux `/proc/self/status`; zeros elsewhere).
fn memory_mib() -> (f64, f64) {
    let text = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let field = |name: &str| {
        text.lines()
            .find_map(|l| l.strip_prefix(name))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
            .map_or(0.0, |kb| kb / 1024.0)
    };
    (field("VmRSS:"), field("VmHWM:"))
}

fn fail(msg: String) -> ! {
    eprintln!("soak: {msg}");
    std::process::exit(1);
}

fn main() {
    let args = Args::parse();
    if args.warm_up >= args.n {
        fail(format!(
            "--warm-up {} must be below --n {}",
            args.warm_up, args.n
        ));
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let photo = root.join("assets/demo/vtest.jpg");
    let objects = root.join("assets/demo/vtest.objects.json");
    let chair = root.join("assets/props/chair.glb");
    let dir = std::env::temp_dir().join(format!("svm-insert-soak-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| fail(format!("{}: {e}", dir.display())));
    let out: PathBuf = dir.join("soak.svm.png");

    let mut rows: Vec<(String, usize, f64, f64, f64)> = Vec::new();
    let (rss, hwm) = memory_mib();
    rows.push(("start".into(), 0, rss, hwm, f64::NAN));
    let inserter = Inserter::new().unwrap_or_else(|e| fail(e.to_string()));
    let mut rng = rand::rngs::StdRng::seed_from_u64(SEED);
    let options = JobOptions {
        check_outputs: false,
        verbose: false,
        ..JobOptions::default()
    };
    let t_all = Instant::now();
    let mut t_phase = Instant::now();
    let mut placed = 0usize;
    for i in 1..=args.n {
        let height = rng.random_range(HEIGHTS_M.0..HEIGHTS_M.1);
        let yaw = rng.random_range(-180.0..180.0f64);
        let mut opts = InsertOptions::new(&photo, &chair);
        opts.camera.objects = Some(objects.clone());
        opts.height = PropScale::Height(height as f32);
        opts.yaw = yaw;
        opts.output = Some(out.clone());
        // Every other composite stands chairs beside the people, the rest at 1–3 ground points.
        if i % 2 == 1 {
            for _ in 0..rng.random_range(1..=3) {
                let x = rng.random_range(AT_X.0..AT_X.1);
                let y = rng.random_range(AT_Y.0..AT_Y.1);
                opts.at.push((x.round(), y.round()));
            }
        }
        let done = inserter
            .insert(&opts, options)
            .unwrap_or_else(|e| fail(format!("composite {i}: {e}")));
        placed += done.placed;
        if i == args.warm_up || i == args.n {
            let (rss, hwm) = memory_mib();
            let phase = if i == args.warm_up {
                i
            } else {
                i - args.warm_up
            };
            let per = t_phase.elapsed().as_secs_f64() * 1e3 / phase as f64;
            let label = if i == args.n { "end" } else { "after warm-up" };
            rows.push((label.into(), i, rss, hwm, per));
            t_phase = Instant::now();
        }
    }
    let total_s = t_all.elapsed().as_secs_f64();
    let _ = std::fs::remove_dir_all(&dir);

    println!(
        "Soak: {} composites of {} ({} props placed) in {total_s:.1} s on {}",
        args.n,
        photo.display(),
        placed,
        inserter.adapter_description()
    );
    println!();
    println!("| point | composites | VmRSS MiB | VmHWM MiB | ms per composite (since the previous point) |");
    println!("|---|---|---|---|---|");
    for (label, i, rss, hwm, per) in &rows {
        let per = if per.is_nan() {
            "–".to_string()
        } else {
            format!("{per:.0}")
        };
        println!("| {label} | {i} | {rss:.1} | {hwm:.1} | {per} |");
    }
    let warm = rows[1].2;
    let end = rows[rows.len() - 1].2;
    let growth = end - warm;
    println!();
    println!(
        "Resident memory growth after the warm-up: {growth:+.1} MiB over {} composites (bound {:.0} MiB).",
        args.n - args.warm_up,
        args.max_growth_mib
    );
    if growth > args.max_growth_mib {
        fail(format!(
            "resident memory grew by {growth:.1} MiB after the warm-up, over the {:.0} MiB bound",
            args.max_growth_mib
        ));
    }
}
