/*!
Hard motion: frames the per-frame fit left far from their markers are solved again.

Floor work, rolls, cartwheels and falls give the networks poses they never saw, and a
Gauss-Newton fit started from a wrong pose (a body turned the wrong way, a leg on the wrong
side, an arm swung the other way) settles in the wrong minimum: the fit ignores markers
beyond its cutoff, so a limb it lost stays lost. After the take's fit, every frame's mean
residual (the skinned markers against the captured ones, over the markers seen) is
measured, plain and with each residual capped at the fit's cutoff (so that a ghost or a
mislabelled marker alone does not make a frame bad). A frame is bad when its capped mean is
above [`BAD_FLOOR`] and [`BAD_RATIO`] times the take's median, or its plain mean is and the
markers beyond the cutoff show a lost limb ([`limb_lost`]: two on one limb missed alike in
the next frame or the one before, or one missed alike [`LASTING`] frames each side). (Bad by the capped mean alone, as first built, a frame
whose arm alone was lost was never solved again: CMU 135_02 kept 3.1% of its frames over
30 mm.) Each run of bad frames is solved again from several starts, each followed by the same
fit (more iterations, a wider cutoff: [`HARD_CUTOFF_SCALE`]), and a frame keeps whichever explains its markers best (the mean
residual, each capped at the fit's cutoff so one ghost or mislabelled marker cannot decide).
A frame bad by its plain mean alone, with no sign of a lost limb, gets only the first start,
with [`WEAK_ITERATIONS`]:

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

use super::{Body, FramePlan, Refinement, fit_parts, main_influence, refine_frame};
use glam::{DVec3, Quat, Vec3};
use mocap_synth::markerset::skin;

/// A frame whose mean residual is over this (metres) and over [`BAD_RATIO`] times the take's
/// median is solved again.
pub(crate) const BAD_FLOOR: f32 = 0.03;

/// See [`BAD_FLOOR`].
pub(crate) const BAD_RATIO: f32 = 3.0;

/// Gauss-Newton iterations of the fit after each new start.
const HARD_ITERATIONS: usize = 4;

/// The hard fits' cutoff, as a multiple of the take fit's: a start carried in from a good
/// neighbour is near enough that a marker twice as far is more likely the limb than a ghost
/// (the candidates are still compared capped at the take's cutoff). With the take's own,
/// the production suit's right forearm, swung 200-460 mm off in a fast move of
/// `nimble_nick_freeform_001`, stayed lost.
const HARD_CUTOFF_SCALE: f32 = 2.0;

/// Gauss-Newton iterations of the one fit a frame bad by its plain mean alone gets (carried
/// in from the frame before).
const WEAK_ITERATIONS: usize = 3;

/// Rounds over the bad runs: a second round starts from the first round's poses, which its
/// neighbours in the run now carry further.
const ROUNDS: usize = 2;

/// Joints of the trunk: the root and, this many steps up, the child with the most joints
/// below it (the spine).
const TRUNK_DEPTH: usize = 3;

/// A frame's fit against its markers: the mean residual over the markers seen, the same
/// with every residual capped at `cap` (what candidates are compared by), and the markers
/// beyond `cap` with their misses (captured less solved). `None` with fewer than three
/// markers.
fn frame_residual(
    body: &Body,
    local: &[Quat],
    root: Vec3,
    observed: &[Vec3],
    valid: &[bool],
    cap: f32,
) -> Option<FrameFit> {
    let world = body.world(local, root);
    let (mut sum, mut capped, mut n) = (0.0f64, 0.0f64, 0usize);
    let mut far = Vec::new();
    for (i, influences) in body.configuration.iter().enumerate() {
        if valid[i] {
            let miss = observed[i] - skin(influences, &world);
            let r = miss.length();
            sum += f64::from(r);
            capped += f64::from(r.min(cap));
            n += 1;
            if r > cap {
                // Most frames have no far marker, some one: room for one, not a Vec's first four.
                if far.is_empty() {
                    far.reserve_exact(1);
                }
                far.push((i as u32, miss));
            }
        }
    }
    (n >= 3).then(|| FrameFit { mean: (sum / n as f64) as f32, capped: (capped / n as f64) as f32, far })
}

/// See [`frame_residual`].
#[derive(Debug)]
struct FrameFit {
    mean: f32,
    capped: f32,
    /// Marker indices as u32: an hour-long take keeps 216,000 frames' of these.
    far: Vec<(u32, Vec3)>,
}

/// Joints apart along a chain that two far markers may move with and still show one lost
/// limb: an elbow marker (upper arm) and a wrist marker (hand) are two.
const LIMB_STEPS: usize = 2;

/// Frames before and after a lone far marker must be far too to show a lost limb: a marker
/// shifted at random a frame in five (the synthetic corruption at its worst) is so one frame
/// in three thousand.
const LASTING: usize = 2;

/// How far a far marker's miss may change from one frame to the next, as a share of its
/// length, and still be the same miss: a lost limb misses its markers alike frame after
/// frame, while a marker shifted at random (or a ghost) misses anew each time.
const SAME_MISS: f32 = 0.5;

/// Whether frame `f`'s far markers show a limb the fit lost: one far, missed alike, in the
/// [`LASTING`] frames before and after too (Walk1's wrist, the only marker of its hand), or
/// two moving with joints at most [`LIMB_STEPS`] apart along a chain (`home`: each marker's
/// main joint), both missed alike in a neighbouring frame too. A ghost, a mislabel or a
/// shifted marker mostly lasts a frame, or misses differently in the next.
fn limb_lost(body: &Body, home: &[usize], fits: &[Option<FrameFit>], f: usize) -> bool {
    let far = |g: usize| fits.get(g).and_then(|s| s.as_ref()).map_or(&[][..], |s| &s.far[..]);
    let same_at = |g: usize, &(i, miss): &(u32, Vec3)| {
        far(g).iter().any(|&(k, other)| k == i && other.distance(miss) <= SAME_MISS * miss.length())
    };
    let lasting = |far: &(u32, Vec3)| same_at(f.wrapping_sub(1), far) || same_at(f + 1, far);
    let around = (1..=LASTING).flat_map(|d| [f.wrapping_sub(d), f + d]);
    if far(f).iter().any(|m| around.clone().all(|g| same_at(g, m))) {
        return true;
    }
    let up =
        |a: usize, b: usize| std::iter::successors(Some(a), |&k| body.parents[k]).take(LIMB_STEPS + 1).any(|k| k == b);
    let linked = |a: usize, b: usize| up(a, b) || up(b, a);
    let here: Vec<usize> = far(f).iter().filter(|m| lasting(m)).map(|&(i, _)| i as usize).collect();
    here.iter().enumerate().any(|(k, &a)| here[k + 1..].iter().any(|&b| linked(home[a], home[b])))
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
        .filter(|(_, c)| main_influence(c).is_some_and(|(_, d)| trunk.contains(&d.joint)))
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
    let home: Vec<usize> = body.configuration.iter().map(|c| main_influence(c).map_or(0, |(_, i)| i.joint)).collect();
    let score = |local: &[Quat], root: &[Vec3], f: usize| {
        frame_residual(body, &local[f * j..(f + 1) * j], root[f], &markers[cells(f)], &valid[cells(f)], cap)
    };
    let mut scores: Vec<Option<FrameFit>> = (0..frames).into_par_iter().map(|f| score(local, root, f)).collect();
    let mut means: Vec<f32> = scores.iter().flatten().map(|s| s.capped).collect();
    if means.is_empty() {
        return;
    }
    let k = means.len() / 2;
    let median = *means.select_nth_unstable_by(k, f32::total_cmp).1;
    let threshold = BAD_FLOOR.max(BAD_RATIO * median);
    // A limb the fit lost leaves its markers beyond the cutoff, where the capped mean hardly
    // sees them (135_02's right arm in the fast strikes): bad by the plain mean then. A frame
    // bad by the plain mean alone, with no sign of a lost limb (mostly ghosts or shifted
    // markers), is only tried once, from the frame before, with fewer iterations: a corrupted
    // take has many (a third of the bundled sample's frames).
    let over_by_mean = |fits: &[Option<FrameFit>], f: usize| fits[f].as_ref().is_some_and(|s| s.mean > threshold);
    let strong = |fits: &[Option<FrameFit>], f: usize| {
        fits[f]
            .as_ref()
            .is_some_and(|s| s.capped > threshold || (s.mean > threshold && limb_lost(body, &home, fits, f)))
    };
    let mut bad: Vec<bool> = (0..frames).map(|f| over_by_mean(&scores, f)).collect();
    let mut only_weak: Vec<bool> = (0..frames).map(|f| bad[f] && !strong(&scores, f)).collect();
    if !bad.contains(&true) {
        return;
    }
    let (plans, pattern, pose_prior) = fit_parts(body, settings);
    let fit = FramePlan { plans: &plans, pattern: &pattern, pose_prior: &pose_prior };
    let hard = Refinement { iterations: HARD_ITERATIONS, cutoff: settings.cutoff * HARD_CUTOFF_SCALE, ..*settings };
    let trunk = trunk_markers(body);
    // A start fitted to frame `f`'s markers, with its capped residual.
    let light = Refinement { iterations: WEAK_ITERATIONS, ..*settings };
    let fitted = |f: usize, (mut l, mut r): (Vec<Quat>, Vec3), weak: bool| {
        let settings = if weak { &light } else { &hard };
        refine_frame(body, &fit, &mut l, &mut r, &markers[cells(f)], &valid[cells(f)], settings);
        let s =
            frame_residual(body, &l, r, &markers[cells(f)], &valid[cells(f)], cap).map_or(f32::INFINITY, |s| s.capped);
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
                        let s = score(local_now, root_now, f).map_or(f32::INFINITY, |s| s.capped);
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
                    if only_weak[f] {
                        continue;
                    }
                    let (o, v) = (&markers[cells(f)], &valid[cells(f)]);
                    if let Some(start) = reoriented(body, &trunk, &slot.0, slot.1, o, v) {
                        keep(slot, fitted(f, start, false));
                    }
                }
                // Carried in from the good frame before, then from the good frame after.
                let passes: [(Option<usize>, Vec<usize>); 2] = [
                    (a.checked_sub(1), (a..=b).collect()),
                    ((b + 1 < frames).then_some(b + 1), (a..=b).rev().collect()),
                ];
                for (pass, (neighbour, order)) in passes.into_iter().enumerate() {
                    let Some(neighbour) = neighbour else { continue };
                    let mut carried = pose(neighbour);
                    for f in order {
                        let slot = &mut best[f - a];
                        if only_weak[f] && pass > 0 {
                            carried = (slot.0.clone(), slot.1);
                            continue;
                        }
                        let (o, v) = (&markers[cells(f)], &valid[cells(f)]);
                        if !only_weak[f]
                            && let Some(start) = reoriented(body, &trunk, &carried.0, carried.1, o, v)
                        {
                            keep(slot, fitted(f, start, false));
                        }
                        keep(slot, fitted(f, carried, only_weak[f]));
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
        // Only the runs' frames moved: they are scored again, their neighbours keep theirs.
        let (local_now, root_now): (&[Quat], &[Vec3]) = (local, root);
        let moved: Vec<usize> = (0..frames).filter(|&f| bad[f]).collect();
        let rescored: Vec<Option<FrameFit>> = moved.par_iter().map(|&f| score(local_now, root_now, f)).collect();
        for (f, s) in moved.into_iter().zip(rescored) {
            scores[f] = s;
        }
        for (f, bad) in bad.iter_mut().enumerate() {
            *bad = *bad && !only_weak[f] && strong(&scores, f);
        }
        only_weak.fill(false);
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
                .mean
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
    fn an_arm_the_fit_lost_is_found_again() {
        let frames = 60;
        let (parents, offsets, configuration, truth, truth_root, markers) = roll(frames);
        let body = Body { parents: &parents, offsets: &offsets, configuration: &configuration, pose_prior: None };
        let (j, m) = (parents.len(), configuration.len());
        let valid = vec![true; markers.len()];
        // The start: the truth, but for a run of frames whose right arm is swung far from its
        // markers, beyond the fit's cutoff, so the fit alone leaves it there.
        let shoulder = Rig::body24().index("right_shoulder").unwrap();
        let lost = 20..32;
        let mut local = truth.clone();
        for f in lost.clone() {
            local[f * j + shoulder] = (local[f * j + shoulder] * Quat::from_rotation_y(2.0)).normalize();
        }
        let mut root = truth_root.clone();
        refine_take(&body, &mut local, &mut root, &markers, &valid, &Refinement::default());
        let fit = |local: &[Quat], root: &[Vec3], f: usize| {
            let cells = f * m..(f + 1) * m;
            frame_residual(&body, &local[f * j..(f + 1) * j], root[f], &markers[cells.clone()], &valid[cells], 0.1)
                .unwrap()
        };
        let before = fit(&local, &root, 25);
        // Bad by the mean, not by the capped mean: only the arm's markers are off.
        assert!(before.mean > 0.03 && before.capped < 0.03, "{before:?}");
        resolve_hard_frames(&body, &mut local, &mut root, &markers, &valid, &Refinement::default());
        for f in lost {
            let after = fit(&local, &root, f);
            assert!(after.mean < 0.005, "frame {f}: {after:?} after the re-solve, {before:?} before");
        }
    }

    #[test]
    fn markers_missed_alike_frame_after_frame_show_a_lost_limb_and_shifted_ones_do_not() {
        let (parents, offsets, configuration, ..) = roll(1);
        let body = Body { parents: &parents, offsets: &offsets, configuration: &configuration, pose_prior: None };
        let home: Vec<usize> = configuration.iter().map(|c| main_influence(c).unwrap().1.joint).collect();
        let set = MarkerSet::cmu41();
        let (elbow, wrist) = (set.index("RELB").unwrap(), set.index("RWRA").unwrap());
        let fits = |misses: [[Vec3; 2]; 3]| -> Vec<Option<FrameFit>> {
            misses
                .into_iter()
                .map(|[e, w]| {
                    Some(FrameFit { mean: 0.05, capped: 0.02, far: vec![(elbow as u32, e), (wrist as u32, w)] })
                })
                .collect()
        };
        let (e, w) = (Vec3::new(0.0, 0.2, -0.1), Vec3::new(0.1, 0.3, 0.0));
        // An arm swung off: its markers missed alike in the frames around.
        let swung = fits([[e, w], [e * 1.1, w * 0.9], [e * 1.2, w * 0.8]]);
        assert!(limb_lost(&body, &home, &swung, 1));
        // The same markers shifted anew in each frame (the corruption's shifts, ghosts).
        let shifted = fits([[-e, Vec3::new(w.z, w.y, w.x)], [e, w], [Vec3::new(e.z, e.x, e.y), -w]]);
        assert!(!limb_lost(&body, &home, &shifted, 1));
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
