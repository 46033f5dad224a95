//! Any bytes (JSON glTF or GLB) must give a skeleton and motion or an error from the
//! glTF reader, never a panic, a hang or a huge allocation.
#![no_main]

use libfuzzer_sys::fuzz_target;
use mocap_formats::{ReadOptions, gltf};

fuzz_target!(|data: &[u8]| {
    let _ = gltf::read_bytes(data, &ReadOptions::default());
});
