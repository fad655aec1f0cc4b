//! Renderer benchmark: device start-up, first frame, and steady-state render + shadow +
//! read-back + composite at 1920×1080 and 4000×3000 with the shipped 1 m chair (`assets/props/chair.glb`).
//!
//! Run: `cargo run --release --example bench_render [-- --frames N --msaa 1|4 --shadow-map SIZE
//! --no-warm-up]`.
//! Prints a Markdown table.

use std::time::{Duration, Instant};

use glam::{Mat4, Quat, Vec3};
use image::{Rgb, RgbImage};
use svm_insert::camera::{focal_from_vfov, Camera};
use svm_insert::composite::{ambient_from_photo, composite};
use svm_insert::prop::Prop;
use svm_insert::render::{Instance, Lighting, Renderer, RendererOptions};

/// Steady-state frames measured per row (after one warm-up frame).
const DEFAULT_FRAMES: usize = 10;

/// The shipped 1 m chair (`assets/props/chair.glb`, made by `examples/make_props.rs`).
fn chair() -> Result<Prop, Box<dyn std::error::Error>> {
    Ok(Prop::load(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/props/chair.glb"),
    )?)
}

fn photo(w: u32, h: u32) -> RgbImage {
    RgbImage::from_fn(w, h, |x, y| {
        let v = ((x * 7 + y * 13) % 64) as u8;
        Rgb([100 + v, 110 + v, 90 + v])
    })
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

struct Row {
    label: String,
    rect: String,
    first_ms: f64,
    render_ms: f64,
    composite_ms: f64,
    total_ms: f64,
}

fn bench(
    r: &Renderer,
    w: u32,
    h: u32,
    distance: f32,
    label: &str,
    frames: usize,
) -> Result<Row, Box<dyn std::error::Error>> {
    let f = focal_from_vfov(55f64.to_radians(), f64::from(h))?;
    let cam = Camera::new(f64::from(w), f64::from(h), f, 8f64.to_radians(), 0.0, 1.6)?;
    let img = photo(w, h);
    let lighting = Lighting {
        ambient: ambient_from_photo(&img),
        ..Default::default()
    };
    let gpu = r.upload(&chair()?)?;
    let model =
        Mat4::from_rotation_translation(Quat::from_rotation_y(0.6), Vec3::new(0.4, 0.0, -distance));
    let inst = [Instance { prop: &gpu, model }];
    let t0 = Instant::now();
    let frame = r.render(&cam, &inst, &lighting)?;
    let _ = composite(&img, &frame)?;
    let first_ms = ms(t0.elapsed());
    let (mut rt, mut ct, mut tt) = (vec![], vec![], vec![]);
    for _ in 0..frames {
        let t0 = Instant::now();
        let frame = r.render(&cam, &inst, &lighting)?;
        let t1 = Instant::now();
        let out = composite(&img, &frame)?;
        let t2 = Instant::now();
        std::hint::black_box(out);
        rt.push(ms(t1 - t0));
        ct.push(ms(t2 - t1));
        tt.push(ms(t2 - t0));
    }
    Ok(Row {
        label: format!("{w}×{h} {label}"),
        rect: format!("{}×{}", frame.rect.width, frame.rect.height),
        first_ms,
        render_ms: median(rt),
        composite_ms: median(ct),
        total_ms: median(tt),
    })
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let flag = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .and_then(|s| s.parse::<u32>().ok())
    };
    let frames = flag("--frames")
        .map_or(DEFAULT_FRAMES, |n| n as usize)
        .max(1);
    let defaults = RendererOptions::default();
    let options = RendererOptions {
        msaa_samples: flag("--msaa").unwrap_or(defaults.msaa_samples),
        shadow_map_size: flag("--shadow-map").unwrap_or(defaults.shadow_map_size),
        ..defaults
    };
    let t0 = Instant::now();
    let r = Renderer::new(&options)?;
    let startup = ms(t0.elapsed());
    println!("adapter: {}", r.adapter_description());
    if let Ok(load) = std::fs::read_to_string("/proc/loadavg") {
        // Other processes on a small machine inflate every number below.
        println!("load average: {}", load.trim());
    }
    println!(
        "msaa: {}x, steady state = median of {frames} frames",
        r.msaa_samples()
    );
    println!("device start-up (instance, adapter, device, pipelines): {startup:.1} ms");
    if !args.iter().any(|a| a == "--no-warm-up") {
        let t0 = Instant::now();
        r.warm_up()?;
        println!(
            "warm-up (first draw: driver shader compilation): {:.1} ms",
            ms(t0.elapsed())
        );
    }
    let prop = chair()?;
    let mut map_ms = Vec::new();
    for _ in 0..frames {
        let t0 = Instant::now();
        std::hint::black_box(svm_insert::render::occlusion::occlusion_map(&prop));
        map_ms.push(ms(t0.elapsed()));
    }
    println!(
        "contact-shadow map of the chair (CPU, once per prop and process; median of {frames}): {:.1} ms",
        median(map_ms)
    );
    println!();
    let rows = [
        bench(&r, 1920, 1080, 4.0, "chair at 4 m", frames)?,
        bench(&r, 1920, 1080, 2.2, "chair at 2.2 m (large)", frames)?,
        bench(&r, 4000, 3000, 4.0, "chair at 4 m", frames)?,
        bench(&r, 4000, 3000, 2.2, "chair at 2.2 m (large)", frames)?,
    ];
    println!("| scene | rendered rect | first frame (ms) | render+shadow+read-back (ms) | composite (ms) | steady total (ms) |");
    println!("|---|---|---:|---:|---:|---:|");
    for row in rows {
        println!(
            "| {} | {} | {:.1} | {:.1} | {:.1} | {:.1} |",
            row.label, row.rect, row.first_ms, row.render_ms, row.composite_ms, row.total_ms
        );
    }
    Ok(())
}
