//! Axes and units from the body: which way is up and what the length unit is, read off a
//! take's labelled head and foot markers, for files that declare neither (or declare them
//! wrongly). Pure functions, no I/O.
//!
//! The vertical is the direction from the feet to the head: per frame where at least one
//! head-ish and one foot-ish marker are measured, the vector from the mean foot marker to
//! the mean head marker; its median over frames, component by component, picks one of
//! ±X, ±Y, ±Z. The size is the median length of that vector (a standing adult is about
//! 1.5-1.7 m from forehead to toe markers); a size some power of ten (or an inch ratio)
//! away from human says the unit was misread.
//!
//! [`body_assumption`] decides, from what the take says about how its conventions were
//! stated ([`MarkerTake::declared`]), whether the body overrules them, and
//! [`MarkerTake::assumed`] applies the result (one rotation and one scale of every
//! position, in memory).

use crate::take::{MarkerTake, split_subject};
use crate::units::{LengthUnit, UpAxis};
use glam::{Mat3, Quat, Vec3};
use std::fmt;

/// How a take's unit or up axis came to be what it is.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Declaration {
    /// The file says nothing and the reader picked its default (C3D without `POINT:UNITS`
    /// or `POINT:Y_SCREEN`).
    Assumed,
    /// The file states it (C3D `POINT:UNITS`, `POINT:Y_SCREEN`; TRC `Units`).
    File,
    /// The format fixes it without the file saying so (TRC is Y up).
    Format,
    /// The program built the take in memory in metres, Z up (a DCC scene, a generator).
    #[default]
    Caller,
    /// The user said so (`--up`, `--units`): never second-guessed.
    User,
}

impl Declaration {
    /// Whether the body may overrule it at all (everything but [`Declaration::User`]).
    pub fn may_be_inferred(self) -> bool {
        self != Declaration::User
    }
}

/// How a take's unit and up axis were stated.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct Declared {
    /// The length unit.
    pub unit: Declaration,
    /// The up axis.
    pub up: Declaration,
}

/// One of the six axis directions.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum SignedAxis {
    /// +X.
    PosX,
    /// -X.
    NegX,
    /// +Y.
    PosY,
    /// -Y.
    NegY,
    /// +Z.
    PosZ,
    /// -Z.
    NegZ,
}

impl SignedAxis {
    /// All six, +X first.
    pub const ALL: [SignedAxis; 6] =
        [SignedAxis::PosX, SignedAxis::NegX, SignedAxis::PosY, SignedAxis::NegY, SignedAxis::PosZ, SignedAxis::NegZ];

    /// The unit vector.
    pub fn vector(self) -> Vec3 {
        match self {
            SignedAxis::PosX => Vec3::X,
            SignedAxis::NegX => Vec3::NEG_X,
            SignedAxis::PosY => Vec3::Y,
            SignedAxis::NegY => Vec3::NEG_Y,
            SignedAxis::PosZ => Vec3::Z,
            SignedAxis::NegZ => Vec3::NEG_Z,
        }
    }

    /// The axis nearest a direction (the largest component, with its sign).
    pub fn nearest(v: Vec3) -> SignedAxis {
        let a = v.abs();
        if a.x >= a.y && a.x >= a.z {
            if v.x >= 0.0 { SignedAxis::PosX } else { SignedAxis::NegX }
        } else if a.y >= a.z {
            if v.y >= 0.0 { SignedAxis::PosY } else { SignedAxis::NegY }
        } else if v.z >= 0.0 {
            SignedAxis::PosZ
        } else {
            SignedAxis::NegZ
        }
    }

    /// The positive axis this is, if it is one.
    pub fn positive(self) -> Option<UpAxis> {
        match self {
            SignedAxis::PosX => Some(UpAxis::X),
            SignedAxis::PosY => Some(UpAxis::Y),
            SignedAxis::PosZ => Some(UpAxis::Z),
            _ => None,
        }
    }

    /// The proper rotation (a signed permutation, never a mirror) taking this axis to +Z:
    /// for the positive axes the same as [`UpAxis::to_z_up`]; -Z turns half a turn about X.
    pub fn rotation_to_z_up(self) -> Mat3 {
        // Rows: the new x, y, z in terms of the old coordinates.
        let rows = match self {
            SignedAxis::PosX => [Vec3::Y, Vec3::Z, Vec3::X],
            SignedAxis::NegX => [Vec3::NEG_Y, Vec3::Z, Vec3::NEG_X],
            SignedAxis::PosY => [Vec3::X, Vec3::NEG_Z, Vec3::Y],
            SignedAxis::NegY => [Vec3::X, Vec3::Z, Vec3::NEG_Y],
            SignedAxis::PosZ => [Vec3::X, Vec3::Y, Vec3::Z],
            SignedAxis::NegZ => [Vec3::X, Vec3::NEG_Y, Vec3::NEG_Z],
        };
        Mat3::from_cols(rows[0], rows[1], rows[2]).transpose()
    }
}

impl fmt::Display for SignedAxis {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            SignedAxis::PosX => "X",
            SignedAxis::NegX => "-X",
            SignedAxis::PosY => "Y",
            SignedAxis::NegY => "-Y",
            SignedAxis::PosZ => "Z",
            SignedAxis::NegZ => "-Z",
        })
    }
}

/// A label without its subject prefix, upper case, letters and digits only.
fn label_key(label: &str) -> String {
    split_subject(label).1.chars().filter(char::is_ascii_alphanumeric).map(|c| c.to_ascii_uppercase()).collect()
}

/// Whether a label names a marker on the head, across common suits: Vicon/CMU LFHD RFHD
/// LBHD RBHD, ARIEL, *HEAD*, Motion Analysis THEA/FHEA/RHEA, Qualisys L_HDF/L_HDB... A
/// `Subject:` prefix and case are ignored.
pub fn is_head_label(label: &str) -> bool {
    let k = label_key(label);
    !k.is_empty()
        && (k.contains("HEAD")
            || k == "ARIEL"
            || k == "VERTEX"
            || k.ends_with("HD")
            || k.contains("HDF")
            || k.contains("HDB")
            || (k.ends_with("HEA") && k.len() <= 5))
}

/// Whether a label names a marker on a foot: *TOE*, *HEE* (heel), *HEL*, *ANK*, *MT1*,
/// *MT2*, *MT5* (metatarsals), *FM1*, *FM2*, *FM5*, *FCC* (Qualisys calcaneus), L.TO/R.TO...
/// A `Subject:` prefix and case are ignored.
pub fn is_foot_label(label: &str) -> bool {
    let k = label_key(label);
    if k.is_empty() || is_head_label(label) {
        return false;
    }
    ["TOE", "HEE", "HEL", "ANK", "MT1", "MT2", "MT5", "FM1", "FM2", "FM5", "FCC"].iter().any(|p| k.contains(p))
        || k == "LTO"
        || k == "RTO"
}

/// What the labelled body says about a take's axes and size, in the take's own (Z-up,
/// metre) coordinates as read.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodyAxes {
    /// The direction from feet to head.
    pub up: SignedAxis,
    /// How clearly: the median feet-to-head component along `up` over the median
    /// feet-to-head distance (1: upright in every frame; under 0.5: no clear vertical).
    pub clarity: f64,
    /// The median feet-to-head distance, in the take's metres (about 1.6 for an adult
    /// read in the right unit).
    pub height: f64,
    /// Frames where both a head and a foot marker were measured.
    pub frames: usize,
}

/// Reads the vertical and the size off the markers `is_head` and `is_foot` pick out (see
/// [`is_head_label`], [`is_foot_label`]); `None` without a frame where both are seen.
pub fn infer_body_axes(
    take: &MarkerTake,
    is_head: impl Fn(&str) -> bool,
    is_foot: impl Fn(&str) -> bool,
) -> Option<BodyAxes> {
    let heads: Vec<usize> = (0..take.labels.len()).filter(|&i| is_head(&take.labels[i])).collect();
    let feet: Vec<usize> = (0..take.labels.len()).filter(|&i| is_foot(&take.labels[i])).collect();
    if heads.is_empty() || feet.is_empty() {
        return None;
    }
    let mean = |f: usize, set: &[usize]| {
        let (sum, n) = set
            .iter()
            .filter_map(|&m| take.position(f, m))
            .filter(|p| p.is_finite())
            .fold((glam::DVec3::ZERO, 0usize), |(s, n), p| (s + p.as_dvec3(), n + 1));
        (n > 0).then(|| sum / n as f64)
    };
    let d: Vec<glam::DVec3> =
        (0..take.frames).filter_map(|f| Some(mean(f, &heads)? - mean(f, &feet)?)).filter(|v| v.is_finite()).collect();
    if d.is_empty() {
        return None;
    }
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        let n = v.len();
        if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) }
    };
    let m = glam::DVec3::new(
        median(d.iter().map(|v| v.x).collect()),
        median(d.iter().map(|v| v.y).collect()),
        median(d.iter().map(|v| v.z).collect()),
    );
    let height = median(d.iter().map(|v| v.length()).collect());
    let up = SignedAxis::nearest(m.as_vec3());
    let along = m.dot(up.vector().as_dvec3());
    let clarity = if height > 0.0 { (along / height).clamp(0.0, 1.0) } else { 0.0 };
    Some(BodyAxes { up, clarity, height, frames: d.len() })
}

/// Below this [`BodyAxes::clarity`] the body says nothing about the vertical.
pub const MIN_CLARITY: f64 = 0.5;

/// Feet-to-head sizes (metres) accepted as a person without question.
pub const PLAUSIBLE_HEIGHT: (f64, f64) = (0.5, 3.0);

/// Feet-to-head sizes (metres) a corrected unit must land in (a standing human).
pub const HUMAN_HEIGHT: (f64, f64) = (1.0, 2.2);

/// What the body overruled: a rotation and a scale for every position, and why.
#[derive(Clone, Debug, PartialEq)]
pub struct Assumption {
    /// Rotation applied to every (already scaled) position.
    pub rotation: Mat3,
    /// Factor applied to every position first (1 when the unit stands).
    pub scale: f32,
    /// The file axis found to point up, where the axes were overruled (in the file's own
    /// coordinates when the reader's conversion can be undone, else the take's).
    pub up: Option<SignedAxis>,
    /// The unit found, where it was overruled.
    pub unit: Option<LengthUnit>,
    /// One human sentence per overruled convention, without a path
    /// ("declares no axes; the labelled body says Y is up; solved with Y up (override
    /// with --up)").
    pub warnings: Vec<String>,
}

impl Assumption {
    /// The rotation as a quaternion, for orientations.
    pub fn quat(&self) -> Quat {
        Quat::from_mat3(&self.rotation)
    }
}

/// The take's axis `v` (internal coordinates, as read) in the file's own coordinates.
fn file_axis(take: &MarkerTake, v: SignedAxis) -> SignedAxis {
    SignedAxis::nearest(take.source.up.from_z_up(v.vector()))
}

/// Whether the labelled body overrules the take's up axis or unit, and how (see the module
/// documentation): where the axis or unit was not declared ([`Declaration::Assumed`]) or
/// the body contradicts it (head not above the feet along +Z; a size no human has), and
/// the user did not state it ([`Declaration::User`]). `None` when everything stands.
pub fn body_assumption(take: &MarkerTake) -> Option<Assumption> {
    let declared = take.declared;
    if !declared.up.may_be_inferred() && !declared.unit.may_be_inferred() {
        return None;
    }
    let body = infer_body_axes(take, is_head_label, is_foot_label)?;
    let mut out = Assumption { rotation: Mat3::IDENTITY, scale: 1.0, up: None, unit: None, warnings: Vec::new() };

    if declared.up.may_be_inferred() && body.clarity >= MIN_CLARITY && body.up != SignedAxis::PosZ {
        let found = file_axis(take, body.up);
        let said = match declared.up {
            Declaration::Assumed => "declares no axes".to_string(),
            Declaration::File => format!("declares {} up", file_axis(take, SignedAxis::PosZ)),
            Declaration::Format => format!("is {} up by its format's convention", file_axis(take, SignedAxis::PosZ)),
            Declaration::Caller | Declaration::User => "is given as Z up".to_string(),
        };
        let contradiction = if declared.up == Declaration::Assumed { "" } else { " instead" };
        out.rotation = body.up.rotation_to_z_up();
        out.up = Some(found);
        out.warnings.push(format!(
            "{said}; the labelled body says {found} is up{contradiction} (head {:.0}% of its distance from the feet \
             along {found}, {} frames); solved with {found} up (override with --up)",
            100.0 * body.clarity,
            body.frames
        ));
    }

    let (lo, hi) = PLAUSIBLE_HEIGHT;
    if declared.unit.may_be_inferred() && body.height > 0.0 && !(lo..=hi).contains(&body.height) {
        let read = take.source.unit;
        let target = (HUMAN_HEIGHT.0 * HUMAN_HEIGHT.1).sqrt();
        let best = [LengthUnit::Millimetre, LengthUnit::Centimetre, LengthUnit::Metre, LengthUnit::Inch]
            .into_iter()
            .filter(|&u| u != read)
            .map(|u| (u, body.height * u.metres() / read.metres()))
            .filter(|&(_, h)| (HUMAN_HEIGHT.0..=HUMAN_HEIGHT.1).contains(&h))
            .min_by(|a, b| (a.1 / target).ln().abs().total_cmp(&(b.1 / target).ln().abs()));
        if let Some((unit, height)) = best {
            let said = match declared.unit {
                Declaration::Assumed => format!("declares no units (read as {read})"),
                Declaration::File | Declaration::Format => format!("declares {read}"),
                Declaration::Caller | Declaration::User => format!("is given in {read}"),
            };
            out.scale = (unit.metres() / read.metres()) as f32;
            out.unit = Some(unit);
            out.warnings.push(format!(
                "{said}; the labelled body is {:.4} m from feet to head in {read} but {height:.2} m in {unit}; \
                 solved as {unit} (override with --units)",
                body.height
            ));
        }
    }
    (!out.warnings.is_empty()).then_some(out)
}

impl MarkerTake {
    /// This take with an [`Assumption`] applied: every position (and residual) scaled,
    /// then rotated; the source convention updated to what was found where it can say so,
    /// so that writing the take back in its source convention restores the file's numbers.
    pub fn assumed(&self, a: &Assumption) -> MarkerTake {
        let mut out = self.clone();
        out.assume(a);
        out
    }

    /// [`MarkerTake::assumed`] in place, for a take too long to copy.
    pub fn assume(&mut self, a: &Assumption) {
        for p in &mut self.positions {
            *p = a.rotation * (*p * a.scale);
        }
        for r in &mut self.residuals {
            *r *= a.scale;
        }
        if let Some(unit) = a.unit {
            self.source.unit = unit;
        }
        // Positions were read with `source.up`; they are now as if read with the found axis,
        // where it is a positive one and the old conversion was the identity.
        if let Some(up) = a.up.and_then(SignedAxis::positive)
            && self.source.up == UpAxis::Z
        {
            self.source.up = up;
        }
    }
}

/// The share of `motion`'s frames whose trunk (root joint to joint `head`, by forward
/// kinematics) is within 60 degrees of +Z: how much of a solve stands upright.
pub fn upright_share(skeleton: &crate::Skeleton, motion: &crate::Motion, head: usize) -> f64 {
    let frames = motion.frame_count();
    let cos = 60f32.to_radians().cos();
    let upright = (0..frames)
        .filter(|&i| {
            let p = motion.world_positions(skeleton, i);
            (p[head] - p[0]).normalize_or_zero().z >= cos
        })
        .count();
    upright as f64 / frames.max(1) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A standing body (head 1.6 m above the toes, Z up, metres) with a little sway,
    /// then turned so that `up` points up and scaled by `scale`.
    fn body(up: SignedAxis, scale: f32, declared: Declared) -> MarkerTake {
        let labels: Vec<String> =
            ["Sub:LFHD", "Sub:RFHD", "Sub:LBHD", "Sub:RBHD", "Sub:C7", "Sub:LTOE", "Sub:RTOE", "Sub:LHEE", "Sub:RHEE"]
                .map(String::from)
                .to_vec();
        let base = [
            Vec3::new(0.05, 0.1, 1.70),
            Vec3::new(-0.05, 0.1, 1.70),
            Vec3::new(0.05, -0.05, 1.68),
            Vec3::new(-0.05, -0.05, 1.68),
            Vec3::new(0.0, -0.1, 1.45),
            Vec3::new(0.1, 0.15, 0.05),
            Vec3::new(-0.1, 0.15, 0.05),
            Vec3::new(0.1, -0.1, 0.07),
            Vec3::new(-0.1, -0.1, 0.07),
        ];
        let frames = 50;
        let mut take = MarkerTake::new(100.0, labels, frames);
        let to_file = up.rotation_to_z_up().transpose();
        for f in 0..frames {
            let walk = Vec3::new(0.02 * f as f32, 0.3 * (f as f32 * 0.1).sin(), 0.0);
            for (m, b) in base.iter().enumerate() {
                let k = f * base.len() + m;
                take.positions[k] = to_file * ((*b + walk) * scale);
                take.valid[k] = (f + m) % 7 != 0;
            }
        }
        take.declared = declared;
        take
    }

    const ASSUMED: Declared = Declared { unit: Declaration::Assumed, up: Declaration::Assumed };

    #[test]
    fn rotations_are_proper_and_take_their_axis_to_z() {
        for a in SignedAxis::ALL {
            let r = a.rotation_to_z_up();
            assert!((r.determinant() - 1.0).abs() < 1e-6, "{a}");
            assert!((r * a.vector() - Vec3::Z).length() < 1e-6, "{a}");
            if let Some(up) = a.positive() {
                let p = Vec3::new(1.0, 2.0, 3.0);
                assert!((r * p - up.to_z_up(p)).length() < 1e-6, "{a}");
            }
        }
    }

    #[test]
    fn labels_across_suits() {
        for h in ["Nick01:LFHD", "rbhd", "ARIEL", "Male:HEAD", "TopHead", "THEA", "FHEA", "L_HDF", "R_HDB"] {
            assert!(is_head_label(h), "{h}");
            assert!(!is_foot_label(h), "{h}");
        }
        for f in ["Male:LTOE", "rhee", "L_FCC", "L_FM1", "R_FM5", "LMT5", "RANK", "L.TO", "LHEEL", "RMT1"] {
            assert!(is_foot_label(f), "{f}");
            assert!(!is_head_label(f), "{f}");
        }
        for o in ["LFWT", "C7", "LSHO", "LKNE", "RWRI", "STRN", "LHAND", "T10"] {
            assert!(!is_head_label(o) && !is_foot_label(o), "{o}");
        }
    }

    #[test]
    fn each_of_six_up_axes_is_found_and_undone() {
        for up in SignedAxis::ALL {
            let take = body(up, 1.0, ASSUMED);
            let b = infer_body_axes(&take, is_head_label, is_foot_label).expect("a body");
            assert_eq!(b.up, up);
            assert!(b.clarity > 0.9, "{up}: {}", b.clarity);
            assert!((b.height - 1.63).abs() < 0.1, "{up}: {}", b.height);
            let a = body_assumption(&take);
            if up == SignedAxis::PosZ {
                assert_eq!(a, None);
                continue;
            }
            let a = a.expect("an assumption");
            assert_eq!(a.up, Some(up));
            assert_eq!(a.unit, None);
            assert_eq!(a.warnings.len(), 1);
            assert!(a.warnings[0].starts_with(&format!("declares no axes; the labelled body says {up} is up")));
            assert!(a.warnings[0].ends_with(&format!("solved with {up} up (override with --up)")), "{:?}", a.warnings);
            let upright = take.assumed(&a);
            let b = infer_body_axes(&upright, is_head_label, is_foot_label).unwrap();
            assert_eq!(b.up, SignedAxis::PosZ);
            // The same positions as a take built Z up.
            let z = body(SignedAxis::PosZ, 1.0, ASSUMED);
            for (p, q) in upright.positions.iter().zip(&z.positions) {
                assert!((*p - *q).length() < 1e-5);
            }
        }
    }

    #[test]
    fn declared_axes_that_fit_stand_and_that_do_not_are_overruled() {
        let declared = Declared { unit: Declaration::File, up: Declaration::File };
        assert_eq!(body_assumption(&body(SignedAxis::PosZ, 1.0, declared)), None);
        let a = body_assumption(&body(SignedAxis::NegZ, 1.0, declared)).expect("head below feet");
        assert!(
            a.warnings[0].starts_with("declares Z up; the labelled body says -Z is up instead"),
            "{:?}",
            a.warnings
        );
        // The user's word stands, whatever the body says.
        let user = Declared { unit: Declaration::User, up: Declaration::User };
        assert_eq!(body_assumption(&body(SignedAxis::NegY, 1000.0, user)), None);
        // A Y-up file read as Y up: upright, nothing to say.
        let mut t = body(SignedAxis::PosZ, 1.0, declared);
        t.source.up = UpAxis::Y;
        assert_eq!(body_assumption(&t), None);
    }

    #[test]
    fn millimetres_read_as_metres_and_back() {
        // mm read as m: 1630 "m" tall.
        let mut t = body(SignedAxis::PosZ, 1000.0, ASSUMED);
        t.source.unit = LengthUnit::Metre;
        let a = body_assumption(&t).expect("too tall");
        assert_eq!(a.up, None);
        assert_eq!(a.unit, Some(LengthUnit::Millimetre));
        assert!((a.scale - 0.001).abs() < 1e-9);
        assert!(a.warnings[0].contains("solved as mm (override with --units)"), "{:?}", a.warnings);
        let b = infer_body_axes(&t.assumed(&a), is_head_label, is_foot_label).unwrap();
        assert!((b.height - 1.63).abs() < 0.1);
        // m read as mm: 1.63 mm tall.
        let mut t = body(SignedAxis::PosY, 0.001, Declared { unit: Declaration::File, up: Declaration::Assumed });
        t.source.unit = LengthUnit::Millimetre;
        let a = body_assumption(&t).expect("too small and on its side");
        assert_eq!(a.unit, Some(LengthUnit::Metre));
        assert_eq!(a.up, Some(SignedAxis::PosY));
        assert_eq!(a.warnings.len(), 2);
        assert!(a.warnings[1].starts_with("declares mm; "), "{:?}", a.warnings);
        let fixed = t.assumed(&a);
        assert_eq!(fixed.source.unit, LengthUnit::Metre);
        assert_eq!(fixed.source.up, UpAxis::Y);
        let b = infer_body_axes(&fixed, is_head_label, is_foot_label).unwrap();
        assert_eq!(b.up, SignedAxis::PosZ);
        assert!((b.height - 1.63).abs() < 0.1);
        // Plausible sizes stand (a child, a crouch).
        assert_eq!(body_assumption(&body(SignedAxis::PosZ, 0.6, ASSUMED)), None);
    }

    #[test]
    fn no_head_or_no_feet_says_nothing() {
        let mut t = body(SignedAxis::PosY, 1.0, ASSUMED);
        for l in &mut t.labels {
            if l.ends_with("HD") {
                *l = "X".into();
            }
        }
        assert_eq!(infer_body_axes(&t, is_head_label, is_foot_label), None);
        assert_eq!(body_assumption(&t), None);
    }
}
