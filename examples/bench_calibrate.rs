//! Benchmark of the automatic calibration on a folder of photos with a `gt.json` (the format of
//! the York Urban development set: `file`, `width`, `height`, `focal_px` and/or `vfov_deg`,
//! `horizon.y_at_left_px`, `horizon.y_at_right_px`, optional `roll_deg`).
//!
//! ```text
//! cargo run --release --example bench_calibrate -- DIR [--split all|even|odd] [--per-image]
//!     [--gt-principal-point] [--with-objects] [--check-gt] [--original-gt FILE] [--scale S]
//!     [--crop C] [--portrait] [--exif true|stale]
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
//! `--scale S` (0 < S ≤ 1) shrinks every photo by S and scales its ground truth with it
//! (`support/labelled.rs`, `scaled_gt`): the calibration on small photos. `--crop C` keeps the
//! centre C of every photo, its ground truth moved with it (`cropped_gt`): a zoomed photo, whose
//! field of view is narrower than the focal prior's (after `--scale`, if both are given).
//! `--portrait` cuts each landscape photo's centre 3 : 4 portrait at full height
//! (`portrait_gt`), the shape of most phone photos (after `--crop`, if both are given).
//! `--exif true` gives every photo the EXIF focal (35 mm equivalent, whole mm) its ground-truth
//! focal implies; `--exif stale` the one of the photo before `--crop`, as phones' and editors'
//! crops keep the capture's EXIF (a focal too short by the crop factor).
//! `--with-objects` also runs the whole estimate (`svm_insert::app::photo::estimate_photo_with`: the
//! built-in detector's people and cars fused with the calibration by the MAP estimator) and
//! prints the horizon AUC of the fused camera; photos without a usable person keep the
//! calibration's horizon.
//! Environment `BENCH_VPS=1` (with `--per-image`) prints the VPs and horizons per image.
//! `--check-gt` also checks the ground truth against each photo's own straight lines (it needs
//! `pitch_deg`, `roll_deg`, `focal_px` and `principal_point_px` in `gt.json`):
//! - the long near-vertical edges (at least [`GT_CHECK_MIN_EDGE`] of the height, within
//!   [`GT_CHECK_GATE_DEG`] of the line to the ground-truth or the estimated zenith): the median
//!   angle between each edge and the line from its midpoint to the ground-truth zenith, and to the
//!   estimated zenith, per photo; a straight vertical edge points at the true zenith;
//! - where the estimate's horizontal VPs lie relative to the ground-truth horizon (a true
//!   horizontal VP lies on the true horizon, whatever the principal point);
//! - the horizon AUC on the photos whose ground-truth zenith fits their own long edges within
//!   [`GT_CHECK_CONSISTENT_DEG`] (median), and on the rest.
//!
//! `--original-gt FILE` compares with a second ground truth of the same photos: an OpenCV YAML
//! file with `horizon_lines` (rows `a, b, c` of `a·x + b·y + c = 0`) and `zeniths` (rows `x, y`),
//! row `k` for the photo named `k` (`007.jpg` is row 7), as the original York Urban horizons and
//! zeniths are distributed in the public repository trocolit2/vanishing-point-detection
//! (`resource/datasets/yorkurban/gt_data.yml`; not shipped here). It prints the AUC of those
//! horizons against `gt.json`, of the estimate against them, and of the horizon their zenith
//! implies (its polar) with `gt.json`'s calibration and with the principal point at the centre.

use std::path::PathBuf;

use clap::Parser;
use std::time::Instant;

use svm_insert::calibrate::{calibrate, load_oriented, vp, Source, UserCamera};

#[path = "support/labelled.rs"]
mod labelled;

/// Largest horizon error of the AUC metric, in image heights (the standard 0.25).
const AUC_MAX_ERROR: f64 = 0.25;

/// `--check-gt`: shortest edge checked, as a fraction of the image height (15 %: building edges
/// and window columns; shorter segments carry LSD's angular noise of a few tenths of a degree).
const GT_CHECK_MIN_EDGE: f64 = 0.15;
/// `--check-gt`: an edge is checked if it is within this angle of the line to either zenith: 3°.
const GT_CHECK_GATE_DEG: f64 = 3.0;
/// `--check-gt`: a ground-truth zenith "fits its photo" if the median angle to the long edges is
/// at most this: 0.25° (the median fit of the estimated zeniths on the development set is 0.18°).
const GT_CHECK_CONSISTENT_DEG: f64 = 0.25;
/// `--check-gt`: horizontal VPs farther than this many image widths from the image are left out
/// of the offset statistics (their position along the horizon is ill-conditioned).
const GT_CHECK_MAX_VP_WIDTHS: f64 = 5.0;

/// The `data` of the OpenCV YAML matrix `key` (`key: !!opencv-matrix ... data: [ ... ]`).
fn opencv_matrix(text: &str, key: &str) -> Option<Vec<f64>> {
    let rest = &text[text.find(&format!("{key}:"))?..];
    let rest = &rest[rest.find("data:")?..];
    let body = &rest[rest.find('[')? + 1..rest.find(']')?];
    body.split(',').map(|v| v.trim().parse().ok()).collect()
}

/// y at `x` of the polar of the zenith `z` (pixels) for focal `f` and principal point `c`: the
/// horizon of a camera with that zenith, `(z − c)·(p − c) + f² = 0`.
fn polar_y(z: [f64; 2], f: f64, c: [f64; 2], x: f64) -> f64 {
    c[1] - (f * f + (z[0] - c[0]) * (x - c[0])) / (z[1] - c[1])
}

/// Angle (degrees) between a segment and the line from its midpoint to the homogeneous point `v`.
fn edge_angle_deg(s: &svm_insert::calibrate::Segment, v: [f64; 3]) -> f64 {
    let m = [0.5 * (s.p1[0] + s.p2[0]), 0.5 * (s.p1[1] + s.p2[1])];
    let d = [s.p2[0] - s.p1[0], s.p2[1] - s.p1[1]];
    let t = [v[0] - v[2] * m[0], v[1] - v[2] * m[1]];
    let (nd, nt) = (d[0].hypot(d[1]), t[0].hypot(t[1]));
    if nd < 1e-12 || nt < 1e-12 {
        return 90.0;
    }
    ((d[0] * t[1] - d[1] * t[0]) / (nd * nt))
        .clamp(-1.0, 1.0)
        .asin()
        .abs()
        .to_degrees()
}

/// What `--check-gt` found on one photo.
struct GtCheck {
    edges: usize,
    gt_deg: f64,
    est_deg: f64,
}

fn check_gt(
    img: &image::DynamicImage,
    e: &serde_json::Value,
    est_zenith: Option<[f64; 3]>,
) -> Option<GtCheck> {
    let pp = e["principal_point_px"].as_array()?;
    let up = vp::up_of(
        e["pitch_deg"].as_f64()?.to_radians(),
        e["roll_deg"].as_f64()?.to_radians(),
    );
    let pp = glam::DVec2::new(pp.first()?.as_f64()?, pp.get(1)?.as_f64()?);
    let zg = vp::zenith_pixel(up, e["focal_px"].as_f64()?, pp);
    let ze = est_zenith?;
    let min_len = GT_CHECK_MIN_EDGE * img.height() as f64;
    let (mut g, mut m) = (vec![], vec![]);
    for s in svm_insert::calibrate::detect_segments(img) {
        if s.length() < min_len {
            continue;
        }
        let (ag, ae) = (edge_angle_deg(&s, zg), edge_angle_deg(&s, ze));
        if ag.min(ae) < GT_CHECK_GATE_DEG {
            g.push(ag);
            m.push(ae);
        }
    }
    (g.len() >= 3).then(|| GtCheck {
        edges: g.len(),
        gt_deg: percentile(&g, 0.5),
        est_deg: percentile(&m, 0.5),
    })
}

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
    let check = args.iter().any(|a| a == "--check-gt");
    // The photos shrunk by S, their ground truth with them (`labelled::scaled_gt`), and the centre
    // C of each, as a zoomed photo of the scene (`labelled::cropped_gt`).
    let fraction = |name: &str| -> Result<Option<f64>, String> {
        match args.iter().position(|a| a == name) {
            Some(i) => args
                .get(i + 1)
                .and_then(|s| s.parse().ok())
                .map(Some)
                .ok_or(format!("{name} needs a number in (0, 1]")),
            None => Ok(None),
        }
    };
    let (scale, crop) = (fraction("--scale")?, fraction("--crop")?);
    // `--exif true|stale`: whether the EXIF focal given is the photo's own or, stale, the one of
    // the photo before `--crop`.
    let stale_exif: Option<bool> = match args.iter().position(|a| a == "--exif") {
        Some(i) => match args.get(i + 1).map(String::as_str) {
            Some("true") => Some(false),
            Some("stale") => Some(true),
            _ => return Err("--exif needs true or stale".into()),
        },
        None => None,
    };
    let original = match args.iter().position(|a| a == "--original-gt") {
        Some(i) => {
            let path = args.get(i + 1).ok_or("--original-gt FILE")?;
            let text = std::fs::read_to_string(path)?;
            let hl = opencv_matrix(&text, "horizon_lines").ok_or("no horizon_lines matrix")?;
            let zs = opencv_matrix(&text, "zeniths").ok_or("no zeniths matrix")?;
            Some((hl, zs))
        }
        None => None,
    };
    // Per photo: original horizon vs gt.json, estimate vs original, original zenith's polar with
    // the calibration and with the centre vs gt.json.
    let mut orig_errs: [Vec<f64>; 4] = Default::default();
    let (mut checks, mut vp_offsets) = (vec![], vec![]);
    let detector = if with_objects {
        Some(svm_insert::detect::Detector::new(
            &svm_insert::detect::DetectorOptions::default(),
        )?)
    } else {
        None
    };
    let camera_args = Wrap::parse_from(["bench"]).camera.to_options();
    let (mut herr_obj, mut fused) = (vec![], 0usize);
    let text = std::fs::read_to_string(dir.join("gt.json"))?;
    let text = match scale {
        Some(s) => labelled::scaled_gt(&text, s)?,
        None => text,
    };
    let text = match crop {
        Some(c) => labelled::cropped_gt(&text, c)?,
        None => text,
    };
    let text = if args.iter().any(|a| a == "--portrait") {
        labelled::portrait_gt(&text)?
    } else {
        text
    };
    let gt: serde_json::Value = serde_json::from_str(&text)?;
    let entries = gt.as_array().ok_or("gt.json must be an array")?;
    let (mut herr, mut vfov_err, mut roll_err, mut times) = (vec![], vec![], vec![], vec![]);
    // Per photo: file, horizon error at x = 0 and x = W, signed at the principal-point column,
    // max |error| (pixels).
    let mut frames: Vec<(String, f64, f64, f64, f64)> = vec![];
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
        let img = match (
            e.get("shrunk_by"),
            e["width"].as_f64(),
            e["height"].as_f64(),
        ) {
            (Some(_), Some(w), Some(h)) => {
                image::DynamicImage::ImageRgb8(labelled::shrink(&img.to_rgb8(), w, h))
            }
            _ => img,
        };
        let uncropped_diagonal = f64::from(img.width()).hypot(f64::from(img.height()));
        let cut = e["cropped_at"]
            .as_array()
            .and_then(|a| Some([a.first()?.as_f64()?, a.get(1)?.as_f64()?]));
        let img = match (cut, e["width"].as_f64(), e["height"].as_f64()) {
            (Some(at), Some(w), Some(h)) => {
                image::DynamicImage::ImageRgb8(labelled::crop(&img.to_rgb8(), at, w, h))
            }
            _ => img,
        };
        // `--exif true|stale`: a 35 mm-equivalent focal as EXIF would give it, for the photo as
        // measured or (stale) for the photo as loaded, before `--crop`.
        let exif = match stale_exif {
            None => exif,
            Some(stale) => {
                let f = e["focal_px"].as_f64().ok_or("--exif needs focal_px")?;
                let diagonal = if stale {
                    uncropped_diagonal
                } else {
                    f64::from(img.width()).hypot(f64::from(img.height()))
                };
                Some(svm_insert::calibrate::ExifInfo {
                    orientation: 1,
                    focal_35mm: Some(
                        (f * svm_insert::camera::FULL_FRAME_DIAGONAL_MM / diagonal).round(),
                    ),
                    ..Default::default()
                })
            }
        };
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
        // Signed offset (pixels, + = estimate below) at the ground truth's principal-point column
        // (the image centre if gt.json has none).
        let xc = e["principal_point_px"][0].as_f64().unwrap_or(0.5 * w);
        let at = |yl: f64, yr: f64| yl + (yr - yl) * xc / w;
        frames.push((
            file.to_string(),
            hl.y_at_left - gl,
            hl.y_at_right - gr,
            at(hl.y_at_left, hl.y_at_right) - at(gl, gr),
            err * h,
        ));
        if let Some((hls, zs)) = &original {
            let row: usize = file
                .split('.')
                .next()
                .and_then(|s| s.parse().ok())
                .ok_or("--original-gt needs photos named by their row number")?;
            let (Some(l), Some(z)) = (hls.get(3 * row..3 * row + 3), zs.get(2 * row..2 * row + 2))
            else {
                return Err(format!("--original-gt has no row {row}").into());
            };
            let oy = |x: f64| -(l[0] * x + l[2]) / l[1];
            let e2 = |yl: f64, yr: f64, gl: f64, gr: f64| (yl - gl).abs().max((yr - gr).abs()) / h;
            orig_errs[0].push(e2(oy(0.0), oy(w), gl, gr));
            orig_errs[1].push(e2(hl.y_at_left, hl.y_at_right, oy(0.0), oy(w)));
            let f = e["focal_px"]
                .as_f64()
                .ok_or("--original-gt needs focal_px")?;
            let pp = e["principal_point_px"]
                .as_array()
                .and_then(|a| Some([a.first()?.as_f64()?, a.get(1)?.as_f64()?]))
                .ok_or("--original-gt needs principal_point_px")?;
            for (k, c) in [(2, pp), (3, [0.5 * w, 0.5 * h])] {
                let z = [z[0], z[1]];
                orig_errs[k].push(e2(polar_y(z, f, c, 0.0), polar_y(z, f, c, w), gl, gr));
            }
        }
        if check {
            // Signed offset (pixels, + = below) of the estimate's horizontal VPs from the
            // ground-truth horizon line.
            let mut offs = vec![];
            for v in &cal.vanishing_points.horizontal {
                if v[2].abs() < 1e-12 {
                    continue;
                }
                let (x, y) = (v[0] / v[2], v[1] / v[2]);
                if (x - 0.5 * w).abs() < GT_CHECK_MAX_VP_WIDTHS * w {
                    offs.push(y - (gl + (gr - gl) * x / w));
                }
            }
            let c = check_gt(&img, e, cal.vanishing_points.zenith);
            if per_image {
                if let Some(c) = &c {
                    println!(
                        "{file:>10} check-gt: {} long edges, median angle to GT zenith {:.2}°, to estimated zenith {:.2}°",
                        c.edges, c.gt_deg, c.est_deg
                    );
                }
            }
            checks.push((c, err));
            vp_offsets.push(offs);
        }
        if let Some(det) = &detector {
            let rgb = img.to_rgb8();
            let path = dir.join(file);
            let hl = match svm_insert::app::photo::estimate_photo_with(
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
                "{file:>10} err {:.4} vfov {:6.2} (gt {:6.2}) roll {:6.2} (gt {:6.2}) pitch {:6.2}±{:.2} src f {:?}{} segs {} asg {} zen {} hor {} t {:.1} ms",
                err,
                est_vfov,
                gt_vfov.unwrap_or(f64::NAN),
                cal.roll.value.to_degrees(),
                gt_roll,
                cal.pitch.value.to_degrees(),
                cal.pitch.sigma.to_degrees(),
                cal.focal_px.source,
                if cal.telephoto_prior { " (telephoto prior)" } else { "" },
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
    let px: Vec<f64> = frames.iter().map(|f| f.4).collect();
    println!(
        "| horizon max error median (px)       | {:7.1} |",
        percentile(&px, 0.5)
    );
    println!(
        "| horizon max error mean (px)         | {:7.1} |",
        px.iter().sum::<f64>() / px.len().max(1) as f64
    );
    let signed: Vec<f64> = frames.iter().map(|f| f.3).collect();
    println!(
        "| horizon at pp column, median (px, +below) | {:7.1} |",
        percentile(&signed, 0.5)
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
    if check {
        let done: Vec<(&GtCheck, f64)> = checks
            .iter()
            .filter_map(|(c, e)| c.as_ref().map(|c| (c, *e)))
            .collect();
        let fits = |c: &Option<GtCheck>| {
            c.as_ref()
                .is_some_and(|c| c.gt_deg <= GT_CHECK_CONSISTENT_DEG)
        };
        let gt_deg: Vec<f64> = done.iter().map(|(c, _)| c.gt_deg).collect();
        let est_deg: Vec<f64> = done.iter().map(|(c, _)| c.est_deg).collect();
        let better = done.iter().filter(|(c, _)| c.est_deg < c.gt_deg).count();
        let ok: Vec<f64> = checks
            .iter()
            .filter(|(c, _)| fits(c))
            .map(|(_, e)| *e)
            .collect();
        let rest: Vec<f64> = checks
            .iter()
            .filter(|(c, _)| !fits(c))
            .map(|(_, e)| *e)
            .collect();
        println!(
            "ground-truth check (--check-gt), photos with >= 3 long near-vertical edges: {}",
            done.len()
        );
        println!("| check                                              | value   |");
        println!("|----------------------------------------------------|---------|");
        println!(
            "| long edges vs GT zenith, median angle (deg)        | {:7.2} |",
            percentile(&gt_deg, 0.5)
        );
        println!(
            "| long edges vs estimated zenith, median angle (deg) | {:7.2} |",
            percentile(&est_deg, 0.5)
        );
        let better = format!("{better}/{}", done.len());
        println!("| photos whose edges fit the estimate better         | {better:>7} |");
        let offsets = |want: Option<bool>| -> Vec<f64> {
            checks
                .iter()
                .zip(&vp_offsets)
                .filter(|((c, _), _)| want.is_none_or(|w| fits(c) == w))
                .flat_map(|(_, o)| o.iter().copied())
                .collect()
        };
        println!(
            "| est. horizontal VPs minus GT horizon, median (px)  | {:7.1} |",
            percentile(&offsets(None), 0.5)
        );
        println!(
            "|   same, on the photos whose GT zenith fits (px)    | {:7.1} |",
            percentile(&offsets(Some(true)), 0.5)
        );
        let fits_label = format!("horizon AUC, {} photos whose GT zenith fits (%)", ok.len());
        println!("| {fits_label:<50} | {:7.2} |", 100.0 * auc_of(&ok));
        let rest_label = format!("horizon AUC, the other {} photos (%)", rest.len());
        println!("| {rest_label:<50} | {:7.2} |", 100.0 * auc_of(&rest));
        println!(
            "(a GT zenith fits when its median angle to the photo's long edges is <= {GT_CHECK_CONSISTENT_DEG}°; y down, so a negative offset puts the VPs above the GT horizon)"
        );
    }
    if original.is_some() {
        println!("second ground truth (--original-gt):");
        println!("| comparison                                         | AUC (%) |");
        println!("|----------------------------------------------------|---------|");
        for (label, errs) in [
            ("its horizons, scored against gt.json", &orig_errs[0]),
            ("the estimate, scored against its horizons", &orig_errs[1]),
            (
                "its zenith's horizon, calibrated pp, vs gt.json",
                &orig_errs[2],
            ),
            (
                "its zenith's horizon, pp at the centre, vs gt.json",
                &orig_errs[3],
            ),
        ] {
            println!("| {label:<50} | {:7.2} |", 100.0 * auc_of(errs));
        }
    }
    if per_image {
        println!("per-photo horizon error (px; + = estimate below the ground truth):");
        println!("| photo | at x = 0 | at x = W | at the pp column | max abs |");
        println!("|---|---|---|---|---|");
        for (f, l, r, c, m) in &frames {
            println!("| {f} | {l:+.1} | {r:+.1} | {c:+.1} | {m:.1} |");
        }
    }
    if let Some(p) = parts12 {
        println!(
            "12 MP breakdown (last run): grey+downscale {:.1} ms, LSD {:.1} ms, VPs {:.1} ms",
            p.prepare_ms, p.lsd_ms, p.vp_ms
        );
    }
    Ok(())
}
