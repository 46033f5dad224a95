//! The one interface both solvers implement ([`crate::solver::MocapSolverModel`] and
//! [`crate::baseline::HoldenModel`]): [`crate::capture`] solves captures through it and
//! [`crate::eval`] evaluates through it, so a new solver needs one impl to reach both.

use crate::capture::SolveOptions;
use crate::data::TakeSet;
use crate::inference::ModelError;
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
