//! What a trained MoCap-Solver is: its card (`model.json`), the sizes derived from the rig
//! and the marker set, and the four networks.

use crate::encoders::{ConfigAe, Hierarchy, MotionAe, NetworkSizes, SkeletonAe, SolverNet, SolverWidths};
use crate::inference::ReliabilityNet;
use crate::kinematics::SkinLayout;
use crate::model::Standardiser;
use crate::normalise::Normalisation;
use crate::pose_prior::PosePrior;
use crate::refine::Refinement;
use crate::registration::ReferenceLayout;
use burn::prelude::*;
use mocap_core::Vec3;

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

    pub(crate) fn shape(&self) -> Shape {
        Shape::new(&self.joint_parents, self.marker_names.len(), self.skin.slots, self.normalisation.window)
    }
}

/// Sizes derived from the rig, the marker set and the window.
#[derive(Clone, Debug)]
pub(crate) struct Shape {
    pub(crate) hierarchy: Hierarchy,
    pub(crate) parents: Vec<Option<usize>>,
    pub(crate) joints: usize,
    pub(crate) markers: usize,
    pub(crate) slots: usize,
    pub(crate) window: usize,
    /// Motion channels per frame: `4 J + 3`.
    pub(crate) channels: usize,
}

impl Shape {
    pub(crate) fn new(parents: &[Option<usize>], markers: usize, slots: usize, window: usize) -> Shape {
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

    pub(crate) fn input_width(&self) -> usize {
        self.window * self.markers * 4
    }

    pub(crate) fn widths(&self, sizes: &NetworkSizes, direct: bool) -> SolverWidths {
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
    pub(crate) fn quat_channel(&self, j: usize, k: usize) -> usize {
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
    pub(crate) fn new(shape: &Shape, sizes: &NetworkSizes, direct: bool, device: &Device) -> Networks {
        let skeleton_width = 3 * shape.joints;
        Networks {
            skeleton: SkeletonAe::new(&shape.hierarchy, sizes, device),
            config: ConfigAe::new(3 * shape.markers * shape.slots, skeleton_width, sizes, device),
            motion: MotionAe::new(&shape.hierarchy, sizes, skeleton_width, device),
            solver: SolverNet::new(shape.widths(sizes, direct), sizes, device),
        }
    }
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
    pub(crate) device: Device,
    /// Whether a capture in a suit that has a shipped model of its own is handed to that
    /// model ([`crate::io::SUIT_MODELS`]): the embedded model's way, never a folder's.
    pub(crate) defers_to_suit_models: bool,
}
