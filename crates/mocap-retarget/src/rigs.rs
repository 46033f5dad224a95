//! Characters in the common naming conventions, built from one humanoid layout, for tests,
//! benchmarks and examples: `body24` in a T-pose (what a solve lands on), a Mixamo-named
//! character, an Unreal-mannequin-named one facing the other way, and Rigify's metarig, each
//! with its own proportions, arm pose and joints no source has (twist bones, fingers, a
//! floor root, a heel). Z up, metres, left at +X when facing -Y.

use glam::{Quat, Vec3};
use mocap_core::{Joint, Skeleton};

/// How a rig holds its arms at rest.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ArmPose {
    /// Arms straight out to the sides.
    T,
    /// Arms 45 degrees down.
    A,
}

/// A humanoid's lengths, in metres.
#[derive(Clone, Copy, Debug)]
struct Build {
    height_scale: f32,
    leg_scale: f32,
    arm_down_deg: f32,
    /// Facing -Y (false) or +Y (true).
    faces_plus_y: bool,
}

/// Joints as (name, parent name, offset from the parent in a T-pose facing -Y, left at +X).
type Layout = Vec<(String, Option<String>, Vec3)>;

fn skeleton(layout: Layout, build: Build) -> Skeleton {
    let turn = if build.faces_plus_y { Quat::from_rotation_z(std::f32::consts::PI) } else { Quat::IDENTITY };
    let mut joints: Vec<Joint> = Vec::with_capacity(layout.len());
    for (name, parent, offset) in layout {
        let parent =
            parent.map(|p| joints.iter().position(|j| j.name == p).unwrap_or_else(|| panic!("{p} before {name}")));
        joints.push(Joint { name, parent, offset: turn * offset, end_site: None });
    }
    Skeleton { joints }
}

/// The layout's joints by role, named by `name(role)`; `extra` joints (role, parent role,
/// offset) added after. Sides are the role's `L`/`R` suffix.
fn humanoid(build: Build, name: &dyn Fn(&str) -> String, spine_count: usize, neck_count: usize) -> Layout {
    let s = build.height_scale;
    let leg = build.leg_scale * s;
    let down = build.arm_down_deg.to_radians();
    let mut out: Layout = Vec::new();
    let mut push = |role: &str, parent: Option<&str>, offset: Vec3| {
        out.push((name(role), parent.map(name), offset));
    };
    // Hip drop, thigh and shin, and the ankle 8 cm above the floor.
    push("pelvis", None, Vec3::new(0.0, 0.0, 0.86 * leg + 0.14 * s));
    let spine_length = 0.36 * s;
    let mut parent = "pelvis".to_string();
    for k in 0..spine_count {
        let role = format!("spine{k}");
        push(&role, Some(&parent), Vec3::new(0.0, 0.01 * s, spine_length / (spine_count + 1) as f32));
        parent = role;
    }
    push("chest", Some(&parent), Vec3::new(0.0, 0.0, spine_length / (spine_count + 1) as f32));
    parent = "chest".into();
    for k in 0..neck_count {
        let role = format!("neck{k}");
        push(&role, Some(&parent), Vec3::new(0.0, -0.01 * s, 0.12 * s / neck_count as f32));
        parent = role;
    }
    push("head", Some(&parent), Vec3::new(0.0, 0.0, 0.1 * s));
    for (side, x) in [("L", 1.0f32), ("R", -1.0)] {
        let r = |role: &str| format!("{role}{side}");
        // Arms: out along ±X, turned down about Y by the arm pose.
        let arm = Quat::from_rotation_y(x * down);
        push(&r("collar"), Some("chest"), Vec3::new(x * 0.03 * s, -0.02 * s, 0.06 * s));
        push(&r("upper"), Some(&r("collar")), Vec3::new(x * 0.15 * s, 0.02 * s, 0.0));
        push(&r("fore"), Some(&r("upper")), arm * Vec3::new(x * 0.29 * s, 0.0, 0.0));
        push(&r("hand"), Some(&r("fore")), arm * Vec3::new(x * 0.26 * s, 0.0, 0.0));
        push(&r("handend"), Some(&r("hand")), arm * Vec3::new(x * 0.09 * s, 0.0, 0.0));
        push(&r("thigh"), Some("pelvis"), Vec3::new(x * 0.09 * s, 0.0, -0.06 * s));
        push(&r("shin"), Some(&r("thigh")), Vec3::new(0.0, -0.005 * leg, -0.44 * leg));
        push(&r("foot"), Some(&r("shin")), Vec3::new(0.0, 0.01 * leg, -0.42 * leg));
        push(&r("toe"), Some(&r("foot")), Vec3::new(0.0, -0.13 * s, -0.06 * s));
    }
    out
}

/// `body24` in a T-pose, the skeleton a solve lands on.
pub fn body24_t_pose() -> Skeleton {
    let name = |role: &str| {
        let side =
            |r: &str, base: &str| if r.ends_with('L') { format!("left_{base}") } else { format!("right_{base}") };
        match role.trim_end_matches(['L', 'R']) {
            "pelvis" => "pelvis".into(),
            "spine0" => "spine1".into(),
            "spine1" => "spine2".into(),
            "chest" => "spine3".into(),
            "neck0" => "neck".into(),
            "head" => "head".into(),
            "collar" => side(role, "collar"),
            "upper" => side(role, "shoulder"),
            "fore" => side(role, "elbow"),
            "hand" => side(role, "wrist"),
            "handend" => side(role, "hand"),
            "thigh" => side(role, "hip"),
            "shin" => side(role, "knee"),
            "foot" => side(role, "ankle"),
            "toe" => side(role, "foot"),
            other => other.into(),
        }
    };
    let build = Build { height_scale: 1.0, leg_scale: 1.0, arm_down_deg: 0.0, faces_plus_y: false };
    skeleton(humanoid(build, &name, 2, 1), build)
}

/// A Mixamo-named character (`mixamorig:Hips`, `LeftUpLeg`, `LeftForeArm`...), 8% taller
/// than `body24`'s layout with longer legs, with a thumb no source has.
pub fn mixamo(arms: ArmPose) -> Skeleton {
    let name = |role: &str| {
        let side = if role.ends_with('L') { "Left" } else { "Right" };
        let base = match role.trim_end_matches(['L', 'R']) {
            "pelvis" => return "mixamorig:Hips".into(),
            "spine0" => return "mixamorig:Spine".into(),
            "spine1" => return "mixamorig:Spine1".into(),
            "chest" => return "mixamorig:Spine2".into(),
            "neck0" => return "mixamorig:Neck".into(),
            "head" => return "mixamorig:Head".into(),
            "collar" => "Shoulder",
            "upper" => "Arm",
            "fore" => "ForeArm",
            "hand" => "Hand",
            "handend" => "HandMiddle1",
            "thigh" => "UpLeg",
            "shin" => "Leg",
            "foot" => "Foot",
            "toe" => "ToeBase",
            "thumb" => "HandThumb1",
            other => return other.into(),
        };
        format!("mixamorig:{side}{base}")
    };
    let build = Build {
        height_scale: 1.08,
        leg_scale: 1.05,
        arm_down_deg: if arms == ArmPose::A { 45.0 } else { 0.0 },
        faces_plus_y: false,
    };
    let mut layout = humanoid(build, &name, 2, 1);
    for side in ["L", "R"] {
        let x = if side == "L" { 1.0 } else { -1.0 };
        layout.push((
            name(&format!("thumb{side}")),
            Some(name(&format!("hand{side}"))),
            Vec3::new(x * 0.03, -0.03, -0.01),
        ));
    }
    skeleton(layout, build)
}

/// An Unreal-mannequin-named character (`root`, `pelvis`, `spine_01`..`spine_05`,
/// `thigh_l`, `calf_l`, `upperarm_l`...) in an A-pose, facing +Y, shorter than `body24`,
/// with a floor-level root and twist bones.
pub fn unreal() -> Skeleton {
    let name = |role: &str| {
        let side = if role.ends_with('L') { "l" } else { "r" };
        let base = match role.trim_end_matches(['L', 'R']) {
            "pelvis" => return "pelvis".into(),
            "chest" => return "spine_05".into(),
            "neck0" => return "neck_01".into(),
            "neck1" => return "neck_02".into(),
            "head" => return "head".into(),
            "root" => return "root".into(),
            r if r.starts_with("spine") => return format!("spine_0{}", r[5..].parse::<usize>().unwrap() + 1),
            "collar" => "clavicle",
            "upper" => "upperarm",
            "fore" => "lowerarm",
            "hand" => "hand",
            "handend" => "middle_01",
            "thigh" => "thigh",
            "shin" => "calf",
            "foot" => "foot",
            "toe" => "ball",
            "thightwist" => "thigh_twist_01",
            "uppertwist" => "upperarm_twist_01",
            other => return other.into(),
        };
        format!("{base}_{side}")
    };
    let build = Build { height_scale: 0.94, leg_scale: 0.97, arm_down_deg: 45.0, faces_plus_y: true };
    let mut layout = humanoid(build, &name, 4, 2);
    // A root on the floor under the pelvis: the pelvis keeps its height as an offset.
    let root = ("root".to_string(), None, Vec3::ZERO);
    layout[0].1 = Some("root".into());
    layout.insert(0, root);
    for side in ["L", "R"] {
        let x = if side == "L" { 1.0 } else { -1.0 };
        layout.push((
            name(&format!("thightwist{side}")),
            Some(name(&format!("thigh{side}"))),
            Vec3::new(0.0, 0.0, -0.2),
        ));
        layout.push((
            name(&format!("uppertwist{side}")),
            Some(name(&format!("upper{side}"))),
            Vec3::new(x * 0.1, 0.0, -0.1),
        ));
    }
    skeleton(layout, build)
}

/// Blender's Rigify human metarig (`spine` for the hips, `spine.001`..`spine.006` up to
/// the head, `shoulder.L`, `upper_arm.L`, `thigh.L`, `shin.L`...), arms 30 degrees down,
/// with the metarig's heel bones.
pub fn rigify_metarig() -> Skeleton {
    let name = |role: &str| {
        let side = if role.ends_with('L') { "L" } else { "R" };
        let base = match role.trim_end_matches(['L', 'R']) {
            "pelvis" => return "spine".into(),
            "spine0" => return "spine.001".into(),
            "spine1" => return "spine.002".into(),
            "chest" => return "spine.003".into(),
            "neck0" => return "spine.004".into(),
            "neck1" => return "spine.005".into(),
            "head" => return "spine.006".into(),
            "collar" => "shoulder",
            "upper" => "upper_arm",
            "fore" => "forearm",
            "hand" => "hand",
            "handend" => "palm.02",
            "thigh" => "thigh",
            "shin" => "shin",
            "foot" => "foot",
            "toe" => "toe",
            "heel" => "heel.02",
            other => return other.into(),
        };
        format!("{base}.{side}")
    };
    let build = Build { height_scale: 1.0, leg_scale: 1.0, arm_down_deg: 30.0, faces_plus_y: false };
    let mut layout = humanoid(build, &name, 2, 2);
    for side in ["L", "R"] {
        layout.push((name(&format!("heel{side}")), Some(name(&format!("foot{side}"))), Vec3::new(0.0, 0.05, -0.05)));
    }
    skeleton(layout, build)
}
