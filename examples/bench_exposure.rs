//! The photo's ambient light, exposure and white balance, measured:
//! `cargo run --release --example bench_exposure [-- PHOTO_OR_DIR...]`.
//!
//! With the shipped chair's shape in a neutral grey of the reference ground albedo (`chair.obj`,
//! `Kd 0.2`: a neutral surface as bright as the ground is assumed to be), for the demo
//! (`assets/demo/vtest.jpg` with its objects file) and every photo given (a folder: its
//! `*.jpg`/`*.png`, up to `--max N` each, default 6; a chair at the image point (50 %, 80 %),
//! camera height 1.6 m, people detected), runs the main command's pipeline through the library
//! and composites the chairs twice: with the job's light as the main command has it (the photo's
//! spherical-harmonic ambient, exposure and white balance: "after"), and with those three taken
//! out (uniform two-hemisphere ambient, no gain, the ground albedo as the photo's ground over the
//! light, as before them: "before"). Prints per photo the gains found and, for both, the chairs'
//! mean composited colour against the photo's ground around them (a 3 m square of ground points
//! outside every box, the neutral surface in the same light): the chromaticity difference
//! `max(|(r/g)_prop / (r/g)_ground − 1|, |(b/g)_prop / (b/g)_ground − 1|)` and the brightness
//! ratio (linear luminance, prop / ground).
use std::path::{Path, PathBuf};

use glam::DVec3;
use svm_insert::app::compose::composite_job;
use svm_insert::app::insert::{Inserter, JobOptions, PropCache};
use svm_insert::color::decode_lut;
use svm_insert::lighting::sky::luminance;

#[path = "support/photo_jobs.rs"]
mod photo_jobs;
use photo_jobs::{arg, flat_chair, photo_jobs};

/// Ground points around each prop: a `GRID`² grid over a square of `2·HALF_SIDE_M` metres.
const GRID: usize = 9;
const HALF_SIDE_M: f64 = 1.5;

/// The photo's mean linear colour on the ground around the placements (outside every box).
fn ground_colour(p: &svm_insert::app::insert::Prepared) -> Option<[f64; 3]> {
    let lut = decode_lut();
    let cam = &p.camera;
    let mut boxes: Vec<[f64; 4]> = p.estimate.objects.iter().map(|o| o.bbox).collect();
    boxes.extend(p.layout.placements.iter().map(|pl| pl.image_box));
    let (mut sum, mut n) = ([0.0f64; 3], 0usize);
    for pl in &p.layout.placements {
        for j in 0..GRID {
            for i in 0..GRID {
                let t = |k: usize| (2.0 * k as f64 / (GRID - 1) as f64 - 1.0) * HALF_SIDE_M;
                let g = pl.position + DVec3::new(t(i), 0.0, t(j));
                let Ok(q) = cam.project(g) else { continue };
                let inside = q.x >= 0.0 && q.y >= 0.0 && q.x < cam.width && q.y < cam.height;
                let hidden = boxes
                    .iter()
                    .any(|b| q.x >= b[0] && q.x <= b[2] && q.y >= b[1] && q.y <= b[3]);
                if !inside || hidden || q.y <= cam.horizon_row() {
                    continue;
                }
                let px = p.photo.get_pixel(q.x as u32, q.y as u32);
                for c in 0..3 {
                    sum[c] += f64::from(lut[px.0[c] as usize]);
                }
                n += 1;
            }
        }
    }
    (n > 0).then(|| sum.map(|s| s / n as f64))
}

/// The mean linear colour of the composite where the prop is opaque and not occluded.
fn prop_colour(c: &svm_insert::app::compose::Composited) -> Option<[f64; 3]> {
    let lut = decode_lut();
    let r = c.frame.rect;
    let (mut sum, mut n) = ([0.0f64; 3], 0usize);
    for y in 0..r.height {
        for x in 0..r.width {
            let i = (y * r.width + x) as usize;
            let occluded = c.occlusion.as_ref().is_some_and(|o| o.prop[i] > 0.0);
            if c.frame.prop[i][3] < 0.99 || occluded {
                continue;
            }
            let px = c.image.get_pixel(r.x + x, r.y + y);
            for k in 0..3 {
                sum[k] += f64::from(lut[px.0[k] as usize]);
            }
            n += 1;
        }
    }
    (n > 0).then(|| sum.map(|s| s / n as f64))
}

/// Chromaticity difference and brightness ratio of `prop` against `ground`.
fn compare(prop: [f64; 3], ground: [f64; 3]) -> (f64, f64) {
    let rg = (prop[0] / prop[1]) / (ground[0] / ground[1]) - 1.0;
    let bg = (prop[2] / prop[1]) / (ground[2] / ground[1]) - 1.0;
    let l = |c: [f64; 3]| f64::from(luminance(c.map(|v| v as f32)));
    (rg.abs().max(bg.abs()), l(prop) / l(ground))
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let max: usize = arg(&args, "--max")
        .and_then(|s| s.parse().ok())
        .unwrap_or(6);
    let chair = flat_chair(
        &root,
        "bench_exposure",
        "newmtl wood\nKd 0.2 0.2 0.2\nillum 1\n",
    )?;
    let jobs = photo_jobs(&root, &args, &chair, max, (0.5, 0.8), 1.6)?;
    let cache = PropCache::default();
    let inserter = Inserter::with_cache(PropCache::default())?;
    let options = JobOptions {
        check_outputs: false,
        verbose: false,
        ..JobOptions::default()
    };
    println!("| photo | light | exposure | white balance (r, g, b) | chroma diff before → after | brightness prop/ground before → after |");
    println!("| --- | --- | ---: | --- | ---: | ---: |");
    for mut job in jobs {
        job.output = Some(std::env::temp_dir().join("bench_exposure.png"));
        let name = job
            .photo
            .file_name()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let mut p = match cache.prepare(&job, options) {
            Ok(p) => p,
            Err(e) => {
                println!("| {name} | skipped: {e} | | | | |");
                continue;
            }
        };
        let Some(ground) = ground_colour(&p) else {
            println!("| {name} | no ground in view around the props | | | | |");
            continue;
        };
        let (frame, _) = inserter.render(&p)?;
        let after = composite_job(&cache, &p, &frame)?;
        // Before: uniform ambient, no gains, the albedo absorbing the exposure and the cast.
        let (wb, exposure, source) = (p.light.white_balance, p.light.exposure, p.light.source);
        let l = &mut p.light.lighting;
        l.ground_albedo =
            std::array::from_fn(|c| (l.ground_albedo[c] * l.exposure[c]).clamp(0.03, 0.8));
        l.ambient_sh = None;
        l.exposure = [1.0; 3];
        let (frame_b, _) = inserter.render(&p)?;
        let before = composite_job(&cache, &p, &frame_b)?;
        let (Some(pa), Some(pb)) = (prop_colour(&after), prop_colour(&before)) else {
            println!("| {name} | no opaque prop pixel | | | | |");
            continue;
        };
        let (ca, ba) = compare(pa, ground);
        let (cb, bb) = compare(pb, ground);
        println!(
            "| {name} | {} | {:.2} | {:.2}, {:.2}, {:.2} | {:.1} % → {:.1} % | {:.2} → {:.2} |",
            source.name(),
            exposure,
            wb[0],
            wb[1],
            wb[2],
            100.0 * cb,
            100.0 * ca,
            bb,
            ba,
        );
        if let Some(dir) = arg(&args, "--save") {
            std::fs::create_dir_all(&dir)?;
            let stem = name.trim_end_matches(".jpg").trim_end_matches(".png");
            before
                .image
                .save(Path::new(&dir).join(format!("{stem}.before.png")))?;
            after
                .image
                .save(Path::new(&dir).join(format!("{stem}.after.png")))?;
        }
    }
    if let Some(dir) = chair.parent() {
        let _ = std::fs::remove_dir_all(dir);
    }
    Ok(())
}
