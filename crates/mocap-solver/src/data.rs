/*!
Training examples for the two per-frame networks, cut from synthetic training shards
(`mocap synth`; layout in [`mocap_synth::shard`]).

Both networks see only what a solver sees at run time: raw markers with their validity,
after the outlier handling of their window ([`clean_takes`]). Clean markers are used in one
place, [`reliability_examples`], for F_MR's training targets (equation 3-5); the
baseline's targets are the ground-truth joint transforms.

# Inputs
- **F_MR** ([`reliability_features`]): one frame of markers after outlier handling, moved
  so the centroid of its valid markers is at the origin (F_MR runs *before* registration,
  so no rotation can be removed yet), invalid markers at zero, then one validity flag per
  marker: `4 M` features.
- **Holden baseline** ([`holden_examples`]): the markers after outlier handling and
  registration of their window (`3 M`), their validity after outlier handling (`M`), and the marker
  configuration as each marker's rest-pose (T-pose) position (`3 M`). Holden's network takes
  the configuration as per-marker, per-joint offsets; the rest positions carry the same
  information compactly (they are its skinning with identity rotations).

# Targets of the baseline
Per joint, in the window's local frame: the global rotation as a row-major 3x3 matrix, then
the global position: `12 J` values (Holden 2018 predicts global 3x4 joint transforms).
*/

use crate::normalise::{
    CleanedSpan, MissingReliabilityModel, Normalisation, RegistrationInputs, RegistrationStrategy, clean_take,
    register_take,
};
use crate::registration::{ReferenceLayout, ReliabilityModel, marker_reliability};
use mocap_core::{Quat, Vec3};
use mocap_synth::markerset::{Influence, skin_all};
use mocap_synth::shard::{NO_JOINT, ShardMeta, Split, TakeRecord};
use rayon::prelude::*;

/// The takes of a folder of shards, with their shared metadata.
pub struct TakeSet {
    /// Marker and joint names, parents, reference markers (shared by every shard).
    pub meta: ShardMeta,
    /// Every take of every shard.
    pub takes: Vec<TakeRecord>,
}

impl TakeSet {
    /// The takes of one split.
    pub fn split(&self, split: Split) -> Vec<&TakeRecord> {
        self.takes.iter().filter(|t| t.split == split).collect()
    }

    /// Marker count.
    pub fn marker_count(&self) -> usize {
        self.meta.marker_names.len()
    }

    /// Joint count.
    pub fn joint_count(&self) -> usize {
        self.meta.joint_names.len()
    }

    /// The reference markers of the marker set.
    pub fn reference_markers(&self) -> Vec<usize> {
        self.meta.reference_markers.iter().map(|&r| r as usize).collect()
    }

    /// The rest layout registration fits to: the mean rest position of each reference marker
    /// over the training takes (one layout for all subjects, as a solver must use at run
    /// time).
    pub fn reference_layout(&self) -> ReferenceLayout {
        let markers = self.reference_markers();
        let train = self.split(Split::Train);
        let takes = if train.is_empty() { self.takes.iter().collect() } else { train };
        let mut rest = vec![Vec3::ZERO; markers.len()];
        for take in &takes {
            let r = rest_markers(&self.meta, take);
            for (k, &m) in markers.iter().enumerate() {
                rest[k] += r[m] / takes.len() as f32;
            }
        }
        ReferenceLayout { markers, rest }
    }
}

/// Global joint transforms (rotation, position) of one frame of a take: forward kinematics
/// over the shard's parents, offsets and local rotations, the root at its translation.
pub fn global_joints(meta: &ShardMeta, take: &TakeRecord, frame: usize) -> Vec<(Quat, Vec3)> {
    let n = meta.joint_parents.len();
    let local = &take.rotations[frame * n..(frame + 1) * n];
    let mut out: Vec<(Quat, Vec3)> = Vec::with_capacity(n);
    for (j, (&rotation, parent)) in local.iter().zip(&meta.joint_parents).enumerate() {
        out.push(match *parent {
            None => (rotation, take.root_translation[frame]),
            Some(p) => {
                let (pr, pp) = out[p];
                (pr * rotation, pp + pr * take.skeleton_offsets[j])
            }
        });
    }
    out
}

/// Each marker's position in the rest (T-pose) layout of the take's subject and suit: its
/// skinning with identity rotations, the root at the origin.
pub fn rest_markers(meta: &ShardMeta, take: &TakeRecord) -> Vec<Vec3> {
    let mut joints: Vec<Vec3> = Vec::with_capacity(meta.joint_parents.len());
    for (j, parent) in meta.joint_parents.iter().enumerate() {
        joints.push(parent.map_or(Vec3::ZERO, |p| joints[p] + take.skeleton_offsets[j]));
    }
    skin_all(&take_configuration(take), &joints)
}

/// The take's marker configuration: each marker's influences, in the shard's slot order.
pub fn take_configuration(take: &TakeRecord) -> Vec<Vec<Influence>> {
    (0..take.marker_joints.len())
        .map(|m| {
            (0..4)
                .filter(|&k| take.marker_joints[m][k] != NO_JOINT)
                .map(|k| Influence {
                    joint: take.marker_joints[m][k] as usize,
                    weight: take.marker_weights[m][k],
                    offset: take.marker_offsets[m][k],
                })
                .collect()
        })
        .collect()
}

/// The take's markers skinned from joint transforms (linear blend skinning with the take's
/// marker configuration).
///
/// # Shapes
/// `rotations` and `positions`: frame-major, `frames * joints` global transforms; returns
/// `frames * markers` positions.
pub fn skin_markers(take: &TakeRecord, rotations: &[Quat], positions: &[Vec3], joints: usize) -> Vec<Vec3> {
    let frames = positions.len() / joints.max(1);
    let configuration = take_configuration(take);
    let mut out = Vec::with_capacity(frames * configuration.len());
    for f in 0..frames {
        let (r, p) = (&rotations[f * joints..(f + 1) * joints], &positions[f * joints..(f + 1) * joints]);
        let world: Vec<(Quat, Vec3)> = r.iter().copied().zip(p.iter().copied()).collect();
        out.extend(skin_all(&configuration, &world));
    }
    out
}

/// Row-major examples: `inputs` has `input_width` values per example, `targets`
/// `target_width`.
#[derive(Clone, Debug, Default)]
pub struct Examples {
    /// Inputs, one row per example.
    pub inputs: Vec<f32>,
    /// Targets, one row per example.
    pub targets: Vec<f32>,
    /// Values per input row.
    pub input_width: usize,
    /// Values per target row.
    pub target_width: usize,
}

impl Examples {
    /// Number of examples.
    pub fn len(&self) -> usize {
        self.inputs.len().checked_div(self.input_width).unwrap_or(0)
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The mean of each target column (the constant predictor's answer).
    pub fn target_means(&self) -> Vec<f32> {
        let w = self.target_width;
        (0..w).map(|k| self.targets.iter().skip(k).step_by(w).sum::<f32>() / self.len().max(1) as f32).collect()
    }

    /// The first `n` examples and the rest.
    pub fn split_at(&self, n: usize) -> (Examples, Examples) {
        let n = n.min(self.len());
        let part = |inputs: &[f32], targets: &[f32]| Examples {
            inputs: inputs.to_vec(),
            targets: targets.to_vec(),
            input_width: self.input_width,
            target_width: self.target_width,
        };
        let (i, t) = (n * self.input_width, n * self.target_width);
        (part(&self.inputs[..i], &self.targets[..t]), part(&self.inputs[i..], &self.targets[t..]))
    }

    /// Gathers the rows `indices` into `(inputs, targets)`, row-major.
    pub fn gather(&self, indices: &[usize]) -> (Vec<f32>, Vec<f32>) {
        let (iw, tw) = (self.input_width, self.target_width);
        let mut x = Vec::with_capacity(indices.len() * iw);
        let mut y = Vec::with_capacity(indices.len() * tw);
        for &i in indices {
            x.extend_from_slice(&self.inputs[i * iw..(i + 1) * iw]);
            y.extend_from_slice(&self.targets[i * tw..(i + 1) * tw]);
        }
        (x, y)
    }

    fn append(&mut self, other: Examples) {
        self.input_width = other.input_width;
        self.target_width = other.target_width;
        self.inputs.extend(other.inputs);
        self.targets.extend(other.targets);
    }
}

/// F_MR's input for one frame of raw markers (see the module documentation): `4 M` values.
///
/// # Shapes
/// `frame_markers` and `valid`: one entry per marker.
pub fn reliability_features(frame_markers: &[Vec3], valid: &[bool]) -> Vec<f32> {
    let count = valid.iter().filter(|&&v| v).count().max(1) as f32;
    let centre: Vec3 = frame_markers.iter().zip(valid).filter(|(_, v)| **v).map(|(p, _)| *p).sum::<Vec3>() / count;
    let mut out = Vec::with_capacity(frame_markers.len() * 4);
    for (p, &v) in frame_markers.iter().zip(valid) {
        let q = if v { *p - centre } else { Vec3::ZERO };
        out.extend_from_slice(&[q.x, q.y, q.z]);
    }
    out.extend(valid.iter().map(|&v| if v { 1.0 } else { 0.0 }));
    out
}

/// Outlier handling of every window of every take (in parallel), the step F_MR's and the
/// baseline's examples share.
pub fn clean_takes(set: &TakeSet, takes: &[&TakeRecord], settings: &Normalisation) -> Vec<Vec<CleanedSpan>> {
    let m = set.marker_count();
    takes.par_iter().map(|take| clean_take(&take.raw, &take.valid, m, settings)).collect()
}

/// F_MR examples from every `stride`-th owned frame of the cleaned windows of `takes`: F_MR
/// sees markers after outlier handling, as it does when it chooses R2's frame, and learns
/// how far each reference marker is from where it truly is.
pub fn reliability_examples(
    set: &TakeSet,
    takes: &[&TakeRecord],
    cleaned: &[Vec<CleanedSpan>],
    stride: usize,
) -> Examples {
    let (m, refs) = (set.marker_count(), set.reference_markers());
    let per_take: Vec<Examples> = takes
        .par_iter()
        .zip(cleaned)
        .map(|(take, windows)| {
            let mut ex = Examples { input_width: 4 * m, target_width: refs.len(), ..Default::default() };
            for w in windows {
                for f in w.span.owned.clone().step_by(stride.max(1)) {
                    let local = (f - w.span.frames.start) * m..(f - w.span.frames.start + 1) * m;
                    let (markers, valid) = (&w.cleaned.markers[local.clone()], &w.cleaned.valid[local]);
                    ex.inputs.extend(reliability_features(markers, valid));
                    ex.targets.extend(refs.iter().map(|&r| {
                        let truth = take.clean[f * m + r];
                        if valid[r] { marker_reliability(markers[r].distance(truth)) } else { 0.0 }
                    }));
                }
            }
            ex
        })
        .collect();
    let mut out = Examples { input_width: 4 * m, target_width: refs.len(), ..Default::default() };
    per_take.into_iter().for_each(|e| out.append(e));
    out
}

/// The baseline's input for one frame: normalised markers (`3 M`), validity (`M`), rest
/// positions (`3 M`).
pub fn holden_features(local_markers: &[Vec3], valid: &[bool], rest: &[Vec3]) -> Vec<f32> {
    let mut out = Vec::with_capacity(local_markers.len() * 7);
    out.extend(local_markers.iter().flat_map(|p| [p.x, p.y, p.z]));
    out.extend(valid.iter().map(|&v| if v { 1.0 } else { 0.0 }));
    out.extend(rest.iter().flat_map(|p| [p.x, p.y, p.z]));
    out
}

/// Holden examples from every `stride`-th owned frame of the cleaned windows of `takes`,
/// registered by `strategy`: inputs in the window's local frame, targets (ground-truth
/// joint transforms) moved into the same frame.
///
/// # Errors
/// R2 without a reliability model.
pub fn holden_examples(
    set: &TakeSet,
    takes: &[&TakeRecord],
    cleaned: Vec<Vec<CleanedSpan>>,
    strategy: RegistrationStrategy,
    reliability: Option<&dyn ReliabilityModel>,
    stride: usize,
) -> Result<Examples, MissingReliabilityModel> {
    let (m, j) = (set.marker_count(), set.joint_count());
    let layout = set.reference_layout();
    let inputs = RegistrationInputs { layout: &layout, reliability };
    let per_take: Vec<Examples> = takes
        .par_iter()
        .zip(cleaned)
        .map(|(take, windows)| {
            let mut ex = Examples { input_width: 7 * m, target_width: 12 * j, ..Default::default() };
            let rest = rest_markers(&set.meta, take);
            for w in register_take(windows, m, strategy, inputs)? {
                let span = &w.cleaned.span;
                for f in span.owned.clone().step_by(stride.max(1)) {
                    let local = (f - span.frames.start) * m..(f - span.frames.start + 1) * m;
                    let valid = &w.cleaned.cleaned.valid[local.clone()];
                    ex.inputs.extend(holden_features(&w.local.markers[local], valid, &rest));
                    for (rotation, position) in global_joints(&set.meta, take, f) {
                        let p = w.local.transform.apply(position);
                        ex.targets.extend(rotation_rows(w.local.transform.apply_rotation(rotation)));
                        ex.targets.extend([p.x, p.y, p.z]);
                    }
                }
            }
            Ok(ex)
        })
        .collect::<Result<_, _>>()?;
    let mut out = Examples { input_width: 7 * m, target_width: 12 * j, ..Default::default() };
    per_take.into_iter().for_each(|e| out.append(e));
    Ok(out)
}

/// A rotation as a row-major 3x3 matrix.
pub fn rotation_rows(q: Quat) -> [f32; 9] {
    glam::Mat3::from_quat(q).transpose().to_cols_array()
}
