/*!
Forward kinematics and linear blend skinning on tensors, so that losses can be taken on
joint positions and markers and their gradients reach the networks (MoCap-Solver's FK and
LBS layers). Quaternions are `(x, y, z, w)`, as `glam` stores them; rotation matrices are
row-major, 9 values.
*/

use burn::prelude::*;

/// Batched 3x3 products `a b` by broadcasting (a batched matmul of tiny matrices is slow on
/// the CPU backend: one GEMM call per matrix).
///
/// # Shapes
/// `a`: `[n, 3, 3]`, `b`: `[n, 3, k]`; returns `[n, 3, k]`.
pub fn matmul3(a: Tensor<3>, b: Tensor<3>) -> Tensor<3> {
    let [n, _, k] = b.dims();
    (a.unsqueeze_dim::<4>(3) * b.unsqueeze_dim::<4>(1)).sum_dim(2).reshape([n, 3, k])
}

/// Unit quaternions to rotation matrices (normalising first).
///
/// # Shapes
/// `q`: `[n, 4]`; returns `[n, 3, 3]`.
pub fn quat_to_matrix(q: Tensor<2>) -> Tensor<3> {
    let [n, _] = q.dims();
    let norm = q.clone().powf_scalar(2.0).sum_dim(1).sqrt().clamp_min(1e-6); // [n, 1]
    let q = q / norm;
    let c = |k: usize| q.clone().slice([0..n, k..k + 1]); // [n, 1]
    let (x, y, z, w) = (c(0), c(1), c(2), c(3));
    let two = |a: &Tensor<2>, b: &Tensor<2>| a.clone() * b.clone() * 2.0;
    let (xx, yy, zz) = (two(&x, &x), two(&y, &y), two(&z, &z));
    let (xy, xz, yz) = (two(&x, &y), two(&x, &z), two(&y, &z));
    let (wx, wy, wz) = (two(&w, &x), two(&w, &y), two(&w, &z));
    let one = || Tensor::<2>::ones([n, 1], &q.device());
    let rows = vec![
        one() - yy.clone() - zz.clone(),
        xy.clone() - wz.clone(),
        xz.clone() + wy.clone(),
        xy + wz,
        one() - xx.clone() - zz,
        yz.clone() - wx.clone(),
        xz - wy,
        yz + wx,
        one() - xx - yy,
    ];
    Tensor::cat(rows, 1).reshape([n, 3, 3])
}

/// Global joint transforms from local rotations, the root's position and bone offsets.
///
/// # Shapes
/// `local`: `[n, joints, 4]` (the root's is its global rotation); `root`: `[n, 3]`;
/// `offsets`: `[n, joints, 3]` (each joint's rest offset from its parent). Returns global
/// rotations `[n, joints, 3, 3]` and positions `[n, joints, 3]`.
pub fn forward_kinematics(
    local: Tensor<3>,
    root: Tensor<2>,
    offsets: Tensor<3>,
    parents: &[Option<usize>],
) -> (Tensor<4>, Tensor<3>) {
    let [n, j, _] = local.dims();
    let matrices = quat_to_matrix(local.reshape([n * j, 4])).reshape([n, j, 3, 3]);
    let mut rotations: Vec<Tensor<3>> = Vec::with_capacity(j);
    let mut positions: Vec<Tensor<2>> = Vec::with_capacity(j);
    for (k, parent) in parents.iter().enumerate() {
        let r = matrices.clone().slice([0..n, k..k + 1]).reshape([n, 3, 3]);
        match *parent {
            None => {
                rotations.push(r);
                positions.push(root.clone());
            }
            Some(p) => {
                let o = offsets.clone().slice([0..n, k..k + 1]).reshape([n, 3, 1]);
                let moved = matmul3(rotations[p].clone(), o).reshape([n, 3]);
                positions.push(positions[p].clone() + moved);
                rotations.push(matmul3(rotations[p].clone(), r));
            }
        }
    }
    (Tensor::stack(rotations, 1), Tensor::stack(positions, 1))
}

/// Rest-pose joint positions (every rotation the identity, the root at the origin).
///
/// # Shapes
/// `offsets`: `[n, joints, 3]`; returns `[n, joints, 3]`.
pub fn rest_positions(offsets: Tensor<3>, parents: &[Option<usize>]) -> Tensor<3> {
    let [n, _, _] = offsets.dims();
    let mut positions: Vec<Tensor<2>> = Vec::with_capacity(parents.len());
    for (k, parent) in parents.iter().enumerate() {
        let o = offsets.clone().slice([0..n, k..k + 1]).reshape([n, 3]);
        positions.push(match *parent {
            None => o.zeros_like(),
            Some(p) => positions[p].clone() + o,
        });
    }
    Tensor::stack(positions, 1)
}

/// A marker set's skinning layout: `slots` influences per marker, unused ones with weight 0.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SkinLayout {
    /// Influences per marker.
    pub slots: usize,
    /// `markers * slots` joint indices (0 for unused slots).
    pub joints: Vec<usize>,
    /// `markers * slots` weights.
    pub weights: Vec<f32>,
}

impl SkinLayout {
    /// Number of markers.
    pub fn markers(&self) -> usize {
        self.joints.len() / self.slots.max(1)
    }

    /// Markers by linear blend skinning: `sum_k w_k (R_j(k) c_k + p_j(k))`.
    ///
    /// # Shapes
    /// `rotations`: `[n, joints, 3, 3]`; `positions`: `[n, joints, 3]`; `offsets`:
    /// `[n, markers, slots, 3]`. Returns `[n, markers, 3]`.
    pub fn skin(&self, rotations: Tensor<4>, positions: Tensor<3>, offsets: Tensor<4>) -> Tensor<3> {
        let [n, _, _, _] = rotations.dims();
        let (m, s) = (self.markers(), self.slots);
        let device = positions.device();
        let index = Tensor::<1, Int>::from_data(
            TensorData::new(self.joints.iter().map(|&j| j as i64).collect::<Vec<_>>(), [m * s]),
            &device,
        );
        let r = rotations.select(1, index.clone()).reshape([n * m * s, 3, 3]);
        let p = positions.select(1, index).reshape([n, m, s, 3]);
        let c = offsets.reshape([n * m * s, 3, 1]);
        let moved = matmul3(r, c).reshape([n, m, s, 3]) + p;
        let w = Tensor::<1>::from_data(TensorData::new(self.weights.clone(), [m * s]), &device).reshape([1, m, s, 1]);
        (moved * w).sum_dim(2).reshape([n, m, 3])
    }

    /// Rest-pose markers (identity rotations): `sum_k w_k (c_k + p_j(k))`.
    ///
    /// # Shapes
    /// `rest`: `[n, joints, 3]` rest joint positions; `offsets`: `[n, markers, slots, 3]`.
    /// Returns `[n, markers, 3]`.
    pub fn skin_rest(&self, rest: Tensor<3>, offsets: Tensor<4>) -> Tensor<3> {
        let [n, _, _] = rest.dims();
        let (m, s) = (self.markers(), self.slots);
        let device = rest.device();
        let index = Tensor::<1, Int>::from_data(
            TensorData::new(self.joints.iter().map(|&j| j as i64).collect::<Vec<_>>(), [m * s]),
            &device,
        );
        let p = rest.select(1, index).reshape([n, m, s, 3]);
        let w = Tensor::<1>::from_data(TensorData::new(self.weights.clone(), [m * s]), &device).reshape([1, m, s, 1]);
        ((offsets + p) * w).sum_dim(2).reshape([n, m, 3])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::values;
    use mocap_core::{Quat, Vec3};

    #[test]
    fn tensor_fk_matches_glam() {
        let device = Device::flex();
        let parents = [None, Some(0), Some(1)];
        let q = [Quat::from_rotation_z(0.7), Quat::from_rotation_x(-0.4), Quat::from_rotation_y(1.1)];
        let offsets = [Vec3::ZERO, Vec3::new(0.0, 0.0, 0.5), Vec3::new(0.3, 0.0, 0.0)];
        let root = Vec3::new(1.0, 2.0, 0.9);
        let local =
            Tensor::<1>::from_floats(q.iter().flat_map(|q| q.to_array()).collect::<Vec<_>>().as_slice(), &device)
                .reshape([1, 3, 4]);
        let off =
            Tensor::<1>::from_floats(offsets.iter().flat_map(|o| o.to_array()).collect::<Vec<_>>().as_slice(), &device)
                .reshape([1, 3, 3]);
        let (rot, pos) = forward_kinematics(
            local,
            Tensor::<1>::from_floats(root.to_array(), &device).reshape([1, 3]),
            off,
            &parents,
        );
        let pos = values(pos);
        let (mut g, mut p) = (vec![q[0]], vec![root]);
        for k in 1..3 {
            p.push(p[k - 1] + g[k - 1] * offsets[k]);
            g.push(g[k - 1] * q[k]);
        }
        for k in 0..3 {
            assert!(Vec3::new(pos[3 * k], pos[3 * k + 1], pos[3 * k + 2]).distance(p[k]) < 1e-5, "joint {k}");
        }
        let r = values(rot);
        let m = glam::Mat3::from_quat(g[2]);
        assert!((r[2 * 9 + 1] - m.y_axis.x).abs() < 1e-5); // row 0, column 1
    }
}
