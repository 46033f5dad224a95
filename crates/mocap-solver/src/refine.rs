/*!
Per-frame marker fit and per-take calibration, beyond the paper: each frame's decoded pose is moved by a few
Gauss-Newton steps towards the markers actually captured, with the take's decoded skeleton
and marker configuration held fixed. The network's pose is both the starting point and a
prior (a pull back towards it), so joints no marker constrains stay where the network put
them, unless the model's [`crate::pose_prior`] (how joints turn in the training motions) says
otherwise. Mislabelled, shifted and ghost markers are kept out by robust weights: a marker far
from its predicted place, measured against the frame's median residual, is ignored for that
iteration, and one moderately far counts less (Huber).

The take is calibrated first ([`fit_take`]): on a sample of at most a thousand of its
frames, rounds of a fit followed by a re-estimate of the skeleton's offsets and the markers'
offsets with the fitted poses held ([`calibrate_body`]) correct bone lengths and marker
placements the networks got only roughly right. Then every frame is fitted to the calibrated
body, starting again from the network's pose, then once more with a few iterations pulled
towards that fit. Starting the whole take's fit afresh, rather than carrying each frame
through every round, keeps it closer to the network where markers say little, and an
hour-long take pays for the rounds on its sample only.

The unknowns of a frame are a small rotation `w_a` of every joint in its own frame
(`local_a <- local_a * exp(w_a)`) and a translation of the root. Rotating joint `a` by
`w_a` turns everything below it about the joint's position `p_a` by the world-frame axis
`G_a w_a`, so a skinned point `x` moves by `(G_a w_a) x (x - p_a)`: its Jacobian block is
`-[x - p_a]_x G_a`, summed over the marker's skinning joints and their ancestors. The
normal equations are solved in the world-frame axes `G_a w_a` (the same problem, turned
per joint), where every block is a plain skew matrix ([`crate::normal_equations`]).
*/

use crate::normal_equations::{BlockPattern, BlockSystem, Coupling};
use crate::pose_prior::PosePrior;
use glam::{DMat3, DVec3, Mat3, Quat, Vec3};
use mocap_synth::markerset::{Influence, skin};
use nalgebra::{DMatrix, DVector};

mod hard;

/// How the per-frame fit runs.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Refinement {
    /// Gauss-Newton iterations per frame (0: no refinement).
    pub iterations: usize,
    /// Weight of the pull back to the network's pose in the fit of the whole take to the
    /// calibrated body: squared metres of marker error per squared radian of joint rotation.
    pub prior: f32,
    /// The same pull in the calibration rounds. Stronger there than in the final fit: the
    /// rounds' poses set which way each segment's frame drifts, and the network's poses hold
    /// it better than the markers alone, while the final fit gains from following the
    /// markers more closely. Chosen on the validation split.
    #[serde(default = "Refinement::default_calibration_prior")]
    pub calibration_prior: f32,
    /// Residuals up to this (or the frame's median residual, if larger) count fully;
    /// beyond, their weight falls off as `huber / residual`. Metres.
    pub huber: f32,
    /// A marker whose residual exceeds this (or three times the frame's median, if
    /// larger) is ignored for the iteration. Metres.
    pub cutoff: f32,
    /// Rounds of per-take calibration on the take's sample of frames, each a fit followed
    /// by a re-estimate of the skeleton and every marker's offsets from the fitted poses.
    pub calibration_rounds: usize,
    /// A marker further than this from its fitted place (metres) is left out of the
    /// calibration for that frame: a shifted or mislabelled marker would drag the body.
    #[serde(default = "Refinement::default_calibration_cutoff")]
    pub calibration_cutoff: f32,
    /// Gauss-Newton iterations of a second fit of the whole take to the calibrated body,
    /// pulled towards the first fit's poses rather than the network's (0: none). One: a
    /// second gains too little for what it costs.
    #[serde(default = "Refinement::default_polish_iterations")]
    pub polish_iterations: usize,
    /// At most this many frames, evenly spread, are the take's sample that [`fit_take`]
    /// calibrates on: a thousand poses pin a body down, and an hour-long take costs no more
    /// to calibrate than a minute-long one. Twelve rounds on a thousand frames cost less than
    /// three on three thousand and do better.
    #[serde(default = "Refinement::default_calibration_frames")]
    pub calibration_frames: usize,
    /// Weight of the model's [`crate::pose_prior::PosePrior`] (squared metres of marker
    /// error per unit of squared Mahalanobis distance; no effect on a model without one).
    /// Chosen on the validation split; 1e-4 and more drag poses towards the mean.
    #[serde(default = "Refinement::default_pose_prior")]
    pub pose_prior: f32,
    /// How many frames' worth the calibration holds each [`Anchor`] marker where the suit's
    /// anatomy puts it from its joints (0: not at all; see [`ANATOMICAL_ANCHOR_FRAMES`]).
    #[serde(default)]
    pub anchor_prior: f32,
    /// How far (metres) an anchored marker may sit from its anchor's place before it is
    /// held: a suit moves its markers that much from the set's places (the synthetic suits'
    /// [`reach`](mocap_synth::generate::SuitVariation::reach)), and the networks see where.
    /// Beyond it the network's body is out of its depth (135_02's knee 7 cm in front of its
    /// marker) and the marker is pulled back to that distance. 0: held at the place.
    #[serde(default)]
    pub anchor_slack: f32,
    /// Hold torso markers from where the limbs start too
    /// ([`mocap_synth::markerset::MarkerAnchor::limb_root`]): joints nearer a Vicon
    /// solve's, farther from the training bodies'.
    #[serde(default)]
    pub anchor_limb_roots: bool,
    /// How many frames' worth the calibration holds each left bone to its right twin's
    /// mirror image ([`MirrorPairs`]): bodies are near symmetric, and where a take's markers
    /// settle one side's bone and leave the other's free (a wrist bar sitting low on one hand),
    /// the free one follows its twin rather than the network's guess. 0: not at all.
    #[serde(default)]
    pub symmetry_prior: f32,
}

impl Refinement {
    /// No refinement: the network's poses as they are.
    pub const OFF: Refinement = Refinement {
        iterations: 0,
        prior: 0.0,
        calibration_prior: 0.0,
        huber: 0.0,
        cutoff: 0.0,
        calibration_rounds: 0,
        calibration_cutoff: 0.0,
        polish_iterations: 0,
        calibration_frames: 0,
        pose_prior: 0.0,
        anchor_prior: 0.0,
        anchor_slack: 0.0,
        anchor_limb_roots: false,
        symmetry_prior: 0.0,
    };

    /// The calibration `mocap solve --anatomical-calibration` asks for: every anchor
    /// held at its place, with no slack, torso markers from the limbs' roots too. Joints
    /// nearer a Vicon solve's on real takes, farther from the synthetic bodies'.
    pub fn held_at_anchors(self) -> Refinement {
        Refinement { anchor_prior: ANATOMICAL_ANCHOR_FRAMES, anchor_slack: 0.0, anchor_limb_roots: true, ..self }
    }

    /// The calibration `mocap solve --symmetric-bones` asks for: each left bone held near its
    /// right twin's mirror image, [`SYMMETRIC_BONES_FRAMES`] frames' worth.
    pub fn with_symmetric_bones(self) -> Refinement {
        Refinement { symmetry_prior: SYMMETRIC_BONES_FRAMES, ..self }
    }

    fn default_calibration_prior() -> f32 {
        Refinement::default().calibration_prior
    }

    fn default_calibration_cutoff() -> f32 {
        Refinement::default().calibration_cutoff
    }

    fn default_polish_iterations() -> usize {
        Refinement::default().polish_iterations
    }

    fn default_calibration_frames() -> usize {
        Refinement::default().calibration_frames
    }

    fn default_pose_prior() -> f32 {
        Refinement::default().pose_prior
    }
}

impl Default for Refinement {
    fn default() -> Refinement {
        Refinement {
            iterations: 3,
            prior: 6e-4,
            calibration_prior: 5e-3,
            huber: 0.01,
            cutoff: 0.1,
            calibration_rounds: 12,
            calibration_cutoff: 0.05,
            polish_iterations: 1,
            calibration_frames: 1000,
            pose_prior: 1e-5,
            anchor_prior: ANATOMICAL_ANCHOR_FRAMES,
            anchor_slack: mocap_synth::generate::SuitVariation::default().reach(),
            anchor_limb_roots: false,
            symmetry_prior: 0.0,
        }
    }
}

/// Where a marker sits from a joint, as a suit's anatomy has it (a knee marker on the
/// epicondyle, level with the knee and about 6 cm out): what tells the calibration where a
/// joint is and how long a bone is, where the markers alone leave a joint free to slide and
/// the marker offsets to follow it (the network's 50 mm too long shanks of CMU 135_02).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Anchor {
    /// The marker, in the configuration's order.
    pub marker: usize,
    /// The joint: the one the marker moves with, or a child of it.
    pub joint: usize,
    /// The marker from the joint, in the frame of the joint the marker moves with, metres,
    /// on the body the suit was measured on.
    pub offset: Vec3,
    /// The bone whose length the part of `offset` along it grows with (a joint and its rest
    /// offset on the measured body), as the synthetic suits grow it: a knee marker a thigh's
    /// length below the hip on every body, not HDM05's 377 mm. `None`: held as measured.
    pub scaled_by: Option<(usize, Vec3)>,
}

impl Anchor {
    /// Where the marker is held from the joint on a body whose rest offsets are `offsets`.
    fn target(&self, offsets: &[Vec3]) -> Vec3 {
        let Some((bone, measured)) = self.scaled_by else { return self.offset };
        let (Some(d), length) = (measured.try_normalize(), measured.length()) else { return self.offset };
        let along = self.offset.dot(d);
        self.offset + d * (along * (offsets[bone].length() / length - 1.0))
    }
}

/// The [`Refinement::symmetry_prior`] of [`Refinement::with_symmetric_bones`] (`mocap solve
/// --symmetric-bones`): a hundred frames' worth, a tenth of a take's calibration sample.
/// CMU 135_02's long bones then come within 5% of its Vicon skeleton's (the left forearm
/// from 11% short), but the synthetic validation splits of `cmu41`, OptiTrack and Motion
/// Analysis come out 0.1-0.2 mm worse (JPE) and HDM05 against Vicon 14.9 -> 15.2 mm: the
/// training bodies are as uneven as their sources, so it is not the default
/// (`bench/runs/2026-12-25-truth-and-twins.md`).
pub const SYMMETRIC_BONES_FRAMES: f32 = 100.0;

/// The [`Refinement::anchor_prior`] of the shipped recipe and of `mocap solve
/// --anatomical-calibration`: ten frames' worth, a hundredth of a take's calibration
/// sample, so a take's own markers still move what they see. Held at the anchors' places
/// it was neither the validation split's best weight (0) nor HDM05's (300); with the slack
/// the validation split is the same at 10 and 30 (`bench/runs/2026-12-24-anatomy.md`,
/// `2026-12-24-anchor-slack.md`).
pub const ANATOMICAL_ANCHOR_FRAMES: f32 = 10.0;

/// A marker's main influence (the heaviest) and its index: the joint it moves with.
pub(crate) fn main_influence(influences: &[Influence]) -> Option<(usize, &Influence)> {
    influences.iter().enumerate().max_by(|a, b| a.1.weight.total_cmp(&b.1.weight))
}

/// What a frame is fitted with: the take's skeleton and marker configuration.
pub struct Body<'a> {
    /// Parent of each joint (the root first, parents before children).
    pub parents: &'a [Option<usize>],
    /// Rest offsets from each joint's parent.
    pub offsets: &'a [Vec3],
    /// Each marker's skinning.
    pub configuration: &'a [Vec<Influence>],
    /// How the joints turn in the training motions, if the model has it.
    pub pose_prior: Option<&'a PosePrior>,
}

impl Body<'_> {
    /// Global rotation and position of every joint.
    pub fn world(&self, local: &[Quat], root: Vec3) -> Vec<(Quat, Vec3)> {
        let mut out: Vec<(Quat, Vec3)> = Vec::with_capacity(self.parents.len());
        for (k, parent) in self.parents.iter().enumerate() {
            out.push(match *parent {
                None => (local[k], root),
                Some(p) => (out[p].0 * local[k], out[p].1 + out[p].0 * self.offsets[k]),
            });
        }
        out
    }

    /// Each joint and its ancestors, the joint first.
    fn chains(&self) -> Vec<Vec<usize>> {
        (0..self.parents.len()).map(|k| std::iter::successors(Some(k), |&a| self.parents[a]).collect()).collect()
    }

    /// The sparsity of a frame's fit: joint blocks `0..j` and the root translation `j`,
    /// each marker coupling the joints that move it (`movers`, per marker) with the
    /// translation; eliminated leaves first (children come after their parents), the
    /// translation last.
    fn fit_pattern(&self, movers: &[MarkerJoints]) -> BlockPattern {
        let j = self.parents.len();
        let order: Vec<usize> = (0..j).rev().chain([j]).collect();
        BlockPattern::new(j + 1, &order, movers.iter().map(|m| m.joints.iter().copied().chain([j]).collect()))
    }
}

/// Fits every frame (`local`: frame-major joint rotations, `root`: one position per frame)
/// to the captured `markers` (frame-major in the configuration's order, `valid` where seen).
pub fn refine_take(
    body: &Body,
    local: &mut [Quat],
    root: &mut [Vec3],
    markers: &[Vec3],
    valid: &[bool],
    settings: &Refinement,
) {
    use rayon::prelude::*;
    if settings.iterations == 0 {
        return;
    }
    let (j, m) = (body.parents.len(), body.configuration.len());
    let (plans, pattern, pose_prior) = fit_parts(body, settings);
    let fit = FramePlan { plans: &plans, pattern: &pattern, pose_prior: &pose_prior };
    local.par_chunks_mut(j).zip(root.par_iter_mut()).enumerate().for_each(|(f, (local, root))| {
        let cells = f * m..(f + 1) * m;
        refine_frame(body, &fit, local, root, &markers[cells.clone()], &valid[cells], settings);
    });
}

/// What every frame's fit of a take shares, worked out once: per marker its unknowns, the
/// system's sparsity and the pose prior's terms (empty: none).
#[allow(clippy::type_complexity)]
fn fit_parts(body: &Body, settings: &Refinement) -> (Vec<MarkerPlan>, BlockPattern, Vec<Option<(Quat, DMat3)>>) {
    let j = body.parents.len();
    let chains = body.chains();
    let movers: Vec<MarkerJoints> = body.configuration.iter().map(|c| MarkerJoints::new(c, &chains)).collect();
    let pattern = body.fit_pattern(&movers);
    let plans: Vec<MarkerPlan> = movers.into_iter().map(|m| MarkerPlan::new(m, &pattern, j)).collect();
    let pose_prior = match body.pose_prior {
        Some(prior) if settings.pose_prior > 0.0 && prior.joints.len() == j => prior.terms(),
        _ => Vec::new(),
    };
    (plans, pattern, pose_prior)
}

/// At most a given number of a take's frames, evenly spread, with their poses and markers
/// (frame-major, as [`refine_take`] takes them): what a calibration or a placement works on.
pub struct TakeSample {
    /// Local joint rotations.
    pub local: Vec<Quat>,
    /// Root positions.
    pub root: Vec<Vec3>,
    /// Captured markers.
    pub markers: Vec<Vec3>,
    /// Where each is seen.
    pub valid: Vec<bool>,
}

impl TakeSample {
    /// Every `ceil(frames / at_most)`-th frame of the take whose poses are `local` and
    /// `root` (one per frame) and markers `markers` and `valid`.
    pub fn of(local: &[Quat], root: &[Vec3], markers: &[Vec3], valid: &[bool], at_most: usize) -> TakeSample {
        let frames = root.len();
        let (j, m) = (local.len() / frames.max(1), markers.len() / frames.max(1));
        let sample: Vec<usize> = (0..frames).step_by(frames.div_ceil(at_most.max(1)).max(1)).collect();
        let rows = |f: usize, width: usize| f * width..(f + 1) * width;
        TakeSample {
            local: sample.iter().flat_map(|&f| local[rows(f, j)].iter().copied()).collect(),
            root: sample.iter().map(|&f| root[f]).collect(),
            markers: sample.iter().flat_map(|&f| markers[rows(f, m)].iter().copied()).collect(),
            valid: sample.iter().flat_map(|&f| valid[rows(f, m)].iter().copied()).collect(),
        }
    }
}

/// Calibrates the take's body (`offsets` from each joint's parent and the marker
/// `configuration`, starting from the network's) on a sample of its frames, then fits
/// every frame to the calibrated body (`local` and `root` hold the network's poses and
/// receive the fitted ones; `pose_prior` the model's, if any; `placed`, per marker, whether
/// its configuration places it or only names its segment; other arguments as
/// [`refine_take`]'s). The first rounds re-place markers from the take ([`place_markers`]).
/// Returns the calibrated body.
#[allow(clippy::too_many_arguments)]
pub fn fit_take(
    parents: &[Option<usize>],
    pose_prior: Option<&PosePrior>,
    mut offsets: Vec<Vec3>,
    mut configuration: Vec<Vec<Influence>>,
    local: &mut [Quat],
    root: &mut [Vec3],
    markers: &[Vec3],
    valid: &[bool],
    placed: &[bool],
    anchors: &[Anchor],
    mirrored: &MirrorPairs,
    settings: &Refinement,
) -> (Vec<Vec3>, Vec<Vec<Influence>>) {
    if settings.iterations == 0 {
        return (offsets, configuration);
    }
    let m = configuration.len();
    if settings.calibration_rounds > 0 {
        let TakeSample { local: mut sample_local, root: mut sample_root, markers: sample_markers, valid: sample_valid } =
            TakeSample::of(local, root, markers, valid, settings.calibration_frames);
        let rounds = Refinement { prior: settings.calibration_prior, ..*settings };
        let mut placed = placed.to_vec();
        for round in 0..settings.calibration_rounds {
            let body = Body { parents, offsets: &offsets, configuration: &configuration, pose_prior };
            // Markers known only by their segment sit out the first fit: they have no place yet.
            let fitted: Vec<bool> = sample_valid.iter().enumerate().map(|(c, &v)| v && placed[c % m]).collect();
            refine_take(&body, &mut sample_local, &mut sample_root, &sample_markers, &fitted, &rounds);
            if round < PLACEMENT_ROUNDS {
                configuration = place_markers(
                    &body,
                    &sample_local,
                    &sample_root,
                    &sample_markers,
                    &sample_valid,
                    &placed,
                    settings.calibration_cutoff,
                );
                placed.iter_mut().for_each(|p| *p = true);
            }
            let body = Body { parents, offsets: &offsets, configuration: &configuration, pose_prior };
            (offsets, configuration) = calibrate_body(
                &body,
                &sample_local,
                &sample_root,
                &sample_markers,
                &sample_valid,
                anchors,
                mirrored,
                settings,
            );
        }
    }
    let body = Body { parents, offsets: &offsets, configuration: &configuration, pose_prior };
    refine_take(&body, local, root, markers, valid, settings);
    if settings.polish_iterations > 0 {
        let polish = Refinement { iterations: settings.polish_iterations, ..*settings };
        refine_take(&body, local, root, markers, valid, &polish);
    }
    hard::resolve_hard_frames(&body, local, root, markers, valid, settings);
    carry_into_unseen_frames(local, root, valid);
    (offsets, configuration)
}

/// Frames where the capture has no marker at all get their pose from the frames beside them:
/// turned and moved evenly from the last seen frame to the next (slerp, lerp), or held from
/// the nearest one at the take's ends. The networks' pose there is a guess from nothing (the
/// last 24 frames of `c3dorg_s11_evart`, markerless, flailed), and an animator would rather
/// see the body carried through the dropout. `local` holds `local.len() / root.len()` joints
/// a frame, `valid` as many cells a frame as the take has markers.
fn carry_into_unseen_frames(local: &mut [Quat], root: &mut [Vec3], valid: &[bool]) {
    let frames = root.len();
    if frames == 0 {
        return;
    }
    let (j, m) = (local.len() / frames, valid.len() / frames);
    let seen: Vec<bool> = (0..frames).map(|f| valid[f * m..(f + 1) * m].contains(&true)).collect();
    let mut f = 0;
    while f < frames {
        if seen[f] {
            f += 1;
            continue;
        }
        let end = (f..frames).find(|&g| seen[g]).unwrap_or(frames);
        let (before, after) = (f.checked_sub(1), (end < frames).then_some(end));
        for g in f..end {
            match (before, after) {
                (Some(a), Some(b)) => {
                    let t = (g - a) as f32 / (b - a) as f32;
                    for k in 0..j {
                        local[g * j + k] = local[a * j + k].slerp(local[b * j + k], t);
                    }
                    root[g] = root[a].lerp(root[b], t);
                }
                (Some(held), None) | (None, Some(held)) => {
                    local.copy_within(held * j..(held + 1) * j, g * j);
                    root[g] = root[held];
                }
                (None, None) => return,
            }
        }
        f = end;
    }
}

/// A marker further than its cutoff from where the body puts it is re-placed when its spread
/// on its segment (the median distance of its places in the segment's frame from their
/// median) is under this share of that distance: it is steady where it sits, not a mislabel
/// or a ghost.
const PLACE_STEADY: f32 = 0.5;

/// Frames a marker must be seen in to be placed from the take.
const PLACE_MIN_FRAMES: usize = 10;

/// Places markers on their segments from the take: for each marker not `placed` (known
/// only by its segment), and each placed one that sits steadily far from where the body
/// puts it (its median distance beyond `cutoff`, steady by [`PLACE_STEADY`]: a suit placed
/// its own way), the median of its captured positions in the frame of the joint it moves
/// with becomes its offset there (one influence). Poses, markers and validity as
/// [`refine_take`]'s. A marker seen in fewer than [`PLACE_MIN_FRAMES`] frames keeps its
/// configuration.
///
/// The per-take fit passes its calibration cutoff: a marker within it the calibration
/// learns from and moves by itself; one beyond it the calibration never sees. (30 mm, the
/// first choice, moved markers the calibration would have placed better: 10.9 mm JPE on
/// the validation split against 10.7 mm with 50 mm, as without placing.)
pub fn place_markers(
    body: &Body,
    local: &[Quat],
    root: &[Vec3],
    markers: &[Vec3],
    valid: &[bool],
    placed: &[bool],
    cutoff: f32,
) -> Vec<Vec<Influence>> {
    use rayon::prelude::*;
    let (j, m) = (body.parents.len(), body.configuration.len());
    let world: Vec<Vec<(Quat, Vec3)>> =
        (0..root.len()).into_par_iter().map(|f| body.world(&local[f * j..(f + 1) * j], root[f])).collect();
    let median = |v: &mut Vec<f32>| {
        let k = v.len() / 2;
        *v.select_nth_unstable_by(k, f32::total_cmp).1
    };
    body.configuration
        .par_iter()
        .enumerate()
        .map(|(i, influences)| {
            let Some(joint) = main_influence(influences).map(|(_, c)| c.joint) else {
                return influences.clone();
            };
            let seen: Vec<usize> = (0..root.len()).filter(|&f| valid[f * m + i]).collect();
            if seen.len() < PLACE_MIN_FRAMES {
                return influences.clone();
            }
            let places: Vec<Vec3> = seen
                .iter()
                .map(|&f| {
                    let (rotation, position) = world[f][joint];
                    rotation.inverse() * (markers[f * m + i] - position)
                })
                .collect();
            let axis = |k: usize| median(&mut places.iter().map(|p| p[k]).collect());
            let centre = Vec3::new(axis(0), axis(1), axis(2));
            let spread = median(&mut places.iter().map(|p| p.distance(centre)).collect());
            let distance =
                median(&mut seen.iter().map(|&f| skin(influences, &world[f]).distance(markers[f * m + i])).collect());
            if !placed[i] || (distance > cutoff && spread < PLACE_STEADY * distance) {
                vec![Influence { joint, weight: 1.0, offset: centre }]
            } else {
                influences.clone()
            }
        })
        .collect()
}

/// How many frames' worth of evidence the current estimate counts for in a calibration:
/// enough to settle what the take cannot tell apart (a marker between two joints that
/// move together, a joint that never bends), too little to outweigh a take's worth of
/// frames.
const CALIBRATION_PRIOR_FRAMES: f64 = 30.0;

/// Calibration rounds that begin by re-placing markers ([`place_markers`]): the first
/// places them on the network's poses refitted, the second on poses the placed markers
/// helped fit.
const PLACEMENT_ROUNDS: usize = 2;

/// Frames per partial sum of a calibration.
const CALIBRATION_RUN: usize = 250;

/// Re-estimates the take's skeleton (every joint's offset from its parent) and marker
/// configuration (every marker's offsets) from the fitted poses of the frames given
/// (arguments as [`refine_take`]'s), holding the global joint rotations and the root
/// positions.
///
/// With those held, every skinned marker is linear in the unknowns: a joint sits at the
/// root plus its ancestors' offsets turned by their parents' rotations, and a marker at
/// `sum_k w_k (G_k o_k + p_k)`. So one linear least-squares problem over the frames where
/// each marker was seen within `settings.calibration_cutoff` of its fitted place, pulled towards the
/// current estimate, gives both.
///
/// The settings' anchors ([`Anchor`]) and twins ([`Refinement::symmetry_prior`] over
/// `mirrored`) add their pulls to the same problem.
///
/// Every offset is calibrated as a free vector. The synthetic bodies keep a one-child bone
/// along the rig's direction exactly, but holding the calibration to that direction made
/// the validation split's joint positions worse for no better orientations.
#[allow(clippy::too_many_arguments)]
pub fn calibrate_body(
    body: &Body,
    local: &[Quat],
    root: &[Vec3],
    markers: &[Vec3],
    valid: &[bool],
    anchors: &[Anchor],
    mirrored: &MirrorPairs,
    settings: &Refinement,
) -> (Vec<Vec3>, Vec<Vec<Influence>>) {
    use rayon::prelude::*;
    let (j, m) = (body.parents.len(), body.configuration.len());
    let chains = body.chains();
    // Unknown blocks of 3: the joints' offsets (the root's stays zero), then each marker's
    // influences in order.
    let first_influence: Vec<usize> = body
        .configuration
        .iter()
        .scan(j, |next, c| {
            let first = *next;
            *next += c.len();
            Some(first)
        })
        .collect();
    let unknowns = 3 * (j + body.configuration.iter().map(Vec::len).sum::<usize>());
    let frames: Vec<usize> = (0..root.len()).collect();
    let empty = || (DMatrix::<f64>::zeros(unknowns, unknowns), DVector::<f64>::zeros(unknowns));
    // Partial sums over fixed runs of frames, added in order: the same result however many
    // threads run (callers compare solves bit for bit across threads).
    let partial: Vec<(DMatrix<f64>, DVector<f64>)> = frames
        .par_chunks(CALIBRATION_RUN)
        .map(|run| {
            let (mut n, mut v) = empty();
            for &f in run {
                let world = body.world(&local[f * j..(f + 1) * j], root[f]);
                let mut blocks: Vec<(usize, Mat3)> = Vec::with_capacity(24);
                for (i, influences) in body.configuration.iter().enumerate() {
                    let (seen, observed) = (valid[f * m + i], markers[f * m + i]);
                    if !seen || skin(influences, &world).distance(observed) > settings.calibration_cutoff {
                        continue;
                    }
                    blocks.clear();
                    for (s, c) in influences.iter().enumerate() {
                        let rotation = Mat3::from_quat(world[c.joint].0) * c.weight;
                        blocks.push((first_influence[i] + s, rotation));
                        for &a in &chains[c.joint] {
                            // The root's offset stays zero.
                            let Some(parent) = body.parents[a] else { continue };
                            let turn = Mat3::from_quat(world[parent].0) * c.weight;
                            match blocks.iter_mut().find(|(b, _)| *b == a) {
                                Some((_, t)) => *t += turn,
                                None => blocks.push((a, turn)),
                            }
                        }
                    }
                    // Weights sum to one: the root position moves every marker as a whole.
                    let target = observed - root[f];
                    accumulate_dense(&mut n, &mut v, &blocks, target);
                }
            }
            (n, v)
        })
        .collect();
    let (mut n, mut v) = partial.into_iter().fold(empty(), |(na, va), (nb, vb)| (na + nb, va + vb));
    let current: Vec<Vec3> = body
        .offsets
        .iter()
        .copied()
        .chain(body.configuration.iter().flat_map(|c| c.iter().map(|i| i.offset)))
        .collect();
    for (b, value) in current.iter().enumerate() {
        for row in 0..3 {
            n[(3 * b + row, 3 * b + row)] += CALIBRATION_PRIOR_FRAMES;
            v[3 * b + row] += CALIBRATION_PRIOR_FRAMES * f64::from(value[row]);
        }
    }
    if settings.anchor_prior > 0.0 {
        let (weight, slack) = (f64::from(settings.anchor_prior), f64::from(settings.anchor_slack));
        add_anchors(&mut n, &mut v, body, &first_influence, anchors, weight, slack);
    }
    if settings.symmetry_prior > 0.0 {
        mirrored.hold(&mut n, f64::from(settings.symmetry_prior));
    }
    let Some(cholesky) = n.cholesky() else { return (body.offsets.to_vec(), body.configuration.to_vec()) };
    let solved = cholesky.solve(&v);
    let block = |b: usize| Vec3::new(solved[3 * b] as f32, solved[3 * b + 1] as f32, solved[3 * b + 2] as f32);
    let mut offsets: Vec<Vec3> = (0..j).map(block).collect();
    offsets[0] = Vec3::ZERO;
    let configuration = body
        .configuration
        .iter()
        .zip(&first_influence)
        .map(|(c, &first)| c.iter().enumerate().map(|(s, i)| Influence { offset: block(first + s), ..*i }).collect())
        .collect();
    (offsets, configuration)
}

/// The skeleton's left and right twins (`left_knee`, `right_knee`), as joint index pairs.
/// Rest offsets are world-aligned in a T-pose with the subject's left at +X, so a twin's
/// offset mirrors the other's across `x = 0`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MirrorPairs(Vec<(usize, usize)>);

impl MirrorPairs {
    /// The pairs of `joints` named `left_*` and `right_*`.
    pub fn by_name(joints: &[String]) -> MirrorPairs {
        let index = |name: &str| joints.iter().position(|j| j == name);
        MirrorPairs(
            joints
                .iter()
                .enumerate()
                .filter_map(|(left, name)| Some((left, index(&format!("right_{}", name.strip_prefix("left_")?))?)))
                .collect(),
        )
    }

    /// Adds `weight * |o_left - X o_right|^2` (`X = diag(-1, 1, 1)`) for every pair to a
    /// calibration's normal equations, whose first blocks are the joints' offsets.
    fn hold(&self, n: &mut DMatrix<f64>, weight: f64) {
        for &(a, b) in &self.0 {
            for (r, mirror) in [-1.0, 1.0, 1.0].into_iter().enumerate() {
                let (a, b) = (3 * a + r, 3 * b + r);
                n[(a, a)] += weight;
                n[(b, b)] += weight;
                n[(a, b)] -= weight * mirror;
                n[(b, a)] -= weight * mirror;
            }
        }
    }
}

/// Pulls each anchored marker's place from its joint to within `slack` of the anchor's,
/// `weight` frames' worth. A marker moving with the joint's parent (an ankle marker on the
/// shank) is measured from the joint's offset; one moving with the joint itself, from the
/// joint. An anchor whose marker the take's configuration moves with another joint is left
/// out.
fn add_anchors(
    n: &mut DMatrix<f64>,
    v: &mut DVector<f64>,
    body: &Body,
    first_influence: &[usize],
    anchors: &[Anchor],
    weight: f64,
    slack: f64,
) {
    for anchor in anchors {
        let influences = &body.configuration[anchor.marker];
        let Some((s, carrier)) = main_influence(influences).map(|(s, c)| (s, c.joint)) else { continue };
        let marker_block = first_influence[anchor.marker] + s;
        // (block, sign) pairs whose sum is the marker's place from the joint, and that place
        // on this round's body.
        let marker = influences[s].offset.as_dvec3();
        let (terms, current): (Vec<(usize, f64)>, DVec3) = if body.parents[anchor.joint] == Some(carrier) {
            (vec![(marker_block, 1.0), (anchor.joint, -1.0)], marker - body.offsets[anchor.joint].as_dvec3())
        } else if carrier == anchor.joint {
            (vec![(marker_block, 1.0)], marker)
        } else {
            continue;
        };
        // Within the slack the marker is free; beyond, pulled back to the slack's edge (the
        // nearest place it may be).
        let target = anchor.target(body.offsets).as_dvec3();
        let off = current - target;
        if off.length() <= slack {
            continue;
        }
        let target = target + off * (slack / off.length());
        for &(a, sa) in &terms {
            for r in 0..3 {
                v[3 * a + r] += weight * sa * target[r];
                for &(b, sb) in &terms {
                    n[(3 * a + r, 3 * b + r)] += weight * sa * sb;
                }
            }
        }
    }
}

/// Adds one observation's normal equations to the calibration's dense system, unit
/// weight: `blocks` are the non-zero 3x3 blocks of its Jacobian (unknown block, matrix),
/// `r` its target. Only the lower triangle of `h` is written: the Cholesky factorisation
/// reads no more.
fn accumulate_dense(h: &mut DMatrix<f64>, g: &mut DVector<f64>, blocks: &[(usize, Mat3)], r: Vec3) {
    for &(a, ma) in blocks {
        let ta = ma.transpose();
        let ga = (ta * r).as_dvec3();
        let mut rows = g.fixed_rows_mut::<3>(3 * a);
        rows += nalgebra::Vector3::new(ga.x, ga.y, ga.z);
        for &(b, mb) in blocks.iter().filter(|(b, _)| *b <= a) {
            let hab = (ta * mb).as_dmat3();
            let mut view = h.fixed_view_mut::<3, 3>(3 * a, 3 * b);
            view += nalgebra::Matrix3::from_column_slice(&hab.to_cols_array());
        }
    }
}

/// The joints that move one marker: its influences' chains, united.
struct MarkerJoints {
    joints: Vec<usize>,
    /// Per influence, the indices into `joints` of its chain.
    chains: Vec<Vec<usize>>,
}

impl MarkerJoints {
    fn new(influences: &[Influence], chains: &[Vec<usize>]) -> MarkerJoints {
        let mut joints: Vec<usize> = Vec::new();
        let chains = influences
            .iter()
            .map(|influence| {
                chains[influence.joint]
                    .iter()
                    .map(|&a| {
                        joints.iter().position(|&b| b == a).unwrap_or_else(|| {
                            joints.push(a);
                            joints.len() - 1
                        })
                    })
                    .collect()
            })
            .collect();
        MarkerJoints { joints, chains }
    }
}

/// Which unknowns one marker's observation touches, and where their blocks are stored:
/// worked out once per take, used every iteration of every frame.
struct MarkerPlan {
    /// The joints that move the marker, with each influence's chain.
    movers: MarkerJoints,
    /// The root translation's unknown block, and its own block of `H`.
    translation_block: usize,
    translation: Coupling,
    /// Per joint, its block with the translation.
    with_translation: Vec<Coupling>,
    /// Per pair of joints `(x, y)`, `y <= x`, row by row: their block.
    pairs: Vec<Coupling>,
}

impl MarkerPlan {
    fn new(movers: MarkerJoints, pattern: &BlockPattern, translation: usize) -> MarkerPlan {
        // `fit_pattern` couples every pair of these joints and the translation.
        let coupled =
            |a: usize, b: usize| pattern.coupling(a, b).expect("the fit's pattern couples a marker's unknowns");
        let joints = &movers.joints;
        let pairs = (0..joints.len()).flat_map(|x| (0..=x).map(move |y| (joints[x], joints[y])));
        MarkerPlan {
            translation_block: translation,
            translation: coupled(translation, translation),
            with_translation: joints.iter().map(|&a| coupled(a, translation)).collect(),
            pairs: pairs.map(|(a, b)| coupled(a, b)).collect(),
            movers,
        }
    }
}

/// What every frame's fit of a take shares.
struct FramePlan<'a> {
    /// Per marker, its unknowns.
    plans: &'a [MarkerPlan],
    pattern: &'a BlockPattern,
    /// Per joint, the pose prior's inverse mean and precision (empty: no prior).
    pose_prior: &'a [Option<(Quat, DMat3)>],
}

/// One frame's fit; see the module documentation.
fn refine_frame(
    body: &Body,
    fit: &FramePlan,
    local: &mut [Quat],
    root: &mut Vec3,
    observed: &[Vec3],
    valid: &[bool],
    settings: &Refinement,
) {
    let j = local.len();
    let network = local.to_vec();
    // A marker's Jacobian: `skew(u_a)` per joint `a` above it (see `add_marker`).
    let mut axes: Vec<DVec3> = Vec::with_capacity(24);
    let mut residuals: Vec<(usize, Vec3, f32)> = Vec::with_capacity(observed.len());
    for _ in 0..settings.iterations {
        let world = body.world(local, *root);
        residuals.clear();
        for (i, influences) in body.configuration.iter().enumerate() {
            if valid[i] {
                let r = skin(influences, &world) - observed[i];
                residuals.push((i, r, r.length()));
            }
        }
        if residuals.len() < 3 {
            return;
        }
        let mut lengths: Vec<f32> = residuals.iter().map(|r| r.2).collect();
        let median = *lengths.select_nth_unstable_by(residuals.len() / 2, f32::total_cmp).1;
        let cutoff = settings.cutoff.max(3.0 * median);
        let huber = settings.huber.max(median);

        // Unknowns: each joint's rotation as a world-frame axis `G_a w_a` (then turned back
        // into its own frame), and the root translation `j`.
        let mut system = BlockSystem::new(fit.pattern);
        for &(i, r, length) in &residuals {
            if length > cutoff {
                continue;
            }
            let weight = f64::from(if length <= huber { 1.0 } else { huber / length });
            let plan = &fit.plans[i];
            axes.clear();
            axes.resize(plan.movers.joints.len(), DVec3::ZERO);
            for (influence, chain) in body.configuration[i].iter().zip(&plan.movers.chains) {
                let (rotation, position) = world[influence.joint];
                let x = rotation * influence.offset + position;
                for &k in chain {
                    axes[k] += ((world[plan.movers.joints[k]].1 - x) * influence.weight).as_dvec3();
                }
            }
            add_marker(&mut system, plan, &axes, r.as_dvec3(), weight);
        }
        // The prior: each joint's rotation away from the network's, as a rotation vector
        // (isotropic, so the same in world axes).
        let prior = f64::from(settings.prior);
        for (a, (start, now)) in network.iter().zip(local.iter()).enumerate() {
            let away = world[a].0 * (start.inverse() * *now).to_scaled_axis();
            system.add_diagonal(a, [prior; 3]);
            system.add_rhs(a, (away.as_dvec3() * prior).to_array());
        }
        // The pose prior, `weight vᵀ P v / 2` with `v = log(mean⁻¹ local)`: a turn `w` of the
        // joint in its own frame moves `v` by about `w`, so in world axes `u = G w` the block is
        // `weight G P Gᵀ` and the gradient `weight G P v`.
        let weight = f64::from(settings.pose_prior);
        for (a, term) in fit.pose_prior.iter().enumerate() {
            let Some((inverse_mean, precision)) = term else { continue };
            let v = crate::pose_prior::log_f32(*inverse_mean * local[a]).as_dvec3();
            let g = DMat3::from_quat(world[a].0.as_dquat());
            let block = g * *precision * g.transpose() * weight;
            let rows: [[f64; 3]; 3] = std::array::from_fn(|r| block.row(r).to_array());
            system.add_coupled(fit.pattern.coupling(a, a).expect("a joint's own block"), &rows);
            system.add_rhs(a, (g * (*precision * v) * weight).to_array());
        }
        // A little damping keeps a root with no usable marker (or a joint at a singular
        // pose) from an unbounded step.
        for a in 0..=j {
            system.add_diagonal(a, [1e-6; 3]);
        }
        // The system is H x = g with g the gradient; the Gauss-Newton step is -x.
        let Some(x) = system.solve() else { return };
        let step = |a: usize| -Vec3::new(x[a][0] as f32, x[a][1] as f32, x[a][2] as f32);
        for (a, rotation) in local.iter_mut().enumerate() {
            let turn = world[a].0.inverse() * step(a);
            *rotation = (*rotation * Quat::from_scaled_axis(turn)).normalize();
        }
        *root += step(j);
    }
}

/// Adds one marker's normal equations. Turning joint `a` about the world axis `ω` moves a
/// skinned point `x` by `ω × (x - p_a)`: the block is `skew(u_a)` with `u_a` the
/// weight-summed `p_a - x` of the marker's influences below `a` (`axes`, in the order of
/// the plan's joints), and the translation's is the identity. Blocks of skew matrices
/// multiply in closed form, `skew(u)ᵀ skew(v) = (u·v) I - v uᵀ`, a fraction of a general
/// 3x3 product.
fn add_marker(system: &mut BlockSystem, plan: &MarkerPlan, axes: &[DVec3], r: DVec3, weight: f64) {
    let skew_rows = |u: DVec3| [[0.0, -u.z, u.y], [u.z, 0.0, -u.x], [-u.y, u.x, 0.0]];
    system.add_rhs(plan.translation_block, (r * weight).to_array());
    system.add_coupled(plan.translation, &[[weight, 0.0, 0.0], [0.0, weight, 0.0], [0.0, 0.0, weight]]);
    let mut pairs = plan.pairs.iter();
    for (x, (&a, &u)) in plan.movers.joints.iter().zip(axes).enumerate() {
        system.add_rhs(a, (r.cross(u) * weight).to_array());
        // skew(u)ᵀ I.
        system.add_coupled(plan.with_translation[x], &skew_rows(-u * weight));
        let uw = u * weight;
        for (&v, coupling) in axes[..=x].iter().zip(&mut pairs) {
            let dot = uw.dot(v);
            let block: [[f64; 3]; 3] =
                std::array::from_fn(|p| std::array::from_fn(|q| if p == q { dot } else { 0.0 } - v[p] * uw[q]));
            system.add_coupled(*coupling, &block);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_without_markers_are_carried_from_the_frames_beside_them() {
        // Six frames of two joints and two markers: seen in frames 1 and 4 only.
        let turn = |a: f32| [Quat::from_rotation_z(a), Quat::from_rotation_x(-a)];
        let mut local: Vec<Quat> = (0..6).flat_map(|f| turn(0.1 * f as f32 + 2.0 * (f % 2) as f32)).collect();
        let mut root: Vec<Vec3> = (0..6).map(|f| Vec3::new(f as f32, 0.0, 9.0 * (f % 2) as f32)).collect();
        let seen = |f: usize| f == 1 || f == 4;
        let valid: Vec<bool> = (0..6).flat_map(|f| [seen(f), false]).collect();
        let (kept_local, kept_root) = (local.clone(), root.clone());
        carry_into_unseen_frames(&mut local, &mut root, &valid);
        for f in [1, 4] {
            assert_eq!((&local[2 * f..2 * f + 2], root[f]), (&kept_local[2 * f..2 * f + 2], kept_root[f]));
        }
        // Before the first seen frame and after the last: held.
        assert_eq!((&local[0..2], root[0]), (&kept_local[2..4], kept_root[1]));
        assert_eq!((&local[10..12], root[5]), (&kept_local[8..10], kept_root[4]));
        // Between: a third and two thirds of the way.
        for (f, t) in [(2, 1.0 / 3.0), (3, 2.0 / 3.0)] {
            assert!(root[f].distance(kept_root[1].lerp(kept_root[4], t)) < 1e-6, "{f}: {}", root[f]);
            for k in 0..2 {
                let want = kept_local[2 + k].slerp(kept_local[8 + k], t);
                assert!(local[2 * f + k].abs_diff_eq(want, 1e-6), "frame {f} joint {k}");
            }
        }
        // A take with no marker at all is left as it is.
        let (mut l, mut r) = (kept_local.clone(), kept_root.clone());
        carry_into_unseen_frames(&mut l, &mut r, &[false; 12]);
        assert_eq!((l, r), (kept_local, kept_root));
    }

    /// A three-joint chain with three markers per joint.
    fn chain() -> (Vec<Option<usize>>, Vec<Vec3>, Vec<Vec<Influence>>) {
        let parents = vec![None, Some(0), Some(1)];
        let offsets = vec![Vec3::ZERO, Vec3::new(0.0, 0.0, 0.4), Vec3::new(0.0, 0.0, 0.4)];
        let around = [Vec3::new(0.05, 0.0, 0.1), Vec3::new(0.0, -0.05, 0.2), Vec3::new(-0.05, 0.03, 0.3)];
        let configuration =
            (0..9).map(|k| vec![Influence { joint: k / 3, weight: 1.0, offset: around[k % 3] }]).collect();
        (parents, offsets, configuration)
    }

    #[test]
    fn a_perturbed_pose_is_pulled_back_onto_its_markers() {
        let (parents, offsets, configuration) = chain();
        let body = Body { parents: &parents, offsets: &offsets, configuration: &configuration, pose_prior: None };
        let truth = [Quat::from_rotation_x(0.3), Quat::from_rotation_y(0.5), Quat::from_rotation_z(-0.4)];
        let truth_root = Vec3::new(0.1, 0.2, 0.9);
        let world = body.world(&truth, truth_root);
        let mut observed: Vec<Vec3> = configuration.iter().map(|c| skin(c, &world)).collect();
        // A mislabelled marker, far away: ignored.
        observed[8] += Vec3::new(0.5, 0.0, 0.0);
        let valid = vec![true; 9];
        let mut local = vec![Quat::from_rotation_x(0.2), Quat::from_rotation_y(0.35), Quat::from_rotation_z(-0.2)];
        let mut root = [truth_root + Vec3::new(0.03, -0.02, 0.01)];
        let settings = Refinement { prior: 1e-8, ..Refinement::default() };
        refine_take(&body, &mut local, &mut root, &observed, &valid, &settings);
        let fitted = body.world(&local, root[0]);
        for (a, b) in fitted.iter().zip(&world) {
            assert!(a.1.distance(b.1) < 1e-3, "{:?} against {:?}", a.1, b.1);
        }
        assert!(local[2].angle_between(truth[2]) < 0.01);
    }

    /// `frames` varied poses of `body` (root at `Vec3::Z`) and its markers, frame-major.
    fn varied_take(body: &Body, frames: usize) -> (Vec<Quat>, Vec<Vec3>) {
        let mut local = Vec::with_capacity(frames * body.parents.len());
        let mut markers = Vec::with_capacity(frames * body.configuration.len());
        for f in 0..frames {
            let t = f as f32 * 0.37;
            let pose = [
                Quat::from_euler(glam::EulerRot::XYZ, t.sin() * 0.5, t.cos() * 0.3, t * 0.1),
                Quat::from_euler(glam::EulerRot::XYZ, (1.3 * t).sin(), 0.2, (0.7 * t).cos() * 0.8),
                Quat::from_euler(glam::EulerRot::XYZ, (0.9 * t).cos(), (1.7 * t).sin() * 0.6, 0.1),
            ];
            let world = body.world(&pose, Vec3::Z);
            markers.extend(body.configuration.iter().map(|c| skin(c, &world)));
            local.extend(pose);
        }
        (local, markers)
    }

    /// A body off by centimetres: bones 10% longer, every marker shifted.
    fn wrong_body(offsets: &[Vec3], configuration: &[Vec<Influence>]) -> (Vec<Vec3>, Vec<Vec<Influence>>) {
        let offsets = offsets.iter().map(|o| *o * 1.1).collect();
        let configuration = configuration
            .iter()
            .map(|c| c.iter().map(|i| Influence { offset: i.offset + Vec3::new(0.02, -0.01, 0.015), ..*i }).collect())
            .collect();
        (offsets, configuration)
    }

    #[test]
    fn calibration_recovers_bones_and_markers_from_true_poses() {
        let (parents, offsets, configuration) = chain();
        let body = Body { parents: &parents, offsets: &offsets, configuration: &configuration, pose_prior: None };
        // 600 varied poses of the true body, and its markers.
        let frames = 600;
        let (local, markers) = varied_take(&body, frames);
        let root = vec![Vec3::Z; frames];
        let valid = vec![true; markers.len()];
        let (wrong_offsets, wrong_configuration) = wrong_body(&offsets, &configuration);
        let wrong =
            Body { parents: &parents, offsets: &wrong_offsets, configuration: &wrong_configuration, pose_prior: None };
        // The wrong body puts the chain's last markers up to 8 cm off, beyond the default
        // cutoff (which assumes the poses were just fitted to the markers).
        let settings = Refinement { calibration_cutoff: 0.1, ..Refinement::default() };
        let (fitted_offsets, fitted_configuration) =
            calibrate_body(&wrong, &local, &root, &markers, &valid, &[], &MirrorPairs::default(), &settings);
        // From 40 mm (bones) and 27 mm (markers) off to a few millimetres: the pull towards
        // the starting estimate keeps some of its error where the take tells little.
        for (a, b) in fitted_offsets.iter().zip(&offsets) {
            assert!(a.distance(*b) < 8e-3, "bone {a:?} against {b:?}");
        }
        let worst = |c: &[Vec<Influence>]| {
            c.iter().zip(&configuration).map(|(a, b)| a[0].offset.distance(b[0].offset)).fold(0.0, f32::max)
        };
        let (before, after) = (worst(&wrong_configuration), worst(&fitted_configuration));
        assert!(after < 8e-3 && after < before / 4.0, "markers {before} m off before, {after} m after");
    }

    #[test]
    fn a_bone_its_markers_cannot_settle_follows_its_twin() {
        // Two arms out from a root, the left at +X: the left forearm carries markers, the
        // right none, so nothing but the symmetry tells the right forearm's length.
        let joints = ["pelvis", "left_shoulder", "left_elbow", "right_shoulder", "right_elbow"].map(String::from);
        let parents = vec![None, Some(0), Some(1), Some(0), Some(3)];
        let offsets = vec![Vec3::ZERO, Vec3::X * 0.2, Vec3::X * 0.3, Vec3::X * -0.2, Vec3::X * -0.3];
        let around = [Vec3::new(0.05, 0.02, 0.04), Vec3::new(0.1, -0.04, 0.0), Vec3::new(0.15, 0.0, -0.05)];
        let configuration: Vec<Vec<Influence>> = [1, 2, 3]
            .into_iter()
            .flat_map(|joint| {
                let side = if joint == 3 { -1.0 } else { 1.0 };
                around.map(|a| vec![Influence { joint, weight: 1.0, offset: a * Vec3::new(side, 1.0, 1.0) }])
            })
            .collect();
        let body = Body { parents: &parents, offsets: &offsets, configuration: &configuration, pose_prior: None };
        let frames = 300;
        let local: Vec<Quat> = (0..frames)
            .flat_map(|f| {
                let t = f as f32 * 0.37;
                (0..5).map(move |k| {
                    Quat::from_euler(glam::EulerRot::XYZ, (t + k as f32).sin() * 0.6, (0.7 * t).cos() * 0.4, 0.2)
                })
            })
            .collect();
        let root = vec![Vec3::Z; frames];
        let markers: Vec<Vec3> = (0..frames)
            .flat_map(|f| {
                let world = body.world(&local[f * 5..(f + 1) * 5], Vec3::Z);
                configuration.iter().map(|c| skin(c, &world)).collect::<Vec<_>>()
            })
            .collect();
        let valid = vec![true; markers.len()];
        // The right forearm starts 50 mm short.
        let mut short = offsets.clone();
        short[4] = Vec3::X * -0.25;
        let start = Body { offsets: &short, ..body };
        let mirrored = MirrorPairs::by_name(&joints);
        assert_eq!(mirrored, MirrorPairs(vec![(1, 3), (2, 4)]));
        let right_forearm = |symmetry_prior: f32| {
            let settings = Refinement { symmetry_prior, ..Refinement::default() };
            calibrate_body(&start, &local, &root, &markers, &valid, &[], &mirrored, &settings).0[4]
        };
        let (free, held) = (right_forearm(0.0), right_forearm(SYMMETRIC_BONES_FRAMES));
        assert!(free.distance(short[4]) < 1e-3, "with nothing to tell it, it stays: {free:?}");
        // Measured: 50 -> 18 mm from its twin's mirror image (the pull towards the starting
        // estimate holds the rest).
        assert!(held.distance(offsets[4]) < 0.025, "towards its twin's length: {held:?}");
    }

    #[test]
    fn an_anchor_places_a_joint_its_markers_cannot() {
        let (parents, offsets, configuration) = chain();
        let body = Body { parents: &parents, offsets: &offsets, configuration: &configuration, pose_prior: None };
        // The last joint never bends: its markers see the sum of its offset and theirs.
        let frames = 400;
        let (mut local, _) = varied_take(&body, frames);
        local.iter_mut().skip(2).step_by(3).for_each(|q| *q = Quat::IDENTITY);
        let markers: Vec<Vec3> = (0..frames)
            .flat_map(|f| {
                let world = body.world(&local[3 * f..3 * f + 3], Vec3::Z);
                configuration.iter().map(move |c| skin(c, &world)).collect::<Vec<_>>()
            })
            .collect();
        let (root, valid) = (vec![Vec3::Z; frames], vec![true; markers.len()]);
        let (wrong_offsets, wrong_configuration) = wrong_body(&offsets, &configuration);
        // Marker 6 moves with joint 2, 5 cm out from it.
        let anchors = [Anchor { marker: 6, joint: 2, offset: configuration[6][0].offset, scaled_by: None }];
        // As the take fit's rounds do: each calibration pulled towards the last one's body.
        let calibrated = |anchor_prior: f32, anchor_slack: f32| {
            let settings = Refinement { calibration_cutoff: 0.1, anchor_prior, anchor_slack, ..Refinement::default() };
            let (mut o, mut c) = (wrong_offsets.clone(), wrong_configuration.clone());
            for _ in 0..settings.calibration_rounds {
                let body = Body { parents: &parents, offsets: &o, configuration: &c, pose_prior: None };
                (o, c) = calibrate_body(
                    &body,
                    &local,
                    &root,
                    &markers,
                    &valid,
                    &anchors,
                    &MirrorPairs::default(),
                    &settings,
                );
            }
            o[2]
        };
        let (free, anchored) = (calibrated(0.0, 0.0), calibrated(ANATOMICAL_ANCHOR_FRAMES, 0.0));
        assert!(free.distance(offsets[2]) > 0.01, "without the anchor the joint stays off: {free:?}");
        // Ten frames' worth against the pull of four blocks towards the last round's body:
        // more than half the way in a take fit's twelve rounds.
        let (before, after) = (free.distance(offsets[2]), anchored.distance(offsets[2]));
        assert!(after < 0.5 * before, "the anchor moves it there: {before} m off free, {after} m anchored");
        // With slack the joint is pulled towards the slack's edge, never inside it.
        let slack = 0.5 * before;
        let loose = calibrated(ANATOMICAL_ANCHOR_FRAMES, slack).distance(offsets[2]);
        assert!(
            loose < before - 0.1 * slack && loose > 0.95 * slack,
            "{before} m off free, {loose} m with {slack} m slack"
        );
        assert_eq!(
            calibrated(ANATOMICAL_ANCHOR_FRAMES, 2.0 * before),
            free,
            "within the slack the anchor does nothing"
        );
    }

    #[test]
    fn a_take_fit_calibrates_its_body_and_fits_every_frame() {
        let (parents, offsets, configuration) = chain();
        let body = Body { parents: &parents, offsets: &offsets, configuration: &configuration, pose_prior: None };
        // Longer than the calibration sample, so the rounds see only every other frame.
        let frames = Refinement::default().calibration_frames + 500;
        let (truth, markers) = varied_take(&body, frames);
        let valid = vec![true; markers.len()];
        // The network's guess: a body centimetres off (and, below, poses a little off).
        let (wrong_offsets, wrong_configuration) = wrong_body(&offsets, &configuration);
        // The mean distance of a fitted marker from its capture, over every frame.
        let mean_miss = |settings: &Refinement| {
            let mut local: Vec<Quat> = truth.iter().map(|q| *q * Quat::from_rotation_y(0.05)).collect();
            let mut root = vec![Vec3::Z + Vec3::new(0.01, 0.0, -0.01); frames];
            let (o, c) = fit_take(
                &parents,
                None,
                wrong_offsets.clone(),
                wrong_configuration.clone(),
                &mut local,
                &mut root,
                &markers,
                &valid,
                &[true; 9],
                &[],
                &MirrorPairs::default(),
                settings,
            );
            let fitted = Body { parents: &parents, offsets: &o, configuration: &c, pose_prior: None };
            let mut sum = 0.0;
            for f in 0..frames {
                let world = fitted.world(&local[f * 3..(f + 1) * 3], root[f]);
                for i in 0..9 {
                    sum += skin(&c[i], &world).distance(markers[f * 9 + i]);
                }
            }
            sum / (frames * 9) as f32
        };
        // Every frame, sampled or not, lands closer to its markers with the calibrated body
        // (about 5 mm: the pull towards the start keeps some error where the chain cannot
        // tell a longer bone from a shifted marker) than with the wrong body (about 14 mm).
        let calibrated = mean_miss(&Refinement::default());
        let uncalibrated = mean_miss(&Refinement { calibration_rounds: 0, ..Refinement::default() });
        assert!(calibrated < 8e-3 && uncalibrated > 2.0 * calibrated, "{calibrated} m, uncalibrated {uncalibrated} m");
    }

    #[test]
    fn no_markers_leave_the_pose_alone() {
        let (parents, offsets, configuration) = chain();
        let body = Body { parents: &parents, offsets: &offsets, configuration: &configuration, pose_prior: None };
        let start = vec![Quat::from_rotation_x(0.2); 3];
        let mut local = start.clone();
        let mut root = [Vec3::ONE];
        refine_take(&body, &mut local, &mut root, &[Vec3::ZERO; 9], &[false; 9], &Refinement::default());
        assert_eq!(local, start);
        assert_eq!(root[0], Vec3::ONE);
    }

    #[test]
    fn the_pose_prior_settles_what_no_marker_sees() {
        // The last joint's markers are gone: it keeps the network's turn, unless the pose
        // prior (a tight one about x by 0.3 rad) says otherwise; the joint before it stays on
        // its markers either way.
        let (parents, offsets, configuration) = chain();
        let truth = vec![Quat::IDENTITY, Quat::from_rotation_x(0.1), Quat::from_rotation_x(0.3)];
        let world = Body { parents: &parents, offsets: &offsets, configuration: &configuration, pose_prior: None }
            .world(&truth, Vec3::ZERO);
        let observed: Vec<Vec3> = configuration.iter().map(|c| skin(c, &world)).collect();
        let valid: Vec<bool> = (0..9).map(|i| i < 6).collect();
        let tight = 0.02f32;
        let joint = |angle: f32| crate::pose_prior::JointPrior {
            mean: Quat::from_rotation_x(angle).to_array(),
            precision: [
                1.0 / (tight * tight),
                0.0,
                0.0,
                0.0,
                1.0 / (tight * tight),
                0.0,
                0.0,
                0.0,
                1.0 / (tight * tight),
            ],
        };
        let prior = PosePrior { joints: vec![None, Some(joint(0.1)), Some(joint(0.3))] };
        let fit = |pose_prior: Option<&PosePrior>| {
            let body = Body { parents: &parents, offsets: &offsets, configuration: &configuration, pose_prior };
            let mut local = vec![Quat::IDENTITY; 3];
            let mut root = [Vec3::ZERO];
            let settings = Refinement { prior: 1e-8, ..Refinement::default() };
            refine_take(&body, &mut local, &mut root, &observed, &valid, &settings);
            local
        };
        let (without, with) = (fit(None), fit(Some(&prior)));
        assert!(without[2].angle_between(Quat::IDENTITY) < 1e-3, "{:?}", without[2]);
        assert!(with[2].angle_between(truth[2]) < 0.01, "{:?}", with[2]);
        for local in [&without, &with] {
            assert!(local[1].angle_between(truth[1]) < 2e-3, "{:?}", local[1]);
        }
    }
}
