//! libFuzzer target: arbitrary bytes into `merlin_interfaces::fuzz::cbor_message`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| merlin_interfaces::fuzz::cbor_message(data));
