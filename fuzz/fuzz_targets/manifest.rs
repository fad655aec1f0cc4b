//! Batch manifest parsers (JSON Lines and CSV): see `common.rs` (`manifest`).
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| svm_fuzz::manifest(data));
