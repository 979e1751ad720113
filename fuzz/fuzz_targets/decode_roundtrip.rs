#![no_main]
//! See `fuzz_harness::decode_roundtrip` for what this target checks.
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| fuzz_harness::decode_roundtrip(data));
