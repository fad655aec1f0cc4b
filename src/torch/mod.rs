//! The libtorch plugin's C ABI, and (in `svm-insert`) its loader.
//!
//! Linking `tch` into a program makes the dynamic loader load and statically initialise libtorch
//! (~0.15 s, and ~0.08 s more at exit) before `main`, whether or not a model ever runs. So
//! `svm-insert` does not link it: the libtorch halves of the library's sources (the TorchScript
//! detectors in `detect/`, the learned cascade in `estimate/learned/`) are compiled only under
//! `cfg(svm_torch)`, by the plugin crate `torch/` (a cdylib that compiles these same sources, with
//! its own rpath to libtorch), and the library calls them through [`call`], which loads the
//! plugin with `libloading` on first use: `--version`, `--objects … --method map` and every other
//! command without a model never load libtorch.
//!
//! # The ABI
//! One entry point, `svm_torch_call(op, request, pixels, progress, ctx, out) -> status`: `op` names
//! the operation (`detect.new`, `detect.detect`, `scalenet.predict`, …; the table is
//! `torch/src/lib.rs`), `request` is its JSON, `pixels` an optional RGB8 buffer (the image of a
//! detection, its size in the JSON), `progress` an optional callback for log lines. Status 0:
//! `out` holds the JSON reply; otherwise `out` holds the one-line error message (status 2: the
//! operation panicked, caught at the boundary). `out` is freed by `svm_torch_free`.
//! `svm_torch_abi_version()` must equal [`ABI_VERSION`]. Models loaded by the plugin live there,
//! named by integer handles in the replies.
//!
//! # Where the plugin is found
//! [`PLUGIN_ENV`] if set; else `libsvm_insert_torch.so` beside the executable, in its `deps/`
//! folder (the binaries of `target/PROFILE/`), or in `../deps/` (examples); test binaries live in
//! `deps/` themselves. Cargo builds it there with the package (it is a dependency of it). Where
//! several of these exist, the most recently modified one is loaded: cargo refreshes the copy in
//! `deps/` with every build of the package but the one beside the binary only when it builds the
//! plugin package itself (`cargo build` in the workspace, not `cargo build --bins`), so that copy
//! can be stale.
//!
//! # Conventions
//! Operations are synchronous; handles are process-wide and thread-safe on the plugin's side.
//! This module and `torch/src/lib.rs` hold the crate's only `unsafe` code (the FFI calls).

use std::ffi::c_void;

use thiserror::Error;

/// Version of the ABI below; the plugin must report the same.
pub const ABI_VERSION: u32 = 1;

/// Environment variable naming the plugin file explicitly (tests, unusual installs).
pub const PLUGIN_ENV: &str = "SVM_INSERT_TORCH_PLUGIN";

/// The plugin's base name (`libsvm_insert_torch.so` on Linux).
pub const PLUGIN_NAME: &str = "svm_insert_torch";

/// How to get libtorch (the messages of a missing plugin or libtorch).
pub const HOW_TO_INSTALL: &str =
    "svm-insert needs libtorch 2.13.0 for its models: run ./tools/setup.sh, or \
     `export LIBTORCH=\"$(tools/install-libtorch.sh | tail -n1)\"`, and rebuild with cargo build \
     (which builds the plugin; tools/README.md)";

/// OpenMP's wait policy variable, read by libtorch's OpenMP runtime (libgomp) when it loads.
pub const OPENMP_WAIT_POLICY_VAR: &str = "OMP_WAIT_POLICY";

/// Makes libtorch's OpenMP threads sleep between parallel regions instead of spinning, unless the
/// user chose a policy ([`OPENMP_WAIT_POLICY_VAR`] set): with `--threads 2` on a machine whose cores
/// are busy with other work, spinning threads took 6–8 s for a 1080p detection that passive ones
/// finish in 1.7–2.7 s (examples/bench_command.rs, `--extra --threads --extra 2`; docs/speed.md). Sets an
/// environment variable: call before any thread starts (and before the plugin loads).
pub fn prefer_passive_openmp() {
    if std::env::var_os(OPENMP_WAIT_POLICY_VAR).is_none() {
        std::env::set_var(OPENMP_WAIT_POLICY_VAR, "PASSIVE");
    }
}

/// An owned byte buffer crossing the ABI (a `Vec<u8>`'s parts, freed by its owner's allocator).
#[repr(C)]
pub struct Buffer {
    pub ptr: *mut u8,
    pub len: usize,
    pub cap: usize,
}

impl Buffer {
    /// An empty buffer.
    pub const EMPTY: Buffer = Buffer {
        ptr: std::ptr::null_mut(),
        len: 0,
        cap: 0,
    };

    /// Hands a vector over (the receiver frees it with `svm_torch_free`).
    pub fn from_vec(v: Vec<u8>) -> Buffer {
        let mut v = std::mem::ManuallyDrop::new(v);
        Buffer {
            ptr: v.as_mut_ptr(),
            len: v.len(),
            cap: v.capacity(),
        }
    }
}

/// Progress callback: `(ctx, line, len)`, a UTF-8 line.
pub type ProgressFn = extern "C" fn(ctx: *mut c_void, line: *const u8, len: usize);

/// `svm_torch_call`.
pub type CallFn = unsafe extern "C" fn(
    op: *const u8,
    op_len: usize,
    request: *const u8,
    request_len: usize,
    pixels: *const u8,
    pixels_len: usize,
    progress: Option<ProgressFn>,
    ctx: *mut c_void,
    out: *mut Buffer,
) -> i32;

/// `svm_torch_free`.
pub type FreeFn = unsafe extern "C" fn(buffer: Buffer);

/// `svm_torch_abi_version`.
pub type AbiFn = extern "C" fn() -> u32;

/// Status of a call: success.
pub const STATUS_OK: i32 = 0;
/// Status of a call: the operation failed (`out` holds the message).
pub const STATUS_ERROR: i32 = 1;
/// Status of a call: the operation panicked (`out` holds the message).
pub const STATUS_PANIC: i32 = 2;

/// Errors of the plugin's use.
#[derive(Debug, Error)]
pub enum TorchError {
    /// The plugin (or the libtorch it links) could not be loaded.
    #[error("could not load the libtorch plugin: {0}. {HOW_TO_INSTALL}")]
    Unavailable(String),
    /// An operation failed in the plugin (its one-line message).
    #[error("{0}")]
    Failed(String),
    /// A request or reply could not be (de)serialised.
    #[error("libtorch plugin {op}: bad {what}: {why}")]
    Wire {
        op: String,
        what: &'static str,
        why: String,
    },
}

#[cfg(not(svm_torch))]
mod client;
#[cfg(not(svm_torch))]
pub use client::{call, call_json, exit, is_loaded};

/// Decode a JSON reply.
pub fn from_reply<T: serde::de::DeserializeOwned>(op: &str, reply: &[u8]) -> Result<T, TorchError> {
    serde_json::from_slice(reply).map_err(|e| TorchError::Wire {
        op: op.to_owned(),
        what: "reply",
        why: e.to_string(),
    })
}

/// Encode a JSON request.
pub fn to_request<T: serde::Serialize>(op: &str, request: &T) -> Result<Vec<u8>, TorchError> {
    serde_json::to_vec(request).map_err(|e| TorchError::Wire {
        op: op.to_owned(),
        what: "request",
        why: e.to_string(),
    })
}
