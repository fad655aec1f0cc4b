//! The metric camera on real photos with ground truth, the way the CLI computes it: calibration
//! from the photo's lines and EXIF, people and cars from labelled boxes or the built-in detector,
//! then the estimate (`svm_insert::app::photo::estimate_photo_with`).
//!
//! `cargo run --release --example bench_real -- DIR [--methods map,learned,auto] [--no-detect]
//! [--no-labels] [--true-horizon] [--true-camera] [--per-frame] [--threads N]
//! [--precision auto|f32|bf16] [--scale S | --crop C]`
//!
//! `DIR` holds `gt.json`: a list of frames with `file` (relative to `DIR`), `width`, `height`,
//! `focal_px`, optionally `principal_point_px`, `horizon.{y_at_left_px, y_at_right_px}`,
//! `camera_height_m`, and `objects` (`class` Car/Pedestrian/…, `bbox_px` [x1, y1, x2, y2],
//! `height_m`, `usable_reference`) — the format of the development sets (KITTI, York Urban).
//! Prints, per box source (labelled / detected) and method: frames answered and how many of them
//! measured the height from references, the camera-height error (mean / median / bias, metres),
//! the object-height error of the usable labelled objects (mean, metres; detections matched at
//! IoU ≥ 0.5), the horizon AUC (the estimate's horizon: the ground plane's) and the level
//! horizon's AUC (`svm_insert::estimate::level_horizon`: the lines' level, beside the ground the
//! boxes stand on; the KITTI truth is the LiDAR road plane, the York Urban truth the line
//! through the photos' horizontal vanishing points), the median focal and vertical-FOV errors and the time per frame. With labelled
//! boxes, every labelled car and pedestrian is given, usable as `usable_reference` says.
//! `--per-frame` also lists, per frame, how far the usable references stand above (+) or below (−)
//! the ground-truth road plane where `DIR/label_2` has KITTI's 3-D labels
//! (`labelled::ground_offsets`). `--true-horizon` adds a row with the labelled boxes and the ground-truth horizon (its row at
//! the centre column and its roll given, as `--horizon-y`/`--roll` would): the floor that a
//! perfect horizon leaves to the boxes and the height priors. `--true-camera` adds a row with the
//! whole ground-truth camera given (horizon, roll, focal, principal point and camera height): its
//! object-height error is what the boxes, the height priors and one ground plane leave when the
//! camera is exactly right (its camera-height error is zero by construction). `--scale S`
//! (0 < S ≤ 1) measures the same frames shrunk by S, their ground truth scaled with them
//! (`labelled::scaled_gt`): how the estimate holds up on small photos. `--crop C` measures the
//! centre C of every frame, its ground truth moved with it and the objects not wholly inside
//! dropped (`labelled::cropped_gt`): a zoomed (telephoto) photo of the same scene.

use std::path::{Path, PathBuf};
use std::time::Instant;

use svm_insert::app::options::{parse_precision, CameraOptions, InputOptions};
use svm_insert::app::photo::{estimate_photo_with, make_detector, PhotoEstimate};
use svm_insert::camera::vfov_from_focal;
use svm_insert::detect::{Detector, Precision};
use svm_insert::estimate::{horizon_auc, horizon_error, Method, Source};
use svm_insert::io;
use svm_insert::objects::Object;

#[path = "support/labelled.rs"]
mod labelled;
use labelled::{ground_offsets, read_frames, reference_class, Frame};

/// Matching of detections to labelled objects (the usual detection criterion).
const MATCH_IOU: f64 = 0.5;

fn iou(a: &[f64; 4], b: &[f64; 4]) -> f64 {
    let w = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let h = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let inter = w * h;
    let area = |r: &[f64; 4]| (r[2] - r[0]).max(0.0) * (r[3] - r[1]).max(0.0);
    inter / (area(a) + area(b) - inter).max(1e-9)
}

/// What of the ground-truth camera a row gives the estimator.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Given {
    /// Nothing: the calibration and the boxes decide.
    Nothing,
    /// The horizon row at the centre column and its roll.
    Horizon,
    /// The horizon, roll, focal, principal point and camera height.
    Camera,
}

/// One frame's result under one setting.
struct Result1 {
    h_err: Option<f64>,
    from_refs: bool,
    obj_errs: Vec<f64>,
    horizon_err: Option<f64>,
    level_err: Option<f64>,
    focal_err: f64,
    vfov_err_deg: f64,
    ms: f64,
    h_cam: f64,
}

fn measure(frame: &Frame, pe: &PhotoEstimate, labelled: bool, ms: f64) -> Result1 {
    let cam = &pe.estimate.camera;
    let h_cam = cam.camera.height_m;
    let line = cam.camera.horizon_line();
    let mut obj_errs = Vec::new();
    for (gi, g) in frame.objects.iter().enumerate() {
        let (Some(h), true, Some(_)) = (g.height_m, g.usable_reference, reference_class(&g.class))
        else {
            continue;
        };
        // Labelled runs give the usable labelled objects in order: index = rank among them.
        let index = if labelled {
            frame.objects[..gi]
                .iter()
                .filter(|o| reference_class(&o.class).is_some())
                .count()
        } else {
            match pe
                .objects
                .iter()
                .enumerate()
                .map(|(i, o)| (i, iou(&o.bbox, &g.bbox_px)))
                .filter(|&(_, v)| v >= MATCH_IOU)
                .max_by(|a, b| a.1.total_cmp(&b.1))
            {
                Some((i, _)) => i,
                None => continue,
            }
        };
        if let Some(o) = pe.estimate.objects.iter().find(|o| o.index == index) {
            if o.used {
                obj_errs.push((o.height_m - h).abs());
            }
        }
    }
    Result1 {
        h_err: frame.camera_height_m.map(|t| h_cam - t),
        from_refs: cam.height_source == Source::Objects,
        obj_errs,
        horizon_err: frame.horizon.as_ref().map(|g| {
            horizon_error(
                (line.y_at_left, line.y_at_right),
                (g.y_at_left_px, g.y_at_right_px),
                frame.height,
            )
        }),
        level_err: frame.horizon.as_ref().map(|g| {
            horizon_error(
                (pe.level.line.y_at_left, pe.level.line.y_at_right),
                (g.y_at_left_px, g.y_at_right_px),
                frame.height,
            )
        }),
        focal_err: (cam.camera.focal_px - frame.focal_px).abs() / frame.focal_px,
        vfov_err_deg: (vfov_from_focal(cam.camera.focal_px, frame.height).unwrap_or(f64::NAN)
            - vfov_from_focal(frame.focal_px, frame.height).unwrap_or(f64::NAN))
        .abs()
        .to_degrees(),
        ms,
        h_cam,
    }
}

fn median(v: &[f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    }
}

fn mean(v: &[f64]) -> f64 {
    if v.is_empty() {
        f64::NAN
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

fn fail(msg: String) -> ! {
    eprintln!("bench_real: {msg}");
    std::process::exit(2)
}

fn objects_file(dir: &Path, n: usize, frame: &Frame) -> PathBuf {
    let list: Vec<Object> = frame
        .objects
        .iter()
        .filter_map(|g| {
            reference_class(&g.class).map(|class| {
                let mut o = Object::new(class, g.bbox_px);
                o.usable = g.usable_reference;
                o
            })
        })
        .collect();
    let path = dir.join(format!("frame-{n}.objects.json"));
    let text = serde_json::to_string(&list).unwrap_or_else(|e| fail(e.to_string()));
    std::fs::write(&path, text).unwrap_or_else(|e| fail(format!("{}: {e}", path.display())));
    path
}

fn main() {
    let mut args = std::env::args().skip(1);
    let mut dir: Option<PathBuf> = None;
    let mut methods = vec![Method::Map, Method::Learned, Method::Auto];
    let (mut labels, mut detect, mut per_frame, mut true_horizon) = (true, true, false, false);
    let mut true_camera = false;
    let mut threads = 1usize;
    let mut precision = Precision::Auto;
    let (mut scale, mut crop): (Option<f64>, Option<f64>) = (None, None);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--scale" | "--crop" => {
                let v = Some(
                    args.next()
                        .and_then(|t| t.parse().ok())
                        .unwrap_or_else(|| fail(format!("{a} needs a number in (0, 1]"))),
                );
                if a == "--scale" {
                    scale = v
                } else {
                    crop = v
                }
            }
            "--methods" => {
                let v = args
                    .next()
                    .unwrap_or_else(|| fail("--methods needs a list".into()));
                methods = v
                    .split(',')
                    .map(|m| m.parse().unwrap_or_else(|e: String| fail(e)))
                    .collect();
            }
            "--no-detect" => detect = false,
            "--no-labels" => labels = false,
            "--per-frame" => per_frame = true,
            "--true-horizon" => true_horizon = true,
            "--true-camera" => true_camera = true,
            "--threads" => {
                threads = args
                    .next()
                    .and_then(|t| t.parse().ok())
                    .unwrap_or_else(|| fail("--threads needs a number".into()))
            }
            "--precision" => {
                precision = args
                    .next()
                    .ok_or_else(|| "--precision needs auto, f32 or bf16".to_string())
                    .and_then(|p| parse_precision(&p))
                    .unwrap_or_else(|e| fail(e))
            }
            _ if dir.is_none() => dir = Some(PathBuf::from(a)),
            other => fail(format!("unknown argument {other:?}")),
        }
    }
    let dir = dir.unwrap_or_else(|| fail("usage: bench_real DIR [options]".into()));
    let frames: Vec<Frame> = read_frames(&dir, scale, crop).unwrap_or_else(|e| fail(e));
    let scratch = std::env::temp_dir().join(format!("bench-real-{}", std::process::id()));
    std::fs::create_dir_all(&scratch).unwrap_or_else(|e| fail(e.to_string()));
    let detector: Option<Detector> = detect.then(|| {
        make_detector(&InputOptions {
            threads,
            precision,
            ..InputOptions::default()
        })
        .unwrap_or_else(|e| fail(format!("detector: {e}")))
    });
    let photos: Vec<(
        PathBuf,
        image::RgbImage,
        Option<svm_insert::calibrate::ExifInfo>,
    )> = frames
        .iter()
        .map(|f| {
            let p = dir.join(&f.file);
            let (img, exif) =
                io::load_photo(&p, io::DEFAULT_MAX_PIXELS).unwrap_or_else(|e| fail(e.to_string()));
            let img = f.photo_of(img);
            (p, img, exif)
        })
        .collect();

    let mut sources: Vec<(&str, bool, Given)> = Vec::new();
    if labels {
        sources.push(("labelled", true, Given::Nothing));
    }
    if true_horizon {
        sources.push(("lab+gt-hz", true, Given::Horizon));
    }
    if true_camera {
        sources.push(("lab+gt-cam", true, Given::Camera));
    }
    if detect {
        sources.push(("detected", false, Given::Nothing));
    }
    println!(
        "{} frames from {}; camera-height error = estimate − truth (m); object heights of the \
         usable labelled cars and pedestrians",
        frames.len(),
        dir.display()
    );
    println!();
    println!(
        "| boxes    | method     | answered | from refs | h_cam err mean | median | bias   | obj err mean | horizon AUC | level AUC | focal err med | vfov err med | ms/frame |"
    );
    println!(
        "|----------|------------|---------:|----------:|---------------:|-------:|-------:|-------------:|------------:|----------:|--------------:|-------------:|---------:|"
    );
    let mut per_frame_rows = Vec::new();
    // per frame, the range of its references' offsets from the road plane (its labels read once)
    let ground: Vec<String> = frames
        .iter()
        .map(|frame| {
            let off = ground_offsets(&dir, frame);
            let (lo, hi) = off
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
                    (a.min(v), b.max(v))
                });
            if off.is_empty() {
                "—".to_string()
            } else {
                format!("{lo:+.2} … {hi:+.2}")
            }
        })
        .collect();
    for &(label, labelled, truth) in &sources {
        for &method in &methods {
            let mut results = Vec::new();
            let mut failures = 0;
            for (n, (frame, (path, img, exif))) in frames.iter().zip(&photos).enumerate() {
                let given = frame
                    .horizon
                    .as_ref()
                    .filter(|_| truth != Given::Nothing)
                    .map(|g| {
                        let w = f64::from(img.width());
                        let y_mid = 0.5 * (g.y_at_left_px + g.y_at_right_px);
                        let roll_deg = ((g.y_at_left_px - g.y_at_right_px) / w).atan().to_degrees();
                        (y_mid, roll_deg)
                    });
                let opts = CameraOptions {
                    objects: labelled.then(|| objects_file(&scratch, n, frame)),
                    method,
                    horizon_y: given.map(|g| g.0),
                    roll: given.map(|g| g.1),
                    ..CameraOptions::default()
                };
                let opts = if truth == Given::Camera {
                    CameraOptions {
                        focal_px: Some(frame.focal_px),
                        principal_point: frame.principal_point_px.map(|[x, y]| (x, y)),
                        camera_height: frame.camera_height_m,
                        ..opts
                    }
                } else {
                    opts
                };
                let t0 = Instant::now();
                let r = estimate_photo_with(
                    path,
                    img,
                    exif.as_ref(),
                    &opts,
                    detector.as_ref().filter(|_| !labelled),
                );
                let ms = t0.elapsed().as_secs_f64() * 1e3;
                match r {
                    Ok(pe) => {
                        let m = measure(frame, &pe, labelled, ms);
                        if per_frame {
                            let off = &ground[n];
                            per_frame_rows.push(format!(
                                "| {label:<8} | {:<10} | {:<16} | {:>6.2} | {:>6} | {:>5} | {:>8} | {:>8} | {off:>13} |",
                                format!("{method:?}").to_lowercase(),
                                frame.file,
                                m.h_cam,
                                m.h_err.map_or("—".into(), |e| format!("{e:+.2}")),
                                if m.from_refs { "refs" } else { "prior" },
                                m.horizon_err
                                    .map_or("—".into(), |e| format!("{:.1}", e * frame.height)),
                                m.level_err
                                    .map_or("—".into(), |e| format!("{:.1}", e * frame.height)),
                            ));
                        }
                        results.push(m);
                    }
                    Err(e) => {
                        failures += 1;
                        eprintln!("{}: {e}", frame.file);
                    }
                }
            }
            let h_errs: Vec<f64> = results.iter().filter_map(|r| r.h_err).collect();
            let abs: Vec<f64> = h_errs.iter().map(|e| e.abs()).collect();
            let obj: Vec<f64> = results.iter().flat_map(|r| r.obj_errs.clone()).collect();
            let hz: Vec<f64> = results.iter().filter_map(|r| r.horizon_err).collect();
            let lz: Vec<f64> = results.iter().filter_map(|r| r.level_err).collect();
            let focal: Vec<f64> = results.iter().map(|r| r.focal_err).collect();
            let vfov: Vec<f64> = results.iter().map(|r| r.vfov_err_deg).collect();
            let dash = |v: f64, d: usize| {
                if v.is_finite() {
                    format!("{v:.d$}")
                } else {
                    "—".into()
                }
            };
            println!(
                "| {label:<8} | {:<10} | {:>5}/{:<2} | {:>9} | {:>14} | {:>6} | {:>6} | {:>12} | {:>10}% | {:>8}% | {:>12}% | {:>11}° | {:>8.0} |",
                format!("{method:?}").to_lowercase(),
                results.len(),
                results.len() + failures,
                results.iter().filter(|r| r.from_refs).count(),
                dash(mean(&abs), 3),
                dash(median(&abs), 3),
                dash(mean(&h_errs), 3),
                dash(mean(&obj), 3),
                dash(100.0 * horizon_auc(&hz), 1),
                dash(100.0 * horizon_auc(&lz), 1),
                dash(100.0 * median(&focal), 1),
                dash(median(&vfov), 2),
                mean(&results.iter().map(|r| r.ms).collect::<Vec<_>>()),
            );
        }
    }
    if per_frame {
        println!();
        println!(
            "| boxes    | method     | frame            | h_cam  | error  | from  | horizon px | level px | refs' ground vs road plane, m |"
        );
        println!(
            "|----------|------------|------------------|-------:|-------:|-------|-----------:|---------:|--------------:|"
        );
        for r in per_frame_rows {
            println!("{r}");
        }
    }
    let _ = std::fs::remove_dir_all(&scratch);
}
