//! libFuzzer target: arbitrary bytes into `merlin_maps::fuzz::movingai_scen`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| merlin_maps::fuzz::movingai_scen(data));
