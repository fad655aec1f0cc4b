//! `svm-insert ab-pairs` and `ab-report`: arguments and printing.
//!
//! # Conventions
//! Side settings are `KEY=VALUE …` text over the shared options ([`crate::app::study`]). The
//! report prints as a table, or as `svm-insert/ab-report@1` JSON with `--json`.

use std::path::PathBuf;

use clap::Args;

use super::batch::SharedOptions;
use super::{CliError, Output};
use crate::app::study::{make_pairs, score_answers, PairsOptions};
use crate::study::{format_table, StudyError};

/// `svm-insert ab-pairs`.
#[derive(Debug, Clone, Args)]
pub struct AbPairsArgs {
    /// Photos (or quoted globs, or manifests); objects from `STEM.objects.json` beside each photo.
    #[arg(required = true, value_name = "PHOTO")]
    pub photos: Vec<String>,
    /// Settings of side A, e.g. "method=map" (repeatable: one comparison per --a/--b).
    #[arg(long = "a", required = true, value_name = "SETTINGS")]
    pub a: Vec<String>,
    /// Settings of side B, e.g. "method=fixed-height" or "camera-height=x0.8".
    #[arg(long = "b", required = true, value_name = "SETTINGS")]
    pub b: Vec<String>,
    /// The study folder (created): pairs/, key.json, index.html.
    #[arg(short = 'o', long = "output", value_name = "DIR")]
    pub out: PathBuf,
    /// Seed of the left/right and order draws.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Comparisons drawn per photo (default: all of them).
    #[arg(long, value_name = "N")]
    pub per_image: Option<usize>,
    /// Overwrite an existing study in the folder.
    #[arg(long)]
    pub force: bool,
    /// Offer a "can't tell" answer (a button and the ↓ / 3 key; `tie` in the answers CSV).
    #[arg(long)]
    pub allow_tie: bool,
    #[command(flatten)]
    pub shared: SharedOptions,
}

/// `svm-insert ab-report`.
#[derive(Debug, Clone, Args)]
pub struct AbReportArgs {
    /// Answer files exported from the study page.
    #[arg(required = true, value_name = "ANSWERS.csv")]
    pub answers: Vec<PathBuf>,
    /// The study's key.json.
    #[arg(long, value_name = "FILE")]
    pub key: PathBuf,
    /// Print the `svm-insert/ab-report@1` JSON instead of the table.
    #[arg(long)]
    pub json: bool,
}

/// Run `svm-insert ab-pairs`.
pub fn run_pairs(args: &AbPairsArgs, out: Output) -> Result<(), CliError> {
    let shared = args
        .shared
        .settings()
        .map_err(|e| StudyError::Input(format!("options: {e}")))?;
    let done = make_pairs(&PairsOptions {
        photos: args.photos.clone(),
        a: args.a.clone(),
        b: args.b.clone(),
        out: args.out.clone(),
        seed: args.seed,
        per_image: args.per_image,
        force: args.force,
        allow_tie: args.allow_tie,
        shared,
    })?;
    for w in &done.warnings {
        out.diag(&format!("warning: {w}"));
    }
    for f in &done.failures {
        out.diag(&format!("failed: {f}"));
    }
    out.result_line(&format!(
        "ab-pairs: {} pairs from {} photos ({} failed); open {} in a browser; key {}",
        done.key.pairs.len(),
        done.photos,
        done.failures.len(),
        done.page_path.display(),
        done.key_path.display()
    ));
    done.result()?;
    Ok(())
}

/// Run `svm-insert ab-report`.
pub fn run_report(args: &AbReportArgs) -> Result<(), CliError> {
    let report = score_answers(&args.key, &args.answers)?;
    if args.json {
        let t =
            serde_json::to_string_pretty(&report).map_err(|e| CliError::Internal(e.to_string()))?;
        println!("{t}");
    } else {
        print!("{}", format_table(&report));
    }
    Ok(())
}
