//! Benchmark of the automatic calibration on a folder of photos with a `gt.json` (the format of
//! the York Urban development set: `file`, `width`, `height`, `focal_px` and/or `vfov_deg`,
//! `horizon.y_at_left_px`, `horizon.y_at_right_px`, optional `roll_deg`).
//!
//! ```text
//! cargo run --release --example bench_calibrate -- DIR [--split all|even|odd] [--per-image]
//! ```
//!
//! Prints the horizon AUC (max error at x = 0 and x = W over the image height, area under the
//! cumulative curve on [0, 0.25], 100 % = perfect; Barinova et al., Lezama et al., Workman et
//! al.), the median and 90th-percentile horizon error, the vfov and roll median absolute errors,
//! the fraction of images with VPs, the calibrated sigmas (median |error|/sigma, 0.67 if the sigmas
//! are right), the time per image, and the time on a 12-megapixel (4000 × 3000) upscaled copy.
//! `--split even|odd` keeps the entries with even/odd index in `gt.json` (tune on one, check on
//! the other). `--gt-principal-point` gives the calibration its known principal point from
//! `principal_point_px` (known-intrinsics setting; the default is the blind image centre).
//! `--dump-segments IMAGE` prints the LSD segments as CSV instead (for comparisons).
//! `--with-objects` also runs the whole estimate (`svm_insert::cli::estimate_photo_with`: the
//! built-in detector's people and cars fused with the calibration by the MAP estimator) and
//! prints the horizon AUC of the fused camera; photos without a usable person keep the
//! calibration's horizon.
//! Environment `BENCH_VPS=1` (with `--per-image`) prints the VPs and horizons per image.

use std::path::PathBuf;

use clap::Parser;
use std::time::Instant;

use svm_insert::calibrate::{calibrate, load_oriented, Source, UserCamera};

/// Largest horizon error of the AUC metric, in image heights (the standard 0.25).
const AUC_MAX_ERROR: f64 = 0.25;

/// The estimator's camera options with their defaults (as the CLI parses them).
#[derive(clap::Parser)]
struct Wrap {
    #[command(flatten)]
    camera: svm_insert::cli::CameraArgs,
}

fn percentile(v: &[f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let i = ((s.len() - 1) as f64 * q).round() as usize;
    s[i]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    // Diagnostic mode: `--dump-segments IMAGE` prints the LSD segments as CSV (x1,y1,x2,y2,width,
    // -log10 NFA) in the crate's pixel convention, for comparison with other LSD implementations.
    if let Some(i) = args.iter().position(|a| a == "--dump-segments") {
        let path = args.get(i + 1).ok_or("--dump-segments IMAGE")?;
        let (img, _) = load_oriented(path)?;
        for s in svm_insert::calibrate::detect_segments(&img) {
            println!(
                "{:.3},{:.3},{:.3},{:.3},{:.3},{:.2}",
                s.p1[0], s.p1[1], s.p2[0], s.p2[1], s.width, s.log_nfa
            );
        }
        return Ok(());
    }
    let dir = PathBuf::from(
        args.first()
            .ok_or("usage: bench_calibrate DIR [--split all|even|odd] [--per-image]")?,
    );
    let split = args
        .iter()
        .position(|a| a == "--split")
        .and_then(|i| args.get(i + 1))
        .map_or("all", |s| s.as_str())
        .to_string();
    let per_image = args.iter().any(|a| a == "--per-image");
    // Use the data set's calibrated principal point (known intrinsics) instead of the centre.
    let use_gt_pp = args.iter().any(|a| a == "--gt-principal-point");
    let with_objects = args.iter().any(|a| a == "--with-objects");
    let detector = if with_objects {
        Some(svm_insert::detect::Detector::new(
            &svm_insert::detect::DetectorOptions::default(),
        )?)
    } else {
        None
    };
    let camera_args = Wrap::parse_from(["bench"]).camera;
    let (mut herr_obj, mut fused) = (vec![], 0usize);
    let gt: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("gt.json"))?)?;
    let entries = gt.as_array().ok_or("gt.json must be an array")?;
    let (mut herr, mut vfov_err, mut roll_err, mut times) = (vec![], vec![], vec![], vec![]);
    let (mut z_pitch, mut z_roll, mut z_f) = (vec![], vec![], vec![]);
    let (mut found, mut n, mut from_vp_f) = (0usize, 0usize, 0usize);
    let mut first_image = None;
    for (idx, e) in entries.iter().enumerate() {
        match split.as_str() {
            "even" if idx % 2 == 1 => continue,
            "odd" if idx % 2 == 0 => continue,
            _ => {}
        }
        let file = e["file"].as_str().ok_or("entry without file")?;
        let (img, exif) = load_oriented(dir.join(file))?;
        let t = Instant::now();
        let user = UserCamera {
            principal_point: e["principal_point_px"]
                .as_array()
                .filter(|_| use_gt_pp)
                .and_then(|a| Some(glam::DVec2::new(a.first()?.as_f64()?, a.get(1)?.as_f64()?))),
            ..UserCamera::default()
        };
        let cal = calibrate(&img, exif.as_ref(), &user)?;
        times.push(t.elapsed().as_secs_f64() * 1e3);
        if first_image.is_none() {
            first_image = Some(img.clone());
        }
        let (w, h) = (img.width() as f64, img.height() as f64);
        let cam = cal.camera(1.6)?;
        let hl = cam.horizon_line();
        let gl = e["horizon"]["y_at_left_px"].as_f64().ok_or("no horizon")?;
        let gr = e["horizon"]["y_at_right_px"].as_f64().ok_or("no horizon")?;
        let err = (hl.y_at_left - gl).abs().max((hl.y_at_right - gr).abs()) / h;
        herr.push(err);
        if let Some(det) = &detector {
            let rgb = img.to_rgb8();
            let path = dir.join(file);
            let hl = match svm_insert::cli::estimate_photo_with(
                &path,
                &rgb,
                exif.as_ref(),
                &camera_args,
                Some(det),
            ) {
                Ok(pe) => {
                    fused += 1;
                    pe.estimate.camera.camera.horizon_line()
                }
                Err(_) => hl,
            };
            herr_obj.push((hl.y_at_left - gl).abs().max((hl.y_at_right - gr).abs()) / h);
        }
        let gt_vfov = e["vfov_deg"].as_f64().or_else(|| {
            e["focal_px"]
                .as_f64()
                .map(|f| (2.0 * (0.5 * h / f).atan()).to_degrees())
        });
        let est_vfov = cam.vfov().to_degrees();
        if let Some(g) = gt_vfov {
            vfov_err.push((est_vfov - g).abs());
            let gf = 0.5 * h / (0.5 * g.to_radians()).tan();
            z_f.push((cal.focal_px.value / gf).ln().abs() / cal.ln_focal_sigma.max(1e-9));
        }
        let gt_roll = e["roll_deg"]
            .as_f64()
            .unwrap_or_else(|| ((gl - gr) / w).atan().to_degrees());
        roll_err.push((cal.roll.value.to_degrees() - gt_roll).abs());
        z_roll.push((cal.roll.value - gt_roll.to_radians()).abs() / cal.roll.sigma.max(1e-9));
        if let Some(gp) = e["pitch_deg"].as_f64() {
            z_pitch.push((cal.pitch.value - gp.to_radians()).abs() / cal.pitch.sigma.max(1e-9));
        }
        found += cal.vps_found as usize;
        from_vp_f += (cal.focal_px.source == Source::VanishingPoints) as usize;
        n += 1;
        if per_image {
            println!(
                "{file:>10} err {:.4} vfov {:6.2} (gt {:6.2}) roll {:6.2} (gt {:6.2}) pitch {:6.2}±{:.2} src f {:?} segs {} asg {} zen {} hor {} t {:.1} ms",
                err,
                est_vfov,
                gt_vfov.unwrap_or(f64::NAN),
                cal.roll.value.to_degrees(),
                gt_roll,
                cal.pitch.value.to_degrees(),
                cal.pitch.sigma.to_degrees(),
                cal.focal_px.source,
                cal.segments,
                cal.segments_assigned,
                cal.vanishing_points.zenith.is_some(),
                cal.vanishing_points.horizontal.len(),
                times.last().copied().unwrap_or(0.0)
            );
            if std::env::var_os("BENCH_VPS").is_some() {
                let fmt = |v: &[f64; 3]| {
                    if v[2].abs() > 1e-9 {
                        format!("({:.0}, {:.0})", v[0] / v[2], v[1] / v[2])
                    } else {
                        format!("inf({:.3}, {:.3})", v[0], v[1])
                    }
                };
                let z = cal.vanishing_points.zenith.as_ref().map(fmt);
                let hs: Vec<String> = cal.vanishing_points.horizontal.iter().map(fmt).collect();
                let os: Vec<String> = cal.vanishing_points.other.iter().map(fmt).collect();
                println!("      zenith {z:?} horizontal {hs:?} other {os:?} gt horizon {gl:.1} {gr:.1} est {:.1} {:.1}", hl.y_at_left, hl.y_at_right);
            }
        }
    }
    if n == 0 {
        return Err("no images".into());
    }
    let auc_of = |errs: &[f64]| {
        errs.iter()
            .map(|e| (AUC_MAX_ERROR - e.min(AUC_MAX_ERROR)) / AUC_MAX_ERROR)
            .sum::<f64>()
            / errs.len().max(1) as f64
    };
    let auc = auc_of(&herr);
    // 12-megapixel timing on an upscaled copy of the first image (resize not timed).
    let mut t12 = vec![];
    let mut parts12 = None;
    if let Some(img) = &first_image {
        let big = img.resize_exact(4000, 3000, image::imageops::FilterType::Triangle);
        for _ in 0..5 {
            let t = Instant::now();
            let c = calibrate(&big, None, &UserCamera::default())?;
            t12.push(t.elapsed().as_secs_f64() * 1e3);
            parts12 = Some(c.timings);
        }
    }
    println!(
        "bench_calibrate: {} ({} images, split {split}, principal point {})",
        dir.display(),
        n,
        if use_gt_pp {
            "from gt.json"
        } else {
            "image centre"
        }
    );
    println!("| metric                              | value   |");
    println!("|-------------------------------------|---------|");
    println!(
        "| horizon AUC (%)                     | {:7.2} |",
        100.0 * auc
    );
    println!(
        "| horizon error median (% of height)  | {:7.2} |",
        100.0 * percentile(&herr, 0.5)
    );
    if with_objects {
        println!(
            "| horizon AUC with objects (%)        | {:7.2} |",
            100.0 * auc_of(&herr_obj)
        );
        println!(
            "| horizon error median with objects   | {:7.2} |",
            100.0 * percentile(&herr_obj, 0.5)
        );
        println!(
            "| photos with a usable person (%)     | {:7.1} |",
            100.0 * fused as f64 / n as f64
        );
    }
    println!(
        "| horizon error p90 (% of height)     | {:7.2} |",
        100.0 * percentile(&herr, 0.9)
    );
    println!(
        "| vfov abs error median (deg)         | {:7.2} |",
        percentile(&vfov_err, 0.5)
    );
    println!(
        "| vfov abs error p90 (deg)            | {:7.2} |",
        percentile(&vfov_err, 0.9)
    );
    println!(
        "| roll abs error median (deg)         | {:7.2} |",
        percentile(&roll_err, 0.5)
    );
    println!(
        "| roll abs error p90 (deg)            | {:7.2} |",
        percentile(&roll_err, 0.9)
    );
    println!(
        "| images with VPs found (%)           | {:7.1} |",
        100.0 * found as f64 / n as f64
    );
    println!(
        "| focal decided by VPs (%)            | {:7.1} |",
        100.0 * from_vp_f as f64 / n as f64
    );
    println!(
        "| median |err|/sigma pitch (0.67 ideal)| {:7.2} |",
        percentile(&z_pitch, 0.5)
    );
    println!(
        "| median |err|/sigma roll             | {:7.2} |",
        percentile(&z_roll, 0.5)
    );
    println!(
        "| median |err|/sigma ln f             | {:7.2} |",
        percentile(&z_f, 0.5)
    );
    println!(
        "| time per image median (ms)          | {:7.1} |",
        percentile(&times, 0.5)
    );
    println!(
        "| time per image max (ms)             | {:7.1} |",
        percentile(&times, 1.0)
    );
    println!(
        "| time 12 MP 4000x3000 median (ms)    | {:7.1} |",
        percentile(&t12, 0.5)
    );
    println!(
        "| time 12 MP 4000x3000 min of 5 (ms)  | {:7.1} |",
        percentile(&t12, 0.0)
    );
    if let Some(p) = parts12 {
        println!(
            "12 MP breakdown (last run): grey+downscale {:.1} ms, LSD {:.1} ms, VPs {:.1} ms",
            p.prepare_ms, p.lsd_ms, p.vp_ms
        );
    }
    Ok(())
}
