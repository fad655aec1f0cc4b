//! The batch's scheduler: `jobs` CPU workers prepare and finish rows, this thread drives the one
//! GPU renderer through a bounded queue; workers prefer finishing rendered rows over starting new
//! ones, so memory stays bounded. A row that fails (or panics) is recorded and the batch goes on;
//! once the GPU device is lost, the rows not rendered fail with the reason.
//!
//! # Conventions
//! Slots index the rows still to do (`pending`); times are wall-clock milliseconds.

use std::collections::HashMap;
use std::panic::AssertUnwindSafe;
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{mpsc, Mutex};
use std::time::{Duration, Instant};

use super::manifest::Row;
use super::progress::Progress;
use super::report::{ReportLog, RowReport, Status, Timings, ROW_SCHEMA};
use super::resume::remove_stale_temps;
use super::settings::Settings;
use crate::app::insert::{Inserter, Prepared};
use crate::app::{Error, Result};
use crate::render::Frame;

/// Rows queued for the GPU per worker: enough to keep it busy while workers prepare.
const GPU_QUEUE_PER_WORKER: usize = 1;
/// How long an idle worker waits for a rendered row before looking again.
const FINISH_POLL: Duration = Duration::from_millis(20);
/// Nice value of the worker threads (0 is the default, 19 the lowest priority). The one GPU
/// renderer is the batch's critical path: every row waits in its queue, and with a software
/// driver (lavapipe) its work runs on the driver's threads (its queue thread and
/// `LP_NUM_THREADS` = cores rasteriser threads) on the same CPUs as the workers. At the same
/// priority the kernel shares the cores evenly, so the more workers are runnable the slower each
/// frame (measured: the median row's render 380 ms with `--jobs 1`, 454 ms with `--jobs 2`, and
/// `--jobs 2` slower overall); a lower priority lets the workers take only what the renderer
/// leaves. 10 gives a worker about a tenth of a core the renderer wants (the kernel's weights:
/// 110 against 1024 at 0), and all of it while the renderer waits.
const WORKER_NICE: i32 = 10;

/// A row of this shard and what to do with it.
pub(super) struct Task {
    pub row: Row,
    pub output: Option<PathBuf>,
    pub settings: Settings,
}

/// The report of a row before it runs (failed until it succeeds).
pub(super) fn row_report(task: &Task, shard: (usize, usize), total: usize) -> RowReport {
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
        warnings: Vec::new(),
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
    frame: Result<(Frame, f64)>,
    queue_ms: f64,
}

/// The error of a row left undone because the GPU failed for good (`why`).
pub(super) fn not_rendered(why: &str) -> String {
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
        let (args, options) = match task.settings.to_insert_options(&task.row.photo, output) {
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
                rep.warnings = done.warnings.clone();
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
    // Best effort: at the default priority the batch is only slower, never wrong.
    let _ = lower_this_thread(WORKER_NICE);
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

#[cfg(target_os = "linux")]
extern "C" {
    /// POSIX `setpriority(2)`; on Linux `PRIO_PROCESS` with a thread id sets that thread alone.
    fn setpriority(
        which: std::ffi::c_int,
        who: std::ffi::c_uint,
        prio: std::ffi::c_int,
    ) -> std::ffi::c_int;
    /// POSIX `getpriority(2)`: the nice value (glibc returns it as is, −1 also on errors).
    fn getpriority(which: std::ffi::c_int, who: std::ffi::c_uint) -> std::ffi::c_int;
    /// Linux `gettid(2)` (glibc ≥ 2.30): the calling thread's id.
    fn gettid() -> std::ffi::c_int;
}

/// `PRIO_PROCESS` of `<sys/resource.h>`.
#[cfg(target_os = "linux")]
const PRIO_PROCESS: std::ffi::c_int = 0;

/// Give the calling thread a nice value of at least `nice` (never a higher priority than it
/// had; threads it starts later inherit it). Whether its nice value is now at least `nice`; only
/// Linux has per-thread nice values (elsewhere nothing changes).
pub(super) fn lower_this_thread(nice: i32) -> bool {
    #[cfg(target_os = "linux")]
    {
        // SAFETY: both calls only read their integer arguments; `gettid` cannot fail and
        // `setpriority` on the caller's own id only changes its scheduling priority.
        unsafe {
            let tid = gettid() as std::ffi::c_uint;
            getpriority(PRIO_PROCESS, tid) >= nice || setpriority(PRIO_PROCESS, tid, nice) == 0
        }
    }
    #[cfg(not(target_os = "linux"))]
    {
        let _ = nice;
        false
    }
}

/// Run the rows of `pending` (indices into `tasks`) through the pipeline.
/// Returns the reports of `pending`, the progress, and why the GPU device was lost if it was.
pub(super) fn run_pipeline(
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
                Some(why) => Err(Error::Internal(why.clone())),
                None => {
                    let frame = std::panic::catch_unwind(AssertUnwindSafe(|| {
                        inserter.render(&job.prepared)
                    }))
                    .unwrap_or_else(|p| Err(Error::Internal(panic_text(p))));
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The nice value of the calling thread, from `/proc/thread-self/stat` (field 19).
    #[cfg(target_os = "linux")]
    fn own_nice() -> i32 {
        let stat = std::fs::read_to_string("/proc/thread-self/stat").unwrap();
        // The command name (field 2) is in parentheses and may hold spaces: count after it.
        let after = &stat[stat.rfind(')').unwrap() + 2..];
        after.split(' ').nth(16).unwrap().parse().unwrap()
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn workers_run_below_the_renderer_and_only_they_do() {
        let before = own_nice();
        let (set, nice, inherited) = std::thread::spawn(|| {
            let set = lower_this_thread(WORKER_NICE);
            let nice = own_nice();
            // Threads a worker starts (the look's row splits) inherit its priority.
            let inherited = std::thread::spawn(own_nice).join().unwrap();
            (set, nice, inherited)
        })
        .join()
        .unwrap();
        assert!(set);
        assert_eq!(nice, before.max(WORKER_NICE));
        assert_eq!(inherited, nice);
        // The calling thread (the one that drives the renderer) keeps its own.
        assert_eq!(own_nice(), before);
    }
}
