//! Which joint of a skeleton is which part of a body.
//!
//! The limbs and the head are found by name: a name is tidied (namespace `Name:`, the
//! `mixamorig` / `DEF-` / `ORG-` / `CC_Base_` / `Bip01` prefixes, case and separators
//! dropped), split into a side (`Left…`, `…_l`, `l…`, `….L`) and a core, and the core
//! looked up among the spellings of each part (`UpLeg`, `thigh`, `UpperLeg`, `femur`,
//! `ThighBend`, `hip`...). One table covers HumanIK and Mixamo, the Unreal mannequin,
//! Rigify and its metarig, Character Creator, Daz, 3ds Max Biped, CMU/Acclaim, SMPL and
//! this toolkit's `body24`, since their spellings of a part seldom collide; where they do
//! (`LeftShoulder` is a clavicle in HumanIK, `left_shoulder` an upper arm in SMPL), the
//! parts are tried in an order that settles it (an `arm` takes the upper arm before a
//! `shoulder` can). Each part must also hang below the one before it (a shin below its
//! thigh), so a stray name cannot take a limb.
//!
//! The trunk is found from the tree, not names, since every convention spells it
//! differently (`Spine`, `spine_01`, `spine.001`, `abdomenLower`, `CC_Base_Waist`): the
//! pelvis is where the legs and the head meet, the chest where the arms and the head
//! meet; the spine lies between them, the neck between chest and head, a collar between
//! chest and upper arm.

use mocap_core::Skeleton;
use std::collections::HashMap;

/// Left or right.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Side {
    /// The subject's left.
    Left,
    /// The subject's right.
    Right,
}

impl Side {
    /// Both sides, left first (the order of [`Anatomy::legs`] and [`Anatomy::arms`]).
    pub const BOTH: [Side; 2] = [Side::Left, Side::Right];

    fn word(self) -> &'static str {
        match self {
            Side::Left => "left",
            Side::Right => "right",
        }
    }
}

/// A joint of a limb, named by the bone that starts at it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum LimbJoint {
    /// The hip joint, where the thigh starts.
    Thigh,
    /// The knee, where the shin starts.
    Shin,
    /// The ankle, where the foot starts.
    Foot,
    /// The ball of the foot, where the toes start.
    Toe,
    /// The shoulder joint, where the upper arm starts.
    UpperArm,
    /// The elbow, where the forearm starts.
    Forearm,
    /// The wrist, where the hand starts.
    Hand,
    /// The knuckles or the hand's tip.
    HandEnd,
}

impl LimbJoint {
    /// Found in this order: a part's spellings may be another's later in the list, and the
    /// first to claim a joint keeps it (`ankle` before `foot`, so SMPL's `left_foot` is a
    /// toe; `arm` before `shoulder`, so HumanIK's `LeftShoulder` is left to the collar).
    const ORDER: [LimbJoint; 8] = [
        LimbJoint::Thigh,
        LimbJoint::Shin,
        LimbJoint::Foot,
        LimbJoint::Toe,
        LimbJoint::UpperArm,
        LimbJoint::Forearm,
        LimbJoint::Hand,
        LimbJoint::HandEnd,
    ];

    /// Spellings of the part, tidied (lower case, no separators), most specific first.
    fn spellings(self) -> &'static [&'static str] {
        match self {
            LimbJoint::Thigh => &["upleg", "thigh", "upperleg", "femur", "thighbend", "hip"],
            LimbJoint::Shin => &["leg", "calf", "shin", "lowerleg", "knee", "tibia", "shank"],
            LimbJoint::Foot => &["ankle", "foot"],
            LimbJoint::Toe => &["toebase", "toe", "toes", "ball", "toe0", "foot"],
            LimbJoint::UpperArm => &["arm", "upperarm", "humerus", "shldrbend", "shldr", "shoulder"],
            LimbJoint::Forearm => &["forearm", "lowerarm", "elbow", "radius", "forearmbend"],
            LimbJoint::Hand => &["wrist", "hand"],
            LimbJoint::HandEnd => &["hand", "handend", "fingerbase", "handmiddle1", "middle1", "middle01"],
        }
    }

    /// The part this joint must hang below (on the same side).
    fn below(self) -> Option<LimbJoint> {
        match self {
            LimbJoint::Thigh | LimbJoint::UpperArm => None,
            LimbJoint::Shin => Some(LimbJoint::Thigh),
            LimbJoint::Foot => Some(LimbJoint::Shin),
            LimbJoint::Toe => Some(LimbJoint::Foot),
            LimbJoint::Forearm => Some(LimbJoint::UpperArm),
            LimbJoint::Hand => Some(LimbJoint::Forearm),
            LimbJoint::HandEnd => Some(LimbJoint::Hand),
        }
    }

    /// The `body24` joint of this part (the names a JSON map uses).
    fn body24(self) -> &'static str {
        match self {
            LimbJoint::Thigh => "hip",
            LimbJoint::Shin => "knee",
            LimbJoint::Foot => "ankle",
            LimbJoint::Toe => "foot",
            LimbJoint::UpperArm => "shoulder",
            LimbJoint::Forearm => "elbow",
            LimbJoint::Hand => "wrist",
            LimbJoint::HandEnd => "hand",
        }
    }
}

/// One leg's joints.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Leg {
    /// The hip joint.
    pub thigh: usize,
    /// The knee.
    pub shin: usize,
    /// The ankle.
    pub foot: usize,
    /// The ball of the foot, where the skeleton has one.
    pub toe: Option<usize>,
}

/// One arm's joints.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Arm {
    /// The joints between the chest and the shoulder (a clavicle, usually one).
    pub collar: Vec<usize>,
    /// The shoulder joint.
    pub upper: usize,
    /// The elbow.
    pub fore: usize,
    /// The wrist.
    pub hand: usize,
    /// The knuckles or the hand's tip, where the skeleton has one.
    pub hand_end: Option<usize>,
}

/// A skeleton's body parts, as joint indices.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Anatomy {
    /// Where the legs and the spine meet.
    pub pelvis: usize,
    /// The joints between the pelvis and the chest.
    pub spine: Vec<usize>,
    /// Where the arms and the neck meet (`body24`'s `spine3`).
    pub chest: usize,
    /// The joints between the chest and the head.
    pub neck: Vec<usize>,
    /// The head.
    pub head: usize,
    /// Left leg, right leg.
    pub legs: [Leg; 2],
    /// Left arm, right arm.
    pub arms: [Arm; 2],
}

/// Why a skeleton's body parts cannot be told.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum AnatomyError {
    /// Parts no joint name matched.
    #[error(
        "no joint of the skeleton is the {missing}; its joints are {found}. Name the parts in a map file: a JSON object from joint names to body24 parts, e.g. {{\"leg_joint_L_1\": \"left_hip\", \"leg_joint_L_2\": \"left_knee\"}} (parts: {parts}), given with --map"
    )]
    Missing {
        /// The parts not found, in words.
        missing: String,
        /// The skeleton's joint names.
        found: String,
        /// The part names a map may use.
        parts: String,
    },
    /// A map file that names a joint the skeleton lacks, or a part that does not exist.
    #[error("map: {0}")]
    Map(String),
    /// Parts found but not hung together as a body (a thigh that is not below the pelvis...).
    #[error("{0}")]
    Shape(String),
}

/// Every part name a map may give (`body24`'s joint names).
pub fn part_names() -> Vec<String> {
    let mut names: Vec<String> = ["pelvis", "spine1", "spine2", "spine3", "neck", "head"].map(String::from).into();
    for side in Side::BOTH {
        names.push(format!("{}_collar", side.word()));
        names.extend(LimbJoint::ORDER.iter().map(|p| format!("{}_{}", side.word(), p.body24())));
    }
    names
}

/// A joint name tidied for matching, and how much a match on it is worth: Rigify's
/// deforming `DEF-` bones over its `ORG-` copies, and its `MCH-` mechanism bones never.
fn tidy(name: &str) -> Option<(String, u8)> {
    let mut s = name.rsplit(':').next().unwrap_or(name).to_ascii_lowercase();
    let mut rank = 1;
    for (prefix, r) in
        [("def-", 2), ("def_", 2), ("org-", 0), ("org_", 0), ("cc_base_", 1), ("bip01", 1), ("bip001", 1)]
    {
        if let Some(rest) = s.strip_prefix(prefix) {
            s = rest.to_string();
            rank = r;
        }
    }
    if s.starts_with("mch-") || s.starts_with("mch_") {
        return None;
    }
    if let Some(rest) = s.strip_prefix("mixamorig") {
        s = rest.trim_start_matches(|c: char| c.is_ascii_digit()).to_string();
    }
    let s: String = s.chars().filter(char::is_ascii_alphanumeric).collect();
    Some((s, rank))
}

/// The side and core of a tidied name, if it names a side.
fn split_side(tidied: &str) -> Vec<(Side, &str)> {
    let mut out = Vec::new();
    for side in Side::BOTH {
        let (word, letter) = (side.word(), &side.word()[..1]);
        for core in [
            tidied.strip_prefix(word),
            tidied.strip_suffix(word),
            tidied.strip_prefix(letter),
            tidied.strip_suffix(letter),
        ]
        .into_iter()
        .flatten()
        {
            out.push((side, core));
        }
    }
    out
}

impl Anatomy {
    /// Finds the body parts of `skeleton` by its joint names and tree; `map` (joint name to
    /// `body24` part, as a map file gives it) overrides the names for the joints it names.
    pub fn find(skeleton: &Skeleton, map: &HashMap<String, String>) -> Result<Anatomy, AnatomyError> {
        let n = skeleton.len();
        let mut named: HashMap<String, usize> = HashMap::new();
        for (joint, part) in map {
            let j = skeleton.index(joint).ok_or_else(|| {
                AnatomyError::Map(format!("the skeleton has no joint `{joint}` (mapped to `{part}`)"))
            })?;
            if !part_names().contains(part) {
                return Err(AnatomyError::Map(format!(
                    "`{part}` (for `{joint}`) is not a part; parts: {}",
                    part_names().join(", ")
                )));
            }
            named.insert(part.clone(), j);
        }
        let tidied: Vec<Option<(String, u8)>> = skeleton.joints.iter().map(|j| tidy(&j.name)).collect();
        let mut taken = vec![false; n];
        for &j in named.values() {
            taken[j] = true;
        }
        let is_below = |j: usize, ancestor: usize| {
            let mut a = skeleton.joints[j].parent;
            while let Some(p) = a {
                if p == ancestor {
                    return true;
                }
                a = skeleton.joints[p].parent;
            }
            false
        };
        for side in Side::BOTH {
            for part in LimbJoint::ORDER {
                let key = format!("{}_{}", side.word(), part.body24());
                if named.contains_key(&key) {
                    continue;
                }
                let above = part.below().and_then(|b| named.get(&format!("{}_{}", side.word(), b.body24())).copied());
                let mut best: Option<(usize, usize, u8)> = None; // (spelling rank, joint, name rank)
                for (j, t) in tidied.iter().enumerate() {
                    let Some((t, rank)) = t else { continue };
                    if taken[j] || above.is_some_and(|a| !is_below(j, a)) {
                        continue;
                    }
                    for (s, core) in split_side(t) {
                        if s != side {
                            continue;
                        }
                        if let Some(k) = part.spellings().iter().position(|sp| *sp == core) {
                            let better = best
                                .is_none_or(|(bk, _, br)| (k, std::cmp::Reverse(*rank)) < (bk, std::cmp::Reverse(br)));
                            if better {
                                best = Some((k, j, *rank));
                            }
                        }
                    }
                }
                if let Some((_, j, _)) = best {
                    named.insert(key, j);
                    taken[j] = true;
                }
            }
        }
        if !named.contains_key("head") {
            let head = tidied
                .iter()
                .enumerate()
                // Rigify's metarig has no `head`: its head is the spine's seventh bone.
                .filter(|(j, t)| !taken[*j] && t.as_ref().is_some_and(|(t, _)| t == "head" || t == "spine006"))
                .max_by_key(|(_, t)| t.as_ref().map(|(_, r)| *r));
            if let Some((j, _)) = head {
                named.insert("head".into(), j);
            }
        }
        let required: Vec<String> = ["head".to_string()]
            .into_iter()
            .chain(Side::BOTH.iter().flat_map(|s| {
                [
                    LimbJoint::Thigh,
                    LimbJoint::Shin,
                    LimbJoint::Foot,
                    LimbJoint::UpperArm,
                    LimbJoint::Forearm,
                    LimbJoint::Hand,
                ]
                .map(|p| format!("{}_{}", s.word(), p.body24()))
            }))
            .collect();
        let missing: Vec<String> = required.iter().filter(|k| !named.contains_key(*k)).map(|k| describe(k)).collect();
        if !missing.is_empty() {
            return Err(AnatomyError::Missing {
                missing: missing.join(", "),
                found: skeleton.joints.iter().map(|j| j.name.as_str()).collect::<Vec<_>>().join(", "),
                parts: part_names().join(", "),
            });
        }
        let get = |k: &str| named[k];
        let side_part = |s: Side, p: LimbJoint| named.get(&format!("{}_{}", s.word(), p.body24())).copied();
        let head = get("head");
        let path_up = |from: usize| {
            let mut path = vec![from];
            let mut a = skeleton.joints[from].parent;
            while let Some(p) = a {
                path.push(p);
                a = skeleton.joints[p].parent;
            }
            path
        };
        // The deepest joint above all of `joints` (a joint counts as above itself).
        let meet = |joints: &[usize]| -> Option<usize> {
            let first = path_up(joints[0]);
            first.into_iter().find(|&c| joints[1..].iter().all(|&j| j == c || is_below(j, c)))
        };
        let thighs = Side::BOTH.map(|s| side_part(s, LimbJoint::Thigh).unwrap());
        let uppers = Side::BOTH.map(|s| side_part(s, LimbJoint::UpperArm).unwrap());
        let pelvis = match named.get("pelvis") {
            Some(&p) => p,
            None => meet(&[thighs[0], thighs[1], head])
                .ok_or_else(|| AnatomyError::Shape("the legs and the head are not in one tree".into()))?,
        };
        let chest = match named.get("spine3") {
            Some(&c) => c,
            None => meet(&[uppers[0], uppers[1], head])
                .ok_or_else(|| AnatomyError::Shape("the arms and the head are not in one tree".into()))?,
        };
        // Joints strictly between `top` (above) and `bottom`, top first.
        let between = |top: usize, bottom: usize| -> Result<Vec<usize>, AnatomyError> {
            let path = path_up(bottom);
            let at = path.iter().position(|&j| j == top).ok_or_else(|| {
                AnatomyError::Shape(format!(
                    "`{}` is not below `{}`",
                    skeleton.joints[bottom].name, skeleton.joints[top].name
                ))
            })?;
            Ok(path[1..at].iter().rev().copied().collect())
        };
        for &t in &thighs {
            if !is_below(t, pelvis) {
                return Err(AnatomyError::Shape(format!(
                    "the thigh `{}` is not below the pelvis `{}`",
                    skeleton.joints[t].name, skeleton.joints[pelvis].name
                )));
            }
        }
        let spine = if chest == pelvis { Vec::new() } else { between(pelvis, chest)? };
        let neck = between(chest, head)?;
        let legs = Side::BOTH.map(|s| Leg {
            thigh: side_part(s, LimbJoint::Thigh).unwrap(),
            shin: side_part(s, LimbJoint::Shin).unwrap(),
            foot: side_part(s, LimbJoint::Foot).unwrap(),
            toe: side_part(s, LimbJoint::Toe),
        });
        let mut arms = Vec::with_capacity(2);
        for s in Side::BOTH {
            let upper = side_part(s, LimbJoint::UpperArm).unwrap();
            arms.push(Arm {
                collar: between(chest, upper)?,
                upper,
                fore: side_part(s, LimbJoint::Forearm).unwrap(),
                hand: side_part(s, LimbJoint::Hand).unwrap(),
                hand_end: side_part(s, LimbJoint::HandEnd),
            });
        }
        let arms: [Arm; 2] = arms.try_into().expect("two sides");
        Ok(Anatomy { pelvis, spine, chest, neck, head, legs, arms })
    }

    /// Every joint this anatomy names, each with its part in `body24`'s names (spine,
    /// neck and collar joints numbered along their chains when there are several).
    pub fn parts(&self) -> Vec<(usize, String)> {
        let mut out = vec![(self.pelvis, "pelvis".to_string())];
        let chain = |out: &mut Vec<(usize, String)>, joints: &[usize], name: &str| {
            for (k, &j) in joints.iter().enumerate() {
                out.push((
                    j,
                    if joints.len() == 1 { name.to_string() } else { format!("{name} {}/{}", k + 1, joints.len()) },
                ));
            }
        };
        chain(&mut out, &self.spine, "spine");
        out.push((self.chest, "chest (spine3)".into()));
        chain(&mut out, &self.neck, "neck");
        out.push((self.head, "head".into()));
        for (s, (leg, arm)) in Side::BOTH.iter().zip(self.legs.iter().zip(&self.arms)) {
            let w = s.word();
            out.push((leg.thigh, format!("{w}_hip")));
            out.push((leg.shin, format!("{w}_knee")));
            out.push((leg.foot, format!("{w}_ankle")));
            if let Some(t) = leg.toe {
                out.push((t, format!("{w}_foot (toe)")));
            }
            chain(&mut out, &arm.collar, &format!("{w}_collar"));
            out.push((arm.upper, format!("{w}_shoulder")));
            out.push((arm.fore, format!("{w}_elbow")));
            out.push((arm.hand, format!("{w}_wrist")));
            if let Some(h) = arm.hand_end {
                out.push((h, format!("{w}_hand")));
            }
        }
        out
    }
}

/// A part key (`left_knee`) in words (`left knee (shin)`).
fn describe(key: &str) -> String {
    match key.split_once('_') {
        Some((side, "hip")) => format!("{side} thigh ({key})"),
        Some((side, "knee")) => format!("{side} shin ({key})"),
        Some((side, "ankle")) => format!("{side} foot ({key})"),
        Some((side, "shoulder")) => format!("{side} upper arm ({key})"),
        Some((side, "elbow")) => format!("{side} forearm ({key})"),
        Some((side, "wrist")) => format!("{side} hand ({key})"),
        _ => key.to_string(),
    }
}
