//! Any bytes must give a take or an error from the C3D reader, never a panic, a hang or
//! a huge allocation.
#![no_main]

use libfuzzer_sys::fuzz_target;
use mocap_formats::{ReadOptions, c3d};

fuzz_target!(|data: &[u8]| {
    let _ = c3d::read_bytes(data, &ReadOptions::default());
});
