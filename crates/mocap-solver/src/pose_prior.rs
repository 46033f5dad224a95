/*!
How joints turn in the training motions, a weak prior of the per-frame fit beyond the paper.

Per joint, the mean of its local rotation over the training takes and the covariance of the
rotation vector from that mean ([`PosePrior`]). The fit ([`crate::refine`]) adds, per joint and
frame, `weight · vᵀ P v / 2` with `v = log(mean⁻¹ · local)` and `P` the inverse covariance.
It is far too weak to move anything the markers see; it decides what they do not, which the
fit otherwise left to the networks' poses alone: how a forearm's turn splits between elbow and
wrist when the forearm carries no marker (the right one in `cmu41`), and, during the take's
calibration, which way each segment's frame drifts against its markers (a turn no marker can
see; see `bench/runs/2026-12-21-joe.md`). Its weight is
[`crate::refine::Refinement::pose_prior`].

One Gaussian per joint, not per limb: the joint distribution of each limb's rotations (hip to
toe, collar to hand, spine, neck and head; the precision coupling every pair of a limb's joints)
split the turns a little better for more instructions per solve, and was not kept
(`bench/runs/2026-12-21-speed.md`).
*/

use glam::{DMat3, DQuat, DVec4, Quat};
use mocap_synth::shard::TakeRecord;
use nalgebra::Matrix3;

/// Per joint, the distribution of its local rotation over the training takes.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PosePrior {
    /// Per joint (`None` for the root, whose local rotation is the heading).
    pub joints: Vec<Option<JointPrior>>,
}

/// One joint's local rotation distribution.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct JointPrior {
    /// The mean rotation, `(x, y, z, w)`.
    pub mean: [f32; 4],
    /// The inverse covariance of `log(mean⁻¹ · local)` (a rotation vector, radians),
    /// row-major.
    pub precision: [f32; 9],
}

/// Added to every variance, degrees: a joint the training motions never turn about some axis
/// (a finger joint, a locked foot) still may, a little. Chosen on the validation split.
const SPREAD_FLOOR_DEG: f64 = 0.5;

impl PosePrior {
    /// The distribution of every joint's local rotation over `takes` (each take's local
    /// rotations frame-major, `parents.len()` per frame).
    pub fn from_takes(parents: &[Option<usize>], takes: &[&TakeRecord]) -> PosePrior {
        let j = parents.len();
        let rotations = |k: usize| takes.iter().flat_map(move |t| t.rotations.iter().skip(k).step_by(j));
        let joints = (0..j)
            .map(|k| {
                parents[k]?;
                // The mean: quaternions summed on one hemisphere, normalised.
                let sum: DVec4 = rotations(k)
                    .map(|q| {
                        let v = DVec4::from(q.as_dquat());
                        if v.w < 0.0 { -v } else { v }
                    })
                    .sum();
                let mean = DQuat::from_vec4(sum.try_normalize()?);
                let (mut covariance, mut n) = (Matrix3::<f64>::zeros(), 0usize);
                for q in rotations(k) {
                    let v = log(mean.inverse() * q.as_dquat());
                    let v = nalgebra::Vector3::new(v.x, v.y, v.z);
                    covariance += v * v.transpose();
                    n += 1;
                }
                covariance /= n as f64;
                covariance += Matrix3::identity() * SPREAD_FLOOR_DEG.to_radians().powi(2);
                let precision = covariance.try_inverse()?;
                Some(JointPrior {
                    mean: mean.as_quat().to_array(),
                    precision: std::array::from_fn(|i| precision[(i / 3, i % 3)] as f32),
                })
            })
            .collect();
        PosePrior { joints }
    }

    /// Per joint, what the fit needs: the inverse of the mean and the precision.
    pub(crate) fn terms(&self) -> Vec<Option<(Quat, DMat3)>> {
        self.joints
            .iter()
            .map(|p| {
                let p = p.as_ref()?;
                let rows = p.precision.map(f64::from);
                Some((Quat::from_array(p.mean).inverse(), DMat3::from_cols_array(&rows).transpose()))
            })
            .collect()
    }
}

/// The rotation vector of `q`, the short way round.
pub(crate) fn log(q: DQuat) -> glam::DVec3 {
    if q.w < 0.0 { (-q).to_scaled_axis() } else { q.to_scaled_axis() }
}

/// [`log`] in f32, for the per-frame fit: the same test figures to six digits, where f64's
/// `atan2` was 3% of a solve.
pub(crate) fn log_f32(q: Quat) -> glam::Vec3 {
    if q.w < 0.0 { (-q).to_scaled_axis() } else { q.to_scaled_axis() }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_mean_and_spread_are_those_of_the_rotations() {
        // A joint bending about x by 0.2 +- 0.1 rad, never about y or z.
        let parents = vec![None, Some(0)];
        let frames = 400;
        let mut take = TakeRecord { rotations: vec![Quat::IDENTITY; 2 * frames], ..TakeRecord::default() };
        for f in 0..frames {
            let angle = 0.2 + 0.1 * if f % 2 == 0 { 1.0 } else { -1.0 };
            take.rotations[2 * f + 1] = Quat::from_rotation_x(angle);
        }
        let prior = PosePrior::from_takes(&parents, &[&take]);
        assert!(prior.joints[0].is_none(), "the root has no prior");
        let joint = prior.joints[1].as_ref().unwrap();
        let mean = Quat::from_array(joint.mean);
        assert!(mean.angle_between(Quat::from_rotation_x(0.2)) < 1e-4, "{mean:?}");
        // Precision: 1 / (0.1² + floor²) about x, 1 / floor² about y and z.
        let floor = SPREAD_FLOOR_DEG.to_radians().powi(2);
        let p = |r: usize, c: usize| f64::from(joint.precision[3 * r + c]);
        assert!((p(0, 0) - 1.0 / (0.01 + floor)).abs() < 1e-2 * p(0, 0), "{:?}", joint.precision);
        assert!((p(1, 1) - 1.0 / floor).abs() < 1e-3 * p(1, 1));
        assert!(p(0, 1).abs() < 1e-3 * p(0, 0));
        let (inverse_mean, precision) = prior.terms()[1].unwrap();
        assert!((inverse_mean * mean).angle_between(Quat::IDENTITY) < 1e-5);
        assert!((precision.x_axis.x - p(0, 0)).abs() < 1e-9 && (precision.y_axis.y - p(1, 1)).abs() < 1e-6);
    }
}
