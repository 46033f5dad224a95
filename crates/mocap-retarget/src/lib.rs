/*!
Retargeting: a motion of one skeleton (a solve on `body24`, or any BVH, FBX, glTF or AMC
animation) onto another, the animator's own character, keeping the character's bone
lengths, names, hierarchy and rest pose. No file I/O: it works on `mocap-core`'s
[`Skeleton`] and [`Motion`], and the formats crate reads and writes them.

# How
1. **Parts by name and tree** ([`anatomy`]): each skeleton's limbs are found by the
   names of the common conventions (HumanIK and Mixamo, Unreal, Rigify, Character
   Creator, Daz, Biped, CMU/Acclaim, SMPL, `body24`), its trunk from where the limbs meet;
   a map file names the joints of anything else.
2. **Joints paired** ([`pairing`]): part with part, chains of different lengths (five
   Unreal spine bones against `body24`'s three) by their place along the chain. Target
   joints with nothing to follow (twist bones, fingers, props) keep their rest pose
   relative to their parents and are listed.
3. **Rest poses aligned**: each mapped bone's rest direction is turned onto the source's
   once (the pelvis and chest as whole frames, from the trunk and the line between the
   hips or shoulders), so an A-pose character gets the same motion as a T-pose one.
4. **World rotations carried**, frame by frame, each bone swung onto the source bone's
   world direction; the pelvis travels as far as the source's, scaled by leg length.
5. **Feet pinned**: where a source foot stands (slow and low), the target's stands at
   its mean place over the stand, reached by two-bone IK on the leg, blended in and out.

Only rotations and the root's position are set, so no bone length of the target changes.
The travel goes on the skeleton's root: the pelvis itself, or a root above it (Unreal's
`root`), which then carries the pelvis with its rotation at rest.

The target's rest pose is its skeleton's zero-rotation pose: offsets world-aligned, as
[`rest_pose_of`] makes one from any posed frame (an FBX or glTF character, whose rest
rotations the readers fold into the motion). Lengths in metres, Z up, as everywhere.

# Example
```
use mocap_core::Motion;
use mocap_retarget::{retarget, rigs, Options};

let source = rigs::body24_t_pose();
let motion = Motion::rest(&source, 30.0, 10);
let target = rigs::mixamo(rigs::ArmPose::A);
let out = retarget(&source, &motion, &target, &Options::default()).unwrap();
assert_eq!(out.motion.frame_count(), 10);
// The thumbs follow nothing in body24.
assert_eq!(out.unmapped, ["mixamorig:LeftHandThumb1", "mixamorig:RightHandThumb1"]);
```
*/
#![deny(missing_docs)]

pub mod anatomy;
mod feet;
pub mod pairing;
pub mod quality;
pub mod rigs;
mod transfer;

pub use anatomy::{Anatomy, AnatomyError};
pub use pairing::Pairing;
pub use quality::Quality;

use glam::Vec3;
use mocap_core::{Joint, Motion, Skeleton};
use std::collections::HashMap;

/// Why a motion cannot be retargeted.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The source's parts cannot be told.
    #[error("source skeleton: {0}")]
    Source(AnatomyError),
    /// The target's parts cannot be told.
    #[error("target skeleton: {0}")]
    Target(AnatomyError),
    /// A skeleton or motion that is not usable.
    #[error("{0}")]
    Invalid(String),
}

/// How to retarget.
#[derive(Clone, Debug)]
pub struct Options {
    /// Source joint name to `body24` part, for joints the names do not tell.
    pub source_map: HashMap<String, String>,
    /// Target joint name to `body24` part, likewise.
    pub target_map: HashMap<String, String>,
    /// Pin the target's feet where the source's stand.
    pub pin_feet: bool,
}

impl Default for Options {
    fn default() -> Options {
        Options { source_map: HashMap::new(), target_map: HashMap::new(), pin_feet: true }
    }
}

/// A retargeted motion and what was done to make it.
#[derive(Clone, Debug)]
pub struct Retargeted {
    /// The motion, on the target skeleton as given (same joints, same order).
    pub motion: Motion,
    /// Per target joint: its name, the part it was taken as and the source joint it
    /// follows (`None`: it keeps its rest pose).
    pub table: Vec<(String, Option<String>, Option<String>)>,
    /// Target joints that follow nothing (twist bones, fingers, props).
    pub unmapped: Vec<String>,
    /// How far the root travels against the source's: target leg length over source's.
    pub scale: f32,
    /// Per leg (left, right), the source frames where that foot stands (found whether or
    /// not the feet were pinned).
    pub contacts: [Vec<bool>; 2],
    /// The pairing, for measuring the result ([`Quality::measure`]).
    pub pairing: Pairing,
}

/// Retargets `motion` of `source` onto `target` (both in their zero-rotation rest poses;
/// see the [crate docs](crate)).
pub fn retarget(source: &Skeleton, motion: &Motion, target: &Skeleton, options: &Options) -> Result<Retargeted, Error> {
    motion.check(source).map_err(|e| Error::Invalid(format!("source: {e}")))?;
    target.validate().map_err(|e| Error::Invalid(format!("target: {e}")))?;
    let source_parts = Anatomy::find(source, &options.source_map).map_err(Error::Source)?;
    let target_parts = Anatomy::find(target, &options.target_map).map_err(Error::Target)?;
    let source_rest = source.rest_positions();
    let target_rest = target.rest_positions();
    let pairing = Pairing::new(&target_parts, &source_parts, &target_rest, &source_rest);
    let leg_length = |rest: &[Vec3], legs: [[usize; 3]; 2]| {
        legs.iter().map(|[t, s, f]| rest[*t].distance(rest[*s]) + rest[*s].distance(rest[*f])).sum::<f32>() / 2.0
    };
    let (target_legs, source_legs) = (pairing.legs.map(|l| l.0), pairing.legs.map(|l| l.1));
    let source_leg = leg_length(&source_rest, source_legs);
    if source_leg.is_nan() || source_leg <= 0.0 {
        return Err(Error::Invalid("source: the legs have no length".into()));
    }
    let scale = leg_length(&target_rest, target_legs) / source_leg;
    let transfer = transfer::Transfer::new(&pairing, target, &source_rest, scale);
    let (motion, contacts) = transfer::run(&transfer, source, motion, options.pin_feet);
    let table = target
        .joints
        .iter()
        .enumerate()
        .map(|(j, joint)| {
            (joint.name.clone(), pairing.part[j].clone(), pairing.source_of[j].map(|s| source.joints[s].name.clone()))
        })
        .collect::<Vec<_>>();
    let unmapped = table.iter().filter(|(_, _, s)| s.is_none()).map(|(n, _, _)| n.clone()).collect();
    Ok(Retargeted { motion, table, unmapped, scale, contacts, pairing })
}

/// The skeleton posed as frame `frame` of `motion` holds it, as a zero-rotation rest pose:
/// every offset the world vector from its parent, every end site turned likewise. This is
/// how a character read with its rest rotations in the motion (FBX, glTF) becomes a
/// target whose rest pose is the one the file shows.
pub fn rest_pose_of(skeleton: &Skeleton, motion: &Motion, frame: usize) -> Skeleton {
    let world = motion.world_transforms(skeleton, frame);
    Skeleton {
        joints: skeleton
            .joints
            .iter()
            .enumerate()
            .map(|(j, joint)| Joint {
                name: joint.name.clone(),
                parent: joint.parent,
                offset: match joint.parent {
                    Some(p) => world[j].1 - world[p].1,
                    None => world[j].1,
                },
                end_site: joint.end_site.map(|e| world[j].0 * e),
            })
            .collect(),
    }
}

/// [`retarget`] onto a character given as a DCC holds it: `target`'s offsets are each
/// joint's rest translation in its parent's rest frame, and `rest_rotations` each joint's
/// rest rotation relative to its parent (a Maya joint orient, a Blender bone's rest
/// matrix). The motion returned plays on `target` as given: each rotation is the joint's
/// full local rotation in the character's own frames, rest rotation included (a joint
/// that follows nothing keeps exactly its rest rotation), and each translation its rest
/// translation but the root's, which travels.
pub fn retarget_framed(
    source: &Skeleton,
    motion: &Motion,
    target: &Skeleton,
    rest_rotations: &[glam::Quat],
    options: &Options,
) -> Result<(Motion, Retargeted), Error> {
    let n = target.len();
    if rest_rotations.len() != n {
        return Err(Error::Invalid(format!("{} rest rotations for {n} joints", rest_rotations.len())));
    }
    target.validate().map_err(|e| Error::Invalid(format!("target: {e}")))?;
    let rest = Motion {
        frame_rate: 1.0,
        joint_count: n,
        rotations: rest_rotations.iter().map(|q| q.normalize()).collect(),
        translations: target.joints.iter().map(|j| j.offset).collect(),
    };
    let rest_world = rest.world_transforms(target, 0);
    let aligned = rest_pose_of(target, &rest, 0);
    let out = retarget(source, motion, &aligned, options)?;
    let frames = out.motion.frame_count();
    let mut rotations = Vec::with_capacity(n * frames);
    let mut translations = Vec::with_capacity(n * frames);
    for f in 0..frames {
        let world = out.motion.world_transforms(&aligned, f);
        // The character's own world rotation: the aligned one after its rest orientation.
        let own: Vec<glam::Quat> = world.iter().zip(&rest_world).map(|(w, r)| (w.0 * r.0).normalize()).collect();
        for (j, joint) in target.joints.iter().enumerate() {
            match joint.parent {
                None => {
                    rotations.push(own[j]);
                    translations.push(world[j].1);
                }
                Some(p) => {
                    rotations.push((own[p].inverse() * own[j]).normalize());
                    translations.push(joint.offset);
                }
            }
        }
    }
    let framed = Motion { frame_rate: out.motion.frame_rate, joint_count: n, rotations, translations };
    Ok((framed, out))
}
