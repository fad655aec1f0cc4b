//! glTF (JSON) prop loader: the input is `model.gltf`, optionally followed by the files it refers
//! to (`.bin` buffers, textures) in the format of `common.rs`.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| svm_fuzz::load_and_use(data, "model.gltf"));
