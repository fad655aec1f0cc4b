//! Detection benchmark: `cargo run --release --example bench_detect [-- --iters N]`.
//!
//! Prints (1) model load time, first call and steady-state (median) forward time of NanoDet@416 and
//! MoveNet@256, and the whole detect step (`Detector::detect`: image → tensor, resize, both networks,
//! decoding, NMS, matching, usability) on a 1242×375 dash-cam-sized, a 1080p and a 12 MP photo (the
//! committed kite.jpg scaled), tiled (the default) and not, at 1 and 2 libtorch threads; (2) how many keypoints the pose modes find on the people of the
//! committed test photos (whole image vs crops around the person boxes).
//!
//! `--precision auto|f32|bf16` sets the networks' arithmetic (default `auto`: bf16 where the CPU has
//! it natively, `svm_insert_torch::detect::Precision`).
//!
//! `--labels DIR [--threads N] [--no-pose-check] [--scale S]` instead measures detection against
//! labelled frames (with `--scale`, shrunk by S, the labels and `DontCare` regions with them):
//! `DIR/gt.json`
//! in the development-set format (a list of frames with `file`, `objects` of `class`, `bbox_px`
//! `[x1, y1, x2, y2]`, `usable_reference`; e.g. `../shared/data/dev/kitti`) and, where present,
//! KITTI `DIR/label_2/<stem>.txt` for the `DontCare` regions. Prints the recall of the usable
//! references by class and height band (found: a detection of the same class at IoU ≥ 0.5; found
//! and usable: that detection also judged usable), the precision against every labelled object
//! (a detection matches one labelled object of a compatible class one-to-one at IoU ≥ 0.5; one
//! lying mostly in `DontCare` regions counts neither way, by two rules printed side by side: half of
//! it in a single region, as KITTI's devkit, or half of it in their union; any other counts
//! against), the frames
//! with at least one correct usable detection and the time per frame (`Detector::detect`), then
//! every miss and wrong box (and, with `BENCH_DETECT_VERBOSE` set, every correct one).
use std::path::Path;
use std::time::Instant;

use svm_insert_torch::detect::{
    movenet, nanodet, tiling, Detector, DetectorOptions, PoseMode, Precision,
};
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
    let precision = match arg_value(&args, "--precision") {
        Some(p) => svm_insert_torch::app::options::parse_precision(&p)?,
        None => Precision::Auto,
    };
    // Every detector below runs in this precision (`auto`: bf16 where the CPU has it natively).
    let base = DetectorOptions {
        precision,
        ..DetectorOptions::default()
    };
    if let Some(dir) = arg_value(&args, "--labels") {
        let threads = arg_value(&args, "--threads")
            .and_then(|s| s.parse().ok())
            .unwrap_or(2);
        let zoom_tiles = arg_value(&args, "--zoom-tiles")
            .and_then(|s| s.parse().ok())
            .unwrap_or(tiling::DEFAULT_ZOOM_TILES);
        let tile_score = arg_value(&args, "--tile-score")
            .and_then(|s| s.parse().ok())
            .unwrap_or(tiling::DEFAULT_TILE_SCORE_THRESHOLD);
        let max_tiles = arg_value(&args, "--max-tiles")
            .and_then(|s| s.parse().ok())
            .unwrap_or(tiling::DEFAULT_MAX_TILES);
        let t = tiling::Tiling {
            zoom_tiles,
            score_threshold: tile_score,
            max_tiles,
            ..tiling::Tiling::default()
        };
        let pose_check = !args.iter().any(|a| a == "--no-pose-check");
        let scale = arg_value(&args, "--scale").and_then(|s| s.parse().ok());
        return labels::run(Path::new(&dir), threads, t, pose_check, precision, scale);
    }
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
    let dash = image::imageops::resize(&kite, 1242, 375, image::imageops::FilterType::Triangle);
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!(
        "# bench_detect ({iters} iterations per steady-state median; loadavg {}; networks in {})",
        load.trim(),
        if precision.uses_bf16() { "bf16" } else { "f32" }
    );
    println!("| threads | what | load ms | first call ms | steady ms: median (min) |");
    println!("| --- | --- | --- | --- | --- |");
    for threads in [1usize, 2] {
        let opts = DetectorOptions {
            threads,
            ..base.clone()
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
        for (name, img) in [
            ("1242×375", &dash),
            ("1920×1080", &hd),
            ("4000×3000", &mp12),
        ] {
            let pre = median(
                (0..iters)
                    .map(|_| {
                        time(|| -> Result<(), svm_insert_torch::detect::DetectError> {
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
            let tiles = tiling::plan_tiles(img.width(), img.height(), &opts.tiling).len();
            let zoomed = tiling::plan_zoom_tiles(img.width(), img.height(), &opts.tiling).len();
            println!(
                "| {threads} | detect step {name} ({:?}, default: {tiles} tiles + {zoomed} zoomed, {} MoveNet pass(es)) | {load_ms:.0} | {first:.0} | {steady} |",
                opts.pose,
                crops.div_ceil(opts.crops_per_pass)
            );
            if zoomed > 0 {
                let unzoomed = Detector::new(&DetectorOptions {
                    threads,
                    tiling: tiling::Tiling {
                        zoom_tiles: 0,
                        ..tiling::Tiling::default()
                    },
                    ..base.clone()
                })?;
                let steady = median(
                    (0..iters)
                        .map(|_| time(|| unzoomed.detect(img)).1)
                        .collect(),
                );
                println!("| {threads} | detect step {name} ({tiles} tiles, no zoomed band) | | | {steady} |");
            }
            if tiles > 0 {
                let untiled = Detector::new(&DetectorOptions {
                    threads,
                    tiling: tiling::Tiling::off(),
                    ..base.clone()
                })?;
                let steady = median((0..iters).map(|_| time(|| untiled.detect(img)).1).collect());
                println!("| {threads} | detect step {name} (no tiles) | | | {steady} |");
            }
        }
        let whole = Detector::new(&DetectorOptions {
            threads,
            pose: PoseMode::WholeImage,
            ..base.clone()
        })?;
        let steady = median((0..iters).map(|_| time(|| whole.detect(&hd)).1).collect());
        println!("| {threads} | detect step 1920×1080 (WholeImage) | | | {steady} |");
        for (label, o) in [
            (
                "Crops, every person cropped",
                DetectorOptions {
                    threads,
                    pose_all_people: true,
                    ..base.clone()
                },
            ),
            (
                "Crops, 6 crops per pass",
                DetectorOptions {
                    threads,
                    crops_per_pass: 6,
                    ..base.clone()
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
            ..base.clone()
        })?;
        let (mut people, mut with, mut kps, mut usable, mut passes) = (0, 0, 0, 0, 0);
        for img in &imgs {
            let found = det.detect(img)?;
            let persons = found
                .iter()
                .filter(|d| d.class == svm_insert_torch::detect::ObjectClass::Person);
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

fn arg_value(args: &[String], name: &str) -> Option<String> {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .cloned()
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

#[path = "support/labelled.rs"]
mod labelled;

/// `--labels DIR`: recall, precision and time per frame against labelled frames.
mod labels {
    use std::collections::BTreeMap;
    use std::path::Path;
    use std::time::Instant;

    use svm_insert_torch::detect::{iou, Detection, Detector, DetectorOptions, ObjectClass};

    /// The usual detection criterion (PASCAL VOC, KITTI's 2D benchmark for pedestrians).
    const MATCH_IOU: f64 = 0.5;
    /// A detection lies in `DontCare` regions when more than this fraction of its area is inside
    /// them: KITTI's devkit (`evaluate_object.cpp`, `boxoverlap(det, dc, 0) > 0.5`, the
    /// intersection over the detection's area) asks it of a single region; the union rule of the
    /// same fraction is printed beside it ([`DontCareRule`]).
    const DONT_CARE_FRACTION: f64 = 0.5;

    /// How a detection that matches no labelled object is found to lie in `DontCare` regions.
    /// KITTI's annotators mark a row of distant or hidden cars as several adjacent `DontCare`
    /// boxes, one per car or group; a detection of one car-sized stretch of such a row can lie
    /// across two of them with neither holding half of it. The issue's "DontCare regions neither
    /// count for nor against" reads naturally as the regions' area, their union; KITTI's own
    /// per-region rule is kept as the first number. (KITTI also ignores detections under its
    /// minimum height, 25 px at its moderate level; not done here: the detector reports cars
    /// from 12 px and uses them as references, so their wrong boxes count.)
    #[derive(Clone, Copy)]
    enum DontCareRule {
        /// More than [`DONT_CARE_FRACTION`] of the detection inside one region (KITTI's devkit).
        PerRegion,
        /// More than [`DONT_CARE_FRACTION`] of the detection inside the union of the regions.
        Union,
    }

    impl DontCareRule {
        fn ignores(self, d: &[f64; 4], regions: &[[f64; 4]]) -> bool {
            let limit = DONT_CARE_FRACTION * svm_insert_torch::detect::area(d);
            match self {
                Self::PerRegion => regions
                    .iter()
                    .any(|c| svm_insert_torch::detect::intersection(d, c) > limit),
                Self::Union => svm_insert_torch::detect::covered_by_union(d, regions) > limit,
            }
        }
    }
    /// Smallest usable references the targets count (the bands): cars 25 px, people 40 px.
    const MIN_CAR_PX: f64 = 25.0;
    /// See [`MIN_CAR_PX`].
    const MIN_PERSON_PX: f64 = 40.0;

    /// The detector class of a labelled reference (Car, Pedestrian).
    fn reference_class(label: &str) -> Option<ObjectClass> {
        super::labelled::reference_class(label).map(|c| match c {
            svm_insert::objects::ObjectClass::Car => ObjectClass::Car,
            svm_insert::objects::ObjectClass::Person => ObjectClass::Person,
        })
    }

    /// Whether a detection of `class` on a labelled object of class `label` is a correct box: a
    /// person box on a pedestrian, a sitting person or a cyclist; a car box on a car or a van
    /// (KITTI's vans are minivans and MPVs, COCO's "car"). A person or car box on a truck, tram or
    /// anything else is a class confusion and counts against.
    fn compatible(class: ObjectClass, label: &str) -> bool {
        let l = label.to_ascii_lowercase();
        match class {
            ObjectClass::Person => matches!(
                l.as_str(),
                "pedestrian" | "person" | "person_sitting" | "cyclist"
            ),
            ObjectClass::Car => matches!(l.as_str(), "car" | "van"),
        }
    }

    fn band(class: ObjectClass, h: f64) -> &'static str {
        match class {
            ObjectClass::Car if h < MIN_CAR_PX => "car < 25 px",
            ObjectClass::Car if h < 50.0 => "car 25–50 px",
            ObjectClass::Car => "car ≥ 50 px",
            ObjectClass::Person if h < MIN_PERSON_PX => "person < 40 px",
            ObjectClass::Person if h < 80.0 => "person 40–80 px",
            ObjectClass::Person => "person ≥ 80 px",
        }
    }

    fn in_target(class: ObjectClass, h: f64) -> bool {
        match class {
            ObjectClass::Car => h >= MIN_CAR_PX,
            ObjectClass::Person => h >= MIN_PERSON_PX,
        }
    }

    /// KITTI `DontCare` boxes of a frame's `label_2/<stem>.txt` (none when absent).
    fn dont_care(dir: &Path, file: &str) -> Vec<[f64; 4]> {
        let stem = Path::new(file)
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or_default();
        let text = std::fs::read_to_string(dir.join("label_2").join(format!("{stem}.txt")))
            .unwrap_or_default();
        text.lines()
            .filter_map(|l| {
                let f: Vec<&str> = l.split_whitespace().collect();
                if f.first() != Some(&"DontCare") || f.len() < 8 {
                    return None;
                }
                let v: Vec<f64> = f[4..8].iter().filter_map(|x| x.parse().ok()).collect();
                (v.len() == 4).then(|| [v[0], v[1], v[2], v[3]])
            })
            .collect()
    }

    #[derive(Default)]
    struct Counts {
        refs: usize,
        found: usize,
        usable: usize,
    }

    pub fn run(
        dir: &Path,
        threads: usize,
        tiling: svm_insert_torch::detect::tiling::Tiling,
        pose_check: bool,
        precision: svm_insert_torch::detect::Precision,
        scale: Option<f64>,
    ) -> Result<(), Box<dyn std::error::Error>> {
        let frames = super::labelled::read_frames(dir, scale, None)?;
        let defaults = DetectorOptions {
            precision,
            ..DetectorOptions::default()
        };
        let det = Detector::new(&DetectorOptions {
            threads,
            tiling,
            pose_check: defaults.pose_check.filter(|_| pose_check),
            ..defaults
        })?;
        // box-edge errors of the correct boxes (|top − label top|, |bottom − label bottom|, px) by
        // class and label height band
        // (and the box's own σ of its top and bottom edges, `box_noise_px`, px)
        let mut edges: BTreeMap<&str, Vec<[f64; 4]>> = BTreeMap::new();
        let mut bands: BTreeMap<&str, Counts> = BTreeMap::new();
        let (mut target, mut all) = (Counts::default(), Counts::default());
        let (mut tp, mut fp, mut ignored) = (0usize, 0usize, 0usize);
        let (mut usable_tp, mut usable_fp) = (0usize, 0usize);
        // the same by the union rule
        let (mut fp_union, mut ignored_union, mut usable_fp_union) = (0usize, 0usize, 0usize);
        let (mut frames_ref, mut frames_any) = (0usize, 0usize);
        let mut times = Vec::new();
        let mut lines = Vec::new();
        for f in &frames {
            let img = image::open(dir.join(&f.file))?.to_rgb8();
            let img = f.photo_of(img);
            // one untimed call per frame size would hide the first call's cost; the detector is warm
            // after the first frame, and every frame has the same size class
            let t = Instant::now();
            let dets = det.detect(&img)?;
            times.push(t.elapsed().as_secs_f64() * 1e3);
            let [sx, sy] = f.shrunk_by.unwrap_or([1.0, 1.0]);
            let dc: Vec<[f64; 4]> = (dont_care(dir, &f.file).into_iter())
                .map(|b| [b[0] * sx, b[1] * sy, b[2] * sx, b[3] * sy])
                .collect();
            // precision: one-to-one greedy matching, best score first
            let mut order: Vec<usize> = (0..dets.len()).collect();
            order.sort_by(|&a, &b| dets[b].score.total_cmp(&dets[a].score));
            let mut taken = vec![false; f.objects.len()];
            let mut correct = vec![false; dets.len()];
            for &di in &order {
                let d: &Detection = &dets[di];
                let best = f
                    .objects
                    .iter()
                    .enumerate()
                    .filter(|(oi, o)| !taken[*oi] && compatible(d.class, &o.class))
                    .map(|(oi, o)| (oi, iou(&d.bbox_px, &o.bbox_px)))
                    .filter(|&(_, v)| v >= MATCH_IOU)
                    .max_by(|a, b| a.1.total_cmp(&b.1));
                if let Some((oi, _)) = best {
                    if std::env::var_os("BENCH_DETECT_VERBOSE").is_some() {
                        lines.push(format!(
                            "  {}: correct {:?} {:?} score {:.2} ({})",
                            f.file,
                            d.class,
                            d.bbox_px.map(|v| v.round()),
                            d.score,
                            d.reason
                        ));
                    }
                    let o = &f.objects[oi];
                    edges
                        .entry(band(d.class, o.bbox_px[3] - o.bbox_px[1]))
                        .or_default()
                        .push([
                            (d.bbox_px[1] - o.bbox_px[1]).abs(),
                            (d.bbox_px[3] - o.bbox_px[3]).abs(),
                            d.box_noise_px.map_or(f64::NAN, |n| n.top),
                            d.box_noise_px.map_or(f64::NAN, |n| n.bottom),
                        ]);
                    taken[oi] = true;
                    correct[di] = true;
                    tp += 1;
                    usable_tp += usize::from(d.usable);
                } else {
                    let per_region = DontCareRule::PerRegion.ignores(&d.bbox_px, &dc);
                    let union = DontCareRule::Union.ignores(&d.bbox_px, &dc);
                    if per_region {
                        ignored += 1;
                    } else {
                        fp += 1;
                        usable_fp += usize::from(d.usable);
                    }
                    if union {
                        ignored_union += 1;
                    } else {
                        fp_union += 1;
                        usable_fp_union += usize::from(d.usable);
                    }
                    if !per_region {
                        let area = svm_insert_torch::detect::area(&d.bbox_px);
                        lines.push(format!(
                            "  {}: unmatched {:?} {:?} score {:.2} ({}); in DontCare: {:.2} in one region, {:.2} in their union{}",
                            f.file,
                            d.class,
                            d.bbox_px.map(|v| v.round()),
                            d.score,
                            d.reason,
                            dc.iter()
                                .map(|c| svm_insert_torch::detect::intersection(&d.bbox_px, c))
                                .fold(0.0, f64::max)
                                / area.max(1e-9),
                            svm_insert_torch::detect::covered_by_union(&d.bbox_px, &dc)
                                / area.max(1e-9),
                            if union { " (ignored by the union rule)" } else { "" }
                        ));
                    }
                }
            }
            frames_any += usize::from(dets.iter().any(|d| d.usable));
            frames_ref += usize::from(dets.iter().zip(&correct).any(|(d, &c)| c && d.usable));
            // recall of the usable references
            for o in f.objects.iter().filter(|o| o.usable_reference) {
                let Some(class) = reference_class(&o.class) else {
                    continue;
                };
                let h = o.bbox_px[3] - o.bbox_px[1];
                let hit = dets
                    .iter()
                    .filter(|d| d.class == class)
                    .map(|d| (d, iou(&d.bbox_px, &o.bbox_px)))
                    .filter(|&(_, v)| v >= MATCH_IOU)
                    .max_by(|a, b| a.1.total_cmp(&b.1));
                let usable = hit.is_some_and(|(d, _)| d.usable);
                if hit.is_none() {
                    lines.push(format!(
                        "  {}: missed {:?} {:?} ({h:.0} px)",
                        f.file,
                        class,
                        o.bbox_px.map(|v| v.round())
                    ));
                } else if !usable {
                    lines.push(format!(
                        "  {}: found, not usable {:?} {:?} ({h:.0} px): {}",
                        f.file,
                        class,
                        o.bbox_px.map(|v| v.round()),
                        hit.map(|(d, _)| d.reason.as_str()).unwrap_or_default()
                    ));
                }
                let add = |c: &mut Counts| {
                    c.refs += 1;
                    c.found += usize::from(hit.is_some());
                    c.usable += usize::from(usable);
                };
                add(bands.entry(band(class, h)).or_default());
                add(&mut all);
                if in_target(class, h) {
                    add(&mut target);
                }
            }
        }
        let pct = |a: usize, b: usize| {
            if b == 0 {
                "—".to_string()
            } else {
                format!("{:.1} %", 100.0 * a as f64 / b as f64)
            }
        };
        let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
        println!(
            "# bench_detect --labels {} ({} frames, {threads} threads; loadavg {})",
            dir.display(),
            frames.len(),
            load.trim()
        );
        println!("| usable references | count | found (IoU ≥ 0.5) | found and judged usable |");
        println!("| --- | --- | --- | --- |");
        for (name, c) in &bands {
            println!(
                "| {name} | {} | {} ({}) | {} ({}) |",
                c.refs,
                c.found,
                pct(c.found, c.refs),
                c.usable,
                pct(c.usable, c.refs)
            );
        }
        for (name, c) in [
            ("**target bands** (cars ≥ 25 px, people ≥ 40 px)", &target),
            ("all", &all),
        ] {
            println!(
                "| {name} | {} | {} ({}) | {} ({}) |",
                c.refs,
                c.found,
                pct(c.found, c.refs),
                c.usable,
                pct(c.usable, c.refs)
            );
        }
        println!();
        println!("| detections | correct | wrong | in DontCare | precision |");
        println!("| --- | --- | --- | --- | --- |");
        println!(
            "| all, DontCare per region (KITTI devkit) | {tp} | {fp} | {ignored} | {} |",
            pct(tp, tp + fp)
        );
        println!(
            "| all, DontCare union | {tp} | {fp_union} | {ignored_union} | {} |",
            pct(tp, tp + fp_union)
        );
        println!(
            "| judged usable, per region | {usable_tp} | {usable_fp} | | {} |",
            pct(usable_tp, usable_tp + usable_fp)
        );
        println!(
            "| judged usable, union | {usable_tp} | {usable_fp_union} | | {} |",
            pct(usable_tp, usable_tp + usable_fp_union)
        );
        println!();
        times.sort_by(f64::total_cmp);
        let mean = times.iter().sum::<f64>() / times.len().max(1) as f64;
        println!(
            "frames with a correct usable detection: {frames_ref} of {} (with any usable detection: {frames_any}); \
             detect time per frame: median {:.0} ms, mean {mean:.0} ms, max {:.0} ms (first frame included)",
            frames.len(),
            times.get(times.len() / 2).copied().unwrap_or(0.0),
            times.last().copied().unwrap_or(0.0),
        );
        println!();
        println!("| box-edge error of the correct boxes, px | boxes | top: median (p90) | bottom: median (p90) | the boxes' own σ, top: median (p90) | σ, bottom |");
        println!("| --- | --- | --- | --- | --- | --- |");
        for (name, e) in &edges {
            let q = |k: usize| {
                let mut v: Vec<f64> = e.iter().map(|p| p[k]).collect();
                v.sort_by(f64::total_cmp);
                let at = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
                format!("{:.1} ({:.1})", at(0.5), at(0.9))
            };
            println!(
                "| {name} | {} | {} | {} | {} | {} |",
                e.len(),
                q(0),
                q(1),
                q(2),
                q(3)
            );
        }
        // how well each box's σ predicts its edges' errors, over every correct box: the edge's own
        // σ, and the mean of the two (one σ for both edges)
        let all_edges: Vec<[f64; 4]> = edges.values().flatten().copied().collect();
        let sigma = |p: &[f64; 4], k: usize, own: bool| {
            if own {
                p[2 + k]
            } else {
                0.5 * (p[2] + p[3])
            }
        };
        let corr = |k: usize, own: bool| {
            let n = all_edges.len() as f64;
            let (mx, my) = (
                all_edges.iter().map(|p| sigma(p, k, own)).sum::<f64>() / n,
                all_edges.iter().map(|p| p[k]).sum::<f64>() / n,
            );
            let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
            for p in &all_edges {
                let x = sigma(p, k, own);
                sxy += (x - mx) * (p[k] - my);
                sxx += (x - mx).powi(2);
                syy += (p[k] - my).powi(2);
            }
            sxy / (sxx * syy).sqrt()
        };
        let rms_z = |k: usize, own: bool| {
            (all_edges
                .iter()
                .map(|p| (p[k] / sigma(p, k, own)).powi(2))
                .sum::<f64>()
                / all_edges.len() as f64)
                .sqrt()
        };
        if all_edges.len() > 2 {
            for (own, what) in [
                (true, "each edge's own σ"),
                (false, "the mean of the two σ"),
            ] {
                println!(
                    "{what} against the errors, {} correct boxes: correlation with |error| top {:.2}, bottom {:.2}; RMS of error / σ top {:.2}, bottom {:.2}",
                    all_edges.len(),
                    corr(0, own),
                    corr(1, own),
                    rms_z(0, own),
                    rms_z(1, own)
                );
            }
        }
        println!();
        println!("misses and wrong boxes:");
        for l in lines {
            println!("{l}");
        }
        Ok(())
    }
}
