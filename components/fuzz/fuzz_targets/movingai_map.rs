//! libFuzzer target: arbitrary bytes into `merlin_maps::fuzz::movingai_map`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| merlin_maps::fuzz::movingai_map(data));
