//! Runs the built-in detector on photos and prints the `svm-insert/detect@1`-style objects as JSON,
//! optionally writing overlays: `cargo run --release --example detect_photo -- [--overlay DIR] PHOTO...`
use std::path::PathBuf;

use svm_insert::detect::{overlay, Detector, DetectorOptions, PoseMode};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let mut overlay_dir: Option<PathBuf> = None;
    let mut pose = PoseMode::WholeThenCrops;
    while let Some(a) = args.first().cloned() {
        match a.as_str() {
            "--overlay" => {
                overlay_dir = Some(PathBuf::from(args.get(1).ok_or("--overlay DIR")?));
                args.drain(..2);
            }
            "--whole" => {
                pose = PoseMode::WholeImage;
                args.remove(0);
            }
            "--crops" => {
                pose = PoseMode::Crops;
                args.remove(0);
            }
            _ => break,
        }
    }
    let opts = DetectorOptions {
        pose,
        ..DetectorOptions::default()
    };
    let det = Detector::new(&opts)?;
    for p in &args {
        let img = image::open(p)?.to_rgb8();
        let dets = det.detect(&img)?;
        let json = svm_insert::detect::detect_document(p, img.width(), img.height(), &dets);
        println!("{}", serde_json::to_string(&json)?);
        if let Some(dir) = &overlay_dir {
            std::fs::create_dir_all(dir)?;
            let name = PathBuf::from(p)
                .file_stem()
                .ok_or("name")?
                .to_string_lossy()
                .to_string();
            overlay::draw(&img, &dets, opts.usability.min_keypoint_score)
                .save(dir.join(format!("{name}.png")))?;
        }
    }
    Ok(())
}
