//! svm-insert's libtorch plugin: the library's own sources (`../src`, every top-level module,
//! listed below and checked by `build.rs`) compiled with `cfg(svm_torch)`, which turns on their libtorch halves (the
//! TorchScript detectors, the learned cascade), behind the small C ABI that `svm-insert` loads on
//! the first use of a model (`src/torch/mod.rs` describes the ABI and where the plugin is found).
//!
//! The operations: `detect.*` ([`detect::remote::serve`]), `segment.*`
//! ([`detect::segment::serve`]) and `scalenet.*` ([`estimate::learned::remote::serve`]). A new model follows the same path: its tch code under
//! `#[cfg(svm_torch)]` in its module, a handle type on the other side, and its operations in a
//! `serve` function listed in [`svm_torch_call`] (ARCHITECTURE.md, "Where to add").
//!
//! Also an rlib: tests and examples that drive libtorch directly use the modules from here.

#![allow(clippy::missing_safety_doc)]

// The library's top-level modules, by paths relative to this file
// (so each checkout compiles its own sources, and cargo's own dependency tracking sees them);
// `build.rs` fails the build when this list and `../src/lib.rs`'s `pub mod` lines differ.
#[path = "../../src/app/mod.rs"]
pub mod app;
#[path = "../../src/calibrate/mod.rs"]
pub mod calibrate;
#[path = "../../src/camera.rs"]
pub mod camera;
#[path = "../../src/cli/mod.rs"]
pub mod cli;
#[path = "../../src/color.rs"]
pub mod color;
#[path = "../../src/composite/mod.rs"]
pub mod composite;
#[path = "../../src/detect/mod.rs"]
pub mod detect;
#[path = "../../src/estimate/mod.rs"]
pub mod estimate;
#[path = "../../src/io/mod.rs"]
pub mod io;
#[path = "../../src/lighting/mod.rs"]
pub mod lighting;
#[path = "../../src/objects.rs"]
pub mod objects;
#[path = "../../src/overlay.rs"]
pub mod overlay;
#[path = "../../src/prop/mod.rs"]
pub mod prop;
#[path = "../../src/render/mod.rs"]
pub mod render;
#[path = "../../src/report.rs"]
pub mod report;
#[path = "../../src/scene.rs"]
pub mod scene;
#[path = "../../src/scene_export.rs"]
pub mod scene_export;
#[path = "../../src/study/mod.rs"]
pub mod study;
#[path = "../../src/timing.rs"]
pub mod timing;
#[path = "../../src/torch/mod.rs"]
pub mod torch;
#[path = "../../src/verticals.rs"]
pub mod verticals;

use std::ffi::c_void;

use crate::torch::{
    AbiFn, Buffer, CallFn, FreeFn, ProgressFn, ABI_VERSION, STATUS_ERROR, STATUS_OK, STATUS_PANIC,
};

// The exported functions have the ABI's types (what svm-insert's loader casts the symbols to).
const _: AbiFn = svm_torch_abi_version;
const _: CallFn = svm_torch_call;
const _: FreeFn = svm_torch_free;

/// The ABI version (`svm-insert` refuses a plugin of another).
#[no_mangle]
pub extern "C" fn svm_torch_abi_version() -> u32 {
    ABI_VERSION
}

/// Frees a buffer this plugin returned.
///
/// # Safety
/// `buffer` must come from [`svm_torch_call`] and be freed once.
#[no_mangle]
pub unsafe extern "C" fn svm_torch_free(buffer: Buffer) {
    if !buffer.ptr.is_null() {
        // SAFETY: the parts of a Vec<u8> this plugin leaked in `Buffer::from_vec`.
        drop(unsafe { Vec::from_raw_parts(buffer.ptr, buffer.len, buffer.cap) });
    }
}

fn dispatch(
    op: &str,
    request: &[u8],
    pixels: &[u8],
    log: &mut dyn FnMut(&str),
) -> Result<Vec<u8>, String> {
    detect::remote::serve(op, request, pixels)
        .or_else(|| detect::segment::serve(op, request, pixels))
        .or_else(|| estimate::learned::remote::serve(op, request, log))
        .unwrap_or_else(|| Err(format!("unknown operation {op}")))
}

/// Runs operation `op` (see `src/torch/mod.rs`).
///
/// # Safety
/// Every pointer must be valid for its length (or the length 0) for the duration of the call;
/// `out` must point at a writable [`Buffer`].
#[no_mangle]
#[allow(clippy::too_many_arguments)]
pub unsafe extern "C" fn svm_torch_call(
    op: *const u8,
    op_len: usize,
    request: *const u8,
    request_len: usize,
    pixels: *const u8,
    pixels_len: usize,
    progress: Option<ProgressFn>,
    ctx: *mut c_void,
    out: *mut Buffer,
) -> i32 {
    let slice = |p: *const u8, n: usize| -> &[u8] {
        if p.is_null() || n == 0 {
            &[]
        } else {
            // SAFETY: the caller guarantees `p` is valid for `n` bytes during the call.
            unsafe { std::slice::from_raw_parts(p, n) }
        }
    };
    let (op, request, pixels) = (
        slice(op, op_len),
        slice(request, request_len),
        slice(pixels, pixels_len),
    );
    let mut log = |line: &str| {
        if let Some(f) = progress {
            f(ctx, line.as_ptr(), line.len());
        }
    };
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        let op = std::str::from_utf8(op).map_err(|e| format!("operation name: {e}"))?;
        dispatch(op, request, pixels, &mut log)
    }));
    let (status, bytes) = match result {
        Ok(Ok(v)) => (STATUS_OK, v),
        Ok(Err(msg)) => (STATUS_ERROR, msg.into_bytes()),
        Err(panic) => {
            let msg = panic
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_else(|| "panic".into());
            (STATUS_PANIC, msg.into_bytes())
        }
    };
    if !out.is_null() {
        // SAFETY: the caller guarantees `out` points at a writable Buffer.
        unsafe { out.write(Buffer::from_vec(bytes)) };
    }
    status
}
