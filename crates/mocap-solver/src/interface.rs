//! The one interface both solvers implement ([`crate::solver::MocapSolverModel`] and
//! [`crate::baseline::HoldenModel`]): [`crate::capture`] solves captures through it and
//! [`crate::eval`] evaluates through it, so a new solver needs one impl to reach both.

use crate::capture::SolveOptions;
use crate::data::TakeSet;
use crate::inference::ModelError;
use crate::refine::{Body, Refinement, TakeSample, main_influence, place_markers};
use mocap_core::{Motion, Quat, Skeleton, Vec3};
use mocap_synth::markerset::Influence;
use mocap_synth::shard::TakeRecord;

/// A solve as an animation: the skeleton, its motion at the model's rate and the marker
/// configuration.
pub type Animation = (Skeleton, Motion, Vec<Vec<Influence>>);

/// What a solver gives for a synthetic take: global joint transforms per frame
/// (frame-major) and, when it estimates its own marker configuration, the clean markers it
/// predicts.
#[derive(Clone, Debug)]
pub struct Solution {
    /// Global joint rotations.
    pub rotations: Vec<Quat>,
    /// Global joint positions, metres.
    pub positions: Vec<Vec3>,
    /// The solver's clean markers (`None`: skinned from the joints with the take's own
    /// configuration).
    pub markers: Option<Vec<Vec3>>,
}

/// A suit's own markers for a solve by a model trained on another suit
/// ([`crate::suit`]): what the per-take fit works on.
#[derive(Clone, Debug)]
pub struct SuitMarkers {
    /// Positions at the model's rate, frame-major in the suit's order.
    pub markers: Vec<Vec3>,
    /// Where each is seen.
    pub valid: Vec<bool>,
    /// For each suit marker, the model input it fills (its configuration then starts from
    /// the model's for that input).
    pub inputs: Vec<Option<usize>>,
    /// The suit file's skinning of each marker (its place only a start: the fit places
    /// every marker from the take).
    pub configuration: Vec<Vec<Influence>>,
    /// Whether the suit file places each marker, or names only its segment.
    pub placed: Vec<bool>,
}

impl SuitMarkers {
    /// The model's inputs (frame-major, invalid where no suit marker fills one) from the
    /// suit's markers: `inputs` names, per model marker, the suit marker filling it.
    pub fn model_inputs(&self, inputs: &[Option<usize>]) -> (Vec<Vec3>, Vec<bool>) {
        let m = self.configuration.len();
        let frames = self.markers.len().checked_div(m).unwrap_or(0);
        let mut markers = Vec::with_capacity(frames * inputs.len());
        let mut valid = Vec::with_capacity(frames * inputs.len());
        for f in 0..frames {
            for input in inputs {
                let cell = input.map(|k| f * m + k).filter(|&i| self.valid[i]);
                valid.push(cell.is_some());
                markers.push(cell.map_or(Vec3::ZERO, |i| self.markers[i]));
            }
        }
        (markers, valid)
    }

    /// The configuration to start from: the model's for a marker that fills an input
    /// (`model`, per model marker), else the suit's; and which of them are placed. A placed
    /// marker whose model marker moves with another joint (the production suit's LOHAND on
    /// the hand's root for cmu41's LFIN on the fingers) starts from its own place: the
    /// model's would start it on the wrong segment (production suit, synthetic validation
    /// split: 13.9 -> 12.7 mm JPE, the hands 25-37 -> 15-18 mm).
    pub fn start(&self, model: &[Vec<Influence>]) -> (Vec<Vec<Influence>>, Vec<bool>) {
        let joint = |influences: &[Influence]| main_influence(influences).map(|(_, i)| i.joint);
        self.inputs
            .iter()
            .zip(&self.configuration)
            .zip(&self.placed)
            .map(|((input, own), &placed)| match input {
                Some(m) if !placed || joint(&model[*m]) == joint(own) => (model[*m].clone(), true),
                _ => (own.clone(), placed),
            })
            .unzip()
    }
}

/// A trained solver: what it expects and how it solves.
pub trait Solver: Sync {
    /// The model's marker names, in its order.
    fn marker_names(&self) -> &[String];

    /// The model's joint names, in its order.
    fn joint_names(&self) -> &[String];

    /// Indices of the reference markers registration fits to.
    fn reference_markers(&self) -> &[usize];

    /// The frame rate the model solves at.
    fn frame_rate(&self) -> f32;

    /// Solves markers gathered in the model's order at its rate (frame-major, invalid where
    /// unseen) into an animation; the markers are dropped as soon as they are used.
    ///
    /// # Errors
    /// If the shapes do not fit the model.
    fn solve_animation(
        &self,
        markers: Vec<Vec3>,
        valid: Vec<bool>,
        options: &SolveOptions,
    ) -> Result<Animation, ModelError>;

    /// Solves a suit's capture: the network from the inputs its markers fill (`markers`
    /// and `valid` as [`Solver::solve_animation`]'s), its configuration over the suit's
    /// markers. By default solved from the inputs, then every suit marker placed on the
    /// solved body from the take ([`crate::refine::place_markers`]).
    ///
    /// # Errors
    /// If the shapes do not fit the model.
    fn solve_suit(
        &self,
        markers: Vec<Vec3>,
        valid: Vec<bool>,
        suit: SuitMarkers,
        options: &SolveOptions,
    ) -> Result<Animation, ModelError> {
        let (skeleton, motion, model) = self.solve_animation(markers, valid, options)?;
        let (start, placed) = suit.start(&model);
        let parents: Vec<Option<usize>> = skeleton.joints.iter().map(|j| j.parent).collect();
        let offsets: Vec<Vec3> = skeleton.joints.iter().map(|j| j.offset).collect();
        let body = Body { parents: &parents, offsets: &offsets, configuration: &start, pose_prior: None };
        // A thousand frames place a marker as well as an hour of them.
        let j = motion.joint_count.max(1);
        let root: Vec<Vec3> = motion.translations.iter().step_by(j).copied().collect();
        let sample = TakeSample::of(&motion.rotations, &root, &suit.markers, &suit.valid, 1000);
        let cutoff = Refinement::default().calibration_cutoff;
        let configuration =
            place_markers(&body, &sample.local, &sample.root, &sample.markers, &sample.valid, &placed, cutoff);
        Ok((skeleton, motion, configuration))
    }

    /// Solves the raw markers of a synthetic take of `set` (for evaluation).
    ///
    /// # Errors
    /// If the take does not fit the solver.
    fn solve_synthetic(
        &self,
        set: &TakeSet,
        take: &TakeRecord,
        raw: &[Vec3],
        valid: &[bool],
    ) -> Result<Solution, ModelError>;

    /// What the solver receives besides the raw markers, for reports.
    fn inputs(&self) -> &'static str;
}

/// A borrowed solver is one.
impl<S: Solver + ?Sized> Solver for &S {
    fn marker_names(&self) -> &[String] {
        (**self).marker_names()
    }

    fn joint_names(&self) -> &[String] {
        (**self).joint_names()
    }

    fn reference_markers(&self) -> &[usize] {
        (**self).reference_markers()
    }

    fn frame_rate(&self) -> f32 {
        (**self).frame_rate()
    }

    fn solve_animation(
        &self,
        markers: Vec<Vec3>,
        valid: Vec<bool>,
        options: &SolveOptions,
    ) -> Result<Animation, ModelError> {
        (**self).solve_animation(markers, valid, options)
    }

    fn solve_suit(
        &self,
        markers: Vec<Vec3>,
        valid: Vec<bool>,
        suit: SuitMarkers,
        options: &SolveOptions,
    ) -> Result<Animation, ModelError> {
        (**self).solve_suit(markers, valid, suit, options)
    }

    fn solve_synthetic(
        &self,
        set: &TakeSet,
        take: &TakeRecord,
        raw: &[Vec3],
        valid: &[bool],
    ) -> Result<Solution, ModelError> {
        (**self).solve_synthetic(set, take, raw, valid)
    }

    fn inputs(&self) -> &'static str {
        (**self).inputs()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(joint: usize, x: f32) -> Vec<Influence> {
        vec![Influence { joint, weight: 1.0, offset: Vec3::new(x, 0.0, 0.0) }]
    }

    #[test]
    fn a_suit_marker_starts_from_the_models_place_only_on_the_same_segment() {
        // Three suit markers fill model inputs 0, 1 and 2; a fourth fills none.
        let suit = SuitMarkers {
            markers: Vec::new(),
            valid: Vec::new(),
            inputs: vec![Some(0), Some(1), Some(2), None],
            configuration: vec![at(5, 0.10), at(5, 0.20), at(5, 0.30), at(6, 0.40)],
            placed: vec![true, true, false, true],
        };
        // The model's marker 1 rides the next joint, as cmu41's LFIN does for the
        // production suit's LOHAND.
        let model = [at(5, 0.11), at(6, 0.21), at(7, 0.31)];
        let (start, placed) = suit.start(&model);
        assert_eq!(
            start,
            vec![model[0].clone(), suit.configuration[1].clone(), model[2].clone(), suit.configuration[3].clone()]
        );
        // A marker given only by its segment takes the model's place as a placed start.
        assert_eq!(placed, vec![true, true, true, true]);
    }
}
