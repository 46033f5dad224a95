/*!
Hard motion: frames the per-frame fit left far from their markers are solved again.

Floor work, rolls, cartwheels and falls give the networks poses they never saw, and a
Gauss-Newton fit started from a wrong pose (a body turned the wrong way, a leg on the wrong
side, an arm swung the other way) settles in the wrong minimum: the fit ignores markers
beyond its cutoff, so a limb it lost stays lost. After the take's fit, every frame's mean
residual (the skinned markers against the captured ones, over the markers seen) is
measured, plain and with each residual capped at the fit's cutoff (so that a ghost or a
mislabelled marker alone does not make a frame bad), and each frame is given a [`Trouble`]:

- **the body lost**: the capped mean is above [`BAD_FLOOR`] and [`BAD_RATIO`] times the
  take's median. Solved again from every start below;
- **a limb lost**: a marker beyond the cutoff is missed alike in a neighbouring frame, or
  was fitted there although its capture hardly moved ([`limb_lost`]). Solved again from the
  carried starts, the second only if the first left a marker beyond the cutoff. Bad by the
  capped mean alone, as first built, a frame whose arm alone was lost was never solved
  again (CMU 135_02 kept 3.1% of its frames over 30 mm); bad by the plain mean too, as
  next, a hand's only marker lost was not either (EVaRT's wrists: 5.3% of frames over
  30 mm, 0.4% now);
- **bad by the plain mean alone**, with no sign of a lost limb (ghosts, shifted markers: a
  third of the bundled sample's frames): one fit carried in from the frame before, with
  [`WEAK_ITERATIONS`];
- **a marker beyond the cutoff** that lifts the frame's mean over [`BAD_RATIO`] times the
  take's median, the frame otherwise good: the same one fit. A ghost keeps its frame as it
  was (the fit is kept only if it explains the markers better), but the fit runs at the
  model's rate and the capture's frames between two of its frames are turned halfway
  between them: a frame 20 mm off by one arm marker beside a good one made the capture's
  frame between them 40 mm off (`nimble_nick_freeform_001`'s 1037, its suit given by
  segments only). Every frame with a marker beyond the cutoff, rather than those that lift
  the mean, cost 8% more time on the 10-minute take, for EVaRT's last 0.4% of frames over
  30 mm.

Each run of frames in trouble is solved again from these starts, each followed by the same
fit (more iterations, a wider cutoff: [`HARD_CUTOFF_SCALE`]), and a frame keeps whichever
explains its markers best (the mean residual, each capped at the take's cutoff so one ghost
or mislabelled marker cannot decide):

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
                far.push((i as u32, miss));
            }
        }
    }
    // Kept as a boxed slice, no spare room: most frames have no far marker, some one.
    (n >= 3).then(|| FrameFit {
        mean: (sum / n as f64) as f32,
        capped: (capped / n as f64) as f32,
        far: far.into_boxed_slice(),
    })
}

/// See [`frame_residual`].
#[derive(Debug)]
struct FrameFit {
    mean: f32,
    capped: f32,
    /// Marker indices as u32: an hour-long take keeps 216,000 frames' of these.
    far: Box<[(u32, Vec3)]>,
}

/// How far a far marker's miss may change from one frame to the next, as a share of its
/// length, and still be the same miss: a lost limb misses its markers alike frame after
/// frame, while a marker shifted at random (or a ghost) misses anew each time.
const SAME_MISS: f32 = 0.5;

/// Whether frame `f`'s fit lost a limb: a far marker missed alike in the frame before or
/// after (a limb swung the wrong way), or fitted there although its capture hardly moved
/// (the solve jumped, not the marker: EVaRT's left forearm, the only markers of its arm,
/// flipped to 200-400 mm off and back from one frame to the next). A marker shifted at
/// random, a ghost or a mislabel misses anew, and its capture jumps with it.
/// `markers` and `valid` hold `m` cells a frame.
fn limb_lost(fits: &[Option<FrameFit>], markers: &[Vec3], valid: &[bool], m: usize, f: usize) -> bool {
    let Some(here) = fits[f].as_ref() else { return false };
    let neighbours = [f.wrapping_sub(1), f + 1];
    here.far.iter().any(|&(i, miss)| {
        let i = i as usize;
        neighbours.iter().any(|&g| {
            let Some(there) = fits.get(g).and_then(|s| s.as_ref()) else { return false };
            let bound = SAME_MISS * miss.length();
            match there.far.iter().find(|&&(k, _)| k as usize == i) {
                Some(&(_, other)) => other.distance(miss) <= bound,
                None => valid[g * m + i] && markers[g * m + i].distance(markers[f * m + i]) <= bound,
            }
        })
    })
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
    drop(means);
    let threshold = BAD_FLOOR.max(BAD_RATIO * median);
    let trouble_of = |fits: &[Option<FrameFit>], f: usize| match fits[f].as_ref() {
        Some(s) if s.capped > threshold => Trouble::Body,
        Some(s) if !s.far.is_empty() && limb_lost(fits, markers, valid, m, f) => Trouble::Limb,
        Some(s) if s.mean > threshold || (!s.far.is_empty() && s.mean > BAD_RATIO * median) => Trouble::Mean,
        _ => Trouble::None,
    };
    let mut trouble: Vec<Trouble> = (0..frames).map(|f| trouble_of(&scores, f)).collect();
    if !trouble.iter().any(|&t| t != Trouble::None) {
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
        for f in (0..frames).filter(|&f| trouble[f] != Trouble::None) {
            match runs.last_mut() {
                Some((_, end)) if *end + 1 == f => *end = f,
                _ => runs.push((f, f)),
            }
        }
        if runs.is_empty() {
            break;
        }
        // Each run starts from its neighbours' poses (in the frames between runs, read by
        // both runs beside them) and writes its own frames in place: an hour-long take's runs
        // hold tens of megabytes of poses, and tens of thousands of copied neighbours too.
        let mut between: Vec<(&[Quat], &[Vec3])> = Vec::with_capacity(runs.len() + 1);
        let mut chunks = Vec::with_capacity(runs.len());
        let (mut rest_local, mut rest_root, mut rest_scores, mut done) = (&mut *local, &mut *root, &mut scores[..], 0);
        for &(a, b) in &runs {
            let (gap_local, tail) = std::mem::take(&mut rest_local).split_at_mut((a - done) * j);
            let (run_local, tail) = tail.split_at_mut((b + 1 - a) * j);
            rest_local = tail;
            let (gap_root, tail) = std::mem::take(&mut rest_root).split_at_mut(a - done);
            let (run_root, tail) = tail.split_at_mut(b + 1 - a);
            rest_root = tail;
            let (run_scores, tail) = std::mem::take(&mut rest_scores)[a - done..].split_at_mut(b + 1 - a);
            rest_scores = tail;
            between.push((gap_local, gap_root));
            chunks.push((run_local, run_root, run_scores));
            done = b + 1;
        }
        between.push((rest_local, rest_root));
        let neighbours = |i: usize| {
            let ((before_local, before_root), (after_local, after_root)) = (between[i], between[i + 1]);
            [
                before_root.last().map(|&r| (before_local[before_local.len() - j..].to_vec(), r)),
                after_root.first().map(|&r| (after_local[..j].to_vec(), r)),
            ]
        };
        chunks.into_par_iter().zip(runs.par_iter()).enumerate().for_each(|(i, ((local, root, scores), &(a, b)))| {
            let best = scores.iter().map(|s| s.as_ref().map_or(f32::INFINITY, |s| s.capped)).collect();
            let mut run = Run { first: a, joints: j, local, root, best };
            // The frame's own fit, turned onto its trunk markers.
            for f in (a..=b).filter(|&f| trouble[f] == Trouble::Body) {
                let (o, v) = (&markers[cells(f)], &valid[cells(f)]);
                let (l, r) = run.pose(f);
                if let Some(start) = reoriented(body, &trunk, &l, r, o, v) {
                    run.keep(f, fitted(f, start, false));
                }
            }
            // Carried in from the good frame before, then from the good frame after.
            let [before, after] = neighbours(i);
            let passes = [(before, (a..=b).collect::<Vec<_>>()), (after, (a..=b).rev().collect())];
            for (pass, (neighbour, order)) in passes.into_iter().enumerate() {
                let Some(mut carried) = neighbour else { continue };
                for f in order {
                    let weak = trouble[f] == Trouble::Mean;
                    let (o, v) = (&markers[cells(f)], &valid[cells(f)]);
                    // A lost limb the forward pass found needs no second start.
                    let found = |run: &Run| {
                        let (l, r) = run.pose(f);
                        trouble[f] == Trouble::Limb
                            && frame_residual(body, &l, r, o, v, cap).is_some_and(|s| s.far.is_empty())
                    };
                    if pass == 0 || !(weak || found(&run)) {
                        if trouble[f] == Trouble::Body
                            && let Some(start) = reoriented(body, &trunk, &carried.0, carried.1, o, v)
                        {
                            run.keep(f, fitted(f, start, false));
                        }
                        run.keep(f, fitted(f, carried, weak));
                    }
                    carried = run.pose(f);
                }
            }
            // Only the runs' frames moved: they are scored again, their neighbours keep theirs.
            for (f, score) in (a..=b).zip(scores.iter_mut()) {
                let (l, r) = run.pose(f);
                *score = frame_residual(body, &l, r, &markers[cells(f)], &valid[cells(f)], cap);
            }
        });
        // A second round for the frames still in trouble, but not those bad by the mean alone.
        trouble = (0..frames)
            .map(|f| match (trouble[f], trouble_of(&scores, f)) {
                (Trouble::None | Trouble::Mean, _) | (_, Trouble::Mean) => Trouble::None,
                (_, now) => now,
            })
            .collect();
    }
}

/// A run of frames being solved again: its poses, in place, and the capped residual of each.
struct Run<'a> {
    first: usize,
    joints: usize,
    local: &'a mut [Quat],
    root: &'a mut [Vec3],
    best: Vec<f32>,
}

impl Run<'_> {
    fn pose(&self, f: usize) -> (Vec<Quat>, Vec3) {
        let k = f - self.first;
        (self.local[k * self.joints..(k + 1) * self.joints].to_vec(), self.root[k])
    }

    /// Frame `f` takes the candidate if it explains its markers better.
    fn keep(&mut self, f: usize, (local, root, capped): (Vec<Quat>, Vec3, f32)) {
        let k = f - self.first;
        if capped < self.best[k] {
            self.local[k * self.joints..(k + 1) * self.joints].copy_from_slice(&local);
            self.root[k] = root;
            self.best[k] = capped;
        }
    }
}

/// What a frame's fit shows (see the module documentation), and so which starts it gets.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Trouble {
    None,
    /// Bad by its plain mean alone, or by a marker beyond the cutoff, with no sign of a
    /// lost limb (mostly ghosts or shifted markers: a third of the bundled sample's frames):
    /// one fit carried in from the frame before, with [`WEAK_ITERATIONS`].
    Mean,
    /// A limb lost ([`limb_lost`]), the rest fitted: the fits carried in from both sides.
    Limb,
    /// Bad by the capped mean, the body itself lost: every start.
    Body,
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

    /// A 60-frame roll whose start is the truth but for frames [`TURNED`], where `joint` is
    /// turned further by `turn` (its markers beyond the fit's cutoff, so the fit alone leaves
    /// it there), fitted as a take: frame 25's fit before the re-solve, and each turned
    /// frame's after.
    fn turned_joint_resolved(joint: &str, turn: Quat) -> (FrameFit, Vec<FrameFit>) {
        let (parents, offsets, configuration, truth, truth_root, markers) = roll(60);
        let body = Body { parents: &parents, offsets: &offsets, configuration: &configuration, pose_prior: None };
        let (j, m) = (parents.len(), configuration.len());
        let valid = vec![true; markers.len()];
        let joint = Rig::body24().index(joint).unwrap();
        let mut local = truth.clone();
        for f in TURNED {
            local[f * j + joint] = (local[f * j + joint] * turn).normalize();
        }
        let mut root = truth_root.clone();
        refine_take(&body, &mut local, &mut root, &markers, &valid, &Refinement::default());
        let fit = |local: &[Quat], root: &[Vec3], f: usize| {
            let cells = f * m..(f + 1) * m;
            frame_residual(&body, &local[f * j..(f + 1) * j], root[f], &markers[cells.clone()], &valid[cells], 0.1)
                .unwrap()
        };
        let before = fit(&local, &root, 25);
        resolve_hard_frames(&body, &mut local, &mut root, &markers, &valid, &Refinement::default());
        (before, TURNED.map(|f| fit(&local, &root, f)).collect())
    }

    /// The frames [`turned_joint_resolved`] turns.
    const TURNED: std::ops::Range<usize> = 20..32;

    #[test]
    fn an_arm_the_fit_lost_is_found_again() {
        // The right arm swung far from its markers.
        let (before, after) = turned_joint_resolved("right_shoulder", Quat::from_rotation_y(2.0));
        // Bad by the mean, not by the capped mean: only the arm's markers are off.
        assert!(before.mean > 0.03 && before.capped < 0.03, "{before:?}");
        for (f, after) in TURNED.zip(after) {
            assert!(after.mean < 0.005, "frame {f}: {after:?} after the re-solve, {before:?} before");
        }
    }

    #[test]
    fn markers_missed_alike_or_fitted_next_door_show_a_lost_limb_and_shifted_ones_do_not() {
        let (elbow, wrist, m) = (3usize, 7usize, 10usize);
        let fit = |far: Vec<(usize, Vec3)>| {
            Some(FrameFit { mean: 0.05, capped: 0.02, far: far.into_iter().map(|(i, v)| (i as u32, v)).collect() })
        };
        // Three frames of a body standing still: every capture where the fit puts it.
        let still = vec![Vec3::new(0.1, 0.2, 1.0); 3 * m];
        let valid = vec![true; 3 * m];
        let (e, w) = (Vec3::new(0.0, 0.2, -0.1), Vec3::new(0.1, 0.3, 0.0));
        // An arm swung off: its markers missed alike in the frames around.
        let swung = [
            fit(vec![(elbow, e), (wrist, w)]),
            fit(vec![(elbow, e * 1.1), (wrist, w * 0.9)]),
            fit(vec![(wrist, w * 0.8)]),
        ];
        assert!(limb_lost(&swung, &still, &valid, m, 1));
        // A hand's only marker missed alike the frame after, alone.
        let hand = [fit(vec![]), fit(vec![(wrist, w)]), fit(vec![(wrist, w * 1.2)])];
        assert!(limb_lost(&hand, &still, &valid, m, 1));
        // The same markers shifted anew in each frame (the corruption's shifts, ghosts).
        let shifted = [
            fit(vec![(elbow, -e), (wrist, Vec3::new(w.y, -w.x, w.z))]),
            fit(vec![(elbow, e), (wrist, w)]),
            fit(vec![(elbow, Vec3::new(e.z, e.x, e.y)), (wrist, -w)]),
        ];
        assert!(!limb_lost(&shifted, &still, &valid, m, 1));
        // Fitted in the frames around, missed in the middle one: the solve jumped if the
        // capture stayed (a flipped forearm), the capture did if it moved with the miss.
        let jumped = [fit(vec![]), fit(vec![(wrist, w)]), fit(vec![])];
        assert!(limb_lost(&jumped, &still, &valid, m, 1));
        let mut moved = still.clone();
        moved[m + wrist] += w;
        assert!(!limb_lost(&jumped, &moved, &valid, m, 1));
        // A neighbour that did not see the marker says nothing.
        let mut unseen = valid.clone();
        (unseen[wrist], unseen[2 * m + wrist]) = (false, false);
        assert!(!limb_lost(&jumped, &still, &unseen, m, 1));
    }

    #[test]
    fn a_hand_whose_only_marker_the_fit_lost_is_found_again() {
        // The right hand turned over, so that its one marker (RFIN) is beyond the fit's
        // cutoff and the frame's mean residual is still low.
        let set = MarkerSet::cmu41();
        let offset = set.markers[set.index("RFIN").unwrap()].influences[0].offset;
        let turn = Quat::from_axis_angle(offset.any_orthonormal_vector(), std::f32::consts::PI);
        let (before, after) = turned_joint_resolved("right_hand", turn);
        assert!(before.mean < BAD_FLOOR && before.far.len() == 1, "{before:?}");
        for (f, after) in TURNED.zip(after) {
            assert!(
                after.far.is_empty() && after.mean < 0.005,
                "frame {f}: {after:?} after the re-solve, {before:?} before"
            );
        }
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
