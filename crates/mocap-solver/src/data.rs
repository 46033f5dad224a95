/*!
Training examples for the two per-frame networks, cut from synthetic training shards
(`mocap synth`; layout in [`mocap_synth::shard`]).

Both networks see only what a solver sees at run time: raw markers with their validity.
Clean markers are used in one place, [`reliability_targets`], as F_MR's training targets
(equation 3-5); the baseline's targets are the ground-truth joint transforms.

# Inputs
- **F_MR** ([`reliability_features`]): one frame of raw markers, moved so the centroid of
  its valid markers is at the origin (F_MR runs *before* registration, so no rotation can be
  removed yet), invalid markers at zero, then one validity flag per marker: `4 M` features.
- **Holden baseline** ([`holden_examples`]): the markers after O2 outlier handling and R1
  registration of their window (`3 M`), their validity after O2 (`M`), and the marker
  configuration as each marker's rest-pose (T-pose) position (`3 M`). Holden's network takes
  the configuration as per-marker, per-joint offsets; the rest positions carry the same
  information compactly (they are its skinning with identity rotations).

# Targets of the baseline
Per joint, in the window's local frame: the global rotation as a row-major 3x3 matrix, then
the global position: `12 J` values (Holden 2018 predicts global 3x4 joint transforms).
*/

use crate::outliers::{OutlierConfig, clean_window};
use crate::registration::{Normaliser, ReferenceLayout, Registration, marker_reliability};
use mocap_core::{Quat, Vec3};
use mocap_synth::shard::{NO_JOINT, ShardMeta, ShardReader, Split, TakeRecord};
use rayon::prelude::*;
use std::path::Path;

/// The takes of a folder of shards, with their shared metadata.
pub struct TakeSet {
    /// Marker and joint names, parents, reference markers (shared by every shard).
    pub meta: ShardMeta,
    /// Every take of every shard.
    pub takes: Vec<TakeRecord>,
}

impl TakeSet {
    /// Reads every `*.mcshard` file of `dir` (sorted by name).
    pub fn load_dir(dir: &Path) -> Result<TakeSet, String> {
        let mut files: Vec<_> = std::fs::read_dir(dir)
            .map_err(|e| format!("{}: {e}", dir.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "mcshard"))
            .collect();
        files.sort();
        let mut meta = None;
        let mut takes = Vec::new();
        for file in &files {
            let bytes = std::fs::File::open(file).map_err(|e| format!("{}: {e}", file.display()))?;
            let shard =
                ShardReader::read(std::io::BufReader::new(bytes)).map_err(|e| format!("{}: {e}", file.display()))?;
            meta.get_or_insert(shard.meta);
            takes.extend(shard.takes);
        }
        let meta = meta.ok_or_else(|| format!("{}: no .mcshard files", dir.display()))?;
        Ok(TakeSet { meta, takes })
    }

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
    (0..take.marker_joints.len())
        .map(|m| {
            (0..4)
                .filter(|&k| take.marker_joints[m][k] != NO_JOINT)
                .map(|k| {
                    (joints[take.marker_joints[m][k] as usize] + take.marker_offsets[m][k]) * take.marker_weights[m][k]
                })
                .sum()
        })
        .collect()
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

    /// The first `n` examples (all when there are fewer).
    pub fn truncate(mut self, n: usize) -> Examples {
        let n = n.min(self.len());
        self.inputs.truncate(n * self.input_width);
        self.targets.truncate(n * self.target_width);
        self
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

/// F_MR's targets for one frame: the reliability (equation 3-5) of each reference marker
/// from its raw-to-clean distance; a missing marker has reliability 0.
pub fn reliability_targets(take: &TakeRecord, frame: usize, marker_count: usize, references: &[usize]) -> Vec<f32> {
    references
        .iter()
        .map(|&r| {
            let c = frame * marker_count + r;
            if take.valid[c] { marker_reliability(take.raw[c].distance(take.clean[c])) } else { 0.0 }
        })
        .collect()
}

/// F_MR examples from every `stride`-th frame of the takes.
pub fn reliability_examples(set: &TakeSet, takes: &[&TakeRecord], stride: usize) -> Examples {
    let (m, refs) = (set.marker_count(), set.reference_markers());
    let per_take: Vec<Examples> = takes
        .par_iter()
        .map(|take| {
            let mut ex = Examples { input_width: 4 * m, target_width: refs.len(), ..Default::default() };
            for f in (0..take.frames()).step_by(stride.max(1)) {
                let cells = f * m..(f + 1) * m;
                ex.inputs.extend(reliability_features(&take.raw[cells.clone()], &take.valid[cells]));
                ex.targets.extend(reliability_targets(take, f, m, &refs));
            }
            ex
        })
        .collect();
    let mut out = Examples { input_width: 4 * m, target_width: refs.len(), ..Default::default() };
    per_take.into_iter().for_each(|e| out.append(e));
    out
}

/// Settings of the baseline's normalisation.
#[derive(Clone, Debug)]
pub struct HoldenDataConfig {
    /// Frames per normalisation window (outlier detection and R1 run per window; the paper's
    /// windows are 64 frames).
    pub window: usize,
    /// Every `stride`-th frame of a window becomes an example.
    pub stride: usize,
    /// Outlier handling (the paper runs the baseline with O2, like its own solver).
    pub outliers: OutlierConfig,
}

impl Default for HoldenDataConfig {
    fn default() -> Self {
        HoldenDataConfig { window: 64, stride: 4, outliers: OutlierConfig::default() }
    }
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

/// Holden examples from the takes: windows of `config.window` frames (the last partial
/// window dropped), O2 then R1 per window, every `config.stride`-th frame.
pub fn holden_examples(set: &TakeSet, takes: &[&TakeRecord], config: &HoldenDataConfig) -> Examples {
    let (m, j) = (set.marker_count(), set.joint_count());
    let layout = set.reference_layout();
    let per_take: Vec<Examples> = takes
        .par_iter()
        .map(|take| {
            let mut ex = Examples { input_width: 7 * m, target_width: 12 * j, ..Default::default() };
            let rest = rest_markers(&set.meta, take);
            let mut normaliser = Normaliser::new(layout.clone(), Registration::FirstFrame);
            for start in (0..take.frames().saturating_sub(config.window - 1)).step_by(config.window) {
                let cells = start * m..(start + config.window) * m;
                let cleaned = clean_window(&take.raw[cells.clone()], &take.valid[cells], m, &config.outliers);
                let window = normaliser.normalise(&cleaned.markers, &cleaned.valid, m);
                for f in (0..config.window).step_by(config.stride.max(1)) {
                    let frame = f * m..(f + 1) * m;
                    ex.inputs.extend(holden_features(&window.markers[frame.clone()], &cleaned.valid[frame], &rest));
                    for (rotation, position) in global_joints(&set.meta, take, start + f) {
                        let r = window.transform.apply_rotation(rotation);
                        let p = window.transform.apply(position);
                        ex.targets.extend(rotation_rows(r));
                        ex.targets.extend([p.x, p.y, p.z]);
                    }
                }
            }
            ex
        })
        .collect();
    let mut out = Examples { input_width: 7 * m, target_width: 12 * j, ..Default::default() };
    per_take.into_iter().for_each(|e| out.append(e));
    out
}

/// A rotation as a row-major 3x3 matrix.
pub fn rotation_rows(q: Quat) -> [f32; 9] {
    glam::Mat3::from_quat(q).transpose().to_cols_array()
}
