//! Decoding codes into skeletons, configurations and poses (shared by training and
//! solving), and the losses training takes on them.

use super::card::{Networks, PART_WEIGHTS, Shape, Standardisers};
use crate::kinematics::forward_kinematics;
use crate::model::Standardiser;
use burn::prelude::*;

/// Tensors of a standardiser, for `x * std + mean` on a device.
pub(crate) struct Scale {
    pub(crate) mean: Tensor<1>,
    pub(crate) std: Tensor<1>,
}

impl Scale {
    pub(crate) fn new(s: &Standardiser, device: &Device) -> Scale {
        Scale {
            mean: Tensor::from_floats(s.mean.as_slice(), device),
            std: Tensor::from_floats(s.std.as_slice(), device),
        }
    }

    /// `[rows, width]` standardised to real values.
    pub(crate) fn invert(&self, x: Tensor<2>) -> Tensor<2> {
        x * self.std.clone().unsqueeze_dim(0) + self.mean.clone().unsqueeze_dim(0)
    }
}

/// What the decoders give for a batch of windows.
pub(crate) struct Decoded {
    /// `[b, 3 J]` standardised offsets.
    pub(crate) skeleton_std: Tensor<2>,
    /// `[b, J, 3]` offsets, metres.
    pub(crate) offsets: Tensor<3>,
    /// `[b, 3 M slots]` standardised configuration.
    pub(crate) config_std: Tensor<2>,
    /// `[b, M, slots, 3]` configuration, metres.
    pub(crate) config: Tensor<4>,
    /// `[b, window, channels]` standardised motion.
    pub(crate) motion_std: Tensor<3>,
    /// `[b window, J, 4]` local rotations.
    pub(crate) local: Tensor<3>,
    /// `[b window, 3]` root positions.
    pub(crate) root: Tensor<2>,
}

/// Decoding shared by training and solving.
pub(crate) struct Decoder<'a> {
    pub(crate) shape: &'a Shape,
    pub(crate) direct: bool,
    pub(crate) skeleton: Scale,
    pub(crate) config: Scale,
    pub(crate) motion: Scale,
    pub(crate) quat_index: Tensor<1, Int>,
    pub(crate) root_index: Tensor<1, Int>,
}

impl<'a> Decoder<'a> {
    pub(crate) fn new(shape: &'a Shape, direct: bool, s: &Standardisers, device: &Device) -> Decoder<'a> {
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
    pub(crate) fn static_parts(
        &self,
        nets: &Networks,
        skeleton: Tensor<2>,
        config: Tensor<2>,
    ) -> (Tensor<2>, Tensor<2>) {
        if self.direct {
            return (skeleton, config);
        }
        let skeleton_std = nets.skeleton.decode(skeleton);
        let config_std = nets.config.decode(config, skeleton_std.clone());
        (skeleton_std, config_std)
    }

    pub(crate) fn decode(
        &self,
        nets: &Networks,
        skeleton_std: Tensor<2>,
        config_std: Tensor<2>,
        motion: Tensor<2>,
    ) -> Decoded {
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
    pub(crate) fn real(&self, skeleton_std: Tensor<2>, config_std: Tensor<2>, motion_std: Tensor<3>) -> Decoded {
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
    pub(crate) fn kinematics(&self, d: &Decoded) -> (Tensor<4>, Tensor<3>) {
        self.kinematics_every(d, 1)
    }

    /// The same on every `stride`-th frame of each window: `[b window / stride, ...]`.
    pub(crate) fn kinematics_every(&self, d: &Decoded, stride: usize) -> (Tensor<4>, Tensor<3>) {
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
pub(crate) fn weighted_smooth_l1(a: Tensor<2>, b: Tensor<2>, weights: &Tensor<1>, beta: f32) -> Tensor<1> {
    let d = (a - b).abs();
    let quadratic = d.clone().lower_elem(beta);
    let l = d.clone().powf_scalar(2.0) * (0.5 / beta);
    let lin = d - 0.5 * beta;
    (l.mask_where(quadratic.bool_not(), lin) * weights.clone().unsqueeze_dim(0)).mean()
}

/// Per-value weights (mean 1) from per-item body parts, each item `repeat` values wide.
pub(crate) fn part_weights(parts: &[u8], repeat: usize, device: &Device) -> Tensor<1> {
    let w: Vec<f32> = parts.iter().map(|&p| PART_WEIGHTS.get(p as usize).copied().unwrap_or(1.0)).collect();
    let mean = w.iter().sum::<f32>() / w.len().max(1) as f32;
    let v: Vec<f32> = w.iter().flat_map(|&x| std::iter::repeat_n(x / mean, repeat)).collect();
    Tensor::from_floats(v.as_slice(), device)
}

/// Centimetres per metre: position terms of every loss are taken in centimetres, so that
/// the paper's ratios between position and (standardised) rotation terms act on comparable
/// magnitudes (the paper does not say its units).
pub(crate) const CM: f32 = 100.0;
pub(crate) const BETA: f32 = 0.1;
/// Standardised solver inputs are clamped to this many deviations when solving.
pub(crate) const INPUT_BOUND: f32 = 6.0;
/// The solver's L2 penalty (gamma of equation 3-4).
pub(crate) const SOLVER_WEIGHT_DECAY: f32 = 1e-5;

pub(crate) fn rows(values: &[f32], width: usize, indices: &[usize], device: &Device) -> Tensor<2> {
    let mut out = Vec::with_capacity(indices.len() * width);
    for &i in indices {
        out.extend_from_slice(&values[i * width..(i + 1) * width]);
    }
    Tensor::from_data(TensorData::new(out, [indices.len(), width]), device)
}

/// Every `stride`-th frame of each window.
///
/// # Shapes
/// `x`: `[b window, a, c]`; returns `[b window / stride, a, c]`.
pub(crate) fn every_frame(x: Tensor<3>, window: usize, stride: usize) -> Tensor<3> {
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
