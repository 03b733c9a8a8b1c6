//! libFuzzer target: arbitrary bytes into `merlin_maps::fuzz::map_image`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| merlin_maps::fuzz::map_image(data));
