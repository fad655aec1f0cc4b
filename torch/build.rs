//! Build script of the libtorch plugin: locate libtorch (needed by `tch`, the crate's
//! neural-network runtime) and embed an rpath to `$LIBTORCH/lib` so that the plugin, its tests and
//! examples find `libtorch*.so` at run time without `LD_LIBRARY_PATH`; turn on `cfg(svm_torch)`
//! (the libtorch halves of the library's sources); and list the library's top-level modules
//! (`../src/lib.rs`'s `pub mod NAME;` lines) as `#[path]` modules in `$OUT_DIR/modules.rs`, which
//! `src/lib.rs` includes, so that the plugin compiles the very same sources and a module added to
//! the library is in the plugin too.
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
    write_module_list();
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

/// `$OUT_DIR/modules.rs`: `#[path = "/…/src/NAME(.rs|/mod.rs)"] pub mod NAME;` for each
/// `pub mod NAME;` of the library's root.
fn write_module_list() {
    // At run time, not `env!`: cargo may reuse this script's binary for a checkout at another
    // path that shares the target folder (a clean clone with the same CARGO_TARGET_DIR), and the
    // path compiled in would then name the other checkout's sources.
    let manifest_dir = std::env::var_os("CARGO_MANIFEST_DIR")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| panic!("cargo sets CARGO_MANIFEST_DIR for build scripts"));
    let src = manifest_dir.join("../src");
    let src = src.canonicalize().unwrap_or(src);
    let lib = src.join("lib.rs");
    // Relative, so this checkout's sources (cargo resolves it against this package's folder and
    // reruns the script when anything under it is newer than its last run): the list names
    // absolute paths, and another checkout sharing the target folder (a clean clone, a git
    // worktree) must not compile the plugin from the sources of the checkout that ran it last.
    println!("cargo:rerun-if-changed=../src");
    let text = std::fs::read_to_string(&lib).unwrap_or_else(|e| panic!("{}: {e}", lib.display()));
    let mut out = String::new();
    for line in text.lines() {
        let Some(name) = line
            .trim()
            .strip_prefix("pub mod ")
            .and_then(|r| r.strip_suffix(';'))
        else {
            continue;
        };
        let file = src.join(format!("{name}.rs"));
        let path = if file.is_file() {
            file
        } else {
            src.join(name).join("mod.rs")
        };
        out.push_str(&format!(
            "#[path = {:?}]\npub mod {name};\n",
            path.display().to_string()
        ));
    }
    let dest =
        PathBuf::from(std::env::var_os("OUT_DIR").expect("cargo sets OUT_DIR")).join("modules.rs");
    std::fs::write(&dest, out).unwrap_or_else(|e| panic!("{}: {e}", dest.display()));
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
