//! GLB (binary glTF) prop loader: the input is `model.glb`, optionally followed by external files
//! it refers to in the format of `common.rs`.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| svm_fuzz::load_and_use(data, "model.glb"));
