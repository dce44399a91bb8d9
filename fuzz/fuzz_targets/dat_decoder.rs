//! Fuzz target: `evstream::testing::fuzz::dat_decoder` (see its docs for the invariant checked).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| evstream::testing::fuzz::dat_decoder(data));
