//! Length units and up axes, and the conversions between a file's convention and ours
//! (metres, right-handed, Z up).

use glam::Vec3;
use serde::Serialize;
use std::fmt;
use std::str::FromStr;

/// A unit of length as files declare it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum LengthUnit {
    /// Millimetres, the usual unit of optical capture files.
    Millimetre,
    /// Centimetres.
    Centimetre,
    /// Metres, the internal unit.
    Metre,
    /// Inches (some Motion Analysis and animation files).
    Inch,
    /// Acclaim units: inches over the `:units length 0.45` that CMU and HDM05 ASF files
    /// declare, so 1 unit = 0.0254 / 0.45 m (5.644 cm). CMU's ASF/AMC files and the BVH
    /// conversions made from them (cgspeed's "3dsMax" and "MotionBuilder" releases) use it.
    Acclaim,
}

impl LengthUnit {
    /// How many metres one of this unit is.
    pub fn metres(self) -> f64 {
        match self {
            LengthUnit::Millimetre => 0.001,
            LengthUnit::Centimetre => 0.01,
            LengthUnit::Metre => 1.0,
            LengthUnit::Inch => 0.0254,
            LengthUnit::Acclaim => 0.0254 / 0.45,
        }
    }

    /// The short symbol files use (`mm`, `cm`, `m`, `in`; `acclaim` has none, so its name).
    pub fn symbol(self) -> &'static str {
        match self {
            LengthUnit::Millimetre => "mm",
            LengthUnit::Centimetre => "cm",
            LengthUnit::Metre => "m",
            LengthUnit::Inch => "in",
            LengthUnit::Acclaim => "acclaim",
        }
    }

    /// Parses a unit as files spell it (`mm`, `millimeters`, `M`, `inches`, `acclaim`...).
    /// Returns `None` for anything else, so callers can warn and pick a default.
    pub fn parse_lenient(text: &str) -> Option<LengthUnit> {
        match text.trim().to_ascii_lowercase().as_str() {
            "mm" | "millimeter" | "millimeters" | "millimetre" | "millimetres" => Some(LengthUnit::Millimetre),
            "cm" | "centimeter" | "centimeters" | "centimetre" | "centimetres" => Some(LengthUnit::Centimetre),
            "m" | "meter" | "meters" | "metre" | "metres" => Some(LengthUnit::Metre),
            "in" | "inch" | "inches" => Some(LengthUnit::Inch),
            "acclaim" => Some(LengthUnit::Acclaim),
            _ => None,
        }
    }
}

impl fmt::Display for LengthUnit {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.symbol())
    }
}

impl FromStr for LengthUnit {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        LengthUnit::parse_lenient(s).ok_or_else(|| format!("unknown length unit `{s}` (use mm, cm, m, in or acclaim)"))
    }
}

/// Which axis of a file points up. All are right-handed frames; converting to Z up
/// is a proper rotation (never a mirror).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
pub enum UpAxis {
    /// X up: (x, y, z) in the file is (y, z, x) here.
    X,
    /// Y up (OpenSim, glTF, BVH, many C3D files): (x, y, z) in the file is (x, -z, y) here.
    Y,
    /// Z up: the internal convention, no change.
    Z,
}

impl UpAxis {
    /// Converts a point from a file with this up axis into Z up.
    #[inline]
    pub fn to_z_up(self, p: Vec3) -> Vec3 {
        match self {
            UpAxis::X => Vec3::new(p.y, p.z, p.x),
            UpAxis::Y => Vec3::new(p.x, -p.z, p.y),
            UpAxis::Z => p,
        }
    }

    /// Converts a point from Z up into a file with this up axis (inverse of [`UpAxis::to_z_up`]).
    #[inline]
    pub fn from_z_up(self, p: Vec3) -> Vec3 {
        match self {
            UpAxis::X => Vec3::new(p.z, p.x, p.y),
            UpAxis::Y => Vec3::new(p.x, p.z, -p.y),
            UpAxis::Z => p,
        }
    }

    /// The rotation taking file coordinates to Z-up coordinates, for orientations.
    pub fn rotation_to_z_up(self) -> glam::Quat {
        let m = glam::Mat3::from_cols(self.to_z_up(Vec3::X), self.to_z_up(Vec3::Y), self.to_z_up(Vec3::Z));
        glam::Quat::from_mat3(&m)
    }
}

impl fmt::Display for UpAxis {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            UpAxis::X => "x",
            UpAxis::Y => "y",
            UpAxis::Z => "z",
        })
    }
}

impl FromStr for UpAxis {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.trim().trim_start_matches('+').to_ascii_lowercase().as_str() {
            "x" => Ok(UpAxis::X),
            "y" => Ok(UpAxis::Y),
            "z" => Ok(UpAxis::Z),
            _ => Err(format!("unknown up axis `{s}` (use x, y or z)")),
        }
    }
}

/// The unit and up axis of a file: what a reader converted from, and what a writer
/// converts to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct Conventions {
    /// Length unit of stored coordinates.
    pub unit: LengthUnit,
    /// Up axis of stored coordinates.
    pub up: UpAxis,
}

impl Conventions {
    /// The internal convention: metres, Z up.
    pub const INTERNAL: Conventions = Conventions { unit: LengthUnit::Metre, up: UpAxis::Z };

    /// Converts a point stored in this convention into metres, Z up.
    #[inline]
    pub fn to_internal(self, p: Vec3) -> Vec3 {
        self.up.to_z_up(p) * self.unit.metres() as f32
    }

    /// Converts a point in metres, Z up into this convention.
    #[inline]
    pub fn from_internal(self, p: Vec3) -> Vec3 {
        self.up.from_z_up(p) / self.unit.metres() as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axis_conversions_are_proper_rotations_and_invert() {
        let p = Vec3::new(1.0, 2.0, 3.0);
        for up in [UpAxis::X, UpAxis::Y, UpAxis::Z] {
            assert_eq!(up.from_z_up(up.to_z_up(p)), p);
            let r = up.rotation_to_z_up();
            assert!((r * p - up.to_z_up(p)).length() < 1e-6, "{up}");
            // The file's up axis lands on +Z.
            let file_up = match up {
                UpAxis::X => Vec3::X,
                UpAxis::Y => Vec3::Y,
                UpAxis::Z => Vec3::Z,
            };
            assert_eq!(up.to_z_up(file_up), Vec3::Z);
        }
    }

    #[test]
    fn units_parse_as_files_spell_them() {
        assert_eq!(LengthUnit::parse_lenient(" MM "), Some(LengthUnit::Millimetre));
        assert_eq!(LengthUnit::parse_lenient("meters"), Some(LengthUnit::Metre));
        assert_eq!(LengthUnit::parse_lenient("furlong"), None);
        assert_eq!(LengthUnit::parse_lenient("Acclaim"), Some(LengthUnit::Acclaim));
        assert_eq!("acclaim".parse::<LengthUnit>().map(LengthUnit::symbol), Ok("acclaim"));
        // CMU's ASF files say `length 0.45`: one unit is an inch over 0.45.
        assert!((LengthUnit::Acclaim.metres() * 0.45 - 0.0254).abs() < 1e-15);
        let c = Conventions { unit: LengthUnit::Millimetre, up: UpAxis::Y };
        let p = c.to_internal(Vec3::new(1000.0, 2000.0, 0.0));
        assert!((p - Vec3::new(1.0, 0.0, 2.0)).length() < 1e-6);
    }
}
