//! `svm-insert batch` and `merge-reports`: arguments, the options shared with `ab-pairs`, and the
//! printed summary.
//!
//! # Conventions
//! Shared options are text, checked per row by [`crate::app::options`]'s parsers; `--set KEY=VALUE`
//! takes any other main-command option. The summary goes to standard output, progress and the
//! first failed and warned rows to standard error ([`Output`]); exit 2 when rows failed, 1 when
//! the GPU was missing or lost.

use std::path::PathBuf;

use clap::Args;

use super::{CliError, Output};
use crate::app::batch::settings::Settings;
use crate::app::batch::{self, BatchError, BatchOptions, OutputFormat, ProgressMode, Status};

/// Failed (and warned) rows printed at the end of a batch (the report has them all).
const FAILED_ROWS_SHOWN: usize = 10;

fn parse_format(s: &str) -> Result<OutputFormat, String> {
    s.parse()
}

fn parse_progress(s: &str) -> Result<ProgressMode, String> {
    s.parse()
}

/// `svm-insert batch`.
#[derive(Debug, Clone, Args)]
pub struct BatchArgs {
    /// Manifests (`.jsonl`, `.csv`), photos, or quoted globs such as 'photos/*.jpg'.
    #[arg(required = true, value_name = "INPUT")]
    pub inputs: Vec<String>,
    /// Output folder (created); rows' relative `output` paths are inside it.
    #[arg(short = 'o', long = "output-dir", value_name = "DIR")]
    pub out: PathBuf,
    /// Format of default-named outputs (`STEM.svm.png` or `STEM.svm.jpg`).
    #[arg(long, default_value = "png", value_parser = parse_format, value_name = "png|jpg")]
    pub format: OutputFormat,
    /// Worker threads for the CPU stages (default: the number of cores).
    #[arg(short = 'j', long, value_name = "N")]
    pub jobs: Option<usize>,
    /// Redo rows whose output already exists.
    #[arg(long)]
    pub force: bool,
    /// Process only rows I, I+N, I+2N, … (0-based), e.g. `--shard $SLURM_ARRAY_TASK_ID/16`.
    #[arg(long, value_name = "I/N")]
    pub shard: Option<String>,
    /// The report (default `DIR/report.jsonl`, or `DIR/report-I-of-N.jsonl` for a shard).
    #[arg(long, value_name = "FILE")]
    pub report: Option<PathBuf>,
    /// Progress display.
    #[arg(long, default_value = "auto", value_parser = parse_progress, value_name = "auto|bar|plain|none")]
    pub progress: ProgressMode,
    #[command(flatten)]
    pub shared: SharedOptions,
}

/// `svm-insert merge-reports`.
#[derive(Debug, Clone, Args)]
pub struct MergeReportsArgs {
    /// Shard reports (`report-*.jsonl`).
    #[arg(required = true, value_name = "REPORT")]
    pub reports: Vec<PathBuf>,
    /// The merged report.
    #[arg(short = 'o', long = "output", value_name = "FILE")]
    pub output: PathBuf,
}

/// The main command's options shared by `batch` and `ab-pairs` (as text; each row's values are
/// checked by the value parsers of [`crate::app::options`]).
#[derive(Debug, Clone, Default, Args)]
pub struct SharedOptions {
    /// The prop to insert (glTF 2.0 or OBJ); rows may override it.
    #[arg(long, value_name = "FILE")]
    pub prop: Option<String>,
    /// Height of the prop in metres, or `native`.
    #[arg(long, value_name = "M", allow_negative_numbers = true)]
    pub height: Option<String>,
    /// Turn of the prop away from facing the camera, degrees.
    #[arg(long, value_name = "DEG", allow_negative_numbers = true)]
    pub yaw: Option<String>,
    /// Which people get a prop: all, largest, or the N largest.
    #[arg(long, value_name = "MODE")]
    pub place: Option<String>,
    /// Sun elevation, degrees.
    #[arg(long, value_name = "DEG", allow_negative_numbers = true)]
    pub sun_elevation: Option<String>,
    /// Sun azimuth, degrees.
    #[arg(long, value_name = "DEG", allow_negative_numbers = true)]
    pub sun_azimuth: Option<String>,
    /// Shadow edge softness, 0 … 1.
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    pub shadow_softness: Option<String>,
    /// Camera pitch in degrees, positive looking down.
    #[arg(long, value_name = "DEG", allow_negative_numbers = true)]
    pub pitch: Option<String>,
    /// Camera roll in degrees.
    #[arg(long, value_name = "DEG", allow_negative_numbers = true)]
    pub roll: Option<String>,
    /// Vertical field of view in degrees.
    #[arg(long, value_name = "DEG", allow_negative_numbers = true)]
    pub vfov: Option<String>,
    /// Camera height above the ground in metres.
    #[arg(long, value_name = "M", allow_negative_numbers = true)]
    pub camera_height: Option<String>,
    /// Estimation method (auto, map, fixed-height, hoiem, learned, learned-l1).
    #[arg(long, value_name = "METHOD")]
    pub method: Option<String>,
    /// Height prior of a class, `CLASS=MEAN,SIGMA` (repeatable).
    #[arg(long = "prior", value_name = "CLASS=MEAN,SIGMA")]
    pub priors: Vec<String>,
    /// Any other main-command option as KEY=VALUE (repeatable), e.g. `--set focal-35mm=28`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
}

impl SharedOptions {
    /// These options as settings.
    pub fn settings(&self) -> Result<Settings, String> {
        let mut s = Settings::new();
        let single = [
            ("prop", &self.prop),
            ("height", &self.height),
            ("yaw", &self.yaw),
            ("place", &self.place),
            ("sun-elevation", &self.sun_elevation),
            ("sun-azimuth", &self.sun_azimuth),
            ("shadow-softness", &self.shadow_softness),
            ("pitch", &self.pitch),
            ("roll", &self.roll),
            ("vfov", &self.vfov),
            ("camera-height", &self.camera_height),
            ("method", &self.method),
        ];
        for (k, v) in single {
            if let Some(v) = v {
                s.set(k, v)?;
            }
        }
        for p in &self.priors {
            s.set("prior", p)?;
        }
        for kv in &self.set {
            let (k, v) = kv
                .split_once('=')
                .ok_or_else(|| format!("--set {kv:?}: expected KEY=VALUE"))?;
            s.set(k, v)?;
        }
        Ok(s)
    }
}

impl BatchArgs {
    /// These arguments as options.
    pub fn to_options(&self) -> Result<BatchOptions, CliError> {
        Ok(BatchOptions {
            inputs: self.inputs.clone(),
            out: self.out.clone(),
            format: self.format,
            jobs: self.jobs,
            force: self.force,
            shard: self.shard.clone(),
            report: self.report.clone(),
            progress: self.progress,
            settings: self.shared.settings().map_err(BatchError::Options)?,
        })
    }
}

/// Run `svm-insert batch`.
pub fn run_batch(args: &BatchArgs, out: Output) -> Result<(), CliError> {
    let mut options = args.to_options()?;
    if out.quiet {
        options.progress = ProgressMode::None;
    }
    let done = batch::run(&options)?;
    let failed: Vec<_> = done
        .rows
        .iter()
        .filter(|r| r.status == Status::Failed)
        .collect();
    for r in failed.iter().take(FAILED_ROWS_SHOWN) {
        out.diag(&format!(
            "failed: row {} ({}): {}",
            r.row,
            r.source,
            r.error.as_deref().unwrap_or("?")
        ));
    }
    let warned: Vec<_> = done
        .rows
        .iter()
        .filter(|r| !r.warnings.is_empty())
        .collect();
    for r in warned.iter().take(FAILED_ROWS_SHOWN) {
        for w in &r.warnings {
            out.diag(&format!("warning: row {} ({}): {w}", r.row, r.source));
        }
    }
    if warned.len() > FAILED_ROWS_SHOWN {
        out.diag(&format!(
            "warning: {} more rows have warnings (see the report)",
            warned.len() - FAILED_ROWS_SHOWN
        ));
    }
    let ok = done.count(Status::Ok);
    let secs = done.seconds;
    out.result_line(&format!(
        "batch: {} rows{}: {ok} done, {} skipped, {} failed in {secs:.1} s ({:.2} images/s, {} jobs, {}); report {}",
        done.rows.len(),
        if done.shard.1 > 1 {
            format!(" (shard {}/{} of {})", done.shard.0, done.shard.1, done.rows_total)
        } else {
            String::new()
        },
        done.count(Status::Skipped),
        failed.len(),
        if secs > 0.0 { ok as f64 / secs } else { 0.0 },
        done.jobs,
        done.adapter,
        done.report.display()
    ));
    done.result()?;
    Ok(())
}

/// Run `svm-insert merge-reports`.
pub fn run_merge(args: &MergeReportsArgs, out: Output) -> Result<(), CliError> {
    let (rows, missing) = batch::merge(&args.reports, &args.output)?;
    let count = |s: Status| rows.iter().filter(|r| r.status == s).count();
    let failed = count(Status::Failed);
    out.result_line(&format!(
        "merged {} reports: {} rows: {} done, {} skipped, {failed} failed, {missing} missing; wrote {}",
        args.reports.len(),
        rows.len(),
        count(Status::Ok),
        count(Status::Skipped),
        args.output.display()
    ));
    if failed > 0 || missing > 0 {
        return Err(BatchError::Incomplete { failed, missing }.into());
    }
    Ok(())
}
