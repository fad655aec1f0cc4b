//! `svm-insert batch`: many photos through one warm pipeline, resumable, shardable, with a report.
//!
//! The CPU stages (decode, estimate, place; composite, encode, write) run on `--jobs` worker
//! threads; one thread drives the single GPU renderer ([`crate::insert::Inserter`]), fed through a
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
pub mod settings;

use std::collections::HashMap;
use std::io::IsTerminal;
use std::panic::AssertUnwindSafe;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{mpsc, Mutex};
use std::time::{Duration, Instant};

use clap::Args;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::cli::CliError;
use crate::insert::{Inserter, Prepared};
use crate::io;
use crate::render::Frame;
use manifest::Row;
use settings::{Settings, SharedOptions};

/// Schema tag of a report line.
pub const ROW_SCHEMA: &str = "svm-insert/batch-row@1";
/// Seconds between plain progress lines when standard error is not a terminal.
const PLAIN_PROGRESS_INTERVAL: Duration = Duration::from_secs(5);
/// Rows queued for the GPU per worker: enough to keep it busy while workers prepare.
const GPU_QUEUE_PER_WORKER: usize = 1;
/// How long an idle worker waits for a rendered row before looking again.
const FINISH_POLL: Duration = Duration::from_millis(20);
/// PNG files end with the IEND chunk: length 0, type `IEND`, CRC `AE 42 60 82` (PNG spec §11.2.5).
const PNG_TRAILER: [u8; 8] = [0x49, 0x45, 0x4E, 0x44, 0xAE, 0x42, 0x60, 0x82];
/// JPEG files end with the EOI marker `FF D9` (ITU T.81 §B.2.1).
const JPEG_TRAILER: [u8; 2] = [0xFF, 0xD9];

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
}

impl From<BatchError> for CliError {
    fn from(e: BatchError) -> Self {
        CliError::Input(e.to_string())
    }
}

/// Output image format of a batch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum OutputFormat {
    #[default]
    Png,
    Jpg,
}

/// How progress is shown.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum ProgressMode {
    /// A bar on a terminal, plain periodic lines otherwise.
    #[default]
    Auto,
    Bar,
    Plain,
    None,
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
    #[arg(long, value_enum, default_value_t = OutputFormat::Png)]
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
    #[arg(long, value_enum, default_value_t = ProgressMode::Auto)]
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

/// Parse `I/N`.
pub fn parse_shard(s: &str) -> Result<(usize, usize), BatchError> {
    let bad = || BatchError::Shard(s.to_owned());
    let (i, n) = s.split_once('/').ok_or_else(bad)?;
    let i: usize = i.trim().parse().map_err(|_| bad())?;
    let n: usize = n.trim().parse().map_err(|_| bad())?;
    if n == 0 || i >= n {
        return Err(bad());
    }
    Ok((i, n))
}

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
}

/// Whether `path` holds a complete image: a readable header and the format's end marker.
pub fn output_is_complete(path: &Path) -> bool {
    use std::io::{Read, Seek, SeekFrom};
    let Ok(reader) = image::ImageReader::open(path).and_then(|r| r.with_guessed_format()) else {
        return false;
    };
    let format = reader.format();
    if reader.into_dimensions().is_err() {
        return false;
    }
    let Ok(mut f) = std::fs::File::open(path) else {
        return false;
    };
    let mut tail = [0u8; 8];
    if f.seek(SeekFrom::End(-8)).is_err() || f.read_exact(&mut tail).is_err() {
        return false;
    }
    match format {
        Some(image::ImageFormat::Png) => tail == PNG_TRAILER,
        Some(image::ImageFormat::Jpeg) => tail[6..] == JPEG_TRAILER,
        _ => false,
    }
}

/// Remove leftovers of interrupted atomic writes of `output` (`.NAME.tmp-PID`).
fn remove_stale_temps(output: &Path) {
    let dir = match output.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_owned(),
        _ => PathBuf::from("."),
    };
    let Some(name) = output.file_name().map(|n| n.to_string_lossy().into_owned()) else {
        return;
    };
    let prefix = format!(".{name}.tmp-");
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return;
    };
    for e in entries.flatten() {
        if e.file_name().to_string_lossy().starts_with(&prefix) {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

/// A row of this shard and what to do with it.
struct Task {
    row: Row,
    output: Option<PathBuf>,
    settings: Settings,
}

fn default_name(photo: &Path, format: OutputFormat) -> PathBuf {
    let stem = photo
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "photo".into());
    let ext = match format {
        OutputFormat::Png => "png",
        OutputFormat::Jpg => "jpg",
    };
    PathBuf::from(format!("{stem}.svm.{ext}"))
}

fn row_report(task: &Task, shard: (usize, usize), total: usize) -> RowReport {
    RowReport {
        schema: ROW_SCHEMA.into(),
        row: task.row.index,
        id: task.row.id.clone(),
        source: task.row.source.clone(),
        photo: task.row.photo.display().to_string(),
        output: task.output.as_ref().map(|p| p.display().to_string()),
        status: Status::Failed,
        error: None,
        shard: [shard.0, shard.1],
        rows_total: total,
        settings: task.settings.to_text(),
        timings_ms: Timings::default(),
        placed: None,
        camera: None,
    }
}

/// Counts and display of progress.
struct Progress {
    total: usize,
    done: usize,
    failed: usize,
    skipped: usize,
    start: Instant,
    last_line: Instant,
    bar: Option<indicatif::ProgressBar>,
    plain: bool,
}

impl Progress {
    fn new(total: usize, mode: ProgressMode) -> Self {
        let tty = std::io::stderr().is_terminal();
        let bar = match mode {
            ProgressMode::Bar => true,
            ProgressMode::Auto => tty,
            _ => false,
        };
        let plain = matches!(mode, ProgressMode::Plain) || (mode == ProgressMode::Auto && !tty);
        let bar = bar.then(|| {
            let b = indicatif::ProgressBar::new(total as u64);
            if let Ok(style) = indicatif::ProgressStyle::with_template(
                "{bar:30} {pos}/{len} rows  {per_sec}  ETA {eta}  {msg}",
            ) {
                b.set_style(style);
            }
            b
        });
        let now = Instant::now();
        Self {
            total,
            done: 0,
            failed: 0,
            skipped: 0,
            start: now,
            last_line: now,
            bar,
            plain,
        }
    }

    fn line(&self) -> String {
        let secs = self.start.elapsed().as_secs_f64();
        let worked = self.done - self.skipped;
        let rate = if secs > 0.0 {
            worked as f64 / secs
        } else {
            0.0
        };
        let left = self.total - self.done;
        let eta = if rate > 0.0 {
            format!("{:.0} s", left as f64 / rate)
        } else {
            "?".into()
        };
        format!(
            "batch: {}/{} rows ({} failed, {} skipped), {:.2} images/s, ETA {eta}",
            self.done, self.total, self.failed, self.skipped, rate
        )
    }

    fn record(&mut self, status: Status) {
        self.done += 1;
        match status {
            Status::Failed => self.failed += 1,
            Status::Skipped => self.skipped += 1,
            Status::Ok => {}
        }
        if let Some(b) = &self.bar {
            b.set_position(self.done as u64);
            b.set_message(format!("{} failed, {} skipped", self.failed, self.skipped));
        }
        if self.plain && self.last_line.elapsed() >= PLAIN_PROGRESS_INTERVAL {
            self.last_line = Instant::now();
            eprintln!("{}", self.line());
        }
    }

    fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}

/// A prepared row on its way to the GPU, and back.
struct GpuJob {
    slot: usize,
    prepared: Prepared,
    t_queued: Instant,
}

struct FinishJob {
    slot: usize,
    prepared: Prepared,
    frame: Result<(Frame, f64), CliError>,
    queue_ms: f64,
}

/// The error of a row left undone because the GPU failed for good (`why`).
fn not_rendered(why: &str) -> String {
    format!("not rendered: {why}; rerun the batch to resume")
}

fn panic_text(p: Box<dyn std::any::Any + Send>) -> String {
    let msg = p
        .downcast_ref::<&str>()
        .map(|s| (*s).to_owned())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into());
    format!("internal error (panic): {msg}")
}

/// The report file while the batch runs: each finished row is appended as one line and flushed,
/// so a batch that is killed leaves a valid report of the rows finished so far. At the end the
/// file is replaced (atomically) by the complete report, sorted by row.
struct ReportLog {
    path: PathBuf,
    file: Mutex<Option<std::fs::File>>,
    /// Whether a failed append was reported on standard error already.
    warned: std::sync::atomic::AtomicBool,
}

impl ReportLog {
    /// Starts the report at `path` (emptying what a previous run left there).
    fn create(path: &Path) -> Result<Self, CliError> {
        let file = std::fs::File::create(path).map_err(|e| {
            CliError::Internal(format!("{}: cannot write the report: {e}", path.display()))
        })?;
        Ok(Self {
            path: path.to_owned(),
            file: Mutex::new(Some(file)),
            warned: std::sync::atomic::AtomicBool::new(false),
        })
    }

    /// Appends one row (one `write` of the whole line) and flushes it to the file.
    fn append(&self, report: &RowReport) {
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

/// State shared by the workers.
struct Shared<'a> {
    tasks: &'a [Task],
    pending: &'a [usize],
    reports: Mutex<Vec<RowReport>>,
    progress: Mutex<Progress>,
    starts: Mutex<HashMap<usize, Instant>>,
    inserter: &'a Inserter,
    log: &'a ReportLog,
    /// Set when the GPU device is lost: the error given to every row not rendered yet.
    gpu_down: Mutex<Option<String>>,
}

impl Shared<'_> {
    /// The error for rows that cannot be rendered because the device is lost, if it is.
    fn gpu_down(&self) -> Option<String> {
        self.gpu_down.lock().ok().and_then(|g| g.clone())
    }

    fn complete(&self, slot: usize, f: impl FnOnce(&mut RowReport)) {
        let t0 = self.starts.lock().ok().and_then(|m| m.get(&slot).copied());
        let status = match self.reports.lock() {
            Ok(mut r) => {
                let rep = &mut r[slot];
                f(rep);
                if let Some(t0) = t0 {
                    rep.timings_ms.total = t0.elapsed().as_secs_f64() * 1e3;
                }
                self.log.append(rep);
                rep.status
            }
            Err(_) => Status::Failed,
        };
        if let Ok(mut p) = self.progress.lock() {
            p.record(status);
        }
    }

    fn fail(&self, slot: usize, why: String) {
        self.complete(slot, |r| {
            r.status = Status::Failed;
            r.error = Some(why);
        });
    }

    fn prepare(&self, slot: usize) -> Option<Prepared> {
        let task = &self.tasks[self.pending[slot]];
        if let Ok(mut s) = self.starts.lock() {
            s.insert(slot, Instant::now());
        }
        let Some(output) = &task.output else {
            self.fail(slot, "no output path".into());
            return None;
        };
        let (args, options) = match task.settings.to_insert_args(&task.row.photo, output) {
            Ok(x) => x,
            Err(e) => {
                self.fail(slot, format!("{}: {e}", task.row.source));
                return None;
            }
        };
        if let Some(dir) = output.parent() {
            if let Err(e) = std::fs::create_dir_all(dir) {
                self.fail(
                    slot,
                    format!("{}: cannot create the folder: {e}", dir.display()),
                );
                return None;
            }
        }
        remove_stale_temps(output);
        let r =
            std::panic::catch_unwind(AssertUnwindSafe(|| self.inserter.prepare(&args, options)));
        match r {
            Ok(Ok(p)) => Some(p),
            Ok(Err(e)) => {
                self.fail(slot, e.to_string());
                None
            }
            Err(p) => {
                self.fail(slot, panic_text(p));
                None
            }
        }
    }

    fn finish(&self, job: FinishJob) {
        let FinishJob {
            slot,
            prepared,
            frame,
            queue_ms,
        } = job;
        let (frame, render_ms) = match frame {
            Ok(x) => x,
            Err(e) => {
                self.fail(slot, e.to_string());
                return;
            }
        };
        let r = std::panic::catch_unwind(AssertUnwindSafe(|| {
            self.inserter.finish(prepared, &frame, render_ms)
        }));
        match r {
            Ok(Ok(done)) => self.complete(slot, |rep| {
                rep.status = Status::Ok;
                rep.placed = Some(done.placed);
                rep.camera = serde_json::to_value(&done.camera.camera).ok();
                rep.timings_ms = Timings {
                    estimate: done.estimate_ms,
                    prepare: done.prepare_ms,
                    queue: queue_ms,
                    render: done.render_ms,
                    finish: done.finish_ms,
                    total: 0.0,
                };
            }),
            Ok(Err(e)) => self.fail(slot, e.to_string()),
            Err(p) => self.fail(slot, panic_text(p)),
        }
    }
}

fn worker(
    shared: &Shared<'_>,
    next: &AtomicUsize,
    gpu_tx: mpsc::SyncSender<GpuJob>,
    fin_rx: &Mutex<mpsc::Receiver<FinishJob>>,
) {
    let mut gpu_tx = Some(gpu_tx);
    loop {
        // Finish rendered rows first: they hold the most memory.
        let item = {
            let Ok(rx) = fin_rx.lock() else { return };
            if gpu_tx.is_some() {
                rx.try_recv().ok()
            } else {
                // Wait briefly, then let go of the lock: another worker may still hold a sender
                // to the GPU thread and need the lock to drop it.
                match rx.recv_timeout(FINISH_POLL) {
                    Ok(x) => Some(x),
                    Err(mpsc::RecvTimeoutError::Timeout) => None,
                    Err(mpsc::RecvTimeoutError::Disconnected) => return,
                }
            }
        };
        if let Some(job) = item {
            shared.finish(job);
            continue;
        }
        let Some(tx) = &gpu_tx else { continue };
        let slot = next.fetch_add(1, Ordering::SeqCst);
        if slot >= shared.pending.len() {
            gpu_tx = None;
            continue;
        }
        if let Some(why) = shared.gpu_down() {
            shared.fail(slot, not_rendered(&why));
            continue;
        }
        if let Some(prepared) = shared.prepare(slot) {
            let job = GpuJob {
                slot,
                prepared,
                t_queued: Instant::now(),
            };
            if tx.send(job).is_err() {
                shared.fail(slot, "internal error: the GPU thread stopped".into());
            }
        }
    }
}

/// Run the rows of `pending` (indices into `tasks`) through the pipeline.
/// Returns the reports of `pending`, the progress, and why the GPU device was lost if it was.
fn run_pipeline(
    inserter: &Inserter,
    tasks: &[Task],
    pending: &[usize],
    reports: Vec<RowReport>,
    progress: Progress,
    jobs: usize,
    log: &ReportLog,
) -> (Vec<RowReport>, Progress, Option<String>) {
    let shared = Shared {
        tasks,
        pending,
        reports: Mutex::new(reports),
        progress: Mutex::new(progress),
        starts: Mutex::new(HashMap::new()),
        inserter,
        log,
        gpu_down: Mutex::new(None),
    };
    let next = AtomicUsize::new(0);
    let (gpu_tx, gpu_rx) = mpsc::sync_channel::<GpuJob>(jobs * GPU_QUEUE_PER_WORKER);
    let (fin_tx, fin_rx) = mpsc::channel::<FinishJob>();
    let fin_rx = Mutex::new(fin_rx);
    std::thread::scope(|s| {
        for _ in 0..jobs {
            let tx = gpu_tx.clone();
            let (shared, next, fin_rx) = (&shared, &next, &fin_rx);
            s.spawn(move || worker(shared, next, tx, fin_rx));
        }
        drop(gpu_tx);
        // This thread drives the GPU.
        let mut lost: Option<String> = None;
        for job in gpu_rx {
            let queue_ms = job.t_queued.elapsed().as_secs_f64() * 1e3;
            let frame = match &lost {
                // Rows queued after the loss are not tried on the dead device.
                Some(why) => Err(CliError::Internal(why.clone())),
                None => {
                    let frame = std::panic::catch_unwind(AssertUnwindSafe(|| {
                        inserter.render(&job.prepared)
                    }))
                    .unwrap_or_else(|p| Err(CliError::Internal(panic_text(p))));
                    if frame.is_err() {
                        if let Some(why) = inserter.device_lost() {
                            let row = tasks[pending[job.slot]].row.index;
                            let why = format!("the GPU device was lost at row {row} ({why})");
                            if let Ok(mut g) = shared.gpu_down.lock() {
                                *g = Some(why.clone());
                            }
                            lost = Some(not_rendered(&why));
                        }
                    }
                    frame
                }
            };
            let fin = FinishJob {
                slot: job.slot,
                prepared: job.prepared,
                frame,
                queue_ms,
            };
            if let Err(mpsc::SendError(fin)) = fin_tx.send(fin) {
                shared.fail(fin.slot, "internal error: no worker left".into());
            }
        }
        drop(fin_tx);
    });
    let lost = shared.gpu_down();
    let reports = shared.reports.into_inner().unwrap_or_default();
    let progress = match shared.progress.into_inner() {
        Ok(p) => p,
        Err(e) => e.into_inner(),
    };
    (reports, progress, lost)
}

fn write_report(path: &Path, reports: &[RowReport]) -> Result<(), CliError> {
    let mut text = String::new();
    for r in reports {
        let line = serde_json::to_string(r)
            .map_err(|e| CliError::Internal(format!("cannot write the report: {e}")))?;
        text.push_str(&line);
        text.push('\n');
    }
    io::write_atomic(path, text.as_bytes())?;
    Ok(())
}

/// Run `svm-insert batch`.
pub fn run(args: &BatchArgs) -> Result<(), CliError> {
    let t0 = Instant::now();
    let shard = match &args.shard {
        Some(s) => parse_shard(s)?,
        None => (0, 1),
    };
    let jobs = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    if jobs == 0 {
        return Err(CliError::Input("--jobs must be at least 1".into()));
    }
    let base = args
        .shared
        .settings()
        .map_err(|e| CliError::Input(format!("batch options: {e}")))?;
    // Check the shared options once, up front (a row can still override them, and may be the
    // one to name the prop).
    let mut probe = base.clone();
    if probe.get("prop").is_none() {
        probe
            .set("prop", "prop.glb")
            .map_err(|e| CliError::Internal(e.to_string()))?;
    }
    probe
        .to_insert_args(Path::new("photo.jpg"), Path::new("out.png"))
        .map_err(|e| CliError::Input(format!("batch options: {e}")))?;
    let rows = manifest::read_inputs(&args.inputs).map_err(BatchError::from)?;
    let total = rows.len();
    std::fs::create_dir_all(&args.out).map_err(|e| {
        CliError::Input(format!(
            "{}: cannot create the output folder: {e}",
            args.out.display()
        ))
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
    let mut skipped = Vec::new();
    for row in rows {
        let output = args.out.join(
            row.output
                .clone()
                .unwrap_or_else(|| default_name(&row.photo, args.format)),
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
            skipped.push(tasks.len());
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

    let ok = all.iter().filter(|r| r.status == Status::Ok).count();
    let failed: Vec<&RowReport> = all.iter().filter(|r| r.status == Status::Failed).collect();
    let secs = t0.elapsed().as_secs_f64();
    for r in failed.iter().take(10) {
        eprintln!(
            "failed: row {} ({}): {}",
            r.row,
            r.source,
            r.error.as_deref().unwrap_or("?")
        );
    }
    eprintln!(
        "batch: {} rows{}: {ok} done, {} skipped, {} failed in {secs:.1} s ({:.2} images/s, {jobs} jobs, {adapter}); report {}",
        all.len(),
        if shard.1 > 1 {
            format!(" (shard {}/{} of {total})", shard.0, shard.1)
        } else {
            String::new()
        },
        skipped.len(),
        failed.len(),
        if secs > 0.0 { ok as f64 / secs } else { 0.0 },
        report_path.display()
    );
    if let Some(why) = gpu_failure {
        Err(CliError::Internal(format!(
            "{why}; {ok} rows done, {} skipped, {} failed or not rendered; finished outputs \
             are kept: rerun the same command to resume (see {})",
            skipped.len(),
            failed.len(),
            report_path.display()
        )))
    } else if failed.is_empty() {
        Ok(())
    } else {
        Err(CliError::Input(format!(
            "{} of {} rows failed (see {})",
            failed.len(),
            all.len(),
            report_path.display()
        )))
    }
}

/// Read a report file.
pub fn read_report(path: &Path) -> Result<Vec<RowReport>, CliError> {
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

/// Run `svm-insert merge-reports`.
pub fn run_merge(args: &MergeReportsArgs) -> Result<(), CliError> {
    let mut all = Vec::new();
    for p in &args.reports {
        all.extend(read_report(p)?);
    }
    let (rows, missing) = merge_reports(all);
    write_report(&args.output, &rows)?;
    let count = |s: Status| rows.iter().filter(|r| r.status == s).count();
    let failed = count(Status::Failed);
    eprintln!(
        "merged {} reports: {} rows: {} done, {} skipped, {failed} failed, {missing} missing; wrote {}",
        args.reports.len(),
        rows.len(),
        count(Status::Ok),
        count(Status::Skipped),
        args.output.display()
    );
    if failed > 0 || missing > 0 {
        return Err(CliError::Input(format!(
            "{failed} rows failed and {missing} are missing from the reports"
        )));
    }
    Ok(())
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

    #[test]
    fn completeness_check() {
        let dir = std::env::temp_dir().join(format!("svm-batch-complete-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let img = image::RgbImage::from_pixel(16, 8, image::Rgb([10, 200, 30]));
        for ext in ["png", "jpg"] {
            let p = dir.join(format!("a.{ext}"));
            img.save(&p).unwrap();
            assert!(output_is_complete(&p), "{ext}");
            let bytes = std::fs::read(&p).unwrap();
            std::fs::write(&p, &bytes[..bytes.len() - 3]).unwrap();
            assert!(!output_is_complete(&p), "truncated {ext}");
        }
        assert!(!output_is_complete(&dir.join("missing.png")));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
