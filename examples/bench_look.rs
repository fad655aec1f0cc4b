//! The camera's look, measured: `cargo run --release --example bench_look [-- PHOTO_OR_DIR...]`.
//!
//! With the shipped chair's shape in one flat colour (`chair.obj` with its texture's mean, so that
//! its faces are flat areas), for the demo (`assets/demo/vtest.jpg` with its objects file, chairs
//! beside the people) and for
//! every photo given (a folder: its `*.jpg`/`*.png`, up to `--max N` each, default 6; a chair at
//! `--at`, default the image point at 50 % of the width and 80 % of the height, the camera height
//! `--camera-height`, default 1.6 m, people detected), runs the main command's pipeline through
//! the library (`PropCache::prepare`, `Inserter::render`, `app::compose::composite_job`) and
//! prints per photo: the photo's edge width (10–90 %) around the props, the props' edge width at
//! their silhouettes as rendered and as composited, the photo's noise σ on the flat ground near
//! them and the props' on their flat faces as rendered and composited, and the ratios
//! (targets: within 25 %, i.e. 0.75–1.25). `--draw-verticals DIR` also writes each photo with the
//! upright outlines found in it (red, `verticals::find_verticals`) and the props' boxes (yellow). A prop noise of 0.00 after compositing means the prop
//! has no flat, opaque 10 × 10 patch to measure on (a chair seen edge-on), not that it has no grain.
use std::path::{Path, PathBuf};

use svm_insert::app::compose::composite_job;
use svm_insert::app::insert::{Inserter, JobOptions, PropCache};
use svm_insert::composite::composite;
use svm_insert::composite::look::{prop_noise_sigma, silhouette_edge_width};

#[path = "support/photo_jobs.rs"]
mod photo_jobs;
use photo_jobs::{arg, flat_chair, photo_jobs};

fn f(v: Option<f64>) -> String {
    v.map_or("–".into(), |v| format!("{v:.2}"))
}

fn ratio(a: Option<f64>, b: Option<f64>) -> String {
    match (a, b) {
        (Some(a), Some(b)) if b > 0.0 => format!("{:.2}", a / b),
        _ => "–".into(),
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let max: usize = arg(&args, "--max")
        .and_then(|s| s.parse().ok())
        .unwrap_or(6);
    let cam_h: f64 = arg(&args, "--camera-height")
        .and_then(|s| s.parse().ok())
        .unwrap_or(1.6);
    let at_frac: (f64, f64) = arg(&args, "--at")
        .and_then(|s| {
            let (a, b) = s.split_once(',')?;
            Some((a.parse().ok()?, b.parse().ok()?))
        })
        .unwrap_or((0.5, 0.8));
    // The shipped chair's shape in one flat colour (its texture's mean): the noise target is about
    // flat prop areas, and the oak grain would read as noise.
    let chair = flat_chair(
        &root,
        "bench_look",
        "newmtl wood\nKd 0.352 0.141 0.045\nKs 0.04 0.04 0.04\nNs 1.125\nillum 2\n",
    )?;
    let jobs = photo_jobs(&root, &args, &chair, max, at_frac, cam_h)?;
    let cache = PropCache::default();
    let inserter = Inserter::with_cache(PropCache::default())?;
    let options = JobOptions {
        check_outputs: false,
        verbose: false,
        ..JobOptions::default()
    };
    println!("| photo | photo edge px | prop edge px: rendered → composited | ratio | photo noise | prop noise: rendered → composited | ratio | blur σ px |");
    println!("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |");
    for mut job in jobs {
        job.output = Some(std::env::temp_dir().join("bench_look.png"));
        let name = job
            .photo
            .file_name()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let p = match cache.prepare(&job, options) {
            Ok(p) => p,
            Err(e) => {
                println!("| {name} | skipped: {e} | | | | | | |");
                continue;
            }
        };
        if let Some(dir) = arg(&args, "--draw-verticals") {
            draw_verticals(&p, Path::new(&dir).join(format!("{name}.png")))?;
        }
        let (frame, _) = inserter.render(&p)?;
        let c = composite_job(&cache, &p, &frame)?;
        let plain = composite(&p.photo, &frame)?;
        let rendered_edge = silhouette_edge_width(&plain, &frame);
        let edge = silhouette_edge_width(&c.image, &c.frame);
        let rendered_noise = prop_noise_sigma(&plain, &frame, None);
        let noise = prop_noise_sigma(&c.image, &c.frame, c.occlusion.as_ref());
        let photo_noise = (c.look.noise_sigma > 0.0).then_some(c.look.noise_sigma);
        println!(
            "| {name} | {} | {} → {} | {} | {} | {:.2} → {:.2} | {} | {:.2} |",
            f(c.look.photo_edge_width_px),
            f(rendered_edge),
            f(edge),
            ratio(edge, c.look.photo_edge_width_px),
            f(photo_noise),
            rendered_noise,
            noise,
            ratio((noise > 0.0).then_some(noise), photo_noise),
            c.look.blur_sigma_px,
        );
    }
    if let Some(dir) = chair.parent() {
        let _ = std::fs::remove_dir_all(dir);
    }
    Ok(())
}

/// The photo with its upright outlines in red and the props' image boxes in yellow.
fn draw_verticals(
    p: &svm_insert::app::insert::Prepared,
    out: PathBuf,
) -> Result<(), Box<dyn std::error::Error>> {
    let mut img = p.photo.clone();
    let (w, h) = (img.width() as i64, img.height() as i64);
    let mut put = |x: f64, y: f64, c: [u8; 3]| {
        let (x, y) = (x.round() as i64, y.round() as i64);
        if x >= 0 && y >= 0 && x < w && y < h {
            img.put_pixel(x as u32, y as u32, image::Rgb(c));
        }
    };
    for v in svm_insert::verticals::find_verticals(&p.camera, &p.photo, &[]) {
        let n = (v.bottom - v.top).length().ceil().max(1.0) as usize;
        for i in 0..=n {
            let q = v.top + (v.bottom - v.top) * (i as f64 / n as f64);
            put(q.x, q.y, [255, 0, 0]);
        }
    }
    for pl in &p.layout.placements {
        let b = pl.image_box;
        for x in b[0] as i64..=b[2] as i64 {
            put(x as f64, b[1], [255, 255, 0]);
            put(x as f64, b[3], [255, 255, 0]);
        }
        for y in b[1] as i64..=b[3] as i64 {
            put(b[0], y as f64, [255, 255, 0]);
            put(b[2], y as f64, [255, 255, 0]);
        }
    }
    img.save(out)?;
    Ok(())
}
