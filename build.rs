//! Build script: the rpath to libtorch's lib folder for the tests and examples that link libtorch
//! directly (through the plugin's rlib and `tch`). The `svm-insert` binary itself never links
//! libtorch (it loads the plugin, `torch/`, on first use of a model; the plugin carries its own
//! rpath), so the entry is inert there. The folder comes from the plugin's build script, which
//! checks the libtorch install (`torch/build.rs`).

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    if let Ok(lib) = std::env::var("DEP_SVM_TORCH_LIBTORCH_LIB") {
        for kind in ["tests", "examples"] {
            println!("cargo:rustc-link-arg-{kind}=-Wl,-rpath,{lib}");
        }
    }
}
