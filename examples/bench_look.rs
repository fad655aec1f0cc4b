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
use svm_insert::app::options::InsertOptions;
use svm_insert::composite::composite;
use svm_insert::composite::look::{prop_noise_sigma, silhouette_edge_width};
use svm_insert::prop::PropScale;

fn arg(args: &[String], name: &str) -> Option<String> {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .cloned()
}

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
    let flat_dir = std::env::temp_dir().join(format!("bench_look-{}", std::process::id()));
    std::fs::create_dir_all(&flat_dir)?;
    std::fs::copy(
        root.join("assets/props/chair.obj"),
        flat_dir.join("chair.obj"),
    )?;
    std::fs::write(
        flat_dir.join("chair.mtl"),
        "newmtl wood\nKd 0.352 0.141 0.045\nKs 0.04 0.04 0.04\nNs 1.125\nillum 2\n",
    )?;
    let chair = flat_dir.join("chair.obj");
    let mut jobs: Vec<InsertOptions> = Vec::new();
    let mut demo = InsertOptions::new(&root.join("assets/demo/vtest.jpg"), &chair);
    demo.height = PropScale::Height(1.0);
    demo.camera.objects = Some(root.join("assets/demo/vtest.objects.json"));
    jobs.push(demo);
    let mut skip_next = false;
    for a in &args {
        if skip_next {
            skip_next = false;
            continue;
        }
        if a.starts_with("--") {
            skip_next = true;
            continue;
        }
        let p = Path::new(a);
        let mut photos: Vec<PathBuf> = if p.is_dir() {
            let mut v: Vec<PathBuf> = std::fs::read_dir(p)?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|q| {
                    q.extension()
                        .is_some_and(|e| e == "jpg" || e == "png" || e == "jpeg")
                })
                .collect();
            v.sort();
            v.truncate(max);
            v
        } else {
            vec![p.to_owned()]
        };
        for photo in photos.drain(..) {
            let (w, h) = image::image_dimensions(&photo)?;
            let mut o = InsertOptions::new(&photo, &chair);
            o.height = PropScale::Height(1.0);
            o.at = vec![(at_frac.0 * f64::from(w), at_frac.1 * f64::from(h))];
            o.camera.camera_height = Some(cam_h);
            jobs.push(o);
        }
    }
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
    let _ = std::fs::remove_dir_all(&flat_dir);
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
