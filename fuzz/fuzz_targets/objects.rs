//! Objects-file parser (plain list and COCO formats): see `common.rs` (`objects`).
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| svm_fuzz::objects(data));
