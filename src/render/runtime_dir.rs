//! A private `XDG_RUNTIME_DIR` for the Vulkan stack, so that a headless run prints nothing of
//! its own on standard error.
//!
//! Opening a Vulkan instance on Linux loads Mesa's device-select layer, which asks the Wayland
//! compositor for the default GPU; `libwayland-client` prints `error: XDG_RUNTIME_DIR is invalid
//! or not set in the environment.` (twice: once per probe) when the variable is unset or not an
//! absolute path, as on servers, in containers and under `sudo`. With the variable pointing at an
//! empty directory, the probe finds no compositor socket and fails silently, and the layer falls
//! back to its ordinary device order: nothing changes but the noise.
//!
//! Why a directory and not a filter: the message is written by a C library straight to file
//! descriptor 2, so filtering it would mean redirecting the process's standard error through a
//! pipe (and losing ordering with our own lines); `NODEVICE_SELECT=1` would silence it too, but
//! would also change which GPU a multi-GPU machine picks. Why private (mode 0700, created for the
//! process, removed when the guard drops): the XDG base-directory specification requires the
//! runtime directory to be owned by the user with access for the user alone, and a shared path
//! in `/tmp` could be pre-created by someone else.
//!
//! # Conventions
//! Call [`ensure_runtime_dir`] from `main` before any thread starts (it sets an environment
//! variable) and keep the guard until the process ends. A usable `XDG_RUNTIME_DIR` (set, absolute,
//! an existing directory) is left alone.

use std::ffi::OsStr;
use std::path::{Path, PathBuf};

use thiserror::Error;

/// The environment variable the Wayland client library reads.
pub const RUNTIME_DIR_VAR: &str = "XDG_RUNTIME_DIR";

/// How many names (`svm-insert-runtime-PID-N`) are tried before giving up: a stale directory of a
/// killed process with the same id takes one; more than a few means something else is wrong.
const NAME_ATTEMPTS: u32 = 16;

/// Errors creating the private runtime directory.
#[derive(Debug, Error)]
pub enum RuntimeDirError {
    #[error("{}: cannot create a private runtime directory: {source}", path.display())]
    Create {
        path: PathBuf,
        source: std::io::Error,
    },
}

/// The private runtime directory; removed (with whatever the Vulkan stack left in it) on drop.
#[derive(Debug)]
pub struct PrivateRuntimeDir {
    path: PathBuf,
}

impl PrivateRuntimeDir {
    /// Where it is.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for PrivateRuntimeDir {
    fn drop(&mut self) {
        // Best effort: a leftover empty directory in the temp folder harms nobody.
        let _ = std::fs::remove_dir_all(&self.path);
    }
}

/// Whether a value of `XDG_RUNTIME_DIR` is usable: set, absolute, an existing directory.
pub fn runtime_dir_usable(value: Option<&OsStr>) -> bool {
    value.is_some_and(|v| {
        let p = Path::new(v);
        p.is_absolute() && p.is_dir()
    })
}

fn create_private(path: &Path) -> std::io::Result<()> {
    let mut b = std::fs::DirBuilder::new();
    #[cfg(unix)]
    {
        use std::os::unix::fs::DirBuilderExt;
        b.mode(0o700);
    }
    b.create(path)
}

/// Point `XDG_RUNTIME_DIR` at a new private directory when it is unset or unusable; `Ok(None)`
/// when it is usable already (or on platforms without Wayland). Sets an environment variable:
/// call before any thread starts.
pub fn ensure_runtime_dir() -> Result<Option<PrivateRuntimeDir>, RuntimeDirError> {
    if !cfg!(unix) || runtime_dir_usable(std::env::var_os(RUNTIME_DIR_VAR).as_deref()) {
        return Ok(None);
    }
    let base = std::env::temp_dir();
    let pid = std::process::id();
    let mut last = None;
    for n in 0..NAME_ATTEMPTS {
        let path = base.join(format!("svm-insert-runtime-{pid}-{n}"));
        match create_private(&path) {
            Ok(()) => {
                std::env::set_var(RUNTIME_DIR_VAR, &path);
                return Ok(Some(PrivateRuntimeDir { path }));
            }
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => last = Some((path, e)),
            Err(source) => return Err(RuntimeDirError::Create { path, source }),
        }
    }
    let (path, source) = last.unwrap_or_else(|| {
        (
            base,
            std::io::Error::other("no attempt was made to create it"),
        )
    });
    Err(RuntimeDirError::Create { path, source })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn usable_runtime_dirs() {
        assert!(!runtime_dir_usable(None));
        assert!(!runtime_dir_usable(Some(OsStr::new(""))));
        assert!(!runtime_dir_usable(Some(OsStr::new("relative/dir"))));
        assert!(!runtime_dir_usable(Some(OsStr::new(
            "/nonexistent/svm-insert/runtime"
        ))));
        let tmp = std::env::temp_dir();
        assert!(runtime_dir_usable(Some(tmp.as_os_str())));
    }

    #[cfg(unix)]
    #[test]
    fn the_private_directory_is_the_users_alone_and_removed_on_drop() {
        use std::os::unix::fs::PermissionsExt;
        let path =
            std::env::temp_dir().join(format!("svm-insert-runtime-test-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&path);
        create_private(&path).unwrap();
        let mode = std::fs::metadata(&path).unwrap().permissions().mode();
        assert_eq!(mode & 0o777, 0o700, "{mode:o}");
        drop(PrivateRuntimeDir { path: path.clone() });
        assert!(!path.exists());
    }
}
