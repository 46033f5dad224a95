//! Which way is up: for a marker file (C3D, TRC), what its labelled body says
//! (`mocap_core::orient`: the up axis, how clearly, the feet-to-head size, and what a solve
//! would assume); for a solved animation (BVH, FBX, glTF), the share of frames whose trunk
//! (root joint to `head`) is within 60 degrees of +Z, the internal vertical.
//!
//! ```text
//! cargo run -p mocap-formats --example upright -- capture.c3d solved.bvh ...
//! ```

use mocap_core::orient::{body_assumption, infer_body_axes, is_foot_label, is_head_label};
use mocap_formats::{Format, ReadOptions, read_markers, read_skeletal};
use std::path::Path;

fn main() {
    for arg in std::env::args().skip(1) {
        if Format::from_path(Path::new(&arg)).is_some_and(Format::is_marker_format) {
            match read_markers(Path::new(&arg), &ReadOptions::default()) {
                Ok(f) => {
                    let t = &f.take;
                    match infer_body_axes(t, is_head_label, is_foot_label) {
                        Some(b) => println!(
                            "{arg}: read as {} {} up ({:?}/{:?}); body: {} up (clarity {:.2}, {} frames), {:.3} m feet to head",
                            t.source.unit,
                            t.source.up,
                            t.declared.unit,
                            t.declared.up,
                            b.up,
                            b.clarity,
                            b.frames,
                            b.height
                        ),
                        None => println!("{arg}: no frame with both head and foot markers"),
                    }
                    for w in body_assumption(t).map(|a| a.warnings).unwrap_or_default() {
                        println!("  assumes: {w}");
                    }
                }
                Err(e) => println!("{arg}: {e}"),
            }
            continue;
        }
        match read_skeletal(Path::new(&arg), &ReadOptions::default()) {
            Ok(f) => {
                let Some(head) = f.skeleton.index("head") else {
                    println!("{arg}: no `head` joint");
                    continue;
                };
                let frames = f.motion.frame_count();
                let share = mocap_core::orient::upright_share(&f.skeleton, &f.motion, head);
                let upright = (share * frames as f64).round() as usize;
                println!(
                    "{arg}: {upright} of {frames} frames upright ({:.1}%)",
                    100.0 * upright as f64 / frames.max(1) as f64
                );
            }
            Err(e) => println!("{arg}: {e}"),
        }
    }
}
