//! The batch report: one `svm-insert/batch-row@1` JSON line per row, appended while the batch
//! runs and rewritten sorted at the end; reading and merging shard reports.
//!
//! # Conventions
//! Rows are numbered from 0 in input order; times in milliseconds. A successful or skipped run of
//! a row wins over a failed one when shard reports are merged.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::sync::Mutex;

use serde::{Deserialize, Serialize};

use super::BatchError;
use crate::app::{Error, Result};
use crate::io;

/// Schema tag of a report line.
pub const ROW_SCHEMA: &str = "svm-insert/batch-row@1";

/// Status of a row.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Status {
    Ok,
    Skipped,
    Failed,
}

/// Stage times of a row (ms).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Timings {
    pub estimate: f64,
    pub prepare: f64,
    /// Waiting for the GPU thread.
    pub queue: f64,
    pub render: f64,
    pub finish: f64,
    pub total: f64,
}

/// One line of `report.jsonl`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RowReport {
    pub schema: String,
    pub row: usize,
    pub id: Option<String>,
    pub source: String,
    pub photo: String,
    pub output: Option<String>,
    pub status: Status,
    pub error: Option<String>,
    /// `[I, N]` of the shard that ran it.
    pub shard: [usize; 2],
    /// Rows in the whole manifest (all shards).
    pub rows_total: usize,
    pub settings: String,
    pub timings_ms: Timings,
    /// Props placed.
    pub placed: Option<usize>,
    /// The camera used (`camera` of `svm-insert/estimate@1`).
    pub camera: Option<serde_json::Value>,
    /// One-line warnings (e.g. the camera height is the eye-level prior's).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<String>,
}

/// The report file while the batch runs: each finished row is appended as one line and flushed,
/// so a batch that is killed leaves a valid report of the rows finished so far. At the end the
/// file is replaced (atomically) by the complete report, sorted by row.
pub(super) struct ReportLog {
    path: PathBuf,
    file: Mutex<Option<std::fs::File>>,
    /// Whether a failed append was reported on standard error already.
    warned: std::sync::atomic::AtomicBool,
}

impl ReportLog {
    /// Starts the report at `path` (emptying what a previous run left there).
    pub(super) fn create(path: &Path) -> Result<Self> {
        let file = std::fs::File::create(path).map_err(|source| BatchError::ReportWrite {
            path: path.to_owned(),
            source,
        })?;
        Ok(Self {
            path: path.to_owned(),
            file: Mutex::new(Some(file)),
            warned: std::sync::atomic::AtomicBool::new(false),
        })
    }

    /// Appends one row (one `write` of the whole line) and flushes it to the file.
    pub(super) fn append(&self, report: &RowReport) {
        use std::io::Write;
        let result = serde_json::to_string(report)
            .map_err(std::io::Error::other)
            .and_then(|mut line| {
                line.push('\n');
                match self.file.lock() {
                    Ok(mut f) => match f.as_mut() {
                        Some(f) => f.write_all(line.as_bytes()).and_then(|()| f.flush()),
                        None => Ok(()),
                    },
                    Err(_) => Err(std::io::Error::other("report lock poisoned")),
                }
            });
        if let Err(e) = result {
            // The complete report is still written at the end; say once that the partial one is
            // not being kept up to date.
            if !self.warned.swap(true, Ordering::SeqCst) {
                eprintln!(
                    "svm-insert: warning: {}: cannot append to the report: {e}",
                    self.path.display()
                );
            }
        }
    }
}

/// Write a complete report atomically.
pub fn write_report(path: &Path, reports: &[RowReport]) -> Result<()> {
    let mut text = String::new();
    for r in reports {
        let line = serde_json::to_string(r)
            .map_err(|e| Error::Internal(format!("cannot write the report: {e}")))?;
        text.push_str(&line);
        text.push('\n');
    }
    io::write_atomic(path, text.as_bytes())?;
    Ok(())
}

/// Read a report file.
pub fn read_report(path: &Path) -> Result<Vec<RowReport>> {
    let text = io::read_text(path)?;
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let r: RowReport = serde_json::from_str(line).map_err(|e| BatchError::Report {
            path: path.to_owned(),
            line: n + 1,
            why: e.to_string(),
        })?;
        out.push(r);
    }
    Ok(out)
}

/// Join shard reports: one line per row (a successful or skipped run of a row wins over a failed
/// one), sorted by row; rows that no report has are counted as missing.
pub fn merge_reports(reports: Vec<RowReport>) -> (Vec<RowReport>, usize) {
    let rank = |s: Status| match s {
        Status::Ok => 2,
        Status::Skipped => 1,
        Status::Failed => 0,
    };
    let mut by_row: HashMap<usize, RowReport> = HashMap::new();
    let mut total = 0;
    for r in reports {
        total = total.max(r.rows_total);
        match by_row.get(&r.row) {
            Some(old) if rank(old.status) > rank(r.status) => {}
            _ => {
                by_row.insert(r.row, r);
            }
        }
    }
    let mut rows: Vec<RowReport> = by_row.into_values().collect();
    rows.sort_by_key(|r| r.row);
    let missing = total.saturating_sub(rows.len());
    (rows, missing)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rep(row: usize, status: Status) -> RowReport {
        RowReport {
            schema: ROW_SCHEMA.into(),
            row,
            id: None,
            source: String::new(),
            photo: String::new(),
            output: None,
            status,
            error: None,
            shard: [0, 1],
            rows_total: 4,
            settings: String::new(),
            timings_ms: Timings::default(),
            placed: None,
            camera: None,
            warnings: Vec::new(),
        }
    }

    #[test]
    fn merge_prefers_success_and_counts_missing() {
        let (rows, missing) = merge_reports(vec![
            rep(2, Status::Ok),
            rep(0, Status::Failed),
            rep(0, Status::Ok),
            rep(2, Status::Failed),
        ]);
        assert_eq!(missing, 2);
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[0].row, 0);
        assert!(rows.iter().all(|r| r.status == Status::Ok));
    }
}
