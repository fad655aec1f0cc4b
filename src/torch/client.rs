//! Loading the plugin on first use and calling it (`svm-insert`'s side of the ABI).

use std::ffi::c_void;
use std::path::PathBuf;
use std::sync::OnceLock;

use super::{
    from_reply, to_request, AbiFn, Buffer, CallFn, FreeFn, ProgressFn, TorchError, ABI_VERSION,
    PLUGIN_ENV, PLUGIN_NAME, STATUS_OK, STATUS_PANIC,
};

struct Plugin {
    call: CallFn,
    free: FreeFn,
    /// Kept loaded for the life of the process (the function pointers point into it).
    _lib: libloading::Library,
}

static PLUGIN: OnceLock<Result<Plugin, String>> = OnceLock::new();

/// Whether the plugin (and with it libtorch) has been loaded in this process.
pub fn is_loaded() -> bool {
    PLUGIN.get().is_some_and(|p| p.is_ok())
}

extern "C" {
    /// POSIX `_exit(2)`: ends the process without running `atexit` handlers.
    fn _exit(status: std::ffi::c_int) -> !;
}

/// Ends the process with `code`. When the plugin was loaded, without running the C++ static
/// destructors libtorch registered (~0.1 s of teardown at every exit, measured by
/// `examples/bench_command.rs`): call it only when every output is written (they are synced and
/// renamed by then, `crate::io`); standard output and error are flushed first.
pub fn exit(code: i32) -> ! {
    use std::io::Write;
    if !is_loaded() {
        std::process::exit(code);
    }
    let _ = std::io::stdout().flush();
    let _ = std::io::stderr().flush();
    // SAFETY: `_exit` only ends the process; nothing of this process is used after it.
    unsafe { _exit(code) }
}

/// Where the plugin may be, in order of preference (the newest present file wins: [`load`]).
fn candidates() -> Vec<PathBuf> {
    if let Some(p) = std::env::var_os(PLUGIN_ENV) {
        return vec![PathBuf::from(p)];
    }
    let file = libloading::library_filename(PLUGIN_NAME);
    let mut out = Vec::new();
    if let Some(dir) = std::env::current_exe()
        .ok()
        .and_then(|e| Some(e.parent()?.to_owned()))
    {
        out.push(dir.join(&file));
        out.push(dir.join("deps").join(&file));
        if let Some(up) = dir.parent() {
            out.push(up.join("deps").join(&file));
        }
    }
    out
}

/// The most recently modified of `paths` that is a file, the first of equally new ones. A development
/// tree holds the plugin both beside the binary (copied there when cargo builds the plugin package
/// itself) and in `deps/` (rebuilt with every build of this package), and the copy beside the
/// binary can be a stale one.
fn newest_present(paths: &[PathBuf]) -> Option<&PathBuf> {
    let modified = |p: &PathBuf| std::fs::metadata(p).and_then(|m| m.modified()).ok();
    paths
        .iter()
        .enumerate()
        .filter(|(_, p)| p.is_file())
        // max_by_key keeps the last of equal keys: the earlier index ranks higher
        .max_by_key(|(i, p)| (modified(p), std::cmp::Reverse(*i)))
        .map(|(_, p)| p)
}

fn load() -> Result<Plugin, String> {
    let paths = candidates();
    let Some(path) = newest_present(&paths) else {
        let list: Vec<String> = paths.iter().map(|p| p.display().to_string()).collect();
        return Err(format!("no plugin at {}", list.join(", ")));
    };
    // SAFETY: loading runs the plugin's (and libtorch's) initialisers; the plugin is this
    // crate's own build (`torch/`), whose ABI version is checked before anything else is called.
    let lib = unsafe { libloading::Library::new(path) }
        .map_err(|e| format!("{}: {e}", path.display()))?;
    // SAFETY: the symbols have the types of the ABI (`super`), checked by the version first.
    unsafe {
        let abi: libloading::Symbol<AbiFn> = lib
            .get(b"svm_torch_abi_version\0")
            .map_err(|e| format!("{}: {e}", path.display()))?;
        let version = abi();
        if version != ABI_VERSION {
            return Err(format!(
                "{}: ABI version {version}, this svm-insert needs {ABI_VERSION} (a stale build: run cargo build)",
                path.display()
            ));
        }
        let call: CallFn = *lib
            .get::<CallFn>(b"svm_torch_call\0")
            .map_err(|e| format!("{}: {e}", path.display()))?;
        let free: FreeFn = *lib
            .get::<FreeFn>(b"svm_torch_free\0")
            .map_err(|e| format!("{}: {e}", path.display()))?;
        Ok(Plugin {
            call,
            free,
            _lib: lib,
        })
    }
}

fn plugin() -> Result<&'static Plugin, TorchError> {
    PLUGIN
        .get_or_init(|| crate::timing::time("libtorch-load", load))
        .as_ref()
        .map_err(|e| TorchError::Unavailable(e.clone()))
}

extern "C" fn forward_progress(ctx: *mut c_void, line: *const u8, len: usize) {
    if ctx.is_null() || line.is_null() {
        return;
    }
    // SAFETY: `ctx` is the `&mut &mut dyn FnMut(&str)` that `call` passed, alive during the call;
    // `line` points at `len` bytes the plugin owns for the duration of this callback.
    let (f, bytes) = unsafe {
        (
            &mut *(ctx as *mut &mut dyn FnMut(&str)),
            std::slice::from_raw_parts(line, len),
        )
    };
    f(&String::from_utf8_lossy(bytes));
}

/// Run operation `op` with a JSON `request` (and an image's RGB8 `pixels`, or empty): the reply's
/// bytes. Loads the plugin (and libtorch) on first use.
pub fn call(
    op: &str,
    request: &[u8],
    pixels: &[u8],
    progress: Option<&mut dyn FnMut(&str)>,
) -> Result<Vec<u8>, TorchError> {
    let p = plugin()?;
    let mut out = Buffer::EMPTY;
    let mut progress = progress;
    let (cb, ctx): (Option<ProgressFn>, *mut c_void) = match progress.as_mut() {
        Some(f) => (
            Some(forward_progress),
            f as *mut &mut dyn FnMut(&str) as *mut c_void,
        ),
        None => (None, std::ptr::null_mut()),
    };
    // SAFETY: every pointer is valid for its length during the call; `out` is written by the
    // plugin and freed below by its own `svm_torch_free`.
    let status = unsafe {
        (p.call)(
            op.as_ptr(),
            op.len(),
            request.as_ptr(),
            request.len(),
            pixels.as_ptr(),
            pixels.len(),
            cb,
            ctx,
            &mut out,
        )
    };
    let bytes = if out.ptr.is_null() {
        Vec::new()
    } else {
        // SAFETY: the plugin filled `out` with a live buffer of `len` bytes.
        let v = unsafe { std::slice::from_raw_parts(out.ptr, out.len) }.to_vec();
        // SAFETY: `out` came from the plugin and is freed once, by it.
        unsafe { (p.free)(out) };
        v
    };
    match status {
        STATUS_OK => Ok(bytes),
        s => {
            let msg = String::from_utf8_lossy(&bytes).into_owned();
            Err(TorchError::Failed(if s == STATUS_PANIC {
                format!("libtorch plugin {op}: internal error: {msg}")
            } else {
                msg
            }))
        }
    }
}

/// [`call`] with a serialisable request and a JSON reply.
pub fn call_json<Req: serde::Serialize, Resp: serde::de::DeserializeOwned>(
    op: &str,
    request: &Req,
    pixels: &[u8],
    progress: Option<&mut dyn FnMut(&str)>,
) -> Result<Resp, TorchError> {
    let reply = call(op, &to_request(op, request)?, pixels, progress)?;
    from_reply(op, &reply)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::{Duration, SystemTime};

    #[test]
    fn the_newest_present_plugin_file_wins() {
        let dir = std::env::temp_dir().join(format!("svm-plugin-pick-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let [beside, deps, absent] = ["a.so", "b.so", "c.so"].map(|n| dir.join(n));
        let t0 = SystemTime::now() - Duration::from_secs(3600);
        for (p, age) in [(&beside, 60), (&deps, 0)] {
            let f = std::fs::File::create(p).unwrap();
            f.set_modified(t0 - Duration::from_secs(age)).unwrap();
        }
        let paths = vec![absent.clone(), beside.clone(), deps.clone()];
        assert_eq!(newest_present(&paths), Some(&deps));
        // equally new: the first in order
        std::fs::File::options()
            .write(true)
            .open(&beside)
            .unwrap()
            .set_modified(t0)
            .unwrap();
        assert_eq!(newest_present(&paths), Some(&beside));
        assert_eq!(newest_present(&[absent]), None);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
