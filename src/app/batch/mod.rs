//! Batch compositing: many photos through one warm pipeline, resumable, shardable, with a report.
//!
//! The CPU stages (decode, estimate, place; composite, encode, write) run on `--jobs` worker
//! threads; one thread drives the single GPU renderer ([`crate::app::insert::Inserter`]), fed through a
//! bounded queue. Workers prefer finishing rendered rows over starting new ones, so memory stays
//! bounded. A row that fails (unreadable photo, no people, bad prop, bad manifest line) is
//! recorded in the report and the batch goes on.
//!
//! # Conventions
//! Rows are numbered from 0 in input order ([`manifest`]); `--shard I/N` (0 ≤ I < N) takes the
//! rows whose number is I modulo N, so N shards cover every row exactly once. An output that
//! exists and is complete (a readable header and the format's end marker) is skipped unless
//! `--force`. Outputs are written atomically ([`crate::io`]); leftovers of an interrupted write
//! (`.NAME.tmp-PID`) are removed when the row is redone. The report is JSON Lines, one
//! `svm-insert/batch-row@1` object per row of the shard, sorted by row; times in milliseconds.

pub mod manifest;
pub mod progress;
pub mod report;
pub mod resume;
mod scheduler;
pub mod settings;

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use thiserror::Error;

use super::insert::Inserter;
use super::Result;

use progress::Progress;
pub use progress::ProgressMode;
use report::ReportLog;
pub use report::{
    merge_reports, read_report, write_report, RowReport, Status, Timings, ROW_SCHEMA,
};
pub use resume::output_is_complete;
use scheduler::{not_rendered, row_report, run_pipeline, Task};
use settings::Settings;

/// Errors of batch bookkeeping (the rows' own errors go to the report).
#[derive(Debug, Error)]
pub enum BatchError {
    #[error("--shard {0:?}: expected I/N with 0 ≤ I < N, e.g. 0/4")]
    Shard(String),
    #[error(transparent)]
    Manifest(#[from] manifest::ManifestError),
    #[error("{path}: line {line}: {why}")]
    Report {
        path: PathBuf,
        line: usize,
        why: String,
    },
    #[error("{}: cannot write the report: {source}", path.display())]
    ReportWrite {
        path: PathBuf,
        source: std::io::Error,
    },
    /// The options shared by every row do not check out.
    #[error("batch options: {0}")]
    Options(String),
    #[error("--jobs must be at least 1")]
    Jobs,
    #[error("{}: cannot create the output folder: {source}", path.display())]
    OutputFolder {
        path: PathBuf,
        source: std::io::Error,
    },
    /// The GPU was missing or lost: the rows not rendered are to be resumed.
    #[error(
        "{why}; {ok} rows done, {skipped} skipped, {failed} failed or not rendered; finished outputs \
         are kept: rerun the same command to resume (see {})",
        report.display()
    )]
    Gpu {
        why: String,
        ok: usize,
        skipped: usize,
        failed: usize,
        report: PathBuf,
    },
    #[error("{failed} of {total} rows failed (see {})", report.display())]
    RowsFailed {
        failed: usize,
        total: usize,
        report: PathBuf,
    },
    #[error("{failed} rows failed and {missing} are missing from the reports")]
    Incomplete { failed: usize, missing: usize },
}

/// Output image format of a batch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum OutputFormat {
    #[default]
    Png,
    Jpg,
}

impl std::str::FromStr for OutputFormat {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "png" => Ok(Self::Png),
            "jpg" | "jpeg" => Ok(Self::Jpg),
            _ => Err(format!("--format {s:?}: expected png or jpg")),
        }
    }
}

/// Options of a batch.
#[derive(Debug, Clone, PartialEq)]
pub struct BatchOptions {
    /// Manifests (`.jsonl`, `.csv`), photos, or globs.
    pub inputs: Vec<String>,
    /// Output folder (created); rows' relative `output` paths are inside it.
    pub out: PathBuf,
    /// Format of default-named outputs.
    pub format: OutputFormat,
    /// CPU worker threads (default: the number of cores).
    pub jobs: Option<usize>,
    /// Redo rows whose output already exists.
    pub force: bool,
    /// `I/N`: process only rows I, I+N, … (0-based).
    pub shard: Option<String>,
    /// The report (default `OUT/report.jsonl`, or `OUT/report-I-of-N.jsonl` for a shard).
    pub report: Option<PathBuf>,
    pub progress: ProgressMode,
    /// Main-command settings shared by every row (a row's own values win).
    pub settings: Settings,
}

/// What a batch did.
#[derive(Debug, Clone)]
pub struct BatchOutcome {
    /// The report of every row of the shard, sorted by row.
    pub rows: Vec<RowReport>,
    /// `(I, N)` of the shard, and the rows of the whole manifest.
    pub shard: (usize, usize),
    pub rows_total: usize,
    pub jobs: usize,
    /// The renderer's adapter (`-` when nothing was rendered).
    pub adapter: String,
    pub report: PathBuf,
    pub seconds: f64,
    /// Why nothing or not everything could be rendered (no adapter, device lost).
    pub gpu_failure: Option<String>,
}

impl BatchOutcome {
    /// Rows with this status.
    pub fn count(&self, status: Status) -> usize {
        self.rows.iter().filter(|r| r.status == status).count()
    }

    /// Success, or the error the batch ends with: the GPU failure, else the failed rows.
    pub fn result(&self) -> std::result::Result<(), BatchError> {
        let failed = self.count(Status::Failed);
        if let Some(why) = &self.gpu_failure {
            Err(BatchError::Gpu {
                why: why.clone(),
                ok: self.count(Status::Ok),
                skipped: self.count(Status::Skipped),
                failed,
                report: self.report.clone(),
            })
        } else if failed == 0 {
            Ok(())
        } else {
            Err(BatchError::RowsFailed {
                failed,
                total: self.rows.len(),
                report: self.report.clone(),
            })
        }
    }
}

/// Parse `I/N`.
pub fn parse_shard(s: &str) -> std::result::Result<(usize, usize), BatchError> {
    let bad = || BatchError::Shard(s.to_owned());
    let (i, n) = s.split_once('/').ok_or_else(bad)?;
    let i: usize = i.trim().parse().map_err(|_| bad())?;
    let n: usize = n.trim().parse().map_err(|_| bad())?;
    if n == 0 || i >= n {
        return Err(bad());
    }
    Ok((i, n))
}

/// Run a batch: every row of the shard through one warm pipeline, with a report.
pub fn run(args: &BatchOptions) -> Result<BatchOutcome> {
    let t0 = Instant::now();
    // Without it the batch runs as well, only with more page faults.
    let _ = crate::app::memory::keep_freed_memory();
    let shard = match &args.shard {
        Some(s) => parse_shard(s)?,
        None => (0, 1),
    };
    let jobs = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    if jobs == 0 {
        return Err(BatchError::Jobs.into());
    }
    let base = &args.settings;
    // Check the shared options once, up front (a row can still override them, and may be the
    // one to name the prop).
    let mut probe = base.clone();
    if probe.get("prop").is_none() {
        probe.set("prop", "prop.glb").map_err(BatchError::Options)?;
    }
    probe
        .to_insert_options(Path::new("photo.jpg"), Path::new("out.png"))
        .map_err(BatchError::Options)?;
    let rows = manifest::read_inputs(&args.inputs).map_err(BatchError::from)?;
    let total = rows.len();
    std::fs::create_dir_all(&args.out).map_err(|source| BatchError::OutputFolder {
        path: args.out.clone(),
        source,
    })?;
    let report_path = args.report.clone().unwrap_or_else(|| {
        if shard.1 == 1 {
            args.out.join("report.jsonl")
        } else {
            args.out
                .join(format!("report-{}-of-{}.jsonl", shard.0, shard.1))
        }
    });

    // The rows of this shard, their outputs, and which are already done.
    let mut seen: HashMap<PathBuf, usize> = HashMap::new();
    let mut tasks = Vec::new();
    let mut reports = Vec::new();
    let mut pending = Vec::new();
    for row in rows {
        let output = args.out.join(
            row.output
                .clone()
                .unwrap_or_else(|| resume::default_name(&row.photo, args.format)),
        );
        let settings = base.overridden_by(&row.settings);
        // Duplicate outputs are checked over all rows, so every shard agrees.
        let dup = seen.get(&output).copied();
        seen.entry(output.clone()).or_insert(row.index);
        if row.index % shard.1 != shard.0 {
            continue;
        }
        let task = Task {
            output: Some(output.clone()),
            row,
            settings,
        };
        let mut rep = row_report(&task, shard, total);
        if let Some(e) = &task.row.error {
            rep.error = Some(e.clone());
        } else if let Some(first) = dup {
            rep.error = Some(format!(
                "{}: output {} is also the output of row {first}",
                task.row.source,
                output.display()
            ));
        } else if !args.force && output_is_complete(&output) {
            rep.status = Status::Skipped;
        } else {
            pending.push(tasks.len());
        }
        reports.push(rep);
        tasks.push(task);
    }
    let log = ReportLog::create(&report_path)?;
    let mut progress = Progress::new(tasks.len(), args.progress);
    for r in &reports {
        // Skipped rows and rows that failed before starting are done already.
        if r.status == Status::Skipped || r.error.is_some() {
            progress.record(r.status);
            log.append(r);
        }
    }

    // Reports are indexed by slot in `pending`; the rest are final already.
    let mut final_reports: Vec<Option<RowReport>> = reports.into_iter().map(Some).collect();
    let slot_reports: Vec<RowReport> = pending
        .iter()
        .filter_map(|&t| final_reports[t].take())
        .collect();
    let mut adapter = String::from("-");
    // Why nothing (no adapter) or not everything (device lost) could be rendered.
    let mut gpu_failure: Option<String> = None;
    if !pending.is_empty() {
        match Inserter::new() {
            Ok(inserter) => {
                adapter = inserter.adapter_description();
                let (done, p, lost) = run_pipeline(
                    &inserter,
                    &tasks,
                    &pending,
                    slot_reports,
                    progress,
                    jobs,
                    &log,
                );
                progress = p;
                gpu_failure = lost;
                for (slot, rep) in pending.iter().zip(done) {
                    final_reports[*slot] = Some(rep);
                }
            }
            Err(e) => {
                // No GPU: every row still to do fails with the reason; the report says so.
                let why = not_rendered(&e.to_string());
                for (slot, mut rep) in pending.iter().zip(slot_reports) {
                    rep.error = Some(why.clone());
                    progress.record(rep.status);
                    log.append(&rep);
                    final_reports[*slot] = Some(rep);
                }
                gpu_failure = Some(e.to_string());
            }
        }
    }
    drop(log);
    progress.finish();
    let mut all: Vec<RowReport> = final_reports.into_iter().flatten().collect();
    all.sort_by_key(|r| r.row);
    write_report(&report_path, &all)?;

    Ok(BatchOutcome {
        rows: all,
        shard,
        rows_total: total,
        jobs,
        adapter,
        report: report_path,
        seconds: t0.elapsed().as_secs_f64(),
        gpu_failure,
    })
}

/// Join shard reports into `output`: the merged rows and how many are missing.
pub fn merge(reports: &[PathBuf], output: &Path) -> Result<(Vec<RowReport>, usize)> {
    let mut all = Vec::new();
    for p in reports {
        all.extend(read_report(p)?);
    }
    let (rows, missing) = merge_reports(all);
    write_report(output, &rows)?;
    Ok((rows, missing))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_cover_every_row_once() {
        assert_eq!(parse_shard("0/1").unwrap(), (0, 1));
        assert_eq!(parse_shard("3/4").unwrap(), (3, 4));
        for bad in ["4/4", "1/0", "x/2", "1", "-1/3"] {
            assert!(parse_shard(bad).is_err(), "{bad}");
        }
    }
}
