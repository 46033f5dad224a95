//! The pieces of `bench/retarget.sh` that need the library itself:
//!
//! - `rigs OUTDIR`: writes the test characters of [`mocap_retarget::rigs`] as GLB files
//!   (their rest pose as one frame), for `mocap retarget --onto`;
//! - `fk FILE FRAMES OUT.json`: our reader's forward kinematics of an animation at the
//!   given frames (comma-separated), every joint's world position, for comparing with
//!   Blender's import of the same file;
//! - `speed SOURCE TARGET FRAMES`: the retarget alone of SOURCE's motion repeated to FRAMES
//!   frames onto TARGET's rest pose (first frame), best of three, in frames per second.

use mocap_core::Motion;
use mocap_formats::{ReadOptions, Scene, WriteOptions};
use mocap_retarget::rigs::{self, ArmPose};
use mocap_retarget::{Options, rest_pose_of, retarget};
use std::path::Path;
use std::time::Instant;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.iter().map(String::as_str).collect::<Vec<_>>().as_slice() {
        ["rigs", out] => {
            for (name, skeleton) in [
                ("body24_t", rigs::body24_t_pose()),
                ("mixamo_t", rigs::mixamo(ArmPose::T)),
                ("mixamo_a", rigs::mixamo(ArmPose::A)),
                ("unreal_a", rigs::unreal()),
                ("rigify_metarig", rigs::rigify_metarig()),
            ] {
                let motion = Motion::rest(&skeleton, 30.0, 1);
                let scene = Scene { skeleton: Some((&skeleton, &motion)), markers: None };
                mocap_formats::write(&scene, &Path::new(out).join(format!("{name}.glb")), &WriteOptions::default())?;
            }
        }
        ["fk", file, frames, out] => {
            let f = mocap_formats::read_skeletal(Path::new(file), &ReadOptions::default())?;
            let mut json = serde_json::Map::new();
            for frame in frames.split(',') {
                let i: usize = frame.parse()?;
                let world = f.motion.world_positions(&f.skeleton, i);
                let joints: serde_json::Map<String, serde_json::Value> = f
                    .skeleton
                    .joints
                    .iter()
                    .zip(&world)
                    .map(|(j, p)| (j.name.clone(), serde_json::json!(p.to_array())))
                    .collect();
                json.insert(frame.to_string(), joints.into());
            }
            std::fs::write(out, serde_json::to_string(&json)?)?;
        }
        ["speed", source, target, frames] => {
            let s = mocap_formats::read_skeletal(Path::new(source), &ReadOptions::default())?;
            let t = mocap_formats::read_skeletal(Path::new(target), &ReadOptions::default())?;
            let target = rest_pose_of(&t.skeleton, &t.motion, 0);
            let want: usize = frames.parse()?;
            let n = s.motion.frame_count();
            let repeats = want.div_ceil(n);
            let mut long = s.motion.clone();
            for _ in 1..repeats {
                long.rotations.extend_from_slice(&s.motion.rotations);
                long.translations.extend_from_slice(&s.motion.translations);
            }
            let mut best = f64::MAX;
            for _ in 0..3 {
                let t0 = Instant::now();
                let out = retarget(&s.skeleton, &long, &target, &Options::default())?;
                best = best.min(t0.elapsed().as_secs_f64());
                assert_eq!(out.motion.frame_count(), long.frame_count());
            }
            println!(
                "{} frames onto {} joints in {:.3} s: {:.0} frames/s",
                long.frame_count(),
                target.len(),
                best,
                long.frame_count() as f64 / best
            );
        }
        _ => anyhow::bail!("usage: retarget_bench rigs OUTDIR | fk FILE FRAMES OUT.json | speed SOURCE TARGET FRAMES"),
    }
    Ok(())
}
