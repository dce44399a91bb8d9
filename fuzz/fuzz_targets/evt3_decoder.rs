//! Fuzz target: `evstream::testing::fuzz::evt3_decoder` (see its docs for the invariant checked).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| evstream::testing::fuzz::evt3_decoder(data));
