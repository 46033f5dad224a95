//! How upright a solved animation is: for each file (BVH, FBX, glTF), the share of frames
//! whose trunk (root joint to `head`) is within 60 degrees of +Z, the internal vertical.
//!
//! ```text
//! cargo run -p mocap-formats --example upright -- solved.bvh ...
//! ```

use mocap_formats::{ReadOptions, read_skeletal};
use std::path::Path;

fn main() {
    for arg in std::env::args().skip(1) {
        match read_skeletal(Path::new(&arg), &ReadOptions::default()) {
            Ok(f) => {
                let Some(head) = f.skeleton.index("head") else {
                    println!("{arg}: no `head` joint");
                    continue;
                };
                let frames = f.motion.frame_count();
                let cos = 60f32.to_radians().cos();
                let upright = (0..frames)
                    .filter(|&i| {
                        let p = f.motion.world_positions(&f.skeleton, i);
                        (p[head] - p[0]).normalize_or_zero().z >= cos
                    })
                    .count();
                println!("{arg}: {upright} of {frames} frames upright ({:.1}%)", 100.0 * upright as f64 / frames.max(1) as f64);
            }
            Err(e) => println!("{arg}: {e}"),
        }
    }
}
