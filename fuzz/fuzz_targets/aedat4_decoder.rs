//! Fuzz target: `evstream::testing::fuzz::aedat4_decoder` (see its docs for the invariant checked).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| evstream::testing::fuzz::aedat4_decoder(data));
