/*!
Skeleton-aware operators after Aberman et al. (2020), which MoCap-Solver's template-skeleton
and motion autoencoders are built from: channels are grouped by joint, and a layer's output
group sees only the input groups within two steps of it on the joint graph
([`SkeletonLinear`], [`SkeletonConv`], dense weights multiplied by a fixed 0/1 mask);
[`Pooling`] merges pairs of consecutive joints along each chain (a mean), and unpooling
copies a merged group back to its members.

Aberman works on edges (bones) plus a global group; here the groups are joints (the root
carries the global motion), which gives the same chains for a tree with the root at its
hub and needs no special case for the global group. Padding is zero, not reflection
(burn's convolution pads with zeros).
*/

use burn::module::{Initializer, Param};
use burn::prelude::*;
use burn::tensor::module::conv1d;
use burn::tensor::ops::ConvOptions;

/// A tree of channel groups (joints, or pooled joints).
#[derive(Clone, Debug, PartialEq)]
pub struct GroupTree {
    /// Parent of each group, `None` for the root; parents precede children.
    pub parents: Vec<Option<usize>>,
}

impl GroupTree {
    /// Number of groups.
    pub fn len(&self) -> usize {
        self.parents.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.parents.is_empty()
    }

    fn children(&self, g: usize) -> usize {
        self.parents.iter().filter(|p| **p == Some(g)).count()
    }

    /// Graph distance between every pair of groups (breadth-first over the tree's edges).
    pub fn distances(&self) -> Vec<Vec<usize>> {
        let n = self.len();
        let mut adjacency = vec![Vec::new(); n];
        for (g, p) in self.parents.iter().enumerate() {
            if let Some(p) = *p {
                adjacency[g].push(p);
                adjacency[p].push(g);
            }
        }
        (0..n)
            .map(|start| {
                let mut d = vec![usize::MAX; n];
                d[start] = 0;
                let mut queue = std::collections::VecDeque::from([start]);
                while let Some(g) = queue.pop_front() {
                    for &h in &adjacency[g] {
                        if d[h] == usize::MAX {
                            d[h] = d[g] + 1;
                            queue.push_back(h);
                        }
                    }
                }
                d
            })
            .collect()
    }

    /// Pairs consecutive groups along chains (a group and its parent when the parent has
    /// no other child), top-down; returns the members of each pooled group and the pooled
    /// tree.
    pub fn pool(&self) -> (Vec<Vec<usize>>, GroupTree) {
        let n = self.len();
        let mut merged_into: Vec<Option<usize>> = vec![None; n];
        let mut members: Vec<Vec<usize>> = Vec::new();
        for g in 0..n {
            if merged_into[g].is_some() {
                continue;
            }
            let pair_with_parent = self.parents[g].is_some_and(|p| {
                self.children(p) == 1 && members[merged_into[p].expect("parents come first")].len() == 1
            });
            match (pair_with_parent, self.parents[g]) {
                (true, Some(p)) => {
                    let k = merged_into[p].expect("parents come first");
                    members[k].push(g);
                    merged_into[g] = Some(k);
                }
                _ => {
                    merged_into[g] = Some(members.len());
                    members.push(vec![g]);
                }
            }
        }
        let parents = members
            .iter()
            .map(|m| self.parents[m[0]].map(|p| merged_into[p].expect("every group is pooled")))
            .collect();
        (members, GroupTree { parents })
    }
}

/// Channel layout of a layer: how many channels each group has.
#[derive(Clone, Debug, PartialEq)]
pub struct Channels {
    /// The groups.
    pub tree: GroupTree,
    /// Channels of each group.
    pub per_group: Vec<usize>,
}

impl Channels {
    /// `per_group` channels in every group of `tree`.
    pub fn uniform(tree: &GroupTree, per_group: usize) -> Channels {
        Channels { tree: tree.clone(), per_group: vec![per_group; tree.len()] }
    }

    /// Total channels.
    pub fn total(&self) -> usize {
        self.per_group.iter().sum()
    }

    /// The group of each channel.
    fn owners(&self) -> Vec<usize> {
        self.per_group.iter().enumerate().flat_map(|(g, &c)| std::iter::repeat_n(g, c)).collect()
    }
}

/// The 0/1 mask `[out, in]`: an output channel sees the input channels of groups within
/// `radius` of its own group (both layouts over the same tree).
fn neighbourhood_mask(input: &Channels, output: &Channels, radius: usize) -> (Vec<f32>, usize) {
    let d = &input.tree.distances();
    let (ins, outs) = (input.owners(), output.owners());
    let mask: Vec<f32> =
        outs.iter().flat_map(|&o| ins.iter().map(move |&i| if d[o][i] <= radius { 1.0 } else { 0.0 })).collect();
    let widest = outs.iter().map(|&o| ins.iter().filter(|&&i| d[o][i] <= radius).count()).max().unwrap_or(1);
    (mask, widest)
}

/// The neighbourhood radius of every skeleton-aware layer (Aberman: 2).
pub const RADIUS: usize = 2;

/// A fully connected layer whose output groups see only neighbouring input groups.
#[derive(Module, Debug)]
pub struct SkeletonLinear {
    weight: Param<Tensor<2>>,
    bias: Param<Tensor<1>>,
    /// `[in, out]` 0/1.
    mask: Tensor<2>,
}

impl SkeletonLinear {
    /// A freshly initialised layer (Kaiming-uniform over each output's visible inputs).
    pub fn new(input: &Channels, output: &Channels, device: &Device) -> SkeletonLinear {
        let (mask, fan_in) = neighbourhood_mask(input, output, RADIUS);
        let (i, o) = (input.total(), output.total());
        let init = Initializer::KaimingUniform { gain: 1.0 / 3f64.sqrt(), fan_out_only: false };
        let mask = Tensor::<2>::from_data(TensorData::new(mask, [o, i]), device).transpose();
        SkeletonLinear {
            weight: init.init_with([i, o], Some(fan_in), Some(o), device),
            bias: Initializer::Zeros.init_with([o], Some(fan_in), Some(o), device),
            mask,
        }
    }

    /// # Shapes
    /// `x`: `[batch, in]`; returns `[batch, out]`.
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        let w = self.weight.val() * self.mask.clone(); // [in, out]
        x.matmul(w) + self.bias.val().unsqueeze_dim(0) // [batch, out]
    }
}

/// A temporal convolution whose output groups see only neighbouring input groups.
#[derive(Module, Debug)]
pub struct SkeletonConv {
    weight: Param<Tensor<3>>,
    bias: Param<Tensor<1>>,
    /// `[out, in, kernel]` 0/1.
    mask: Tensor<3>,
    stride: usize,
    padding: usize,
}

impl SkeletonConv {
    /// A freshly initialised layer with an odd `kernel`, zero padding that keeps the length
    /// (divided by `stride`).
    pub fn new(input: &Channels, output: &Channels, kernel: usize, stride: usize, device: &Device) -> SkeletonConv {
        let (mask, fan_in) = neighbourhood_mask(input, output, RADIUS);
        let (i, o) = (input.total(), output.total());
        let mask: Vec<f32> = mask.iter().flat_map(|&m| std::iter::repeat_n(m, kernel)).collect();
        let init = Initializer::KaimingUniform { gain: 1.0 / 3f64.sqrt(), fan_out_only: false };
        SkeletonConv {
            weight: init.init_with([o, i, kernel], Some(fan_in * kernel), Some(o * kernel), device),
            bias: Initializer::Zeros.init_with([o], Some(fan_in * kernel), Some(o), device),
            mask: Tensor::from_data(TensorData::new(mask, [o, i, kernel]), device),
            stride,
            padding: kernel / 2,
        }
    }

    /// # Shapes
    /// `x`: `[batch, in, time]`; returns `[batch, out, time / stride]`.
    pub fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        let w = self.weight.val() * self.mask.clone(); // [out, in, kernel]
        conv1d(x, w, Some(self.bias.val()), ConvOptions::new([self.stride], [self.padding], [1], 1))
    }
}

/// Pooling from one group tree to the next ([`GroupTree::pool`]) as fixed matrices.
#[derive(Module, Debug)]
pub struct Pooling {
    /// `[fine, coarse]`: the mean over members.
    down: Tensor<2>,
    /// `[coarse, fine]`: copy to members.
    up: Tensor<2>,
}

impl Pooling {
    /// Pooling of `fine` (every member group must have the same channel count) into the
    /// layout `coarse` builds from `members`.
    pub fn new(fine: &Channels, members: &[Vec<usize>], device: &Device) -> (Pooling, Vec<usize>) {
        let starts: Vec<usize> = fine.per_group.iter().scan(0, |s, &c| Some(std::mem::replace(s, *s + c))).collect();
        let coarse_per_group: Vec<usize> = members.iter().map(|m| fine.per_group[m[0]]).collect();
        let (f, c) = (fine.total(), coarse_per_group.iter().sum::<usize>());
        let (mut down, mut up) = (vec![0.0f32; f * c], vec![0.0f32; c * f]);
        let mut column = 0;
        for (k, m) in members.iter().enumerate() {
            for ch in 0..coarse_per_group[k] {
                for &g in m {
                    let row = starts[g] + ch;
                    down[row * c + column] = 1.0 / m.len() as f32;
                    up[column * f + row] = 1.0;
                }
                column += 1;
            }
        }
        let pooling = Pooling {
            down: Tensor::from_data(TensorData::new(down, [f, c]), device),
            up: Tensor::from_data(TensorData::new(up, [c, f]), device),
        };
        (pooling, coarse_per_group)
    }

    /// # Shapes
    /// `[batch, fine]` to `[batch, coarse]`.
    pub fn down(&self, x: Tensor<2>) -> Tensor<2> {
        x.matmul(self.down.clone())
    }

    /// # Shapes
    /// `[batch, coarse]` to `[batch, fine]`.
    pub fn up(&self, x: Tensor<2>) -> Tensor<2> {
        x.matmul(self.up.clone())
    }

    /// # Shapes
    /// `[batch, fine, time]` to `[batch, coarse, time]`.
    pub fn down_time(&self, x: Tensor<3>) -> Tensor<3> {
        over_channels(x, &self.down)
    }

    /// # Shapes
    /// `[batch, coarse, time]` to `[batch, fine, time]`.
    pub fn up_time(&self, x: Tensor<3>) -> Tensor<3> {
        over_channels(x, &self.up)
    }
}

/// Applies a `[in, out]` channel matrix to `[batch, in, time]`.
fn over_channels(x: Tensor<3>, m: &Tensor<2>) -> Tensor<3> {
    let [b, c, t] = x.dims();
    let out = m.dims()[1];
    x.swap_dims(1, 2).reshape([b * t, c]).matmul(m.clone()).reshape([b, t, out]).swap_dims(1, 2)
}

/// Doubles the time axis by repeating every sample.
///
/// # Shapes
/// `[batch, channels, time]` to `[batch, channels, 2 time]`.
pub fn upsample_time(x: Tensor<3>) -> Tensor<3> {
    let [b, c, t] = x.dims();
    x.unsqueeze_dim::<4>(3).repeat_dim(3, 2).reshape([b, c, 2 * t])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// body24's parents (pelvis, legs, spine, neck-head, arms).
    fn body24() -> GroupTree {
        let p = [
            None,
            Some(0),
            Some(0),
            Some(0),
            Some(1),
            Some(2),
            Some(3),
            Some(4),
            Some(5),
            Some(6),
            Some(7),
            Some(8),
            Some(9),
            Some(9),
            Some(9),
            Some(12),
            Some(13),
            Some(14),
            Some(16),
            Some(17),
            Some(18),
            Some(19),
            Some(20),
            Some(21),
        ];
        GroupTree { parents: p.to_vec() }
    }

    #[test]
    fn pooling_pairs_chain_neighbours_and_keeps_a_tree() {
        let (members, coarse) = body24().pool();
        assert_eq!(members.iter().map(Vec::len).sum::<usize>(), 24);
        assert!(members.iter().all(|m| m.len() <= 2));
        assert!(members.len() < 24 && members.len() >= 12, "{members:?}");
        // Parents come first in the pooled tree too.
        for (g, p) in coarse.parents.iter().enumerate() {
            assert!(p.is_none_or(|p| p < g));
        }
        let (m2, _) = coarse.pool();
        assert!(m2.len() < members.len());
    }

    #[test]
    fn masks_cut_far_joints_and_pooling_round_trips() {
        let device = Device::flex();
        let tree = body24();
        let ch = Channels::uniform(&tree, 2);
        let layer = SkeletonLinear::new(&ch, &ch, &device);
        // A change at the left foot (joint 10) must not reach the head (15).
        let mut x = vec![0.0f32; 48];
        let base = crate::model::values(layer.forward(Tensor::from_data(TensorData::new(x.clone(), [1, 48]), &device)));
        x[20] = 1.0;
        let moved = crate::model::values(layer.forward(Tensor::from_data(TensorData::new(x, [1, 48]), &device)));
        assert_eq!(base[30], moved[30]);
        assert_ne!(base[20..22], moved[20..22]);
        let (members, _) = tree.pool();
        let (pool, _) = Pooling::new(&ch, &members, &device);
        let v: Vec<f32> = (0..48).map(|i| (i / 2) as f32).collect();
        let down = pool.down(Tensor::from_data(TensorData::new(v, [1, 48]), &device));
        let back = crate::model::values(pool.up(down));
        assert_eq!(back.len(), 48);
        assert_eq!(back[0], 0.0); // the pelvis stays alone
    }
}
