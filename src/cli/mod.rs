//! The command line: clap definitions ([`args`], [`batch`], [`study`]), the commands that parse
//! into the use cases' option structs and print their results ([`commands`]), and the one place
//! where errors become messages and exit codes ([`CliError`]).
//!
//! # Conventions
//! Degrees and metres on the command line; see [`crate::camera`] for the signs. Exit codes: 0 on
//! success, 2 for bad input (the message names the file and the problem), 1 for internal errors.
//! Every command prints the same way ([`Output`]): results (summaries, tables, JSON to `-`) go to
//! standard output; warnings, notes, progress and errors to standard error. `--quiet` keeps only
//! errors and what was asked for by name (`--json -`, `ab-report`'s table or JSON).

pub mod args;
pub mod batch;
pub mod commands;
pub mod detach;
pub mod study;

use clap::{Parser, Subcommand};
use thiserror::Error;

use crate::app::{self, BatchError, OptionsError};
use crate::estimate::learned::LearnedError;
use crate::estimate::EstimateError;
use crate::io::IoError;
use crate::render::RenderError;
use crate::scene_export::SceneExportError;

pub use args::{CameraArgs, DetectArgs, EstimateArgs, InputArgs, InsertArgs, TrainScaleArgs};

/// Errors of a command, split by who must act.
#[derive(Debug, Error)]
pub enum CliError {
    /// Bad input: exit code 2.
    #[error("{0}")]
    Input(String),
    /// Internal failure: exit code 1.
    #[error("{0}")]
    Internal(String),
}

impl CliError {
    /// The process exit code.
    pub fn exit_code(&self) -> i32 {
        match self {
            CliError::Input(_) => 2,
            CliError::Internal(_) => 1,
        }
    }
}

/// Whether a use case's error is the input's fault (exit 2) rather than this program's or the
/// machine's (exit 1).
fn is_input_error(e: &app::Error) -> bool {
    use app::Error as E;
    match e {
        E::Io(io) | E::Options(OptionsError::Io(io)) => !io.is_internal(),
        E::Options(_)
        | E::Calibrate { .. }
        | E::NoDetectorModel(_)
        | E::DetectorModel { .. }
        | E::Prop(_)
        | E::Scene(_)
        | E::PlaceAt { .. }
        | E::NothingToStandBeside { .. }
        | E::LayersFolder { .. }
        | E::Study(_) => true,
        // The learned model's weights or libtorch failing is not the photo's fault.
        E::Estimate { source, .. } => !matches!(source, EstimateError::Learned(_)),
        E::Detector(_) | E::Detect { .. } => false,
        E::Render(r) => matches!(
            r,
            RenderError::Camera(_)
                | RenderError::InvalidLighting(_)
                | RenderError::InvalidInstance(_)
        ),
        E::Batch(b) => !matches!(b, BatchError::Gpu { .. } | BatchError::ReportWrite { .. }),
        E::Learned(l) => matches!(l, LearnedError::Options(_)),
        E::SceneExport(x) => match x {
            SceneExportError::Io(io) => !io.is_internal(),
            SceneExportError::NotGltf(_) | SceneExportError::NoFolder(_) => true,
            SceneExportError::NotFinite(_) | SceneExportError::Texture(_) => false,
        },
        E::Composite(_) | E::Internal(_) => false,
    }
}

impl From<app::Error> for CliError {
    fn from(e: app::Error) -> Self {
        if is_input_error(&e) {
            CliError::Input(e.to_string())
        } else {
            CliError::Internal(e.to_string())
        }
    }
}

impl From<IoError> for CliError {
    fn from(e: IoError) -> Self {
        app::Error::from(e).into()
    }
}

impl From<BatchError> for CliError {
    fn from(e: BatchError) -> Self {
        app::Error::from(e).into()
    }
}

impl From<crate::study::StudyError> for CliError {
    fn from(e: crate::study::StudyError) -> Self {
        app::Error::from(e).into()
    }
}

/// A clap error as one line naming the argument: clap's first line, and when that line ends in a
/// colon (the "required arguments were not provided:" kind), the indented lines after it joined,
/// e.g. `the following required arguments were not provided: --prop <FILE>`.
pub fn one_line_clap_error(rendered: &str) -> String {
    let mut lines = rendered.lines();
    let first = lines
        .next()
        .unwrap_or("invalid arguments")
        .trim_start_matches("error: ")
        .trim_end()
        .to_owned();
    if !first.ends_with(':') {
        return first;
    }
    let named: Vec<&str> = lines
        .take_while(|l| l.starts_with(char::is_whitespace) && !l.trim().is_empty())
        .map(str::trim)
        .collect();
    if named.is_empty() {
        first
    } else {
        format!("{first} {}", named.join(", "))
    }
}

/// svm-insert: measure the world in a single photo and put things into it at their true size.
#[derive(Debug, Parser)]
#[command(
    name = "svm-insert",
    version,
    about,
    args_conflicts_with_subcommands = true,
    subcommand_negates_reqs = true
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
    #[command(flatten)]
    pub insert: InsertArgs,
    /// Print only errors (and what `--json -` or `ab-report` was asked for): no summary,
    /// warnings, notes or progress.
    #[arg(short = 'q', long, global = true)]
    pub quiet: bool,
}

/// Where a command's lines go: results on standard output, diagnostics (warnings, notes,
/// progress) on standard error, both silenced by `--quiet`. Errors are printed by `main`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Output {
    pub quiet: bool,
}

impl Output {
    /// A result (text with its own line ends) on standard output.
    pub fn result(&self, text: &str) {
        if !self.quiet {
            print!("{text}");
        }
    }

    /// A result line on standard output.
    pub fn result_line(&self, line: &str) {
        if !self.quiet {
            println!("{line}");
        }
    }

    /// A diagnostic line (`warning: …`, `note: …`, progress) on standard error.
    pub fn diag(&self, line: &str) {
        if !self.quiet {
            eprintln!("{line}");
        }
    }
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Estimate the camera (horizon, FOV, metric height) from the people and cars in a photo.
    Estimate(EstimateArgs),
    /// Insert props into many photos (manifest or glob) with one warm renderer; resumable,
    /// shardable (`--shard I/N`), with a `report.jsonl`.
    Batch(batch::BatchArgs),
    /// Join the reports of the shards of a batch.
    MergeReports(batch::MergeReportsArgs),
    /// Render each photo under two settings for a blind A/B user study (pairs, key, study page).
    AbPairs(study::AbPairsArgs),
    /// Score the answers of an A/B study: preferences, Wilson 95 % intervals, binomial p-values.
    AbReport(study::AbReportArgs),
    /// Detect the people (with keypoints) and cars in a photo.
    Detect(DetectArgs),
    /// Train ScaleNet's learned camera-height cascade (`--method learned`) on seeded synthetic
    /// scenes; writes safetensors weights with their provenance in the header.
    TrainScale(TrainScaleArgs),
}

/// Run a parsed command line.
pub fn run(cli: Cli) -> Result<(), CliError> {
    let out = Output { quiet: cli.quiet };
    match cli.command {
        Some(Command::Estimate(a)) => commands::run_estimate(&a, out),
        Some(Command::Detect(a)) => commands::run_detect(&a, out),
        Some(Command::TrainScale(a)) => commands::run_train_scale(&a, out),
        Some(Command::Batch(a)) => batch::run_batch(&a, out),
        Some(Command::MergeReports(a)) => batch::run_merge(&a, out),
        Some(Command::AbPairs(a)) => study::run_pairs(&a, out),
        Some(Command::AbReport(a)) => study::run_report(&a),
        None => commands::run_insert(&cli.insert, out),
    }
}
