//! Skeletons (joint hierarchy with rest offsets) and motions (per-frame local
//! transforms), with forward kinematics.

use glam::{Quat, Vec3};

/// A joint of a skeleton.
#[derive(Clone, Debug, PartialEq)]
pub struct Joint {
    /// Joint name as the source names it (`LeftUpLeg`, `mixamorig:Hips`).
    pub name: String,
    /// Index of the parent joint; `None` for a root. Parents always come before children.
    pub parent: Option<usize>,
    /// Rest offset from the parent joint, in the parent's frame, in metres.
    pub offset: Vec3,
    /// Offset of the end site (the tip of a leaf bone), if the source gives one.
    pub end_site: Option<Vec3>,
}

/// A joint hierarchy in rest pose. Joints are ordered so that every parent precedes
/// its children, which lets forward kinematics run in one pass.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Skeleton {
    /// The joints, parents first.
    pub joints: Vec<Joint>,
}

/// Why a skeleton is not usable.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SkeletonError(pub String);

impl std::fmt::Display for SkeletonError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for SkeletonError {}

impl Skeleton {
    /// Number of joints.
    pub fn len(&self) -> usize {
        self.joints.len()
    }

    /// Whether the skeleton has no joints.
    pub fn is_empty(&self) -> bool {
        self.joints.is_empty()
    }

    /// Index of the joint with this name.
    pub fn index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// Checks that every parent precedes its child and names are unique.
    pub fn validate(&self) -> Result<(), SkeletonError> {
        let mut seen = std::collections::HashSet::new();
        for (i, j) in self.joints.iter().enumerate() {
            if let Some(p) = j.parent
                && p >= i
            {
                return Err(SkeletonError(format!(
                    "joint `{}` (#{i}) has parent #{p}, which does not come before it",
                    j.name
                )));
            }
            if !seen.insert(j.name.as_str()) {
                return Err(SkeletonError(format!("joint name `{}` is used twice", j.name)));
            }
        }
        Ok(())
    }

    /// World positions of the joints in rest pose.
    pub fn rest_positions(&self) -> Vec<Vec3> {
        let mut out: Vec<Vec3> = Vec::with_capacity(self.joints.len());
        for j in &self.joints {
            let p = j.parent.map_or(Vec3::ZERO, |p| out[p]);
            out.push(p + j.offset);
        }
        out
    }
}

/// Local joint transforms over time for one skeleton.
///
/// Both arrays are frame-major (`frame * joint_count + joint`). `translations` holds the
/// local translation of every joint: the root's is its position, the others' are usually
/// their rest offsets but may be animated (BVH files with six channels on every joint).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Motion {
    /// Frames per second.
    pub frame_rate: f64,
    /// Number of joints per frame.
    pub joint_count: usize,
    /// Local rotations relative to the parent (unit quaternions), frame-major.
    pub rotations: Vec<Quat>,
    /// Local translations relative to the parent, in metres, frame-major.
    pub translations: Vec<Vec3>,
}

impl Motion {
    /// A motion of `frames` frames holding the skeleton's rest pose.
    pub fn rest(skeleton: &Skeleton, frame_rate: f64, frames: usize) -> Motion {
        let n = skeleton.len();
        let translations = (0..frames).flat_map(|_| skeleton.joints.iter().map(|j| j.offset)).collect();
        Motion { frame_rate, joint_count: n, rotations: vec![Quat::IDENTITY; n * frames], translations }
    }

    /// Number of frames.
    pub fn frame_count(&self) -> usize {
        self.rotations.len().checked_div(self.joint_count).unwrap_or(0)
    }

    /// Checks that the skeleton is valid and this motion fits it (a rotation and a
    /// translation per joint per frame) at a positive frame rate: what every writer needs.
    pub fn check(&self, skeleton: &Skeleton) -> Result<(), SkeletonError> {
        skeleton.validate()?;
        let n = skeleton.len();
        if self.joint_count != n
            || self.rotations.len() != self.translations.len()
            || (n > 0 && !self.rotations.len().is_multiple_of(n))
        {
            return Err(SkeletonError(format!(
                "the motion ({} joints, {} rotations, {} translations) does not fit the {n}-joint skeleton",
                self.joint_count,
                self.rotations.len(),
                self.translations.len()
            )));
        }
        if !(self.frame_rate.is_finite() && self.frame_rate > 0.0) {
            return Err(SkeletonError(format!("the frame rate {} is not positive", self.frame_rate)));
        }
        Ok(())
    }

    /// Local rotations of one frame.
    pub fn frame_rotations(&self, frame: usize) -> &[Quat] {
        &self.rotations[frame * self.joint_count..(frame + 1) * self.joint_count]
    }

    /// Local translations of one frame.
    pub fn frame_translations(&self, frame: usize) -> &[Vec3] {
        &self.translations[frame * self.joint_count..(frame + 1) * self.joint_count]
    }

    /// The root joint's translation in one frame.
    pub fn root_translation(&self, frame: usize) -> Vec3 {
        self.translations[frame * self.joint_count]
    }

    /// Forward kinematics: world rotation and position of every joint in one frame.
    pub fn world_transforms(&self, skeleton: &Skeleton, frame: usize) -> Vec<(Quat, Vec3)> {
        let rot = self.frame_rotations(frame);
        let tr = self.frame_translations(frame);
        let mut out: Vec<(Quat, Vec3)> = Vec::with_capacity(self.joint_count);
        for (i, j) in skeleton.joints.iter().enumerate() {
            out.push(match j.parent {
                None => (rot[i], tr[i]),
                Some(p) => {
                    let (pr, pp) = out[p];
                    (pr * rot[i], pp + pr * tr[i])
                }
            });
        }
        out
    }

    /// World positions of every joint in one frame.
    pub fn world_positions(&self, skeleton: &Skeleton, frame: usize) -> Vec<Vec3> {
        self.world_transforms(skeleton, frame).into_iter().map(|(_, p)| p).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f32::consts::FRAC_PI_2;

    fn chain() -> Skeleton {
        Skeleton {
            joints: vec![
                Joint { name: "root".into(), parent: None, offset: Vec3::ZERO, end_site: None },
                Joint { name: "a".into(), parent: Some(0), offset: Vec3::X, end_site: None },
                Joint { name: "b".into(), parent: Some(1), offset: Vec3::X, end_site: Some(Vec3::X) },
            ],
        }
    }

    #[test]
    fn forward_kinematics_composes_parent_rotations() {
        let s = chain();
        s.validate().unwrap();
        let mut m = Motion::rest(&s, 30.0, 1);
        m.translations[0] = Vec3::new(0.0, 0.0, 1.0);
        m.rotations[1] = Quat::from_rotation_z(FRAC_PI_2); // a turns 90° about Z
        let p = m.world_positions(&s, 0);
        assert!((p[1] - Vec3::new(1.0, 0.0, 1.0)).length() < 1e-6);
        // b is offset +X in a's frame, which is rotated to +Y.
        assert!((p[2] - Vec3::new(1.0, 1.0, 1.0)).length() < 1e-6);
        assert_eq!(s.rest_positions()[2], Vec3::new(2.0, 0.0, 0.0));
    }

    #[test]
    fn validation_rejects_children_before_parents() {
        let mut s = chain();
        s.joints[1].parent = Some(2);
        assert!(s.validate().is_err());
    }
}
