//! `mocap retarget` and `mocap solve --onto` (issue #22): a motion carried onto real
//! characters, the table of which joint went where, and the errors a user meets.

use mocap_formats::{ReadOptions, read_skeletal};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn mocap(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mocap")).args(args).output().expect("run mocap")
}

fn text(out: &Output) -> (String, String) {
    (String::from_utf8_lossy(&out.stdout).into_owned(), String::from_utf8_lossy(&out.stderr).into_owned())
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn shared(sub: &str) -> Option<PathBuf> {
    mocap_testdata::shared(sub)
}

#[test]
fn a_walk_goes_onto_a_mixamo_character_by_name() {
    let (Some(walk), Some(flair)) =
        (shared("motions/cmu_daz/02_01.bvh.gz"), shared("testdata/fbx/threejs_mixamo_Flair.fbx"))
    else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("walk_on_flair.fbx");
    let run = mocap(&["retarget", s(&walk), s(&out), "--onto", s(&flair)]);
    let (stdout, stderr) = text(&run);
    assert!(run.status.success(), "{stderr}");
    for row in ["mixamorig:LeftUpLeg", "left_hip", "lThigh", "mixamorig:Spine2", "chest (spine3)"] {
        assert!(stdout.contains(row), "{row} missing from the table:\n{stdout}");
    }
    assert!(stdout.contains("keep their rest pose") && stdout.contains("mixamorig:LeftHandThumb1"), "{stdout}");
    // The figures printed are the ones the library measures; the walk's feet are pinned.
    let slide: f64 = stdout.split("feet slide ").nth(1).unwrap().split(' ').next().unwrap().parse().unwrap();
    assert!(slide < 1.0, "{stdout}");
    let written = read_skeletal(&out, &ReadOptions::default()).unwrap();
    let character = read_skeletal(&flair, &ReadOptions::default()).unwrap();
    let names = |s: &mocap_core::Skeleton| s.joints.iter().map(|j| j.name.clone()).collect::<Vec<_>>();
    assert_eq!(names(&written.skeleton), names(&character.skeleton));
    let source = read_skeletal(&walk, &ReadOptions::default()).unwrap();
    assert_eq!(written.motion.frame_count(), source.motion.frame_count());
}

#[test]
fn the_bundled_capture_solves_onto_a_character() {
    let Some(geno) = shared("testdata/bvh/lafan1resolved_Geno_bind.bvh") else { return };
    let sample = mocap_testdata::repo().join("formats-testdata/solve/synthetic_cmu41_martial_raw.c3d");
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("martial_on_geno.bvh");
    let run = mocap(&["solve", s(&sample), s(&out), "--onto", s(&geno)]);
    let (stdout, stderr) = text(&run);
    assert!(run.status.success(), "{stderr}");
    assert!(stdout.contains("LeftUpLeg") && stdout.contains("bone lengths kept within 0.000 mm"), "{stdout}");
    let written = read_skeletal(&out, &ReadOptions::default()).unwrap();
    assert_eq!(written.skeleton.joints[0].name, "Hips");
    assert_eq!(written.motion.frame_count(), 600);
}

#[test]
fn a_character_no_convention_names_gets_told_what_to_map() {
    let (Some(walk), Some(cesium)) =
        (shared("motions/cmu_daz/02_01.bvh.gz"), shared("testdata/gltf/khronos_CesiumMan.glb"))
    else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out.glb");
    let run = mocap(&["retarget", s(&walk), s(&out), "--onto", s(&cesium)]);
    let (_, stderr) = text(&run);
    assert!(!run.status.success());
    assert!(stderr.contains("leg_joint_L_1") && stderr.contains("--map") && stderr.contains("left_hip"), "{stderr}");
    assert!(!out.exists());
    // The character is an input: never overwritten.
    let run = mocap(&["retarget", s(&walk), s(&cesium), "--onto", s(&cesium)]);
    assert!(!run.status.success() && text(&run).1.contains("refusing to overwrite"), "{:?}", text(&run));
}
