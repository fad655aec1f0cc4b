//! OBJ + MTL prop loader: the input is `model.obj`, followed by its `.mtl` files (and textures) in
//! the format of `common.rs`.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| svm_fuzz::load_and_use(data, "model.obj"));
