/*!
The Holden 2018 baseline as a whole: training it (with its F_MR when registration is R2) on
synthetic takes, saving and loading the model, and solving a take.

A model is a folder:
- `model.json`: the [`ModelCard`] (marker and joint names, reference layout, normalisation,
  smoothing, what training measured);
- `holden.bpk` + `holden.json`: the per-frame network and its standardisations;
- `reliability.bpk` + `reliability.json`: F_MR, present when the normalisation uses R2.

Solving runs the normalisation of [`crate::normalise`], the network per frame, maps its
output back to global coordinates, optionally smooths it over time (Savitzky-Golay), and
orthogonalises the rotation matrices (SVD) before taking local rotations.
*/

use crate::capture::SolveOptions;
use crate::data::{
    Examples, TakeSet, clean_takes, holden_examples, holden_features, reliability_examples, rest_markers,
};
use crate::inference::{
    HoldenNet, ModelError, Network, ReliabilityNet, ReliabilityScore, local_rotations, orthogonalise, score_reliability,
};
use crate::interface::{Animation, Solution, Solver};
use crate::normalise::{
    Normalisation, RegistrationInputs, RegistrationStrategy, clean_windows, normaliser, window_spans,
};
use crate::registration::{FrameChoice, ReferenceLayout, ReliabilityModel, RigidTransform};
use crate::smoothing::SavitzkyGolay;
use crate::training::{Loss, Progress, TrainDevice, TrainReport, TrainingConfig, train, train_reliability};
use mocap_core::{Joint, Motion, Quat, Skeleton, Vec3};
use mocap_synth::markerset::{Influence, MarkerSet, skin};
use mocap_synth::shard::{Split, TakeRecord};
use std::collections::VecDeque;
use std::ops::Range;

/// The `kind` of a Holden-baseline [`ModelCard`].
pub const KIND: &str = "holden2018";

/// What a model folder's `model.json` says.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct ModelCard {
    /// Which solver ([`KIND`]).
    pub kind: String,
    /// Marker names, in the order the network takes them.
    pub marker_names: Vec<String>,
    /// Joint names, in the order the network predicts them.
    pub joint_names: Vec<String>,
    /// Parent of each joint.
    pub joint_parents: Vec<Option<usize>>,
    /// Indices of the reference markers.
    pub reference_markers: Vec<usize>,
    /// Their rest layout, metres.
    pub reference_rest: Vec<[f32; 3]>,
    /// How markers are normalised.
    pub normalisation: Normalisation,
    /// Frame rate of the training takes; takes are solved at this rate.
    pub frame_rate: f32,
    /// The mean marker configuration of the training takes (each marker's rest-pose
    /// position), used when solving a capture whose configuration is not known.
    pub rest_markers: Vec<[f32; 3]>,
    /// The mean rest offset of each joint from its parent over the training takes: the
    /// solved skeleton's proportions, scaled per bone to the solved lengths.
    pub rest_offsets: Vec<[f32; 3]>,
    /// The default temporal smoothing of the output (`None`: per-frame output as is).
    pub smoothing: Option<SavitzkyGolay>,
    /// What training measured.
    pub training: serde_json::Value,
}

impl ModelCard {
    /// The reference layout registration fits to.
    pub fn layout(&self) -> ReferenceLayout {
        ReferenceLayout {
            markers: self.reference_markers.clone(),
            rest: self.reference_rest.iter().map(|&p| Vec3::from_array(p)).collect(),
        }
    }
}

/// A trained Holden baseline.
#[derive(Clone, Debug)]
pub struct HoldenModel {
    /// Names, layout, normalisation.
    pub card: ModelCard,
    /// The per-frame network.
    pub net: HoldenNet,
    /// F_MR (for R2).
    pub reliability: Option<ReliabilityNet>,
    /// How it solves through [`Solver`] (the card's smoothing and the mean configuration
    /// unless changed).
    pub solving: HoldenSolving,
}

/// Which marker configuration the Holden baseline is given.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum Configuration {
    /// The take's true configuration (an oracle: a user does not have it).
    True,
    /// The training set's mean configuration (what `mocap solve --solver holden` has).
    Mean,
}

/// The Holden baseline's choices when it solves through [`Solver`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HoldenSolving {
    /// Temporal smoothing of its output.
    pub smoothing: Option<SavitzkyGolay>,
    /// The marker configuration it is given for synthetic takes (a capture's is never
    /// known: captures always get the mean).
    pub configuration: Configuration,
}

impl HoldenSolving {
    /// The card's smoothing and the mean configuration: what a user's solve has.
    pub fn of(card: &ModelCard) -> HoldenSolving {
        HoldenSolving { smoothing: card.smoothing, configuration: Configuration::Mean }
    }
}

/// A solved take, frame-major (`frame * joints + joint`), in global coordinates.
#[derive(Clone, Debug)]
pub struct SolvedTake {
    /// Joint count.
    pub joints: usize,
    /// Global joint positions, metres.
    pub positions: Vec<Vec3>,
    /// Local joint rotations (relative to the parent).
    pub local_rotations: Vec<Quat>,
    /// How each window was registered.
    pub registration: Vec<FrameChoice>,
}

impl SolvedTake {
    /// Global joint rotations, from the local ones (`parents`: the model's, parents first).
    /// Not kept beside them: an hour-long take's are 80 MB that a capture's solve never reads.
    pub fn global_rotations(&self, parents: &[Option<usize>]) -> Vec<Quat> {
        let mut global: Vec<Quat> = Vec::with_capacity(self.local_rotations.len());
        for frame in self.local_rotations.chunks(self.joints) {
            let first = global.len();
            for (k, (&local, parent)) in frame.iter().zip(parents).enumerate() {
                global.push(match parent {
                    Some(p) => global[first + p] * local,
                    None => local,
                });
                debug_assert!(parent.is_none_or(|p| p < k), "parents come first");
            }
        }
        global
    }
}

impl HoldenModel {
    pub(crate) fn checked(
        card: ModelCard,
        net: HoldenNet,
        reliability: Option<ReliabilityNet>,
    ) -> Result<HoldenModel, ModelError> {
        let (m, j) = (card.marker_names.len(), card.joint_names.len());
        let bad = |what: String| Err(ModelError::Incompatible(what));
        if net.0.input_width() != 7 * m || net.0.output_width() != 12 * j {
            return bad(format!(
                "the network takes {} inputs and gives {} outputs; {m} markers and {j} joints need {} and {}",
                net.0.input_width(),
                net.0.output_width(),
                7 * m,
                12 * j
            ));
        }
        if card.normalisation.registration == RegistrationStrategy::Reliable && reliability.is_none() {
            return bad("the model registers with R2 but has no reliability network (reliability.bpk)".into());
        }
        if let Some(r) = &reliability
            && (r.0.input_width() != 4 * m || r.0.output_width() != card.reference_markers.len())
        {
            return bad("the reliability network does not fit the marker set".into());
        }
        let solving = HoldenSolving::of(&card);
        Ok(HoldenModel { card, net, reliability, solving })
    }

    /// Solves a take: `markers` and `valid` frame-major over the model's markers, `rest` the
    /// marker configuration (each marker's rest-pose position), `smoothing` over time.
    ///
    /// # Errors
    /// If the shapes do not fit the model.
    pub fn solve(
        &self,
        markers: &[Vec3],
        valid: &[bool],
        rest: &[Vec3],
        smoothing: Option<SavitzkyGolay>,
    ) -> Result<SolvedTake, ModelError> {
        let (m, j) = (self.card.marker_names.len(), self.card.joint_names.len());
        if markers.len() != valid.len() || !markers.len().is_multiple_of(m) || rest.len() != m {
            return Err(ModelError::Incompatible(format!(
                "the model solves {m} markers; got {} positions, {} flags and {} rest positions",
                markers.len(),
                valid.len(),
                rest.len()
            )));
        }
        let frames = markers.len() / m;
        let layout = self.card.layout();
        let reliability = self.reliability.as_ref().map(|r| r as &dyn ReliabilityModel);
        let inputs = RegistrationInputs { layout: &layout, reliability };
        let mut normaliser = normaliser(self.card.normalisation.registration, &inputs)
            .map_err(|e| ModelError::Incompatible(e.to_string()))?;
        let config = self.card.normalisation.outlier_config();
        // Windows are cleaned, registered and run a chunk at a time, and their outputs
        // smoothed and turned into joints as they come, so an hour-long take holds a
        // chunk's windows, features and outputs, not the whole take's (a gigabyte). The
        // network still sees whole pieces of `PREDICT_FRAMES` frames counted from the
        // take's start, whatever the chunks.
        let mut solved = SolvedTake {
            joints: j,
            positions: Vec::with_capacity(frames * j),
            local_rotations: Vec::with_capacity(frames * j),
            registration: Vec::new(),
        };
        let parents = &self.card.joint_parents;
        let mut add_joints = |row: &[f32]| {
            let global: Vec<Quat> = row.chunks(12).map(orthogonalise).collect();
            solved.local_rotations.extend(local_rotations(&global, parents));
            solved.positions.extend(row.chunks(12).map(|v| Vec3::new(v[9], v[10], v[11])));
        };
        let mut smoother = smoothing.map(|filter| filter.stream(12 * j, frames));
        // Each predicted frame's window registration, in frame order.
        let mut registered: VecDeque<(Range<usize>, RigidTransform)> = VecDeque::new();
        let mut next_frame = 0;
        let mut take_outputs = |mut outputs: Vec<f32>, registered: &mut VecDeque<(Range<usize>, RigidTransform)>| {
            for row in outputs.chunks_mut(12 * j) {
                // Back to global coordinates before anything mixes frames of different windows.
                let (owned, transform) = registered.front().expect("every predicted frame's window is registered");
                let inverse = transform.inverse();
                let r = glam::Mat3::from_quat(inverse.rotation);
                for joint in row.chunks_mut(12) {
                    let rows = glam::Mat3::from_cols_array(&joint[..9].try_into().expect("9 values")).transpose();
                    let global = (r * rows).transpose().to_cols_array();
                    joint[..9].copy_from_slice(&global);
                    let p = inverse.apply(Vec3::new(joint[9], joint[10], joint[11]));
                    joint[9..].copy_from_slice(&p.to_array());
                }
                next_frame += 1;
                if next_frame >= owned.end {
                    registered.pop_front();
                }
                match smoother.as_mut() {
                    Some(stream) => stream.push(row, &mut add_joints),
                    None => add_joints(row),
                }
            }
        };
        let mut registration = Vec::new();
        let mut features: Vec<f32> = Vec::new();
        let piece = PREDICT_FRAMES * 7 * m;
        for chunk in window_spans(frames, self.card.normalisation.window).chunks(CHUNK_WINDOWS) {
            for (span, cleaned) in chunk.iter().zip(clean_windows(chunk, markers, valid, m, &config)) {
                let local = normaliser.normalise(&cleaned.markers, &cleaned.valid, m);
                for f in span.owned.clone() {
                    let cells = (f - span.frames.start) * m..(f - span.frames.start + 1) * m;
                    features.extend(holden_features(&local.markers[cells.clone()], &cleaned.valid[cells], rest));
                }
                registered.push_back((span.owned.clone(), local.transform));
                registration.push(local.choice);
            }
            let whole = features.len() - features.len() % piece;
            for chunk in features[..whole].chunks(piece) {
                take_outputs(self.net.0.predict(chunk), &mut registered);
            }
            features.drain(..whole);
        }
        if !features.is_empty() {
            take_outputs(self.net.0.predict(&features), &mut registered);
        }
        solved.registration = registration;
        Ok(solved)
    }

    /// Solves a synthetic take with its own marker configuration.
    ///
    /// # Errors
    /// If the take does not fit the model.
    pub fn solve_take(
        &self,
        set: &TakeSet,
        take: &TakeRecord,
        markers: &[Vec3],
        valid: &[bool],
        smoothing: Option<SavitzkyGolay>,
    ) -> Result<SolvedTake, ModelError> {
        self.solve(markers, valid, &rest_markers(&set.meta, take), smoothing)
    }
}

/// Windows cleaned and registered at a time by [`HoldenModel::solve`].
const CHUNK_WINDOWS: usize = 256;

/// Frames the baseline's network runs at a time.
const PREDICT_FRAMES: usize = 4096;

/// The mean marker configuration (rest-pose marker positions) and mean joint rest offsets
/// of `takes`: what a model assumes of a capture it knows nothing about.
pub fn mean_configuration(set: &TakeSet, takes: &[&TakeRecord]) -> (Vec<[f32; 3]>, Vec<[f32; 3]>) {
    let mean = |rows: Vec<Vec<Vec3>>| -> Vec<[f32; 3]> {
        let n = rows.len().max(1) as f32;
        let width = rows.first().map_or(0, Vec::len);
        (0..width).map(|i| (rows.iter().map(|r| r[i]).sum::<Vec3>() / n).to_array()).collect()
    };
    (
        mean(takes.iter().map(|t| rest_markers(&set.meta, t)).collect()),
        mean(takes.iter().map(|t| t.skeleton_offsets.clone()).collect()),
    )
}

impl HoldenModel {
    /// Solves markers already gathered in the model's order at the model's rate
    /// (frame-major, invalid where unseen) with the model's mean marker configuration;
    /// [`HoldenModel::animation`] makes the result a skeleton and its motion.
    ///
    /// # Errors
    /// If the shapes do not fit the model.
    pub fn solve_markers(
        &self,
        markers: &[Vec3],
        valid: &[bool],
        smoothing: Option<SavitzkyGolay>,
    ) -> Result<SolvedTake, ModelError> {
        let rest: Vec<Vec3> = self.card.rest_markers.iter().map(|&p| Vec3::from_array(p)).collect();
        self.solve(markers, valid, &rest, smoothing)
    }

    /// The skeleton of a solve (the model's, its bones scaled to the median solved
    /// lengths), its motion at the model's rate and the marker configuration.
    pub fn animation(&self, solved: SolvedTake) -> (Skeleton, Motion, Vec<Vec<Influence>>) {
        let SolvedTake { joints: j, positions, local_rotations, .. } = solved;
        let parents = &self.card.joint_parents;
        let joints = parents
            .iter()
            .enumerate()
            .map(|(i, parent)| {
                let mean = Vec3::from_array(self.card.rest_offsets[i]);
                let offset = match parent {
                    None => Vec3::ZERO,
                    Some(p) => {
                        let mut lengths: Vec<f32> = positions.chunks(j).map(|f| f[i].distance(f[*p])).collect();
                        lengths.sort_by(f32::total_cmp);
                        let median = lengths.get(lengths.len() / 2).copied().unwrap_or(mean.length());
                        mean.normalize_or_zero() * median
                    }
                };
                Joint { name: self.card.joint_names[i].clone(), parent: *parent, offset, end_site: None }
            })
            .collect();
        let skeleton = Skeleton { joints };
        // Built around the solve's rotations rather than over a rest pose's: an hour-long
        // take's rotations are 80 MB.
        let translations = positions
            .chunks(j)
            .flat_map(|frame| {
                skeleton
                    .joints
                    .iter()
                    .zip(frame)
                    .map(|(joint, &p)| if joint.parent.is_none() { p } else { joint.offset })
            })
            .collect();
        drop(positions);
        let motion = Motion {
            joint_count: j,
            frame_rate: f64::from(self.card.frame_rate),
            rotations: local_rotations,
            translations,
        };
        let configuration = self.configuration_for(&skeleton);
        (skeleton, motion, configuration)
    }

    /// The marker configuration the baseline assumes on its mean skeleton.
    pub fn assumed_configuration(&self) -> Vec<Vec<Influence>> {
        let joints = self
            .card
            .joint_parents
            .iter()
            .enumerate()
            .map(|(i, &parent)| Joint {
                name: self.card.joint_names[i].clone(),
                parent,
                offset: Vec3::from_array(self.card.rest_offsets[i]),
                end_site: None,
            })
            .collect();
        self.configuration_for(&Skeleton { joints })
    }

    /// The marker configuration the baseline assumes: the `cmu41` set's joints, weights
    /// and offsets for markers it names; any other marker rigidly on the joint nearest its
    /// mean rest position.
    fn configuration_for(&self, skeleton: &Skeleton) -> Vec<Vec<Influence>> {
        let set = MarkerSet::cmu41();
        let rest_joints = skeleton.rest_positions();
        self.card
            .marker_names
            .iter()
            .zip(&self.card.rest_markers)
            .map(|(name, &rest)| match set.index(name) {
                Some(k) if set.rig == "body24" && self.card.joint_names.len() == rest_joints.len() => {
                    set.markers[k].influences.clone()
                }
                _ => {
                    let rest = Vec3::from_array(rest);
                    let joint = (0..rest_joints.len())
                        .min_by(|&a, &b| rest_joints[a].distance(rest).total_cmp(&rest_joints[b].distance(rest)))
                        .unwrap_or(0);
                    vec![Influence { joint, weight: 1.0, offset: rest - rest_joints[joint] }]
                }
            })
            .collect()
    }
}

/// How to train a baseline.
#[derive(Clone, Debug)]
pub struct HoldenTraining {
    /// The normalisation it is trained (and later solved) with.
    pub normalisation: Normalisation,
    /// F_MR's training run (used when the registration is R2).
    pub reliability: TrainingConfig,
    /// The baseline network's training run.
    pub network: TrainingConfig,
    /// Every how many frames of a take an example is cut.
    pub stride: usize,
    /// The smoothing saved as the model's default.
    pub smoothing: Option<SavitzkyGolay>,
    /// Where F_MR and the network train.
    pub device: TrainDevice,
}

impl Default for HoldenTraining {
    /// The shipped model's recipe, scaled to this project's CPU budget: F_MR 256 x 2, the
    /// baseline 512 x 3 (Holden: 2048 x 5-6), every 2nd frame.
    fn default() -> Self {
        HoldenTraining {
            normalisation: Normalisation::default(),
            reliability: TrainingConfig::new().with_hidden(256).with_blocks(2).with_steps(4000).with_log_every(100),
            network: TrainingConfig::new()
                .with_hidden(512)
                .with_blocks(3)
                .with_steps(100_000)
                .with_learning_rate(1e-3)
                .with_final_learning_rate(5e-5)
                .with_log_every(200),
            stride: 2,
            smoothing: Some(SavitzkyGolay::default()),
            device: TrainDevice::Cpu,
        }
    }
}

/// Scores F_MR on the validation takes of `set` (cleaned like the training takes) against
/// the constant predictor that always says each reference marker's training-set mean.
pub fn validate_reliability(
    set: &TakeSet,
    net: &ReliabilityNet,
    train: &Examples,
    recipe: &HoldenTraining,
) -> Option<ReliabilityScore> {
    let takes = set.split(Split::Validation);
    if takes.is_empty() || train.is_empty() {
        return None;
    }
    let cleaned = clean_takes(set, &takes, &recipe.normalisation);
    let examples = reliability_examples(set, &takes, &cleaned, recipe.stride);
    Some(score_reliability(net, &examples, &train.target_means()))
}

/// A stage of [`train_holden`], for progress display.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    /// Outlier handling of the training takes.
    Cleaning,
    /// Training F_MR.
    Reliability,
    /// Registering the windows and cutting the baseline's examples.
    Examples,
    /// Training the baseline network.
    Network,
}

impl Stage {
    /// A short name for progress messages.
    pub fn name(self) -> &'static str {
        match self {
            Stage::Cleaning => "outliers",
            Stage::Reliability => "F_MR",
            Stage::Examples => "register",
            Stage::Network => "network",
        }
    }
}

/// What [`train_holden`] measured.
#[derive(Clone, Debug, serde::Serialize)]
pub struct HoldenTrainingReport {
    /// Training takes and the examples cut from them.
    pub takes: usize,
    /// Baseline examples.
    pub examples: usize,
    /// Seconds spent on outlier handling and registration.
    pub preparation_seconds: f32,
    /// F_MR's run (absent without R2).
    pub reliability: Option<TrainReport>,
    /// F_MR against the constant predictor on the validation split (absent without R2 or
    /// without validation takes).
    pub reliability_validation: Option<ReliabilityScore>,
    /// The baseline's run.
    pub network: TrainReport,
}

/// Trains a baseline (and its F_MR for R2) on the training split of `set`.
///
/// # Errors
/// If the set has no training takes.
pub fn train_holden(
    set: &TakeSet,
    recipe: &HoldenTraining,
    progress: &mut dyn FnMut(Stage, Option<Progress>),
) -> Result<(HoldenModel, HoldenTrainingReport), ModelError> {
    let device = recipe.device.autodiff_device()?;
    let takes = set.split(Split::Train);
    if takes.is_empty() {
        return Err(ModelError::Incompatible("the data holds no training takes".into()));
    }
    let start = std::time::Instant::now();
    progress(Stage::Cleaning, None);
    let cleaned = clean_takes(set, &takes, &recipe.normalisation);
    let mut preparation = start.elapsed().as_secs_f32();

    let reliability = if recipe.normalisation.registration == RegistrationStrategy::Reliable {
        progress(Stage::Reliability, None);
        let examples = reliability_examples(set, &takes, &cleaned, recipe.stride);
        let (net, report) =
            train_reliability(&examples, &recipe.reliability, &device, &mut |p| progress(Stage::Reliability, Some(p)));
        let score = validate_reliability(set, &net, &examples, recipe);
        Some((net, report, score))
    } else {
        None
    };

    progress(Stage::Examples, None);
    let t = std::time::Instant::now();
    let reliability_model = reliability.as_ref().map(|(r, _, _)| r as &dyn ReliabilityModel);
    let examples: Examples =
        holden_examples(set, &takes, cleaned, recipe.normalisation.registration, reliability_model, recipe.stride)
            .map_err(|e| ModelError::Incompatible(e.to_string()))?;
    preparation += t.elapsed().as_secs_f32();

    let trained = train(&examples, Loss::L1, &recipe.network, &device, &mut |p| progress(Stage::Network, Some(p)));
    let report = HoldenTrainingReport {
        takes: takes.len(),
        examples: examples.len(),
        preparation_seconds: preparation,
        reliability: reliability.as_ref().map(|(_, r, _)| r.clone()),
        reliability_validation: reliability.as_ref().and_then(|(_, _, s)| s.clone()),
        network: trained.report.clone(),
    };
    let net = HoldenNet(Network::new(trained, recipe.network.hidden, recipe.network.blocks));
    let layout = set.reference_layout();
    let (rest_markers, rest_offsets) = mean_configuration(set, &takes);
    let card = ModelCard {
        kind: KIND.into(),
        marker_names: set.meta.marker_names.clone(),
        joint_names: set.meta.joint_names.clone(),
        joint_parents: set.meta.joint_parents.clone(),
        reference_markers: layout.markers,
        reference_rest: layout.rest.iter().map(|p| p.to_array()).collect(),
        normalisation: recipe.normalisation,
        frame_rate: takes[0].frame_rate,
        rest_markers,
        rest_offsets,
        smoothing: recipe.smoothing,
        training: serde_json::json!({
            "network": { "hidden": recipe.network.hidden, "blocks": recipe.network.blocks,
                         "batch_size": recipe.network.batch_size, "learning_rate": recipe.network.learning_rate,
                         "final_learning_rate": recipe.network.final_learning_rate },
            "stride": recipe.stride,
            "device": recipe.device.name(),
            "report": &report,
        }),
    };
    let solving = HoldenSolving::of(&card);
    Ok((HoldenModel { card, net, reliability: reliability.map(|(r, _, _)| r), solving }, report))
}

impl Solver for HoldenModel {
    fn marker_names(&self) -> &[String] {
        &self.card.marker_names
    }

    fn joint_names(&self) -> &[String] {
        &self.card.joint_names
    }

    fn reference_markers(&self) -> &[usize] {
        &self.card.reference_markers
    }

    fn frame_rate(&self) -> f32 {
        self.card.frame_rate
    }

    /// With the mean configuration; smoothed by [`HoldenSolving::smoothing`] unless
    /// `options` turn smoothing off.
    fn solve_animation(
        &self,
        markers: Vec<Vec3>,
        valid: Vec<bool>,
        options: &SolveOptions,
    ) -> Result<Animation, ModelError> {
        let smoothing = if options.smoothing { self.solving.smoothing } else { None };
        let solved = self.solve_markers(&markers, &valid, smoothing)?;
        drop((markers, valid));
        Ok(self.animation(solved))
    }

    fn solve_synthetic(
        &self,
        set: &TakeSet,
        take: &TakeRecord,
        raw: &[Vec3],
        valid: &[bool],
    ) -> Result<Solution, ModelError> {
        let smoothing = self.solving.smoothing;
        match self.solving.configuration {
            Configuration::True => {
                let solved = self.solve_take(set, take, raw, valid, smoothing)?;
                let rotations = solved.global_rotations(&self.card.joint_parents);
                Ok(Solution { rotations, positions: solved.positions, markers: None })
            }
            Configuration::Mean => {
                let rest: Vec<Vec3> = self.card.rest_markers.iter().map(|&p| Vec3::from_array(p)).collect();
                let solved = self.solve(raw, valid, &rest, smoothing)?;
                let configuration = self.assumed_configuration();
                let j = solved.joints;
                let mut markers = Vec::with_capacity(raw.len());
                let rotations = solved.global_rotations(&self.card.joint_parents);
                for (r, p) in rotations.chunks(j).zip(solved.positions.chunks(j)) {
                    let world: Vec<(Quat, Vec3)> = r.iter().copied().zip(p.iter().copied()).collect();
                    markers.extend(configuration.iter().map(|c| skin(c, &world)));
                }
                Ok(Solution { rotations, positions: solved.positions, markers: Some(markers) })
            }
        }
    }

    fn inputs(&self) -> &'static str {
        match self.solving.configuration {
            Configuration::True => "raw markers + the take's true marker configuration",
            Configuration::Mean => "raw markers + the training set's mean marker configuration",
        }
    }
}
