/*!
Hard motion: frames the per-frame fit left far from their markers are solved again.

Floor work, rolls, cartwheels and falls give the networks poses they never saw, and a
Gauss-Newton fit started from a wrong pose (a body turned the wrong way, a leg on the wrong
side) settles in the wrong minimum. After the take's fit, every frame's mean residual (the
skinned markers against the captured ones, over the markers seen, each capped at the fit's
cutoff so that a ghost or a mislabelled marker alone does not make a frame bad) is measured;
a frame above [`BAD_FLOOR`] and [`BAD_RATIO`] times the take's median is bad. Each run of bad frames is
solved again from several starts, each followed by the same fit (more iterations), and a
frame keeps whichever explains its markers best (the mean residual, each capped at the fit's
cutoff so one ghost or mislabelled marker cannot decide):

- the pose of the frame before, carried frame by frame into the run from its good start
  (forward), then the same from its good end (backward): a neighbour a model frame away is
  a far better start than a network that lost the body;
- that start re-oriented by the rigid motion (Horn) that best puts its trunk markers (the
  root and the spine above it) on the captured ones, and the frame's own fit re-oriented so:
  a body that rolled over is turned back before the joints are fitted.

The calibrated body is held. The runs are independent (solved in parallel, each in order, so
the result does not depend on the threads), and a take with no bad frame pays one residual
pass and nothing else: its poses are untouched, bit for bit.
*/

use super::{Body, FramePlan, Refinement, fit_parts, refine_frame};
use glam::{DVec3, Quat, Vec3};
use mocap_synth::markerset::skin;

/// A frame whose mean residual is over this (metres) and over [`BAD_RATIO`] times the take's
/// median is solved again.
pub(crate) const BAD_FLOOR: f32 = 0.03;

/// See [`BAD_FLOOR`].
pub(crate) const BAD_RATIO: f32 = 3.0;

/// Gauss-Newton iterations of the fit after each new start.
const HARD_ITERATIONS: usize = 6;

/// Rounds over the bad runs: a second round starts from the first round's poses, which its
/// neighbours in the run now carry further.
const ROUNDS: usize = 2;

/// Joints of the trunk: the root and, this many steps up, the child with the most joints
/// below it (the spine).
const TRUNK_DEPTH: usize = 3;

/// A frame's fit against its markers: the mean residual over the markers seen, and the same
/// with every residual capped at `cap` (what candidates are compared by). `None` with fewer
/// than three markers.
fn frame_residual(
    body: &Body,
    local: &[Quat],
    root: Vec3,
    observed: &[Vec3],
    valid: &[bool],
    cap: f32,
) -> Option<(f32, f32)> {
    let world = body.world(local, root);
    let (mut sum, mut capped, mut n) = (0.0f64, 0.0f64, 0usize);
    for (i, influences) in body.configuration.iter().enumerate() {
        if valid[i] {
            let r = skin(influences, &world).distance(observed[i]);
            sum += f64::from(r);
            capped += f64::from(r.min(cap));
            n += 1;
        }
    }
    (n >= 3).then(|| ((sum / n as f64) as f32, (capped / n as f64) as f32))
}

/// Markers carried mostly by a trunk joint (see [`TRUNK_DEPTH`]).
fn trunk_markers(body: &Body) -> Vec<usize> {
    let j = body.parents.len();
    let mut below = vec![1usize; j];
    for k in (1..j).rev() {
        if let Some(p) = body.parents[k] {
            below[p] += below[k];
        }
    }
    let mut trunk = vec![0usize];
    for _ in 0..TRUNK_DEPTH {
        let last = *trunk.last().expect("the root");
        match (0..j).filter(|&k| body.parents[k] == Some(last)).max_by_key(|&k| below[k]) {
            Some(next) => trunk.push(next),
            None => break,
        }
    }
    body.configuration
        .iter()
        .enumerate()
        .filter(|(_, c)| {
            c.iter().max_by(|a, b| a.weight.total_cmp(&b.weight)).is_some_and(|d| trunk.contains(&d.joint))
        })
        .map(|(i, _)| i)
        .collect()
}

/// The pose moved as a whole by the rigid motion that best puts the `markers` given (those
/// seen) on their captures; `None` with fewer than three of them.
fn reoriented(
    body: &Body,
    markers: &[usize],
    local: &[Quat],
    root: Vec3,
    observed: &[Vec3],
    valid: &[bool],
) -> Option<(Vec<Quat>, Vec3)> {
    let world = body.world(local, root);
    let pairs: Vec<(DVec3, DVec3)> = markers
        .iter()
        .filter(|&&i| valid[i])
        .map(|&i| (skin(&body.configuration[i], &world).as_dvec3(), observed[i].as_dvec3()))
        .collect();
    if pairs.len() < 3 {
        return None;
    }
    let (rotation, translation) = mocap_core::rigid::rigid_fit(&pairs);
    let rotation = rotation.as_quat().normalize();
    let mut turned = local.to_vec();
    turned[0] = (rotation * turned[0]).normalize();
    Some((turned, rotation * root + translation.as_vec3()))
}

/// Solves again the frames the take's fit left far from their markers (see the module
/// documentation); arguments as [`super::refine_take`]'s, with `local` and `root` the fit.
pub(crate) fn resolve_hard_frames(
    body: &Body,
    local: &mut [Quat],
    root: &mut [Vec3],
    markers: &[Vec3],
    valid: &[bool],
    settings: &Refinement,
) {
    use rayon::prelude::*;
    let (j, m) = (body.parents.len(), body.configuration.len());
    let frames = root.len();
    if settings.iterations == 0 || frames == 0 || j == 0 {
        return;
    }
    let cap = settings.cutoff.max(1e-3);
    let cells = |f: usize| f * m..(f + 1) * m;
    let score = |local: &[Quat], root: &[Vec3], f: usize| {
        frame_residual(body, &local[f * j..(f + 1) * j], root[f], &markers[cells(f)], &valid[cells(f)], cap)
    };
    let scores: Vec<Option<(f32, f32)>> = (0..frames).into_par_iter().map(|f| score(local, root, f)).collect();
    let mut means: Vec<f32> = scores.iter().flatten().map(|s| s.1).collect();
    if means.is_empty() {
        return;
    }
    let k = means.len() / 2;
    let median = *means.select_nth_unstable_by(k, f32::total_cmp).1;
    let threshold = BAD_FLOOR.max(BAD_RATIO * median);
    let mut bad: Vec<bool> = scores.iter().map(|s| s.is_some_and(|s| s.1 > threshold)).collect();
    if !bad.contains(&true) {
        return;
    }
    let (plans, pattern, pose_prior) = fit_parts(body, settings);
    let fit = FramePlan { plans: &plans, pattern: &pattern, pose_prior: &pose_prior };
    let hard = Refinement { iterations: HARD_ITERATIONS, ..*settings };
    let trunk = trunk_markers(body);
    // A start fitted to frame `f`'s markers, with its capped residual.
    let fitted = |f: usize, (mut l, mut r): (Vec<Quat>, Vec3)| {
        refine_frame(body, &fit, &mut l, &mut r, &markers[cells(f)], &valid[cells(f)], &hard);
        let s = frame_residual(body, &l, r, &markers[cells(f)], &valid[cells(f)], cap).map_or(f32::INFINITY, |s| s.1);
        (l, r, s)
    };
    for _ in 0..ROUNDS {
        let mut runs: Vec<(usize, usize)> = Vec::new();
        for f in (0..frames).filter(|&f| bad[f]) {
            match runs.last_mut() {
                Some((_, end)) if *end + 1 == f => *end = f,
                _ => runs.push((f, f)),
            }
        }
        if runs.is_empty() {
            break;
        }
        let (local_now, root_now): (&[Quat], &[Vec3]) = (local, root);
        let solved: Vec<Vec<(Vec<Quat>, Vec3, f32)>> = runs
            .par_iter()
            .map(|&(a, b)| {
                let pose = |f: usize| (local_now[f * j..(f + 1) * j].to_vec(), root_now[f]);
                let mut best: Vec<(Vec<Quat>, Vec3, f32)> = (a..=b)
                    .map(|f| {
                        let (l, r) = pose(f);
                        let s = score(local_now, root_now, f).map_or(f32::INFINITY, |s| s.1);
                        (l, r, s)
                    })
                    .collect();
                let keep = |best: &mut (Vec<Quat>, Vec3, f32), candidate: (Vec<Quat>, Vec3, f32)| {
                    if candidate.2 < best.2 {
                        *best = candidate;
                    }
                };
                // The frame's own fit, turned onto its trunk markers.
                for (f, slot) in (a..=b).zip(best.iter_mut()) {
                    let (o, v) = (&markers[cells(f)], &valid[cells(f)]);
                    if let Some(start) = reoriented(body, &trunk, &slot.0, slot.1, o, v) {
                        keep(slot, fitted(f, start));
                    }
                }
                // Carried in from the good frame before, then from the good frame after.
                let passes: [(Option<usize>, Vec<usize>); 2] = [
                    (a.checked_sub(1), (a..=b).collect()),
                    ((b + 1 < frames).then_some(b + 1), (a..=b).rev().collect()),
                ];
                for (neighbour, order) in passes {
                    let Some(neighbour) = neighbour else { continue };
                    let mut carried = pose(neighbour);
                    for f in order {
                        let slot = &mut best[f - a];
                        let (o, v) = (&markers[cells(f)], &valid[cells(f)]);
                        if let Some(start) = reoriented(body, &trunk, &carried.0, carried.1, o, v) {
                            keep(slot, fitted(f, start));
                        }
                        keep(slot, fitted(f, carried));
                        carried = (slot.0.clone(), slot.1);
                    }
                }
                best
            })
            .collect();
        for (&(a, _), run) in runs.iter().zip(solved) {
            for (f, (l, r, _)) in (a..).zip(run) {
                local[f * j..(f + 1) * j].copy_from_slice(&l);
                root[f] = r;
            }
        }
        for (f, bad) in bad.iter_mut().enumerate() {
            if *bad {
                *bad = score(local, root, f).is_some_and(|s| s.1 > threshold);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::refine::refine_take;
    use mocap_synth::markerset::{Influence, MarkerSet};
    use mocap_synth::rig::Rig;

    /// A forward roll on the floor (the root turning a full circle about x while the knees
    /// and hips bend) of the body24 rig with the cmu41 markers: poses, roots and markers.
    #[allow(clippy::type_complexity)]
    fn roll(frames: usize) -> (Vec<Option<usize>>, Vec<Vec3>, Vec<Vec<Influence>>, Vec<Quat>, Vec<Vec3>, Vec<Vec3>) {
        let rig = Rig::body24();
        let parents: Vec<Option<usize>> = rig.joints().iter().map(|j| j.parent).collect();
        let mut offsets: Vec<Vec3> = rig.joints().iter().map(|j| j.offset).collect();
        offsets[0] = Vec3::ZERO;
        let configuration: Vec<Vec<Influence>> = MarkerSet::cmu41().markers.into_iter().map(|m| m.influences).collect();
        let body = Body { parents: &parents, offsets: &offsets, configuration: &configuration, pose_prior: None };
        let bend = ["left_knee", "right_knee", "left_hip", "right_hip", "left_elbow", "right_elbow"]
            .map(|n| rig.index(n).unwrap_or_else(|| panic!("body24 has {n}")));
        let (mut local, mut root, mut markers) = (Vec::new(), Vec::new(), Vec::new());
        for f in 0..frames {
            let t = f as f32 / frames as f32;
            let mut pose = vec![Quat::IDENTITY; parents.len()];
            pose[0] = Quat::from_rotation_x(std::f32::consts::TAU * t);
            for (k, &a) in bend.iter().enumerate() {
                let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
                pose[a] = Quat::from_rotation_x(sign * 0.1 + 1.2 * (std::f32::consts::PI * t).sin());
            }
            let r = Vec3::new(0.0, 1.5 * t, 0.45);
            markers.extend(configuration.iter().map(|c| skin(c, &body.world(&pose, r))));
            local.extend(pose);
            root.push(r);
        }
        (parents, offsets, configuration, local, root, markers)
    }

    #[test]
    fn a_run_of_frames_the_network_lost_is_solved_again_from_its_neighbours() {
        let frames = 90;
        let (parents, offsets, configuration, truth, truth_root, markers) = roll(frames);
        let body = Body { parents: &parents, offsets: &offsets, configuration: &configuration, pose_prior: None };
        let j = parents.len();
        let valid = vec![true; markers.len()];
        // The network's start: near the truth, except a run of frames where it has the body
        // facing the other way with its knees straight.
        let lost = 40..55;
        let mut local = truth.clone();
        let mut root = truth_root.clone();
        for f in 0..frames {
            let pose = &mut local[f * j..(f + 1) * j];
            for q in pose.iter_mut() {
                *q = (*q * Quat::from_rotation_y(0.03)).normalize();
            }
            root[f] += Vec3::new(0.01, -0.01, 0.01);
            if lost.contains(&f) {
                pose[0] = Quat::from_rotation_z(std::f32::consts::PI) * pose[0];
                for q in pose[1..].iter_mut() {
                    *q = Quat::IDENTITY;
                }
            }
        }
        let settings = Refinement::default();
        refine_take(&body, &mut local, &mut root, &markers, &valid, &settings);
        let m = configuration.len();
        let mean = |local: &[Quat], root: &[Vec3], f: usize| {
            let cells = f * m..(f + 1) * m;
            frame_residual(&body, &local[f * j..(f + 1) * j], root[f], &markers[cells.clone()], &valid[cells], 1.0)
                .unwrap()
                .0
        };
        let worst = |local: &[Quat], root: &[Vec3]| (0..frames).map(|f| mean(local, root, f)).fold(0.0f32, f32::max);
        let before = worst(&local, &root);
        assert!(before > 0.1, "the per-frame fit alone should stay lost ({before} m)");
        let good: Vec<(Vec<Quat>, Vec3)> =
            (0..frames).filter(|f| !lost.contains(f)).map(|f| (local[f * j..(f + 1) * j].to_vec(), root[f])).collect();
        resolve_hard_frames(&body, &mut local, &mut root, &markers, &valid, &settings);
        let after = worst(&local, &root);
        assert!(after < 0.01, "after the re-solve the worst frame is {after} m off (before {before} m)");
        // Frames that were fine are untouched.
        let kept: Vec<(Vec<Quat>, Vec3)> =
            (0..frames).filter(|f| !lost.contains(f)).map(|f| (local[f * j..(f + 1) * j].to_vec(), root[f])).collect();
        assert_eq!(good, kept);
    }

    #[test]
    fn a_take_with_no_bad_frame_is_left_alone() {
        let (parents, offsets, configuration, truth, truth_root, markers) = roll(30);
        let body = Body { parents: &parents, offsets: &offsets, configuration: &configuration, pose_prior: None };
        let valid = vec![true; markers.len()];
        let (mut local, mut root) = (truth.clone(), truth_root.clone());
        resolve_hard_frames(&body, &mut local, &mut root, &markers, &valid, &Refinement::default());
        assert_eq!((local, root), (truth, truth_root));
    }
}
