/*!
Label repair: points a capture's labeller handed to the wrong marker, found from a first
solve and given back to the marker they are.

A labeller that loses a marker sometimes passes its label on to another one: in
`nimble_nick_freeform_001` (Vicon) the label RTOE sits on the right inner-wrist marker for the
last 126 frames, 1.3 m above the floor, while RIWR is gone. Neither the network nor the fit
can explain such a point; it only pulls the foot and flags every frame. So after a first solve
a point is taken for another marker when

- it is over [`FAR_RESIDUAL`] from its own label's solved place (no pose the solve missed is
  that far once a take is fitted),
- the capture lacks that other marker in the frame, and the point is within [`SWAP_NEAR`] of
  its solved place, and
- no other solved marker is within [`SWAP_MARGIN`] times that distance (the point is
  unambiguous).

[`find_relabels`] lists such points as runs of frames per label and marker, followed along
the point's path into the frames beside where the solve's place for the marker was not near
enough yet ([`CARRY_SPEED`]); residuals and clean markers count them as the markers they are
([`Moves`]), and the front ends say what was moved. A label held for
[`RESOLVE_SECONDS`] or more in one run pulls the fit: the take is then solved again with the
points moved. Shorter ones the network already rides over (it was
trained on label swaps of 0.05 s and more, Holden's, and a swap whose partner is occluded
leaves just such a point), and a second solve doubles the time. A
point a ghost or a shift put near an absent marker's place meets the same tests, and moving
it is then as right as the solve's place for that marker.
*/

use crate::capture::{FAR_RESIDUAL, listed, runs_of};
use mocap_core::{MarkerTake, Motion, Skeleton, Vec3};
use mocap_synth::markerset::{Influence, skin};
use std::collections::{BTreeMap, BTreeSet};

/// The largest distance, metres, of a point from the solved place of the marker it is taken
/// for: the solve's own error on a well-seen limb, with room to spare.
pub const SWAP_NEAR: f32 = 0.03;

/// How much nearer the point must be to that marker's solved place than to any other
/// solved marker's.
pub const SWAP_MARGIN: f32 = 2.0;

/// The fastest a relabelled point may move from one frame to the next, metres a second, to
/// be followed into the frames beside ([`find_relabels`]): a hand's swing, not a label's
/// jump to another marker.
pub const CARRY_SPEED: f32 = 5.0;

/// The shortest run of one relabelling, seconds, that has the take solved again.
pub const RESOLVE_SECONDS: f64 = 0.1;

/// A label that held another marker's point in some frames.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct Relabel {
    /// The capture's label of the point (as in the file, prefix kept).
    pub label: String,
    /// The suit marker the point is.
    pub marker: String,
    /// The capture columns of the label and of the marker.
    #[serde(skip)]
    pub columns: (usize, usize),
    /// Frames (capture frames from 0), as inclusive runs.
    pub frames: Vec<(usize, usize)>,
    /// Whether the take was solved again with the point moved (see [`RESOLVE_SECONDS`]).
    pub solved_again: bool,
}

impl Relabel {
    /// Frames in all.
    pub fn frame_count(&self) -> usize {
        self.frames.iter().map(|(a, b)| b - a + 1).sum()
    }

    /// Whether one run lasts [`RESOLVE_SECONDS`] at `frame_rate`.
    pub fn lasting(&self, frame_rate: f64) -> bool {
        let longest = self.frames.iter().map(|(a, b)| b - a + 1).max().unwrap_or(0);
        longest as f64 >= RESOLVE_SECONDS * frame_rate
    }

    /// One sentence for the user.
    pub fn summary(&self) -> String {
        let solved = if self.solved_again { ", and solved again" } else { "" };
        format!(
            "{}'s point was {}'s in {} frame(s) (from 0: {}): relabelled{solved}",
            self.label,
            self.marker,
            self.frame_count(),
            listed(&self.frames),
        )
    }
}

/// The points of `take` (solved as `skeleton`, `motion` and `configuration`, its suit
/// markers `names` in the capture's `columns`) that are another marker's (see the
/// [module docs](self)).
pub fn find_relabels(
    take: &MarkerTake,
    columns: &[Option<usize>],
    names: &[String],
    skeleton: &Skeleton,
    motion: &Motion,
    configuration: &[Vec<Influence>],
) -> Vec<Relabel> {
    let n = take.labels.len();
    let matched: Vec<(usize, usize)> = columns.iter().enumerate().filter_map(|(m, c)| c.map(|c| (m, c))).collect();
    let mut found: BTreeMap<(usize, usize), Vec<usize>> = BTreeMap::new();
    let mut solved = vec![Vec3::ZERO; matched.len()];
    for f in 0..take.frames.min(motion.frame_count()) {
        let seen = |c: usize| take.valid[f * n + c];
        // Only a frame that lacks a marker can hold its point under another label.
        if matched.iter().all(|&(_, c)| seen(c)) {
            continue;
        }
        let world = motion.world_transforms(skeleton, f);
        for (s, &(m, _)) in solved.iter_mut().zip(&matched) {
            *s = skin(&configuration[m], &world);
        }
        let mut taken = Vec::new();
        for (k, &(_, from)) in matched.iter().enumerate() {
            if !seen(from) {
                continue;
            }
            let point = take.positions[f * n + from];
            if point.distance(solved[k]) <= FAR_RESIDUAL {
                continue;
            }
            let mut order: Vec<(f32, usize)> =
                solved.iter().enumerate().filter(|&(q, _)| q != k).map(|(q, s)| (point.distance(*s), q)).collect();
            order.sort_by(|a, b| a.0.total_cmp(&b.0));
            let Some(&(near, q)) = order.first() else { continue };
            let clear = order.get(1).is_none_or(|&(next, _)| next >= SWAP_MARGIN * near);
            let to = matched[q].1;
            if near <= SWAP_NEAR && clear && !seen(to) && !taken.contains(&to) {
                taken.push(to);
                found.entry((from, to)).or_default().push(f);
            }
        }
    }
    carry_along_trajectories(&mut found, take, &matched, skeleton, motion, configuration);
    found
        .into_iter()
        .map(|((from, to), frames)| Relabel {
            label: take.labels[from].clone(),
            marker: names[matched.iter().find(|&&(_, c)| c == to).expect("a matched column").0].clone(),
            columns: (from, to),
            frames: runs_of(frames),
            solved_again: false,
        })
        .collect()
}

/// Carries each relabelling from its frames into the frames beside them where the label's
/// point goes on along the same path ([`CARRY_SPEED`]), the marker it is stays lost and the
/// point stays over [`FAR_RESIDUAL`] from its label's solved place. There the solve's place for
/// the marker may not yet be within [`SWAP_NEAR`] (nimble's frames 975-977, the hand's other
/// marker gone too), but the point is the one taken for it a frame later.
fn carry_along_trajectories(
    found: &mut BTreeMap<(usize, usize), Vec<usize>>,
    take: &MarkerTake,
    matched: &[(usize, usize)],
    skeleton: &Skeleton,
    motion: &Motion,
    configuration: &[Vec<Influence>],
) {
    let (n, frames) = (take.labels.len(), take.frames.min(motion.frame_count()));
    let step = CARRY_SPEED / take.frame_rate.max(1.0) as f32;
    // Frames and columns a relabelling already uses (plain loops, as in `Moves::new`).
    let mut busy: BTreeSet<(usize, usize)> = BTreeSet::new();
    for (&(from, to), fs) in found.iter() {
        for &f in fs {
            busy.extend([(f, from), (f, to)]);
        }
    }
    for (&(from, to), run_frames) in found.iter_mut() {
        let Some(own) = matched.iter().find(|&&(_, c)| c == from).map(|&(m, _)| m) else { continue };
        let point = |f: usize| take.positions[f * n + from];
        let carries = |g: usize, beside: usize, busy: &BTreeSet<(usize, usize)>| {
            take.valid[g * n + from]
                && !take.valid[g * n + to]
                && !busy.contains(&(g, from))
                && !busy.contains(&(g, to))
                && point(g).distance(point(beside)) <= step
                && point(g).distance(skin(&configuration[own], &motion.world_transforms(skeleton, g))) > FAR_RESIDUAL
        };
        let mut all: BTreeSet<usize> = run_frames.iter().copied().collect();
        for f in run_frames.iter().copied() {
            let (mut before, mut after) = (f, f);
            while before > 0 && !all.contains(&(before - 1)) && carries(before - 1, before, &busy) {
                before -= 1;
                all.insert(before);
                busy.extend([(before, from), (before, to)]);
            }
            while after + 1 < frames && !all.contains(&(after + 1)) && carries(after + 1, after, &busy) {
                after += 1;
                all.insert(after);
                busy.extend([(after, from), (after, to)]);
            }
        }
        *run_frames = all.into_iter().collect();
    }
}

/// Moves every relabelled point of `take` to its marker's column (its residual and camera
/// mask with it), the label's column empty there: in place, as a long take's copy is
/// hundreds of megabytes, each move reading the take as it was. What the moves overwrote
/// comes back with [`Overwritten::restore`].
pub fn relabel_in_place(take: &mut MarkerTake, relabels: &[Relabel]) -> Overwritten {
    let n = take.labels.len();
    // Plain loops: valgrind took nested flat_maps' state for uninitialised.
    let mut cells = Vec::new();
    for r in relabels {
        let (from, to) = r.columns;
        for &(a, b) in &r.frames {
            for f in a..=b {
                cells.push((f * n + from, f * n + to));
            }
        }
    }
    let cell =
        |take: &MarkerTake, k: usize| (k, take.positions[k], take.valid[k], take.residuals[k], take.camera_masks[k]);
    // Each move's source first, then its destination: the sources are what the moves carry.
    let mut saved = Vec::with_capacity(2 * cells.len());
    for &(i, j) in &cells {
        saved.push(cell(take, i));
        saved.push(cell(take, j));
    }
    for (&(i, j), &(_, position, _, residual, mask)) in cells.iter().zip(saved.iter().step_by(2)) {
        take.positions[j] = position;
        take.valid[j] = true;
        take.residuals[j] = residual;
        take.camera_masks[j] = mask;
        take.valid[i] = false;
    }
    Overwritten(saved)
}

/// The cells [`relabel_in_place`] wrote, as they were.
#[must_use = "the take stays relabelled until restored"]
pub struct Overwritten(Vec<(usize, Vec3, bool, f32, u8)>);

impl Overwritten {
    /// Puts the take back as it was before [`relabel_in_place`].
    pub fn restore(self, take: &mut MarkerTake) {
        for (k, position, valid, residual, mask) in self.0 {
            take.positions[k] = position;
            take.valid[k] = valid;
            take.residuals[k] = residual;
            take.camera_masks[k] = mask;
        }
    }
}

/// The relabellings of a take as moves per frame: its points as solved, read without a copy
/// of the take (an hour-long one is hundreds of megabytes).
#[derive(Clone, Debug, Default)]
pub struct Moves(Vec<(usize, usize, usize)>);

impl Moves {
    /// The moves of `relabels`.
    pub fn new(relabels: &[Relabel]) -> Moves {
        // Plain loops: valgrind took the nested flat_map's state for uninitialised.
        let mut moves = Vec::new();
        for r in relabels {
            for &(a, b) in &r.frames {
                moves.extend((a..=b).map(|f| (f, r.columns.0, r.columns.1)));
            }
        }
        moves.sort_unstable();
        Moves(moves)
    }

    /// Column `c`'s point in frame `f` of `take` as solved: the point moved to it, none where
    /// its own moved away, else the capture's where it has one.
    pub fn point(&self, take: &MarkerTake, f: usize, c: usize) -> Option<Vec3> {
        let n = take.labels.len();
        if !self.0.is_empty() {
            let start = self.0.partition_point(|m| m.0 < f);
            for &(_, from, to) in self.0[start..].iter().take_while(|m| m.0 == f) {
                if from == c {
                    return None;
                }
                if to == c {
                    return Some(take.positions[f * n + from]);
                }
            }
        }
        take.valid[f * n + c].then(|| take.positions[f * n + c])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mocap_core::Joint;

    /// One joint standing still at the origin, four markers on it 0.5 m apart along X.
    fn solve() -> (Skeleton, Motion, Vec<Vec<Influence>>, Vec<String>) {
        let skeleton =
            Skeleton { joints: vec![Joint { name: "root".into(), parent: None, offset: Vec3::ZERO, end_site: None }] };
        let motion = Motion::rest(&skeleton, 100.0, 10);
        let configuration = (0..4)
            .map(|m| vec![Influence { joint: 0, weight: 1.0, offset: Vec3::new(0.5 * m as f32, 0.0, 0.0) }])
            .collect();
        (skeleton, motion, configuration, ["A", "B", "C", "D"].map(String::from).to_vec())
    }

    /// Every marker captured at its solved place in every frame.
    fn capture() -> MarkerTake {
        let mut take = MarkerTake::new(100.0, ["S:A", "S:B", "S:C", "S:D"].map(String::from).to_vec(), 10);
        for f in 0..10 {
            for m in 0..4 {
                take.positions[f * 4 + m] = Vec3::new(0.5 * m as f32, 0.0, 0.0);
                take.valid[f * 4 + m] = true;
            }
        }
        take
    }

    #[test]
    fn a_label_on_a_lost_markers_point_is_given_back_and_nothing_else_is() {
        let (skeleton, motion, configuration, names) = solve();
        let columns: Vec<Option<usize>> = (0..4).map(Some).collect();
        let mut take = capture();
        // Frames 3-6: B is lost and A's label sits on B's point (a centimetre off its place).
        for f in 3..=6 {
            take.valid[f * 4 + 1] = false;
            take.positions[f * 4] = Vec3::new(0.51, 0.0, 0.0);
        }
        // Frame 8: D lost, C shifted 20 cm: far from its place, near no lost marker's.
        take.valid[8 * 4 + 3] = false;
        take.positions[8 * 4 + 2] = Vec3::new(1.0, 0.2, 0.0);
        // Frame 9: D lost, C's point halfway between C's and D's places: far from C, but
        // not within 3 cm of D.
        take.valid[9 * 4 + 3] = false;
        take.positions[9 * 4 + 2] = Vec3::new(1.25, 0.0, 0.0);
        let found = find_relabels(&take, &columns, &names, &skeleton, &motion, &configuration);
        assert_eq!(
            found,
            vec![Relabel {
                label: "S:A".into(),
                marker: "B".into(),
                columns: (0, 1),
                frames: vec![(3, 6)],
                solved_again: false
            }]
        );
        assert_eq!(found[0].summary(), "S:A's point was B's in 4 frame(s) (from 0: 3-6): relabelled");
        // Four frames at 100 Hz: too brief to solve again for; at 30 Hz, long enough.
        assert!(!found[0].lasting(100.0) && found[0].lasting(30.0));
        let mut fixed = take.clone();
        let overwritten = relabel_in_place(&mut fixed, &found);
        let moves = Moves::new(&found);
        for f in 3..=6 {
            assert!(!fixed.valid[f * 4] && fixed.valid[f * 4 + 1]);
            assert_eq!(fixed.positions[f * 4 + 1], Vec3::new(0.51, 0.0, 0.0));
            assert_eq!((moves.point(&take, f, 0), moves.point(&take, f, 1)), (None, Some(Vec3::new(0.51, 0.0, 0.0))));
        }
        assert_eq!(fixed.valid[8 * 4 + 2..8 * 4 + 4], take.valid[8 * 4 + 2..8 * 4 + 4]);
        for (f, c) in (0..10).flat_map(|f| (0..4).map(move |c| (f, c))) {
            let cell = f * 4 + c;
            assert_eq!(
                moves.point(&take, f, c),
                fixed.valid[cell].then(|| fixed.positions[cell]),
                "frame {f}, column {c}"
            );
        }
        overwritten.restore(&mut fixed);
        assert_eq!(fixed, take, "restored as it was");

        // Two lost markers' places about as near the point: ambiguous, left as it is.
        let mut take = capture();
        let close = vec![
            vec![Influence { joint: 0, weight: 1.0, offset: Vec3::ZERO }],
            vec![Influence { joint: 0, weight: 1.0, offset: Vec3::new(0.5, 0.0, 0.0) }],
            vec![Influence { joint: 0, weight: 1.0, offset: Vec3::new(0.52, 0.0, 0.0) }],
            configuration[3].clone(),
        ];
        take.valid[1] = false;
        take.valid[2] = false;
        take.positions[0] = Vec3::new(0.51, 0.0, 0.0);
        assert!(find_relabels(&take, &columns, &names, &skeleton, &motion, &close).is_empty());
    }

    #[test]
    fn a_relabelling_follows_its_point_into_the_frames_where_the_solve_was_not_near_yet() {
        let (skeleton, motion, configuration, names) = solve();
        let columns: Vec<Option<usize>> = (0..4).map(Some).collect();
        let relabelled_frames = |first: Vec3| {
            let mut take = capture();
            // Frames 3-6: B lost, A's label on B's point, which in frame 3 is 4.5 cm from B's
            // solved place (beyond SWAP_NEAR), 2 cm from where it is a frame later.
            for (f, x) in [(3, 0.0), (4, 0.525), (5, 0.51), (6, 0.51)] {
                take.valid[f * 4 + 1] = false;
                take.positions[f * 4] = if f == 3 { first } else { Vec3::new(x, 0.0, 0.0) };
            }
            let found = find_relabels(&take, &columns, &names, &skeleton, &motion, &configuration);
            found.iter().map(|r| r.frames.clone()).collect::<Vec<_>>()
        };
        // 2 m/s along the path: followed back into frame 3.
        assert_eq!(relabelled_frames(Vec3::new(0.545, 0.0, 0.0)), [vec![(3, 6)]]);
        // 11 cm away a frame before (11 m/s): another point, left to its label.
        assert_eq!(relabelled_frames(Vec3::new(0.6, 0.08, 0.0)), [vec![(4, 6)]]);
    }
}
