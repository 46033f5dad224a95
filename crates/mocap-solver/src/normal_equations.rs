/*!
Normal equations over 3x3 blocks with a fixed sparsity pattern, solved by a sparse block
Cholesky factorisation: the per-frame marker fit's system ([`crate::refine`]).

A marker moves with the joints of its skinning chains only, so the fit's Gauss-Newton
matrix couples a joint with its ancestors and descendants and with little else. Eliminated
leaves first, such a matrix factors with almost no fill-in: about a third of the
arithmetic of a dense factorisation, in fixed-size 3x3 blocks instead of nalgebra's
dynamically sized loops. The dense 78x78 factorisation was a fifth of a whole `mocap
solve`; nalgebra has no sparse Cholesky, and sparse crates' general-purpose orderings and
storage cost more than they save at this size.
*/

type Block = [[f64; 3]; 3];

const ZERO: Block = [[0.0; 3]; 3];
const NONE: u32 = u32::MAX;

/// Which blocks of a symmetric block matrix can be non-zero, with the elimination order and
/// the fill-in of its factorisation worked out once, down to the list of block updates the
/// factorisation makes.
#[derive(Clone, Debug)]
pub struct BlockPattern {
    /// Elimination position of each block row.
    position: Vec<usize>,
    /// Slot of block (row, column) in the factor's storage, row-major over positions,
    /// lower triangle (`row >= column`) only; [`NONE`] where the block stays zero.
    slot: Vec<u32>,
    slots: usize,
    /// Per position `k`: the slot of its diagonal block, and the positions below it with a
    /// non-zero block in its column, with those blocks' slots.
    columns: Vec<(u32, Vec<(usize, u32)>)>,
    /// Per position `k`: `(target, a, b)` slots of the updates `L[i][r] -= L[i][k] L[r][k]ᵀ`
    /// its elimination makes.
    updates: Vec<Vec<(u32, u32, u32)>>,
}

/// Where a block `(a, b)` of `H` is stored: its slot, and whether it is stored transposed
/// (`b` eliminated after `a`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Coupling {
    slot: u32,
    transposed: bool,
}

impl BlockPattern {
    /// A pattern of `blocks` block rows, eliminated in `order` (every block once), where
    /// each group of `couplings` may be non-zero together (every pair within a group).
    ///
    /// # Panics
    /// If `order` is not a permutation of `0..blocks`, or a group names a block outside it.
    pub fn new(blocks: usize, order: &[usize], couplings: impl IntoIterator<Item = Vec<usize>>) -> BlockPattern {
        let mut position = vec![usize::MAX; blocks];
        for (p, &b) in order.iter().enumerate() {
            position[b] = p;
        }
        assert!(order.len() == blocks && position.iter().all(|&p| p < blocks), "the order is not a permutation");
        let mut nonzero = vec![false; blocks * blocks];
        for p in 0..blocks {
            nonzero[p * blocks + p] = true;
        }
        for group in couplings {
            for &a in &group {
                for &b in &group {
                    let (pa, pb) = (position[a], position[b]);
                    nonzero[pa.max(pb) * blocks + pa.min(pb)] = true;
                }
            }
        }
        // Symbolic elimination: eliminating a position couples every pair below it.
        let mut below = Vec::with_capacity(blocks);
        for k in 0..blocks {
            let rows: Vec<usize> = (k + 1..blocks).filter(|&i| nonzero[i * blocks + k]).collect();
            for (x, &i) in rows.iter().enumerate() {
                for &l in &rows[..=x] {
                    nonzero[i * blocks + l] = true;
                }
            }
            below.push(rows);
        }
        let mut slot = vec![NONE; blocks * blocks];
        let mut slots = 0;
        for (cell, _) in nonzero.iter().enumerate().filter(|(_, nz)| **nz) {
            slot[cell] = slots as u32;
            slots += 1;
        }
        let at = |row: usize, column: usize| slot[row * blocks + column];
        let columns = (0..blocks).map(|k| (at(k, k), below[k].iter().map(|&i| (i, at(i, k))).collect())).collect();
        let updates = (0..blocks)
            .map(|k| {
                let rows = &below[k];
                let mut list = Vec::with_capacity(rows.len() * (rows.len() + 1) / 2);
                for (x, &i) in rows.iter().enumerate() {
                    for &r in &rows[..=x] {
                        list.push((at(i, r), at(i, k), at(r, k)));
                    }
                }
                list
            })
            .collect();
        BlockPattern { position, slot, slots, columns, updates }
    }

    /// Where block `(a, b)` is stored, if the pattern couples the two.
    pub fn coupling(&self, a: usize, b: usize) -> Option<Coupling> {
        let (pa, pb) = (self.position[a], self.position[b]);
        let (row, column) = (pa.max(pb), pa.min(pb));
        let slot = self.slot[row * self.blocks() + column];
        (slot != NONE).then_some(Coupling { slot, transposed: pa < pb })
    }

    fn blocks(&self) -> usize {
        self.position.len()
    }
}

/// A symmetric system `H x = g` over a [`BlockPattern`], filled block by block.
pub struct BlockSystem<'p> {
    pattern: &'p BlockPattern,
    /// The lower triangle of `H` (then of its factor), by slot.
    matrix: Vec<Block>,
    /// The right-hand side by position.
    rhs: Vec<[f64; 3]>,
}

impl<'p> BlockSystem<'p> {
    /// An all-zero system.
    pub fn new(pattern: &'p BlockPattern) -> BlockSystem<'p> {
        BlockSystem { pattern, matrix: vec![ZERO; pattern.slots], rhs: vec![[0.0; 3]; pattern.blocks()] }
    }

    /// Adds `block` to `H[a][b]` (and so its transpose to `H[b][a]`); `a` and `b` must be
    /// coupled in the pattern.
    ///
    /// # Panics
    /// If they are not.
    #[cfg(test)]
    fn add(&mut self, a: usize, b: usize, block: &Block) {
        let coupling = self.pattern.coupling(a, b);
        let coupling = coupling.unwrap_or_else(|| panic!("blocks {a} and {b} are not coupled in the pattern"));
        self.add_coupled(coupling, block);
    }

    /// Adds `block` to the block `coupling` names (from [`BlockPattern::coupling`], for
    /// callers that add to the same blocks many times).
    pub fn add_coupled(&mut self, coupling: Coupling, block: &Block) {
        let target = &mut self.matrix[coupling.slot as usize];
        if coupling.transposed {
            for r in 0..3 {
                for c in 0..3 {
                    target[r][c] += block[c][r];
                }
            }
        } else {
            for r in 0..3 {
                for c in 0..3 {
                    target[r][c] += block[r][c];
                }
            }
        }
    }

    /// Adds `value` to the diagonal entries of block `a`.
    pub fn add_diagonal(&mut self, a: usize, value: [f64; 3]) {
        let p = self.pattern.position[a];
        let target = &mut self.matrix[self.pattern.columns[p].0 as usize];
        for k in 0..3 {
            target[k][k] += value[k];
        }
    }

    /// Adds `value` to the right-hand side of block `a`.
    pub fn add_rhs(&mut self, a: usize, value: [f64; 3]) {
        let target = &mut self.rhs[self.pattern.position[a]];
        for k in 0..3 {
            target[k] += value[k];
        }
    }

    /// Solves the system, consuming it: `x` by block, or `None` when `H` is not positive
    /// definite.
    pub fn solve(mut self) -> Option<Vec<[f64; 3]>> {
        let pattern = self.pattern;
        let n = pattern.blocks();
        let m = &mut self.matrix;
        // Right-looking block Cholesky: H = L Lᵀ, in place.
        for k in 0..n {
            let (diagonal, column) = &pattern.columns[k];
            let l = cholesky3(&m[*diagonal as usize])?;
            m[*diagonal as usize] = l;
            for &(_, s) in column {
                m[s as usize] = solve_right_transposed(&m[s as usize], &l);
            }
            for &(target, a, b) in &pattern.updates[k] {
                let (lik, lrk) = (m[a as usize], m[b as usize]);
                let t = &mut m[target as usize];
                for p in 0..3 {
                    for q in 0..3 {
                        t[p][q] -= lik[p][0] * lrk[q][0] + lik[p][1] * lrk[q][1] + lik[p][2] * lrk[q][2];
                    }
                }
            }
        }
        // L y = g, forward.
        let mut y = self.rhs;
        for k in 0..n {
            let (diagonal, column) = &pattern.columns[k];
            y[k] = forward3(&m[*diagonal as usize], y[k]);
            for &(i, s) in column {
                let lik = &m[s as usize];
                for a in 0..3 {
                    y[i][a] -= lik[a][0] * y[k][0] + lik[a][1] * y[k][1] + lik[a][2] * y[k][2];
                }
            }
        }
        // Lᵀ x = y, backward.
        for k in (0..n).rev() {
            let (diagonal, column) = &pattern.columns[k];
            let mut v = y[k];
            for &(i, s) in column {
                let lik = &m[s as usize];
                for a in 0..3 {
                    v[a] -= lik[0][a] * y[i][0] + lik[1][a] * y[i][1] + lik[2][a] * y[i][2];
                }
            }
            y[k] = backward3(&m[*diagonal as usize], v);
        }
        Some(pattern.position.iter().map(|&p| y[p]).collect())
    }
}

/// The lower Cholesky factor of a symmetric 3x3 block (its lower triangle is read).
fn cholesky3(a: &Block) -> Option<Block> {
    let mut l = ZERO;
    for r in 0..3 {
        for c in 0..=r {
            let sum: f64 = (0..c).map(|k| l[r][k] * l[c][k]).sum();
            if r == c {
                let d = a[r][r] - sum;
                if d.is_nan() || d <= 0.0 {
                    return None;
                }
                l[r][r] = d.sqrt();
            } else {
                l[r][c] = (a[r][c] - sum) / l[c][c];
            }
        }
    }
    Some(l)
}

/// `X` with `X Lᵀ = A`, for a lower-triangular `L`.
fn solve_right_transposed(a: &Block, l: &Block) -> Block {
    let mut x = ZERO;
    for r in 0..3 {
        x[r] = forward3(l, a[r]);
    }
    x
}

/// `y` with `L y = b`.
fn forward3(l: &Block, b: [f64; 3]) -> [f64; 3] {
    let y0 = b[0] / l[0][0];
    let y1 = (b[1] - l[1][0] * y0) / l[1][1];
    let y2 = (b[2] - l[2][0] * y0 - l[2][1] * y1) / l[2][2];
    [y0, y1, y2]
}

/// `x` with `Lᵀ x = y`.
fn backward3(l: &Block, y: [f64; 3]) -> [f64; 3] {
    let x2 = y[2] / l[2][2];
    let x1 = (y[1] - l[2][1] * x2) / l[1][1];
    let x0 = (y[0] - l[1][0] * x1 - l[2][0] * x2) / l[0][0];
    [x0, x1, x2]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A tree of five blocks (0 the root; 1 and 2 its children; 3 below 1; 4 below 3),
    /// filled from random chains, against nalgebra's dense solve.
    #[test]
    fn matches_a_dense_solve() {
        let parents = [None, Some(0), Some(0), Some(1), Some(3)];
        let chain = |mut k: usize| {
            let mut out = vec![k];
            while let Some(p) = parents[k] {
                out.push(p);
                k = p;
            }
            out
        };
        let groups: Vec<Vec<usize>> = (0..5).map(chain).collect();
        let pattern = BlockPattern::new(5, &[4, 3, 2, 1, 0], groups.clone());
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let mut system = BlockSystem::new(&pattern);
        let mut dense = nalgebra::DMatrix::<f64>::zeros(15, 15);
        let mut rhs = nalgebra::DVector::<f64>::zeros(15);
        // Observations J_gᵀ J_g over each chain, with a random 3x3 Jacobian block per joint.
        for _ in 0..4 {
            for group in &groups {
                let jac: Vec<Block> =
                    group.iter().map(|_| std::array::from_fn(|_| std::array::from_fn(|_| next()))).collect();
                let r: [f64; 3] = std::array::from_fn(|_| next());
                let blocks: Vec<(usize, Block)> = group.iter().copied().zip(jac.iter().copied()).collect();
                for (x, &(a, ja)) in blocks.iter().enumerate() {
                    system.add_rhs(a, std::array::from_fn(|c| 0.5 * (0..3).map(|k| ja[k][c] * r[k]).sum::<f64>()));
                    for &(b, jb) in &blocks[..=x] {
                        let block: Block = std::array::from_fn(|p| {
                            std::array::from_fn(|q| 0.5 * (0..3).map(|k| ja[k][p] * jb[k][q]).sum::<f64>())
                        });
                        system.add(a, b, &block);
                    }
                }
                for (x, &a) in group.iter().enumerate() {
                    let ja = jac[x];
                    for k in 0..3 {
                        rhs[3 * a + k] += 0.5 * (0..3).map(|q| ja[q][k] * r[q]).sum::<f64>();
                    }
                    for (y, &b) in group.iter().enumerate() {
                        let jb = jac[y];
                        for p in 0..3 {
                            for q in 0..3 {
                                dense[(3 * a + p, 3 * b + q)] += 0.5 * (0..3).map(|k| ja[k][p] * jb[k][q]).sum::<f64>();
                            }
                        }
                    }
                }
            }
        }
        for a in 0..5 {
            system.add_diagonal(a, [0.1; 3]);
            for k in 0..3 {
                dense[(3 * a + k, 3 * a + k)] += 0.1;
            }
        }
        let expected = dense.cholesky().unwrap().solve(&rhs);
        let x = system.solve().unwrap();
        for a in 0..5 {
            for k in 0..3 {
                assert!(
                    (x[a][k] - expected[3 * a + k]).abs() < 1e-10,
                    "block {a}: {:?} against {}",
                    x[a],
                    expected[3 * a + k]
                );
            }
        }
        // Blocks 2 and 4 share only the root: no fill between them.
        assert_eq!(pattern.coupling(2, 4), None);
        assert!(
            pattern.coupling(4, 0).is_some_and(|c| c.transposed)
                && pattern.coupling(0, 4).is_some_and(|c| !c.transposed)
        );
    }

    #[test]
    fn an_indefinite_system_is_refused() {
        let pattern = BlockPattern::new(1, &[0], []);
        let mut system = BlockSystem::new(&pattern);
        system.add_diagonal(0, [1.0, -1.0, 1.0]);
        assert!(system.solve().is_none());
    }
}
