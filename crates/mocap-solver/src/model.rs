/*!
The network both prototypes share: Holden's (2018) per-frame residual MLP.

Holden's solver is a stack of fully connected residual blocks (ReLU, 2048 units, 5 or 6
blocks in the paper); the paper's reliability network F_MR "follows the network structure of
[Holden 2018]" (section 3.4, Fig. 6), so both are a [`ResidualMlp`] here, differing in width,
depth and output head (a sigmoid for F_MR, a linear head for the baseline).
*/

use burn::nn::{Linear, LinearConfig};
use burn::prelude::*;
use burn::tensor::activation::relu;

/// Size of a [`ResidualMlp`].
#[derive(Config, Debug)]
pub struct ResidualMlpConfig {
    /// Input features per frame.
    pub input: usize,
    /// Output features per frame.
    pub output: usize,
    /// Units of every hidden layer (Holden: 2048).
    #[config(default = 256)]
    pub hidden: usize,
    /// Residual blocks (Holden: 5 to 6).
    #[config(default = 2)]
    pub blocks: usize,
}

/// One residual block: `x + W2 relu(W1 x)`, then a ReLU.
#[derive(Module, Debug)]
pub struct ResidualBlock {
    first: Linear,
    second: Linear,
}

impl ResidualBlock {
    /// # Shapes
    /// `x`: `[batch, hidden]`; returns `[batch, hidden]`.
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        let h = relu(self.first.forward(x.clone())); // [batch, hidden]
        relu(x + self.second.forward(h)) // [batch, hidden]
    }
}

/// Input projection, residual blocks, linear output head (no activation: callers add a
/// sigmoid or not).
#[derive(Module, Debug)]
pub struct ResidualMlp {
    input: Linear,
    blocks: Vec<ResidualBlock>,
    output: Linear,
}

impl ResidualMlpConfig {
    /// A freshly initialised network on `device`.
    pub fn init(&self, device: &Device) -> ResidualMlp {
        let block = || ResidualBlock {
            first: LinearConfig::new(self.hidden, self.hidden).init(device),
            second: LinearConfig::new(self.hidden, self.hidden).init(device),
        };
        ResidualMlp {
            input: LinearConfig::new(self.input, self.hidden).init(device),
            blocks: (0..self.blocks).map(|_| block()).collect(),
            output: LinearConfig::new(self.hidden, self.output).init(device),
        }
    }
}

impl ResidualMlp {
    /// The raw outputs (logits for F_MR, standardised transforms for the baseline).
    ///
    /// # Shapes
    /// `x`: `[batch, input]`; returns `[batch, output]`.
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        let mut h = relu(self.input.forward(x)); // [batch, hidden]
        for block in &self.blocks {
            h = block.forward(h); // [batch, hidden]
        }
        self.output.forward(h) // [batch, output]
    }
}

/// Per-feature standardisation `(x - mean) / std`, fitted on training data and stored with
/// the model (as JSON beside the weights).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Standardiser {
    /// Mean of each feature.
    pub mean: Vec<f32>,
    /// Standard deviation of each feature (at least `1e-3`, so constant features pass).
    pub std: Vec<f32>,
}

impl Standardiser {
    /// Fits mean and standard deviation over the rows of `rows` (row-major, `width` columns).
    pub fn fit(rows: &[f32], width: usize) -> Standardiser {
        let n = (rows.len() / width).max(1) as f64;
        let mut mean = vec![0.0f64; width];
        let mut sq = vec![0.0f64; width];
        for row in rows.chunks_exact(width) {
            for (k, &v) in row.iter().enumerate() {
                mean[k] += f64::from(v);
                sq[k] += f64::from(v) * f64::from(v);
            }
        }
        let mean: Vec<f64> = mean.iter().map(|m| m / n).collect();
        let std = sq.iter().zip(&mean).map(|(s, m)| ((s / n - m * m).max(0.0).sqrt() as f32).max(1e-3)).collect();
        Standardiser { mean: mean.iter().map(|&m| m as f32).collect(), std }
    }

    /// Standardises rows in place.
    pub fn apply(&self, rows: &mut [f32]) {
        for row in rows.chunks_exact_mut(self.mean.len()) {
            for (k, v) in row.iter_mut().enumerate() {
                *v = (*v - self.mean[k]) / self.std[k];
            }
        }
    }

    /// Undoes [`Standardiser::apply`] in place.
    pub fn invert(&self, rows: &mut [f32]) {
        for row in rows.chunks_exact_mut(self.mean.len()) {
            for (k, v) in row.iter_mut().enumerate() {
                *v = *v * self.std[k] + self.mean[k];
            }
        }
    }
}

/// A `[rows, width]` tensor from row-major values.
pub fn matrix(values: Vec<f32>, width: usize, device: &Device) -> Tensor<2> {
    let rows = values.len() / width;
    Tensor::from_data(TensorData::new(values, [rows, width]), device)
}

/// The values of a tensor, row-major.
pub fn values<const D: usize>(tensor: Tensor<D>) -> Vec<f32> {
    tensor.into_data().try_into_vec::<f32>().expect("a float tensor")
}
