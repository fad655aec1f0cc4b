//! Test-only fault injection for the GPU layer, so the batch's handling of GPU failures can be
//! tested on any machine (a real device loss or out-of-memory cannot be provoked on demand).
//!
//! Set the environment variable [`FAULT_ENV`] (`SVM_INSERT_TEST_FAULT`) to one of:
//! * `no-adapter` — [`super::Renderer::new`] fails as if no GPU adapter existed;
//! * `device-lost-after=N` — the first N frames render, then the device is destroyed (wgpu then
//!   reports it lost, as after a driver reset) and every later frame fails;
//! * `oom-after=N` — the first N frames render, every later frame fails with an out-of-memory
//!   error (the device stays usable).
//!
//! Frames are the calls of [`super::Renderer::render`] that reach the GPU (with at least one
//! instance). Unset or empty: no fault. This is not a user option and is not in `--help`.

use super::RenderError;

/// The environment variable read by [`from_env`].
pub const FAULT_ENV: &str = "SVM_INSERT_TEST_FAULT";

/// An injected fault.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fault {
    NoAdapter,
    DeviceLostAfter(usize),
    OutOfMemoryAfter(usize),
}

/// The fault named by [`FAULT_ENV`], if any; a value that does not parse is an error (so a test
/// with a typo fails instead of silently testing nothing).
pub fn from_env() -> Result<Option<Fault>, RenderError> {
    match std::env::var(FAULT_ENV) {
        Ok(v) => parse(&v),
        Err(_) => Ok(None),
    }
}

/// Parses a [`FAULT_ENV`] value.
pub fn parse(value: &str) -> Result<Option<Fault>, RenderError> {
    let v = value.trim();
    let bad = || {
        RenderError::InvalidOption(format!(
            "{FAULT_ENV}={v:?}: expected no-adapter, device-lost-after=N or oom-after=N"
        ))
    };
    let count = |n: &str| n.parse::<usize>().map_err(|_| bad());
    if v.is_empty() {
        Ok(None)
    } else if v == "no-adapter" {
        Ok(Some(Fault::NoAdapter))
    } else if let Some(n) = v.strip_prefix("device-lost-after=") {
        Ok(Some(Fault::DeviceLostAfter(count(n)?)))
    } else if let Some(n) = v.strip_prefix("oom-after=") {
        Ok(Some(Fault::OutOfMemoryAfter(count(n)?)))
    } else {
        Err(bad())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_faults() {
        assert_eq!(parse("").unwrap(), None);
        assert_eq!(parse("no-adapter").unwrap(), Some(Fault::NoAdapter));
        assert_eq!(
            parse("device-lost-after=3").unwrap(),
            Some(Fault::DeviceLostAfter(3))
        );
        assert_eq!(
            parse(" oom-after=0 ").unwrap(),
            Some(Fault::OutOfMemoryAfter(0))
        );
        for bad in ["no_adapter", "device-lost-after=", "oom-after=-1", "lost"] {
            assert!(parse(bad).is_err(), "{bad}");
        }
    }
}
