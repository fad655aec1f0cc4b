//! Build script of the libtorch plugin: locate libtorch (needed by `tch`, the crate's
//! neural-network runtime) and embed an rpath to `$LIBTORCH/lib` so that the plugin, its tests and
//! examples find `libtorch*.so` at run time without `LD_LIBRARY_PATH`; turn on `cfg(svm_torch)`
//! (the libtorch halves of the library's sources); and check that `src/lib.rs` lists, as `#[path]`
//! modules, exactly the library's top-level modules (`../src/lib.rs`'s `pub mod NAME;` lines), so
//! that the plugin compiles the very same sources and a module added to the library is not
//! forgotten in the plugin.
//!
//! libtorch 2.13.0 (the version `tch` 0.26.0 expects) is installed by `tools/install-libtorch.sh`,
//! which prints the directory to export as `LIBTORCH`.

use std::path::{Path, PathBuf};

/// The libtorch version `tch` 0.26.0 is built against (tch-rs README, "libtorch 2.13.0").
const LIBTORCH_VERSION: &str = "2.13.0";

const HOW_TO_INSTALL: &str =
    "install it with `export LIBTORCH=\"$(tools/install-libtorch.sh | tail -n1)\"` \
     (a small venv under $HOME/.cache/svm-insert/libtorch-venv; see tools/README.md)";

fn main() {
    println!("cargo:rerun-if-env-changed=LIBTORCH");
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-changed=../.libtorch");
    println!("cargo:rustc-cfg=svm_torch");
    check_module_list();
    let Some(libtorch) = std::env::var_os("LIBTORCH").map(PathBuf::from) else {
        // torch-sys has already failed with its own message in this case; keep ours for clarity.
        panic!(
            "LIBTORCH is not set: svm-insert needs libtorch {LIBTORCH_VERSION}; {HOW_TO_INSTALL}"
        );
    };
    // `.cargo/config.toml` points LIBTORCH at the `.libtorch` link made by tools/setup.sh: resolve
    // it so the rpath names the real install, not the checkout.
    let libtorch = libtorch.canonicalize().unwrap_or_else(|_| {
        panic!(
            "LIBTORCH={} does not exist: svm-insert needs libtorch {LIBTORCH_VERSION}; run ./tools/setup.sh or {HOW_TO_INSTALL}",
            libtorch.display()
        )
    });
    check_version(&libtorch);
    let lib = libtorch.join("lib");
    if !lib.join("libtorch_cpu.so").exists() && !lib.join("libtorch_cpu.dylib").exists() {
        panic!(
            "LIBTORCH={} has no lib/libtorch_cpu.so: not a libtorch {LIBTORCH_VERSION} install; {HOW_TO_INSTALL}",
            libtorch.display()
        );
    }
    println!("cargo:rustc-link-arg=-Wl,-rpath,{}", lib.display());
    // For svm-insert's build script (`links = "svm_torch"`): DEP_SVM_TORCH_LIBTORCH_LIB.
    println!("cargo:libtorch_lib={}", lib.display());
}

/// The `pub mod NAME;` lines of a crate root.
fn pub_mods(text: &str) -> Vec<&str> {
    text.lines()
        .filter_map(|line| {
            line.trim()
                .strip_prefix("pub mod ")
                .and_then(|r| r.strip_suffix(';'))
        })
        .collect()
}

/// Fails the build when the plugin's module list (`src/lib.rs`) is not the library's
/// (`../src/lib.rs`), naming what to add or remove. (The list was once written by this script
/// with absolute paths into `$OUT_DIR`: a second checkout sharing the target folder then compiled
/// the first one's sources.)
fn check_module_list() {
    println!("cargo:rerun-if-changed=src/lib.rs");
    println!("cargo:rerun-if-changed=../src/lib.rs");
    let read = |p: &str| {
        std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{p}: {e} (from the torch/ folder)"))
    };
    let (library, plugin) = (read("../src/lib.rs"), read("src/lib.rs"));
    let (mut want, mut have) = (pub_mods(&library), pub_mods(&plugin));
    // rustfmt sorts the plugin's list; the order of module declarations means nothing
    want.sort_unstable();
    have.sort_unstable();
    if want != have {
        panic!(
            "torch/src/lib.rs must list the library's modules (src/lib.rs), each as \
             `#[path = \"../../src/NAME.rs\"] pub mod NAME;` (or NAME/mod.rs): the library has \
             {want:?}, the plugin {have:?}"
        );
    }
}

/// Reads the version from a pip torch tree (`version.py`) or a libtorch zip (`build-version`).
fn check_version(libtorch: &Path) {
    let found = std::fs::read_to_string(libtorch.join("version.py"))
        .ok()
        .and_then(|s| {
            s.lines().find_map(|l| {
                l.strip_prefix("__version__ = ")
                    .map(|v| v.trim_matches(['\'', '"', ' ']).to_string())
            })
        })
        .or_else(|| {
            std::fs::read_to_string(libtorch.join("build-version"))
                .ok()
                .map(|s| s.trim().to_string())
        });
    match found {
        Some(v) if v.starts_with(LIBTORCH_VERSION) => {}
        Some(v) => panic!(
            "LIBTORCH={} is libtorch {v}, but svm-insert (tch 0.26.0) needs {LIBTORCH_VERSION}; {HOW_TO_INSTALL}",
            libtorch.display()
        ),
        None => println!(
            "cargo:warning=could not read the libtorch version under {}; svm-insert needs {LIBTORCH_VERSION}",
            libtorch.display()
        ),
    }
}
