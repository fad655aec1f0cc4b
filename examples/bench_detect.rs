//! Detection benchmark: `cargo run --release --example bench_detect [-- --iters N]`.
//!
//! Prints (1) model load time, first call and steady-state (median) forward time of NanoDet@416 and
//! MoveNet@256, and the whole detect step (`Detector::detect`: image → tensor, resize, both networks,
//! decoding, NMS, matching, usability) on a 1080p and a 12 MP photo (the committed kite.jpg scaled
//! up), at 1 and 2 libtorch threads; (2) how many keypoints the pose modes find on the people of the
//! committed test photos (whole image vs crops around the person boxes).
use std::time::Instant;

use svm_insert::detect::{movenet, nanodet, Detector, DetectorOptions, PoseMode};
use tch::{Kind, Tensor};

/// "median (min)" of timings in ms: the median is the steady state, the min shows what the machine
/// gives without contention from other processes (the 2-core dev machine is shared).
fn median(mut v: Vec<f64>) -> String {
    v.sort_by(f64::total_cmp);
    format!("{:.1} ({:.1})", v[v.len() / 2], v[0])
}

fn time<T>(f: impl FnOnce() -> T) -> (T, f64) {
    let t = Instant::now();
    let r = f();
    (r, t.elapsed().as_secs_f64() * 1e3)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let iters: usize = args
        .iter()
        .position(|a| a == "--iters")
        .and_then(|i| args.get(i + 1))
        .and_then(|s| s.parse().ok())
        .unwrap_or(10);
    let dir = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("assets/test/photos");
    let kite = image::open(dir.join("kite.jpg"))?.to_rgb8();
    let hd = image::imageops::resize(&kite, 1920, 1080, image::imageops::FilterType::Triangle);
    let mp12 = image::imageops::resize(&kite, 4000, 3000, image::imageops::FilterType::Triangle);
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!(
        "# bench_detect ({iters} iterations per steady-state median; loadavg {})",
        load.trim()
    );
    println!("| threads | what | load ms | first call ms | steady ms: median (min) |");
    println!("| --- | --- | --- | --- | --- |");
    for threads in [1usize, 2] {
        let opts = DetectorOptions {
            threads,
            ..DetectorOptions::default()
        };
        let (det, load_ms) = time(|| Detector::new(&opts));
        let det = det?;
        let _g = tch::no_grad_guard();
        // per-model forward passes on fixed inputs
        let nd = nanodet::NanoDet::new(load_nano()?);
        let x = Tensor::rand([1, 3, 416, 416], (Kind::Float, tch::Device::Cpu));
        let (_, first) = time(|| nd.forward_raw(&x));
        let steady = median((0..iters).map(|_| time(|| nd.forward_raw(&x)).1).collect());
        println!("| {threads} | NanoDet@416 forward | | {first:.0} | {steady} |");
        let mv = movenet::MoveNet::new(load_move()?);
        let x = (Tensor::rand([1, 256, 256, 3], (Kind::Float, tch::Device::Cpu)) * 255.0)
            .to_kind(Kind::Int);
        let (_, first) = time(|| mv.forward_raw(&x));
        let steady = median((0..iters).map(|_| time(|| mv.forward_raw(&x)).1).collect());
        println!("| {threads} | MoveNet@256 forward | | {first:.0} | {steady} |");
        for (name, img) in [("1920×1080", &hd), ("4000×3000", &mp12)] {
            let pre = median(
                (0..iters)
                    .map(|_| {
                        time(|| -> Result<(), svm_insert::detect::DetectError> {
                            let t = nanodet::image_tensor(img)?;
                            let _a = nanodet::normalize(&nanodet::resize(&t, 416, 416)?)?;
                            let _b = nanodet::resize(&t, 144, 256)?;
                            Ok(())
                        })
                        .1
                    })
                    .collect(),
            );
            println!("| {threads} | preprocessing {name} (tensor, 416² + 256-wide resizes) | | | {pre} |");
            let (_, first) = time(|| det.detect(img));
            let steady = median((0..iters).map(|_| time(|| det.detect(img)).1).collect());
            let crops = movenet::plan_crops(
                &det.detect_boxes(img)?,
                img.width(),
                img.height(),
                movenet::CropPlan {
                    max_crops: opts.max_pose_crops,
                    per_pass: opts.crops_per_pass,
                    all_people: opts.pose_all_people,
                },
                &opts.usability,
            )
            .len();
            println!(
                "| {threads} | detect step {name} ({:?}, default: {} MoveNet pass(es)) | {load_ms:.0} | {first:.0} | {steady} |",
                opts.pose,
                crops.div_ceil(opts.crops_per_pass)
            );
        }
        let whole = Detector::new(&DetectorOptions {
            threads,
            pose: PoseMode::WholeImage,
            ..DetectorOptions::default()
        })?;
        let steady = median((0..iters).map(|_| time(|| whole.detect(&hd)).1).collect());
        println!("| {threads} | detect step 1920×1080 (WholeImage) | | | {steady} |");
        for (label, o) in [
            (
                "Crops, every person cropped",
                DetectorOptions {
                    threads,
                    pose_all_people: true,
                    ..DetectorOptions::default()
                },
            ),
            (
                "Crops, 6 crops per pass",
                DetectorOptions {
                    threads,
                    crops_per_pass: 6,
                    ..DetectorOptions::default()
                },
            ),
        ] {
            let det = Detector::new(&o)?;
            let steady = median((0..iters).map(|_| time(|| det.detect(&hd)).1).collect());
            println!("| {threads} | detect step 1920×1080 ({label}) | | | {steady} |");
        }
    }

    println!();
    println!("# keypoints found on the people of the test photos, by pose mode (1 thread)");
    println!("| mode | people | with skeleton | visible keypoints (score ≥ 0.3) | usable | MoveNet passes (at most) |");
    println!("| --- | --- | --- | --- | --- | --- |");
    let photos = ["person.jpg", "kite.jpg", "vtest-0060.jpg", "vtest-0400.jpg"];
    let imgs: Vec<image::RgbImage> = photos
        .iter()
        .map(|p| image::open(dir.join(p)).map(|i| i.to_rgb8()))
        .collect::<Result<_, _>>()?;
    for (mode, per_pass, all, max) in [
        (PoseMode::WholeImage, 3, true, 16),
        (PoseMode::Crops, 3, true, 16),
        (PoseMode::Crops, 6, true, 16),
        (PoseMode::Crops, 3, false, 16),
        (PoseMode::Crops, 3, false, 6),
        (PoseMode::WholeThenCrops, 3, true, 16),
    ] {
        let det = Detector::new(&DetectorOptions {
            threads: 1,
            pose: mode,
            max_pose_crops: max,
            crops_per_pass: per_pass,
            pose_all_people: all,
            ..DetectorOptions::default()
        })?;
        let (mut people, mut with, mut kps, mut usable, mut passes) = (0, 0, 0, 0, 0);
        for img in &imgs {
            let found = det.detect(img)?;
            let persons = found
                .iter()
                .filter(|d| d.class == svm_insert::detect::ObjectClass::Person);
            // MoveNet passes: the crop plan of the raw boxes (for WholeThenCrops an upper bound:
            // its crops are planned after the whole-image pass)
            let plan = movenet::CropPlan {
                max_crops: max,
                per_pass,
                all_people: all,
            };
            let raw = det.detect_boxes(img)?;
            let (w, h) = (img.width(), img.height());
            let n = match mode {
                PoseMode::WholeThenCrops => persons.clone().count().min(max),
                _ => movenet::plan_crops(&raw, w, h, plan, &det.options().usability).len(),
            };
            passes += match mode {
                PoseMode::WholeImage => 1,
                PoseMode::Crops => n.div_ceil(per_pass),
                _ => 1 + n.div_ceil(per_pass),
            };
            for d in persons {
                people += 1;
                usable += usize::from(d.usable);
                if let Some(k) = &d.keypoints {
                    with += 1;
                    kps += k.iter().filter(|p| p[2] >= 0.3).count();
                }
            }
        }
        let who = if all {
            "every person"
        } else {
            "references first"
        };
        println!("| {mode:?}, {per_pass} per pass, {who}, ≤ {max} crops | {people} | {with} | {kps} | {usable} | {passes} |");
    }
    Ok(())
}

fn load_nano() -> Result<tch::CModule, Box<dyn std::error::Error>> {
    load("nanodet-416.pt")
}

fn load_move() -> Result<tch::CModule, Box<dyn std::error::Error>> {
    load("movenet-multipose-256.pt")
}

fn load(name: &str) -> Result<tch::CModule, Box<dyn std::error::Error>> {
    let p = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("assets/models")
        .join(name);
    let mut m = tch::CModule::load(p)?;
    m.to(tch::Device::Cpu, Kind::Float, false);
    m.set_eval();
    Ok(m)
}
