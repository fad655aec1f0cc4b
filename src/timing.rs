//! Stage timings for benchmarks (`examples/bench_command.rs`): with the environment variable
//! [`ENV`] set to `1`, each stage of a command prints one machine-readable line on standard error,
//!
//! ```text
//! svm-insert-timing<TAB>STAGE<TAB>MILLISECONDS
//! ```
//!
//! and nothing otherwise (the check is made once per process). Not a user option: the lines are
//! for measuring, their stage names may change with the pipeline.
//!
//! # Conventions
//! Wall-clock milliseconds. `main-entry` is the one exception: the Unix time (ms) at which `main`
//! began, so that a parent process can subtract its own spawn time (the dynamic loading and
//! static initialisation before `main`). Stages run on other threads (the GPU start-up) overlap
//! the main thread's and are named so (`gpu-start`); `gpu-wait` is what the main thread waited
//! for them.

use std::sync::OnceLock;
use std::time::{Instant, SystemTime, UNIX_EPOCH};

/// The environment variable that turns the timing lines on (`1`).
pub const ENV: &str = "SVM_INSERT_TIMINGS";

/// The prefix of every timing line.
pub const PREFIX: &str = "svm-insert-timing";

/// Whether timing lines are printed (the environment is read once).
pub fn enabled() -> bool {
    static ON: OnceLock<bool> = OnceLock::new();
    *ON.get_or_init(|| std::env::var_os(ENV).is_some_and(|v| v == "1"))
}

thread_local! {
    /// Set while [`quietly`] runs on this thread.
    static QUIET: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Run `f` with this thread's timing lines off (work that is not the command's own stage, such
/// as the renderer's warm-up frame, which would otherwise print the same stage names).
pub fn quietly<T>(f: impl FnOnce() -> T) -> T {
    let before = QUIET.replace(true);
    let out = f();
    QUIET.set(before);
    out
}

/// Print one timing line (when [`enabled`] and not [`quietly`]).
pub fn record(stage: &str, ms: f64) {
    if enabled() && !QUIET.get() {
        eprintln!("{PREFIX}\t{stage}\t{ms:.3}");
    }
}

/// Run `f`, printing how long it took as `stage` (when [`enabled`]).
pub fn time<T>(stage: &str, f: impl FnOnce() -> T) -> T {
    if !enabled() {
        return f();
    }
    let t0 = Instant::now();
    let out = f();
    record(stage, t0.elapsed().as_secs_f64() * 1e3);
    out
}

/// Print `main-entry`, the Unix time in milliseconds now (call it first thing in `main`).
pub fn record_main_entry() {
    if enabled() {
        let now = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0.0, |d| d.as_secs_f64() * 1e3);
        record("main-entry", now);
    }
}

/// One parsed timing line: `(stage, milliseconds)`, or `None` for any other line.
pub fn parse_line(line: &str) -> Option<(&str, f64)> {
    let mut parts = line.strip_prefix(PREFIX)?.strip_prefix('\t')?.split('\t');
    let stage = parts.next()?;
    let ms = parts.next()?.trim().parse().ok()?;
    parts.next().is_none().then_some((stage, ms))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_round_trip() {
        let line = format!("{PREFIX}\tdecode\t{:.3}", 12.3456);
        assert_eq!(parse_line(&line), Some(("decode", 12.346)));
        assert_eq!(parse_line("warning: decode 12"), None);
        assert_eq!(parse_line(&format!("{PREFIX}\tdecode\tx")), None);
        assert_eq!(parse_line(&format!("{PREFIX}\tdecode\t1\t2")), None);
    }
}
