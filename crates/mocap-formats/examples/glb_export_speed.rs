//! Profiles the glTF writer: exports 10,000 frames of a 24-joint skeleton as GLB and as
//! glTF (best of 5), and reads each back, printing the times. Run from the repository root:
//!
//! ```text
//! cargo run --release -p mocap-formats --example glb_export_speed
//! ```

use mocap_core::{Joint, Motion, Quat, Skeleton, Vec3};
use mocap_formats::{ReadOptions, Scene, WriteOptions, gltf};

fn main() {
    let (frames, n) = (10_000, 24usize);
    let skeleton = Skeleton {
        joints: (0..n)
            .map(|i| Joint {
                name: format!("joint{i}"),
                parent: i.checked_sub(1).map(|p| p / 2),
                offset: Vec3::new(0.0, 0.1, 0.05),
                end_site: None,
            })
            .collect(),
    };
    let mut motion = Motion::rest(&skeleton, 120.0, frames);
    for (i, q) in motion.rotations.iter_mut().enumerate() {
        *q = Quat::from_euler(glam::EulerRot::ZXY, i as f32 * 1e-3, (i % 7) as f32 * 0.1, 0.2);
    }
    for f in 0..frames {
        motion.translations[f * n] = Vec3::new(f as f32 * 1e-3, 0.0, 1.0);
    }
    let scene = Scene { skeleton: Some((&skeleton, &motion)), markers: None };
    for binary in [true, false] {
        let mut best = f64::MAX;
        let mut size = 0;
        for _ in 0..5 {
            let mut out = Vec::with_capacity(8 << 20);
            let start = std::time::Instant::now();
            gltf::write(&scene, binary, &mut out, &WriteOptions::default()).unwrap();
            best = best.min(start.elapsed().as_secs_f64() * 1e3);
            size = out.len();
        }
        let read_start = std::time::Instant::now();
        let mut bytes = Vec::new();
        gltf::write(&scene, binary, &mut bytes, &WriteOptions::default()).unwrap();
        let back = gltf::read_bytes(&bytes, &ReadOptions::default()).unwrap();
        let read_ms = read_start.elapsed().as_secs_f64() * 1e3;
        assert_eq!(back.motion.frame_count(), frames);
        println!(
            "{} export of {frames} frames x {n} joints: {best:.1} ms ({:.1} MB); read back: {read_ms:.1} ms",
            if binary { "GLB" } else { "glTF" },
            size as f64 / 1e6
        );
    }
}
