//! The commands on one photo: the main job (insert), `estimate`, `detect`, and `train-scale`:
//! each turns its arguments into options, runs the use case, and prints the result.
//!
//! # Conventions
//! Printed through [`Output`]: results (summaries, JSON to `-`) on standard output, warnings and
//! notes on standard error. With `--json -` standard output holds the JSON alone.

use std::path::Path;

use super::args::{DetectArgs, EstimateArgs, InsertArgs, TrainScaleArgs};
use super::{CliError, Output};
use crate::app::insert::{insert_photo, JobOptions};
use crate::app::options::check_threads;
use crate::app::photo::{estimate_photo, make_detector};
use crate::estimate::learned::{self, TrainOptions};
use crate::io;

/// Run the main command.
pub fn run_insert(a: &InsertArgs, out: Output) -> Result<(), CliError> {
    let opts = a.to_options()?;
    let done = insert_photo(
        &opts,
        JobOptions {
            verbose: !out.quiet,
            ..JobOptions::default()
        },
    )?;
    if a.json.as_deref() == Some(Path::new("-")) {
        // Standard output holds the JSON alone (printed when it was written).
        return Ok(());
    }
    let f = &done.finished;
    out.result(&f.camera.summary());
    out.result_line(&format!(
        "placed {} prop(s) of {:.2} m; wrote {} (estimate {:.0} ms, render+composite {:.0} ms on {}, total {:.0} ms)",
        f.placed,
        f.prop_height_m,
        f.output.display(),
        f.estimate_ms,
        f.render_ms + f.finish_ms,
        done.adapter,
        done.total_ms
    ));
    Ok(())
}

/// Minimum keypoint score drawn in the detect overlay.
const OVERLAY_KEYPOINT_SCORE: f64 = 0.3;

pub fn run_detect(a: &DetectArgs, out: Output) -> Result<(), CliError> {
    for out in [&a.json, &a.overlay].into_iter().flatten() {
        if out != Path::new("-") {
            io::check_output(out, &a.photo, a.force)?;
        }
    }
    if let Some(overlay) = &a.overlay {
        io::image_format_of(overlay)?;
    }
    let (img, _) = io::load_photo(&a.photo, a.input.max_pixels)?;
    let det = make_detector(&a.input.to_options())?;
    let dets = det
        .detect(&img)
        .map_err(|source| crate::app::Error::Detect {
            path: a.photo.clone(),
            source,
        })?;
    let doc = crate::detect::detect_document(
        &a.photo.display().to_string(),
        img.width(),
        img.height(),
        &dets,
    );
    let text = serde_json::to_string_pretty(&doc).map_err(|e| CliError::Internal(e.to_string()))?;
    if let Some(path) = &a.overlay {
        io::save_image(
            path,
            &crate::detect::overlay::draw(&img, &dets, OVERLAY_KEYPOINT_SCORE),
        )?;
    }
    match a.json.as_deref() {
        Some(p) if p == Path::new("-") => println!("{text}"),
        Some(p) => io::write_atomic(p, format!("{text}\n").as_bytes())?,
        None => {}
    }
    if a.json.as_deref() != Some(Path::new("-")) {
        out.result_line(&format!(
            "{} ({}×{}): {} objects",
            a.photo.display(),
            img.width(),
            img.height(),
            dets.len()
        ));
        for (i, d) in dets.iter().enumerate() {
            out.result_line(&format!(
                "  #{i:<2} {:<6} [{:.0}, {:.0}, {:.0}, {:.0}] score {:.2}  {}",
                format!("{:?}", d.class).to_lowercase(),
                d.bbox_px[0],
                d.bbox_px[1],
                d.bbox_px[2],
                d.bbox_px[3],
                d.score,
                if d.usable {
                    "usable".to_string()
                } else {
                    format!("not usable: {}", d.reason)
                }
            ));
        }
    }
    Ok(())
}

pub fn run_train_scale(a: &TrainScaleArgs, out: Output) -> Result<(), CliError> {
    if a.output.exists() && !a.force {
        return Err(CliError::Input(format!(
            "{}: exists (pass --force to overwrite)",
            a.output.display()
        )));
    }
    check_threads(a.threads).map_err(crate::app::Error::from)?;
    let opts = TrainOptions {
        threads: a.threads,
        seed: a.seed,
        steps: a.steps,
        batch: a.batch,
        lr: a.lr,
        ..TrainOptions::default()
    };
    let (net, report) = learned::train(&opts, |line| out.diag(&format!("train-scale: {line}")))
        .map_err(crate::app::Error::from)?;
    let command = format!(
        "svm-insert train-scale --seed {} --steps {} --batch {} --lr {} --threads {}",
        a.seed, a.steps, a.batch, a.lr, a.threads
    );
    let bytes = net
        .to_bytes(&learned::provenance(&opts, &report, &command))
        .map_err(crate::app::Error::from)?;
    io::write_atomic(&a.output, &bytes)?;
    out.result_line(&format!(
        "{}: {} parameters, {} steps in {:.0} s, loss {:.3} → {:.3}",
        a.output.display(),
        report.parameters,
        report.steps,
        report.seconds,
        report.first_loss,
        report.last_loss
    ));
    for (j, l) in report.validation.iter().enumerate() {
        out.result_line(&format!(
            "  layer {j}: L_vt {:.4}, prior NLL {:.3}, |ln h_cam − ln h| {:.4} (validation, training seed space)",
            l.l_vt, l.prior, l.ln_cam_err
        ));
    }
    out.result_line(&format!("  command: {command}"));
    Ok(())
}

pub fn run_estimate(a: &EstimateArgs, out: Output) -> Result<(), CliError> {
    for out in [&a.json, &a.overlay].into_iter().flatten() {
        if out != Path::new("-") {
            io::check_output(out, &a.photo, a.force)?;
        }
    }
    if let Some(overlay) = &a.overlay {
        io::image_format_of(overlay)?;
    }
    let r = estimate_photo(&a.photo, &a.camera.to_options())?;
    for w in &r.warnings {
        out.diag(&format!("warning: {w}"));
    }
    if let Some(path) = &a.overlay {
        let (photo, _) = io::load_photo(&a.photo, a.camera.input.max_pixels)?;
        let img = crate::overlay::draw(&photo, &r.estimate, &r.objects, Some(&r.level.line));
        io::save_image(path, &img)?;
    }
    let text = r.json.to_json();
    match a.json.as_deref() {
        Some(p) if p == Path::new("-") => println!("{text}"),
        Some(p) => {
            io::write_atomic(p, format!("{text}\n").as_bytes())?;
            out.result(&r.json.summary());
        }
        None => out.result(&r.json.summary()),
    }
    Ok(())
}
