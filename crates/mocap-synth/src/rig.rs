/*!
Rigs and joint maps, described in data so that users can add their own: a *rig* is a
target skeleton (the solver's `body24` template ships with the crate), a *joint map*
says which joint of a source skeleton (a BVH or ASF file's) each rig joint takes its
world position and orientation from ([`crate::retarget`] does the math).

# Rig files
JSON, one object:

```json
{
  "name": "body24",
  "description": "optional free text",
  "joints": [
    { "name": "pelvis",   "parent": null,     "offset": [0.0, 0.0, 1.0],       "part": "torso" },
    { "name": "left_hip", "parent": "pelvis", "offset": [0.08, -0.04, -0.105], "part": "thigh" },
    { "name": "head",     "parent": "pelvis", "offset": [0.0, 0.0, 0.51],     "part": "head", "end": [0.0, 0.0, 0.19] }
  ]
}
```

- `joints` in the order the solver outputs them, every parent before its children, one
  root (`"parent": null`). The root's `offset` is its rest position.
- `offset`: rest offset from the parent in metres, Z up. The rest pose is a **T-pose
  facing -Y with the subject's left at +X**, every joint's rest orientation the
  identity (so offsets are world-aligned). This is how the BVH and ASF readers deliver
  CMU and HDM05 skeletons after their Y-up to Z-up conversion (the toes point to -Y,
  `lThigh`/`lfemur` sit at +X), so source and rig rest poses face the same way.
- `part`: the body part for loss weighting, one of `head`, `shoulder`, `arm`, `wrist`,
  `torso`, `thigh`, `foot` ([`BodyPart`]). `body24` assigns neck and head to `head`,
  the collars to `shoulder`, shoulder and elbow joints to `arm`, wrists and hands to
  `wrist`, pelvis and spine to `torso`, hips and knees to `thigh`, ankles and feet to
  `foot`.
- `end` (optional): the tip of a leaf bone, for display.
- Names starting `left_` and `right_` are mirror pairs: each needs its partner, and the
  partners' parents must be partners too (or the same centre joint). [`crate::retarget::mirror`]
  swaps them.

`body24` (`assets/rigs/body24.json`, [`Rig::body24`]) is the SMPL joint layout: pelvis,
left_hip, right_hip, spine1, left_knee, right_knee, spine2, left_ankle, right_ankle,
spine3, left_foot, right_foot, neck, left_collar, right_collar, head, left_shoulder,
right_shoulder, left_elbow, right_elbow, left_wrist, right_wrist, left_hand, right_hand;
1.75 m to the head's end site, with the mean proportions of the four HDM05 actors and its
joints where the shipped maps put them (see below).

# Joint-map files
JSON, one object; one entry per rig joint, every rig joint mapped:

```json
{
  "name": "cmu_daz",
  "description": "optional free text",
  "rig": "body24",
  "joints": [
    { "target": "pelvis", "source": "hip", "toward": "abdomen", "fraction": 0.6 },
    { "target": "left_hip", "source": "lThigh" },
    { "target": "left_foot", "source": "lFoot", "toward": "End Site", "fraction": 0.7 },
    { "target": "head", "source": "neck", "toward": "head", "fraction": 0.5, "orientation": "head", "note": "free text" }
  ]
}
```

- `source`: the source joint whose world position (and, unless `orientation` says
  otherwise, world orientation) the target joint takes.
- `toward` + `fraction`: instead of the source joint itself, a point fixed to it,
  `fraction` of the way to another joint (or to its `"End Site"`) in the rest pose; it
  moves rigidly with `source`. For rigs with more joints than the source has.
- `orientation`: take the world orientation from another source joint (useful for
  leaves, whose orientation moves no other joint).
- `lengths` (top level, optional): `"source"` (the default) keeps the source skeleton's
  bone lengths; `"rig"` gives every bone the rig template's length in the source's
  direction ([`BoneLengths`]), for a source whose skeleton is not the performer's.

The shipped maps are `cmu_daz` (the 43-joint CMU "Daz" BVH, [`JointMap::cmu_daz`]) and
`acclaim` (the CMU/HDM05 31-bone ASF, [`JointMap::acclaim`]); each explains its
compromises in `note` fields.

## Writing a map
- Which source joint sits where is the point to check: in Acclaim skeletons a bone's
  joint is at its *start* (the knee is where `ltibia` starts), in BVH at the joint's own
  offset. Print the rest positions.
- Positions are kept exactly when every rig bone spans one rotating source joint: the
  point of each child must move rigidly with its parent's orientation source. For a
  joint with one child a constant distance is enough (the retargeting swings the bone
  onto it); a branching joint (pelvis, spine3) needs the rigid case. So a source chain
  with more rotating joints than the rig's keeps only some of their positions: the
  Acclaim spine rotates at the root itself (`lowerback`), so `spine1` sits on the pelvis,
  and its two neck joints leave `head` at mid-neck.
- Marker sets are calibrated against where the maps put joints, so a new map should put
  them at the same anatomical places: the pelvis at the centre of the pelvis, about 10 cm
  above the hip joints; `spine1` on the pelvis; `spine3` about 16 cm below the shoulder
  joints; `neck` and the collars at the base of the neck; `head` at mid-neck; wrists at the
  anatomical wrist (where the wrist markers sit: in Acclaim skeletons that is `lhand`,
  `lwrist` being the forearm's twist); hands at the knuckles; feet at the ball of the
  foot.

# Example
```
use mocap_synth::rig::{BodyPart, JointMap, Rig};

let rig = Rig::body24();
assert_eq!(rig.joints().len(), 24);
assert_eq!(rig.joints()[rig.index("left_knee").unwrap()].part, BodyPart::Thigh);
let skeleton = rig.skeleton();
assert_eq!(skeleton.joints[4].name, "left_knee");
assert_eq!(JointMap::acclaim().source_of("left_knee"), Some("ltibia"));

let bad = r#"{"name": "r", "joints": [{"name": "a", "parent": "b", "offset": [0,0,0], "part": "torso"}]}"#;
assert_eq!(Rig::from_json(bad).unwrap_err().to_string(), "joint `a` has parent `b`, which is not a joint of the rig");
```
*/

use mocap_core::{Joint, Skeleton, Vec3};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;

const BODY24: &str = include_str!("../assets/rigs/body24.json");
const CMU_DAZ: &str = include_str!("../assets/maps/cmu_daz.json");
const ACCLAIM: &str = include_str!("../assets/maps/acclaim.json");

/// The `toward` value that names a source joint's end site rather than another joint
/// (BVH's own keyword, which no BVH or ASF joint can be named).
pub const END_SITE: &str = "End Site";

/// The body part of a joint or marker, which weights its losses (the paper's seven parts).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BodyPart {
    /// Head and neck.
    Head,
    /// Collar bones and the top of the shoulders.
    Shoulder,
    /// Upper arm and forearm.
    Arm,
    /// Wrist and hand.
    Wrist,
    /// Pelvis, spine and chest.
    Torso,
    /// Hips, thighs and knees.
    Thigh,
    /// Ankles and feet.
    Foot,
}

impl BodyPart {
    /// Every part, in the paper's order.
    pub const ALL: [BodyPart; 7] = [
        BodyPart::Head,
        BodyPart::Shoulder,
        BodyPart::Arm,
        BodyPart::Wrist,
        BodyPart::Torso,
        BodyPart::Thigh,
        BodyPart::Foot,
    ];

    /// The lower-case name used in files.
    pub fn name(self) -> &'static str {
        match self {
            BodyPart::Head => "head",
            BodyPart::Shoulder => "shoulder",
            BodyPart::Arm => "arm",
            BodyPart::Wrist => "wrist",
            BodyPart::Torso => "torso",
            BodyPart::Thigh => "thigh",
            BodyPart::Foot => "foot",
        }
    }

    /// The loss weight of the part, the paper's ratio head : shoulder : arm : wrist :
    /// torso : thigh : foot = 8 : 4 : 6 : 10 : 4 : 6 : 10 (section 4.1.2).
    pub fn loss_weight(self) -> f32 {
        match self {
            BodyPart::Head => 8.0,
            BodyPart::Shoulder => 4.0,
            BodyPart::Arm => 6.0,
            BodyPart::Wrist => 10.0,
            BodyPart::Torso => 4.0,
            BodyPart::Thigh => 6.0,
            BodyPart::Foot => 10.0,
        }
    }
}

/// Why a rig or joint-map file, or a map applied to a skeleton, is not usable.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RigError {
    /// The text is not JSON of the expected shape (the message gives line and column).
    #[error("{what} file: {source}")]
    Json {
        /// `rig` or `joint map`.
        what: &'static str,
        /// The parser's error.
        source: serde_json::Error,
    },
    /// The rig has no joints.
    #[error("the rig has no joints")]
    Empty,
    /// Two joints share a name.
    #[error("joint name `{0}` is used twice")]
    DuplicateJoint(String),
    /// A parent name that is no joint.
    #[error("joint `{joint}` has parent `{parent}`, which is not a joint of the rig")]
    UnknownParent {
        /// The child.
        joint: String,
        /// The parent it names.
        parent: String,
    },
    /// Parents that loop.
    #[error("the parents loop: {}", .0.join(" -> "))]
    Cycle(Vec<String>),
    /// A joint listed before its parent.
    #[error("joint `{joint}` comes before its parent `{parent}` (list parents first)")]
    ParentAfterChild {
        /// The child.
        joint: String,
        /// Its parent.
        parent: String,
    },
    /// Not exactly one joint without a parent.
    #[error("a rig needs exactly one root (a joint with `\"parent\": null`); it has {}", if .0.is_empty() { "none".to_string() } else { .0.join(", ") })]
    Roots(Vec<String>),
    /// An offset or end site with a NaN or infinite coordinate.
    #[error("joint `{0}` has a coordinate that is not a finite number")]
    NotFinite(String),
    /// A `left_` joint without its `right_` partner, or the reverse.
    #[error("joint `{joint}` has no mirror partner `{partner}`")]
    Unpaired {
        /// The joint.
        joint: String,
        /// The name its partner must have.
        partner: String,
    },
    /// Mirror partners whose parents are not partners.
    #[error(
        "mirror partners `{left}` and `{right}` have parents that are not partners (`{left_parent}`, `{right_parent}`)"
    )]
    MirrorParents {
        /// The left joint.
        left: String,
        /// The right joint.
        right: String,
        /// The left joint's parent.
        left_parent: String,
        /// The right joint's parent.
        right_parent: String,
    },
    /// A joint map entry that is malformed.
    #[error("joint map `{map}`, target `{target}`: {reason}")]
    BadEntry {
        /// The map's name.
        map: String,
        /// The entry's target joint.
        target: String,
        /// What is wrong.
        reason: String,
    },
    /// A joint map for another rig.
    #[error("joint map `{map}` is for rig `{map_rig}`, not `{rig}`")]
    WrongRig {
        /// The map's name.
        map: String,
        /// The rig the map names.
        map_rig: String,
        /// The rig it was applied to.
        rig: String,
    },
    /// Rig joints the map does not map.
    #[error("joint map `{map}` does not map rig joint(s) {}", .missing.join(", "))]
    Unmapped {
        /// The map's name.
        map: String,
        /// The rig joints without an entry.
        missing: Vec<String>,
    },
    /// A source joint the skeleton lacks.
    #[error("joint map `{map}`, target `{target}`: the source skeleton has no joint `{joint}`")]
    UnknownSource {
        /// The map's name.
        map: String,
        /// The entry's target joint.
        target: String,
        /// The missing source joint.
        joint: String,
    },
}

/// A joint of a rig.
#[derive(Clone, Debug, PartialEq)]
pub struct RigJoint {
    /// Name, as the solver outputs it.
    pub name: String,
    /// Index of the parent joint; `None` for the root.
    pub parent: Option<usize>,
    /// Rest offset from the parent (the root: its rest position), metres, world-aligned.
    pub offset: Vec3,
    /// Body part, for loss weighting.
    pub part: BodyPart,
    /// Tip of a leaf bone, relative to the joint, if given.
    pub end: Option<Vec3>,
}

/// A validated target skeleton: joints parents first, one root, mirror pairs known.
#[derive(Clone, Debug, PartialEq)]
pub struct Rig {
    name: String,
    description: String,
    joints: Vec<RigJoint>,
    mirror: Vec<usize>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RigFile {
    name: String,
    #[serde(default)]
    description: String,
    joints: Vec<JointFile>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct JointFile {
    name: String,
    parent: Option<String>,
    offset: [f32; 3],
    part: BodyPart,
    #[serde(default)]
    end: Option<[f32; 3]>,
}

impl Rig {
    /// Reads and validates a rig file (format in the [module docs](self)).
    pub fn from_json(json: &str) -> Result<Rig, RigError> {
        let file: RigFile = serde_json::from_str(json).map_err(|source| RigError::Json { what: "rig", source })?;
        if file.joints.is_empty() {
            return Err(RigError::Empty);
        }
        let mut index = HashMap::new();
        for (i, j) in file.joints.iter().enumerate() {
            if index.insert(j.name.as_str(), i).is_some() {
                return Err(RigError::DuplicateJoint(j.name.clone()));
            }
            let finite = j.offset.iter().chain(j.end.iter().flatten()).all(|v| v.is_finite());
            if !finite {
                return Err(RigError::NotFinite(j.name.clone()));
            }
        }
        let mut parents = Vec::with_capacity(file.joints.len());
        for j in &file.joints {
            parents.push(match &j.parent {
                None => None,
                Some(p) => Some(
                    *index
                        .get(p.as_str())
                        .ok_or_else(|| RigError::UnknownParent { joint: j.name.clone(), parent: p.clone() })?,
                ),
            });
        }
        let name = |i: usize| file.joints[i].name.clone();
        // Cycles first: a loop also lists some child before its parent, and naming the
        // loop says more.
        for start in 0..parents.len() {
            let mut path = vec![start];
            let mut at = start;
            while let Some(p) = parents[at] {
                if let Some(k) = path.iter().position(|&q| q == p) {
                    let mut names: Vec<String> = path[k..].iter().map(|&i| name(i)).collect();
                    names.push(name(p));
                    return Err(RigError::Cycle(names));
                }
                path.push(p);
                at = p;
            }
        }
        for (i, p) in parents.iter().enumerate() {
            if let Some(p) = *p
                && p > i
            {
                return Err(RigError::ParentAfterChild { joint: name(i), parent: name(p) });
            }
        }
        let roots: Vec<String> = (0..parents.len()).filter(|&i| parents[i].is_none()).map(name).collect();
        if roots.len() != 1 {
            return Err(RigError::Roots(roots));
        }
        let mirror = mirror_table(&file.joints, &parents, &index)?;
        let joints = file
            .joints
            .into_iter()
            .zip(parents)
            .map(|(j, parent)| RigJoint {
                name: j.name,
                parent,
                offset: Vec3::from_array(j.offset),
                part: j.part,
                end: j.end.map(Vec3::from_array),
            })
            .collect();
        Ok(Rig { name: file.name, description: file.description, joints, mirror })
    }

    /// The solver's 24-joint template (`assets/rigs/body24.json`, compiled in).
    pub fn body24() -> Rig {
        Rig::from_json(BODY24).expect("the shipped body24 rig is valid (tested)")
    }

    /// The rig's name (`body24`).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The file's free description.
    pub fn description(&self) -> &str {
        &self.description
    }

    /// The joints, parents first.
    pub fn joints(&self) -> &[RigJoint] {
        &self.joints
    }

    /// Index of the joint with this name.
    pub fn index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// The mirror partner of a joint (`left_hip` for `right_hip`); centre joints are
    /// their own partners.
    pub fn mirror_of(&self, joint: usize) -> usize {
        self.mirror[joint]
    }

    /// The rig as a skeleton in its rest pose.
    pub fn skeleton(&self) -> Skeleton {
        Skeleton {
            joints: self
                .joints
                .iter()
                .map(|j| Joint { name: j.name.clone(), parent: j.parent, offset: j.offset, end_site: j.end })
                .collect(),
        }
    }

    /// Whether a skeleton has this rig's joints (same names, same parents, same order),
    /// as [`crate::retarget::retarget`] makes them.
    pub fn matches(&self, skeleton: &Skeleton) -> bool {
        skeleton.joints.len() == self.joints.len()
            && skeleton.joints.iter().zip(&self.joints).all(|(s, r)| s.name == r.name && s.parent == r.parent)
    }
}

/// The partner of every joint (`left_*` <-> `right_*`, others themselves), checking that
/// partners' parents are partners so that swapping keeps the hierarchy.
fn mirror_table(
    joints: &[JointFile],
    parents: &[Option<usize>],
    index: &HashMap<&str, usize>,
) -> Result<Vec<usize>, RigError> {
    let partner_name = |name: &str| {
        if let Some(rest) = name.strip_prefix("left_") {
            Some(format!("right_{rest}"))
        } else {
            name.strip_prefix("right_").map(|rest| format!("left_{rest}"))
        }
    };
    let mut mirror: Vec<usize> = (0..joints.len()).collect();
    for (i, j) in joints.iter().enumerate() {
        if let Some(partner) = partner_name(&j.name) {
            mirror[i] = *index
                .get(partner.as_str())
                .ok_or_else(|| RigError::Unpaired { joint: j.name.clone(), partner: partner.clone() })?;
        }
    }
    for i in 0..joints.len() {
        let m = mirror[i];
        let ok = match (parents[i], parents[m]) {
            (Some(p), Some(q)) => mirror[p] == q,
            (None, None) => true,
            _ => false,
        };
        if !ok {
            let parent = |k: usize| parents[k].map_or("(none)".to_string(), |p| joints[p].name.clone());
            return Err(RigError::MirrorParents {
                left: joints[i].name.clone(),
                right: joints[m].name.clone(),
                left_parent: parent(i),
                right_parent: parent(m),
            });
        }
    }
    Ok(mirror)
}

/// Where a rig joint sits on the source skeleton: a source joint, or a point fixed to it.
#[derive(Clone, Debug, PartialEq)]
pub struct MapEntry {
    /// The rig joint.
    pub target: String,
    /// The source joint it follows.
    pub source: String,
    /// A point `fraction` of the way from `source` to this joint (or [`END_SITE`]) in the
    /// rest pose, instead of `source` itself.
    pub toward: Option<(String, f32)>,
    /// The source joint whose world orientation the rig joint takes, when not `source`.
    pub orientation: Option<String>,
}

/// Which source joint each rig joint follows (format in the [module docs](self)).
#[derive(Clone, Debug, PartialEq)]
pub struct JointMap {
    /// The map's name (`cmu_daz`).
    pub name: String,
    /// Free description.
    pub description: String,
    /// The rig it maps onto.
    pub rig: String,
    /// One entry per rig joint.
    pub entries: Vec<MapEntry>,
    /// Whose bone lengths the retargeted skeleton keeps.
    pub lengths: BoneLengths,
}

/// Whose bone lengths a retargeted skeleton keeps (a map file's `"lengths"`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BoneLengths {
    /// The source skeleton's: a performer's own proportions (the default).
    #[default]
    Source,
    /// The rig template's, each bone keeping the source's direction: for sources whose
    /// skeleton is a stock figure rather than the performer (the CMU Daz release's one
    /// Aiko3 body, whose shin is 23% longer than its thigh).
    Rig,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MapFile {
    name: String,
    #[serde(default)]
    description: String,
    rig: String,
    #[serde(default)]
    lengths: BoneLengths,
    joints: Vec<EntryFile>,
    // An explanation for people; kept out of the model.
    #[serde(default, rename = "note")]
    _note: Option<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct EntryFile {
    target: String,
    source: String,
    #[serde(default)]
    toward: Option<String>,
    #[serde(default)]
    fraction: Option<f32>,
    #[serde(default)]
    orientation: Option<String>,
    // Explanations for people; kept out of the model.
    #[serde(default, rename = "note")]
    _note: Option<String>,
}

/// A map entry resolved against a source skeleton (indices into it).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Resolved {
    /// The source joint whose transform carries the point.
    pub joint: usize,
    /// The point in that joint's frame (its rest frame is world-aligned).
    pub point: Vec3,
    /// The source joint giving the orientation.
    pub orientation: usize,
}

impl JointMap {
    /// Reads a joint-map file, checking its shape (names are checked against a rig and a
    /// skeleton when it is applied).
    pub fn from_json(json: &str) -> Result<JointMap, RigError> {
        let file: MapFile =
            serde_json::from_str(json).map_err(|source| RigError::Json { what: "joint map", source })?;
        let bad = |target: &str, reason: &str| RigError::BadEntry {
            map: file.name.clone(),
            target: target.to_string(),
            reason: reason.to_string(),
        };
        let mut entries: Vec<MapEntry> = Vec::with_capacity(file.joints.len());
        for e in &file.joints {
            if entries.iter().any(|x| x.target == e.target) {
                return Err(bad(&e.target, "mapped twice"));
            }
            let toward = match (&e.toward, e.fraction) {
                (None, None) => None,
                (Some(t), Some(f)) if f.is_finite() => Some((t.clone(), f)),
                (Some(_), Some(_)) => return Err(bad(&e.target, "`fraction` is not a finite number")),
                (Some(_), None) => return Err(bad(&e.target, "`toward` needs a `fraction`")),
                (None, Some(_)) => return Err(bad(&e.target, "`fraction` without `toward`")),
            };
            entries.push(MapEntry {
                target: e.target.clone(),
                source: e.source.clone(),
                toward,
                orientation: e.orientation.clone(),
            });
        }
        Ok(JointMap { name: file.name, description: file.description, rig: file.rig, entries, lengths: file.lengths })
    }

    /// The map for the 43-joint CMU "Daz" BVH release (`assets/maps/cmu_daz.json`).
    pub fn cmu_daz() -> JointMap {
        JointMap::from_json(CMU_DAZ).expect("the shipped cmu_daz map is valid (tested)")
    }

    /// The map for CMU/HDM05 Acclaim ASF skeletons (`assets/maps/acclaim.json`).
    pub fn acclaim() -> JointMap {
        JointMap::from_json(ACCLAIM).expect("the shipped acclaim map is valid (tested)")
    }

    /// The source joint a rig joint follows.
    pub fn source_of(&self, target: &str) -> Option<&str> {
        self.entries.iter().find(|e| e.target == target).map(|e| e.source.as_str())
    }

    /// Resolves every rig joint's entry against a source skeleton, in rig order.
    pub(crate) fn resolve(&self, source: &Skeleton, rig: &Rig) -> Result<Vec<Resolved>, RigError> {
        if self.rig != rig.name {
            return Err(RigError::WrongRig {
                map: self.name.clone(),
                map_rig: self.rig.clone(),
                rig: rig.name.clone(),
            });
        }
        if let Some(e) = self.entries.iter().find(|e| rig.index(&e.target).is_none()) {
            return Err(RigError::BadEntry {
                map: self.name.clone(),
                target: e.target.clone(),
                reason: format!("rig `{}` has no such joint", rig.name),
            });
        }
        let missing: Vec<String> =
            rig.joints.iter().filter(|j| self.source_of(&j.name).is_none()).map(|j| j.name.clone()).collect();
        if !missing.is_empty() {
            return Err(RigError::Unmapped { map: self.name.clone(), missing });
        }
        let rest = source.rest_positions();
        let find = |target: &str, joint: &str| {
            source.index(joint).ok_or_else(|| RigError::UnknownSource {
                map: self.name.clone(),
                target: target.to_string(),
                joint: joint.to_string(),
            })
        };
        rig.joints
            .iter()
            .map(|rj| {
                let e = self.entries.iter().find(|e| e.target == rj.name).expect("checked above");
                let joint = find(&e.target, &e.source)?;
                let point = match &e.toward {
                    None => Vec3::ZERO,
                    Some((to, fraction)) if to == END_SITE => {
                        let end = source.joints[joint].end_site.ok_or_else(|| RigError::BadEntry {
                            map: self.name.clone(),
                            target: e.target.clone(),
                            reason: format!("source joint `{}` has no end site", e.source),
                        })?;
                        end * *fraction
                    }
                    Some((to, fraction)) => (rest[find(&e.target, to)?] - rest[joint]) * *fraction,
                };
                let orientation = match &e.orientation {
                    None => joint,
                    Some(o) => find(&e.target, o)?,
                };
                Ok(Resolved { joint, point, orientation })
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rig(joints: &str) -> Result<Rig, RigError> {
        Rig::from_json(&format!(r#"{{"name": "t", "joints": [{joints}]}}"#))
    }

    fn joint(name: &str, parent: Option<&str>) -> String {
        let parent = parent.map_or("null".to_string(), |p| format!("\"{p}\""));
        format!(r#"{{"name": "{name}", "parent": {parent}, "offset": [0, 0, 1], "part": "torso"}}"#)
    }

    #[test]
    fn body24_is_the_issue_layout() {
        let rig = Rig::body24();
        let expected = [
            ("pelvis", None),
            ("left_hip", Some("pelvis")),
            ("right_hip", Some("pelvis")),
            ("spine1", Some("pelvis")),
            ("left_knee", Some("left_hip")),
            ("right_knee", Some("right_hip")),
            ("spine2", Some("spine1")),
            ("left_ankle", Some("left_knee")),
            ("right_ankle", Some("right_knee")),
            ("spine3", Some("spine2")),
            ("left_foot", Some("left_ankle")),
            ("right_foot", Some("right_ankle")),
            ("neck", Some("spine3")),
            ("left_collar", Some("spine3")),
            ("right_collar", Some("spine3")),
            ("head", Some("neck")),
            ("left_shoulder", Some("left_collar")),
            ("right_shoulder", Some("right_collar")),
            ("left_elbow", Some("left_shoulder")),
            ("right_elbow", Some("right_shoulder")),
            ("left_wrist", Some("left_elbow")),
            ("right_wrist", Some("right_elbow")),
            ("left_hand", Some("left_wrist")),
            ("right_hand", Some("right_wrist")),
        ];
        assert_eq!(rig.joints().len(), expected.len());
        for (j, (name, parent)) in rig.joints().iter().zip(expected) {
            assert_eq!(j.name, name);
            assert_eq!(j.parent.map(|p| rig.joints()[p].name.as_str()), parent, "{name}");
        }
        let s = rig.skeleton();
        s.validate().unwrap();
        assert!(rig.matches(&s));
        // Standing on the floor, head top at about 1.75 m, facing -Y with the left at +X.
        let rest = s.rest_positions();
        let at = |n: &str| rest[rig.index(n).unwrap()];
        let top = at("head") + rig.joints()[rig.index("head").unwrap()].end.unwrap();
        assert!((top.z - 1.75).abs() < 0.02, "{top}");
        assert!(at("left_foot").z >= 0.0 && at("left_foot").z < 0.05);
        assert!(at("left_hip").x > 0.0 && at("left_wrist").x > 0.5);
        assert!(at("left_foot").y < at("left_ankle").y);
        assert_eq!(rig.mirror_of(rig.index("left_elbow").unwrap()), rig.index("right_elbow").unwrap());
        assert_eq!(rig.mirror_of(0), 0);
        // Mirror partners are reflections of each other across x = 0.
        for (i, j) in rig.joints().iter().enumerate() {
            let m = &rig.joints()[rig.mirror_of(i)];
            assert_eq!(j.offset * Vec3::new(-1.0, 1.0, 1.0), m.offset, "{}", j.name);
            assert_eq!(j.part, m.part);
        }
    }

    #[test]
    fn rig_errors_say_what_is_wrong() {
        let err = |joints: &[String]| rig(&joints.join(",")).unwrap_err().to_string();
        assert_eq!(err(&[joint("a", None), joint("a", Some("a"))]), "joint name `a` is used twice");
        assert_eq!(
            err(&[joint("a", None), joint("b", Some("c"))]),
            "joint `b` has parent `c`, which is not a joint of the rig"
        );
        assert_eq!(
            err(&[joint("r", None), joint("a", Some("b")), joint("b", Some("a"))]),
            "the parents loop: a -> b -> a"
        );
        assert_eq!(
            err(&[joint("b", Some("a")), joint("a", None)]),
            "joint `b` comes before its parent `a` (list parents first)"
        );
        assert!(err(&[joint("a", None), joint("b", None)]).contains("exactly one root"));
        assert_eq!(
            err(&[joint("r", None), joint("left_arm", Some("r"))]),
            "joint `left_arm` has no mirror partner `right_arm`"
        );
        assert!(
            err(&[joint("r", None), joint("x", Some("r")), joint("left_a", Some("r")), joint("right_a", Some("x"))])
                .starts_with("mirror partners `left_a` and `right_a`")
        );
        let e = rig(r#"{"name": "a", "parent": null, "offset": [0, 0], "part": "torso"}"#).unwrap_err().to_string();
        assert!(e.starts_with("rig file: ") && e.contains("line 1"), "{e}");
        let e = rig(r#"{"name": "a", "parent": null, "offset": [0, 0, 0], "part": "tail"}"#).unwrap_err().to_string();
        assert!(e.contains("unknown variant `tail`"), "{e}");
        assert_eq!(rig("").unwrap_err().to_string(), "the rig has no joints");
    }

    #[test]
    fn map_errors_say_what_is_wrong() {
        let map =
            |entries: &str| JointMap::from_json(&format!(r#"{{"name": "m", "rig": "body24", "joints": [{entries}]}}"#));
        let e = map(r#"{"target": "pelvis", "source": "hip"}, {"target": "pelvis", "source": "x"}"#);
        assert_eq!(e.unwrap_err().to_string(), "joint map `m`, target `pelvis`: mapped twice");
        let e = map(r#"{"target": "pelvis", "source": "hip", "toward": "x"}"#);
        assert_eq!(e.unwrap_err().to_string(), "joint map `m`, target `pelvis`: `toward` needs a `fraction`");
        let rig = Rig::body24();
        let skeleton = rig.skeleton();
        let e = map(r#"{"target": "pelvis", "source": "pelvis"}"#).unwrap().resolve(&skeleton, &rig).unwrap_err();
        assert!(
            e.to_string().starts_with("joint map `m` does not map rig joint(s) left_hip, right_hip, spine1"),
            "{e}"
        );
        let e = JointMap::cmu_daz().resolve(&skeleton, &rig).unwrap_err();
        assert_eq!(e.to_string(), "joint map `cmu_daz`, target `pelvis`: the source skeleton has no joint `hip`");
        let mut other = rig.clone();
        other.name = "other".into();
        let e = JointMap::acclaim().resolve(&skeleton, &other).unwrap_err();
        assert_eq!(e.to_string(), "joint map `acclaim` is for rig `body24`, not `other`");
    }

    #[test]
    fn points_toward_joints_and_end_sites() {
        // The identity map of body24 onto itself, with two points moved.
        let rig = Rig::body24();
        let mut entries: Vec<String> =
            rig.joints().iter().map(|j| format!(r#"{{"target": "{0}", "source": "{0}"}}"#, j.name)).collect();
        entries[9] = r#"{"target": "spine3", "source": "spine2", "toward": "neck", "fraction": 0.5}"#.into();
        entries[15] =
            r#"{"target": "head", "source": "head", "toward": "End Site", "fraction": 0.5, "orientation": "neck"}"#
                .into();
        let json = format!(r#"{{"name": "id", "rig": "body24", "joints": [{}]}}"#, entries.join(","));
        let resolved = JointMap::from_json(&json).unwrap().resolve(&rig.skeleton(), &rig).unwrap();
        let rest = rig.skeleton().rest_positions();
        assert_eq!(resolved[9].joint, 6);
        assert!((resolved[9].point - (rest[12] - rest[6]) * 0.5).length() < 1e-6);
        assert_eq!(resolved[15].point, Vec3::new(0.0, 0.0, 0.13));
        assert_eq!(resolved[15].orientation, 12);
        assert_eq!(resolved[3].point, Vec3::ZERO);
    }

    #[test]
    fn body_part_weights_are_the_papers() {
        let w: Vec<f32> = BodyPart::ALL.iter().map(|p| p.loss_weight()).collect();
        assert_eq!(w, [8.0, 4.0, 6.0, 10.0, 4.0, 6.0, 10.0]);
        assert_eq!(serde_json::to_string(&BodyPart::Wrist).unwrap(), "\"wrist\"");
        assert!(BodyPart::ALL.iter().all(|p| serde_json::to_string(p).unwrap() == format!("\"{}\"", p.name())));
    }
}
