/*!
The synthetic data generator as a library call, independent of files: real motions in,
training takes ([`TakeRecord`]s) out, as the paper's synthetic data set is made (MoCap-Solver
section 4.1.1: many bodies, three marker configurations each, Holden's corruption).

# Pipeline
1. **Motions** ([`Synthesizer::prepare`]): a source motion is retargeted onto the rig
   through its joint map ([`crate::retarget::retarget`]; skipped for motions already on the
   rig), resampled to [`SynthConfig::frame_rate`] and cut to [`SynthConfig::max_frames`]. A
   motion whose head turns further against the chest than a neck can
   ([`HEAD_TURN_LIMIT_DEG`]) is refused: its source has the head markers back to front.
2. **Plan** ([`Synthesizer::plan`]): subjects and motions are assigned to splits, each
   subject gets a body, and every subject's suits are dealt motions (below).
3. **Takes** ([`Synthesizer::take`]), in parallel: the motion (mirrored left-right for a
   mirrored take, [`crate::retarget::mirror`]) is put on the subject's body, the suit's
   marker configuration is fitted to that body, linear blend skinning gives the clean
   markers ([`MarkerSet::markers_for_motion`]), and the corruption
   ([`crate::corruption`]) makes the raw markers from them. Nothing downstream sees the
   clean markers but as training targets: the record carries them beside the raw ones.
4. **Sink** ([`Synthesizer::generate`]): the records go to a callback in plan order.

# Bodies
A subject is a standing height, uniform in [`BodyVariation::height`] (1.50 to 1.95 m by
default: about the 1st to 99th percentile of adult stature, women and men together), and
a factor per bone, uniform in `1 ± `[`BodyVariation::segment`] (7%: adults' limb proportions
vary by a few per cent), shared by the two sides of a mirror pair (`left_knee` and
`right_knee`) so bodies stay symmetric. A take's skeleton is the retargeted source
skeleton (the source subject's proportions: five HDM05 actors of 1.75 to 1.98 m; for the
CMU BVH release, whose one 1.55 m Daz figure is not the performer, the rig template's, as
its map's `lengths` asks) with every bone offset multiplied by its
factor, then the whole skeleton scaled to the subject's height ([`stature`]), local
rotations unchanged. So a subject is equally tall in every take, and its proportions are
the source's, varied. The root's rest position and its translation in every frame scale by
the leg factor: the ratio of the root's rest height above the lowest joint after and
before, so feet stay on the floor and strides lengthen with the legs. The ranges are
uniform, not population frequencies: the solver should cover the adult range evenly.

# Suits
A suit is one marker configuration of a subject, [`SynthConfig::suits_per_subject`] of them
(3, as in the paper). The marker set describes markers on the body its offsets were
measured on ([`MarkerSet::measured_on`]: HDM05's for `cmu41`, the rig's template for the
others); for a take's body each offset is scaled like the bone it sits on: along the bone
leaving its joint (when the joint has exactly one child) by that bone's length ratio to the
measured body's, across it by the overall size ratio (of the two rest poses' spans).
Then the suit moves every marker, in the rest pose, by a random vector along the skin (perpendicular to the
marker's outward direction: its offset's component across the bone) of length uniform in
[`SuitVariation::offset`] (1 to 3 cm), and out along that direction by the suit's marker
radius (one per suit, uniform in [`SuitVariation::radius`]) minus the radius the set's
offsets were measured with ([`SuitVariation::set_radius`]): the offsets are to the
markers' centres. A marker skinned to several joints moves by the same rest-pose vector in
each joint's frame, so its skinned position moves by exactly that vector.

# Splits
Subjects (by id) and motions (by name, so a motion keeps its split when the library grows)
are assigned to train, validation and test by a hash of the seed and the id or name,
in the [`SplitFractions`]. A take of subject `s` and motion `m` exists only when `s` and `m`
are in the same split, which is the take's split: test subjects' bodies and suits and test
motions never occur in training, nor validation ones. Motions are split by file: takes of
one performance cut into several files, or a couple's two partners, may land in
different splits.

In each split the *variants* are its motions, and in training also their mirrored copies
([`SynthConfig::mirror`]). Each suit of each subject of the split performs
[`SynthConfig::motions_per_suit`] distinct variants (4 by default: about 1,300 frames per
marker configuration at 60 Hz, like the paper's 8 million frames over 5,100
configurations), dealt least-used first with seeded tie-breaks, so every variant is
used equally often (to within one) once there are enough subjects. Frames therefore grow
with [`SynthConfig::subjects`]: about `subjects × suits × motions_per_suit × (mean motion
length)`.

# Determinism
Everything random is a ChaCha8 stream keyed by a hash of the seed and what it is for: the
body by the subject, a suit by (subject, suit), a take's corruption by (subject, suit,
motion name, mirrored). Records reach the sink in plan order. The output is therefore a
function of the seed, the configuration and the motions (their names and order) alone,
whatever the number of threads.

# Frame rate
60 Hz by default. The sources (CMU, HDM05) are 120 Hz, so 60 Hz is an exact 2:1
decimation (no interpolation); the solver's 64-frame windows then span 1.07 s, about one
gait cycle, where at 120 Hz they would see half a step; and it halves the storage. Takes
at other rates can be brought to it with `Motion::resampled` and `MarkerTake::resampled`.

# Example
```
use mocap_core::{Motion, Quat};
use mocap_synth::generate::{SourceMotion, SynthConfig, Synthesizer};
use mocap_synth::markerset::MarkerSet;
use mocap_synth::rig::Rig;

let rig = Rig::body24();
let mut motion = Motion::rest(&rig.skeleton(), 120.0, 240);
let joints = motion.joint_count;
for (i, q) in motion.rotations.iter_mut().enumerate() {
    *q = Quat::from_rotation_x(0.002 * (i / joints) as f32); // every joint bends, up to 27°
}
let config = SynthConfig { subjects: 4, seed: 7, ..SynthConfig::default() };
let synth = Synthesizer::new(rig.clone(), MarkerSet::cmu41(), config).unwrap();
let source = SourceMotion { name: "wave".into(), skeleton: rig.skeleton(), motion, map: None };
let motions = vec![synth.prepare(&source).unwrap()];
assert_eq!(motions[0].motion.frame_count(), 120); // 2 s at 60 Hz
let plan = synth.plan(&motions).unwrap();
let mut takes = Vec::new();
let summary = synth.generate(&motions, &plan, |t| { takes.push(t); Ok::<_, std::io::Error>(()) }, |_| {}).unwrap();
assert_eq!(takes.len(), summary.train.takes + summary.validation.takes + summary.test.takes);
assert!(takes.iter().all(|t| t.frames() == 120 && t.clean.len() == 120 * 41));
```
*/

use crate::corruption::{CleanMarkers, Corrupted, CorruptionConfig, CorruptionError, Corruptor, neighbours_from_rest};
use crate::gaps::GapStatistics;
use crate::markerset::{MAX_INFLUENCES, MarkerSet, MarkerSetError};
use crate::retarget::{RetargetError, mirror, retarget};
use crate::rig::{BodyPart, JointMap, Rig};
use crate::shard::{NO_JOINT, ShardMeta, Split, TakeRecord};
use mocap_core::{Joint, Motion, Quat, Skeleton, Vec3};
use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rayon::prelude::*;
use serde::{Deserialize, Serialize, Serializer};
use std::collections::HashSet;
use std::error::Error;
use std::sync::mpsc;

/// Every setting of the generator. Missing fields of a serialised config take their
/// default; unknown fields are an error (a misspelt setting must not pass silently).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SynthConfig {
    /// Seed of every random choice. Default 0.
    pub seed: u64,
    /// Synthetic subjects (bodies), over all splits. Default 100.
    pub subjects: u32,
    /// Marker configurations per subject. Default 3, as the paper.
    pub suits_per_subject: u32,
    /// Distinct motion variants each suit performs. Default 4.
    pub motions_per_suit: u32,
    /// Frames per second of every take. Default 60 (see the [module docs](self)).
    pub frame_rate: f64,
    /// Longest take in frames at `frame_rate`: longer motions keep their first frames.
    /// Default none.
    pub max_frames: Option<u32>,
    /// Whether training also uses every training motion mirrored left-right. Default true.
    pub mirror: bool,
    /// Body size variation.
    pub body: BodyVariation,
    /// Marker placement variation between suits.
    pub suit: SuitVariation,
    /// Shares of subjects and motions in each split.
    pub splits: SplitFractions,
    /// The corruption that makes raw markers from clean ones.
    pub corruption: CorruptionConfig,
}

/// Body size variation between subjects (see the [module docs](self)).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BodyVariation {
    /// Range of the standing height ([`stature`]), metres, uniform. Default [1.50, 1.95].
    pub height: [f32; 2],
    /// Largest relative change of one bone's length against the source's proportions,
    /// uniform in `1 ± segment`, below 0.5. Default 0.07.
    pub segment: f32,
}

/// Marker placement variation between suits (see the [module docs](self)).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SuitVariation {
    /// Range of each marker's displacement along the skin, metres, uniform. Default
    /// [0.01, 0.03].
    pub offset: [f32; 2],
    /// Range of a suit's marker radius, metres, uniform. Default [0.007, 0.012] (14 to
    /// 24 mm markers).
    pub radius: [f32; 2],
    /// Marker radius the marker set's offsets were measured with, metres. Default 0.007
    /// (the 14 mm markers of a Vicon full-body suit).
    pub set_radius: f32,
}

impl SuitVariation {
    /// How far a suit can move a marker from the set's place: the longest displacement
    /// along the skin and the largest marker's extra radius (metres).
    pub fn reach(&self) -> f32 {
        self.offset[1] + (self.radius[1] - self.set_radius).max(0.0)
    }
}

/// Shares of subjects and motions in each split; non-negative, summing to 1.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SplitFractions {
    /// Training share. Default 0.8.
    pub train: f64,
    /// Validation share. Default 0.1.
    pub validation: f64,
    /// Test share. Default 0.1.
    pub test: f64,
}

impl Default for SynthConfig {
    fn default() -> SynthConfig {
        SynthConfig {
            seed: 0,
            subjects: 100,
            suits_per_subject: 3,
            motions_per_suit: 4,
            frame_rate: 60.0,
            max_frames: None,
            mirror: true,
            body: BodyVariation::default(),
            suit: SuitVariation::default(),
            splits: SplitFractions::default(),
            corruption: CorruptionConfig::default(),
        }
    }
}

impl Default for BodyVariation {
    fn default() -> BodyVariation {
        BodyVariation { height: [1.5, 1.95], segment: 0.07 }
    }
}

impl Default for SuitVariation {
    fn default() -> SuitVariation {
        SuitVariation { offset: [0.01, 0.03], radius: [0.007, 0.012], set_radius: 0.007 }
    }
}

impl Default for SplitFractions {
    fn default() -> SplitFractions {
        SplitFractions { train: 0.8, validation: 0.1, test: 0.1 }
    }
}

impl SynthConfig {
    /// Checks every setting's range, the corruption's included.
    pub fn validate(&self) -> Result<(), GenerateError> {
        let bad = |why: String| Err(GenerateError::Config(why));
        let range = |what: &str, [lo, hi]: [f32; 2], min: f32| {
            if lo.is_finite() && hi.is_finite() && lo >= min && lo <= hi {
                Ok(())
            } else {
                bad(format!("{what} range [{lo}, {hi}] is not an increasing range from {min}"))
            }
        };
        if self.subjects == 0 || self.suits_per_subject == 0 || self.motions_per_suit == 0 {
            return bad("subjects, suits per subject and motions per suit must be at least 1".into());
        }
        if !(self.frame_rate.is_finite() && self.frame_rate > 0.0) {
            return bad(format!("frame rate {} is not positive", self.frame_rate));
        }
        if self.max_frames == Some(0) {
            return bad("max_frames must be at least 1".into());
        }
        range("body height", self.body.height, f32::MIN_POSITIVE)?;
        if !(0.0..0.5).contains(&self.body.segment) {
            return bad(format!("body segment variation {} is not in [0, 0.5)", self.body.segment));
        }
        range("suit offset", self.suit.offset, 0.0)?;
        range("suit radius", self.suit.radius, 0.0)?;
        if !(self.suit.set_radius.is_finite() && self.suit.set_radius >= 0.0) {
            return bad(format!("set_radius {} is not a length", self.suit.set_radius));
        }
        let s = &self.splits;
        let shares = [s.train, s.validation, s.test];
        if shares.iter().any(|f| !(f.is_finite() && *f >= 0.0)) || (shares.iter().sum::<f64>() - 1.0).abs() > 1e-6 {
            return bad(format!(
                "split fractions {}, {}, {} must be non-negative and sum to 1",
                s.train, s.validation, s.test
            ));
        }
        self.corruption.validate()?;
        Ok(())
    }

    /// The split of a share drawn uniformly from [0, 1).
    fn split_of(&self, u: f64) -> Split {
        if u < self.splits.train {
            Split::Train
        } else if u < self.splits.train + self.splits.validation {
            Split::Validation
        } else {
            Split::Test
        }
    }
}

/// Why the generator could not run.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum GenerateError {
    /// A setting is out of range.
    #[error("synth config: {0}")]
    Config(String),
    /// The corruption settings are out of range or do not fit a take.
    #[error(transparent)]
    Corruption(#[from] CorruptionError),
    /// The marker set does not fit the rig.
    #[error(transparent)]
    MarkerSet(#[from] MarkerSetError),
    /// A motion could not be retargeted or mirrored.
    #[error("motion `{motion}`: {source}")]
    Retarget {
        /// The motion's name.
        motion: String,
        /// What went wrong.
        source: RetargetError,
    },
    /// The motions handed in do not fit together or the rig.
    #[error("{0}")]
    Input(String),
    /// The sink refused a record.
    #[error("writing a take: {0}")]
    Sink(Box<dyn Error + Send + Sync>),
}

/// A motion as read from a file: its skeleton and motion, and the joint map that puts it
/// on the rig.
#[derive(Clone, Debug)]
pub struct SourceMotion {
    /// Unique name (the CLI uses the path below the motions folder, without extension).
    pub name: String,
    /// The source skeleton.
    pub skeleton: Skeleton,
    /// Its motion.
    pub motion: Motion,
    /// How to retarget it; `None` when it is already a motion of the rig's skeleton.
    pub map: Option<JointMap>,
}

/// A motion ready for synthesis: on the rig (the source subject's proportions), at the
/// configured frame rate.
#[derive(Clone, Debug, PartialEq)]
pub struct PreparedMotion {
    /// Unique name.
    pub name: String,
    /// The retargeted skeleton: the rig's joints with the source's bone lengths.
    pub skeleton: Skeleton,
    /// Its motion, at [`SynthConfig::frame_rate`].
    pub motion: Motion,
}

/// A subject's body: how it reshapes a source skeleton (see the [module docs](self)).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Body {
    /// Standing height ([`stature`]), metres.
    pub height: f32,
    /// Per rig joint, the factor of its offset from its parent against the source's
    /// proportions (1 for the root, whose rest position scales by the leg factor instead).
    pub bones: Vec<f32>,
}

impl Body {
    /// The skeleton and motion of `rig`'s joints on this body: bone offsets (and end sites)
    /// multiplied by `bones[j]` and then all by the one scale that makes the [`stature`]
    /// `height`; local rotations kept; the root's rest position and translation scaled by
    /// the leg factor.
    pub fn apply(&self, skeleton: &Skeleton, motion: &Motion, rig: &Rig) -> (Skeleton, Motion) {
        let mut out = skeleton.clone();
        let scale_bones = |s: &mut Skeleton, f: &dyn Fn(usize) -> f32| {
            for (j, joint) in s.joints.iter_mut().enumerate().skip(1) {
                joint.offset *= f(j);
                joint.end_site = joint.end_site.map(|e| e * f(j));
            }
        };
        scale_bones(&mut out, &|j| self.bones[j]);
        let scale = self.height / stature(&out, rig);
        let scale = if scale.is_finite() && scale > 0.0 { scale } else { 1.0 };
        scale_bones(&mut out, &|_| scale);
        let leg = leg_height(&out) / leg_height(skeleton);
        let leg = if leg.is_finite() && leg > 0.0 { leg } else { scale };
        out.joints[0].offset *= leg;
        let n = out.len();
        let translations = motion
            .translations
            .iter()
            .enumerate()
            .map(|(i, &t)| if i % n == 0 { t * leg } else { out.joints[i % n].offset })
            .collect();
        let motion = Motion { translations, ..motion.clone() };
        (out, motion)
    }
}

/// How far a head may turn against the chest, degrees: a neck turns about 80° each way, and
/// bends less; past this the source is wrong, not the performer.
pub const HEAD_TURN_LIMIT_DEG: f32 = 120.0;

/// The largest turn of a head joint against the torso joint it hangs from (the product of the
/// local rotations of the rig's head joints down to it) and the number of frames past
/// [`HEAD_TURN_LIMIT_DEG`], when any is. Two CMU salsa takes of the Daz release have their
/// head facing backwards for most frames: kept, they teach the solver a pose no one makes.
fn head_turned_away(rig: &Rig, motion: &Motion) -> Option<(f32, usize)> {
    let joints = rig.joints();
    let n = motion.joint_count;
    if n != joints.len() {
        return None;
    }
    let is_head = |k: usize| joints[k].part == BodyPart::Head;
    let (mut worst, mut frames) = (0.0f32, 0usize);
    let mut turn = vec![Quat::IDENTITY; n];
    for frame in motion.rotations.chunks_exact(n) {
        let mut over = false;
        for k in (0..n).filter(|&k| is_head(k)) {
            let above = joints[k].parent.filter(|&p| is_head(p)).map_or(Quat::IDENTITY, |p| turn[p]);
            turn[k] = above * frame[k];
            let angle = turn[k].angle_between(Quat::IDENTITY).to_degrees();
            worst = worst.max(angle);
            over |= angle > HEAD_TURN_LIMIT_DEG;
        }
        frames += usize::from(over);
    }
    (frames > 0).then_some((worst, frames))
}

/// Height of the root above the lowest joint in the rest pose.
pub(crate) fn leg_height(skeleton: &Skeleton) -> f32 {
    let rest = skeleton.rest_positions();
    rest[0].z - rest.iter().map(|p| p.z).fold(f32::INFINITY, f32::min)
}

/// The rest pose's highest point (a joint or an end site) above its lowest joint.
fn span(skeleton: &Skeleton) -> f32 {
    let rest = skeleton.rest_positions();
    let ends = skeleton.joints.iter().zip(&rest).filter_map(|(j, p)| j.end_site.map(|e| (*p + e).z));
    let top = rest.iter().map(|p| p.z).chain(ends).fold(f32::NEG_INFINITY, f32::max);
    top - rest.iter().map(|p| p.z).fold(f32::INFINITY, f32::min)
}

/// Standing height of a skeleton of `rig`'s joints, metres: its rest pose's span from the
/// lowest joint to the highest point (the top of the head's end site), times the rig's own
/// ratio of standing height to span (its rest pose stands on the floor, so this adds the
/// sole below the lowest joint, the ball of the foot). 1.75 m for `body24`'s template.
pub fn stature(skeleton: &Skeleton, rig: &Rig) -> f32 {
    let template = rig.skeleton();
    let rest = template.rest_positions();
    let low = rest.iter().map(|p| p.z).fold(f32::INFINITY, f32::min);
    let on_floor = (low + span(&template)) / span(&template);
    span(skeleton) * on_floor
}

/// A subject of the plan.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SubjectPlan {
    /// Subject id (0-based).
    pub id: u32,
    /// Its split.
    #[serde(serialize_with = "serialize_split")]
    pub split: Split,
    /// Its body.
    pub body: Body,
}

/// A motion of the plan.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MotionPlan {
    /// Motion id: its index in the motions handed in.
    pub id: u32,
    /// Its name.
    pub name: String,
    /// Its split.
    #[serde(serialize_with = "serialize_split")]
    pub split: Split,
    /// Frames at the configured rate.
    pub frames: usize,
    /// Takes made of it (mirrored ones included).
    pub takes: usize,
}

/// One take to make.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct TakePlan {
    /// Subject id.
    pub subject: u32,
    /// Suit of the subject, `0..suits_per_subject`.
    pub suit: u32,
    /// Motion id.
    pub motion: u32,
    /// Whether the motion is mirrored left-right.
    pub mirrored: bool,
    /// The split of subject, motion and take.
    #[serde(serialize_with = "serialize_split")]
    pub split: Split,
    /// Frames.
    pub frames: usize,
}

/// What will be made: subjects, motions and takes, takes in the order the sink gets them
/// (train, validation, test; by subject, suit, then dealing order).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Plan {
    /// Every subject, by id.
    pub subjects: Vec<SubjectPlan>,
    /// Every motion, by id.
    pub motions: Vec<MotionPlan>,
    /// Every take.
    pub takes: Vec<TakePlan>,
}

/// Counts of one split.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize)]
pub struct SplitSummary {
    /// Takes.
    pub takes: usize,
    /// Of which mirrored.
    pub mirrored_takes: usize,
    /// Frames over all takes.
    pub frames: usize,
    /// Subjects assigned to the split.
    pub subjects: usize,
    /// Motions assigned to the split.
    pub motions: usize,
    /// Subjects of the split with no take (the split has no motion).
    pub idle_subjects: usize,
    /// Motions of the split with no take (too few subjects for every variant).
    pub unused_motions: usize,
}

/// Counts per split.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Summary {
    /// Training counts.
    pub train: SplitSummary,
    /// Validation counts.
    pub validation: SplitSummary,
    /// Test counts.
    pub test: SplitSummary,
}

impl Summary {
    /// The counts of one split.
    pub fn split(&self, split: Split) -> &SplitSummary {
        match split {
            Split::Train => &self.train,
            Split::Validation => &self.validation,
            Split::Test => &self.test,
        }
    }

    fn split_mut(&mut self, split: Split) -> &mut SplitSummary {
        match split {
            Split::Train => &mut self.train,
            Split::Validation => &mut self.validation,
            Split::Test => &mut self.test,
        }
    }
}

impl Plan {
    /// Frames over all takes.
    pub fn frames(&self) -> usize {
        self.takes.iter().map(|t| t.frames).sum()
    }

    /// Counts per split.
    pub fn summary(&self) -> Summary {
        let mut s = Summary::default();
        for t in &self.takes {
            let x = s.split_mut(t.split);
            x.takes += 1;
            x.mirrored_takes += t.mirrored as usize;
            x.frames += t.frames;
        }
        let busy: HashSet<u32> = self.takes.iter().map(|t| t.subject).collect();
        for subject in &self.subjects {
            let x = s.split_mut(subject.split);
            x.subjects += 1;
            x.idle_subjects += !busy.contains(&subject.id) as usize;
        }
        for motion in &self.motions {
            let x = s.split_mut(motion.split);
            x.motions += 1;
            x.unused_motions += (motion.takes == 0) as usize;
        }
        s
    }
}

/// The lower-case name of a split, as file names and manifests use it: `train`, `val`,
/// `test`.
pub fn split_name(split: Split) -> &'static str {
    match split {
        Split::Train => "train",
        Split::Validation => "val",
        Split::Test => "test",
    }
}

fn serialize_split<S: Serializer>(split: &Split, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(split_name(*split))
}

/// The generator: a rig, a marker set on it, the configuration and the corruption.
#[derive(Clone, Debug)]
pub struct Synthesizer {
    rig: Rig,
    markers: MarkerSet,
    config: SynthConfig,
    corruptor: Corruptor,
    /// Swap candidates of each marker: its nearest markers on the template body.
    neighbours: Vec<Vec<usize>>,
    /// The child of each rig joint that has exactly one.
    only_child: Vec<Option<usize>>,
    /// The skeleton the set's offsets were measured on, whose bones suits scale from.
    measured_on: Skeleton,
    /// Its rest-pose span, for marker scaling.
    template_span: f32,
}

/// Domains of the seeded hashes, so no two uses share a stream.
#[derive(Clone, Copy)]
enum Domain {
    SubjectSplit = 1,
    MotionSplit = 2,
    Body = 3,
    Suit = 4,
    Take = 5,
    Deal = 6,
}

/// How many neighbours of a marker its label may be swapped with.
const SWAP_NEIGHBOURS: usize = 3;

/// Frames computed per batch before the sink gets them: bounds memory (about 1.5 kB a
/// frame with cmu41) while keeping both cores busy.
const BATCH_FRAMES: usize = 1 << 15;

impl Synthesizer {
    /// A generator for a rig and a marker set on it, with the measured gap statistics
    /// shipped with the crate.
    pub fn new(rig: Rig, markers: MarkerSet, config: SynthConfig) -> Result<Synthesizer, GenerateError> {
        Synthesizer::with_gap_statistics(rig, markers, config, GapStatistics::default_measured().clone())
    }

    /// A generator drawing gap lengths from the given statistics.
    pub fn with_gap_statistics(
        rig: Rig,
        markers: MarkerSet,
        config: SynthConfig,
        gaps: GapStatistics,
    ) -> Result<Synthesizer, GenerateError> {
        config.validate()?;
        markers.validate(&rig)?;
        if rig.joints().len() > NO_JOINT as usize {
            // Records index joints with a u8, NO_JOINT marking an unused slot.
            return Err(GenerateError::Input(format!("rig `{}` has more joints than a shard holds (255)", rig.name())));
        }
        let corruptor = Corruptor::with_gap_statistics(config.corruption.clone(), gaps)?;
        let template = rig.skeleton();
        let rest = Motion::rest(&template, config.frame_rate, 1);
        let neighbours =
            neighbours_from_rest(&markers.markers_world(&rest.world_transforms(&template, 0)), SWAP_NEIGHBOURS);
        let joints = rig.joints();
        let only_child = (0..joints.len())
            .map(|j| {
                let mut children = (0..joints.len()).filter(|&c| joints[c].parent == Some(j));
                match (children.next(), children.next()) {
                    (Some(c), None) => Some(c),
                    _ => None,
                }
            })
            .collect();
        let measured_on = markers.measured_skeleton(&rig);
        let template_span = span(&measured_on);
        Ok(Synthesizer { rig, markers, config, corruptor, neighbours, only_child, measured_on, template_span })
    }

    /// The configuration in force.
    pub fn config(&self) -> &SynthConfig {
        &self.config
    }

    /// The rig.
    pub fn rig(&self) -> &Rig {
        &self.rig
    }

    /// The marker set (on the rig's template body).
    pub fn markers(&self) -> &MarkerSet {
        &self.markers
    }

    /// What every take shares, for a shard: marker names, body parts (numbered in
    /// [`BodyPart::ALL`] order) and reference markers; joint names, parents and body parts.
    pub fn shard_meta(&self) -> ShardMeta {
        let part = |p: BodyPart| BodyPart::ALL.iter().position(|&q| q == p).expect("every part is listed") as u8;
        let joints = self.rig.joints();
        ShardMeta {
            marker_names: self.markers.markers.iter().map(|m| m.name.clone()).collect(),
            marker_body_parts: self.markers.markers.iter().map(|m| part(m.part)).collect(),
            reference_markers: self.markers.references.iter().map(|&r| r as u32).collect(),
            joint_names: joints.iter().map(|j| j.name.clone()).collect(),
            joint_parents: joints.iter().map(|j| j.parent).collect(),
            joint_body_parts: joints.iter().map(|j| part(j.part)).collect(),
        }
    }

    /// Puts a source motion on the rig (retargeting it through its map, or checking that it
    /// is on the rig already), at the configured frame rate, cut to `max_frames`.
    pub fn prepare(&self, source: &SourceMotion) -> Result<PreparedMotion, GenerateError> {
        let name = &source.name;
        let fail = |source| GenerateError::Retarget { motion: name.clone(), source };
        let m = &source.motion;
        if m.frame_count() == 0 || !(m.frame_rate.is_finite() && m.frame_rate > 0.0) {
            return Err(GenerateError::Input(format!("motion `{name}` has no frames or no frame rate")));
        }
        let (skeleton, motion) = match &source.map {
            Some(map) => retarget(&source.skeleton, m, map, &self.rig).map_err(fail)?,
            None if !self.rig.matches(&source.skeleton) => {
                return Err(GenerateError::Input(format!(
                    "motion `{name}` has no joint map and is not on rig `{}`",
                    self.rig.name()
                )));
            }
            None if m.joint_count != source.skeleton.len() || m.translations.len() != m.rotations.len() => {
                return Err(GenerateError::Input(format!("motion `{name}` does not fit its skeleton")));
            }
            None => (source.skeleton.clone(), m.clone()),
        };
        if let Some((angle, frames)) = head_turned_away(&self.rig, &motion) {
            return Err(GenerateError::Input(format!(
                "motion `{name}`: the head turns up to {angle:.0}° against the chest ({frames} of {} frames past \
                 {HEAD_TURN_LIMIT_DEG}°); no neck turns so far, so the source's head markers were likely \
                 labelled back to front",
                motion.frame_count()
            )));
        }
        let rate = self.config.frame_rate;
        let mut motion = if motion.frame_rate == rate { motion } else { motion.into_resampled(rate) };
        if let Some(max) = self.config.max_frames {
            let keep = (max as usize).min(motion.frame_count()) * motion.joint_count;
            motion.rotations.truncate(keep);
            motion.translations.truncate(keep);
        }
        Ok(PreparedMotion { name: name.clone(), skeleton, motion })
    }

    /// The body of a subject (a function of the seed and the id).
    pub fn body(&self, subject: u32) -> Body {
        let v = &self.config.body;
        let mut rng = stream(&[self.config.seed, Domain::Body as u64, subject as u64]);
        let height = uniform(&mut rng, v.height);
        let n = self.rig.joints().len();
        let mut bones = vec![1.0; n];
        for j in 1..n {
            let partner = self.rig.mirror_of(j);
            bones[j] = if partner < j { bones[partner] } else { uniform(&mut rng, [1.0 - v.segment, 1.0 + v.segment]) };
        }
        Body { height, bones }
    }

    /// Assigns subjects and motions to splits, gives every subject its body and deals
    /// motion variants to suits (see the [module docs](self)).
    pub fn plan(&self, motions: &[PreparedMotion]) -> Result<Plan, GenerateError> {
        let c = &self.config;
        let mut names = HashSet::new();
        for m in motions {
            if !names.insert(m.name.as_str()) {
                return Err(GenerateError::Input(format!("two motions are named `{}`", m.name)));
            }
            if !self.rig.matches(&m.skeleton) || m.motion.joint_count != m.skeleton.len() {
                return Err(GenerateError::Input(format!("motion `{}` is not on rig `{}`", m.name, self.rig.name())));
            }
            if m.motion.frame_count() == 0 {
                return Err(GenerateError::Input(format!("motion `{}` has no frames", m.name)));
            }
        }
        let motion_count = u32::try_from(motions.len()).map_err(|_| GenerateError::Input("too many motions".into()))?;
        let name_hash: Vec<u64> = motions.iter().map(|m| hash_str(&m.name)).collect();
        let subjects: Vec<SubjectPlan> = (0..c.subjects)
            .map(|id| SubjectPlan {
                id,
                split: c.split_of(unit(hash(&[c.seed, Domain::SubjectSplit as u64, id as u64]))),
                body: self.body(id),
            })
            .collect();
        let mut plans: Vec<MotionPlan> = (0..motion_count)
            .map(|id| {
                let m = &motions[id as usize];
                MotionPlan {
                    id,
                    name: m.name.clone(),
                    split: c.split_of(unit(hash(&[c.seed, Domain::MotionSplit as u64, name_hash[id as usize]]))),
                    frames: m.motion.frame_count(),
                    takes: 0,
                }
            })
            .collect();
        let mut takes = Vec::new();
        for split in [Split::Train, Split::Validation, Split::Test] {
            let mirrored = if split == Split::Train && c.mirror { &[false, true][..] } else { &[false][..] };
            let variants: Vec<(u32, bool)> = plans
                .iter()
                .filter(|m| m.split == split)
                .flat_map(|m| mirrored.iter().map(move |&r| (m.id, r)))
                .collect();
            if variants.is_empty() {
                continue;
            }
            let per = (c.motions_per_suit as usize).min(variants.len());
            let mut used = vec![0u32; variants.len()];
            for subject in subjects.iter().filter(|s| s.split == split) {
                for suit in 0..c.suits_per_subject {
                    // The least-used variants; ties by a seeded key, then by index.
                    let mut keyed: Vec<(u32, u64, usize)> = variants
                        .iter()
                        .enumerate()
                        .map(|(v, &(m, r))| {
                            let key =
                                [c.seed, Domain::Deal as u64, subject.id as u64, suit as u64, name_hash[m as usize]];
                            (used[v], hash(&[&key[..], &[r as u64]].concat()), v)
                        })
                        .collect();
                    keyed.select_nth_unstable(per - 1);
                    keyed[..per].sort_unstable();
                    for &(_, _, v) in &keyed[..per] {
                        used[v] += 1;
                        let (motion, mirrored) = variants[v];
                        takes.push(TakePlan {
                            subject: subject.id,
                            suit,
                            motion,
                            mirrored,
                            split,
                            frames: plans[motion as usize].frames,
                        });
                    }
                }
            }
        }
        for t in &takes {
            plans[t.motion as usize].takes += 1;
        }
        Ok(Plan { subjects, motions: plans, takes })
    }

    /// The marker configuration of a subject's suit on a take's skeleton: the set's offsets
    /// scaled to the body, then moved by the suit (see the [module docs](self)).
    pub fn suit(&self, skeleton: &Skeleton, subject: u32, suit: u32) -> MarkerSet {
        let v = &self.config.suit;
        let mut rng = stream(&[self.config.seed, Domain::Suit as u64, subject as u64, suit as u64]);
        let radius = uniform(&mut rng, v.radius);
        let overall = span(skeleton) / self.template_span;
        let overall = if overall.is_finite() && overall > 0.0 { overall } else { 1.0 };
        let measured = &self.measured_on.joints;
        let mut set = self.markers.clone();
        for marker in &mut set.markers {
            // Every marker takes the same draws, so one marker's geometry never moves
            // another's stream.
            let mut normal = || rng.sample::<f32, _>(StandardNormal);
            let direction = Vec3::new(normal(), normal(), normal());
            let length = uniform(&mut rng, v.offset);
            let mut outward = None;
            for inf in &mut marker.influences {
                let (scaled, across) = match self.only_child[inf.joint] {
                    Some(c) if measured[c].offset.length() > 1e-3 => {
                        let d = measured[c].offset.normalize();
                        let along = skeleton.joints[c].offset.length() / measured[c].offset.length();
                        let a = inf.offset.dot(d);
                        let across = inf.offset - d * a;
                        (across * overall + d * (a * along), across)
                    }
                    _ => (inf.offset * overall, inf.offset),
                };
                inf.offset = scaled;
                outward.get_or_insert(across);
            }
            let n = outward.and_then(Vec3::try_normalize).unwrap_or(Vec3::Z);
            let t = (direction - n * direction.dot(n)).try_normalize().unwrap_or_else(|| n.any_orthonormal_vector());
            let delta = t * length + n * (radius - v.set_radius);
            for inf in &mut marker.influences {
                inf.offset += delta;
            }
        }
        set
    }

    /// Makes one take of the plan.
    pub fn take(&self, motions: &[PreparedMotion], plan: &Plan, take: &TakePlan) -> Result<TakeRecord, GenerateError> {
        let base = motions.get(take.motion as usize).ok_or_else(|| {
            GenerateError::Input(format!("the plan names motion {}, which is not given", take.motion))
        })?;
        let subject = plan
            .subjects
            .get(take.subject as usize)
            .ok_or_else(|| GenerateError::Input(format!("the plan has no subject {}", take.subject)))?;
        let (skeleton, motion) = if take.mirrored {
            let (s, m) = mirror(&base.skeleton, &base.motion, &self.rig)
                .map_err(|source| GenerateError::Retarget { motion: base.name.clone(), source })?;
            subject.body.apply(&s, &m, &self.rig)
        } else {
            subject.body.apply(&base.skeleton, &base.motion, &self.rig)
        };
        let set = self.suit(&skeleton, take.subject, take.suit);
        let clean = set.markers_for_motion(&skeleton, &motion);
        let input = CleanMarkers {
            positions: &clean,
            marker_count: set.markers.len(),
            frame_rate: motion.frame_rate,
            reference: &set.references,
            neighbours: &self.neighbours,
        };
        let key = [self.config.seed, Domain::Take as u64, take.subject as u64, take.suit as u64];
        let mut rng = stream(&[&key[..], &[hash_str(&base.name), take.mirrored as u64]].concat());
        let raw = self.corruptor.corrupt(&input, &mut rng)?;

        let mut marker_joints = Vec::with_capacity(set.markers.len());
        let mut marker_weights = Vec::with_capacity(set.markers.len());
        let mut marker_offsets = Vec::with_capacity(set.markers.len());
        for m in &set.markers {
            let (mut j, mut w, mut o) =
                ([NO_JOINT; MAX_INFLUENCES], [0.0; MAX_INFLUENCES], [Vec3::ZERO; MAX_INFLUENCES]);
            for (k, inf) in m.influences.iter().enumerate() {
                (j[k], w[k], o[k]) = (inf.joint as u8, inf.weight, inf.offset);
            }
            marker_joints.push(j);
            marker_weights.push(w);
            marker_offsets.push(o);
        }
        let n = skeleton.len();
        let root_translation = motion.translations.iter().step_by(n).copied().collect();
        Ok(TakeRecord {
            name: take_name(&base.name, take),
            frame_rate: motion.frame_rate as f32,
            subject: take.subject,
            suit: take.suit,
            motion: take.motion,
            split: take.split,
            mirrored: take.mirrored,
            marker_joints,
            marker_weights,
            marker_offsets,
            skeleton_offsets: skeleton.joints.iter().map(|j| j.offset).collect(),
            rotations: motion.rotations,
            root_translation,
            clean,
            raw: raw.positions,
            valid: raw.valid,
            kind: raw.kind,
            ghosts: raw.ghosts,
        })
    }

    /// Makes every take of `plan` from `motions` (those the plan was made from), in
    /// parallel, and hands the records to `sink` in plan order on the calling thread.
    /// `progress` is called from worker threads with the frame count of each take made.
    /// Stops at the first error, the sink's included. Returns the counts per split
    /// ([`Plan::summary`]).
    pub fn generate<E>(
        &self,
        motions: &[PreparedMotion],
        plan: &Plan,
        mut sink: impl FnMut(TakeRecord) -> Result<(), E>,
        progress: impl Fn(usize) + Sync,
    ) -> Result<Summary, GenerateError>
    where
        E: Into<Box<dyn Error + Send + Sync>>,
    {
        let mut batches = Vec::new();
        let (mut start, mut frames) = (0, 0);
        for (i, t) in plan.takes.iter().enumerate() {
            frames += t.frames;
            if frames >= BATCH_FRAMES || i + 1 == plan.takes.len() {
                batches.push(start..i + 1);
                (start, frames) = (i + 1, 0);
            }
        }
        let progress = &progress;
        std::thread::scope(|scope| {
            // One batch is computed while the previous one is sunk (written, usually).
            let (tx, rx) = mpsc::sync_channel(1);
            scope.spawn(move || {
                for range in batches {
                    let batch: Result<Vec<TakeRecord>, GenerateError> = plan.takes[range]
                        .par_iter()
                        .map(|t| {
                            let record = self.take(motions, plan, t);
                            progress(t.frames);
                            record
                        })
                        .collect();
                    let failed = batch.is_err();
                    if tx.send(batch).is_err() || failed {
                        break;
                    }
                }
            });
            for batch in rx {
                for record in batch? {
                    sink(record).map_err(|e| GenerateError::Sink(e.into()))?;
                }
            }
            Ok(plan.summary())
        })
    }
}

/// The name of a take: `<motion>.s<subject>.k<suit>`, and `.mirrored` for a mirrored one
/// (`cmu_daz/02_01.s0012.k1.mirrored`).
pub fn take_name(motion: &str, take: &TakePlan) -> String {
    let mirrored = if take.mirrored { ".mirrored" } else { "" };
    format!("{motion}.s{:04}.k{}{mirrored}", take.subject, take.suit)
}

/// The ground-truth skeleton and motion of a record: the rig's joint names and parents,
/// the record's offsets (end sites: the rig's, scaled like their bones), rotations and root
/// translations.
pub fn record_skeleton(rig: &Rig, record: &TakeRecord) -> Result<(Skeleton, Motion), GenerateError> {
    let joints = rig.joints();
    let (n, frames) = (joints.len(), record.frames());
    if record.skeleton_offsets.len() != n || record.rotations.len() != frames * n {
        return Err(GenerateError::Input(format!(
            "take `{}` does not have rig `{}`'s joints",
            record.name,
            rig.name()
        )));
    }
    let skeleton = Skeleton {
        joints: joints
            .iter()
            .zip(&record.skeleton_offsets)
            .map(|(j, &offset)| Joint {
                name: j.name.clone(),
                parent: j.parent,
                offset,
                end_site: j.end.map(|end| {
                    let rig_len = j.offset.length();
                    if rig_len > 0.0 && j.parent.is_some() { end * (offset.length() / rig_len) } else { end }
                }),
            })
            .collect(),
    };
    let translations = (0..frames * n)
        .map(|i| if i % n == 0 { record.root_translation[i / n] } else { record.skeleton_offsets[i % n] })
        .collect();
    let motion = Motion {
        frame_rate: record.frame_rate as f64,
        joint_count: n,
        rotations: record.rotations.clone(),
        translations,
    };
    Ok((skeleton, motion))
}

/// The marker configuration of a record as a marker set: names, parts and references from
/// `set` (the set the record was made with), influences from the record.
pub fn record_markers(set: &MarkerSet, record: &TakeRecord) -> Result<MarkerSet, GenerateError> {
    let m = set.markers.len();
    if record.marker_joints.len() != m || record.marker_weights.len() != m || record.marker_offsets.len() != m {
        return Err(GenerateError::Input(format!("take `{}` does not have {m} markers", record.name)));
    }
    let mut out = set.clone();
    for (i, marker) in out.markers.iter_mut().enumerate() {
        marker.influences = (0..MAX_INFLUENCES)
            .filter(|&k| record.marker_joints[i][k] != NO_JOINT)
            .map(|k| crate::markerset::Influence {
                joint: record.marker_joints[i][k] as usize,
                weight: record.marker_weights[i][k],
                offset: record.marker_offsets[i][k],
            })
            .collect();
    }
    Ok(out)
}

/// The raw markers of a record as a take (labelled markers, then unlabelled ghost slots:
/// [`Corrupted::to_take`]), for writing a C3D a person can look at.
pub fn raw_take(record: &TakeRecord, labels: &[String]) -> mocap_core::MarkerTake {
    let corrupted = Corrupted {
        marker_count: labels.len(),
        positions: record.raw.clone(),
        valid: record.valid.clone(),
        kind: record.kind.clone(),
        ghosts: record.ghosts.clone(),
    };
    corrupted.to_take(labels, record.frame_rate as f64)
}

/// The clean markers of a record as a take.
pub fn clean_take(record: &TakeRecord, labels: &[String]) -> mocap_core::MarkerTake {
    let m = labels.len();
    let mut take = mocap_core::MarkerTake::new(record.frame_rate as f64, labels.to_vec(), record.frames());
    for (i, &p) in record.clean.iter().enumerate() {
        take.set_position(i / m, i % m, p);
    }
    take
}

/// Uniform in `[lo, hi]`, by one `f32` draw (a fixed algorithm, not the rand version's
/// range sampler).
fn uniform(rng: &mut ChaCha8Rng, [lo, hi]: [f32; 2]) -> f32 {
    lo + (hi - lo) * rng.random::<f32>()
}

/// SplitMix64's finaliser: a bijective mix of 64 bits.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A stable hash of a word sequence (fixed here, unlike the standard library's hashers).
fn hash(words: &[u64]) -> u64 {
    words.iter().fold(0x243F_6A88_85A3_08D3, |h, &w| mix(h ^ mix(w)))
}

/// FNV-1a of a string's bytes.
fn hash_str(s: &str) -> u64 {
    s.bytes().fold(0xCBF2_9CE4_8422_2325, |h, b| (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01B3))
}

/// A hash as a share in [0, 1).
fn unit(h: u64) -> f64 {
    (h >> 11) as f64 / (1u64 << 53) as f64
}

/// A ChaCha8 stream keyed by the hash of a word sequence.
fn stream(words: &[u64]) -> ChaCha8Rng {
    let mut key = [0u8; 32];
    for (i, chunk) in key.chunks_exact_mut(8).enumerate() {
        chunk.copy_from_slice(&hash(&[words, &[i as u64]].concat()).to_le_bytes());
    }
    ChaCha8Rng::from_seed(key)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Splits and streams must not change between versions: a shard's split is part of what
    /// a seed means.
    #[test]
    fn seeded_hashes_are_pinned() {
        assert_eq!(hash_str("cmu_daz/02_01"), 0x4e71_fc38_f560_bce7);
        assert_eq!(hash(&[0, 1, 2]), 0x2b0a_d23d_b073_66ca);
        assert_eq!(stream(&[1]).random::<u32>(), 354_634_462);
    }
}
