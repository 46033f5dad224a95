/*!
MoCap-Solver's networks (paper section 3.2 and 3.3): the three MoCap-Encoders and the solver
that predicts their latent codes from a window of raw markers.

- Template skeleton [E_T, D_T] ([`SkeletonAe`]): bone offsets through two skeleton-aware
  linear layers, each followed by pooling along the chains (and back).
- Motion [E_M, D_M] ([`MotionAe`]): a window of local joint rotations and the root's path
  through two skeleton-aware temporal convolutions of stride 2 with pooling; the decoder is
  fed with the (decoded) skeleton, whose offsets are mapped onto the latent's channels and
  added at every time step (Aberman's offset conditioning, which the released code drops).
- Marker configuration [E_C, D_C] ([`ConfigAe`]): residual blocks, each stage conditioned on
  the skeleton by concatenating its offsets.
- The solver ([`SolverNet`]): a residual trunk over the flattened window and one residual
  head per code. With `direct` it skips the codes and predicts skeleton, configuration and
  motion themselves (the paper's Table 3 ablation "without MoCap-Encoders").

Every input and output here is standardised; [`crate::solver`] maps to metres and back.
*/

use crate::skeletal::{Channels, GroupTree, Pooling, SkeletonConv, SkeletonLinear, upsample_time};
use burn::nn::{Linear, LinearConfig};
use burn::prelude::*;
use burn::tensor::activation::leaky_relu;

/// The slope of every leaky ReLU (Aberman's and the released code's).
const SLOPE: f64 = 0.2;

fn act<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    leaky_relu(x, SLOPE)
}

/// Sizes of the four networks.
#[derive(Config, Debug)]
pub struct NetworkSizes {
    /// Channels per joint in the skeleton encoder's two layers.
    #[config(default = "[6, 12]")]
    pub skeleton_channels: [usize; 2],
    /// Channels per joint in the motion encoder's two layers.
    #[config(default = "[8, 16]")]
    pub motion_channels: [usize; 2],
    /// Temporal kernel of the motion convolutions (odd).
    #[config(default = 5)]
    pub motion_kernel: usize,
    /// Hidden units of the configuration autoencoder.
    #[config(default = 256)]
    pub config_hidden: usize,
    /// Latent size of the configuration autoencoder.
    #[config(default = 64)]
    pub config_latent: usize,
    /// Hidden units of the solver.
    #[config(default = 512)]
    pub solver_hidden: usize,
    /// Residual blocks of the solver's trunk.
    #[config(default = 2)]
    pub solver_blocks: usize,
}

/// `x + W2 act(W1 x)`.
#[derive(Module, Debug)]
pub struct Residual {
    first: Linear,
    second: Linear,
}

impl Residual {
    fn new(width: usize, device: &Device) -> Residual {
        Residual {
            first: LinearConfig::new(width, width).init(device),
            second: LinearConfig::new(width, width).init(device),
        }
    }

    fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        let h = act(self.first.forward(x.clone()));
        act(x + self.second.forward(h))
    }
}

/// The joint tree and its two poolings, shared by the skeleton and motion networks.
#[derive(Clone, Debug)]
pub struct Hierarchy {
    /// Joints.
    pub joints: GroupTree,
    /// Members of each first-level pooled group, and that tree.
    pub first: (Vec<Vec<usize>>, GroupTree),
    /// Members of each second-level pooled group, and that tree.
    pub second: (Vec<Vec<usize>>, GroupTree),
}

impl Hierarchy {
    /// The poolings of a joint tree.
    pub fn new(parents: &[Option<usize>]) -> Hierarchy {
        let joints = GroupTree { parents: parents.to_vec() };
        let first = joints.pool();
        let second = first.1.pool();
        Hierarchy { joints, first, second }
    }
}

/// [E_T, D_T].
#[derive(Module, Debug)]
pub struct SkeletonAe {
    enc1: SkeletonLinear,
    pool1: Pooling,
    enc2: SkeletonLinear,
    pool2: Pooling,
    dec1: SkeletonLinear,
    dec2: SkeletonLinear,
}

impl SkeletonAe {
    /// A fresh autoencoder over `hierarchy`'s joints, 3 values per joint.
    pub fn new(h: &Hierarchy, sizes: &NetworkSizes, device: &Device) -> SkeletonAe {
        let [a, b] = sizes.skeleton_channels;
        let input = Channels::uniform(&h.joints, 3);
        let wide0 = Channels::uniform(&h.joints, a);
        let (pool1, _) = Pooling::new(&wide0, &h.first.0, device);
        let level1a = Channels::uniform(&h.first.1, a);
        let level1b = Channels::uniform(&h.first.1, b);
        let (pool2, _) = Pooling::new(&level1b, &h.second.0, device);
        SkeletonAe {
            enc1: SkeletonLinear::new(&input, &wide0, device),
            pool1,
            enc2: SkeletonLinear::new(&level1a, &level1b, device),
            pool2,
            dec1: SkeletonLinear::new(&level1b, &level1a, device),
            dec2: SkeletonLinear::new(&wide0, &input, device),
        }
    }

    /// Latent width.
    pub fn latent(h: &Hierarchy, sizes: &NetworkSizes) -> usize {
        h.second.1.len() * sizes.skeleton_channels[1]
    }

    /// # Shapes
    /// `[batch, 3 joints]` to `[batch, latent]`.
    pub fn encode(&self, x: Tensor<2>) -> Tensor<2> {
        let h = self.pool1.down(act(self.enc1.forward(x)));
        self.pool2.down(act(self.enc2.forward(h)))
    }

    /// # Shapes
    /// `[batch, latent]` to `[batch, 3 joints]`.
    pub fn decode(&self, z: Tensor<2>) -> Tensor<2> {
        let h = act(self.dec1.forward(self.pool2.up(z)));
        self.dec2.forward(self.pool1.up(h))
    }
}

/// [E_M, D_M].
#[derive(Module, Debug)]
pub struct MotionAe {
    enc1: SkeletonConv,
    pool1: Pooling,
    enc2: SkeletonConv,
    pool2: Pooling,
    skeleton: Linear,
    dec1: SkeletonConv,
    dec2: SkeletonConv,
}

/// Channels of a motion frame per joint: a quaternion, and the root's position besides.
pub fn motion_channels(h: &Hierarchy) -> Channels {
    let per_group = h.joints.parents.iter().map(|p| if p.is_none() { 7 } else { 4 }).collect();
    Channels { tree: h.joints.clone(), per_group }
}

impl MotionAe {
    /// A fresh autoencoder; `skeleton_width` is the size of the skeleton it is fed.
    pub fn new(h: &Hierarchy, sizes: &NetworkSizes, skeleton_width: usize, device: &Device) -> MotionAe {
        let [a, b] = sizes.motion_channels;
        let k = sizes.motion_kernel;
        let input = motion_channels(h);
        let wide0 = Channels::uniform(&h.joints, a);
        let (pool1, _) = Pooling::new(&wide0, &h.first.0, device);
        let level1a = Channels::uniform(&h.first.1, a);
        let level1b = Channels::uniform(&h.first.1, b);
        let (pool2, _) = Pooling::new(&level1b, &h.second.0, device);
        let latent_channels = h.second.1.len() * b;
        MotionAe {
            enc1: SkeletonConv::new(&input, &wide0, k, 2, device),
            pool1,
            enc2: SkeletonConv::new(&level1a, &level1b, k, 2, device),
            pool2,
            skeleton: LinearConfig::new(skeleton_width, latent_channels).init(device),
            dec1: SkeletonConv::new(&level1b, &level1a, k, 1, device),
            dec2: SkeletonConv::new(&wide0, &input, k, 1, device),
        }
    }

    /// Latent width for windows of `window` frames (a multiple of 4).
    pub fn latent(h: &Hierarchy, sizes: &NetworkSizes, window: usize) -> usize {
        h.second.1.len() * sizes.motion_channels[1] * (window / 4)
    }

    /// # Shapes
    /// `[batch, channels, window]` to `[batch, latent]` (flattened).
    pub fn encode(&self, x: Tensor<3>) -> Tensor<2> {
        let h = self.pool1.down_time(act(self.enc1.forward(x)));
        let z = self.pool2.down_time(act(self.enc2.forward(h)));
        let [b, c, t] = z.dims();
        z.reshape([b, c * t])
    }

    /// # Shapes
    /// `z`: `[batch, latent]`, `skeleton`: `[batch, skeleton_width]`; returns
    /// `[batch, channels, window]`.
    pub fn decode(&self, z: Tensor<2>, skeleton: Tensor<2>, window: usize) -> Tensor<3> {
        let [b, width] = z.dims();
        let t = window / 4;
        let z = z.reshape([b, width / t, t]);
        let z = z + self.skeleton.forward(skeleton).unsqueeze_dim(2); // [b, c, t]
        let h = act(self.dec1.forward(self.pool2.up_time(upsample_time(z))));
        self.dec2.forward(self.pool1.up_time(upsample_time(h)))
    }
}

/// [E_C, D_C].
#[derive(Module, Debug)]
pub struct ConfigAe {
    enc_in: Linear,
    enc_res1: Residual,
    enc_mid: Linear,
    enc_res2: Residual,
    enc_out: Linear,
    dec_in: Linear,
    dec_res1: Residual,
    dec_mid: Linear,
    dec_res2: Residual,
    dec_out: Linear,
}

impl ConfigAe {
    /// A fresh autoencoder of `width` configuration values conditioned on `skeleton_width`
    /// skeleton values.
    pub fn new(width: usize, skeleton_width: usize, sizes: &NetworkSizes, device: &Device) -> ConfigAe {
        let (h, l) = (sizes.config_hidden, sizes.config_latent);
        let lin = |i, o| LinearConfig::new(i, o).init(device);
        ConfigAe {
            enc_in: lin(width + skeleton_width, h),
            enc_res1: Residual::new(h, device),
            enc_mid: lin(h + skeleton_width, h),
            enc_res2: Residual::new(h, device),
            enc_out: lin(h, l),
            dec_in: lin(l + skeleton_width, h),
            dec_res1: Residual::new(h, device),
            dec_mid: lin(h + skeleton_width, h),
            dec_res2: Residual::new(h, device),
            dec_out: lin(h, width),
        }
    }

    /// # Shapes
    /// `x`: `[batch, width]`, `skeleton`: `[batch, skeleton_width]`; returns `[batch, latent]`.
    pub fn encode(&self, x: Tensor<2>, skeleton: Tensor<2>) -> Tensor<2> {
        let h = self.enc_res1.forward(act(self.enc_in.forward(Tensor::cat(vec![x, skeleton.clone()], 1))));
        let h = self.enc_res2.forward(act(self.enc_mid.forward(Tensor::cat(vec![h, skeleton], 1))));
        self.enc_out.forward(h)
    }

    /// # Shapes
    /// `z`: `[batch, latent]`, `skeleton`: `[batch, skeleton_width]`; returns `[batch, width]`.
    pub fn decode(&self, z: Tensor<2>, skeleton: Tensor<2>) -> Tensor<2> {
        let h = self.dec_res1.forward(act(self.dec_in.forward(Tensor::cat(vec![z, skeleton.clone()], 1))));
        let h = self.dec_res2.forward(act(self.dec_mid.forward(Tensor::cat(vec![h, skeleton], 1))));
        self.dec_out.forward(h)
    }
}

/// The solver: a window of normalised raw markers to the three codes (or, `direct`, to
/// standardised skeleton, configuration and motion).
#[derive(Module, Debug)]
pub struct SolverNet {
    input: Linear,
    trunk: Vec<Residual>,
    skeleton_res: Residual,
    skeleton: Linear,
    config_res: Residual,
    config: Linear,
    motion_res: Residual,
    motion: Linear,
}

/// Output widths of a [`SolverNet`].
#[derive(Clone, Copy, Debug)]
pub struct SolverWidths {
    /// Input features.
    pub input: usize,
    /// Skeleton code (or standardised offsets).
    pub skeleton: usize,
    /// Configuration code (or standardised configuration).
    pub config: usize,
    /// Motion code (or standardised motion window).
    pub motion: usize,
}

impl SolverNet {
    /// A fresh solver.
    pub fn new(widths: SolverWidths, sizes: &NetworkSizes, device: &Device) -> SolverNet {
        let h = sizes.solver_hidden;
        let lin = |i, o| LinearConfig::new(i, o).init(device);
        SolverNet {
            input: lin(widths.input, h),
            trunk: (0..sizes.solver_blocks).map(|_| Residual::new(h, device)).collect(),
            skeleton_res: Residual::new(h, device),
            skeleton: lin(h, widths.skeleton),
            config_res: Residual::new(h, device),
            config: lin(h, widths.config),
            motion_res: Residual::new(h, device),
            motion: lin(h, widths.motion),
        }
    }

    /// # Shapes
    /// `x`: `[batch, input]`; returns the skeleton, configuration and motion outputs.
    pub fn forward(&self, x: Tensor<2>) -> (Tensor<2>, Tensor<2>, Tensor<2>) {
        let mut h = act(self.input.forward(x));
        for block in &self.trunk {
            h = block.forward(h);
        }
        (
            self.skeleton.forward(self.skeleton_res.forward(h.clone())),
            self.config.forward(self.config_res.forward(h.clone())),
            self.motion.forward(self.motion_res.forward(h)),
        )
    }
}
