//! Sun-estimate benchmark (issue 16): the time of `lighting::estimate_sun` on synthetic 1080p
//! street photos (`lighting::synth`: 4 and 8 people-like casters on a textured ground, a known sun;
//! and an overcast one), and its azimuth/elevation errors on the same scenes.
//!
//! Run: `cargo run --release --example bench_sun [-- --iters N]`. Prints a Markdown table. The
//! estimate runs on one thread (it uses no thread pool); the 2-thread target is met with one.

use std::time::Instant;

use svm_insert::lighting::synth::{scene, Light};
use svm_insert::lighting::{estimate_sun, SunFinding};

/// Timed calls per scene (after one untimed call).
const DEFAULT_ITERS: usize = 20;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let iters = args
        .iter()
        .position(|a| a == "--iters")
        .and_then(|i| args.get(i + 1))
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(DEFAULT_ITERS);
    if let Ok(l) = std::fs::read_to_string("/proc/loadavg") {
        println!("load average: {}", l.trim());
    }
    println!("{iters} timed calls per scene; median (min)\n");
    println!("| scene | casters | true sun (az/el °) | found (az/el °) | sun-estimate ms: median (min) |");
    println!("|---|---:|---|---|---:|");
    let cases: [(&str, usize, Light); 5] = [
        ("1920×1080 sunny", 4, Light::sunny(90.0, 35.0)),
        ("1920×1080 sunny", 8, Light::sunny(-60.0, 45.0)),
        ("1920×1080 low sun", 8, Light::sunny(140.0, 15.0)),
        ("1920×1080 sunny", 16, Light::sunny(30.0, 50.0)),
        ("1920×1080 overcast", 8, Light::overcast()),
    ];
    for (k, (name, people, light)) in cases.iter().enumerate() {
        let s = scene(1920, 1080, *people, light, 7000 + k as u64)?;
        let first = estimate_sun(&s.photo, &s.camera, &s.casters, &[])?;
        let mut times = Vec::with_capacity(iters);
        for _ in 0..iters {
            let t = Instant::now();
            let r = estimate_sun(&s.photo, &s.camera, &s.casters, &[])?;
            times.push(t.elapsed().as_secs_f64() * 1e3);
            std::hint::black_box(r);
        }
        times.sort_by(f64::total_cmp);
        let truth = light.sun.map_or("none".to_string(), |(a, e, _)| {
            format!("{:.0} / {:.0}", a.to_degrees(), e.to_degrees())
        });
        let found = match first {
            SunFinding::Found(e) => format!(
                "{:.1} / {:.1}",
                e.azimuth.to_degrees(),
                e.elevation.to_degrees()
            ),
            SunFinding::NoSun(_) => "no sun".into(),
        };
        println!(
            "| {name} | {} | {truth} | {found} | {:.1} ({:.1}) |",
            s.casters.len(),
            times[times.len() / 2],
            times[0]
        );
    }
    Ok(())
}
