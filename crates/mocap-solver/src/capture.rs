/*!
One call solves a labelled marker capture, whichever solver: `mocap solve`, the C ABI and
the Blender add-on all go through [`Model::solve_capture`], which solves through the model's
[`Solver`] impl, so a new solver reaches every one of them without code of its own.

The capture's labels are matched to the model's markers (case-insensitive, any `Subject:`
prefix ignored); a model marker the capture lacks is occluded for the whole take, and points
the model does not know are ignored (and named in [`SolvedCapture::ignored`]). The capture
is solved at the model's frame rate and everything is resampled back, so the result covers
every frame of the capture at its own rate. [`Model::solve_capture_owned`] is the same solve
for a caller that can hand the take over: it is turned upright and relabelled in place rather
than on copies, and comes back as solved ([`AsSolved`]).
*/

use crate::baseline::HoldenModel;
use crate::inference::ModelError;
pub use crate::interface::Solver;
use crate::interface::SuitMarkers;
use crate::refine::Refinement;
use crate::registration::marker_reliability;
use crate::relabel::{Moves, Relabel, find_relabels, relabel_in_place};
use crate::solver::MocapSolverModel;
use crate::suit::{SuitMatch, check_inputs, choose_suit, match_suit};
use glam::{DQuat, DVec3};
use mocap_core::orient::{Assumption, body_assumption};
use mocap_core::{MarkerTake, Motion, Skeleton, Vec3};
use mocap_synth::markerset::{Influence, MarkerSet, skin};
use mocap_synth::retarget::retarget;
use mocap_synth::rig::{JointMap, Rig};
use std::borrow::Cow;

/// Which solver a model is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum SolverKind {
    /// MoCap-Solver (Chen et al. 2021): skeleton, marker configuration and motion from the
    /// raw markers, the default.
    MocapSolver,
    /// The Holden 2018 per-frame baseline with the training set's mean marker configuration.
    Holden,
}

impl SolverKind {
    /// The solver front ends use unless told otherwise.
    pub const DEFAULT: SolverKind = SolverKind::MocapSolver;

    /// The name used on command lines and in reports: `mocap-solver`, `holden`.
    pub fn name(self) -> &'static str {
        match self {
            SolverKind::MocapSolver => "mocap-solver",
            SolverKind::Holden => "holden",
        }
    }
}

impl std::str::FromStr for SolverKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "mocap-solver" | "mocapsolver" | "ms" => Ok(SolverKind::MocapSolver),
            "holden" | "holden2018" => Ok(SolverKind::Holden),
            _ => Err(format!("{s:?}: expected mocap-solver or holden")),
        }
    }
}

/// A trained solver of either kind.
#[derive(Debug)]
pub enum Model {
    /// MoCap-Solver.
    MocapSolver(Box<MocapSolverModel>),
    /// The Holden baseline.
    Holden(Box<HoldenModel>),
}

/// How to solve.
#[derive(Clone, Debug)]
pub struct SolveOptions {
    /// Temporal smoothing where the model has a default filter (the Holden baseline's
    /// Savitzky-Golay; MoCap-Solver blends overlapping windows instead).
    pub smoothing: bool,
    /// The suit the capture wears; `None`: the shipped suit its labels fit best
    /// ([`crate::suit::choose_suit`]).
    pub suit: Option<MarkerSet>,
    /// MoCap-Solver's per-take calibration holds each left bone near its right twin's
    /// mirror image ([`Refinement::with_symmetric_bones`]), whichever model solves the suit.
    pub symmetric_bones: bool,
}

impl SolveOptions {
    /// A model's per-take fit, `refinement`, as these options change it.
    pub fn refinement(&self, refinement: Refinement) -> Refinement {
        if self.symmetric_bones { refinement.with_symmetric_bones() } else { refinement }
    }
}

impl Default for SolveOptions {
    fn default() -> Self {
        SolveOptions { smoothing: true, suit: None, symmetric_bones: false }
    }
}

/// A capture solved into a skeleton animation and clean markers.
#[derive(Clone, Debug)]
pub struct SolvedCapture {
    /// The solver that produced it.
    pub solver: SolverKind,
    /// The solved skeleton (constant bone lengths over the take).
    pub skeleton: Skeleton,
    /// Local rotations and the root's path, every frame of the capture at its rate.
    pub motion: Motion,
    /// The marker configuration: for each model marker, its joints, weights and offsets
    /// (in the joint's rest frame, metres).
    pub configuration: Vec<Vec<Influence>>,
    /// For each solved marker, the capture's column (label index) that holds it.
    pub columns: Vec<Option<usize>>,
    /// Solved markers found in the capture: (suit name, capture label).
    pub matched: Vec<(String, String)>,
    /// Markers of the suit the capture lacks (solved as always occluded).
    pub missing: Vec<String>,
    /// Capture labels the suit does not know (passed through, not solved).
    pub ignored: Vec<String>,
    /// The solved markers' names: the suit's, in its order.
    pub markers: Vec<String>,
    /// The suit solved, and how it was chosen.
    pub suit: SuitChoice,
    /// What the labelled body overruled in the capture's declared (or undeclared) up axis
    /// and unit ([`mocap_core::orient::body_assumption`]): the capture was turned and scaled
    /// by it before solving, so the solve is in that frame. Its warnings are for the user.
    pub assumed: Option<Assumption>,
    /// Points the capture's labeller gave the wrong label, found by a first solve and
    /// solved as the markers they are ([`crate::relabel`]); residuals and clean markers
    /// count them so.
    pub relabels: Vec<Relabel>,
}

/// A capture in the frame its solve worked in (turned upright and rescaled where the solve
/// assumed so): what [`Model::solve_capture_owned`] gives back. [`SolvedCapture`]'s methods
/// read it as it is, where a take as given is turned on a copy first.
#[derive(Clone, Debug)]
pub struct AsSolved(MarkerTake);

impl AsSolved {
    /// The take, as solved.
    pub fn take(&self) -> &MarkerTake {
        &self.0
    }
}

/// A capture [`SolvedCapture`]'s methods read: the take given to the solve, or the one it
/// gave back ([`AsSolved`]).
pub trait SolvedFrame {
    /// This capture in the frame `solved` worked in.
    fn in_frame_of<'a>(&'a self, solved: &SolvedCapture) -> Cow<'a, MarkerTake>;
}

impl SolvedFrame for MarkerTake {
    fn in_frame_of<'a>(&'a self, solved: &SolvedCapture) -> Cow<'a, MarkerTake> {
        solved.oriented(self)
    }
}

impl SolvedFrame for AsSolved {
    fn in_frame_of<'a>(&'a self, _: &SolvedCapture) -> Cow<'a, MarkerTake> {
        Cow::Borrowed(&self.0)
    }
}

impl SolvedCapture {
    /// The capture as it was solved: with [`SolvedCapture::assumed`] applied (turned upright,
    /// rescaled), else as given. Show or write this beside the solve so they line up.
    pub fn oriented<'a>(&self, capture: &'a MarkerTake) -> Cow<'a, MarkerTake> {
        oriented(capture, self.assumed.as_ref())
    }

    /// The warnings of [`SolvedCapture::assumed`] (none when the capture's conventions stood).
    pub fn assumption_warnings(&self) -> &[String] {
        self.assumed.as_ref().map_or(&[], |a| a.warnings.as_slice())
    }

    /// Each bone's length (joint name, metres), the root excluded.
    pub fn bone_lengths(&self) -> Vec<(String, f32)> {
        self.skeleton
            .joints
            .iter()
            .filter(|j| j.parent.is_some())
            .map(|j| (j.name.clone(), j.offset.length()))
            .collect()
    }

    /// The clean markers of `capture`, the take this solve came from: made on request, as
    /// a take's worth of them is as large as the capture itself.
    ///
    /// # Errors
    /// If `capture` has other frames or labels than the take that was solved.
    pub fn clean_markers(&self, capture: &impl SolvedFrame) -> Result<CleanMarkers, ModelError> {
        let capture = &*self.as_solved(capture)?;
        Ok(clean_markers(
            capture,
            &Moves::new(&self.relabels),
            &self.columns,
            &self.skeleton,
            &self.motion,
            &self.configuration,
        ))
    }

    /// How far the solved markers are from the captured ones, frame by frame and marker by
    /// marker (where the capture has them): what says where a solve failed.
    ///
    /// # Errors
    /// If `capture` has other frames or labels than the take that was solved.
    pub fn residuals(&self, capture: &impl SolvedFrame) -> Result<Residuals, ModelError> {
        let capture = &*self.as_solved(capture)?;
        let moves = Moves::new(&self.relabels);
        let matched: Vec<(usize, usize)> =
            self.columns.iter().enumerate().filter_map(|(m, c)| c.map(|c| (m, c))).collect();
        // At most a distance per frame each: reserved, not grown by doubling (an hour of a
        // 53-marker suit at 120 Hz is 92 MB of them).
        let mut per_marker: Vec<Vec<f32>> = (0..matched.len()).map(|_| Vec::with_capacity(capture.frames)).collect();
        let mut per_frame = vec![f32::NAN; capture.frames];
        let mut per_frame_near = vec![f32::NAN; capture.frames];
        let mut far_frames = vec![0usize; matched.len()];
        for f in 0..capture.frames {
            let world = self.motion.world_transforms(&self.skeleton, f);
            let (mut sum, mut count, mut near_sum, mut near) = (0.0f32, 0usize, 0.0f32, 0usize);
            for (k, &(marker, column)) in matched.iter().enumerate() {
                if let Some(point) = moves.point(capture, f, column) {
                    let d = point.distance(skin(&self.configuration[marker], &world));
                    per_marker[k].push(d);
                    sum += d;
                    count += 1;
                    if d > FAR_RESIDUAL {
                        far_frames[k] += 1;
                    } else {
                        near_sum += d;
                        near += 1;
                    }
                }
            }
            if count > 0 {
                per_frame[f] = sum / count as f32;
            }
            if near > 0 {
                per_frame_near[f] = near_sum / near as f32;
            }
        }
        let far_markers = matched
            .iter()
            .zip(far_frames)
            .filter(|(_, frames)| *frames > 0)
            .map(|(&(marker, _), frames)| (self.markers[marker].clone(), frames))
            .collect();
        let per_marker_median = matched
            .iter()
            .zip(&mut per_marker)
            .map(|(&(marker, _), d)| (self.markers[marker].clone(), quantile(d, 0.5)))
            .collect();
        let (median, p95) = (quantile_of_all(&per_marker, 0.5), quantile_of_all(&per_marker, 0.95));
        Ok(Residuals { per_frame, per_frame_near, far_markers, per_marker_median, median, p95 })
    }

    /// The capture oriented as it was solved, checked to be the one solved.
    fn as_solved<'a>(&self, capture: &'a impl SolvedFrame) -> Result<Cow<'a, MarkerTake>, ModelError> {
        let oriented = capture.in_frame_of(self);
        self.check_capture(&oriented)?;
        Ok(oriented)
    }

    fn check_capture(&self, capture: &MarkerTake) -> Result<(), ModelError> {
        let solved = self.motion.frame_count();
        if capture.frames != solved || self.columns.iter().flatten().any(|&c| c >= capture.labels.len()) {
            return Err(ModelError::Incompatible(format!(
                "clean markers need the capture that was solved ({solved} frames); got {} frames of {} labels",
                capture.frames,
                capture.labels.len()
            )));
        }
        Ok(())
    }

    /// What a user should hear about this solve, one sentence each (every front end prints
    /// or reports these): what the body overruled in the capture's axes or unit, model
    /// markers the capture lacked, points the model ignored.
    pub fn warnings(&self) -> Vec<String> {
        let mut warnings = self.assumption_warnings().to_vec();
        if !self.missing.is_empty() {
            warnings.push(format!("no {} in the capture (solved as occluded)", self.missing.join(", ")));
        }
        if !self.ignored.is_empty() {
            warnings.push(format!(
                "ignored {} point(s) the model does not know: {}",
                self.ignored.len(),
                self.ignored.join(", ")
            ));
        }
        warnings.extend(self.relabels.iter().map(Relabel::summary));
        warnings
    }

    /// The solve's joint position error against a ground-truth animation of `capture`, the
    /// take solved (frame 0 on the capture's first frame): joints matched by name, an
    /// Acclaim (ASF) skeleton first mapped onto `body24` as the training data are, the truth
    /// resampled to the solve's rate; as is and after the one rigid transform (Horn) that
    /// best lines the truth up with the solve over the whole take. With it, how closely
    /// each body carries the captured markers ([`TruthError::marker_spread_mm`]).
    ///
    /// # Errors
    /// If the truth's joints neither match nor map onto the solve's, or nothing is shared;
    /// if `capture` is not the take solved.
    pub fn error_against(
        &self,
        capture: &impl SolvedFrame,
        truth_skeleton: &Skeleton,
        truth_motion: &Motion,
    ) -> Result<TruthError, ModelError> {
        let capture = &*self.as_solved(capture)?;
        let known = self.skeleton.joints.iter().filter(|j| truth_skeleton.index(&j.name).is_some()).count();
        let (truth_skeleton, truth_motion) = if 2 * known < self.skeleton.joints.len() {
            retarget(truth_skeleton, truth_motion, &JointMap::acclaim(), &Rig::body24()).map_err(|e| {
                ModelError::Incompatible(format!("its joints are not the solver's and do not map onto body24: {e}"))
            })?
        } else {
            (truth_skeleton.clone(), truth_motion.clone())
        };
        let truth_motion = if (truth_motion.frame_rate - self.motion.frame_rate).abs() > 1e-6 {
            truth_motion.resampled(self.motion.frame_rate)
        } else {
            truth_motion
        };
        let pairs: Vec<(usize, usize)> = self
            .skeleton
            .joints
            .iter()
            .enumerate()
            .filter_map(|(i, j)| truth_skeleton.index(&j.name).map(|t| (i, t)))
            .collect();
        let frames = truth_motion.frame_count().min(self.motion.frame_count());
        if pairs.is_empty() || frames == 0 {
            return Err(ModelError::Incompatible("no joints or frames in common with the solve".into()));
        }
        let (mut ours, mut theirs) = (Vec::new(), Vec::new());
        let (mut our_frames, mut their_frames) = (Vec::with_capacity(frames), Vec::with_capacity(frames));
        for f in 0..frames {
            let o = self.motion.world_transforms(&self.skeleton, f);
            let t = truth_motion.world_transforms(&truth_skeleton, f);
            for &(i, k) in &pairs {
                ours.push(o[i].1.as_dvec3());
                theirs.push(t[k].1.as_dvec3());
            }
            our_frames.push(o);
            their_frames.push(t);
        }
        let mean = |v: &[DVec3]| v.iter().sum::<DVec3>() / v.len() as f64;
        let (co, ct) = (mean(&ours), mean(&theirs));
        let truth_onto_ours: Vec<(DVec3, DVec3)> = theirs.iter().copied().zip(ours.iter().copied()).collect();
        let (rotation, _) = mocap_core::rigid::rigid_fit(&truth_onto_ours);
        let n = ours.len() as f64;
        let jpe_mm = 1000.0 * ours.iter().zip(&theirs).map(|(o, t)| o.distance(*t)).sum::<f64>() / n;
        let aligned: Vec<f64> = ours.iter().zip(&theirs).map(|(o, t)| o.distance(rotation * (*t - ct) + co)).collect();
        let aligned_mm = 1000.0 * aligned.iter().sum::<f64>() / n;
        let per_joint_mm = pairs
            .iter()
            .enumerate()
            .map(|(k, &(i, _))| {
                let sum: f64 = aligned.iter().skip(k).step_by(pairs.len()).sum();
                (self.skeleton.joints[i].name.clone(), 1000.0 * sum / frames as f64)
            })
            .collect();
        let bone_lengths_m = pairs
            .iter()
            .filter_map(|&(i, t)| {
                self.skeleton.joints[i].parent?;
                Some((
                    self.skeleton.joints[i].name.clone(),
                    f64::from(self.skeleton.joints[i].offset.length()),
                    f64::from(truth_skeleton.joints[t].offset.length()),
                ))
            })
            .collect();
        let truth_joint = |i: usize| pairs.iter().find(|p| p.0 == i).map(|p| p.1);
        let truth_pose = |f: usize, t: usize| {
            let (q, p) = their_frames[f][t];
            (rotation * q.as_dquat(), rotation * (p.as_dvec3() - ct) + co)
        };
        let moves = Moves::new(&self.relabels);
        let (mut solve_spread, mut truth_spread) = (Vec::new(), Vec::new());
        for (m, column) in self.columns.iter().enumerate() {
            let (Some(column), Some(joint)) = (*column, self.configuration[m].first().map(|i| i.joint)) else {
                continue;
            };
            let Some(t) = truth_joint(joint) else { continue };
            let (mut in_solve, mut in_truth) = (Vec::new(), Vec::new());
            for (f, world) in our_frames.iter().enumerate() {
                // A point the solve puts over FAR_RESIDUAL off (a mislabel, a ghost) is no
                // marker riding its segment, in either body.
                let near = |p: &Vec3| p.distance(skin(&self.configuration[m], world)) <= FAR_RESIDUAL;
                if let Some(point) = moves.point(capture, f, column).filter(near) {
                    let point = point.as_dvec3();
                    let local = |(q, p): (DQuat, DVec3)| q.inverse() * (point - p);
                    in_solve.push(local((world[joint].0.as_dquat(), world[joint].1.as_dvec3())));
                    in_truth.push(local(truth_pose(f, t)));
                }
            }
            if in_solve.len() >= MIN_SPREAD_FRAMES {
                solve_spread.push(spread(&in_solve));
                truth_spread.push(spread(&in_truth));
            }
        }
        let marker_spread_mm =
            (!solve_spread.is_empty()).then(|| (1000.0 * mean_of(&solve_spread), 1000.0 * mean_of(&truth_spread)));
        Ok(TruthError {
            jpe_mm,
            aligned_mm,
            joints: pairs.len(),
            frames,
            per_joint_mm,
            bone_lengths_m,
            marker_spread_mm,
        })
    }
}

/// Frames a marker must be captured in for its spread to count ([`TruthError::marker_spread_mm`]).
const MIN_SPREAD_FRAMES: usize = 10;

/// The mean distance of `places` from their mean.
fn spread(places: &[DVec3]) -> f64 {
    let centre = places.iter().sum::<DVec3>() / places.len() as f64;
    places.iter().map(|p| p.distance(centre)).sum::<f64>() / places.len() as f64
}

fn mean_of(values: &[f64]) -> f64 {
    values.iter().sum::<f64>() / values.len() as f64
}

/// The suit a capture was solved as ([`crate::suit`]).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct SuitChoice {
    /// Its name (`cmu41`, `plug-in-gait`...).
    pub name: String,
    /// Whether the user named it (else the capture's labels chose it).
    pub forced: bool,
    /// Its markers.
    pub markers: usize,
    /// Of them, those in the capture.
    pub matched: usize,
    /// The model's inputs a capture marker filled.
    pub inputs_filled: usize,
    /// `(suit marker, model marker)` of the inputs filled by a stand-in: a marker near the
    /// model's on its segment, not named for it ([`crate::suit::STAND_IN_REACH`]).
    pub stand_ins: Vec<(String, String)>,
    /// The model's inputs.
    pub model_inputs: usize,
    /// The shipped suits and how many of each one's markers the capture has, best first
    /// (empty when forced).
    pub ranking: Vec<(String, usize)>,
    /// Whether the suit's own shipped model solved it ([`crate::io::SUIT_MODELS`]), not
    /// the general model through its inputs.
    pub suit_model: bool,
}

impl SuitChoice {
    fn of(found: &SuitMatch, model_markers: &[String]) -> SuitChoice {
        SuitChoice {
            name: found.suit.name.clone(),
            forced: found.forced,
            markers: found.suit.markers.len(),
            matched: found.matched_count(),
            inputs_filled: found.filled_inputs(),
            stand_ins: found.stand_ins(model_markers),
            model_inputs: model_markers.len(),
            ranking: found.ranking.clone(),
            suit_model: false,
        }
    }

    /// One sentence: the suit, chosen or forced, and how much of it and of the model the
    /// capture fills.
    pub fn summary(&self) -> String {
        let runner_up = match self.ranking.get(1) {
            Some((name, n)) => format!("; next best {name} with {n}"),
            None => String::new(),
        };
        let stand_ins = match &self.stand_ins[..] {
            [] => String::new(),
            pairs => {
                let pairs: Vec<String> = pairs.iter().map(|(ours, model)| format!("{ours} for {model}")).collect();
                format!(" ({} as stand-ins: {})", pairs.len(), pairs.join(", "))
            }
        };
        let model = if self.suit_model { "its own model's" } else { "the model's" };
        format!(
            "suit {} ({}): {} of its {} markers in the capture, filling {} of {model} {} inputs{stand_ins}{runner_up}",
            self.name,
            if self.forced { "as asked" } else { "chosen by the labels" },
            self.matched,
            self.markers,
            self.inputs_filled,
            self.model_inputs
        )
    }
}

/// How far a solve is from a ground truth ([`SolvedCapture::error_against`]).
#[derive(Clone, Debug, PartialEq)]
pub struct TruthError {
    /// Per joint compared (the solve's name), its mean error after the alignment, mm.
    pub per_joint_mm: Vec<(String, f64)>,
    /// Per joint compared below the root: its bone's length in the solve and in the
    /// truth (mapped onto the solver's rig), metres.
    pub bone_lengths_m: Vec<(String, f64, f64)>,
    /// Mean joint position error, millimetres, as solved.
    pub jpe_mm: f64,
    /// The same after one rigid alignment of the whole take.
    pub aligned_mm: f64,
    /// Joints compared.
    pub joints: usize,
    /// Frames compared.
    pub frames: usize,
    /// How far the captured markers wander in the segments that carry them, mm, as
    /// `(solve, truth)`: for each solved marker, its mean distance from its mean place in
    /// the frame of the joint it is skinned to first, over the frames where the solve has it
    /// within [`FAR_RESIDUAL`] (mislabels and ghosts left out), averaged over the markers (`None`
    /// when none was captured in enough frames). A body that follows its markers keeps this
    /// at skin motion, a few mm; a truth far above that does not follow the markers itself,
    /// so no solve that does can agree with it much closer than that.
    pub marker_spread_mm: Option<(f64, f64)>,
}

/// A frame whose mean residual is above this (metres) is one the solve did not explain.
pub const FLAG_RESIDUAL: f32 = 0.030;

/// A captured marker further than this (metres) from its solved place is one the fit left
/// out (its cutoff): a mislabelled or ghost marker, or a pose the solve missed.
pub const FAR_RESIDUAL: f32 = 0.1;

/// How far a solve's markers are from the captured ones ([`SolvedCapture::residuals`]),
/// metres, over the markers the solve placed and the frames the capture has them.
#[derive(Clone, Debug, PartialEq)]
pub struct Residuals {
    /// Per frame, the mean over the markers the capture has there (NaN where it has none).
    pub per_frame: Vec<f32>,
    /// The same without the markers over [`FAR_RESIDUAL`] from their solved places (NaN
    /// where none is left): a frame over [`FLAG_RESIDUAL`] only by [`Residuals::per_frame`]
    /// has a marker the capture put far off, not a pose the solve missed.
    pub per_frame_near: Vec<f32>,
    /// Each solved marker captured over [`FAR_RESIDUAL`] from its solved place in some
    /// frame, and in how many (solve order).
    pub far_markers: Vec<(String, usize)>,
    /// Per matched model marker (name), its median over the take (NaN if never seen).
    pub per_marker_median: Vec<(String, f32)>,
    /// Median over every marker and frame.
    pub median: f32,
    /// 95th percentile over every marker and frame.
    pub p95: f32,
}

impl Residuals {
    /// Runs of frames (first and last index, from 0) whose mean residual is over
    /// `threshold` metres.
    pub fn frames_over(&self, threshold: f32) -> Vec<(usize, usize)> {
        runs_where(self.per_frame.iter().map(|&r| r > threshold))
    }

    /// The share of frames whose mean residual is over `threshold` metres.
    pub fn share_over(&self, threshold: f32) -> f32 {
        let over = self.per_frame.iter().filter(|&&r| r > threshold).count();
        over as f32 / self.per_frame.len().max(1) as f32
    }

    /// The matched marker with the largest median residual.
    pub fn worst_marker(&self) -> Option<(&str, f32)> {
        self.per_marker_median
            .iter()
            .filter(|(_, r)| r.is_finite())
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(name, r)| (name.as_str(), *r))
    }

    /// One sentence for a user: the median, the worst marker, and the frames over
    /// [`FLAG_RESIDUAL`] as ranges (frame 0 is the capture's first).
    pub fn summary(&self) -> String {
        let mut s = format!("residual median {:.1} mm", 1000.0 * self.median);
        if let Some((name, r)) = self.worst_marker() {
            s += &format!(", worst marker {name} {:.1} mm", 1000.0 * r);
        }
        let runs = self.frames_over(FLAG_RESIDUAL);
        if runs.is_empty() {
            s += &format!("; no frame over {:.0} mm", 1000.0 * FLAG_RESIDUAL);
        } else {
            s += &format!(
                "; {:.1}% of frames with a mean residual over {:.0} mm, a pose the solve missed or \
                 mislabelled or ghost markers in the capture (frames from 0: {})",
                100.0 * self.share_over(FLAG_RESIDUAL),
                1000.0 * FLAG_RESIDUAL,
                listed(&runs)
            );
            let by_far = self.frames_only_by_far_markers(FLAG_RESIDUAL);
            if by_far > 0 {
                let mut far = self.far_markers.clone();
                far.sort_by_key(|&(_, frames)| std::cmp::Reverse(frames));
                let named: Vec<String> = far.iter().take(3).map(|(m, n)| format!("{m} in {n}")).collect();
                s += &format!(
                    "; {by_far} of those frames are within {:.0} mm without the markers over {:.0} mm off \
                     (most often {} frames): mislabelled or ghost markers, or a limb the solve missed",
                    1000.0 * FLAG_RESIDUAL,
                    1000.0 * FAR_RESIDUAL,
                    named.join(", ")
                );
            }
        }
        let unseen = self.frames_unseen();
        if !unseen.is_empty() {
            s += &format!("; no marker of the suit in frames {}", listed(&unseen));
        }
        s
    }

    /// Runs of frames (first and last index, from 0) where the capture has none of the
    /// solved markers: the solve there is carried from the frames beside them.
    pub fn frames_unseen(&self) -> Vec<(usize, usize)> {
        runs_where(self.per_frame.iter().map(|r| r.is_nan()))
    }

    /// Frames over `threshold` by their mean residual but not without the markers over
    /// [`FAR_RESIDUAL`] off: frames a few far markers (mislabelled, ghosts) put over.
    pub fn frames_only_by_far_markers(&self, threshold: f32) -> usize {
        self.per_frame
            .iter()
            .zip(&self.per_frame_near)
            .filter(|&(&all, &near)| all > threshold && (near.is_nan() || near <= threshold))
            .count()
    }
}

/// Runs of frame ranges, at most eight shown: `3, 10-12, and 4 more runs`.
pub(crate) fn listed(runs: &[(usize, usize)]) -> String {
    const SHOWN: usize = 8;
    let mut listed: Vec<String> =
        runs.iter().take(SHOWN).map(|&(a, b)| if a == b { a.to_string() } else { format!("{a}-{b}") }).collect();
    if runs.len() > SHOWN {
        listed.push(format!("and {} more runs", runs.len() - SHOWN));
    }
    listed.join(", ")
}

/// Runs (first and last index) of the frames where `flags` is true.
fn runs_where(flags: impl Iterator<Item = bool>) -> Vec<(usize, usize)> {
    runs_of(flags.enumerate().filter(|&(_, flag)| flag).map(|(f, _)| f))
}

/// Runs (first and last) of ascending frame numbers.
pub(crate) fn runs_of(frames: impl IntoIterator<Item = usize>) -> Vec<(usize, usize)> {
    let mut runs: Vec<(usize, usize)> = Vec::new();
    for f in frames {
        match runs.last_mut() {
            Some(run) if run.1 + 1 == f => run.1 = f,
            _ => runs.push((f, f)),
        }
    }
    runs
}

/// The `q` quantile of `values` (reordered; NaN if empty).
fn quantile(values: &mut [f32], q: f32) -> f32 {
    if values.is_empty() {
        return f32::NAN;
    }
    let k = ((values.len() - 1) as f32 * q).round() as usize;
    *values.select_nth_unstable_by(k, f32::total_cmp).1
}

/// [`quantile`] of every value of `lists` (distances: none negative) without joining them,
/// which for an hour of a 53-marker suit at 120 Hz would copy 92 MB. Non-negative floats
/// order as their bits: the values are counted by their top 16 bits, and only the bin
/// holding the wanted rank is gathered and searched.
fn quantile_of_all(lists: &[Vec<f32>], q: f32) -> f32 {
    let n: usize = lists.iter().map(Vec::len).sum();
    if n == 0 {
        return f32::NAN;
    }
    let k = ((n - 1) as f32 * q).round() as usize;
    let bin_of = |v: f32| (v.to_bits() >> 16) as usize;
    let mut counts = vec![0usize; 1 << 16];
    lists.iter().flatten().for_each(|&v| counts[bin_of(v)] += 1);
    let (mut below, mut bin) = (0, 0);
    while below + counts[bin] <= k {
        below += counts[bin];
        bin += 1;
    }
    let mut in_bin: Vec<f32> = lists.iter().flatten().copied().filter(|&v| bin_of(v) == bin).collect();
    *in_bin.select_nth_unstable_by(k - below, f32::total_cmp).1
}

/// A solve's clean markers, with the confidence in each.
#[derive(Clone, Debug)]
pub struct CleanMarkers {
    /// The capture's frames and rate, and the labels of its solved markers (in the
    /// capture's order), skinned from the solved skeleton (gaps filled, every frame valid);
    /// points the suit does not know are left out. Residuals hold the solve's distance from
    /// each captured position, metres (0 where the capture had no position).
    pub take: MarkerTake,
    /// Per frame and per label: confidence in [0, 1] that the clean marker is where the
    /// true one is (the paper's equation 3-5 of its distance to the captured position; 0
    /// where the capture had none).
    pub confidence: Vec<f32>,
    /// For each of [`CleanMarkers::take`]'s labels, the capture column it comes from.
    pub columns: Vec<usize>,
}

impl CleanMarkers {
    /// Mean confidence of each label over the take.
    pub fn mean_confidence(&self) -> Vec<f32> {
        let n = self.take.labels.len();
        let frames = self.take.frames.max(1) as f32;
        (0..n).map(|m| self.confidence.iter().skip(m).step_by(n.max(1)).sum::<f32>() / frames).collect()
    }
}

impl Model {
    /// The model of `kind` shipped inside the binary.
    ///
    /// # Errors
    /// Never for a correctly built crate.
    pub fn embedded(kind: SolverKind) -> Result<Model, ModelError> {
        Ok(match kind {
            SolverKind::MocapSolver => Model::MocapSolver(Box::new(MocapSolverModel::embedded()?)),
            SolverKind::Holden => Model::Holden(Box::new(HoldenModel::embedded()?)),
        })
    }

    /// The model as the one solver interface.
    pub fn solver(&self) -> &dyn Solver {
        match self {
            Model::MocapSolver(m) => m.as_ref(),
            Model::Holden(h) => h.as_ref(),
        }
    }

    /// Which solver this is.
    pub fn kind(&self) -> SolverKind {
        match self {
            Model::MocapSolver(_) => SolverKind::MocapSolver,
            Model::Holden(_) => SolverKind::Holden,
        }
    }

    /// The model's marker names, in its order.
    pub fn marker_names(&self) -> &[String] {
        self.solver().marker_names()
    }

    /// The model's joint names, in its order.
    pub fn joint_names(&self) -> &[String] {
        self.solver().joint_names()
    }

    /// The frame rate the model solves at.
    pub fn frame_rate(&self) -> f64 {
        f64::from(self.solver().frame_rate())
    }

    /// Solves a labelled capture (see the module documentation).
    ///
    /// # Errors
    /// If the suit (chosen or given) fills too few of the model's inputs
    /// ([`crate::suit::check_inputs`]), or the capture has no frames.
    pub fn solve_capture(&self, take: &MarkerTake, options: &SolveOptions) -> Result<SolvedCapture, ModelError> {
        self.solve_take(Cow::Borrowed(take), options).map(|(solved, _)| solved)
    }

    /// [`Model::solve_capture`] taking the capture and giving it back as solved: turned
    /// upright and relabelled in place, not on copies, as a long take's copy is hundreds of
    /// megabytes (`mocap solve` solves so). The same solve, the same figures.
    ///
    /// # Errors
    /// As [`Model::solve_capture`].
    pub fn solve_capture_owned(
        &self,
        take: MarkerTake,
        options: &SolveOptions,
    ) -> Result<(SolvedCapture, AsSolved), ModelError> {
        let (solved, take) = self.solve_take(Cow::Owned(take), options)?;
        Ok((solved, AsSolved(take.into_owned())))
    }

    /// The solve of both: `take` is copied only where it must change and is borrowed.
    fn solve_take<'a>(
        &self,
        mut take: Cow<'a, MarkerTake>,
        options: &SolveOptions,
    ) -> Result<(SolvedCapture, Cow<'a, MarkerTake>), ModelError> {
        let names = self.marker_names();
        let references = self.solver().reference_markers();
        let found = match &options.suit {
            Some(suit) => {
                let found = match_suit(suit, names, &take, true);
                check_inputs(&found, names, references, &take)?;
                found
            }
            None => choose_suit(&MarkerSet::shipped(), names, references, &take)?,
        };
        if let Some(suit_model) = self.suit_model(&found.suit)? {
            // The suit's own model solves it as its own suit; the choice stays this one's.
            let options = SolveOptions { suit: Some(found.suit.clone()), ..options.clone() };
            let (mut solved, take) = suit_model.solve_take(take, &options)?;
            solved.suit = SuitChoice { forced: found.forced, ranking: found.ranking, suit_model: true, ..solved.suit };
            return Ok((solved, take));
        }
        // The model's own suit solves as the model was built to; any other through its inputs.
        let own =
            found.suit.markers.len() == names.len() && found.inputs.iter().enumerate().all(|(m, k)| *k == Some(m));
        if take.frames == 0 || !(take.frame_rate.is_finite() && take.frame_rate > 0.0) {
            return Err(ModelError::Incompatible(format!(
                "the capture has {} frames at {} Hz: nothing to solve",
                take.frames, take.frame_rate
            )));
        }
        // Axes and units from the body where the file does not declare them or the body
        // contradicts them; the user's --up/--units (Declaration::User) always stand.
        let assumed = body_assumption(&take);
        if let Some(a) = &assumed {
            take.to_mut().assume(a);
        }
        let (mut skeleton, mut motion, mut configuration) = self.solve_found(&take, &found, own, options)?;
        // Points handed to the wrong label, given back and solved again.
        let names: Vec<String> = found.suit.markers.iter().map(|m| m.name.clone()).collect();
        let mut relabels = find_relabels(&take, &found.columns, &names, &skeleton, &motion, &configuration);
        if relabels.iter().any(|r| r.lasting(take.frame_rate)) {
            // The first solve has told what to relabel and is replaced: not held through the
            // second (an hour's motion is 290 MB at 120 Hz).
            drop(std::mem::take(&mut motion));
            let overwritten = relabel_in_place(take.to_mut(), &relabels);
            let solved_again = self.solve_found(&take, &found, own, options);
            overwritten.restore(take.to_mut());
            (skeleton, motion, configuration) = solved_again?;
            relabels.iter_mut().for_each(|r| r.solved_again = true);
        }
        let solved = SolvedCapture {
            solver: self.kind(),
            skeleton,
            motion,
            configuration,
            matched: found.matched(&take.labels),
            missing: found.missing(),
            ignored: found.ignored(&take.labels),
            markers: names,
            suit: SuitChoice::of(&found, self.marker_names()),
            columns: found.columns,
            assumed,
            relabels,
        };
        Ok((solved, take))
    }

    /// The shipped model of `suit`'s own, where this is the embedded model and that suit
    /// has one ([`crate::io::SUIT_MODELS`]) whose inputs are its markers.
    fn suit_model(&self, suit: &MarkerSet) -> Result<Option<Model>, ModelError> {
        let Model::MocapSolver(general) = self else { return Ok(None) };
        if !general.defers_to_suit_models {
            return Ok(None);
        }
        let Some(model) = MocapSolverModel::embedded_for_suit(&suit.name)? else { return Ok(None) };
        Ok(suit.has_markers(&model.card.marker_names).then(|| Model::MocapSolver(Box::new(model))))
    }

    /// Solves `take` (upright, in metres) in the suit `found` (`own`: the model's own suit,
    /// in its order) at the model's rate, the animation resampled back to the take's.
    fn solve_found(
        &self,
        take: &MarkerTake,
        found: &SuitMatch,
        own: bool,
        options: &SolveOptions,
    ) -> Result<(Skeleton, Motion, Vec<Vec<Influence>>), ModelError> {
        let rate = self.frame_rate();
        let resample = (take.frame_rate - rate).abs() > 1e-6;
        // The suit's markers at the model's rate, and no more of the take: an hour of them
        // is a hundred megabytes.
        let (markers, valid) =
            if resample { take.resampled_columns(rate, &found.columns) } else { gather(take, &found.columns) };
        let (skeleton, motion, configuration) = if own {
            self.solver().solve_animation(markers, valid, options)?
        } else {
            // The model's inputs copied from the suit's markers.
            let suit = SuitMarkers {
                markers,
                valid,
                inputs: found.inputs_of_markers(),
                configuration: found.suit.markers.iter().map(|m| m.influences.clone()).collect(),
                placed: found.suit.markers.iter().map(|m| m.placed).collect(),
            };
            let (markers, valid) = suit.model_inputs(&found.inputs);
            self.solver().solve_suit(markers, valid, suit, options)?
        };
        let mut motion = if resample { motion.into_resampled(take.frame_rate) } else { motion };
        fit_frame_count(&mut motion, take.frames);
        Ok((skeleton, motion, configuration))
    }
}

fn oriented<'a>(take: &'a MarkerTake, assumed: Option<&Assumption>) -> Cow<'a, MarkerTake> {
    match assumed {
        Some(a) => Cow::Owned(take.assumed(a)),
        None => Cow::Borrowed(take),
    }
}

/// The markers of `columns` (a capture column each, if any) of every frame (frame-major),
/// zero and invalid where the capture has no position.
fn gather(take: &MarkerTake, columns: &[Option<usize>]) -> (Vec<Vec3>, Vec<bool>) {
    let n = take.labels.len();
    let mut markers = Vec::with_capacity(take.frames * columns.len());
    let mut valid = Vec::with_capacity(take.frames * columns.len());
    for f in 0..take.frames {
        for c in columns {
            let cell = c.map(|c| f * n + c).filter(|&i| take.valid[i]);
            valid.push(cell.is_some());
            markers.push(cell.map_or(Vec3::ZERO, |i| take.positions[i]));
        }
    }
    (markers, valid)
}

/// Resampling can give one frame more or less than the capture: repeat or drop the last.
fn fit_frame_count(motion: &mut Motion, frames: usize) {
    let j = motion.joint_count;
    if j == 0 {
        return;
    }
    let have = motion.frame_count();
    if have > frames {
        motion.rotations.truncate(frames * j);
        motion.translations.truncate(frames * j);
    }
    for _ in have..frames {
        let (r, t) = (
            motion.rotations[(have - 1) * j..have * j].to_vec(),
            motion.translations[(have - 1) * j..have * j].to_vec(),
        );
        motion.rotations.extend(r);
        motion.translations.extend(t);
    }
}

/// Skins the solved markers from the solved animation into a copy of the capture's
/// columns that hold them (in the capture's order; points the suit does not know are left
/// out: clean markers are the solved body's, never copies of the input).
fn clean_markers(
    take: &MarkerTake,
    moves: &Moves,
    columns: &[Option<usize>],
    skeleton: &Skeleton,
    motion: &Motion,
    configuration: &[Vec<Influence>],
) -> CleanMarkers {
    let mut kept: Vec<usize> = columns.iter().flatten().copied().collect();
    kept.sort_unstable();
    let mut clean = take.with_columns(&kept);
    let n = kept.len();
    let mut confidence = vec![0.0f32; take.frames * n];
    for f in 0..take.frames {
        let world = motion.world_transforms(skeleton, f);
        for (marker, column) in columns.iter().enumerate() {
            let Some((column, c)) = column.and_then(|c| Some((c, kept.binary_search(&c).ok()?))) else { continue };
            let p = skin(&configuration[marker], &world);
            let i = f * n + c;
            let distance = moves.point(take, f, column).map_or(f32::INFINITY, |point| point.distance(p));
            confidence[i] = if distance.is_finite() { marker_reliability(distance) } else { 0.0 };
            clean.positions[i] = p;
            clean.valid[i] = true;
            clean.residuals[i] = if distance.is_finite() { distance } else { 0.0 };
        }
    }
    CleanMarkers { take: clean, confidence, columns: kept }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_quantile_of_many_lists_is_the_quantile_of_them_joined() {
        // Distances over six decades, with ties, zeros and an empty list.
        let mut seed = 12345u32;
        let mut next = || {
            seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            seed
        };
        let mut lists: Vec<Vec<f32>> = (0..7)
            .map(|m| {
                (0..(m * 913) % 4000)
                    .map(|_| match next() % 10 {
                        0 => 0.0,
                        1 => 0.004,
                        _ => (next() % 1_000_000) as f32 * 1e-6 * 10f32.powi((next() % 4) as i32 - 3),
                    })
                    .collect()
            })
            .collect();
        lists[3].clear();
        let mut joined: Vec<f32> = lists.iter().flatten().copied().collect();
        assert!(joined.len() > 5_000);
        for q in [0.0, 0.1, 0.5, 0.95, 1.0] {
            assert_eq!(quantile_of_all(&lists, q).to_bits(), quantile(&mut joined, q).to_bits(), "q {q}");
        }
        assert!(quantile_of_all(&[Vec::new()], 0.5).is_nan());
    }

    #[test]
    fn residual_runs_and_summary() {
        let r = Residuals {
            per_frame: vec![0.01, 0.04, 0.05, f32::NAN, 0.02, 0.031],
            per_frame_near: vec![0.01, 0.04, 0.02, f32::NAN, 0.02, 0.031],
            far_markers: vec![("A".into(), 1)],
            per_marker_median: vec![("A".into(), 0.002), ("B".into(), 0.02), ("C".into(), f32::NAN)],
            median: 0.004,
            p95: 0.05,
        };
        assert_eq!(r.frames_over(FLAG_RESIDUAL), vec![(1, 2), (5, 5)]);
        assert!((r.share_over(FLAG_RESIDUAL) - 0.5).abs() < 1e-6);
        assert_eq!(r.worst_marker(), Some(("B", 0.02)));
        assert_eq!(
            r.summary(),
            "residual median 4.0 mm, worst marker B 20.0 mm; 50.0% of frames with a mean residual over 30 mm, a \
             pose the solve missed or mislabelled or ghost markers in the capture (frames from 0: 1-2, 5); 1 of those \
             frames are within 30 mm without the markers over 100 mm off (most often A in 1 frames): mislabelled or \
             ghost markers, or a limb the solve missed; no marker of the suit in frames 3"
        );
        assert_eq!(r.frames_unseen(), vec![(3, 3)]);
        assert_eq!(r.frames_only_by_far_markers(FLAG_RESIDUAL), 1);
        assert_eq!(quantile(&mut [3.0, 1.0, 2.0], 0.5), 2.0);
    }
}
