//! Progress of a batch on standard error: a bar on a terminal, a plain line every few seconds
//! otherwise.
//!
//! # Conventions
//! Rates count the rows worked on (not the skipped ones) per wall-clock second.

use std::io::IsTerminal;
use std::time::{Duration, Instant};

use super::report::Status;

/// Seconds between plain progress lines when standard error is not a terminal.
const PLAIN_PROGRESS_INTERVAL: Duration = Duration::from_secs(5);

/// How progress is shown.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ProgressMode {
    /// A bar on a terminal, plain periodic lines otherwise.
    #[default]
    Auto,
    Bar,
    Plain,
    None,
}

impl std::str::FromStr for ProgressMode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "auto" => Ok(Self::Auto),
            "bar" => Ok(Self::Bar),
            "plain" => Ok(Self::Plain),
            "none" => Ok(Self::None),
            _ => Err(format!(
                "--progress {s:?}: expected auto, bar, plain or none"
            )),
        }
    }
}

/// Counts and display of progress.
pub(super) struct Progress {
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
    pub(super) fn new(total: usize, mode: ProgressMode) -> Self {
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

    pub(super) fn record(&mut self, status: Status) {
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

    pub(super) fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}
