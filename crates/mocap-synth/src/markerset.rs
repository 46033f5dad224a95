/*!
Marker sets skinned to a rig: where each marker sits on the body, by linear blend
skinning (LBS) over at most four joints — the model the solver decodes through — and
their calibration from real takes.

# Marker-set files
JSON, one object:

```json
{
  "name": "cmu41",
  "description": "optional free text",
  "rig": "body24",
  "references": ["LFWT", "RFWT", "LBWT"],
  "markers": [
    {"name": "LFWT", "part": "torso", "influences": [{"joint": "pelvis", "weight": 1.0, "offset": [0.11, -0.1, 0.05]}]},
    {"name": "RFWT", "part": "torso", "influences": [{"joint": "pelvis", "weight": 1.0, "offset": [-0.11, -0.1, 0.05]}]},
    {"name": "LBWT", "part": "torso", "influences": [{"joint": "pelvis", "weight": 1.0, "offset": [0.07, 0.11, 0.05]}]},
    {"name": "LKNE", "part": "thigh", "influences": [
      {"joint": "left_knee", "weight": 0.8, "offset": [0.05, 0.0, 0.0]},
      {"joint": "left_hip", "weight": 0.2, "offset": [0.05, 0.0, -0.405]}]}
  ]
}
```

- `rig`: the rig whose joints the influences name.
- `influences`: one to four `(joint, weight, offset)`; weights positive, summing to 1
  (within 1e-3); the first is the joint the marker is attached to. `offset` is the
  marker's position relative to the joint in the joint's **rest frame**, metres: rig rest
  orientations are the identity, so it is the world-aligned offset in the rest pose
  (facing -Y, left at +X, Z up). Offsets are to the marker's centre.
- `part`: body part for loss weighting ([`BodyPart`]); default: its joint's part.
- `references`: the markers used for rigid registration (at least three to train on the
  set; none needed for a suit only solved by a shipped model).
- `aliases` (optional): other spellings of the marker in real files (`RBAC` for `RBAK`);
  labels match a name or alias case aside ([`Marker::is_called`]); no label may name two
  markers.
- `stands_for` (optional): the marker of the shipped model's suit (`cmu41`) at about the same
  place, whose input this one fills (Plug-in Gait's `LASI` for `LFWT`).
- `measured_on` (optional): the skeleton the offsets were measured on, each rig joint's
  rest offset from its parent (`{"pelvis": [0, 0, 0], "left_hip": [0.09, -0.05, -0.1], ...}`,
  every joint); a synthetic suit on another body scales each offset from these bones
  ([`crate::generate`]). Default: the rig's template. `cmu41`'s is HDM05's.
- `segment` instead of `influences`: only the joint the marker moves with
  (`{"name": "LKNE", "segment": "left_hip"}`); its place is found on the take it is solved
  on ([`Marker::placed`] false). A suit of one's own can be no more than that.

The shipped suits ([`MarkerSet::shipped`]) are described in `assets/markersets/suits.md`.

Real files label markers with a subject prefix (`Male:LFWT`); match them by bare name
([`mocap_core::MarkerTake::marker_index`]).

# Skinning
With `(R_k, p_k)` the world rotation and position of joint `k` in a frame, a marker is at

```text
x = Σ_k w_k · (R_k · offset_k + p_k)
```

([`MarkerSet::markers_world`]; [`MarkerSet::markers_for_motion`] for a whole motion).

# The default set `cmu41` and its calibration
[`MarkerSet::cmu41`] is the 41-marker Vicon layout of CMU and HDM05, calibrated by
[`calibrate`] on the HDM05 take `HDM_dg_06-03_03_120` (C3D markers beside the solved
ASF/AMC skeleton, retargeted onto `body24` with the `acclaim` map; the two files' world
frames differ by Vicon's axis permutation, [`WorldFrame::hdm05`]): every marker gets the
least-squares offset on its anatomical joint (or that joint's parent or child where that
fits a tenth better), and a two-joint blend where that lowers the error by another tenth.
Mean per-marker RMS error 12.9 mm, from 3.3 mm (ankles) to 24.6 mm (RMT5), most of it the
Vicon solve's own misfit; the table is `assets/markersets/cmu41_fit.md`, and the test
`regenerate_cmu41` (ignored) rewrites both files. The offsets live in body24's rest
frames, which follow the rig's bone directions ([`crate::retarget`]): after changing
those in `body24.json`, regenerate (the test `cmu41_reproduces_the_hdm05_markers` fails
until then).

# Example
```
use mocap_synth::markerset::MarkerSet;
use mocap_synth::rig::Rig;
use mocap_core::Motion;

let rig = Rig::body24();
let set = MarkerSet::cmu41();
assert_eq!(set.markers.len(), 41);
let skeleton = rig.skeleton();
let rest = Motion::rest(&skeleton, 120.0, 1);
let markers = set.markers_world(&rest.world_transforms(&skeleton, 0));
let head = set.index("LFHD").unwrap();
assert!(markers[head].z > 1.5); // on the head of a 1.75 m body

let bad = r#"{"name": "s", "rig": "body24", "references": [], "markers": [
  {"name": "A", "part": "head", "influences": [{"joint": "nose", "weight": 1, "offset": [0, 0, 0]}]}]}"#;
assert!(MarkerSet::from_json(bad, &rig).unwrap_err().to_string().starts_with("marker `A`: rig `body24` has no joint `nose` (its joints: pelvis, left_hip,"));
```
*/

use crate::rig::{BodyPart, Rig};
use glam::{DMat3, DQuat, DVec3};
use mocap_core::rigid::rigid_fit;
use mocap_core::{MarkerTake, Motion, Quat, Skeleton, Vec3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::ops::Range;

const CMU41: &str = include_str!("../assets/markersets/cmu41.json");

/// The suits shipped beside `cmu41` (`assets/markersets/suits.md` says where each comes
/// from), in the order [`MarkerSet::shipped`] lists them.
const SUITS: [&str; 6] = [
    include_str!("../assets/markersets/plug-in-gait.json"),
    include_str!("../assets/markersets/production53.json"),
    include_str!("../assets/markersets/paper56.json"),
    include_str!("../assets/markersets/optitrack-baseline.json"),
    include_str!("../assets/markersets/motion-analysis.json"),
    include_str!("../assets/markersets/qualisys-anatomical.json"),
];

/// Most joints a marker may be skinned to.
pub const MAX_INFLUENCES: usize = 4;

/// How far a marker's weights may sum from 1.
pub const WEIGHT_TOLERANCE: f32 = 1e-3;

/// Why a marker-set file, or a calibration, is not usable.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MarkerSetError {
    /// The text is not JSON of the expected shape (the message gives line and column).
    #[error("marker-set file: {0}")]
    Json(#[from] serde_json::Error),
    /// A set for another rig.
    #[error("marker set `{set}` is for rig `{set_rig}`, not `{rig}`")]
    WrongRig {
        /// The set's name.
        set: String,
        /// The rig it names.
        set_rig: String,
        /// The rig it was used with.
        rig: String,
    },
    /// A set without markers.
    #[error("the marker set has no markers")]
    Empty,
    /// Two markers with one name.
    #[error("marker name `{0}` is used twice")]
    DuplicateMarker(String),
    /// A marker influence naming a joint the rig lacks.
    #[error("marker `{marker}`: rig `{rig}` has no joint `{joint}` (its joints: {joints})")]
    UnknownJoint {
        /// The rig's joints, for the message.
        joints: String,
        /// The marker.
        marker: String,
        /// The rig.
        rig: String,
        /// The joint named.
        joint: String,
    },
    /// A marker with no influences, or more than [`MAX_INFLUENCES`].
    #[error("marker `{marker}` has {count} influences (1 to {MAX_INFLUENCES} allowed)")]
    InfluenceCount {
        /// The marker.
        marker: String,
        /// How many it has.
        count: usize,
    },
    /// Two markers one label could name.
    #[error("markers `{other}` and `{marker}` share a name or alias")]
    AmbiguousLabel {
        /// The later marker.
        marker: String,
        /// The earlier one.
        other: String,
    },
    /// A `measured_on` skeleton that lacks a joint of the rig, or names one it lacks.
    #[error("`measured_on` must give the bone of every joint of the rig: `{0}` is missing or not a joint of it")]
    MeasuredOn(String),
    /// A marker given both a segment and influences.
    #[error("marker `{0}`: give either its `segment` (placed on the take) or its `influences`, not both")]
    SegmentAndInfluences(String),
    /// A marker skinned twice to one joint.
    #[error("marker `{marker}` names joint `{joint}` twice")]
    DuplicateInfluence {
        /// The marker.
        marker: String,
        /// The joint.
        joint: String,
    },
    /// A weight that is not a positive number.
    #[error("marker `{marker}`: weight {weight} of joint `{joint}` is not positive")]
    BadWeight {
        /// The marker.
        marker: String,
        /// The joint.
        joint: String,
        /// The weight.
        weight: f32,
    },
    /// Weights that do not sum to 1.
    #[error("marker `{marker}`: weights sum to {sum}, not 1 (within {WEIGHT_TOLERANCE})")]
    WeightSum {
        /// The marker.
        marker: String,
        /// Their sum.
        sum: f32,
    },
    /// An offset with a NaN or infinite coordinate.
    #[error("marker `{0}` has an offset that is not finite")]
    NotFinite(String),
    /// A reference marker that is not a marker of the set.
    #[error("reference marker `{0}` is not a marker of the set")]
    UnknownReference(String),
    /// A reference marker listed twice.
    #[error("reference marker `{0}` is listed twice")]
    DuplicateReference(String),
    /// Fewer than three reference markers.
    #[error("rigid registration needs at least 3 reference markers; the set has {0}")]
    TooFewReferences(usize),
    /// A skeleton or motion that does not fit the set's rig.
    #[error("{0}")]
    Skeleton(String),
    /// A marker the take does not have.
    #[error("the take has no marker labelled `{0}` (with or without a subject prefix)")]
    MissingMarker(String),
    /// A marker seen in too few frames to fit.
    #[error("marker `{marker}` is measured in {frames} of the frames used; calibration needs {MIN_FRAMES}")]
    TooFewFrames {
        /// The marker.
        marker: String,
        /// Frames where it is measured.
        frames: usize,
    },
}

/// The rig's joint names, for error messages.
fn joint_list(rig: &Rig) -> String {
    rig.joints().iter().map(|j| j.name.as_str()).collect::<Vec<_>>().join(", ")
}

/// Frames a marker must be seen in for [`calibrate`] to fit it.
pub const MIN_FRAMES: usize = 10;

/// One joint's share of a marker.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Influence {
    /// Rig joint index.
    pub joint: usize,
    /// Skinning weight; a marker's weights sum to 1.
    pub weight: f32,
    /// Marker position relative to the joint in its rest frame, metres.
    pub offset: Vec3,
}

/// Where a marker sits from a joint ([`MarkerSet::cmu41_anchors`]).
#[derive(Clone, Debug, PartialEq)]
pub struct MarkerAnchor {
    /// The marker's name.
    pub marker: String,
    /// The joint (rig index): the one the marker moves with, or one of its children.
    pub joint: usize,
    /// The marker from the joint, in the frame of the joint the marker moves with, metres.
    pub offset: Vec3,
    /// The bone that `offset`'s part along it grows with, as synthetic suits scale it: the
    /// only child of the joint the marker moves with (rig index) and its rest offset on the
    /// skeleton the set was measured on. `None` where that joint has several children.
    pub scaled_by: Option<(usize, Vec3)>,
    /// A torso marker held from where a limb starts (a pelvis marker from a hip, a chest
    /// marker from a collar): there the training bodies and a Vicon solve put the joint
    /// differently (the training skeletons' hips and collars point where their source's
    /// did), so only a calibration that would rather agree with Vicon holds it.
    pub limb_root: bool,
}

/// A marker and its skinning.
#[derive(Clone, Debug, PartialEq)]
pub struct Marker {
    /// Bare label (`LFWT`).
    pub name: String,
    /// Other spellings of the same marker in real files (`RBAC` for `RBAK`).
    pub aliases: Vec<String>,
    /// The marker of the shipped solver's suit (`cmu41`) at about the same place, whose
    /// input this one can fill.
    pub stands_for: Option<String>,
    /// Body part, for loss weighting.
    pub part: BodyPart,
    /// One to [`MAX_INFLUENCES`] joints; the first is the one it is attached to.
    pub influences: Vec<Influence>,
    /// Whether the offsets say where it sits; a marker given only its segment has one
    /// influence at the joint, to be placed on the take it is solved on.
    pub placed: bool,
}

impl Marker {
    /// Whether a capture label (its `Subject:` prefix stripped) names this marker:
    /// its name or an alias, case aside.
    pub fn is_called(&self, label: &str) -> bool {
        let label = label.trim();
        self.name.eq_ignore_ascii_case(label) || self.aliases.iter().any(|a| a.eq_ignore_ascii_case(label))
    }
}

/// A marker set skinned to a rig (format in the [module docs](self)).
///
/// Fields are public so that suits can be varied (perturb offsets freely); after changing
/// joints or weights, [`MarkerSet::validate`] again.
#[derive(Clone, Debug, PartialEq)]
pub struct MarkerSet {
    /// The set's name (`cmu41`).
    pub name: String,
    /// Free description.
    pub description: String,
    /// The rig the influences refer to.
    pub rig: String,
    /// The markers.
    pub markers: Vec<Marker>,
    /// Indices of the reference markers for rigid registration.
    pub references: Vec<usize>,
    /// The skeleton the offsets were measured on, as each rig joint's rest offset from its
    /// parent; `None`: the rig's own rest skeleton. A suit scaled to another body scales
    /// from these bones (`cmu41` was measured on HDM05's, whose shank is 442 mm, not
    /// body24's 400).
    pub measured_on: Option<Vec<Vec3>>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SetFile {
    name: String,
    #[serde(default)]
    description: String,
    rig: String,
    #[serde(default)]
    references: Vec<String>,
    /// Each rig joint's rest offset from its parent on the body the offsets were measured on.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    measured_on: Option<std::collections::HashMap<String, [f32; 3]>>,
    markers: Vec<MarkerFile>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct MarkerFile {
    name: String,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    aliases: Vec<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    stands_for: Option<String>,
    /// Without influences: the joint the marker moves with, its place found on the take.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    segment: Option<String>,
    /// Default: the segment joint's part.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    part: Option<BodyPart>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    influences: Vec<InfluenceFile>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct InfluenceFile {
    joint: String,
    weight: f32,
    offset: [f32; 3],
}

impl MarkerSet {
    /// Reads a marker-set file and validates it against `rig`.
    pub fn from_json(json: &str, rig: &Rig) -> Result<MarkerSet, MarkerSetError> {
        let file: SetFile = serde_json::from_str(json)?;
        if file.rig != rig.name() {
            return Err(MarkerSetError::WrongRig { set: file.name, set_rig: file.rig, rig: rig.name().to_string() });
        }
        let mut markers = Vec::with_capacity(file.markers.len());
        for m in file.markers {
            let joint = |name: &str| {
                rig.index(name).ok_or_else(|| MarkerSetError::UnknownJoint {
                    joints: joint_list(rig),
                    marker: m.name.clone(),
                    rig: rig.name().to_string(),
                    joint: name.to_string(),
                })
            };
            let (influences, placed) = match (&m.segment, m.influences.is_empty()) {
                (Some(segment), true) => {
                    (vec![Influence { joint: joint(segment)?, weight: 1.0, offset: Vec3::ZERO }], false)
                }
                (Some(_), false) => return Err(MarkerSetError::SegmentAndInfluences(m.name.clone())),
                (None, _) => (
                    m.influences
                        .iter()
                        .map(|i| {
                            Ok(Influence {
                                joint: joint(&i.joint)?,
                                weight: i.weight,
                                offset: Vec3::from_array(i.offset),
                            })
                        })
                        .collect::<Result<Vec<_>, MarkerSetError>>()?,
                    true,
                ),
            };
            let part = match (m.part, influences.first()) {
                (Some(part), _) => part,
                (None, Some(first)) => rig.joints()[first.joint].part,
                (None, None) => return Err(MarkerSetError::InfluenceCount { marker: m.name.clone(), count: 0 }),
            };
            markers.push(Marker {
                name: m.name,
                aliases: m.aliases,
                stands_for: m.stands_for,
                part,
                influences,
                placed,
            });
        }
        let references = file
            .references
            .iter()
            .map(|r| {
                markers.iter().position(|m| &m.name == r).ok_or_else(|| MarkerSetError::UnknownReference(r.clone()))
            })
            .collect::<Result<_, _>>()?;
        let measured_on = match file.measured_on {
            Some(bones) => {
                if let Some(stray) = bones.keys().find(|name| rig.index(name).is_none()) {
                    return Err(MarkerSetError::MeasuredOn(stray.clone()));
                }
                let bone = |j: &crate::rig::RigJoint| {
                    bones.get(&j.name).map(|&b| Vec3::from(b)).ok_or_else(|| MarkerSetError::MeasuredOn(j.name.clone()))
                };
                Some(rig.joints().iter().map(bone).collect::<Result<Vec<_>, _>>()?)
            }
            None => None,
        };
        let set = MarkerSet {
            name: file.name,
            description: file.description,
            rig: file.rig,
            markers,
            references,
            measured_on,
        };
        set.validate(rig)?;
        Ok(set)
    }

    /// Whether the set's markers are named `names`, in that order (a model trained on this
    /// set has them as its inputs).
    pub fn has_markers(&self, names: &[String]) -> bool {
        self.markers.len() == names.len() && self.markers.iter().zip(names).all(|(m, name)| m.name == *name)
    }

    /// The calibrated 41-marker CMU/HDM05 set on `body24` (`assets/markersets/cmu41.json`).
    pub fn cmu41() -> MarkerSet {
        MarkerSet::from_json(CMU41, &Rig::body24()).expect("the shipped cmu41 set is valid (tested)")
    }

    /// The skeleton the offsets were measured on (see [`MarkerSet::measured_on`]), with
    /// the rig's end sites.
    pub fn measured_skeleton(&self, rig: &Rig) -> Skeleton {
        let mut skeleton = rig.skeleton();
        if let Some(bones) = &self.measured_on {
            for (joint, bone) in skeleton.joints.iter_mut().zip(bones) {
                joint.offset = *bone;
            }
        }
        skeleton
    }

    /// Where each `cmu41` marker sits from the joints near it, as on the skeleton the set
    /// was measured on (HDM05's Vicon solve on `body24`, [`MarkerSet::measured_on`]):
    /// from the joint it moves with, and from each of that joint's children, in the moving
    /// joint's frame. What a real suit keeps whatever the body: a knee marker on the
    /// epicondyle, level with the knee, about 6 cm out.
    pub fn cmu41_anchors() -> Vec<MarkerAnchor> {
        let rig = Rig::body24();
        let set = MarkerSet::cmu41();
        let measured_on = set.measured_skeleton(&rig);
        let joints = rig.joints();
        let mut anchors = Vec::new();
        for marker in set.markers {
            let Some(home) = marker.influences.first() else { continue };
            let children: Vec<usize> = (0..joints.len()).filter(|&c| joints[c].parent == Some(home.joint)).collect();
            let scaled_by = match children[..] {
                [only] => Some((only, measured_on.joints[only].offset)),
                _ => None,
            };
            let anchor = |joint: usize, offset| MarkerAnchor {
                marker: marker.name.clone(),
                joint,
                offset,
                scaled_by,
                limb_root: joints[home.joint].part == BodyPart::Torso
                    && !matches!(joints[joint].part, BodyPart::Torso | BodyPart::Head),
            };
            anchors.push(anchor(home.joint, home.offset));
            for &child in &children {
                anchors.push(anchor(child, home.offset - measured_on.joints[child].offset));
            }
        }
        anchors
    }

    /// Every shipped suit on `body24`: `cmu41` first, then the studio suits of
    /// `assets/markersets/` (Plug-in Gait, the production suit, the paper's 56, OptiTrack,
    /// Motion Analysis, Qualisys).
    pub fn shipped() -> Vec<MarkerSet> {
        let rig = Rig::body24();
        std::iter::once(MarkerSet::cmu41())
            .chain(SUITS.map(|json| MarkerSet::from_json(json, &rig).expect("the shipped suits are valid (tested)")))
            .collect()
    }

    /// Checks the set against its rig: names unique, 1 to 4 influences on distinct rig
    /// joints, positive weights summing to 1, finite offsets, at least 3 distinct
    /// reference markers.
    pub fn validate(&self, rig: &Rig) -> Result<(), MarkerSetError> {
        if self.rig != rig.name() {
            return Err(MarkerSetError::WrongRig {
                set: self.name.clone(),
                set_rig: self.rig.clone(),
                rig: rig.name().to_string(),
            });
        }
        if self.markers.is_empty() {
            return Err(MarkerSetError::Empty);
        }
        let joint_name = |j: usize| rig.joints().get(j).map_or_else(|| format!("#{j}"), |r| r.name.clone());
        for (i, m) in self.markers.iter().enumerate() {
            if self.markers[..i].iter().any(|o| o.name == m.name) {
                return Err(MarkerSetError::DuplicateMarker(m.name.clone()));
            }
            if m.influences.is_empty() || m.influences.len() > MAX_INFLUENCES {
                return Err(MarkerSetError::InfluenceCount { marker: m.name.clone(), count: m.influences.len() });
            }
            for (k, inf) in m.influences.iter().enumerate() {
                if inf.joint >= rig.joints().len() {
                    return Err(MarkerSetError::UnknownJoint {
                        joints: joint_list(rig),
                        marker: m.name.clone(),
                        rig: rig.name().to_string(),
                        joint: joint_name(inf.joint),
                    });
                }
                if m.influences[..k].iter().any(|o| o.joint == inf.joint) {
                    return Err(MarkerSetError::DuplicateInfluence {
                        marker: m.name.clone(),
                        joint: joint_name(inf.joint),
                    });
                }
                if !(inf.weight > 0.0 && inf.weight.is_finite()) {
                    return Err(MarkerSetError::BadWeight {
                        marker: m.name.clone(),
                        joint: joint_name(inf.joint),
                        weight: inf.weight,
                    });
                }
                if !inf.offset.is_finite() {
                    return Err(MarkerSetError::NotFinite(m.name.clone()));
                }
            }
            let sum: f32 = m.influences.iter().map(|i| i.weight).sum();
            if (sum - 1.0).abs() > WEIGHT_TOLERANCE {
                return Err(MarkerSetError::WeightSum { marker: m.name.clone(), sum });
            }
        }
        for (i, &r) in self.references.iter().enumerate() {
            let name = || self.markers.get(r).map_or_else(|| format!("#{r}"), |m| m.name.clone());
            if r >= self.markers.len() {
                return Err(MarkerSetError::UnknownReference(name()));
            }
            if self.references[..i].contains(&r) {
                return Err(MarkerSetError::DuplicateReference(name()));
            }
        }
        // A suit only ever solved by a shipped model needs none; one to train on needs three.
        if !self.references.is_empty() && self.references.len() < 3 {
            return Err(MarkerSetError::TooFewReferences(self.references.len()));
        }
        for (i, m) in self.markers.iter().enumerate() {
            let names = || std::iter::once(&m.name).chain(&m.aliases);
            if let Some(other) = self.markers[..i].iter().find(|o| names().any(|n| o.is_called(n))) {
                return Err(MarkerSetError::AmbiguousLabel { marker: m.name.clone(), other: other.name.clone() });
            }
        }
        Ok(())
    }

    /// The set as a marker-set file: one marker per line, offsets rounded to 0.1 mm.
    pub fn to_json(&self, rig: &Rig) -> String {
        // Divide (exact rounding to the nearest f32) rather than multiply by an inexact 1e-4,
        // so that the file shows 0.1615, not 0.16149999.
        let round = |v: f32| (v * 1e4).round() / 1e4;
        let markers: Vec<String> = self
            .markers
            .iter()
            .map(|m| {
                let joint = |i: &Influence| rig.joints()[i.joint].name.clone();
                let file = MarkerFile {
                    name: m.name.clone(),
                    aliases: m.aliases.clone(),
                    stands_for: m.stands_for.clone(),
                    segment: (!m.placed).then(|| joint(&m.influences[0])),
                    part: Some(m.part),
                    influences: if m.placed {
                        m.influences
                            .iter()
                            .map(|i| InfluenceFile {
                                joint: joint(i),
                                weight: i.weight,
                                offset: i.offset.to_array().map(round),
                            })
                            .collect()
                    } else {
                        Vec::new()
                    },
                };
                serde_json::to_string(&file).expect("plain data serialises")
            })
            .collect();
        let text = |s: &str| serde_json::to_string(s).expect("strings serialise");
        let references: Vec<String> = self.references.iter().map(|&r| text(&self.markers[r].name)).collect();
        let measured_on = match &self.measured_on {
            Some(bones) => {
                let bones: Vec<String> = rig
                    .joints()
                    .iter()
                    .zip(bones)
                    .map(|(j, b)| {
                        format!(
                            "{}: {}",
                            text(&j.name),
                            serde_json::to_string(&b.to_array().map(round)).expect("numbers serialise")
                        )
                    })
                    .collect();
                format!("  \"measured_on\": {{\n    {}\n  }},\n", bones.join(",\n    "))
            }
            None => String::new(),
        };
        format!(
            "{{\n  \"name\": {},\n  \"description\": {},\n  \"rig\": {},\n  \"references\": [{}],\n{}  \"markers\": [\n    {}\n  ]\n}}\n",
            text(&self.name),
            text(&self.description),
            text(&self.rig),
            references.join(", "),
            measured_on,
            markers.join(",\n    ")
        )
    }

    /// Index of the marker with this bare name.
    pub fn index(&self, name: &str) -> Option<usize> {
        self.markers.iter().position(|m| m.name == name)
    }

    /// World positions of the markers for one frame's joint world transforms (as
    /// [`Motion::world_transforms`] gives them for the rig's skeleton).
    ///
    /// # Panics
    /// If `world` has fewer joints than the set's influences name.
    pub fn markers_world(&self, world: &[(Quat, Vec3)]) -> Vec<Vec3> {
        let mut out = vec![Vec3::ZERO; self.markers.len()];
        self.place(world, &mut out);
        out
    }

    /// World positions of the markers in every frame of a motion of the rig's skeleton,
    /// frame-major (`frame * markers.len() + marker`), frames in parallel.
    ///
    /// # Panics
    /// If the skeleton has fewer joints than the set's influences name.
    pub fn markers_for_motion(&self, skeleton: &Skeleton, motion: &Motion) -> Vec<Vec3> {
        let m = self.markers.len();
        let mut out = vec![Vec3::ZERO; m * motion.frame_count()];
        out.par_chunks_mut(m.max(1))
            .enumerate()
            .for_each(|(f, chunk)| self.place(&motion.world_transforms(skeleton, f), chunk));
        out
    }

    fn place(&self, world: &[(Quat, Vec3)], out: &mut [Vec3]) {
        for (x, m) in out.iter_mut().zip(&self.markers) {
            *x = skin(&m.influences, world);
        }
    }
}

/// A joint's world transform as linear blend skinning reads it: where it puts a marker's
/// offset, scaled by the marker's weight for the joint.
pub trait JointTransform {
    /// A world position.
    type Point: std::iter::Sum;

    /// `w (R offset + p)`.
    fn weighted(&self, offset: Vec3, weight: f32) -> Self::Point;
}

/// Rotation and position, as [`Motion::world_transforms`] gives them.
impl JointTransform for (Quat, Vec3) {
    type Point = Vec3;

    fn weighted(&self, offset: Vec3, weight: f32) -> Vec3 {
        (self.0 * offset + self.1) * weight
    }
}

/// Rotation matrix and position in f64 (the calibration's sums).
impl JointTransform for (DMat3, DVec3) {
    type Point = DVec3;

    fn weighted(&self, offset: Vec3, weight: f32) -> DVec3 {
        (self.0 * offset.as_dvec3() + self.1) * weight as f64
    }
}

/// A joint's rest position with the identity rotation (the rest, or T-, pose).
impl JointTransform for Vec3 {
    type Point = Vec3;

    fn weighted(&self, offset: Vec3, weight: f32) -> Vec3 {
        (*self + offset) * weight
    }
}

/// One marker by linear blend skinning: `Σ_k w_k (R_k offset_k + p_k)` over its influences,
/// in their order, with `world` the joints' world transforms.
///
/// # Panics
/// If an influence names a joint `world` does not have.
pub fn skin<T: JointTransform>(influences: &[Influence], world: &[T]) -> T::Point {
    influences.iter().map(|i| world[i.joint].weighted(i.offset, i.weight)).sum()
}

/// Every marker of a configuration (one influence list per marker) by [`skin`].
pub fn skin_all<T: JointTransform>(configuration: &[Vec<Influence>], world: &[T]) -> Vec<T::Point> {
    configuration.iter().map(|influences| skin(influences, world)).collect()
}

/// How a marker take's world frame relates to the motion's.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum WorldFrame {
    /// Both are in the same frame.
    Shared,
    /// The rigid transform taking take coordinates to motion coordinates: rotation, then
    /// translation in metres. For HDM05, Vicon wrote the ASF/AMC with the lab axes
    /// permuted cyclically (file `(x, y, z)` = lab `(Y, Z, X)`), which after the ASF
    /// reader's Y-up conversion is a -90° turn about Z: [`WorldFrame::hdm05`].
    Known(Quat, Vec3),
    /// Fit the transform to the data: alternately register the take onto the skinned
    /// markers and refit the markers. Takes in which the body hardly turns (a straight
    /// walk) leave the transform and the trunk markers' offsets partly confounded.
    Fit,
}

impl WorldFrame {
    /// The HDM05 C3D-to-AMC relation: a -90° turn about Z, no translation.
    pub fn hdm05() -> WorldFrame {
        WorldFrame::Known(Quat::from_rotation_z(-std::f32::consts::FRAC_PI_2), Vec3::ZERO)
    }
}

/// How [`calibrate`] and [`evaluate`] line a marker take up with a motion.
#[derive(Clone, Debug, PartialEq)]
pub struct CalibrationOptions {
    /// The take frame (0-based index) of motion frame `f` is `f + frame_offset`.
    pub frame_offset: i64,
    /// The motion frames to use; all by default.
    pub frames: Option<Range<usize>>,
    /// How the take's world frame relates to the motion's.
    pub world: WorldFrame,
    /// Try blending each marker between its joint and that joint's parent or child.
    pub blend: bool,
    /// The relative RMS reduction that moving a marker off its template joint, or
    /// blending it, must bring (0.1: a tenth).
    pub min_gain: f64,
}

impl Default for CalibrationOptions {
    fn default() -> CalibrationOptions {
        CalibrationOptions { frame_offset: 0, frames: None, world: WorldFrame::Shared, blend: true, min_gain: 0.1 }
    }
}

/// How well one marker's skinning reproduces a take.
#[derive(Clone, Debug, PartialEq)]
pub struct MarkerFit {
    /// The marker.
    pub name: String,
    /// Frames where the take measures it.
    pub frames: usize,
    /// RMS distance between skinned and measured positions, metres (NaN when `frames` is 0).
    pub rms: f32,
    /// Largest distance, metres (NaN when `frames` is 0).
    pub max: f32,
}

/// The fit of a marker set to a take.
#[derive(Clone, Debug, PartialEq)]
pub struct FitReport {
    /// One entry per marker of the set, in its order.
    pub markers: Vec<MarkerFit>,
    /// The rigid transform taking the take's world frame to the motion's (rotation, then
    /// translation in metres); the identity unless fitted.
    pub world: (Quat, Vec3),
}

impl FitReport {
    /// The mean of the markers' RMS errors, metres, over the markers the take measures.
    pub fn mean_rms(&self) -> f32 {
        let seen: Vec<f32> = self.markers.iter().filter(|m| m.frames > 0).map(|m| m.rms).collect();
        seen.iter().sum::<f32>() / seen.len().max(1) as f32
    }
}

/// A motion frame's joint transforms and the take's measurements, in f64 for the sums.
struct Data {
    /// Per used motion frame: joint world (rotation, position).
    world: Vec<Vec<(DMat3, DVec3)>>,
    /// Per marker of the set: (index into `world`, measured position in the take's frame).
    samples: Vec<Vec<(usize, DVec3)>>,
    /// Rest positions of the skeleton's joints.
    rest: Vec<DVec3>,
}

impl Data {
    fn new(
        set: &MarkerSet,
        skeleton: &Skeleton,
        motion: &Motion,
        take: &MarkerTake,
        options: &CalibrationOptions,
    ) -> Result<Data, MarkerSetError> {
        let needed = set.markers.iter().flat_map(|m| &m.influences).map(|i| i.joint + 1).max().unwrap_or(0);
        if skeleton.len() < needed || motion.joint_count != skeleton.len() {
            return Err(MarkerSetError::Skeleton(format!(
                "the set needs {needed} joints; the skeleton has {} and the motion {}",
                skeleton.len(),
                motion.joint_count
            )));
        }
        let frames = options.frames.clone().unwrap_or(0..motion.frame_count());
        let frames = frames.start.min(motion.frame_count())..frames.end.min(motion.frame_count());
        let columns = set
            .markers
            .iter()
            .map(|m| take.marker_index(&m.name).ok_or_else(|| MarkerSetError::MissingMarker(m.name.clone())))
            .collect::<Result<Vec<_>, _>>()?;
        let mut samples = vec![Vec::new(); set.markers.len()];
        let mut world = Vec::with_capacity(frames.len());
        for f in frames {
            let t = f as i64 + options.frame_offset;
            if t < 0 || t >= take.frame_count() as i64 {
                continue;
            }
            for (s, &c) in samples.iter_mut().zip(&columns) {
                if let Some(p) = take.position(t as usize, c) {
                    s.push((world.len(), p.as_dvec3()));
                }
            }
            let w = motion.world_transforms(skeleton, f);
            world.push(w.iter().map(|(q, p)| (DMat3::from_quat(q.as_dquat()), p.as_dvec3())).collect());
        }
        let rest = skeleton.rest_positions().iter().map(|p| p.as_dvec3()).collect();
        Ok(Data { world, samples, rest })
    }

    /// Skinned position of marker `influences` in used frame `f`.
    fn predict(&self, influences: &[Influence], f: usize) -> DVec3 {
        skin(influences, &self.world[f])
    }

    /// The transform (take -> motion frame) that best overlays the measurements on the
    /// skinned positions of `set`.
    fn register(&self, set: &MarkerSet) -> (DQuat, DVec3) {
        let pairs: Vec<(DVec3, DVec3)> = set
            .markers
            .iter()
            .zip(&self.samples)
            .flat_map(|(m, s)| s.iter().map(|&(f, x)| (x, self.predict(&m.influences, f))))
            .collect();
        rigid_fit(&pairs)
    }

    /// Least-squares LBS fit of one marker to weighted joints: the marker's rest position
    /// `r` (offsets `r - rest_k`, the usual LBS parameterisation) minimising
    /// `Σ |Σ_k w_k (R_k (r - P_k) + p_k) - x|²` over its samples. Returns the influences
    /// and the RMS error.
    fn fit(&self, marker: usize, joints: &[(usize, f64)], world: (DQuat, DVec3)) -> (Vec<Influence>, f64) {
        let samples = &self.samples[marker];
        let (q, t) = world;
        let mut ata = DMat3::ZERO;
        let mut atb = DVec3::ZERO;
        let mut system = Vec::with_capacity(samples.len());
        for &(f, x) in samples {
            let x = q * x + t;
            let mut a = DMat3::ZERO;
            let mut c = DVec3::ZERO;
            for &(k, w) in joints {
                let (r, p) = self.world[f][k];
                a += r * w;
                c += (p - r * self.rest[k]) * w;
            }
            ata += a.transpose() * a;
            atb += a.transpose() * (x - c);
            system.push((a, x - c));
        }
        let r = ata.inverse() * atb;
        let sse: f64 = system.iter().map(|(a, b)| (*a * r - *b).length_squared()).sum();
        let influences = joints
            .iter()
            .map(|&(k, w)| Influence { joint: k, weight: w as f32, offset: (r - self.rest[k]).as_vec3() })
            .collect();
        (influences, (sse / samples.len().max(1) as f64).sqrt())
    }

    fn report(&self, set: &MarkerSet, world: (DQuat, DVec3)) -> FitReport {
        let (q, t) = world;
        let markers = set
            .markers
            .iter()
            .zip(&self.samples)
            .map(|(m, s)| {
                let d: Vec<f64> =
                    s.iter().map(|&(f, x)| (q * x + t - self.predict(&m.influences, f)).length()).collect();
                let (rms, max) = if d.is_empty() {
                    (f32::NAN, f32::NAN)
                } else {
                    let ms = d.iter().map(|d| d * d).sum::<f64>() / d.len() as f64;
                    (ms.sqrt() as f32, d.iter().cloned().fold(0.0, f64::max) as f32)
                };
                MarkerFit { name: m.name.clone(), frames: s.len(), rms, max }
            })
            .collect();
        FitReport { markers, world: (q.as_quat(), t.as_vec3()) }
    }
}

/// How well `set` reproduces the markers of `take` on `motion` of the set's rig skeleton:
/// per-marker RMS and largest error. With [`WorldFrame::Fit`], the take is first
/// registered onto the skinned markers (one rigid fit over every marker and frame).
pub fn evaluate(
    set: &MarkerSet,
    skeleton: &Skeleton,
    motion: &Motion,
    take: &MarkerTake,
    options: &CalibrationOptions,
) -> Result<FitReport, MarkerSetError> {
    let data = Data::new(set, skeleton, motion, take, options)?;
    let world = match options.world {
        WorldFrame::Shared => (DQuat::IDENTITY, DVec3::ZERO),
        WorldFrame::Known(q, t) => (q.as_dquat(), t.as_dvec3()),
        WorldFrame::Fit => data.register(set),
    };
    Ok(data.report(set, world))
}

/// Fits the influences of `template`'s markers to reproduce `take` on `motion` of `rig`'s
/// skeleton (as [`crate::retarget::retarget`] makes it). Names, parts and references are
/// kept; the template's joints are the starting point.
///
/// For every marker, the candidates are its template joint and that joint's parent and
/// children: each gets its least-squares offset, and the marker moves to the best one if
/// that lowers the RMS error by `options.min_gain` (one take cannot tell apart joints that
/// barely move against each other, such as the spine's in a walk, and the best fit there
/// is noise; the template's anatomy decides). With `options.blend`, a two-joint blend of
/// that joint with its parent or child (weights on a 0.05 grid) replaces it where it
/// lowers the error by `options.min_gain` again. Returns the fitted set (offsets rounded
/// to 0.1 mm, as written) and its fit.
pub fn calibrate(
    template: &MarkerSet,
    rig: &Rig,
    skeleton: &Skeleton,
    motion: &Motion,
    take: &MarkerTake,
    options: &CalibrationOptions,
) -> Result<(MarkerSet, FitReport), MarkerSetError> {
    template.validate(rig)?;
    if !rig.matches(skeleton) {
        return Err(MarkerSetError::Skeleton(format!("the skeleton does not have rig `{}`'s joints", rig.name())));
    }
    let data = Data::new(template, skeleton, motion, take, options)?;
    for (m, s) in template.markers.iter().zip(&data.samples) {
        if s.len() < MIN_FRAMES {
            return Err(MarkerSetError::TooFewFrames { marker: m.name.clone(), frames: s.len() });
        }
    }
    let joints = rig.joints();
    let neighbours =
        |a: usize| joints[a].parent.into_iter().chain((0..joints.len()).filter(move |&c| joints[c].parent == Some(a)));
    let gain = |better: f64, than: f64| better < than * (1.0 - options.min_gain);
    let single = |set: &mut MarkerSet, world| {
        for (i, (marker, t)) in set.markers.iter_mut().zip(&template.markers).enumerate() {
            let home = t.influences[0].joint;
            let mut best = data.fit(i, &[(home, 1.0)], world);
            for k in neighbours(home) {
                let fit = data.fit(i, &[(k, 1.0)], world);
                if gain(fit.1, best.1) {
                    best = fit;
                }
            }
            marker.influences = best.0;
        }
    };
    let mut set = template.clone();
    let world = match options.world {
        WorldFrame::Shared => (DQuat::IDENTITY, DVec3::ZERO),
        WorldFrame::Known(q, t) => (q.as_dquat(), t.as_dvec3()),
        WorldFrame::Fit => {
            // Alternate registration and marker fits until the offsets settle (to 0.05 mm,
            // half the precision they are written with).
            let mut world = data.register(&set);
            for _ in 0..200 {
                let before = set.clone();
                single(&mut set, world);
                world = data.register(&set);
                let moved = set
                    .markers
                    .iter()
                    .zip(&before.markers)
                    .map(|(a, b)| (a.influences[0].offset - b.influences[0].offset).length())
                    .fold(0.0, f32::max);
                if moved < 5e-5 {
                    break;
                }
            }
            world
        }
    };
    single(&mut set, world);
    if options.blend {
        for (i, marker) in set.markers.iter_mut().enumerate() {
            let a = marker.influences[0].joint;
            let (_, alone) = data.fit(i, &[(a, 1.0)], world);
            let best = neighbours(a)
                .flat_map(|b| (1..20).map(move |s| (b, s as f64 * 0.05)))
                .map(|(b, w)| data.fit(i, &[(a, w), (b, 1.0 - w)], world))
                .min_by(|x, y| x.1.total_cmp(&y.1));
            if let Some((mut influences, rms)) = best
                && gain(rms, alone)
            {
                influences.sort_by(|x, y| y.weight.total_cmp(&x.weight));
                marker.influences = influences;
            }
        }
    }
    for inf in set.markers.iter_mut().flat_map(|m| &mut m.influences) {
        inf.offset = (inf.offset * 1e4).round() / 1e4;
    }
    set.validate(rig)?;
    let world = if options.world == WorldFrame::Fit { data.register(&set) } else { world };
    let report = data.report(&set, world);
    Ok((set, report))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cmu41_anchors_put_joint_markers_beside_their_joints() {
        let rig = Rig::body24();
        let anchors = MarkerSet::cmu41_anchors();
        let find = |marker: &str, joint: &str| {
            anchors.iter().find(|a| a.marker == marker && a.joint == rig.index(joint).unwrap()).unwrap().offset
        };
        // Knee and ankle markers level with their joints (the leg runs along z), a few
        // centimetres out; every marker anchored to the joint it moves with.
        for (marker, joint) in
            [("LKNE", "left_knee"), ("RKNE", "right_knee"), ("LANK", "left_ankle"), ("RANK", "right_ankle")]
        {
            let offset = find(marker, joint);
            assert!(offset.z.abs() < 0.015, "{marker} {offset:?}");
            assert!((0.03..0.09).contains(&offset.truncate().length()), "{marker} {offset:?}");
        }
        let set = MarkerSet::cmu41();
        assert!(
            set.markers.iter().all(|m| anchors.iter().any(|a| a.marker == m.name && a.joint == m.influences[0].joint))
        );
        // Torso markers from where a limb starts, and only those, are limb roots.
        let limb_root = |marker: &str, joint: &str| {
            anchors.iter().find(|a| a.marker == marker && a.joint == rig.index(joint).unwrap()).unwrap().limb_root
        };
        assert!(limb_root("LFWT", "left_hip") && limb_root("CLAV", "right_collar"));
        assert!(!limb_root("LFWT", "spine1") && !limb_root("CLAV", "neck") && !limb_root("LSHO", "left_collar"));
        assert!(!limb_root("LKNE", "left_knee") && !limb_root("LSHO", "left_shoulder"));
        // A thigh marker's place along the thigh grows with the thigh.
        let thigh = anchors.iter().find(|a| a.marker == "LKNE" && a.joint == rig.index("left_hip").unwrap()).unwrap();
        assert_eq!(thigh.scaled_by.map(|(bone, _)| bone), rig.index("left_knee"));
    }

    #[test]
    fn rigid_fit_recovers_a_known_motion() {
        let q = DQuat::from_axis_angle(DVec3::new(0.3, -1.0, 0.4).normalize(), 2.5);
        let t = DVec3::new(0.5, -1.25, 2.0);
        let pairs: Vec<(DVec3, DVec3)> = (0..20)
            .map(|i| {
                let a = DVec3::new((i as f64 * 0.7).sin(), (i as f64 * 1.3).cos(), i as f64 * 0.05);
                (a, q * a + t)
            })
            .collect();
        let (fq, ft) = rigid_fit(&pairs);
        assert!(fq.dot(q).abs() > 1.0 - 1e-12, "{fq:?} {q:?}");
        assert!((ft - t).length() < 1e-10);
        // A half turn (the quaternion's w is 0) is found too.
        let half = DQuat::from_rotation_z(std::f64::consts::PI);
        let pairs: Vec<(DVec3, DVec3)> = pairs.iter().map(|&(a, _)| (a, half * a)).collect();
        assert!(rigid_fit(&pairs).0.dot(half).abs() > 1.0 - 1e-12);
    }

    #[test]
    fn marker_set_errors_say_what_is_wrong() {
        let rig = Rig::body24();
        let set = |markers: &str, references: &str| {
            let json =
                format!(r#"{{"name": "s", "rig": "body24", "references": [{references}], "markers": [{markers}]}}"#);
            MarkerSet::from_json(&json, &rig).map(|_| ()).unwrap_err().to_string()
        };
        let m = |name: &str, influences: &str| {
            format!(r#"{{"name": "{name}", "part": "torso", "influences": [{influences}]}}"#)
        };
        let inf = |joint: &str, w: f32| format!(r#"{{"joint": "{joint}", "weight": {w}, "offset": [0, 0, 0.1]}}"#);
        let ok = [m("A", &inf("pelvis", 1.0)), m("B", &inf("pelvis", 1.0)), m("C", &inf("pelvis", 1.0))].join(",");
        let refs = r#""A", "B", "C""#;
        assert_eq!(
            set(&format!("{ok},{}", m("D", &[inf("pelvis", 0.5), inf("spine1", 0.4)].join(","))), refs),
            "marker `D`: weights sum to 0.9, not 1 (within 0.001)"
        );
        let five = ["pelvis", "spine1", "spine2", "spine3", "neck"].map(|j| inf(j, 0.2)).join(",");
        assert_eq!(set(&format!("{ok},{}", m("D", &five)), refs), "marker `D` has 5 influences (1 to 4 allowed)");
        assert_eq!(set(&format!("{ok},{}", m("D", "")), refs), "marker `D` has 0 influences (1 to 4 allowed)");
        let tail = set(&format!("{ok},{}", m("D", &inf("tail", 1.0))), refs);
        assert!(
            tail.starts_with("marker `D`: rig `body24` has no joint `tail` (its joints: pelvis, left_hip"),
            "{tail}"
        );
        assert_eq!(set(&format!("{ok},{}", m("A", &inf("neck", 1.0))), refs), "marker name `A` is used twice");
        let measured = |bones: &str| {
            let json = format!(r#"{{"name": "s", "rig": "body24", "measured_on": {{{bones}}}, "markers": [{ok}]}}"#);
            MarkerSet::from_json(&json, &rig).map(|_| ()).unwrap_err().to_string()
        };
        assert_eq!(
            measured(r#""pelvis": [0, 0, 0]"#),
            "`measured_on` must give the bone of every joint of the rig: `left_hip` is missing or not a joint of it"
        );
        assert_eq!(
            measured(r#""tail": [0, 0, 0]"#),
            "`measured_on` must give the bone of every joint of the rig: `tail` is missing or not a joint of it"
        );
        assert_eq!(
            set(&format!("{ok},{}", m("D", &[inf("neck", 1.5), inf("head", -0.5)].join(","))), refs),
            "marker `D`: weight -0.5 of joint `head` is not positive"
        );
        assert_eq!(
            set(&format!("{ok},{}", m("D", &[inf("neck", 0.5), inf("neck", 0.5)].join(","))), refs),
            "marker `D` names joint `neck` twice"
        );
        assert_eq!(set(&ok, r#""A", "B", "Z""#), "reference marker `Z` is not a marker of the set");
        assert_eq!(set(&ok, r#""A", "B", "A""#), "reference marker `A` is listed twice");
        assert_eq!(set(&ok, r#""A", "B""#), "rigid registration needs at least 3 reference markers; the set has 2");
        let other = r#"{"name": "s", "rig": "smpl", "references": [], "markers": []}"#;
        assert_eq!(
            MarkerSet::from_json(other, &rig).unwrap_err().to_string(),
            "marker set `s` is for rig `smpl`, not `body24`"
        );
        let e = MarkerSet::from_json(r#"{"name": "s"}"#, &rig).unwrap_err().to_string();
        assert!(e.starts_with("marker-set file: missing field") && e.contains("line 1"), "{e}");
    }

    #[test]
    fn cmu41_dresses_the_template_body() {
        // On body24's rest pose every marker is on its side of the body, between the floor
        // and the head's end site, and within half a metre of the joint it is attached to (a knee
        // marker rides the thigh from the hip).
        let rig = Rig::body24();
        let set = MarkerSet::cmu41();
        let skeleton = rig.skeleton();
        let world = Motion::rest(&skeleton, 120.0, 1).world_transforms(&skeleton, 0);
        let top = world[15].1 + rig.joints()[15].end.unwrap();
        for (m, x) in set.markers.iter().zip(set.markers_world(&world)) {
            match &m.name[..1] {
                "L" => assert!(x.x > 0.02, "{} at {x}", m.name),
                "R" => assert!(x.x < -0.02, "{} at {x}", m.name),
                _ => assert!(x.x.abs() < 0.02, "{} at {x}", m.name),
            }
            assert!(x.z > 0.0 && x.z < top.z, "{} at {x}", m.name);
            assert!(m.influences[0].offset.length() < 0.5, "{}", m.name);
        }
    }

    #[test]
    fn cmu41_round_trips_through_its_file() {
        let rig = Rig::body24();
        let set = MarkerSet::cmu41();
        let names: Vec<&str> = set.markers.iter().map(|m| m.name.as_str()).collect();
        let expected = "LFHD RFHD LBHD RBHD C7 T10 CLAV STRN RBAC LSHO LUPA LELB LFRM LWRA LWRB LFIN RSHO RUPA \
            RELB RFRM RWRA RWRB RFIN LFWT RFWT LBWT RBWT LTHI LKNE LSHN LANK LHEE LTOE LMT5 RTHI RKNE RSHN RANK \
            RHEE RTOE RMT5";
        assert_eq!(names, expected.split_whitespace().collect::<Vec<_>>());
        let refs: Vec<&str> = set.references.iter().map(|&r| names[r]).collect();
        assert_eq!(refs, ["LFWT", "RFWT", "LBWT", "RBWT", "CLAV", "STRN", "C7", "T10"]);
        let back = MarkerSet::from_json(&set.to_json(&rig), &rig).unwrap();
        assert_eq!(back, set);
        assert_eq!(set.to_json(&rig), CMU41, "the shipped file is in to_json's layout");
    }
}
