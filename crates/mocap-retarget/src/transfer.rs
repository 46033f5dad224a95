//! The transfer: rest alignments, world rotations carried frame by frame, the root
//! scaled, feet pinned.

use crate::feet;
use crate::pairing::Pairing;
use glam::{Mat3, Quat, Vec3};
use mocap_core::{Motion, Skeleton};
use rayon::prelude::*;

/// The rotation taking the frame of (`primary`, `secondary`) in the target's rest pose
/// onto the one they make in the source's: `primary` exactly, `secondary` as near as the
/// two allow. `None` when a pair is degenerate.
fn frame_alignment(target: (Vec3, Vec3), source: (Vec3, Vec3)) -> Option<Quat> {
    let frame = |(p, s): (Vec3, Vec3)| {
        let x = p.try_normalize()?;
        let z = x.cross(s).try_normalize()?;
        Some(Mat3::from_cols(x, z.cross(x), z))
    };
    let (t, s) = (frame(target)?, frame(source)?);
    Some(Quat::from_mat3(&(s * t.transpose())).normalize())
}

fn arc(from: Vec3, to: Vec3) -> Quat {
    match (from.try_normalize(), to.try_normalize()) {
        (Some(a), Some(b)) => Quat::from_rotation_arc(a, b),
        _ => Quat::IDENTITY,
    }
}

/// Per target joint, the constant rotation `A` with `A · (target rest bone) = (source rest
/// bone)`: the pelvis and chest from their bone up the trunk and the line between the
/// hips (shoulders); a joint that starts a bone by the shortest turn from its nearest
/// mapped ancestor's; any other mapped joint as that ancestor.
pub(crate) fn alignments(pairing: &Pairing, target: &Skeleton, source_rest: &[Vec3]) -> Vec<Quat> {
    let target_rest = target.rest_positions();
    let mut align = vec![Quat::IDENTITY; target.len()];
    let vec_t = |(a, b): (usize, usize)| target_rest[b] - target_rest[a];
    let vec_s = |(a, b): (usize, usize)| source_rest[b] - source_rest[a];
    let across = |pair: [(usize, usize); 2]| {
        (target_rest[pair[0].0] - target_rest[pair[1].0], source_rest[pair[0].1] - source_rest[pair[1].1])
    };
    let thighs = [0, 1].map(|s| (pairing.legs[s].0[0], pairing.legs[s].1[0]));
    for j in 0..target.len() {
        let Some(_) = pairing.source_of[j] else { continue };
        let mut ancestor = target.joints[j].parent;
        while let Some(a) = ancestor {
            if pairing.source_of[a].is_some() {
                break;
            }
            ancestor = target.joints[a].parent;
        }
        let inherited = ancestor.map_or(Quat::IDENTITY, |a| align[a]);
        let branch = if j == pairing.pelvis.0 {
            Some(across(thighs))
        } else if j == pairing.chest.0 {
            Some(across(pairing.upper_arms))
        } else {
            None
        };
        align[j] = match (pairing.bone_from(j), branch) {
            (Some(bone), Some((t_across, s_across))) => {
                frame_alignment((vec_t(bone.target), t_across), (vec_s(bone.source), s_across)).unwrap_or(inherited)
            }
            (Some(bone), None) => (arc(inherited * vec_t(bone.target), vec_s(bone.source)) * inherited).normalize(),
            (None, _) => inherited,
        };
    }
    align
}

/// What one frame of the transfer gives: every target joint's world rotation and position.
pub(crate) struct Pose {
    pub rotations: Vec<Quat>,
    pub positions: Vec<Vec3>,
}

/// The fixed parts of a transfer.
pub(crate) struct Transfer<'a> {
    pairing: &'a Pairing,
    target: &'a Skeleton,
    align: Vec<Quat>,
    /// Per target joint that starts an aimed bone: the bone's source joints and its target
    /// rest vector.
    aim: Vec<Option<(usize, usize, Vec3)>>,
    /// Target leg length over the source's: how far the root travels.
    scale: f32,
    /// The root above the target's pelvis (the pelvis itself when it is a root), and the
    /// pelvis's rest place from it. The travel goes on that root, the joints between
    /// staying at rest: every importer plays a root's translation, while one under a
    /// parent may be dropped (Blender's FBX importer connects a bone to a one-child parent
    /// and ignores its location).
    root: (usize, Vec3),
}

impl<'a> Transfer<'a> {
    pub fn new(pairing: &'a Pairing, target: &'a Skeleton, source_rest: &[Vec3], scale: f32) -> Transfer<'a> {
        let align = alignments(pairing, target, source_rest);
        let aim = (0..target.len())
            .map(|j| pairing.bone_from(j).map(|b| (b.source.0, b.source.1, target.rest_vector(b.target.0, b.target.1))))
            .collect();
        let pelvis = pairing.pelvis.0;
        let mut root = pelvis;
        while let Some(p) = target.joints[root].parent {
            root = p;
        }
        let root = (root, target.rest_vector(root, pelvis));
        Transfer { pairing, target, align, aim, scale, root }
    }

    /// One frame from the source's world transforms: mapped joints turned as their source
    /// joints (each bone swung onto the source bone's direction, so a source that carries
    /// a bone through joints the target lacks still points it right), the rest kept as
    /// they rest relative to their parents, the pelvis at the source's scaled position
    /// (carried there by the root above it), and each leg with a pin reaching for it.
    pub fn pose(&self, source: &[(Quat, Vec3)], pins: [Option<(Vec3, f32)>; 2]) -> Pose {
        let mut driven: Vec<Option<Quat>> = self
            .pairing
            .source_of
            .iter()
            .zip(&self.align)
            .zip(&self.aim)
            .map(|((s, align), aim)| {
                let mut w = source[(*s)?].0 * *align;
                if let Some((a, b, rest)) = *aim {
                    w = arc(w * rest, source[b].1 - source[a].1) * w;
                }
                Some(w.normalize())
            })
            .collect();
        let root = source[self.pairing.pelvis.1].1 * self.scale - self.root.1;
        let mut pose = self.forward(&driven, root);
        if pins.iter().all(Option::is_none) {
            return pose;
        }
        for (side, pin) in pins.iter().enumerate() {
            let Some((goal, weight)) = *pin else { continue };
            let [thigh, shin, foot] = self.pairing.legs[side].0;
            let at = pose.positions[foot];
            let (turn_thigh, turn_shin) =
                feet::two_bone(pose.positions[thigh], pose.positions[shin], at, at.lerp(goal, weight));
            driven[thigh] = Some((turn_thigh * pose.rotations[thigh]).normalize());
            driven[shin] = Some((turn_shin * turn_thigh * pose.rotations[shin]).normalize());
            // The foot keeps its world rotation.
            driven[foot] = Some(pose.rotations[foot]);
        }
        pose = self.forward(&driven, root);
        pose
    }

    /// Forward kinematics of the target with the driven joints' world rotations given and
    /// the others at rest relative to their parents, the pelvis's root at `root`.
    fn forward(&self, driven: &[Option<Quat>], root: Vec3) -> Pose {
        let n = self.target.len();
        let mut rotations: Vec<Quat> = Vec::with_capacity(n);
        let mut positions: Vec<Vec3> = Vec::with_capacity(n);
        for (j, joint) in self.target.joints.iter().enumerate() {
            let (parent_rotation, parent_position) =
                joint.parent.map_or((Quat::IDENTITY, Vec3::ZERO), |p| (rotations[p], positions[p]));
            rotations.push(driven[j].unwrap_or(parent_rotation));
            positions.push(if j == self.root.0 { root } else { parent_position + parent_rotation * joint.offset });
        }
        Pose { rotations, positions }
    }

    /// Appends a pose's local rotations and translations, as a [`Motion`] frame holds them.
    fn push_locals(&self, pose: &Pose, rotations: &mut Vec<Quat>, translations: &mut Vec<Vec3>) {
        for (j, joint) in self.target.joints.iter().enumerate() {
            let (q, t) = match joint.parent {
                None => (pose.rotations[j], pose.positions[j]),
                Some(p) => ((pose.rotations[p].inverse() * pose.rotations[j]).normalize(), joint.offset),
            };
            rotations.push(q);
            translations.push(t);
        }
    }
}

/// Frames per parallel chunk of a pass.
const CHUNK: usize = 1024;

/// Runs the transfer over every frame of `motion` (of `source`), pinning the target's feet
/// where `pin_feet`: the target's motion, and per leg the source's contact frames (found
/// either way). The
/// source's forward kinematics is redone in each pass rather than kept, so an hour-long
/// take costs no more memory than its output.
pub(crate) fn run(transfer: &Transfer, source: &Skeleton, motion: &Motion, pin_feet: bool) -> (Motion, [Vec<bool>; 2]) {
    let frames = motion.frame_count();
    let legs = transfer.pairing.legs;
    let no_pins = vec![None; frames];
    let mut pins = [no_pins.clone(), no_pins];
    // Contacts are found either way: they are what foot slide is measured over.
    let tracks: Vec<[Vec3; 4]> = (0..frames)
        .into_par_iter()
        .with_min_len(CHUNK)
        .map(|f| {
            let world = motion.world_transforms(source, f);
            let target = transfer.pose(&world, [None, None]);
            [
                world[legs[0].1[2]].1,
                world[legs[1].1[2]].1,
                target.positions[legs[0].0[2]],
                target.positions[legs[1].0[2]],
            ]
        })
        .collect();
    let contacts = [0, 1].map(|side| {
        let track: Vec<Vec3> = tracks.iter().map(|t| t[side]).collect();
        feet::contacts(&track, motion.frame_rate)
    });
    if pin_feet {
        for side in 0..2 {
            let target_track: Vec<Vec3> = tracks.iter().map(|t| t[2 + side]).collect();
            pins[side] = feet::pins(&contacts[side], &target_track, motion.frame_rate);
        }
    }
    let n = transfer.target.len();
    let chunks: Vec<(Vec<Quat>, Vec<Vec3>)> = (0..frames.div_ceil(CHUNK))
        .into_par_iter()
        .map(|c| {
            let range = c * CHUNK..((c + 1) * CHUNK).min(frames);
            let mut rotations = Vec::with_capacity(n * range.len());
            let mut translations = Vec::with_capacity(n * range.len());
            for f in range {
                let world = motion.world_transforms(source, f);
                let pose = transfer.pose(&world, [pins[0][f], pins[1][f]]);
                transfer.push_locals(&pose, &mut rotations, &mut translations);
            }
            (rotations, translations)
        })
        .collect();
    let mut rotations: Vec<Quat> = Vec::with_capacity(n * frames);
    let mut translations = Vec::with_capacity(n * frames);
    for (r, t) in chunks {
        rotations.extend(r);
        translations.extend(t);
    }
    // Same hemisphere as the previous frame, so the quaternions are continuous.
    for i in n..rotations.len() {
        if rotations[i - n].dot(rotations[i]) < 0.0 {
            rotations[i] = -rotations[i];
        }
    }
    (Motion { frame_rate: motion.frame_rate, joint_count: n, rotations, translations }, contacts)
}

/// Rest vectors between two joints of a skeleton.
pub(crate) trait RestVector {
    /// From joint `a`'s rest position to joint `b`'s.
    fn rest_vector(&self, a: usize, b: usize) -> Vec3;
}

impl RestVector for Skeleton {
    fn rest_vector(&self, a: usize, b: usize) -> Vec3 {
        // Sum of offsets from b up to a (b hangs below a on the chains aimed).
        let mut v = Vec3::ZERO;
        let mut j = b;
        while j != a {
            v += self.joints[j].offset;
            match self.joints[j].parent {
                Some(p) => j = p,
                None => break,
            }
        }
        v
    }
}
