//! Round trips through every skeletal writer, pinned by insta snapshots: BVH -> BVH,
//! BVH -> FBX -> skeleton, BVH -> GLB -> skeleton. Each snapshot holds the joint
//! hierarchy, rate, frame count and world positions (0.1 mm grid) of a few joints at a
//! few frames, so any change in what a writer or reader does shows up as a diff.

use mocap_formats::{ReadOptions, Scene, SkeletalFile, WriteOptions};
use std::fmt::Write;
use std::path::PathBuf;

fn bvh_dir() -> Option<PathBuf> {
    mocap_testdata::shared("testdata/bvh")
}

/// A compact, stable description of a skeletal take.
fn summary(file: &SkeletalFile) -> String {
    let (s, m) = (&file.skeleton, &file.motion);
    let mut out = format!("rate {} Hz, {} frames, {} joints\n", m.frame_rate, m.frame_count(), s.len());
    for j in &s.joints {
        let parent = j.parent.map_or("-".to_string(), |p| s.joints[p].name.clone());
        let _ = writeln!(out, "  {} <- {}", j.name, parent);
    }
    let frames = [0, m.frame_count() / 2, m.frame_count() - 1];
    let joints = [0, s.len() / 2, s.len() - 1];
    for f in frames {
        let world = m.world_positions(s, f);
        for j in joints {
            // Round to 0.1 mm; add 0.0 so -0.0 prints as 0.0.
            let p = world[j].to_array().map(|v| (v as f64 * 1e4).round() / 1e4 + 0.0);
            let _ = writeln!(out, "frame {f} {}: {:?}", s.joints[j].name, p);
        }
    }
    out
}

fn round_trip(name: &str, extension: &str) -> String {
    let dir = bvh_dir().unwrap();
    let source = mocap_formats::read_skeletal(&dir.join(name), &ReadOptions::default()).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join(format!("take.{extension}"));
    let scene = Scene { skeleton: Some((&source.skeleton, &source.motion)), markers: None };
    mocap_formats::write(&scene, &path, &WriteOptions::default()).unwrap();
    let back = mocap_formats::read_skeletal(&path, &ReadOptions::default()).unwrap();
    let (a, b) = (summary(&source), summary(&back));
    assert_eq!(a, b, "{name} -> {extension} changed the take");
    b
}

#[test]
fn bvh_round_trips_are_pinned() {
    if bvh_dir().is_none() {
        return;
    }
    for name in ["fairmotion_pfnn_hierarchy.bvh", "bandai1_walk_normal_002.bvh", "bvhpython_test_freebvh.bvh"] {
        for extension in ["bvh", "fbx", "glb"] {
            let snapshot = round_trip(name, extension);
            insta::assert_snapshot!(format!("{}_to_{extension}", name.trim_end_matches(".bvh")), snapshot);
        }
    }
}
