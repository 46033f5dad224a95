//! Small dense linear algebra for rigid fits, shared by the solver's registration and
//! the marker-set calibration: Horn's closed-form best rotation and the symmetric
//! eigen-decomposition it rests on (glam has neither, and a 4x4 Jacobi needs no
//! linear-algebra crate).

use glam::DQuat;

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
    let (values, vectors) = symmetric_eigen(n);
    let best = (0..4).max_by(|&a, &b| values[a].total_cmp(&values[b])).unwrap_or(0);
    let q = [vectors[0][best], vectors[1][best], vectors[2][best], vectors[3][best]];
    DQuat::from_xyzw(q[1], q[2], q[3], q[0]).normalize()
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
