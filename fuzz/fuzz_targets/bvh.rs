//! Any bytes (plain or gzip) must give a skeleton and motion or an error from the BVH
//! reader, never a panic, a hang or a huge allocation.
#![no_main]

use libfuzzer_sys::fuzz_target;
use mocap_formats::{ReadOptions, bvh};

fuzz_target!(|data: &[u8]| {
    let _ = bvh::read_bytes(data, &ReadOptions::default());
});
