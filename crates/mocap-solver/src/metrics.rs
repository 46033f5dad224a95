/*!
The accuracy metrics of the paper (section 4.2) and the harness's additions.

- **JPE**, joint position error: the mean Euclidean distance between predicted and true
  joint positions, in millimetres ([`jpe_mm`]).
- **JOE**, joint orientation error: the mean geodesic angle between predicted and true
  *global* joint rotations, in degrees ([`joe_deg`]).
- **MPE**, marker position error: as JPE, over markers ([`mpe_mm`]).
- The share of frames whose mean marker error exceeds 30 mm, the paper's line for an
  unacceptable artefact ([`artefact_share`]).
- Bone-length standard deviation over a take, the consistency of the solved skeleton's shape
  ([`bone_length_std_mm`]).
- Jitter: the mean acceleration error ([`jitter`]).

# As the released code computes them
The released MoCap-Solver code (`utils/Evaluation.py`, and the Holden baseline's Keras
metrics) takes a plain mean over every frame and every joint or marker, the **root
included**, with no weighting; JOE is `acos((trace(R_pred^T R_gt) - 1) / 2)` on the global
joint rotation matrices (the network's `J_R`, world rotations, not local ones), which is the
geodesic angle computed here from quaternions. Rotation errors do not depend on the frame
they are measured in (a rotation applied to both sides cancels), so JOE in the normalised
local frame, as the released code measures it, equals JOE in the global frame. Two details
of the released evaluation are *not* reproduced: JOE is averaged over 64-frame windows that
overlap by half (most frames count twice) whereas JPE and MPE are over the merged sequence,
and the per-file errors are accumulated in an integer NumPy array, truncating each file's
contribution. Here every metric is a plain mean over the frames given.

# Shapes
All arrays are frame-major (`frame * count + item`), predicted and true of equal length;
positions are in metres and the results in the units each name says.
*/

use mocap_core::{Quat, Vec3};

/// Mean Euclidean distance between paired points, in metres (0 for no points).
fn mean_distance(pred: &[Vec3], gt: &[Vec3]) -> f64 {
    assert_eq!(pred.len(), gt.len(), "predicted and true arrays differ in length");
    if pred.is_empty() {
        return 0.0;
    }
    pred.iter().zip(gt).map(|(p, g)| f64::from(p.distance(*g))).sum::<f64>() / pred.len() as f64
}

/// Joint position error: the mean distance between predicted and true joint positions over
/// all frames and joints (root included), in millimetres.
///
/// # Shapes
/// `pred` and `gt`: `frames * joints` positions in metres, frame-major.
///
/// # Panics
/// If the lengths differ.
pub fn jpe_mm(pred: &[Vec3], gt: &[Vec3]) -> f32 {
    (1000.0 * mean_distance(pred, gt)) as f32
}

/// Marker position error: the mean distance between predicted and true marker positions
/// over all frames and markers, in millimetres.
///
/// # Shapes
/// `pred` and `gt`: `frames * markers` positions in metres, frame-major.
///
/// # Panics
/// If the lengths differ.
pub fn mpe_mm(pred: &[Vec3], gt: &[Vec3]) -> f32 {
    (1000.0 * mean_distance(pred, gt)) as f32
}

/// The geodesic angle between two rotations in radians, in [0, π]: `2 acos(|<q1, q2>|)`,
/// computed as `2 atan2(|v|, |w|)` of the relative rotation, which stays accurate for small
/// angles where `acos` near 1 does not.
fn geodesic(a: Quat, b: Quat) -> f64 {
    let r = a.normalize().inverse() * b.normalize();
    2.0 * f64::from(r.xyz().length()).atan2(f64::from(r.w.abs()))
}

/// Joint orientation error: the mean geodesic angle between predicted and true **global**
/// joint rotations over all frames and joints (root included), in degrees. Quaternion sign
/// does not matter (`q` and `-q` are one rotation).
///
/// Pass world rotations ([`mocap_core::Motion::world_transforms`]), not local ones: an
/// error at the hip then shows at every joint below it, as in the paper.
///
/// # Shapes
/// `pred` and `gt`: `frames * joints` unit quaternions, frame-major.
///
/// # Panics
/// If the lengths differ.
pub fn joe_deg(pred: &[Quat], gt: &[Quat]) -> f32 {
    assert_eq!(pred.len(), gt.len(), "predicted and true arrays differ in length");
    if pred.is_empty() {
        return 0.0;
    }
    let sum: f64 = pred.iter().zip(gt).map(|(p, g)| geodesic(*p, *g)).sum();
    (sum / pred.len() as f64).to_degrees() as f32
}

/// The share (in [0, 1]) of frames whose mean marker error exceeds `threshold` metres; the
/// paper draws the line of an unacceptable artefact at 0.03 (30 mm).
///
/// # Shapes
/// `pred` and `gt`: `frames * marker_count` positions in metres, frame-major.
///
/// # Panics
/// If the lengths differ, or are not a whole number of frames of `marker_count` markers.
pub fn artefact_share(pred: &[Vec3], gt: &[Vec3], marker_count: usize, threshold: f32) -> f32 {
    assert_eq!(pred.len(), gt.len(), "predicted and true arrays differ in length");
    assert!(marker_count > 0 && pred.len().is_multiple_of(marker_count), "not a whole number of frames");
    let frames = pred.len() / marker_count;
    if frames == 0 {
        return 0.0;
    }
    let bad = pred
        .chunks(marker_count)
        .zip(gt.chunks(marker_count))
        .filter(|(p, g)| mean_distance(p, g) > f64::from(threshold))
        .count();
    bad as f32 / frames as f32
}

/// Bone-length consistency: for each bone (each joint with a parent), the standard
/// deviation over the take of its length, then the mean over bones, in millimetres. A solver
/// that keeps one skeleton for the whole take scores 0. The standard deviation is the
/// population one (divided by the frame count).
///
/// # Shapes
/// `joints`: `frames * parents.len()` positions in metres, frame-major; `parents[j]` is the
/// parent of joint `j` (`None` for a root).
///
/// # Panics
/// If `joints` is not a whole number of frames, or a parent index is out of range.
pub fn bone_length_std_mm(joints: &[Vec3], parents: &[Option<usize>]) -> f32 {
    let n = parents.len();
    assert!(n > 0 && joints.len().is_multiple_of(n), "not a whole number of frames");
    assert!(parents.iter().flatten().all(|&p| p < n), "parent out of range");
    let frames = joints.len() / n;
    let bones: Vec<(usize, usize)> = parents.iter().enumerate().filter_map(|(j, p)| p.map(|p| (j, p))).collect();
    if frames == 0 || bones.is_empty() {
        return 0.0;
    }
    let mut total = 0.0f64;
    for &(j, p) in &bones {
        let lengths = joints.chunks(n).map(|f| f64::from(f[j].distance(f[p])));
        let (sum, sq) = lengths.fold((0.0, 0.0), |(s, q), l| (s + l, q + l * l));
        let mean = sum / frames as f64;
        total += (sq / frames as f64 - mean * mean).max(0.0).sqrt();
    }
    (1000.0 * total / bones.len() as f64) as f32
}

/// Jitter as the mean acceleration error: over frames 1..F-1 and all joints, the mean norm of
/// the difference between the predicted and the true second finite differences, in
/// **metres per second squared** (`(p[t+1] - 2 p[t] + p[t-1]) * rate²`). A prediction that
/// follows the truth with a constant offset scores 0; frame-to-frame noise of amplitude `e`
/// metres scores on the order of `e * rate²`. To read it in mm/frame², multiply by
/// `1000 / rate²`.
///
/// # Shapes
/// `pred` and `gt`: `frames * count` positions in metres, frame-major (joints or markers).
/// `rate` is in frames per second.
///
/// # Panics
/// If the lengths differ or are not a whole number of frames of `count` items.
pub fn jitter(pred: &[Vec3], gt: &[Vec3], count: usize, rate: f32) -> f32 {
    assert_eq!(pred.len(), gt.len(), "predicted and true arrays differ in length");
    assert!(count > 0 && pred.len().is_multiple_of(count), "not a whole number of frames");
    let frames = pred.len() / count;
    if frames < 3 {
        return 0.0;
    }
    let accel =
        |a: &[Vec3], t: usize, j: usize| a[(t + 1) * count + j] - 2.0 * a[t * count + j] + a[(t - 1) * count + j];
    let mut sum = 0.0f64;
    for t in 1..frames - 1 {
        for j in 0..count {
            sum += f64::from((accel(pred, t, j) - accel(gt, t, j)).length());
        }
    }
    let rate = f64::from(rate);
    (sum * rate * rate / ((frames - 2) * count) as f64) as f32
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f32::consts::FRAC_PI_2;

    #[test]
    fn position_errors_match_hand_computed_values() {
        // Two frames of a two-joint take: offsets of 3-4-5 (5 mm) and 0, then 10 mm and 2 mm.
        let gt = [Vec3::ZERO, Vec3::X, Vec3::ZERO, Vec3::X];
        let pred = [Vec3::new(0.003, 0.004, 0.0), Vec3::X, Vec3::new(0.0, 0.0, 0.01), Vec3::X + Vec3::Y * 0.002];
        assert!((jpe_mm(&pred, &gt) - 17.0 / 4.0).abs() < 1e-4);
        assert!((mpe_mm(&pred, &gt) - 17.0 / 4.0).abs() < 1e-4);
        // Frame means: 2.5 mm and 6 mm.
        assert_eq!(artefact_share(&pred, &gt, 2, 0.003), 0.5);
        assert_eq!(artefact_share(&pred, &gt, 2, 0.03), 0.0);
        assert_eq!(artefact_share(&pred, &gt, 2, 0.002), 1.0);
    }

    #[test]
    fn orientation_error_is_the_geodesic_angle() {
        let gt = [Quat::IDENTITY, Quat::from_rotation_x(0.3)];
        let pred = [Quat::from_rotation_z(FRAC_PI_2), -Quat::from_rotation_x(0.3)];
        // 90° and 0° (q and -q are one rotation).
        assert!((joe_deg(&pred, &gt) - 45.0).abs() < 1e-4);
        assert!(
            (joe_deg(&[Quat::from_rotation_y(0.1)], &[Quat::from_rotation_y(-0.1)]) - 0.2f32.to_degrees()).abs() < 1e-4
        );
        assert!(
            (joe_deg(&[Quat::from_rotation_y(3.0)], &[Quat::from_rotation_y(-3.0)])
                - (2.0 * std::f32::consts::PI - 6.0).to_degrees())
            .abs()
                < 1e-3
        );
    }

    #[test]
    fn bone_length_std_is_per_bone_then_averaged() {
        // Root at the origin, child at 1.00 m then 1.02 m: lengths 1.00, 1.02 (std 10 mm); a
        // second child of the root stays at 0.5 m (std 0).
        let parents = [None, Some(0), Some(0)];
        let joints = [Vec3::ZERO, Vec3::X, Vec3::Y * 0.5, Vec3::ZERO, Vec3::X * 1.02, Vec3::Y * 0.5];
        assert!((bone_length_std_mm(&joints, &parents) - 5.0).abs() < 1e-3);
    }

    #[test]
    fn jitter_is_the_acceleration_error() {
        // One joint; the truth moves at constant velocity, the prediction wobbles by 1 mm on
        // the middle frame: second differences of the error are +-2 mm, -1 mm... per frame².
        let gt: Vec<Vec3> = (0..4).map(|t| Vec3::X * t as f32).collect();
        let mut pred = gt.clone();
        pred[1] += Vec3::Z * 0.001;
        // Frame 1: (0 - 2*0.001 + 0) = -0.002; frame 2: (0 - 0 + 0.001) = 0.001 m/frame².
        let expected = (0.002 + 0.001) / 2.0 * 100.0 * 100.0;
        assert!((jitter(&pred, &gt, 1, 100.0) - expected).abs() < 1e-2);
        let offset: Vec<Vec3> = gt.iter().map(|p| *p + Vec3::ONE).collect();
        assert!(jitter(&offset, &gt, 1, 100.0) < 1e-3);
    }
}
