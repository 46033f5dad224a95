//! The rigid (Horn) fit, shared by the solver's registration, the marker-set calibration
//! and the CLI's comparison with a ground truth: the moments of point pairs, Horn's
//! closed-form best rotation and the small symmetric eigen-problems it rests on (glam has
//! none of them, and matrices of order 3 and 4 need no linear-algebra crate).

use glam::{DQuat, DVec3};

/// The rigid motion `(R, t)` minimising `Σ |R a + t - b|²` over the pairs `(a, b)`, by
/// Horn's closed form: `R` is the unit quaternion maximising `qᵀ N q` for the 4×4 matrix
/// `N` built from the cross-covariance, its top eigenvector. The identity for no pairs.
pub fn rigid_fit(pairs: &[(DVec3, DVec3)]) -> (DQuat, DVec3) {
    weighted_moments(pairs.iter().map(|&(a, b)| (a, b, 1.0)), Centring::Centroids)
        .map_or((DQuat::IDENTITY, DVec3::ZERO), |m| m.fit())
}

/// How [`weighted_moments`] accumulates its sums (the two give the same moments up to
/// rounding; each caller keeps the one its numbers were made with).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Centring {
    /// The centroids first, then the moments of the centred points (two passes).
    Centroids,
    /// One pass of moments about the first pair's points (a shift that keeps the centring
    /// from cancelling digits), centred algebraically after.
    FirstPair,
}

/// The weighted moments of point pairs `(a, b)` that a rigid fit of `a` onto `b` rests on.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PairMoments {
    /// The sum of the weights.
    pub total: f64,
    /// The weighted centroid of the `a`.
    pub source_centre: DVec3,
    /// The weighted centroid of the `b`.
    pub target_centre: DVec3,
    /// `Σ w (a - ā)(a - ā)ᵀ`.
    pub source_covariance: [[f64; 3]; 3],
    /// `Σ w (b - b̄)(b - b̄)ᵀ`.
    pub target_covariance: [[f64; 3]; 3],
    /// `Σ w (a - ā)(b - b̄)ᵀ`, Horn's cross-covariance.
    pub cross: [[f64; 3]; 3],
}

impl PairMoments {
    /// Horn's rotation of the pairs.
    pub fn rotation(&self) -> DQuat {
        horn_rotation(&self.cross)
    }

    /// The rigid motion `(R, t)` minimising `Σ w |R a + t - b|²`.
    pub fn fit(&self) -> (DQuat, DVec3) {
        let q = self.rotation();
        (q, self.target_centre - q * self.source_centre)
    }
}

/// The moments of weighted pairs `(a, b, w)`; `None` when there are none or the weights sum
/// to zero or less.
pub fn weighted_moments(
    pairs: impl Iterator<Item = (DVec3, DVec3, f64)> + Clone,
    centring: Centring,
) -> Option<PairMoments> {
    let (s0, t0) = match centring {
        Centring::FirstPair => {
            let (a, b, _) = pairs.clone().next()?;
            (a, b)
        }
        Centring::Centroids => {
            let mut total = 0.0f64;
            let (mut sa, mut sb) = (DVec3::ZERO, DVec3::ZERO);
            for (a, b, w) in pairs.clone() {
                total += w;
                sa += w * a;
                sb += w * b;
            }
            if total <= 0.0 {
                return None;
            }
            (sa / total, sb / total)
        }
    };
    let mut total = 0.0f64;
    let (mut sc, mut tc) = ([0.0f64; 3], [0.0f64; 3]);
    let (mut cov_s, mut cov_t, mut cross) = ([[0.0f64; 3]; 3], [[0.0f64; 3]; 3], [[0.0f64; 3]; 3]);
    for (a, b, w) in pairs {
        let a = (a - s0).to_array();
        let b = (b - t0).to_array();
        total += w;
        for r in 0..3 {
            sc[r] += w * a[r];
            tc[r] += w * b[r];
            for c in 0..3 {
                cov_s[r][c] += w * a[r] * a[c];
                cov_t[r][c] += w * b[r] * b[c];
                cross[r][c] += w * a[r] * b[c];
            }
        }
    }
    if total <= 0.0 {
        return None;
    }
    if centring == Centring::Centroids {
        // The points were centred on their centroids already.
        return Some(PairMoments {
            total,
            source_centre: s0,
            target_centre: t0,
            source_covariance: cov_s,
            target_covariance: cov_t,
            cross,
        });
    }
    sc = sc.map(|x| x / total);
    tc = tc.map(|x| x / total);
    for r in 0..3 {
        for c in 0..3 {
            cov_s[r][c] -= total * sc[r] * sc[c];
            cov_t[r][c] -= total * tc[r] * tc[c];
            cross[r][c] -= total * sc[r] * tc[c];
        }
    }
    Some(PairMoments {
        total,
        source_centre: DVec3::from_array(sc) + s0,
        target_centre: DVec3::from_array(tc) + t0,
        source_covariance: cov_s,
        target_covariance: cov_t,
        cross,
    })
}

/// Horn's rotation from the cross-covariance `s[a][b] = Σ w source'_a target'_b`: the
/// eigenvector (w, x, y, z) of the largest eigenvalue of his 4x4 matrix.
pub fn horn_rotation(s: &[[f64; 3]; 3]) -> DQuat {
    let [[xx, xy, xz], [yx, yy, yz], [zx, zy, zz]] = *s;
    let n = [
        [xx + yy + zz, yz - zy, zx - xz, xy - yx],
        [yz - zy, xx - yy - zz, xy + yx, zx + xz],
        [zx - xz, xy + yx, -xx + yy - zz, yz + zy],
        [xy - yx, zx + xz, yz + zy, -xx - yy + zz],
    ];
    let q = dominant_eigenvector(&n).unwrap_or_else(|| {
        let (values, vectors) = symmetric_eigen(n);
        let best = (0..4).max_by(|&a, &b| values[a].total_cmp(&values[b])).unwrap_or(0);
        [vectors[0][best], vectors[1][best], vectors[2][best], vectors[3][best]]
    });
    DQuat::from_xyzw(q[1], q[2], q[3], q[0]).normalize()
}

/// The eigenvector of the largest eigenvalue of a traceless symmetric 4x4 matrix (Horn's),
/// by the QCP method (Theobald 2005): Newton's method on the characteristic polynomial
/// from an upper bound, then a column of the adjugate of `N - λI`. About 300 flops where
/// Jacobi spends thousands, and the rigid fits of the outlier replacement run it millions
/// of times per hour of capture. `None` when the largest eigenvalue is not well separated
/// from the others (the eigenvector is then ill-determined and Jacobi decides).
fn dominant_eigenvector(n: &[[f64; 4]; 4]) -> Option<[f64; 4]> {
    let p2: f64 = n.iter().flatten().map(|x| x * x).sum();
    if !p2.is_finite() || p2 <= 0.0 {
        return None;
    }
    let mut p3 = 0.0;
    for i in 0..4 {
        for j in 0..4 {
            for k in 0..4 {
                p3 += n[i][j] * n[j][k] * n[k][i];
            }
        }
    }
    // det(λI - N) = λ⁴ + c2 λ² + c1 λ + c0 for a traceless N (Newton's identities).
    let (c2, c1, c0) = (-0.5 * p2, -p3 / 3.0, determinant4(n));
    // The Frobenius norm bounds every eigenvalue; right of the largest root the
    // polynomial is increasing and convex, so Newton descends onto it monotonically.
    let mut lambda = p2.sqrt();
    for _ in 0..100 {
        let l2 = lambda * lambda;
        let value = (l2 + c2) * l2 + c1 * lambda + c0;
        let slope = 4.0 * l2 * lambda + 2.0 * c2 * lambda + c1;
        if slope.is_nan() || slope <= 0.0 {
            break;
        }
        let step = value / slope;
        lambda -= step;
        if step.abs() <= 1e-13 * p2.sqrt() {
            break;
        }
    }
    let mut m = *n;
    for (i, row) in m.iter_mut().enumerate() {
        row[i] -= lambda;
    }
    // N - λI has rank 3: every column of its adjugate is a multiple of the eigenvector;
    // the longest is the best conditioned.
    let adjugate = adjugate4(&m);
    let (best, norm) = (0..4)
        .map(|c| (c, (0..4).map(|r| adjugate[r][c] * adjugate[r][c]).sum::<f64>()))
        .max_by(|a, b| a.1.total_cmp(&b.1))?;
    // The longest column is about the product of the gaps to the other eigenvalues.
    if norm.is_nan() || norm.sqrt() <= 1e-6 * p2 * p2.sqrt() {
        return None;
    }
    Some(std::array::from_fn(|r| adjugate[r][best]))
}

fn determinant3(m: [[f64; 3]; 3]) -> f64 {
    m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
}

/// The minor of `m` without row `r` and column `c`.
fn minor4(m: &[[f64; 4]; 4], r: usize, c: usize) -> f64 {
    let rows: [usize; 3] = std::array::from_fn(|k| if k < r { k } else { k + 1 });
    let cols: [usize; 3] = std::array::from_fn(|k| if k < c { k } else { k + 1 });
    determinant3(std::array::from_fn(|a| std::array::from_fn(|b| m[rows[a]][cols[b]])))
}

fn determinant4(m: &[[f64; 4]; 4]) -> f64 {
    (0..4).map(|c| if c % 2 == 0 { 1.0 } else { -1.0 } * m[0][c] * minor4(m, 0, c)).sum()
}

fn adjugate4(m: &[[f64; 4]; 4]) -> [[f64; 4]; 4] {
    std::array::from_fn(|r| std::array::from_fn(|c| if (r + c) % 2 == 0 { 1.0 } else { -1.0 } * minor4(m, c, r)))
}

/// The eigenvalues of a symmetric 3x3 matrix, largest first, in closed form (Smith 1961):
/// the rigid fit's shape test needs only these, and the trigonometric formula costs a
/// fraction of a Jacobi sweep.
pub fn symmetric_eigenvalues3(a: [[f64; 3]; 3]) -> [f64; 3] {
    let off = a[0][1] * a[0][1] + a[0][2] * a[0][2] + a[1][2] * a[1][2];
    let q = (a[0][0] + a[1][1] + a[2][2]) / 3.0;
    let (d0, d1, d2) = (a[0][0] - q, a[1][1] - q, a[2][2] - q);
    let p = ((d0 * d0 + d1 * d1 + d2 * d2 + 2.0 * off) / 6.0).sqrt();
    if p.is_nan() || p <= 0.0 {
        return [q; 3];
    }
    let b =
        [[d0 / p, a[0][1] / p, a[0][2] / p], [a[1][0] / p, d1 / p, a[1][2] / p], [a[2][0] / p, a[2][1] / p, d2 / p]];
    let phi = (determinant3(b) / 2.0).clamp(-1.0, 1.0).acos() / 3.0;
    let largest = q + 2.0 * p * phi.cos();
    let smallest = q + 2.0 * p * (phi + 2.0 * std::f64::consts::FRAC_PI_3).cos();
    [largest, 3.0 * q - largest - smallest, smallest]
}

/// Eigen-decomposition of a small symmetric matrix by cyclic Jacobi rotations: the
/// eigenvalues and the eigenvectors as the columns of the second matrix.
pub fn symmetric_eigen<const N: usize>(mut a: [[f64; N]; N]) -> ([f64; N], [[f64; N]; N]) {
    let mut v = [[0.0f64; N]; N];
    for (i, row) in v.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    let scale: f64 = a.iter().flatten().map(|x| x * x).sum();
    // Jacobi converges quadratically: a handful of sweeps reach f64 precision for N ≤ 4,
    // and the cap only guards against non-finite input.
    for _ in 0..50 {
        let off: f64 = (0..N).flat_map(|p| (p + 1..N).map(move |q| (p, q))).map(|(p, q)| a[p][q] * a[p][q]).sum();
        if off <= 1e-30 * scale || !off.is_finite() {
            break;
        }
        for p in 0..N {
            for q in p + 1..N {
                if a[p][q] == 0.0 {
                    continue;
                }
                let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for row in a.iter_mut() {
                    let (kp, kq) = (row[p], row[q]);
                    row[p] = c * kp - s * kq;
                    row[q] = s * kp + c * kq;
                }
                let (rp, rq) = (a[p], a[q]);
                a[p] = std::array::from_fn(|k| c * rp[k] - s * rq[k]);
                a[q] = std::array::from_fn(|k| s * rp[k] + c * rq[k]);
                for row in v.iter_mut() {
                    let (kp, kq) = (row[p], row[q]);
                    row[p] = c * kp - s * kq;
                    row[q] = s * kp + c * kq;
                }
            }
        }
    }
    (std::array::from_fn(|i| a[i][i]), v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jacobi_diagonalises_a_symmetric_matrix() {
        let a = [[4.0, 1.0, 2.0, 0.5], [1.0, 3.0, 0.0, 1.0], [2.0, 0.0, 5.0, -1.0], [0.5, 1.0, -1.0, 2.0]];
        let (values, vectors) = symmetric_eigen(a);
        for k in 0..4 {
            for r in 0..4 {
                let av: f64 = (0..4).map(|c| a[r][c] * vectors[c][k]).sum();
                assert!((av - values[k] * vectors[r][k]).abs() < 1e-12);
            }
        }
        assert!((values.iter().sum::<f64>() - 14.0).abs() < 1e-12);
    }

    #[test]
    fn closed_forms_agree_with_jacobi() {
        // A small deterministic generator: the test needs spread, not statistics.
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        let mut closed_form = 0;
        for _ in 0..500 {
            let s: [[f64; 3]; 3] = std::array::from_fn(|_| std::array::from_fn(|_| next()));
            let symmetric: [[f64; 3]; 3] = std::array::from_fn(|r| std::array::from_fn(|c| s[r][c] + s[c][r]));
            let mut values = symmetric_eigen(symmetric).0;
            values.sort_by(|a, b| b.total_cmp(a));
            let closed = symmetric_eigenvalues3(symmetric);
            for k in 0..3 {
                assert!((values[k] - closed[k]).abs() < 1e-9, "{values:?} against {closed:?}");
            }
            let [[xx, xy, xz], [yx, yy, yz], [zx, zy, zz]] = s;
            let n = [
                [xx + yy + zz, yz - zy, zx - xz, xy - yx],
                [yz - zy, xx - yy - zz, xy + yx, zx + xz],
                [zx - xz, xy + yx, -xx + yy - zz, yz + zy],
                [xy - yx, zx + xz, yz + zy, -xx - yy + zz],
            ];
            let (values, vectors) = symmetric_eigen(n);
            let best = (0..4).max_by(|&a, &b| values[a].total_cmp(&values[b])).unwrap();
            if let Some(v) = dominant_eigenvector(&n) {
                let length = v.iter().map(|x| x * x).sum::<f64>().sqrt();
                let dot: f64 = (0..4).map(|r| v[r] / length * vectors[r][best]).sum();
                assert!(dot.abs() > 1.0 - 1e-9, "{dot}");
                closed_form += 1;
            }
        }
        assert!(closed_form > 450, "QCP decided only {closed_form} of 500");
        assert_eq!(symmetric_eigenvalues3([[2.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 2.0]]), [2.0; 3]);
        // A repeated largest eigenvalue has no single eigenvector: Jacobi decides.
        assert!(
            dominant_eigenvector(&[
                [1.0, 0.0, 0.0, 0.0],
                [0.0, 1.0, 0.0, 0.0],
                [0.0, 0.0, -1.0, 0.0],
                [0.0, 0.0, 0.0, -1.0]
            ])
            .is_none()
        );
    }

    #[test]
    fn horn_recovers_a_rotation() {
        let r = DQuat::from_euler(glam::EulerRot::XYZ, 0.3, -1.1, 2.0);
        let points = [glam::DVec3::X, glam::DVec3::Y * 2.0, glam::DVec3::new(1.0, 1.0, 3.0), glam::DVec3::ZERO];
        let centre = points.iter().sum::<glam::DVec3>() / 4.0;
        let mut s = [[0.0f64; 3]; 3];
        for p in points {
            let (a, b) = ((p - centre).to_array(), (r * (p - centre)).to_array());
            for i in 0..3 {
                for j in 0..3 {
                    s[i][j] += a[i] * b[j];
                }
            }
        }
        assert!(horn_rotation(&s).angle_between(r) < 1e-9);
    }
}
