/*!
Running the trained networks: F_MR as the [`ReliabilityModel`] of R2, and the Holden
baseline's per-frame prediction with its post-processing (SVD orthogonalisation of the
predicted rotation matrices, then local rotations).

Models are saved as burnpack weights (`<name>.bpk`) beside a JSON file with the network size
and the standardisations (`<name>.json`).
*/

use crate::data::{Examples, reliability_features};
use crate::model::{ResidualMlp, Standardiser, matrix, values};
use crate::registration::ReliabilityModel;
use crate::training::Trained;
use burn::prelude::*;
use burn::tensor::activation::sigmoid;
use mocap_core::{Quat, Vec3};
use std::path::PathBuf;

/// Bytes at an address aligned for any tensor element: burnpack reads f32 tensors in place,
/// and `include_bytes!` alone only guarantees byte alignment (for the embedded models).
#[repr(C, align(64))]
pub(crate) struct Aligned<B: ?Sized>(pub(crate) B);

/// What is saved beside the weights.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct SavedNetwork {
    /// Input features per frame.
    pub input: usize,
    /// Outputs per frame.
    pub output: usize,
    /// Hidden units.
    pub hidden: usize,
    /// Residual blocks.
    pub blocks: usize,
    /// Input standardisation.
    pub inputs: Standardiser,
    /// Target standardisation.
    pub targets: Standardiser,
}

/// A trained network ready to run, on the flex CPU device.
#[derive(Clone, Debug)]
pub struct Network {
    pub(crate) model: ResidualMlp,
    pub(crate) saved: SavedNetwork,
    pub(crate) device: Device,
}

impl Network {
    /// Wraps a training result.
    pub fn new(trained: Trained, hidden: usize, blocks: usize) -> Network {
        let saved = SavedNetwork {
            input: trained.inputs.mean.len(),
            output: trained.targets.mean.len(),
            hidden,
            blocks,
            inputs: trained.inputs,
            targets: trained.targets,
        };
        Network { model: trained.model, saved, device: Device::flex() }
    }

    /// Input features per row.
    pub fn input_width(&self) -> usize {
        self.saved.input
    }

    /// Outputs per row.
    pub fn output_width(&self) -> usize {
        self.saved.output
    }

    /// The network's outputs in target units (sigmoid not applied), row-major.
    ///
    /// # Shapes
    /// `inputs`: `rows * input` values; returns `rows * output`.
    pub fn raw_outputs(&self, inputs: &[f32]) -> Tensor<2> {
        let mut x = inputs.to_vec();
        self.saved.inputs.apply(&mut x);
        self.model.forward(matrix(x, self.saved.input, &self.device)) // [rows, output]
    }

    /// The outputs, de-standardised, row-major.
    pub fn predict(&self, inputs: &[f32]) -> Vec<f32> {
        let mut y = values(self.raw_outputs(inputs));
        self.saved.targets.invert(&mut y);
        y
    }

    /// Sigmoid of the outputs (probabilities), row-major.
    pub fn probabilities(&self, inputs: &[f32]) -> Vec<f32> {
        values(sigmoid(self.raw_outputs(inputs)))
    }
}

/// F_MR: the reliability of each reference marker from one frame of raw markers.
#[derive(Clone, Debug)]
pub struct ReliabilityNet(pub Network);

impl ReliabilityModel for ReliabilityNet {
    fn reliabilities(&self, markers: &[Vec3], valid: &[bool], marker_count: usize) -> Vec<f32> {
        let features: Vec<f32> = markers
            .chunks(marker_count)
            .zip(valid.chunks(marker_count))
            .flat_map(|(frame, valid)| reliability_features(frame, valid))
            .collect();
        self.0.probabilities(&features)
    }
}

/// Why a model could not be loaded or saved.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        source: std::io::Error,
    },
    /// A metadata file is not what it should be.
    #[error("{}: {message}", path.display())]
    Json {
        /// The file.
        path: PathBuf,
        /// What the JSON parser said.
        message: String,
    },
    /// The weights do not load into a network of the declared size.
    #[error("{}: {message}", path.display())]
    Weights {
        /// The file.
        path: PathBuf,
        /// What burn said.
        message: String,
    },
    /// The model does not fit the data it is asked to solve.
    #[error("{0}")]
    Incompatible(String),
    /// Training was asked for a device whose backend this build lacks.
    #[error(
        "this build cannot train on {0}: build with the `{0}` feature \
         (`cargo build --release -p mocap-cli --features {0}`, or mocap-solver's `{0}` feature)"
    )]
    DeviceNotBuilt(crate::training::TrainDevice),
}

/// How F_MR and a constant predictor do on held-out examples.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct ReliabilityScore {
    /// Frames evaluated.
    pub frames: usize,
    /// Mean BCE of F_MR.
    pub bce: f32,
    /// Mean BCE of the constant predictor (per reference marker, the training-set mean).
    pub constant_bce: f32,
    /// Share of (frame, reference marker) cells where F_MR and the target agree on "above
    /// 0.8".
    pub accuracy: f32,
    /// The same for the constant predictor.
    pub constant_accuracy: f32,
    /// Share of frames where F_MR and the target agree on "all reference markers above 0.8"
    /// (the R2 decision).
    pub frame_accuracy: f32,
    /// The same for the constant predictor.
    pub constant_frame_accuracy: f32,
    /// Mean absolute error of the predicted reliability.
    pub mae: f32,
    /// The same for the constant predictor.
    pub constant_mae: f32,
}

/// Scores F_MR against the constant predictor `constant` (one value per reference marker).
pub fn score_reliability(net: &ReliabilityNet, examples: &Examples, constant: &[f32]) -> ReliabilityScore {
    let w = examples.target_width;
    let mut predicted = Vec::with_capacity(examples.targets.len());
    for chunk in examples.inputs.chunks(4096 * examples.input_width) {
        predicted.extend(net.0.probabilities(chunk));
    }
    let bce = |p: f32, y: f32| {
        let p = p.clamp(1e-6, 1.0 - 1e-6);
        -(y * p.ln() + (1.0 - y) * (1.0 - p).ln())
    };
    let t = crate::registration::RELIABLE_THRESHOLD;
    let n = examples.targets.len().max(1) as f32;
    let frames = examples.len();
    let mut s = ReliabilityScore {
        frames,
        bce: 0.0,
        constant_bce: 0.0,
        accuracy: 0.0,
        constant_accuracy: 0.0,
        frame_accuracy: 0.0,
        constant_frame_accuracy: 0.0,
        mae: 0.0,
        constant_mae: 0.0,
    };
    for (p_row, y_row) in predicted.chunks(w).zip(examples.targets.chunks(w)) {
        for k in 0..w {
            let (p, c, y) = (p_row[k], constant[k], y_row[k]);
            s.bce += bce(p, y) / n;
            s.constant_bce += bce(c, y) / n;
            s.accuracy += f32::from((p > t) == (y > t)) / n;
            s.constant_accuracy += f32::from((c > t) == (y > t)) / n;
            s.mae += (p - y).abs() / n;
            s.constant_mae += (c - y).abs() / n;
        }
        let all = |r: &[f32]| r.iter().all(|&v| v > t);
        let truth = all(y_row);
        s.frame_accuracy += f32::from(all(p_row) == truth) / frames.max(1) as f32;
        s.constant_frame_accuracy += f32::from(all(constant) == truth) / frames.max(1) as f32;
    }
    s
}

/// The proper rotation nearest (Frobenius) to a row-major 3x3 matrix, by SVD: `U V^T`, with
/// the sign of the smallest singular direction flipped when that would be a reflection.
pub fn orthogonalise(rows: &[f32]) -> Quat {
    let m = nalgebra::Matrix3::from_row_slice(&rows[..9].iter().map(|&v| f64::from(v)).collect::<Vec<_>>());
    let svd = m.svd(true, true);
    let (mut u, v_t) = (svd.u.expect("u requested"), svd.v_t.expect("v_t requested"));
    if (u * v_t).determinant() < 0.0 {
        // nalgebra sorts singular values in descending order: the last is the smallest.
        let mut c = u.column_mut(2);
        c *= -1.0;
    }
    let r = u * v_t;
    let cols: [f32; 9] = std::array::from_fn(|i| r[(i % 3, i / 3)] as f32); // column-major
    Quat::from_mat3(&glam::Mat3::from_cols_array(&cols)).normalize()
}

/// Local joint rotations from global ones: `parent_global⁻¹ · global` (the root's global).
pub fn local_rotations(global: &[Quat], parents: &[Option<usize>]) -> Vec<Quat> {
    global
        .iter()
        .zip(parents)
        .map(|(&g, p)| match p {
            Some(p) => (global[*p].inverse() * g).normalize(),
            None => g,
        })
        .collect()
}

/// The Holden baseline's per-frame network ([`crate::baseline`] runs it).
#[derive(Clone, Debug)]
pub struct HoldenNet(pub Network);
