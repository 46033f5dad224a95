/*!
MoCap-Solver as a whole (paper section 3): training the three encoders and the solver on
synthetic takes, saving and loading the model, and solving raw markers.

# Windows
A take is cut into windows of `window` frames twice, starting at frame 0 and at frame
`window / 2`, so windows start every half window and overlap by half (the paper's 64 frames
with 32 of overlap). Outliers are handled once, in the first pass's windows (O2 outlier
replacement, [`crate::outliers`]), and both passes cut their windows from that cleaned take
and register them (R2 with F_MR, [`crate::normalise`]), in training as at run time, so the
solver sees at run time what it saw in training. The networks work in each window's
registered frame.

# Per-window targets
- motion: per frame, every joint's local rotation (the root's: its rotation in the window
  frame) as a quaternion `(x, y, z, w)` made sign-continuous, then the root's position:
  `4 J + 3` channels;
- skeleton: each joint's rest offset from its parent, `3 J`;
- configuration: each marker's offset in each of its `slots` skinning joints, `3 M slots`;
- the clean markers and the joint positions of the window, for the marker and joint losses.

# Solving a take
Windows are registered, encoded, decoded and blended a chunk at a time, so an hour-long take
holds no window intermediates beyond a chunk's and every window's codes. With per-take
aggregation (on by default, beyond the paper)
the skeleton and configuration codes of all windows are reduced to their per-dimension
median and decoded once, so bone lengths are constant over the take, and every window's
motion is decoded against that skeleton. Windows are mapped back to global coordinates and
blended where they overlap with triangular weights (rotations by normalised weighted sum).
Last, beyond the paper, the take's skeleton and configuration are calibrated on a sample of
its frames and every frame's pose fitted to the captured markers ([`crate::refine`], as the
card's `refinement` says).

# A model folder
`model.json` (the [`SolverCard`]), `networks.bpk` (the four networks, f16),
`reliability.bpk` + `reliability.json` (F_MR).
*/

use crate::capture::skin;
use crate::data::{TakeSet, global_joints, reliability_examples};
use crate::encoders::{ConfigAe, Hierarchy, MotionAe, NetworkSizes, SkeletonAe, SolverNet, SolverWidths};
use crate::inference::{Aligned, ModelError, Network, ReliabilityNet};
use crate::kinematics::{SkinLayout, forward_kinematics, rest_positions};
use crate::model::{Standardiser, values};
use crate::normalise::{
    CleanedSpan, Normalisation, RegistrationInputs, WindowSpan, clean_windows, normaliser, register_take, window_spans,
};
use crate::outliers::CleanedWindow;
use crate::pose_prior::PosePrior;
use crate::refine::{Body, Refinement, fit_take};
use crate::registration::{ReferenceLayout, ReliabilityModel, RigidTransform};
use crate::training::{Loss, Progress, SplitMix, TrainReport, TrainingConfig, train};
use burn::optim::decay::WeightDecayConfig;
use burn::optim::{AdamConfig, GradientsParams};
use burn::prelude::*;
use burn::store::{BurnpackStore, HalfPrecisionAdapter, ModuleSnapshot};
use mocap_core::{Joint, Motion, Quat, Skeleton, Vec3};
use mocap_synth::markerset::Influence;
use mocap_synth::shard::{NO_JOINT, Split, TakeRecord};
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The `kind` of a MoCap-Solver [`SolverCard`].
pub const KIND: &str = "mocap-solver";

/// The paper's body-part loss weights: head, shoulder, arm, wrist, torso, thigh, feet.
pub const PART_WEIGHTS: [f32; 7] = [8.0, 4.0, 6.0, 10.0, 4.0, 6.0, 10.0];

/// Standardisations of the networks' inputs and outputs, fitted on the training windows.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct Standardisers {
    /// Solver input: one window of markers and validity.
    pub input: Standardiser,
    /// Skeleton offsets.
    pub skeleton: Standardiser,
    /// Marker configuration.
    pub config: Standardiser,
    /// Motion channels (per channel, over frames).
    pub motion: Standardiser,
}

/// What a model folder's `model.json` says.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct SolverCard {
    /// [`KIND`].
    pub kind: String,
    /// Marker names, in the networks' order.
    pub marker_names: Vec<String>,
    /// Body part of each marker (index into [`PART_WEIGHTS`]).
    pub marker_body_parts: Vec<u8>,
    /// Joint names.
    pub joint_names: Vec<String>,
    /// Parent of each joint (the root first).
    pub joint_parents: Vec<Option<usize>>,
    /// Body part of each joint.
    pub joint_body_parts: Vec<u8>,
    /// Indices of the reference markers.
    pub reference_markers: Vec<usize>,
    /// Their rest layout, metres.
    pub reference_rest: Vec<[f32; 3]>,
    /// How markers are normalised (window length included).
    pub normalisation: Normalisation,
    /// Frame rate takes are solved at.
    pub frame_rate: f32,
    /// The marker set's skinning joints and weights.
    pub skin: SkinLayout,
    /// Network sizes.
    pub sizes: NetworkSizes,
    /// The solver predicts skeleton, configuration and motion directly (no encoders).
    pub direct: bool,
    /// One skeleton and configuration per take.
    pub aggregate: bool,
    /// The per-frame marker fit after the networks (beyond the paper; models written
    /// before it get the default).
    #[serde(default)]
    pub refinement: Refinement,
    /// How the joints turn in the training takes, the fit's weak prior (models written
    /// before it have none).
    #[serde(default)]
    pub pose_prior: Option<PosePrior>,
    /// Standardisations.
    pub standardisers: Standardisers,
    /// What training measured.
    pub training: serde_json::Value,
}

impl SolverCard {
    /// The reference layout registration fits to.
    pub fn layout(&self) -> ReferenceLayout {
        ReferenceLayout {
            markers: self.reference_markers.clone(),
            rest: self.reference_rest.iter().map(|&p| Vec3::from_array(p)).collect(),
        }
    }

    fn shape(&self) -> Shape {
        Shape::new(&self.joint_parents, self.marker_names.len(), self.skin.slots, self.normalisation.window)
    }
}

/// Sizes derived from the rig, the marker set and the window.
#[derive(Clone, Debug)]
struct Shape {
    hierarchy: Hierarchy,
    parents: Vec<Option<usize>>,
    joints: usize,
    markers: usize,
    slots: usize,
    window: usize,
    /// Motion channels per frame: `4 J + 3`.
    channels: usize,
}

impl Shape {
    fn new(parents: &[Option<usize>], markers: usize, slots: usize, window: usize) -> Shape {
        let joints = parents.len();
        Shape {
            hierarchy: Hierarchy::new(parents),
            parents: parents.to_vec(),
            joints,
            markers,
            slots,
            window,
            channels: 4 * joints + 3,
        }
    }

    fn input_width(&self) -> usize {
        self.window * self.markers * 4
    }

    fn widths(&self, sizes: &NetworkSizes, direct: bool) -> SolverWidths {
        if direct {
            SolverWidths {
                input: self.input_width(),
                skeleton: 3 * self.joints,
                config: 3 * self.markers * self.slots,
                motion: self.channels * self.window,
            }
        } else {
            SolverWidths {
                input: self.input_width(),
                skeleton: SkeletonAe::latent(&self.hierarchy, sizes),
                config: sizes.config_latent,
                motion: MotionAe::latent(&self.hierarchy, sizes, self.window),
            }
        }
    }

    /// Motion channel of joint `j`'s quaternion component `k` (the root's group holds its
    /// position after its quaternion).
    fn quat_channel(&self, j: usize, k: usize) -> usize {
        if j == 0 { k } else { 7 + 4 * (j - 1) + k }
    }
}

/// The four networks, saved together.
#[derive(Module, Debug)]
pub struct Networks {
    /// [E_T, D_T].
    pub skeleton: SkeletonAe,
    /// [E_C, D_C].
    pub config: ConfigAe,
    /// [E_M, D_M].
    pub motion: MotionAe,
    /// The solver.
    pub solver: SolverNet,
}

impl Networks {
    fn new(shape: &Shape, sizes: &NetworkSizes, direct: bool, device: &Device) -> Networks {
        let skeleton_width = 3 * shape.joints;
        Networks {
            skeleton: SkeletonAe::new(&shape.hierarchy, sizes, device),
            config: ConfigAe::new(3 * shape.markers * shape.slots, skeleton_width, sizes, device),
            motion: MotionAe::new(&shape.hierarchy, sizes, skeleton_width, device),
            solver: SolverNet::new(shape.widths(sizes, direct), sizes, device),
        }
    }
}

/// Training windows, row-major per window.
#[derive(Clone, Debug, Default)]
pub struct Windows {
    /// Solver inputs: `window * M * 4` (registered markers, then validity, per frame and
    /// marker).
    pub inputs: Vec<f32>,
    /// Motion: `window * (4 J + 3)`, time-major.
    pub motion: Vec<f32>,
    /// Skeleton offsets: `3 J`.
    pub skeleton: Vec<f32>,
    /// Configuration: `3 M slots`.
    pub config: Vec<f32>,
    /// Clean markers in the window frame: `window * M * 3`.
    pub clean: Vec<f32>,
    /// Joint positions in the window frame: `window * J * 3`.
    pub joints: Vec<f32>,
    /// Number of windows.
    pub count: usize,
}

impl Windows {
    fn append(&mut self, other: Windows) {
        self.inputs.extend(other.inputs);
        self.motion.extend(other.motion);
        self.skeleton.extend(other.skeleton);
        self.config.extend(other.config);
        self.clean.extend(other.clean);
        self.joints.extend(other.joints);
        self.count += other.count;
    }
}

/// The skinning layout of a take's marker set (joints and weights are the set's, the same
/// for every suit).
pub fn skin_layout(take: &TakeRecord) -> SkinLayout {
    let slots =
        take.marker_joints.iter().map(|j| j.iter().filter(|&&x| x != NO_JOINT).count()).max().unwrap_or(1).max(1);
    let (mut joints, mut weights) = (Vec::new(), Vec::new());
    for (j, w) in take.marker_joints.iter().zip(&take.marker_weights) {
        for k in 0..slots {
            let used = j[k] != NO_JOINT;
            joints.push(if used { j[k] as usize } else { 0 });
            weights.push(if used { w[k] } else { 0.0 });
        }
    }
    SkinLayout { slots, joints, weights }
}

/// A quaternion made sign-continuous with `previous` (or with w >= 0 when there is none).
fn continuous(q: Quat, previous: Option<Quat>) -> Quat {
    let flip = match previous {
        Some(p) => p.dot(q) < 0.0,
        None => q.w < 0.0,
    };
    if flip { -q } else { q }
}

/// The windows of one take, both passes, from its cleaned passes.
fn take_windows(
    set: &TakeSet,
    take: &TakeRecord,
    cleaned: Vec<(usize, Vec<CleanedSpan>)>,
    shape: &Shape,
    normalisation: &Normalisation,
    inputs: RegistrationInputs,
) -> Result<Windows, ModelError> {
    let (m, j, t) = (shape.markers, shape.joints, shape.window);
    let layout = skin_layout(take);
    let mut out = Windows::default();
    for (start, spans) in register_passes(cleaned, m, normalisation, inputs)? {
        for (frames, transform, local, valid) in spans {
            out.inputs.extend(window_input(&local, &valid));
            let mut previous_root = None;
            for f in frames.clone() {
                let f = start + f;
                let rotations = &take.rotations[f * j..(f + 1) * j];
                let root = continuous(transform.apply_rotation(rotations[0]), previous_root);
                previous_root = Some(root);
                out.motion.extend(root.to_array());
                out.motion.extend(transform.apply(take.root_translation[f]).to_array());
                for q in &rotations[1..] {
                    out.motion.extend(continuous(*q, None).to_array());
                }
                for c in &take.clean[f * m..(f + 1) * m] {
                    out.clean.extend(transform.apply(*c).to_array());
                }
                for (_, p) in global_joints(&set.meta, take, f) {
                    out.joints.extend(transform.apply(p).to_array());
                }
            }
            out.skeleton.extend(take.skeleton_offsets.iter().flat_map(|o| o.to_array()));
            for (marker, offsets) in take.marker_offsets.iter().enumerate() {
                for (k, o) in offsets.iter().enumerate().take(layout.slots) {
                    let used = take.marker_joints[marker][k] != NO_JOINT;
                    out.config.extend(if used { o.to_array() } else { [0.0; 3] });
                }
            }
            out.count += 1;
            debug_assert_eq!(frames.len(), t);
        }
    }
    Ok(out)
}

/// One registered window: its frames (relative to the pass start), the registration, the
/// local markers and their validity.
type RegisteredWindow = (std::ops::Range<usize>, RigidTransform, Vec<Vec3>, Vec<bool>);

/// The windows of both passes over a take of `frames` frames (see the module
/// documentation): `(first frame of the pass, its windows relative to it)`.
fn pass_spans(frames: usize, window: usize) -> Vec<(usize, Vec<WindowSpan>)> {
    let start = window / 2;
    let mut passes = vec![(0, window_spans(frames, window))];
    if frames > window && frames - start >= window {
        passes.push((start, window_spans(frames - start, window)));
    }
    passes
}

/// The take with its outliers handled once, in the first pass's windows, each window's
/// result kept for the frames it owns; both passes cut their windows from it. Handling
/// them once per pass instead cost twice as much (O2 was two thirds of a whole solve) for
/// network inputs that differ only in which half-window's statistics judged a cell.
/// Windows are cleaned a chunk at a time, in parallel, so only a chunk's copies exist.
/// Which cells were outliers and which were filled is kept only `for_training`.
fn clean_whole_take(
    markers: &[Vec3],
    valid: &[bool],
    m: usize,
    normalisation: &Normalisation,
    for_training: bool,
) -> CleanedTake {
    let cells = markers.len();
    let flags = if for_training { cells } else { 0 };
    let mut whole = CleanedTake {
        changed: Vec::new(),
        valid: vec![false; cells],
        outliers: vec![false; flags],
        filled: vec![false; flags],
    };
    let config = normalisation.outlier_config();
    for chunk in window_spans(cells / m, normalisation.window).chunks(CHUNK_WINDOWS) {
        for (span, c) in chunk.iter().zip(clean_windows(chunk, markers, valid, m, &config)) {
            let offset = (span.owned.start - span.frames.start) * m;
            let to = span.owned.start * m..span.owned.end * m;
            whole.changed.extend(
                to.clone()
                    .zip(&c.markers[offset..])
                    .filter(|&(cell, p)| *p != markers[cell])
                    .map(|(cell, p)| (cell, *p)),
            );
            whole.valid[to.clone()].copy_from_slice(&c.valid[offset..]);
            if for_training {
                whole.outliers[to.clone()].copy_from_slice(&c.outliers[offset..]);
                whole.filled[to].copy_from_slice(&c.filled[offset..]);
            }
        }
    }
    whole
}

/// A take with its outliers handled ([`clean_whole_take`]): the positions it changed (filled
/// gaps, replaced outliers; a few cells in ten) rather than a second copy of every
/// position, which for an hour-long take is a hundred megabytes.
struct CleanedTake {
    /// (cell, new position) of every cell whose position changed, in cell order.
    changed: Vec<(usize, Vec3)>,
    /// Per cell, as [`CleanedWindow`]'s fields (the last two empty but in training).
    valid: Vec<bool>,
    outliers: Vec<bool>,
    filled: Vec<bool>,
}

impl CleanedTake {
    /// The cleaned positions of `cells`, the take's `markers` there with the changes applied.
    fn markers(&self, markers: &[Vec3], cells: std::ops::Range<usize>) -> Vec<Vec3> {
        let mut out = markers[cells.clone()].to_vec();
        let first = self.changed.partition_point(|&(cell, _)| cell < cells.start);
        for &(cell, p) in self.changed[first..].iter().take_while(|&&(cell, _)| cell < cells.end) {
            out[cell - cells.start] = p;
        }
        out
    }
}

/// Outlier handling of both passes over a take, as training needs it: `(first frame,
/// windows)`, every window cut from [`clean_whole_take`].
fn clean_passes(
    markers: &[Vec3],
    valid: &[bool],
    m: usize,
    normalisation: &Normalisation,
) -> Vec<(usize, Vec<CleanedSpan>)> {
    let whole = clean_whole_take(markers, valid, m, normalisation, true);
    pass_spans(markers.len() / m, normalisation.window)
        .into_iter()
        .map(|(start, spans)| {
            let windows = spans
                .into_iter()
                .map(|span| {
                    let cells = (start + span.frames.start) * m..(start + span.frames.end) * m;
                    let cleaned = CleanedWindow {
                        markers: whole.markers(markers, cells.clone()),
                        valid: whole.valid[cells.clone()].to_vec(),
                        outliers: whole.outliers[cells.clone()].to_vec(),
                        filled: whole.filled[cells].to_vec(),
                        reference_frame: None,
                    };
                    CleanedSpan { span, cleaned }
                })
                .collect();
            (start, windows)
        })
        .collect()
}

/// Registration of cleaned passes.
fn register_passes(
    cleaned: Vec<(usize, Vec<CleanedSpan>)>,
    m: usize,
    normalisation: &Normalisation,
    inputs: RegistrationInputs,
) -> Result<Vec<(usize, Vec<RegisteredWindow>)>, ModelError> {
    cleaned
        .into_iter()
        .map(|(start, spans)| {
            let local = register_take(spans, m, normalisation.registration, inputs)
                .map_err(|e| ModelError::Incompatible(e.to_string()))?;
            Ok((
                start,
                local
                    .into_iter()
                    .map(|w| {
                        (w.cleaned.span.frames.clone(), w.local.transform, w.local.markers, w.cleaned.cleaned.valid)
                    })
                    .collect(),
            ))
        })
        .collect()
}

/// The solver's input of one window: per frame and marker the local position and the
/// validity flag.
fn window_input(local: &[Vec3], valid: &[bool]) -> Vec<f32> {
    local.iter().zip(valid).flat_map(|(p, &v)| [p.x, p.y, p.z, if v { 1.0 } else { 0.0 }]).collect()
}

/// Frames per window of the shipped recipe.
pub const TRAINING_WINDOW: usize = 16;

/// How to train MoCap-Solver.
#[derive(Clone, Debug)]
pub struct SolverTraining {
    /// The normalisation (window length included).
    pub normalisation: Normalisation,
    /// Network sizes.
    pub sizes: NetworkSizes,
    /// F_MR's run.
    pub reliability: TrainingConfig,
    /// The template-skeleton autoencoder's run.
    pub skeleton: TrainingConfig,
    /// The marker-configuration autoencoder's run.
    pub config: TrainingConfig,
    /// The motion autoencoder's run.
    pub motion: TrainingConfig,
    /// The solver's run.
    pub solver: TrainingConfig,
    /// Predict skeleton, configuration and motion directly (the "without encoders"
    /// ablation).
    pub direct: bool,
    /// One skeleton and configuration per take when solving.
    pub aggregate: bool,
    /// At most this many training takes (spread over the split; 0: all).
    pub max_takes: usize,
}

impl Default for SolverTraining {
    /// The shipped model's recipe (sizes in [`NetworkSizes`]'s defaults).
    fn default() -> Self {
        let run = |steps, batch, lr, seconds| {
            TrainingConfig::new()
                .with_steps(steps)
                .with_batch_size(batch)
                .with_learning_rate(lr)
                .with_final_learning_rate(lr / 20.0)
                .with_max_seconds(seconds)
                .with_log_every(50)
        };
        SolverTraining {
            // 16-frame windows, not the paper's 64: at an equal CPU budget they learn far
            // faster (bench/runs/2026-12-17-mocap-solver.md, ablations), and the per-take
            // skeleton and configuration make up for the shorter context.
            normalisation: Normalisation { window: TRAINING_WINDOW, ..Normalisation::default() },
            sizes: NetworkSizes::new(),
            reliability: TrainingConfig::new().with_hidden(256).with_blocks(2).with_steps(4000).with_log_every(100),
            // 100 minutes of networks, about 102 in all on 1,000 takes: the 2-hour budget with
            // room for a busier machine. Against 60 minutes, test JOE 7.15 -> 7.07 degrees and
            // JPE 10.40 -> 10.38 mm (bench/runs/2026-12-21-refinement.md).
            skeleton: run(3000, 128, 1e-3, 100.0),
            config: run(3000, 128, 1e-3, 400.0),
            motion: run(20_000, 64, 1e-3, 2000.0),
            solver: run(100_000, 64, 1e-3, 3500.0),
            direct: false,
            aggregate: true,
            max_takes: 0,
        }
    }
}

impl SolverTraining {
    /// Scales every stage's time budget by `factor` (e.g. to fit `mocap train --minutes`).
    pub fn scale_time(&mut self, factor: f64) {
        for run in [&mut self.skeleton, &mut self.config, &mut self.motion, &mut self.solver] {
            run.max_seconds *= factor;
        }
    }

    /// The sum of the stages' time budgets, seconds.
    pub fn budget_seconds(&self) -> f64 {
        self.skeleton.max_seconds + self.config.max_seconds + self.motion.max_seconds + self.solver.max_seconds
    }
}

/// A stage of [`train_mocap_solver`], for progress display.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum SolverStage {
    /// Outlier handling for F_MR.
    Cleaning,
    /// Training F_MR.
    Reliability,
    /// Normalising the training windows.
    Windows,
    /// [E_T, D_T].
    SkeletonAe,
    /// [E_C, D_C].
    ConfigAe,
    /// [E_M, D_M].
    MotionAe,
    /// The solver.
    Solver,
}

impl SolverStage {
    /// A short name for progress messages and checkpoint files.
    pub fn name(self) -> &'static str {
        match self {
            SolverStage::Cleaning => "cleaning",
            SolverStage::Reliability => "reliability",
            SolverStage::Windows => "windows",
            SolverStage::SkeletonAe => "skeleton",
            SolverStage::ConfigAe => "config",
            SolverStage::MotionAe => "motion",
            SolverStage::Solver => "solver",
        }
    }
}

/// What training measured.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct SolverTrainingReport {
    /// Training takes.
    pub takes: usize,
    /// Training windows.
    pub windows: usize,
    /// Seconds spent cleaning and normalising.
    pub preparation_seconds: f32,
    /// F_MR's run.
    pub reliability: Option<TrainReport>,
    /// Each network's run (stage name, report, held-out error where measured).
    pub stages: Vec<StageReport>,
}

/// One network's training run.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct StageReport {
    /// [`SolverStage::name`].
    pub stage: String,
    /// The run.
    pub run: TrainReport,
    /// Resumed from a checkpoint (steps before the interruption are not in `run`).
    pub resumed: bool,
}

/// A trained MoCap-Solver.
#[derive(Debug)]
pub struct MocapSolverModel {
    /// Names, layout, sizes, standardisations.
    pub card: SolverCard,
    /// The networks.
    pub nets: Networks,
    /// F_MR.
    pub reliability: ReliabilityNet,
    device: Device,
}

static NETWORK_WEIGHTS: &Aligned<[u8]> = &Aligned(*include_bytes!("../assets/mocap_solver/networks.bpk"));
static RELIABILITY_WEIGHTS: &Aligned<[u8]> = &Aligned(*include_bytes!("../assets/mocap_solver/reliability.bpk"));

fn half_precision() -> HalfPrecisionAdapter {
    HalfPrecisionAdapter::new().with_module("SkeletonLinear").with_module("SkeletonConv")
}

fn save_networks(nets: &Networks, path: &Path) -> Result<(), ModelError> {
    let mut store = BurnpackStore::from_file(path).overwrite(true).with_to_adapter(half_precision());
    nets.save_into(&mut store).map_err(|e| ModelError::Weights { path: path.to_owned(), message: e.to_string() })
}

fn load_networks(
    card: &SolverCard,
    mut store: BurnpackStore,
    path: &Path,
    device: &Device,
) -> Result<Networks, ModelError> {
    let mut nets = Networks::new(&card.shape(), &card.sizes, card.direct, device);
    store = store.with_from_adapter(half_precision());
    nets.load_from(&mut store).map_err(|e| ModelError::Weights { path: path.to_owned(), message: e.to_string() })?;
    Ok(nets)
}

fn parse_card(json: &str, path: &Path) -> Result<SolverCard, ModelError> {
    let card: SolverCard =
        serde_json::from_str(json).map_err(|e| ModelError::Json { path: path.to_owned(), message: e.to_string() })?;
    if card.kind != KIND {
        return Err(ModelError::Incompatible(format!("{}: a {:?} model, not {KIND:?}", path.display(), card.kind)));
    }
    Ok(card)
}

impl MocapSolverModel {
    /// Saves the model folder (created if needed).
    ///
    /// # Errors
    /// If a file cannot be written.
    pub fn save(&self, dir: &Path) -> Result<(), ModelError> {
        std::fs::create_dir_all(dir).map_err(|source| ModelError::Io { path: dir.to_owned(), source })?;
        let card = dir.join("model.json");
        let json = serde_json::to_string_pretty(&self.card).expect("a model card serialises");
        std::fs::write(&card, json).map_err(|source| ModelError::Io { path: card, source })?;
        save_networks(&self.nets, &dir.join("networks.bpk"))?;
        self.reliability.0.save(&dir.join("reliability"))
    }

    /// Loads a model folder written by [`MocapSolverModel::save`].
    ///
    /// # Errors
    /// If a file is missing or malformed.
    pub fn load(dir: &Path) -> Result<MocapSolverModel, ModelError> {
        let path = dir.join("model.json");
        let json = std::fs::read_to_string(&path).map_err(|source| ModelError::Io { path: path.clone(), source })?;
        let card = parse_card(&json, &path)?;
        let device = Device::flex();
        let bpk = dir.join("networks.bpk");
        let nets = load_networks(&card, BurnpackStore::from_file(&bpk), &bpk, &device)?;
        let reliability = ReliabilityNet(Network::load(&dir.join("reliability"))?);
        Ok(MocapSolverModel { card, nets, reliability, device })
    }

    /// The model shipped inside the binary.
    ///
    /// # Errors
    /// Never for a correctly built crate.
    pub fn embedded() -> Result<MocapSolverModel, ModelError> {
        let card = parse_card(include_str!("../assets/mocap_solver/model.json"), Path::new("embedded/model.json"))?;
        let device = Device::flex();
        let nets = load_networks(
            &card,
            BurnpackStore::from_static(&NETWORK_WEIGHTS.0),
            Path::new("embedded/networks.bpk"),
            &device,
        )?;
        let reliability = ReliabilityNet(Network::from_static(
            include_str!("../assets/mocap_solver/reliability.json"),
            &RELIABILITY_WEIGHTS.0,
            "embedded/reliability",
        )?);
        Ok(MocapSolverModel { card, nets, reliability, device })
    }
}

/// Tensors of a standardiser, for `x * std + mean` on a device.
struct Scale {
    mean: Tensor<1>,
    std: Tensor<1>,
}

impl Scale {
    fn new(s: &Standardiser, device: &Device) -> Scale {
        Scale {
            mean: Tensor::from_floats(s.mean.as_slice(), device),
            std: Tensor::from_floats(s.std.as_slice(), device),
        }
    }

    /// `[rows, width]` standardised to real values.
    fn invert(&self, x: Tensor<2>) -> Tensor<2> {
        x * self.std.clone().unsqueeze_dim(0) + self.mean.clone().unsqueeze_dim(0)
    }
}

/// What the decoders give for a batch of windows.
struct Decoded {
    /// `[b, 3 J]` standardised offsets.
    skeleton_std: Tensor<2>,
    /// `[b, J, 3]` offsets, metres.
    offsets: Tensor<3>,
    /// `[b, 3 M slots]` standardised configuration.
    config_std: Tensor<2>,
    /// `[b, M, slots, 3]` configuration, metres.
    config: Tensor<4>,
    /// `[b, window, channels]` standardised motion.
    motion_std: Tensor<3>,
    /// `[b window, J, 4]` local rotations.
    local: Tensor<3>,
    /// `[b window, 3]` root positions.
    root: Tensor<2>,
}

/// Decoding shared by training and solving.
struct Decoder<'a> {
    shape: &'a Shape,
    direct: bool,
    skeleton: Scale,
    config: Scale,
    motion: Scale,
    quat_index: Tensor<1, Int>,
    root_index: Tensor<1, Int>,
}

impl<'a> Decoder<'a> {
    fn new(shape: &'a Shape, direct: bool, s: &Standardisers, device: &Device) -> Decoder<'a> {
        let q: Vec<i64> = (0..shape.joints)
            .flat_map(|j| (0..4).map(move |k| (j, k)))
            .map(|(j, k)| shape.quat_channel(j, k) as i64)
            .collect();
        Decoder {
            shape,
            direct,
            skeleton: Scale::new(&s.skeleton, device),
            config: Scale::new(&s.config, device),
            motion: Scale::new(&s.motion, device),
            quat_index: Tensor::from_data(TensorData::new(q, [4 * shape.joints]), device),
            root_index: Tensor::from_data(TensorData::new(vec![4i64, 5, 6], [3]), device),
        }
    }

    /// Skeleton and configuration from their codes (or direct outputs).
    fn static_parts(&self, nets: &Networks, skeleton: Tensor<2>, config: Tensor<2>) -> (Tensor<2>, Tensor<2>) {
        if self.direct {
            return (skeleton, config);
        }
        let skeleton_std = nets.skeleton.decode(skeleton);
        let config_std = nets.config.decode(config, skeleton_std.clone());
        (skeleton_std, config_std)
    }

    fn decode(&self, nets: &Networks, skeleton_std: Tensor<2>, config_std: Tensor<2>, motion: Tensor<2>) -> Decoded {
        let s = self.shape;
        let [b, _] = skeleton_std.dims();
        let motion_std = if self.direct {
            motion.reshape([b, s.window, s.channels])
        } else {
            nets.motion.decode(motion, skeleton_std.clone(), s.window).swap_dims(1, 2)
        };
        self.real(skeleton_std, config_std, motion_std)
    }

    /// Real-valued skeleton, configuration and motion from standardised ones.
    fn real(&self, skeleton_std: Tensor<2>, config_std: Tensor<2>, motion_std: Tensor<3>) -> Decoded {
        let s = self.shape;
        let [b, _] = skeleton_std.dims();
        let offsets = self.skeleton.invert(skeleton_std.clone()).reshape([b, s.joints, 3]);
        let config = self.config.invert(config_std.clone()).reshape([b, s.markers, s.slots, 3]);
        let real = self.motion.invert(motion_std.clone().reshape([b * s.window, s.channels]));
        let local = real.clone().select(1, self.quat_index.clone()).reshape([b * s.window, s.joints, 4]);
        let root = real.select(1, self.root_index.clone());
        Decoded { skeleton_std, offsets, config_std, config, motion_std, local, root }
    }

    /// Global joint rotations `[b window, J, 3, 3]` and positions `[b window, J, 3]`.
    fn kinematics(&self, d: &Decoded) -> (Tensor<4>, Tensor<3>) {
        self.kinematics_every(d, 1)
    }

    /// The same on every `stride`-th frame of each window: `[b window / stride, ...]`.
    fn kinematics_every(&self, d: &Decoded, stride: usize) -> (Tensor<4>, Tensor<3>) {
        let s = self.shape;
        let [b, _, _] = d.offsets.dims();
        let t = s.window / stride;
        let offsets = d.offsets.clone().unsqueeze_dim::<4>(1).repeat_dim(1, t).reshape([b * t, s.joints, 3]);
        let local = every_frame(d.local.clone(), s.window, stride);
        let root = every_frame(d.root.clone().unsqueeze_dim::<3>(2), s.window, stride).squeeze_dim::<2>(2);
        forward_kinematics(local, root, offsets, &s.parents)
    }
}

/// Weighted smooth L1 (Huber with transition `beta`) averaged over everything, `weights`
/// broadcast over the last dimension's groups.
///
/// # Shapes
/// `a`, `b`: `[rows, width]`; `weights`: `[width]`.
fn weighted_smooth_l1(a: Tensor<2>, b: Tensor<2>, weights: &Tensor<1>, beta: f32) -> Tensor<1> {
    let d = (a - b).abs();
    let quadratic = d.clone().lower_elem(beta);
    let l = d.clone().powf_scalar(2.0) * (0.5 / beta);
    let lin = d - 0.5 * beta;
    (l.mask_where(quadratic.bool_not(), lin) * weights.clone().unsqueeze_dim(0)).mean()
}

/// Per-value weights (mean 1) from per-item body parts, each item `repeat` values wide.
fn part_weights(parts: &[u8], repeat: usize, device: &Device) -> Tensor<1> {
    let w: Vec<f32> = parts.iter().map(|&p| PART_WEIGHTS.get(p as usize).copied().unwrap_or(1.0)).collect();
    let mean = w.iter().sum::<f32>() / w.len().max(1) as f32;
    let v: Vec<f32> = w.iter().flat_map(|&x| std::iter::repeat_n(x / mean, repeat)).collect();
    Tensor::from_floats(v.as_slice(), device)
}

/// Centimetres per metre: position terms of every loss are taken in centimetres, so that
/// the paper's ratios between position and (standardised) rotation terms act on comparable
/// magnitudes (the paper does not say its units).
const CM: f32 = 100.0;
const BETA: f32 = 0.1;
/// Standardised solver inputs are clamped to this many deviations when solving.
const INPUT_BOUND: f32 = 6.0;
/// The solver's L2 penalty (gamma of equation 3-4).
const SOLVER_WEIGHT_DECAY: f32 = 1e-5;

fn rows(values: &[f32], width: usize, indices: &[usize], device: &Device) -> Tensor<2> {
    let mut out = Vec::with_capacity(indices.len() * width);
    for &i in indices {
        out.extend_from_slice(&values[i * width..(i + 1) * width]);
    }
    Tensor::from_data(TensorData::new(out, [indices.len(), width]), device)
}

/// A generic training loop (Adam, exponential learning-rate decay by steps or time) over
/// examples `0..count`; `step_loss` gives the loss of a minibatch. Saves the module to
/// `checkpoint` every `checkpoint_seconds`, and resumes from it (with the step count in
/// its `.json`) when present.
#[allow(clippy::too_many_arguments)]
fn fit<M: Module>(
    mut model: M,
    count: usize,
    config: &TrainingConfig,
    checkpoint: Option<&Path>,
    stage: SolverStage,
    progress: &mut dyn FnMut(SolverStage, Option<Progress>),
    weight_decay: Option<f32>,
    step_loss: &dyn Fn(&M, &[usize], &mut SplitMix) -> Tensor<1>,
) -> Result<(M, TrainReport, bool), ModelError> {
    let mut optimizer = AdamConfig::new().with_weight_decay(weight_decay.map(WeightDecayConfig::new)).init();
    let mut rng = SplitMix(config.seed ^ 0xC0DE ^ stage.name().len() as u64);
    let mut report = TrainReport { parameters: model.num_params(), ..Default::default() };
    let mut first = 1;
    let mut resumed = false;
    let mut elapsed_before = 0.0;
    if let Some(path) = checkpoint
        && let Ok(json) = std::fs::read_to_string(path.with_extension("json"))
        && let Ok(state) = serde_json::from_str::<serde_json::Value>(&json)
    {
        let mut store = BurnpackStore::from_file(path.with_extension("bpk"));
        if model.load_from(&mut store).is_ok() {
            first = state["step"].as_u64().unwrap_or(0) as usize + 1;
            elapsed_before = state["seconds"].as_f64().unwrap_or(0.0);
            resumed = true;
        }
    }
    let start = Instant::now();
    let mut last_save = Instant::now();
    let (mut acc, mut acc_n) = (0.0f32, 0usize);
    let mut steps_done = first - 1;
    for step in first..=config.steps {
        let seconds = elapsed_before + start.elapsed().as_secs_f64();
        let budget = if config.max_seconds > 0.0 { seconds / config.max_seconds } else { 0.0 };
        let done = ((step - 1) as f64 / config.steps as f64).max(budget);
        if done >= 1.0 {
            break;
        }
        let lr = config.learning_rate * (config.final_learning_rate / config.learning_rate).powf(done);
        let batch: Vec<usize> =
            (0..config.batch_size.min(count)).map(|_| (rng.next() % count as u64) as usize).collect();
        let loss = step_loss(&model, &batch, &mut rng);
        acc += values(loss.clone().detach())[0];
        acc_n += 1;
        let grads = GradientsParams::from_grads(loss.backward(), &model);
        model = optimizer.step(lr, model, grads);
        steps_done = step;
        if step % config.log_every.max(1) == 0 {
            report.losses.push((step, acc / acc_n as f32));
            progress(stage, Some(Progress { step, done, loss: acc / acc_n as f32 }));
            (acc, acc_n) = (0.0, 0);
        }
        if let Some(path) = checkpoint
            && last_save.elapsed().as_secs() >= 120
        {
            save_checkpoint(&model, path, step, elapsed_before + start.elapsed().as_secs_f64())?;
            last_save = Instant::now();
        }
    }
    if acc_n > 0 {
        report.losses.push((steps_done, acc / acc_n as f32));
    }
    report.seconds = (elapsed_before + start.elapsed().as_secs_f64()) as f32;
    report.steps = steps_done;
    report.step_ms = 1000.0 * start.elapsed().as_secs_f32() / (steps_done + 1 - first).max(1) as f32;
    if let Some(path) = checkpoint {
        // A finished stage: a step past the end, so a resume skips it.
        save_checkpoint(&model, path, usize::MAX / 2, f64::from(report.seconds))?;
    }
    Ok((model, report, resumed))
}

fn save_checkpoint<M: Module>(model: &M, path: &Path, step: usize, seconds: f64) -> Result<(), ModelError> {
    let bpk = path.with_extension("bpk");
    let mut store = BurnpackStore::from_file(&bpk).overwrite(true);
    model.save_into(&mut store).map_err(|e| ModelError::Weights { path: bpk, message: e.to_string() })?;
    let json = serde_json::json!({ "step": step, "seconds": seconds }).to_string();
    let json_path = path.with_extension("json");
    std::fs::write(&json_path, json).map_err(|source| ModelError::Io { path: json_path, source })
}

/// Trains F_MR, the three encoders and the solver on the training takes of `set`.
/// With `checkpoints`, each stage is saved there as it goes (every two minutes and when it
/// ends) and a later call with the same folder resumes where the last one stopped.
///
/// # Errors
/// If there are no training takes or a checkpoint cannot be written.
pub fn train_mocap_solver(
    set: &TakeSet,
    recipe: &SolverTraining,
    checkpoints: Option<&Path>,
    progress: &mut dyn FnMut(SolverStage, Option<Progress>),
) -> Result<(MocapSolverModel, SolverTrainingReport), ModelError> {
    let mut takes = set.split(Split::Train);
    if takes.is_empty() {
        return Err(ModelError::Incompatible("the data holds no training takes".into()));
    }
    // A take shorter than a window makes no whole training window.
    takes.retain(|t| t.frames() >= recipe.normalisation.window);
    if takes.is_empty() {
        return Err(ModelError::Incompatible(format!(
            "no training take has {} frames (a window)",
            recipe.normalisation.window
        )));
    }
    if recipe.max_takes > 0 && recipe.max_takes < takes.len() {
        let step = takes.len() as f64 / recipe.max_takes as f64;
        takes = (0..recipe.max_takes).map(|k| takes[(k as f64 * step) as usize]).collect();
    }
    if let Some(dir) = checkpoints {
        std::fs::create_dir_all(dir).map_err(|source| ModelError::Io { path: dir.to_owned(), source })?;
    }
    let checkpoint = |stage: SolverStage| checkpoints.map(|d| d.join(stage.name()));
    let normalisation = recipe.normalisation;
    let start = Instant::now();
    let mut report = SolverTrainingReport { takes: takes.len(), ..Default::default() };

    // Outlier handling of both passes of every take, once: F_MR learns from the first
    // pass (as the baseline's F_MR learns from its windows), then both are registered.
    progress(SolverStage::Cleaning, None);
    let m = set.marker_count();
    let cleaned: Vec<Vec<(usize, Vec<CleanedSpan>)>> =
        takes.par_iter().map(|take| clean_passes(&take.raw, &take.valid, m, &normalisation)).collect();
    let reliability_path = checkpoint(SolverStage::Reliability);
    let reliability = match reliability_path.as_ref().filter(|p| p.with_extension("json").exists()) {
        Some(p) => ReliabilityNet(Network::load(p)?),
        None => {
            progress(SolverStage::Reliability, None);
            let first: Vec<Vec<CleanedSpan>> =
                cleaned.iter().map(|passes| passes.first().map(|p| p.1.clone()).unwrap_or_default()).collect();
            let examples = reliability_examples(set, &takes, &first, 2);
            drop(first);
            let trained = train(&examples, Loss::BinaryCrossEntropy, &recipe.reliability, &mut |p| {
                progress(SolverStage::Reliability, Some(p))
            });
            report.reliability = Some(trained.report.clone());
            let net = ReliabilityNet(Network::new(trained, recipe.reliability.hidden, recipe.reliability.blocks));
            if let Some(p) = &reliability_path {
                net.0.save(p)?;
            }
            net
        }
    };

    progress(SolverStage::Windows, None);
    let layout = set.reference_layout();
    let shape =
        Shape::new(&set.meta.joint_parents, set.marker_count(), skin_layout(takes[0]).slots, normalisation.window);
    if set.meta.joint_parents.first() != Some(&None) {
        return Err(ModelError::Incompatible("the rig's first joint must be its root".into()));
    }
    let inputs = RegistrationInputs { layout: &layout, reliability: Some(&reliability as &dyn ReliabilityModel) };
    let per_take: Vec<Windows> = takes
        .par_iter()
        .zip(cleaned)
        .map(|(take, passes)| take_windows(set, take, passes, &shape, &normalisation, inputs))
        .collect::<Result<_, _>>()?;
    let mut windows = Windows::default();
    per_take.into_iter().for_each(|w| windows.append(w));
    report.windows = windows.count;
    report.preparation_seconds = start.elapsed().as_secs_f32();
    if windows.count == 0 {
        return Err(ModelError::Incompatible(format!("no training take has {} frames", normalisation.window)));
    }
    let standardisers = Standardisers {
        input: Standardiser::fit(&windows.inputs, shape.input_width()),
        skeleton: Standardiser::fit(&windows.skeleton, 3 * shape.joints),
        config: Standardiser::fit(&windows.config, 3 * shape.markers * shape.slots),
        motion: Standardiser::fit(&windows.motion, shape.channels),
    };
    let device = Device::flex().autodiff();
    device.seed(recipe.solver.seed);
    let mut nets = Networks::new(&shape, &recipe.sizes, recipe.direct, &device);
    let trained = train_networks(&mut nets, &windows, &shape, &standardisers, set, recipe, &checkpoint, progress)?;
    report.stages = trained;

    let card = SolverCard {
        kind: KIND.into(),
        marker_names: set.meta.marker_names.clone(),
        marker_body_parts: set.meta.marker_body_parts.clone(),
        joint_names: set.meta.joint_names.clone(),
        joint_parents: set.meta.joint_parents.clone(),
        joint_body_parts: set.meta.joint_body_parts.clone(),
        reference_markers: layout.markers.clone(),
        reference_rest: layout.rest.iter().map(|p| p.to_array()).collect(),
        normalisation,
        frame_rate: takes[0].frame_rate,
        skin: skin_layout(takes[0]),
        sizes: recipe.sizes.clone(),
        direct: recipe.direct,
        aggregate: recipe.aggregate,
        refinement: Refinement::default(),
        pose_prior: Some(PosePrior::from_takes(&set.meta.joint_parents, &set.split(Split::Train))),
        standardisers,
        training: serde_json::json!({
            "takes": report.takes,
            "windows": report.windows,
            "preparation_seconds": report.preparation_seconds,
            "stages": &report.stages,
            "reliability": &report.reliability,
        }),
    };
    let nets = nets.valid();
    Ok((MocapSolverModel { card, nets, reliability, device: Device::flex() }, report))
}

/// The four training stages in order: encoders (skipped for `direct`), then the solver
/// through the frozen decoders.
#[allow(clippy::too_many_arguments)]
fn train_networks(
    nets: &mut Networks,
    w: &Windows,
    shape: &Shape,
    s: &Standardisers,
    set: &TakeSet,
    recipe: &SolverTraining,
    checkpoint: &dyn Fn(SolverStage) -> Option<PathBuf>,
    progress: &mut dyn FnMut(SolverStage, Option<Progress>),
) -> Result<Vec<StageReport>, ModelError> {
    let device = Device::flex().autodiff();
    let (j, m, t, ch) = (shape.joints, shape.markers, shape.window, shape.channels);
    let skel_w = 3 * j;
    let conf_w = 3 * m * shape.slots;
    let joint_weights = part_weights(&set.meta.joint_body_parts, 3, &device);
    let marker_weights = part_weights(&set.meta.marker_body_parts, 3, &device);
    let config_weights = part_weights(&set.meta.marker_body_parts, 3 * shape.slots, &device);
    // Motion channels weighted by their joint's part.
    let motion_parts: Vec<u8> = (0..j)
        .flat_map(|joint| std::iter::repeat_n(set.meta.joint_body_parts[joint], if joint == 0 { 7 } else { 4 }))
        .collect();
    let motion_weights = part_weights(&motion_parts, 1, &device);
    let standardised = |values: &[f32], st: &Standardiser| {
        let mut v = values.to_vec();
        st.apply(&mut v);
        v
    };
    let skel_std = standardised(&w.skeleton, &s.skeleton);
    let conf_std = standardised(&w.config, &s.config);
    let motion_std = standardised(&w.motion, &s.motion);
    let mut input_std = standardised(&w.inputs, &s.input);
    input_std.iter_mut().for_each(|v| *v = v.clamp(-INPUT_BOUND, INPUT_BOUND));
    let decoder = Decoder::new(shape, recipe.direct, s, &device);
    let skin = skin_layout_of(set, shape);
    let mut reports = Vec::new();

    // Real offsets of a batch with the augmentation of the skeleton and configuration
    // stages: the whole body scaled by U(0.92, 1.08) and each bone by U(0.97, 1.03), marker
    // offsets moved by U(-5, 5) mm (the training set holds few distinct bodies and suits).
    let augment = |batch: &[usize], rng: &mut SplitMix| -> (Vec<f32>, Vec<f32>) {
        let mut skel = Vec::with_capacity(batch.len() * skel_w);
        let mut conf = Vec::with_capacity(batch.len() * conf_w);
        let mut u = |lo: f32, hi: f32| lo + (hi - lo) * ((rng.next() >> 40) as f32 / (1u64 << 24) as f32);
        for &i in batch {
            let body = u(0.92, 1.08);
            for b in 0..j {
                let f = body * u(0.97, 1.03);
                skel.extend(w.skeleton[i * skel_w + 3 * b..i * skel_w + 3 * b + 3].iter().map(|v| v * f));
            }
            conf.extend(
                w.config[i * conf_w..(i + 1) * conf_w]
                    .iter()
                    .map(|&v| if v == 0.0 { 0.0 } else { v + u(-0.005, 0.005) }),
            );
        }
        (skel, conf)
    };
    let to_std = |mut v: Vec<f32>, st: &Standardiser, width: usize| {
        st.apply(&mut v);
        let n = v.len() / width;
        Tensor::<2>::from_data(TensorData::new(v, [n, width]), &device)
    };

    if !recipe.direct {
        // (3-1) the template skeleton: offsets and rest joint positions.
        let (model, run, resumed) = fit(
            nets.skeleton.clone(),
            w.count,
            &recipe.skeleton,
            checkpoint(SolverStage::SkeletonAe).as_deref(),
            SolverStage::SkeletonAe,
            progress,
            None,
            &|ae: &SkeletonAe, batch, rng| {
                let (skel, _) = augment(batch, rng);
                let x = to_std(skel, &s.skeleton, skel_w);
                let y = ae.decode(ae.encode(x.clone()));
                let n = batch.len();
                let real = |v: Tensor<2>| decoder.skeleton.invert(v).reshape([n, j, 3]);
                let (ry, rx) = (real(y), real(x));
                let rest = |o: Tensor<3>| rest_positions(o, &shape.parents).reshape([n, skel_w]) * CM;
                weighted_smooth_l1(
                    ry.clone().reshape([n, skel_w]) * CM,
                    rx.clone().reshape([n, skel_w]) * CM,
                    &joint_weights,
                    BETA,
                ) + weighted_smooth_l1(rest(ry), rest(rx), &joint_weights, BETA)
            },
        )?;
        nets.skeleton = model;
        reports.push(StageReport { stage: "skeleton".into(), run, resumed });

        // (3-3) the marker configuration: beta3 : beta4 = 1 : 2 on offsets and rest markers.
        let skeleton_ae = nets.skeleton.clone();
        let (model, run, resumed) = fit(
            nets.config.clone(),
            w.count,
            &recipe.config,
            checkpoint(SolverStage::ConfigAe).as_deref(),
            SolverStage::ConfigAe,
            progress,
            None,
            &|ae: &ConfigAe, batch, rng| {
                let (skel, conf) = augment(batch, rng);
                let n = batch.len();
                let skel_x = to_std(skel, &s.skeleton, skel_w);
                let conf_x = to_std(conf, &s.config, conf_w);
                let skel_rec = skeleton_ae.decode(skeleton_ae.encode(skel_x.clone())).detach();
                let y = ae.decode(ae.encode(conf_x.clone(), skel_rec.clone()), skel_rec);
                let real = |v: Tensor<2>| decoder.config.invert(v).reshape([n, m, shape.slots, 3]);
                let (ry, rx) = (real(y), real(conf_x));
                let rest = rest_positions(decoder.skeleton.invert(skel_x).reshape([n, j, 3]), &shape.parents);
                let markers = |c: Tensor<4>| skin.skin_rest(rest.clone(), c).reshape([n, 3 * m]) * CM;
                weighted_smooth_l1(
                    ry.clone().reshape([n, conf_w]) * CM,
                    rx.clone().reshape([n, conf_w]) * CM,
                    &config_weights,
                    BETA,
                ) + weighted_smooth_l1(markers(ry), markers(rx), &marker_weights, BETA) * 2.0
            },
        )?;
        nets.config = model;
        reports.push(StageReport { stage: "config".into(), run, resumed });

        // (3-2) the motion: beta1 : beta2 = 1 : 100 on standardised motion and FK joint
        // positions in metres (1 : 1 in centimetres); fed with the true skeleton.
        let (model, run, resumed) = fit(
            nets.motion.clone(),
            w.count,
            &recipe.motion,
            checkpoint(SolverStage::MotionAe).as_deref(),
            SolverStage::MotionAe,
            progress,
            None,
            &|ae: &MotionAe, batch, rng| {
                let n = batch.len();
                let mut x = rows(&motion_std, t * ch, batch, &device).reshape([n, t, ch]);
                // Time reversal with probability 0.5, as the released code augments.
                if rng.next() % 2 == 0 {
                    x = x.flip([1]);
                }
                let skel = rows(&skel_std, skel_w, batch, &device);
                // The motion stage has no configuration: zeros of its width.
                let conf_none = Tensor::<2>::zeros([n, conf_w], &device);
                let y = ae.decode(ae.encode(x.clone().swap_dims(1, 2)), skel.clone(), t).swap_dims(1, 2);
                let d_y = decoder.real(skel.clone(), conf_none.clone(), y.clone());
                let d_x = decoder.real(skel, conf_none, x.clone());
                let (_, py) = decoder.kinematics_every(&d_y, KINEMATIC_STRIDE);
                let (_, px) = decoder.kinematics_every(&d_x, KINEMATIC_STRIDE);
                let k = n * t / KINEMATIC_STRIDE;
                weighted_smooth_l1(y.reshape([n * t, ch]), x.reshape([n * t, ch]), &motion_weights, BETA)
                    + weighted_smooth_l1(
                        py.reshape([k, skel_w]) * CM,
                        px.detach().reshape([k, skel_w]) * CM,
                        &joint_weights,
                        BETA,
                    )
            },
        )?;
        nets.motion = model;
        reports.push(StageReport { stage: "motion".into(), run, resumed });
    }

    // (3-4) the solver through the frozen decoders: alpha 1 : 3 : 4 : 8 on markers,
    // configuration, skeleton and motion, plus the joint positions (as the released code),
    // weighted like the markers; gamma ||Psi|| as Adam's L2 weight decay. The decoders are
    // frozen: gradients pass through them, but only the solver's parameters are stepped.
    let (skeleton_ae, config_ae, motion_ae) = (nets.skeleton.clone(), nets.config.clone(), nets.motion.clone());
    let (model, run, resumed) = fit(
        nets.solver.clone(),
        w.count,
        &recipe.solver,
        checkpoint(SolverStage::Solver).as_deref(),
        SolverStage::Solver,
        progress,
        Some(SOLVER_WEIGHT_DECAY),
        &|solver: &SolverNet, batch, _| {
            let n = batch.len();
            let x = rows(&input_std, shape.input_width(), batch, &device);
            let (zs, zc, zm) = solver.forward(x);
            let decoders = Networks {
                skeleton: skeleton_ae.clone(),
                config: config_ae.clone(),
                motion: motion_ae.clone(),
                solver: solver.clone(),
            };
            let (skel, conf) = decoder.static_parts(&decoders, zs, zc);
            let d = decoder.decode(&decoders, skel, conf, zm);
            let (rot, pos) = decoder.kinematics_every(&d, KINEMATIC_STRIDE);
            let k = t / KINEMATIC_STRIDE;
            let config = d.config.clone().unsqueeze_dim::<5>(1).repeat_dim(1, k).reshape([n * k, m, shape.slots, 3]);
            let markers = skin.skin(rot, pos.clone(), config).reshape([n * k, 3 * m]) * CM;
            let every = |v: &[f32], width: usize| {
                every_frame(rows(v, t * width, batch, &device).reshape([n * t, width, 1]), t, KINEMATIC_STRIDE)
                    .reshape([n * k, width])
                    * CM
            };
            let (clean, joints) = (every(&w.clean, 3 * m), every(&w.joints, 3 * j));
            let motion = rows(&motion_std, t * ch, batch, &device).reshape([n * t, ch]);
            let skel_t = rows(&skel_std, skel_w, batch, &device);
            let conf_t = rows(&conf_std, conf_w, batch, &device);
            let real_skel = |v: Tensor<2>| decoder.skeleton.invert(v) * CM;
            let real_conf = |v: Tensor<2>| decoder.config.invert(v) * CM;
            weighted_smooth_l1(markers, clean, &marker_weights, BETA)
                + weighted_smooth_l1(pos.reshape([n * k, 3 * j]) * CM, joints, &joint_weights, BETA)
                + weighted_smooth_l1(real_conf(d.config_std), real_conf(conf_t), &config_weights, BETA) * 3.0
                + weighted_smooth_l1(real_skel(d.skeleton_std), real_skel(skel_t), &joint_weights, BETA) * 4.0
                + weighted_smooth_l1(d.motion_std.reshape([n * t, ch]), motion, &motion_weights, BETA) * 8.0
        },
    )?;
    nets.solver = model;
    reports.push(StageReport { stage: "solver".into(), run, resumed });
    Ok(reports)
}

/// Every `stride`-th frame of each window.
///
/// # Shapes
/// `x`: `[b window, a, c]`; returns `[b window / stride, a, c]`.
fn every_frame(x: Tensor<3>, window: usize, stride: usize) -> Tensor<3> {
    if stride == 1 {
        return x;
    }
    let [n, a, c] = x.dims();
    let b = n / window;
    let device = x.device();
    let index: Vec<i64> = (0..window).step_by(stride).map(|f| f as i64).collect();
    let t = index.len();
    let index = Tensor::<1, Int>::from_data(TensorData::new(index, [t]), &device);
    x.reshape([b, window, a * c]).select(1, index).reshape([b * t, a, c])
}

/// Marker and joint losses are taken on every this-many frames of a window: forward
/// kinematics and skinning are most of a training step's small tensor operations, and
/// neighbouring frames add little (the motion term covers every frame).
const KINEMATIC_STRIDE: usize = 4;

fn skin_layout_of(set: &TakeSet, shape: &Shape) -> SkinLayout {
    set.takes.first().map(skin_layout).unwrap_or(SkinLayout { slots: shape.slots, joints: vec![], weights: vec![] })
}

/// A take's poses as solved, at the model's rate: what a capture's animation is made of.
#[derive(Clone, Debug)]
pub struct SolvedPoses {
    /// Joints per frame.
    pub joints: usize,
    /// Local rotations (the root's global), frame-major.
    pub local_rotations: Vec<Quat>,
    /// Root positions.
    pub root: Vec<Vec3>,
    /// The take's skeleton offsets (constant; the mean over windows without aggregation).
    pub offsets: Vec<Vec3>,
    /// The marker configuration.
    pub configuration: Vec<Vec<Influence>>,
    /// Without aggregation and without the fit, each window's own skeleton posed and
    /// blended: global joint positions, frame-major. `None` when one skeleton poses the
    /// whole take.
    pub window_positions: Option<Vec<Vec3>>,
}

/// A take solved frame by frame, global, at the model's rate: its poses and what follows
/// from them in every frame.
#[derive(Clone, Debug)]
pub struct SolvedFrames {
    /// The poses as solved.
    pub poses: SolvedPoses,
    /// Global joint rotations, frame-major.
    pub global_rotations: Vec<Quat>,
    /// Global joint positions, frame-major (without aggregation and fit, each window's own
    /// skeleton, blended).
    pub positions: Vec<Vec3>,
    /// The clean markers, frame-major.
    pub markers: Vec<Vec3>,
}

/// Windows are registered and encoded this many at a time, so that an hour-long take holds
/// a few megabytes of network inputs at once, not gigabytes.
const CHUNK_WINDOWS: usize = 256;

/// Windows decoded at a time: a decoded window (its poses, its kinematics in the
/// decoder's intermediates) is a hundred times the size of its input.
const DECODE_WINDOWS: usize = 128;

/// Windows per network batch.
const BATCH_WINDOWS: usize = 128;

/// One pass's windows, registered and encoded: each window's first frame and
/// registration, and the solver's codes (skeleton, configuration, motion) by batch.
type EncodedPass = (Vec<(usize, RigidTransform)>, Vec<(Tensor<2>, Tensor<2>, TensorData)>);

impl MocapSolverModel {
    /// Solves markers gathered in the model's order at the model's rate (frame-major,
    /// invalid where unseen) into a skeleton, its motion and the marker configuration.
    ///
    /// # Errors
    /// If the shapes do not fit the model.
    pub fn solve_markers(
        &self,
        markers: &[Vec3],
        valid: &[bool],
    ) -> Result<(Skeleton, Motion, Vec<Vec<Influence>>), ModelError> {
        Ok(self.animation(self.solve_poses(markers, valid)?))
    }

    /// Solved poses as a skeleton, its motion and the marker configuration.
    pub fn animation(&self, solved: SolvedPoses) -> (Skeleton, Motion, Vec<Vec<Influence>>) {
        let joints = self
            .card
            .joint_names
            .iter()
            .zip(&self.card.joint_parents)
            .zip(&solved.offsets)
            .map(|((name, &parent), &offset)| Joint { name: name.clone(), parent, offset, end_site: None })
            .collect();
        let skeleton = Skeleton { joints };
        // Built around the solve's rotations rather than over a rest pose's: an hour-long
        // take's rotations are 80 MB.
        let translations = solved
            .root
            .iter()
            .flat_map(|&r| std::iter::once(r).chain(skeleton.joints[1..].iter().map(|j| j.offset)))
            .collect();
        let motion = Motion {
            joint_count: solved.joints,
            frame_rate: f64::from(self.card.frame_rate),
            rotations: solved.local_rotations,
            translations,
        };
        (skeleton, motion, solved.configuration)
    }

    /// [`MocapSolverModel::solve_poses`] with every frame's global joints and skinned
    /// markers worked out (for evaluation).
    ///
    /// # Errors
    /// If the shapes do not fit the model.
    pub fn solve_frames(&self, markers: &[Vec3], valid: &[bool]) -> Result<SolvedFrames, ModelError> {
        let mut solved = self.solve_poses(markers, valid)?;
        let (j, frames) = (solved.joints, solved.root.len());
        let body = Body {
            parents: &self.card.joint_parents,
            offsets: &solved.offsets,
            configuration: &solved.configuration,
            pose_prior: None,
        };
        let mut global_rotations = Vec::with_capacity(frames * j);
        let mut positions = Vec::with_capacity(frames * j);
        let mut markers_out = Vec::with_capacity(frames * solved.configuration.len());
        for f in 0..frames {
            let world = body.world(&solved.local_rotations[f * j..(f + 1) * j], solved.root[f]);
            global_rotations.extend(world.iter().map(|(r, _)| *r));
            positions.extend(world.iter().map(|(_, p)| *p));
            markers_out.extend(solved.configuration.iter().map(|c| skin(c, &world)));
        }
        let positions = solved.window_positions.take().unwrap_or(positions);
        Ok(SolvedFrames { poses: solved, global_rotations, positions, markers: markers_out })
    }

    /// Solves markers into blended per-frame poses (see the module documentation).
    ///
    /// # Errors
    /// If the shapes do not fit the model.
    pub fn solve_poses(&self, markers: &[Vec3], valid: &[bool]) -> Result<SolvedPoses, ModelError> {
        let card = &self.card;
        let shape = card.shape();
        let (m, j, t) = (shape.markers, shape.joints, shape.window);
        if markers.len() != valid.len() || !markers.len().is_multiple_of(m) || markers.is_empty() {
            return Err(ModelError::Incompatible(format!(
                "the model solves {m} markers; got {} positions and {} flags",
                markers.len(),
                valid.len()
            )));
        }
        let frames = markers.len() / m;
        // A take shorter than a window is padded with its last frame.
        let (markers, valid) = if frames < t {
            let mut mk = markers.to_vec();
            let mut vd = valid.to_vec();
            for _ in frames..t {
                mk.extend_from_within((frames - 1) * m..frames * m);
                vd.extend_from_within((frames - 1) * m..frames * m);
            }
            (std::borrow::Cow::Owned(mk), std::borrow::Cow::Owned(vd))
        } else {
            (std::borrow::Cow::Borrowed(markers), std::borrow::Cow::Borrowed(valid))
        };
        let padded = frames.max(t);
        let layout = card.layout();
        let inputs =
            RegistrationInputs { layout: &layout, reliability: Some(&self.reliability as &dyn ReliabilityModel) };
        let cleaned = clean_whole_take(&markers, &valid, m, &card.normalisation, false);
        let device = &self.device;
        let width = shape.input_width();

        // Codes of every window, registered and encoded a chunk at a time. The two passes
        // register independently (each follows its own previous window): one per core.
        let encode_pass = |(start, windows): (usize, Vec<WindowSpan>)| -> Result<EncodedPass, ModelError> {
            let mut normaliser = normaliser(card.normalisation.registration, &inputs)
                .map_err(|e| ModelError::Incompatible(e.to_string()))?;
            let (mut spans, mut batches) = (Vec::with_capacity(windows.len()), Vec::new());
            for chunk in windows.chunks(CHUNK_WINDOWS) {
                let mut features = Vec::with_capacity(chunk.len() * width);
                for span in chunk {
                    let cells = (start + span.frames.start) * m..(start + span.frames.end) * m;
                    let window = cleaned.markers(&markers, cells.clone());
                    let local = normaliser.normalise(&window, &cleaned.valid[cells.clone()], m);
                    spans.push((start + span.frames.start, local.transform));
                    features.extend(window_input(&local.markers, &cleaned.valid[cells]));
                }
                card.standardisers.input.apply(&mut features);
                // A feature (a validity flag) nearly constant in training standardises to
                // hundreds of deviations when it flips at run time: bound what the network
                // can be shown.
                features.iter_mut().for_each(|v| *v = v.clamp(-INPUT_BOUND, INPUT_BOUND));
                for batch in features.chunks(BATCH_WINDOWS * width) {
                    let rows = batch.len() / width;
                    let x = Tensor::<2>::from_data(TensorData::new(batch.to_vec(), [rows, width]), device);
                    let (zs, zc, zm) = self.nets.solver.forward(x);
                    // Motion codes wait for the whole take's skeleton and configuration
                    // codes: kept as f16, they are 50 MB an hour rather than 100.
                    batches.push((zs, zc, zm.into_data().convert::<burn::tensor::f16>()));
                }
            }
            Ok((spans, batches))
        };
        let encoded: Vec<EncodedPass> =
            pass_spans(padded, t).into_par_iter().map(encode_pass).collect::<Result<_, _>>()?;
        let (mut spans, mut batches) = (Vec::new(), Vec::new());
        for (s, b) in encoded {
            spans.extend(s);
            batches.extend(b);
        }
        drop(cleaned);
        let n = spans.len();
        let decoder = Decoder::new(&shape, card.direct, &card.standardisers, device);
        // With aggregation, one skeleton and configuration for the take: the per-dimension
        // median of every window's codes, decoded once.
        let aggregated = card.aggregate.then(|| {
            let zs = Tensor::cat(batches.iter().map(|b| b.0.clone()).collect(), 0);
            let zc = Tensor::cat(batches.iter().map(|b| b.1.clone()).collect(), 0);
            decoder.static_parts(&self.nets, median_rows(zs, n), median_rows(zc, n))
        });
        let refinement = &card.refinement;
        let refined = refinement.iterations > 0;
        // With one skeleton per take or a fit, joint positions follow from the final poses;
        // only per-window skeletons need their windows' positions blended.
        let blend_positions = !(card.aggregate || refined);

        // Decode and blend windows in global coordinates, a chunk at a time. A rotation
        // joins its frame's sum on the sum's side of the quaternion double cover.
        let weight = |k: usize| (k.min(t - 1 - k) + 1) as f32;
        let mut rot_acc = vec![glam::Vec4::ZERO; padded * j];
        let mut root_acc = vec![Vec3::ZERO; padded];
        let mut pos_acc = vec![Vec3::ZERO; if blend_positions { padded * j } else { 0 }];
        let mut w_acc = vec![0.0f32; padded];
        let (offset_width, config_width) = (3 * j, 3 * m * shape.slots);
        let (mut offset_sum, mut config_sum) = (vec![0.0f32; offset_width], vec![0.0f32; config_width]);
        let per_chunk = DECODE_WINDOWS.div_ceil(BATCH_WINDOWS);
        let mut first_window = 0;
        // Codes are dropped as they are decoded: a take's motion codes are a hundred
        // megabytes an hour, and the blended poses grow as they go.
        let mut codes = batches.into_iter();
        loop {
            let group: Vec<_> = codes.by_ref().take(per_chunk).collect();
            if group.is_empty() {
                break;
            }
            let zm = Tensor::cat(
                group.iter().map(|b| Tensor::<2>::from_data(b.2.clone().convert::<f32>(), device)).collect(),
                0,
            );
            let rows = zm.dims()[0];
            let (skel_std, conf_std) = match &aggregated {
                Some((skel, conf)) => (skel.clone().repeat_dim(0, rows), conf.clone().repeat_dim(0, rows)),
                None => decoder.static_parts(
                    &self.nets,
                    Tensor::cat(group.iter().map(|b| b.0.clone()).collect(), 0),
                    Tensor::cat(group.iter().map(|b| b.1.clone()).collect(), 0),
                ),
            };
            let d = decoder.decode(&self.nets, skel_std, conf_std, zm);
            let local_positions = if blend_positions { values(decoder.kinematics(&d).1) } else { Vec::new() };
            let local = values(d.local.clone());
            let root = values(d.root.clone());
            for (sum, row) in
                [(&mut offset_sum, values(d.offsets.clone())), (&mut config_sum, values(d.config.clone()))]
            {
                let width = sum.len();
                for (k, v) in row.iter().enumerate() {
                    sum[k % width] += v;
                }
            }
            for (wi, (start, transform)) in spans[first_window..first_window + rows].iter().enumerate() {
                let inverse = transform.inverse();
                for k in 0..t {
                    let f = start + k;
                    let w = weight(k);
                    let row = wi * t + k;
                    for joint in 0..j {
                        let q4 = &local[(row * j + joint) * 4..(row * j + joint) * 4 + 4];
                        let mut q = Quat::from_xyzw(q4[0], q4[1], q4[2], q4[3]).normalize();
                        if joint == 0 {
                            q = inverse.apply_rotation(q);
                        }
                        let cell = f * j + joint;
                        let q = glam::Vec4::from(q);
                        let side = if rot_acc[cell].dot(q) < 0.0 { -w } else { w };
                        rot_acc[cell] += q * side;
                        if blend_positions {
                            let p = &local_positions[(row * j + joint) * 3..(row * j + joint) * 3 + 3];
                            pos_acc[cell] += inverse.apply(Vec3::new(p[0], p[1], p[2])) * w;
                        }
                    }
                    root_acc[f] += inverse.apply(Vec3::new(root[row * 3], root[row * 3 + 1], root[row * 3 + 2])) * w;
                    w_acc[f] += w;
                }
            }
            first_window += rows;
        }
        // Collected into the sums' own allocation (a Vec4 and a Quat have one layout).
        let mut local_rotations: Vec<Quat> =
            rot_acc.into_iter().take(frames * j).map(|v| Quat::from_vec4(v).normalize()).collect();
        let mut root: Vec<Vec3> = root_acc.iter().zip(&w_acc).take(frames).map(|(p, &w)| *p / w.max(1e-6)).collect();
        let window_positions = blend_positions
            .then(|| (0..frames * j).map(|c| pos_acc[c] / w_acc[c / j].max(1e-6)).collect::<Vec<Vec3>>());

        // The take's skeleton and configuration: the aggregated one, or the mean over windows.
        let mean =
            |sum: &[f32]| -> Vec<Vec3> { sum.chunks(3).map(|c| Vec3::new(c[0], c[1], c[2]) / n as f32).collect() };
        let mut offsets = mean(&offset_sum);
        offsets[0] = Vec3::ZERO;
        let conf = mean(&config_sum);
        let configuration: Vec<Vec<Influence>> = (0..m)
            .map(|marker| {
                (0..shape.slots)
                    .filter(|&k| card.skin.weights[marker * shape.slots + k] > 0.0)
                    .map(|k| Influence {
                        joint: card.skin.joints[marker * shape.slots + k],
                        weight: card.skin.weights[marker * shape.slots + k],
                        offset: conf[marker * shape.slots + k],
                    })
                    .collect()
            })
            .collect();
        let (markers, valid) = (&markers[..frames * m], &valid[..frames * m]);
        let (offsets, configuration) = fit_take(
            &card.joint_parents,
            card.pose_prior.as_ref(),
            offsets,
            configuration,
            &mut local_rotations,
            &mut root,
            markers,
            valid,
            refinement,
        );
        Ok(SolvedPoses { joints: j, local_rotations, root, offsets, configuration, window_positions })
    }
}

/// The per-column median of the first `n` rows, as one row.
fn median_rows(x: Tensor<2>, n: usize) -> Tensor<2> {
    let [_, width] = x.dims();
    let device = x.device();
    let v = values(x);
    let median: Vec<f32> = (0..width)
        .map(|k| {
            let mut col: Vec<f32> = (0..n).map(|r| v[r * width + k]).collect();
            col.sort_by(f32::total_cmp);
            col[col.len() / 2]
        })
        .collect();
    Tensor::from_data(TensorData::new(median, [1, width]), &device)
}

#[cfg(test)]
mod profile {
    use super::*;

    /// Times the pieces of one solver training step (run with `--ignored --nocapture`).
    #[test]
    #[ignore]
    fn profile_step() {
        let device = Device::flex().autodiff();
        let parents: Vec<Option<usize>> = mocap_synth::rig::Rig::body24().joints().iter().map(|j| j.parent).collect();
        let shape = Shape::new(&parents, 41, 2, 64);
        let sizes = NetworkSizes::new();
        let nets = Networks::new(&shape, &sizes, false, &device);
        let widths = shape.widths(&sizes, false);
        let n = 64;
        let t = Instant::now();
        let x = Tensor::<2>::random([n, widths.input], burn::tensor::Distribution::Normal(0.0, 1.0), &device);
        let (zs, zc, zm) = nets.solver.forward(x);
        let l = zs.clone().mean() + zc.clone().mean() + zm.clone().mean();
        let _ = l.backward();
        println!("solver mlp fwd+bwd {:?}", t.elapsed());
        let t = Instant::now();
        let (zs, zc, zm) = nets.solver.forward(Tensor::random(
            [n, widths.input],
            burn::tensor::Distribution::Normal(0.0, 1.0),
            &device,
        ));
        let skel = nets.skeleton.decode(zs);
        let motion = nets.motion.decode(zm, skel.clone(), 64);
        let l = motion.mean() + nets.config.decode(zc, skel).mean();
        let _ = l.backward();
        println!("+ decoders fwd+bwd {:?}", t.elapsed());
        let t = Instant::now();
        let local =
            Tensor::<3>::random([n * 64, 24, 4], burn::tensor::Distribution::Normal(0.0, 1.0), &device).require_grad();
        let root = Tensor::<2>::zeros([n * 64, 3], &device);
        let off = Tensor::<3>::random([n * 64, 24, 3], burn::tensor::Distribution::Normal(0.0, 0.1), &device);
        let (rot, pos) = forward_kinematics(local.clone(), root.clone(), off.clone(), &parents);
        let l = pos.clone().mean() + rot.clone().mean();
        let _ = l.backward();
        println!("fk fwd+bwd {:?}", t.elapsed());
        let (rot, pos) = forward_kinematics(local, root, off, &parents);
        let t = Instant::now();
        let skin = SkinLayout { slots: 2, joints: (0..82).map(|k| k % 24).collect(), weights: vec![0.5; 82] };
        let c = Tensor::<4>::random([n * 64, 41, 2, 3], burn::tensor::Distribution::Normal(0.0, 0.1), &device)
            .require_grad();
        let m = skin.skin(rot, pos, c);
        let _ = m.mean().backward();
        println!("lbs fwd+bwd {:?}", t.elapsed());
    }
}
