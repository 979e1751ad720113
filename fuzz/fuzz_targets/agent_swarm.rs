#![no_main]
//! See `fuzz_harness::agent_swarm` for what this target checks.
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| fuzz_harness::agent_swarm(data));
