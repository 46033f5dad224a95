//! Foot contacts found in the source, and the two-bone leg IK that pins them on the target.

use glam::{Quat, Vec3};

/// A foot joint at most this fast (m/s, over [`SPEED_SPAN`]) and this close to its lowest
/// (m) stands. Captured ankles roll and creep while they stand (CMU's walks by 10-35
/// cm/s), and swing at 1-4 m/s.
const STANDING_SPEED: f32 = 0.4;
/// Speed is measured over this long (s) either side of a frame, above the jitter.
pub(crate) const SPEED_SPAN: f64 = 0.05;
const STANDING_HEIGHT: f32 = 0.06;
/// A stand lasts at least this long (s); shorter stills are passing.
const SHORTEST_STAND: f64 = 0.1;
/// The pin blends in and out over this long (s) on each side of a stand.
pub(crate) const BLEND: f64 = 0.1;

/// Per frame, whether a foot whose world positions are `track` stands (contact runs of at
/// least [`SHORTEST_STAND`]).
pub fn contacts(track: &[Vec3], frame_rate: f64) -> Vec<bool> {
    let n = track.len();
    if n < 3 {
        return vec![false; n];
    }
    let mut heights: Vec<f32> = track.iter().map(|p| p.z).collect();
    heights.sort_by(f32::total_cmp);
    let low = heights[n / 20];
    let still: Vec<bool> = (0..n)
        .map(|f| speed(track, f, frame_rate, |v| v.length()) <= STANDING_SPEED && track[f].z <= low + STANDING_HEIGHT)
        .collect();
    let shortest = (SHORTEST_STAND * frame_rate).ceil().max(2.0) as usize;
    let mut out = vec![false; n];
    for (start, end) in runs(&still) {
        if end - start >= shortest {
            out[start..end].fill(true);
        }
    }
    out
}

/// A track's speed at frame `f` over [`SPEED_SPAN`] either side (`norm` of the
/// displacement: its length, or its horizontal length), per second.
pub(crate) fn speed(track: &[Vec3], f: usize, frame_rate: f64, norm: impl Fn(Vec3) -> f32) -> f32 {
    let span = (SPEED_SPAN * frame_rate).round().max(1.0) as usize;
    let (a, b) = (f.saturating_sub(span), (f + span).min(track.len() - 1));
    if b == a { 0.0 } else { norm(track[b] - track[a]) * frame_rate as f32 / (b - a) as f32 }
}

/// The runs of `true` in `flags`, as half-open frame ranges.
pub fn runs(flags: &[bool]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut start = None;
    for (f, &on) in flags.iter().chain(std::iter::once(&false)).enumerate() {
        match (on, start) {
            (true, None) => start = Some(f),
            (false, Some(s)) => {
                out.push((s, f));
                start = None;
            }
            _ => {}
        }
    }
    out
}

/// Per frame, where the target's foot should be and how fully (0 to 1): during each stand
/// the mean of the target foot's own positions over it, blended in and out over
/// [`BLEND`] seconds each side.
pub fn pins(contact: &[bool], track: &[Vec3], frame_rate: f64) -> Vec<Option<(Vec3, f32)>> {
    let n = track.len();
    let blend = (BLEND * frame_rate).round().max(1.0) as usize;
    let mut out: Vec<Option<(Vec3, f32)>> = vec![None; n];
    for (start, end) in runs(contact) {
        let at = track[start..end].iter().copied().sum::<Vec3>() / (end - start) as f32;
        let first = start.saturating_sub(blend);
        for (f, slot) in out.iter_mut().enumerate().take((end + blend).min(n)).skip(first) {
            let gap = if f < start { start - f } else { f.saturating_sub(end - 1) };
            let t = 1.0 - gap as f32 / (blend + 1) as f32;
            let weight = t * t * (3.0 - 2.0 * t);
            if slot.is_none_or(|(_, w)| w < weight) {
                *slot = Some((at, weight));
            }
        }
    }
    out
}

/// Two-bone IK: the world rotations to apply to the thigh and then to the shin (the
/// shin's after the thigh's) that bring the ankle at `ankle` to `goal`, or as near as
/// the leg reaches, the knee turning in the plane it bends in now. Bone lengths are kept.
pub fn two_bone(hip: Vec3, knee: Vec3, ankle: Vec3, goal: Vec3) -> (Quat, Quat) {
    let (upper, lower) = (knee - hip, ankle - knee);
    let (a, b) = (upper.length(), lower.length());
    let reach = goal - hip;
    let Some(dir) = reach.try_normalize() else { return (Quat::IDENTITY, Quat::IDENTITY) };
    let d = reach.length().clamp((a - b).abs() + 1e-4, a + b - 1e-4);
    // The bend plane: the knee's side of the hip-to-goal line, or failing that (a straight
    // leg) the plane the leg folds in from the shin's direction.
    let side = upper - dir * upper.dot(dir);
    let pole = side
        .try_normalize()
        .or_else(|| (lower - dir * lower.dot(dir)).try_normalize())
        .unwrap_or_else(|| dir.any_orthonormal_vector());
    let along = (a * a - b * b + d * d) / (2.0 * d);
    let across = (a * a - along * along).max(0.0).sqrt();
    let new_knee = hip + dir * along + pole * across;
    let thigh = Quat::from_rotation_arc(upper / a.max(1e-9), (new_knee - hip) / a.max(1e-9));
    let turned = thigh * lower;
    let want = hip + dir * d - new_knee;
    let shin = match (turned.try_normalize(), want.try_normalize()) {
        (Some(u), Some(v)) => Quat::from_rotation_arc(u, v),
        _ => Quat::IDENTITY,
    };
    (thigh, shin)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_bone_reaches_a_reachable_goal_keeping_lengths() {
        let (hip, knee, ankle) = (Vec3::new(0.0, 0.0, 1.0), Vec3::new(0.0, -0.05, 0.55), Vec3::new(0.0, 0.0, 0.1));
        let goal = Vec3::new(0.1, 0.05, 0.15);
        let (t, s) = two_bone(hip, knee, ankle, goal);
        let new_knee = hip + t * (knee - hip);
        let new_ankle = new_knee + s * (t * (ankle - knee));
        assert!(new_ankle.distance(goal) < 1e-4, "{new_ankle}");
        assert!((new_knee.distance(hip) - knee.distance(hip)).abs() < 1e-5);
        assert!((new_ankle.distance(new_knee) - ankle.distance(knee)).abs() < 1e-5);
        // The knee stays on its side (forward, -Y).
        assert!(new_knee.y < 0.05);
    }

    #[test]
    fn a_foot_that_stops_low_stands_and_one_that_moves_does_not() {
        let rate = 100.0;
        let track: Vec<Vec3> = (0..100)
            .map(|f| if f < 50 { Vec3::new(0.0, 0.0, 0.08) } else { Vec3::new((f - 50) as f32 * 0.02, 0.0, 0.08) })
            .collect();
        let c = contacts(&track, rate);
        // Speed is measured over 5 frames either side.
        assert!(c[..44].iter().all(|&x| x));
        assert!(c[56..].iter().all(|&x| !x));
        let pins = pins(&c, &track, rate);
        assert_eq!(pins[10].map(|p| p.1), Some(1.0));
        assert!(pins[50].is_some_and(|p| p.1 < 1.0) && pins[80].is_none());
    }
}
