//! Person-segmentation benchmark: `cargo run --release --example bench_segment [-- --iters N]`.
//!
//! Times the segmentation step as the main command runs it (`Segmenter::segment`: crops around
//! the person boxes, one batched forward pass, masks resampled to the image) at 2 libtorch threads
//! on the demo photo and on it scaled to 1080p and 12 MP, with the people of
//! `assets/demo/vtest.objects.json` (6 people; scaled with the photo), and with 1, 3 and 6 people
//! at 1080p. Prints the load time, the first call and the steady state (median and min of
//! `--iters` calls). Target: ≤ 120 ms at 1080p on 2 threads.
//!
//! `--masks FILE.png [--photo P --objects O]` writes the photo with every mask tinted red (for a
//! look at what the masks cover) instead.
use std::path::PathBuf;
use std::time::Instant;

use svm_insert::detect::segment::Segmenter;
use svm_insert::objects::parse_objects;

fn arg(args: &[String], name: &str) -> Option<String> {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .cloned()
}

fn stats(mut v: Vec<f64>) -> String {
    v.sort_by(f64::total_cmp);
    format!("{:.1} ({:.1})", v[v.len() / 2], v[0])
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let photo_path = arg(&args, "--photo")
        .map(PathBuf::from)
        .unwrap_or(root.join("assets/demo/vtest.jpg"));
    let objects_path = arg(&args, "--objects")
        .map(PathBuf::from)
        .unwrap_or(root.join("assets/demo/vtest.objects.json"));
    let iters: usize = arg(&args, "--iters")
        .and_then(|s| s.parse().ok())
        .unwrap_or(10);
    let photo = image::open(&photo_path)?.to_rgb8();
    let text = std::fs::read_to_string(&objects_path)?;
    let objects = parse_objects(&text, f64::from(photo.width()), f64::from(photo.height()))?;
    let boxes: Vec<[f64; 4]> = objects
        .iter()
        .filter(|o| o.class == svm_insert::objects::ObjectClass::Person)
        .map(|o| o.bbox)
        .collect();
    let t = Instant::now();
    let seg = Segmenter::new(2)?;
    let load_ms = t.elapsed().as_secs_f64() * 1e3;

    if let Some(out) = arg(&args, "--masks") {
        let masks = seg.segment(&photo, &boxes)?;
        let mut img = photo.clone();
        for m in &masks {
            for y in m.y0..m.y0 + m.height {
                for x in m.x0..m.x0 + m.width {
                    let a = m.at(x, y);
                    let p = img.get_pixel_mut(x, y);
                    p.0[0] = (f32::from(p.0[0]) * (1.0 - a) + 255.0 * a) as u8;
                    p.0[1] = (f32::from(p.0[1]) * (1.0 - 0.6 * a)) as u8;
                    p.0[2] = (f32::from(p.0[2]) * (1.0 - 0.6 * a)) as u8;
                }
            }
        }
        img.save(&out)?;
        println!("wrote {out} ({} masks)", masks.len());
        return Ok(());
    }

    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!(
        "# bench_segment: 2 libtorch threads, {iters} iterations; loadavg {}",
        load.trim()
    );
    println!("model load: {load_ms:.1} ms\n");
    println!("| photo | people | first call ms | steady ms: median (min) |");
    println!("| --- | ---: | ---: | ---: |");
    let (w0, h0) = (f64::from(photo.width()), f64::from(photo.height()));
    let sizes = [(photo.width(), photo.height()), (1920, 1080), (4000, 3000)];
    for &(w, h) in &sizes {
        let img = if (w, h) == (photo.width(), photo.height()) {
            photo.clone()
        } else {
            image::imageops::resize(&photo, w, h, image::imageops::FilterType::Triangle)
        };
        let (sx, sy) = (f64::from(w) / w0, f64::from(h) / h0);
        let scaled: Vec<[f64; 4]> = boxes
            .iter()
            .map(|b| [b[0] * sx, b[1] * sy, b[2] * sx, b[3] * sy])
            .collect();
        let counts: Vec<usize> = if (w, h) == (1920, 1080) {
            vec![1, 3, scaled.len()]
        } else {
            vec![scaled.len()]
        };
        for n in counts {
            let b = &scaled[..n.min(scaled.len())];
            let t = Instant::now();
            seg.segment(&img, b)?;
            let first = t.elapsed().as_secs_f64() * 1e3;
            let times: Vec<f64> = (0..iters)
                .map(|_| {
                    let t = Instant::now();
                    let r = seg.segment(&img, b);
                    let ms = t.elapsed().as_secs_f64() * 1e3;
                    r.map(|_| ms)
                })
                .collect::<Result<_, _>>()?;
            println!("| {w}×{h} | {} | {first:.1} | {} |", b.len(), stats(times));
        }
    }
    Ok(())
}
