//! Build script: locate libtorch (needed by `tch`, the crate's neural-network runtime) and embed an
//! rpath to `$LIBTORCH/lib` so that binaries, tests and examples find `libtorch*.so` at run time
//! without `LD_LIBRARY_PATH`.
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
    println!("cargo:rerun-if-changed=.libtorch");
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
