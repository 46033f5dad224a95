//! Retargeting onto characters of every convention: parts found by name, and a real walk
//! carried onto each with its bone directions, standing feet and bone lengths kept.

use mocap_core::{Motion, Skeleton};
use mocap_formats::ReadOptions;
use mocap_retarget::rigs::{self, ArmPose};
use mocap_retarget::{Anatomy, Options, Quality, rest_pose_of, retarget};
use mocap_testdata::shared;
use std::collections::HashMap;
use std::path::Path;

fn names(skeleton: &Skeleton, joints: &[usize]) -> Vec<String> {
    joints.iter().map(|&j| skeleton.joints[j].name.clone()).collect()
}

fn parts(skeleton: &Skeleton) -> Anatomy {
    Anatomy::find(skeleton, &HashMap::new()).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn each_convention_finds_its_parts() {
    let unreal = rigs::unreal();
    let a = parts(&unreal);
    assert_eq!(names(&unreal, &[a.pelvis, a.chest, a.head]), ["pelvis", "spine_05", "head"]);
    assert_eq!(names(&unreal, &a.spine), ["spine_01", "spine_02", "spine_03", "spine_04"]);
    assert_eq!(names(&unreal, &a.neck), ["neck_01", "neck_02"]);
    assert_eq!(names(&unreal, &a.arms[1].collar), ["clavicle_r"]);
    assert_eq!(names(&unreal, &[a.legs[0].thigh, a.legs[0].shin, a.legs[0].foot]), ["thigh_l", "calf_l", "foot_l"]);

    let rigify = rigs::rigify_metarig();
    let a = parts(&rigify);
    assert_eq!(names(&rigify, &[a.pelvis, a.chest, a.head]), ["spine", "spine.003", "spine.006"]);
    assert_eq!(names(&rigify, &a.arms[0].collar), ["shoulder.L"]);
    assert_eq!(
        names(&rigify, &[a.arms[0].upper, a.arms[0].fore, a.arms[0].hand]),
        ["upper_arm.L", "forearm.L", "hand.L"]
    );

    let mixamo = rigs::mixamo(ArmPose::T);
    let a = parts(&mixamo);
    // HumanIK's `Shoulder` is the clavicle, its `Arm` the upper arm.
    assert_eq!(names(&mixamo, &a.arms[0].collar), ["mixamorig:LeftShoulder"]);
    assert_eq!(names(&mixamo, &[a.arms[0].upper]), ["mixamorig:LeftArm"]);

    let body24 = rigs::body24_t_pose();
    let a = parts(&body24);
    // SMPL's `foot` is the toe and its `shoulder` the upper arm.
    assert_eq!(names(&body24, &[a.legs[0].foot, a.legs[0].toe.unwrap()]), ["left_ankle", "left_foot"]);
    assert_eq!(
        names(&body24, &[a.arms[0].upper, a.arms[0].hand, a.arms[0].hand_end.unwrap()]),
        ["left_shoulder", "left_wrist", "left_hand"]
    );
}

fn character(path: &Path) -> Skeleton {
    let file = mocap_formats::read_skeletal(path, &ReadOptions::default()).unwrap();
    rest_pose_of(&file.skeleton, &file.motion, 0)
}

#[test]
fn real_characters_find_their_parts_or_say_which_they_lack() {
    for (file, thigh, upper) in [
        ("fbx/threejs_mixamo_Flair.fbx", "mixamorig:LeftUpLeg", "mixamorig:LeftArm"),
        ("fbx/lafan1resolved_Geno.fbx", "LeftUpLeg", "LeftArm"),
        ("fbx/isaacgym_cmu_07_01.fbx", "LeftUpLeg", "LeftArm"),
        ("bvh/cmu_131_03_cmuconvert-max.bvh", "LeftHip", "LeftShoulder"),
        ("asf_amc/cmu_135.asf", "lfemur", "lhumerus"),
    ] {
        let Some(path) = shared(&format!("testdata/{file}")) else { return };
        let skeleton = character(&path);
        let a = parts(&skeleton);
        assert_eq!(names(&skeleton, &[a.legs[0].thigh, a.arms[0].upper]), [thigh, upper], "{file}");
    }
    let Some(path) = shared("motions/cmu_daz/02_01.bvh.gz") else { return };
    let daz = character(&path);
    let a = parts(&daz);
    assert_eq!(names(&daz, &[a.pelvis, a.arms[0].upper, a.legs[1].shin]), ["hip", "lShldr", "rShin"]);

    // The robot's feet hang from its root, not its legs; CesiumMan's joints are numbered.
    for file in ["gltf/threejs_RobotExpressive.glb", "gltf/khronos_CesiumMan.glb"] {
        let Some(path) = shared(&format!("testdata/{file}")) else { return };
        let e = Anatomy::find(&character(&path), &HashMap::new()).unwrap_err().to_string();
        assert!(
            e.contains("left foot (left_ankle)") && e.contains("--map") && e.contains("Hips") == file.contains("Robot"),
            "{e}"
        );
    }
}

#[test]
fn a_map_names_the_joints_names_do_not() {
    let mut skeleton = rigs::mixamo(ArmPose::T);
    let mut map = HashMap::new();
    for (k, joint) in skeleton.joints.iter_mut().enumerate() {
        let part = match joint.name.trim_start_matches("mixamorig:") {
            "LeftUpLeg" => "left_hip",
            "LeftLeg" => "left_knee",
            "LeftFoot" => "left_ankle",
            "RightUpLeg" => "right_hip",
            "RightLeg" => "right_knee",
            "RightFoot" => "right_ankle",
            "LeftArm" => "left_shoulder",
            "LeftForeArm" => "left_elbow",
            "LeftHand" => "left_wrist",
            "RightArm" => "right_shoulder",
            "RightForeArm" => "right_elbow",
            "RightHand" => "right_wrist",
            "Head" => "head",
            _ => "",
        };
        joint.name = format!("joint{k}");
        if !part.is_empty() {
            map.insert(joint.name.clone(), part.to_string());
        }
    }
    let e = Anatomy::find(&skeleton, &HashMap::new()).unwrap_err().to_string();
    assert!(e.contains("joint0, joint1") && e.contains("left_hip"), "{e}");
    let a = Anatomy::find(&skeleton, &map).unwrap();
    assert_eq!(names(&skeleton, &[a.pelvis, a.chest]), ["joint0", "joint3"]);
    map.insert("joint1".into(), "left_tail".into());
    let e = Anatomy::find(&skeleton, &map).unwrap_err().to_string();
    assert!(e.contains("`left_tail` (for `joint1`) is not a part"), "{e}");
}

/// CMU 02_01 (a walk), as a real source with real foot contacts.
fn walk() -> Option<(Skeleton, Motion)> {
    let path = shared("motions/cmu_daz/02_01.bvh.gz")?;
    let file = mocap_formats::read_skeletal(&path, &ReadOptions::default()).unwrap();
    Some((file.skeleton, file.motion))
}

#[test]
fn onto_every_rig_a_walk_keeps_bone_directions_standing_feet_and_bone_lengths() {
    let Some((source, motion)) = walk() else { return };
    for (name, target) in [
        ("body24", rigs::body24_t_pose()),
        ("mixamo T", rigs::mixamo(ArmPose::T)),
        ("mixamo A", rigs::mixamo(ArmPose::A)),
        ("unreal", rigs::unreal()),
        ("rigify", rigs::rigify_metarig()),
    ] {
        let out = retarget(&source, &motion, &target, &Options::default()).unwrap();
        let q = Quality::measure(&source, &motion, &target, &out.motion, &out.pairing, &out.contacts);
        // Both feet together stand in over a third of a walk's frames (away from each stand's ends).
        assert!(q.standing_frames > motion.frame_count() / 3, "{name}: {q:?}");
        assert!(q.direction_mean_deg < 2.0, "{name}: {q:?}");
        assert!(q.target_slide_cm_s < 1.0, "{name}: {q:?}");
        assert!(q.length_change_max_mm < 0.1, "{name}: {q:?}");
        // Without the pins, the same feet slide: the pins are what holds them.
        let loose = retarget(&source, &motion, &target, &Options { pin_feet: false, ..Options::default() }).unwrap();
        let l = Quality::measure(&source, &motion, &target, &loose.motion, &loose.pairing, &loose.contacts);
        assert!(
            l.direction_mean_deg < 0.05 && l.target_slide_cm_s > q.target_slide_cm_s,
            "{name}: {l:?} against {q:?}"
        );
    }
}

#[test]
fn a_pose_and_t_pose_characters_get_the_same_motion() {
    let Some((source, motion)) = walk() else { return };
    let (t, a) = (rigs::mixamo(ArmPose::T), rigs::mixamo(ArmPose::A));
    let options = Options { pin_feet: false, ..Options::default() };
    let (out_t, out_a) =
        (retarget(&source, &motion, &t, &options).unwrap(), retarget(&source, &motion, &a, &options).unwrap());
    for f in (0..motion.frame_count()).step_by(7) {
        let (pt, pa) = (out_t.motion.world_positions(&t, f), out_a.motion.world_positions(&a, f));
        for bone in &out_t.pairing.bones {
            let (i, j) = bone.target;
            let angle = (pt[j] - pt[i]).angle_between(pa[j] - pa[i]).to_degrees();
            assert!(angle < 0.1, "frame {f}, {} -> {}: {angle} degrees apart", t.joints[i].name, t.joints[j].name);
        }
    }
}

/// A character whose joints carry rest rotations (as Maya's joint orients and Blender's
/// bone rolls do) gets, in its own frames, the same world motion as the same character
/// held world-aligned; a joint that follows nothing keeps its rest rotation exactly.
#[test]
fn a_character_in_its_own_joint_frames_gets_the_same_world_motion() {
    let Some((source, motion)) = walk() else { return };
    let aligned = rigs::mixamo(ArmPose::A);
    // The same character with every joint's frame turned by some rest rotation.
    let turns: Vec<glam::Quat> = (0..aligned.len())
        .map(|j| glam::Quat::from_euler(glam::EulerRot::XYZ, 0.3 * j as f32, -0.2 * j as f32, 0.1 + 0.05 * j as f32))
        .collect();
    let mut framed = aligned.clone();
    let mut rest_rotations = Vec::new();
    for (j, joint) in framed.joints.iter_mut().enumerate() {
        let parent_turn = joint.parent.map_or(glam::Quat::IDENTITY, |p| turns[p]);
        joint.offset = parent_turn.inverse() * joint.offset;
        rest_rotations.push(parent_turn.inverse() * turns[j]);
    }
    let options = Options::default();
    let plain = retarget(&source, &motion, &aligned, &options).unwrap();
    let (own, _) = mocap_retarget::retarget_framed(&source, &motion, &framed, &rest_rotations, &options).unwrap();
    let thumb = framed.index("mixamorig:LeftHandThumb1").unwrap();
    for f in (0..motion.frame_count()).step_by(11) {
        let (a, b) = (plain.motion.world_transforms(&aligned, f), own.world_transforms(&framed, f));
        for j in 0..aligned.len() {
            assert!(
                a[j].1.distance(b[j].1) < 1e-4,
                "frame {f}, {}: {} against {}",
                aligned.joints[j].name,
                a[j].1,
                b[j].1
            );
            assert!((a[j].0 * turns[j]).angle_between(b[j].0) < 1e-3, "frame {f}, {}", aligned.joints[j].name);
        }
        assert!(own.frame_rotations(f)[thumb].angle_between(rest_rotations[thumb]) < 1e-4);
    }
}
