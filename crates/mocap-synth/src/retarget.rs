/*!
Retargeting a source motion onto a rig through a [`JointMap`], and left-right mirroring.

# What [`retarget`] keeps
Each rig joint `j` follows a point `s(j)` of the source skeleton (a source joint, or a
point fixed to one: see [`crate::rig`]). The result is a per-take skeleton with the
rig's joints and the *source subject's* proportions (or, when the map's
[`BoneLengths`] says so, the rig template's bone lengths scaled to the source's stature,
in the source's directions: then the rotations below are kept and positions are not), and
a motion for it that plain forward kinematics ([`mocap_core::Motion::world_transforms`])
plays back with

- every rig joint at the world position of its source point, every frame (exactly, up
  to float rounding, when the map is *rigid*: see below), and
- every rig joint's world orientation the source's, relative to the rest poses.

# The math
A skeleton's rest pose is its zero-rotation pose, so rest world orientations are the
identity for source and output alike, and offsets are world-aligned in the rest pose.
The output's rest pose is the rig's (a T-pose facing -Y) with the source's bone lengths,
so that marker offsets expressed in a joint's rest frame mean the same thing whatever
source a take came from (the Acclaim rest pose has its legs spread by 20°, the Daz one
not). The constant *rest alignment* `A_j` of each joint takes the rig's rest frame to the
source's:

- a joint with one child `c`: `A_j = arc(A_parent · b_c → v_c) · A_parent`, where `b_c` is
  the rig's rest offset of `c`, `v_c` the source rest vector between the two mapped
  points and `arc` the shortest rotation between two directions (it swings the bone,
  keeping the parent's twist);
- the root, branching joints and leaves: `A_j = A_parent` (identity at the root).

The output offsets are `o_c = A_j⁻¹ · v_c` (for one child: the rig's direction at the
source's length). Per frame, with `W_s` the source world rotations and `p(j)` the world
positions of the mapped points,

```text
W_j = W_s(orientation source of j) · A_j          (= W_s · R_s,rest⁻¹ · R_t,rest)
local rotation  = W_parent⁻¹ · W_j,  local translation = o_j,  root translation = p(root)
```

so `W_parent · o_c = W_s · v_c = p(c) - p(parent)` whenever the source carries the point
of `c` rigidly in the frame of the parent's orientation source. For a joint with one
child that is not carried rigidly, `W_j` is additionally swung by the shortest rotation
taking `W_j · o_c` onto `p(c) - p(j)`, which keeps positions exact as long as the source
keeps that distance constant. The shipped maps are rigid (each rig bone spans one
rotating source joint) but for the Acclaim elbow, which takes the forearm twist of
`lwrist` whose axis is a hair off the bone: it is swung by under 0.1°. Local rotations are kept in one quaternion hemisphere from frame
to frame.

# Mirroring
[`mirror`] reflects a rig-shaped take across the rig's sagittal plane `x = 0` (the rig
faces -Y with its left at +X) and swaps `left_*`/`right_*` joints: positions `p' = X·p`
with `X = diag(-1, 1, 1)`, rotations `R' = X·R·X` (for a quaternion `(x, y, z, w)`:
`(x, -y, -z, w)`). Both skeleton offsets and motion change, since a body with unequal
sides mirrors into one with the sides exchanged.
*/

use crate::generate::{leg_height, stature};
use crate::rig::{BoneLengths, JointMap, Rig, RigError};
use mocap_core::{Joint, Motion, Quat, Skeleton, Vec3};
use rayon::prelude::*;

/// Why a take cannot be retargeted or mirrored.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RetargetError {
    /// The joint map does not fit the rig or the source skeleton.
    #[error(transparent)]
    Map(#[from] RigError),
    /// The source skeleton is not a valid hierarchy.
    #[error("source skeleton: {0}")]
    Skeleton(String),
    /// A motion whose arrays do not make whole frames of the skeleton's joints.
    #[error(
        "the motion does not fit the skeleton: {motion} joints per frame, {rotations} rotations and {translations} translations, for {skeleton} joints"
    )]
    MotionShape {
        /// Joints per frame in the motion.
        motion: usize,
        /// Rotations held.
        rotations: usize,
        /// Translations held.
        translations: usize,
        /// Joints in the skeleton.
        skeleton: usize,
    },
    /// A skeleton that does not have the rig's joints in the rig's order.
    #[error("the skeleton does not have rig `{0}`'s joints in its order (retarget it first)")]
    NotRig(String),
}

/// Retargets `motion` (of `source`) onto `target` through `map`, returning the per-take
/// skeleton (rig joints, source proportions, rig rest pose) and its motion; see the
/// [module docs](self) for what is kept and how.
pub fn retarget(
    source: &Skeleton,
    motion: &Motion,
    map: &JointMap,
    target: &Rig,
) -> Result<(Skeleton, Motion), RetargetError> {
    source.validate().map_err(|e| RetargetError::Skeleton(e.0))?;
    check_count(source, motion)?;
    let entries = map.resolve(source, target)?;
    let rig = target.joints();
    let n = rig.len();
    let mut children = vec![Vec::new(); n];
    for (j, rj) in rig.iter().enumerate() {
        if let Some(p) = rj.parent {
            children[p].push(j);
        }
    }
    let src_rest = source.rest_positions();
    let rest_point: Vec<Vec3> = entries.iter().map(|e| src_rest[e.joint] + e.point).collect();

    // Rest alignments A_j (rig rest frame -> source rest frame) and output offsets.
    let mut align = vec![Quat::IDENTITY; n];
    for j in 0..n {
        let parent = rig[j].parent.map_or(Quat::IDENTITY, |p| align[p]);
        align[j] = match children[j].as_slice() {
            [c] => {
                let b = parent * rig[*c].offset;
                let v = rest_point[*c] - rest_point[j];
                match (b.try_normalize(), v.try_normalize()) {
                    (Some(b), Some(v)) => (arc(b, v) * parent).normalize(),
                    _ => parent,
                }
            }
            _ => parent,
        };
    }
    let mut offsets: Vec<Vec3> = (0..n)
        .map(|j| match rig[j].parent {
            None => rest_point[j],
            Some(p) => align[p].inverse() * (rest_point[j] - rest_point[p]),
        })
        .collect();
    let build = |offsets: &[Vec3], end_scale: &dyn Fn(usize) -> f32| Skeleton {
        joints: rig
            .iter()
            .enumerate()
            .map(|(j, rj)| Joint {
                name: rj.name.clone(),
                parent: rj.parent,
                offset: offsets[j],
                end_site: rj.end.map(|end| end * end_scale(j)),
            })
            .collect(),
    };
    // The rig's end site scaled like the bone leading to it.
    let source_end = |j: usize| {
        let rig_len = rig[j].offset.length();
        if rig_len > 0.0 { offsets[j].length() / rig_len } else { 1.0 }
    };
    let mut skeleton = build(&offsets, &source_end);
    // Rig lengths: the template's bones in the source's directions, scaled to the source's
    // stature; the root (and its path) by the legs' change, so the feet stay on the floor.
    let mut root_scale = 1.0;
    if map.lengths == BoneLengths::Rig {
        let size = stature(&skeleton, target) / stature(&target.skeleton(), target);
        let before = leg_height(&skeleton);
        for j in 1..n {
            let along = offsets[j].try_normalize().unwrap_or_else(|| rig[j].offset.normalize_or_zero());
            offsets[j] = along * rig[j].offset.length() * size;
        }
        skeleton = build(&offsets, &|_| size);
        root_scale = leg_height(&skeleton) / before;
        if !(root_scale.is_finite() && root_scale > 0.0) {
            root_scale = 1.0;
        }
        offsets[0] *= root_scale;
        skeleton.joints[0].offset = offsets[0];
    }

    // Per frame: world rotations of the rig joints, then local ones, and the root position.
    let frames: Vec<(Vec<Quat>, Vec3)> = (0..motion.frame_count())
        .into_par_iter()
        .map(|f| {
            let world = motion.world_transforms(source, f);
            let point: Vec<Vec3> = entries.iter().map(|e| world[e.joint].1 + world[e.joint].0 * e.point).collect();
            let mut rot: Vec<Quat> = Vec::with_capacity(n);
            for j in 0..n {
                let mut w = world[entries[j].orientation].0 * align[j];
                if let [c] = children[j].as_slice() {
                    let have = w * offsets[*c];
                    let want = point[*c] - point[j];
                    if let (Some(have), Some(want)) = (have.try_normalize(), want.try_normalize()) {
                        w = arc(have, want) * w;
                    }
                }
                rot.push(w.normalize());
            }
            let local = (0..n).map(|j| rig[j].parent.map_or(rot[j], |p| (rot[p].inverse() * rot[j]).normalize()));
            (local.collect(), point[0])
        })
        .collect();

    let mut rotations: Vec<Quat> = Vec::with_capacity(n * frames.len());
    let mut translations = Vec::with_capacity(n * frames.len());
    for (local, root) in &frames {
        for (j, &q) in local.iter().enumerate() {
            // Same hemisphere as the previous frame, so the quaternions are continuous.
            let flip = rotations.len() >= n && rotations[rotations.len() - n].dot(q) < 0.0;
            rotations.push(if flip { -q } else { q });
            translations.push(if j == 0 { *root * root_scale } else { offsets[j] });
        }
    }
    Ok((skeleton, Motion { frame_rate: motion.frame_rate, joint_count: n, rotations, translations }))
}

/// Mirrors a take of `rig`'s skeleton (as [`retarget`] makes it) across the rig's sagittal
/// plane `x = 0`, swapping left and right joints; returns the mirrored skeleton and motion.
/// Mirroring twice gives the take back.
pub fn mirror(skeleton: &Skeleton, motion: &Motion, rig: &Rig) -> Result<(Skeleton, Motion), RetargetError> {
    if !rig.matches(skeleton) {
        return Err(RetargetError::NotRig(rig.name().to_string()));
    }
    check_count(skeleton, motion)?;
    let n = skeleton.len();
    let reflect = |v: Vec3| Vec3::new(-v.x, v.y, v.z);
    let reflect_rotation = |q: Quat| Quat::from_xyzw(q.x, -q.y, -q.z, q.w);
    let mirrored = Skeleton {
        joints: (0..n)
            .map(|j| {
                let m = &skeleton.joints[rig.mirror_of(j)];
                Joint {
                    name: skeleton.joints[j].name.clone(),
                    parent: skeleton.joints[j].parent,
                    offset: reflect(m.offset),
                    end_site: m.end_site.map(reflect),
                }
            })
            .collect(),
    };
    let source = |i: usize| i / n * n + rig.mirror_of(i % n);
    let rotations = (0..motion.rotations.len()).map(|i| reflect_rotation(motion.rotations[source(i)])).collect();
    let translations = (0..motion.translations.len()).map(|i| reflect(motion.translations[source(i)])).collect();
    Ok((mirrored, Motion { frame_rate: motion.frame_rate, joint_count: n, rotations, translations }))
}

/// The shortest rotation taking unit vector `from` to unit vector `to`. Glam's
/// `from_rotation_arc` returns the identity below about 0.08°, which would leave up to
/// half a millimetre of error on a 40 cm bone.
fn arc(from: Vec3, to: Vec3) -> Quat {
    let w = 1.0 + from.dot(to);
    if w < 1e-6 {
        return Quat::from_rotation_arc(from, to); // opposite directions: any half turn
    }
    let axis = from.cross(to);
    Quat::from_xyzw(axis.x, axis.y, axis.z, w).normalize()
}

fn check_count(skeleton: &Skeleton, motion: &Motion) -> Result<(), RetargetError> {
    let ok = motion.joint_count == skeleton.len()
        && motion.rotations.len() == motion.translations.len()
        && motion.rotations.len().is_multiple_of(skeleton.len().max(1));
    if ok {
        Ok(())
    } else {
        Err(RetargetError::MotionShape {
            motion: motion.joint_count,
            rotations: motion.rotations.len(),
            translations: motion.translations.len(),
            skeleton: skeleton.len(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Maps body24 onto itself, but spine2 follows spine1.
    fn skipping_map(rig: &Rig) -> JointMap {
        let entries: Vec<String> = rig
            .joints()
            .iter()
            .map(|j| {
                let source = if j.name == "spine2" { "spine1" } else { &j.name };
                format!(r#"{{"target": "{}", "source": "{source}"}}"#, j.name)
            })
            .collect();
        JointMap::from_json(&format!(r#"{{"name": "skip", "rig": "body24", "joints": [{}]}}"#, entries.join(",")))
            .unwrap()
    }

    fn wiggle(skeleton: &Skeleton, frames: usize) -> Motion {
        let mut m = Motion::rest(skeleton, 30.0, frames);
        for f in 0..frames {
            for j in 0..skeleton.len() {
                let t = f as f32 * 0.1 + j as f32;
                m.rotations[f * skeleton.len() + j] =
                    Quat::from_euler(glam::EulerRot::ZXY, 0.4 * t.sin(), 0.3 * (1.3 * t).cos(), 0.2 * (0.7 * t).sin());
            }
            m.translations[f * skeleton.len()] = Vec3::new(0.01 * f as f32, 0.5, 0.9);
        }
        m
    }

    #[test]
    fn identity_map_reproduces_the_rig() {
        let rig = Rig::body24();
        let s = rig.skeleton();
        let motion = wiggle(&s, 20);
        let entries: Vec<String> =
            rig.joints().iter().map(|j| format!(r#"{{"target": "{0}", "source": "{0}"}}"#, j.name)).collect();
        let map =
            JointMap::from_json(&format!(r#"{{"name": "id", "rig": "body24", "joints": [{}]}}"#, entries.join(",")))
                .unwrap();
        let (out, m) = retarget(&s, &motion, &map, &rig).unwrap();
        for (a, b) in out.joints.iter().zip(&s.joints) {
            assert!((a.offset - b.offset).length() < 1e-6, "{}", a.name);
        }
        for (a, b) in m.rotations.iter().zip(&motion.rotations) {
            assert!(a.dot(*b).abs() > 1.0 - 1e-6);
        }
    }

    #[test]
    fn a_skipped_joint_is_placed_by_the_swing_correction() {
        // A source whose spine2 sits on spine1 and rotates (like Acclaim's lowerback on
        // the root): with spine2 following spine1, spine3 stays at a fixed distance from
        // spine1 but turns with the source spine2, which the map does not follow.
        let rig = Rig::body24();
        let mut s = rig.skeleton();
        s.joints[6].offset = Vec3::ZERO;
        let motion = wiggle(&s, 10);
        let (out, m) = retarget(&s, &motion, &skipping_map(&rig), &rig).unwrap();
        assert_eq!(out.joints[6].offset, Vec3::ZERO);
        for f in 0..10 {
            let want = motion.world_positions(&s, f);
            let got = m.world_positions(&out, f);
            for j in 0..24 {
                assert!((want[j] - got[j]).length() < 1e-5, "frame {f} joint {}", rig.joints()[j].name);
            }
        }
    }

    #[test]
    fn mirror_needs_the_rig_skeleton() {
        let rig = Rig::body24();
        let mut s = rig.skeleton();
        s.joints[1].name = "hip".into();
        let m = Motion::rest(&s, 30.0, 1);
        let e = mirror(&s, &m, &rig).unwrap_err().to_string();
        assert_eq!(e, "the skeleton does not have rig `body24`'s joints in its order (retarget it first)");
        let mut short = Motion::rest(&rig.skeleton(), 30.0, 2);
        short.rotations.pop();
        let e = retarget(&rig.skeleton(), &short, &JointMap::acclaim(), &rig).unwrap_err().to_string();
        assert_eq!(
            e,
            "the motion does not fit the skeleton: 24 joints per frame, 47 rotations and 48 translations, for 24 joints"
        );
    }
}
