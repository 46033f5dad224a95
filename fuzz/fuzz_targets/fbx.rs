//! Any bytes must give a skeleton and motion or an error from the FBX reader (ufbx
//! underneath, our scene extraction on top), never a panic, a hang or a huge allocation.
#![no_main]

use libfuzzer_sys::fuzz_target;
use mocap_formats::{ReadOptions, fbx};

fuzz_target!(|data: &[u8]| {
    let _ = fbx::read_bytes(data, &ReadOptions::default());
});
