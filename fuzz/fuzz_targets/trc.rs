//! Any bytes must give a take or an error from the TRC reader, never a panic, a hang or
//! a huge allocation.
#![no_main]

use libfuzzer_sys::fuzz_target;
use mocap_formats::{ReadOptions, trc};

fuzz_target!(|data: &[u8]| {
    let _ = trc::read_bytes(data, &ReadOptions::default());
});
