//! Acclaim ASF skeletons and AMC motions, as CMU and HDM05 (Vicon BodyBuilder) write them.
//!
//! # What is read
//! ASF: `:units` (`length`, `angle deg|rad`; `mass` is ignored), `:root` (`order`, `axis`,
//! `position`, `orientation`), `:bonedata` blocks (`name`, `direction`, `length`, `axis`
//! with its rotation order, `dof`; `limits` over any number of lines is skipped) and
//! `:hierarchy`. AMC: header lines (`:FULLY-SPECIFIED`, `:DEGREES` or `:RADIANS`), then a
//! frame number line followed by `bone value...` lines, one value per dof. Files are read
//! as bytes (comments may hold ISO-8859-1), with CRLF or LF, plain or gzip-compressed.
//!
//! # Units and axes
//! Lengths are in inches divided by `:units length`: metres = value / length × 0.0254
//! (CMU and HDM05 say `length 0.45`, so one unit is 5.644 cm), unless
//! [`ReadOptions::unit`] names the unit. Angles are in the ASF's `angle` unit, and so are
//! AMC values unless the AMC says `:DEGREES` or `:RADIANS`. Acclaim files are Y up; the
//! conversion to Z up is the same change of basis as for BVH (see [`crate::bvh`]).
//! AMC files store no frame rate: 120 Hz (the CMU and HDM05 rate) is assumed, with a warning.
//! [`SkeletalFile::source`](crate::SkeletalFile::source) says [`LengthUnit::Acclaim`] for
//! `length 0.45`, and inches (the Acclaim base unit) for any other scale, unless a unit was
//! given.
//!
//! # The maths, and how it maps onto joints
//! Each bone has an `axis` rotation C (Euler angles applied in the order its letters say,
//! about fixed axes: `XYZ` is C = Rz·Ry·Rx), a rest `direction` d and `length` l in the
//! ASF's global frame, and per frame a rotation M from its dof values, applied in the
//! order the `dof` line lists them (`rx ry rz` is M = Rz·Ry·Rx), as in CMU's reference
//! viewer. The bone's rotation relative to its parent, in global axes, is L = C·M·C⁻¹;
//! its world rotation is the product of the L's down from the root; its segment runs
//! from its parent bone's far end along the world rotation times l·d. The root's
//! rotation is C·M·C⁻¹ with C from `orientation` and M from the `R*` channels of `order`;
//! its position is the AMC's `T*` values (the ASF `position` in the rest pose).
//!
//! So the skeleton has one joint for the root and one per bone, parents first. A bone's
//! joint sits at the start of its segment: its OFFSET is its parent bone's l·d (zero
//! under the root, whose length is zero), its local rotation is L, and a bone without
//! children ends in an end site at l·d. Forward kinematics of the result equals
//! Acclaim's. Translation dofs (`tx ty tz`) move a joint by C·t; `l` (length) dofs are
//! read and ignored with a warning.

use crate::text::{MAX_TRANSFORMS, Rot, gunzip, line_at, number, text};
use crate::{Error, Format, ReadOptions, SkeletalFile, Warnings};
use mocap_core::{Conventions, Joint, LengthUnit, Motion, Quat, Skeleton, UpAxis, Vec3};
use std::collections::{HashMap, HashSet};

/// AMC files do not say their rate; CMU and HDM05 capture at 120 Hz.
const ASSUMED_RATE: f64 = 120.0;

/// Reads an ASF skeleton alone, giving its rest pose as a one-frame motion.
pub fn read_asf(bytes: &[u8], options: &ReadOptions) -> Result<SkeletalFile, Error> {
    let asf = parse_asf(&gunzip(bytes, Format::Asf)?, options)?;
    let skeleton = asf.skeleton();
    let motion = Motion::rest(&skeleton, ASSUMED_RATE, 1);
    Ok(SkeletalFile { skeleton, motion, source: asf.source, markers: None, warnings: asf.warnings })
}

/// Reads an AMC motion with the ASF skeleton it was captured on.
pub fn read_amc(asf_bytes: &[u8], amc_bytes: &[u8], options: &ReadOptions) -> Result<SkeletalFile, Error> {
    let asf = parse_asf(&gunzip(asf_bytes, Format::Asf)?, options)?;
    let amc = gunzip(amc_bytes, Format::Amc)?;
    let skeleton = asf.skeleton();
    let mut warnings = asf.warnings.clone();
    let motion = parse_amc(&amc, &asf, &skeleton, &mut warnings)?;
    Ok(SkeletalFile { skeleton, motion, source: asf.source, markers: None, warnings })
}

/// A degree of freedom: a translation or rotation about axis 0 (X), 1 (Y) or 2 (Z), or a
/// length change.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Dof {
    T(usize),
    R(usize),
    L,
}

fn dof(token: &[u8]) -> Option<Dof> {
    let axis = |c: u8| match c.to_ascii_lowercase() {
        b'x' => Some(0),
        b'y' => Some(1),
        b'z' => Some(2),
        _ => None,
    };
    match token {
        [t, a] if t.eq_ignore_ascii_case(&b't') => axis(*a).map(Dof::T),
        [r, a] if r.eq_ignore_ascii_case(&b'r') => axis(*a).map(Dof::R),
        [l] if l.eq_ignore_ascii_case(&b'l') => Some(Dof::L),
        _ => None,
    }
}

/// A bone, in file units.
struct Bone {
    name: String,
    /// direction × length.
    vector: [f64; 3],
    /// The `axis` rotation C.
    axis: Rot,
    dofs: Vec<Dof>,
    /// Joint index of the parent (0 is the root).
    parent: usize,
    leaf: bool,
}

struct Asf {
    /// Metres per file length unit.
    scale: f64,
    /// Whether the ASF's angles are in radians (the AMC default too).
    radians: bool,
    up: UpAxis,
    root_order: Vec<Dof>,
    root_axis: Rot,
    root_position: [f64; 3],
    /// In joint order: bone `i` is joint `i + 1`.
    bones: Vec<Bone>,
    source: Conventions,
    warnings: Warnings,
}

fn error(format: Format, b: &[u8], offset: usize, reason: impl std::fmt::Display) -> Error {
    Error::parse(format, offset as u64, format!("line {}: {reason}", line_at(b, offset)))
}

/// Non-blank, non-comment lines, trimmed, with the offset of their first byte.
fn lines(b: &[u8]) -> impl Iterator<Item = (usize, &[u8])> {
    let mut start = 0;
    b.split(|&c| c == b'\n')
        .map(move |line| {
            let at = start;
            start += line.len() + 1;
            let lead = line.iter().take_while(|c| c.is_ascii_whitespace()).count();
            (at + lead, line.trim_ascii())
        })
        .filter(|(_, l)| !l.is_empty() && l[0] != b'#')
}

fn tokens(line: &[u8]) -> impl Iterator<Item = &[u8]> {
    line.split(|c| c.is_ascii_whitespace()).filter(|t| !t.is_empty())
}

/// A rotation from Euler angles `[x, y, z]` applied about fixed axes in `order` (indices
/// of X, Y, Z, first applied first).
fn euler(angles: [f64; 3], order: &[usize], radians: bool) -> Rot {
    order.iter().fold(Rot::IDENTITY, |r, &a| {
        let v = if radians { angles[a] } else { angles[a].to_radians() };
        Rot::about(a, v).mul(r)
    })
}

/// An axis order (`XYZ`, `zyx`): a permutation of the three axes.
fn axis_order(t: &[u8]) -> Option<Vec<usize>> {
    let order: Vec<usize> = t
        .iter()
        .map(|c| match c.to_ascii_uppercase() {
            b'X' => Some(0),
            b'Y' => Some(1),
            b'Z' => Some(2),
            _ => None,
        })
        .collect::<Option<_>>()?;
    (order.len() == 3 && (0..3).all(|a| order.contains(&a))).then_some(order)
}

/// A bone of `:bonedata` while it is read.
#[derive(Default)]
struct RawBone {
    at: usize,
    name: Option<String>,
    direction: [f64; 3],
    length: f64,
    axis: [f64; 3],
    order: Vec<usize>,
    dofs: Vec<Dof>,
}

fn parse_asf(b: &[u8], options: &ReadOptions) -> Result<Asf, Error> {
    const F: Format = Format::Asf;
    let mut warnings = Warnings::default();
    let (mut length_unit, mut radians) = (1.0f64, false);
    // Acclaim's default when `:root` gives no `order`.
    let mut root_order = vec![Dof::T(0), Dof::T(1), Dof::T(2), Dof::R(0), Dof::R(1), Dof::R(2)];
    let mut root_axis_order = vec![0, 1, 2];
    let (mut root_position, mut root_orientation) = ([0.0; 3], [0.0; 3]);
    let mut raw: Vec<RawBone> = Vec::new();
    let mut open: Option<RawBone> = None;
    // The lines of :hierarchy: offset, then the parent and its children.
    let mut hierarchy: Vec<(usize, Vec<&[u8]>)> = Vec::new();
    let mut seen_hierarchy = false;
    let mut section: Vec<u8> = Vec::new();

    let floats = |at: usize, toks: &[&[u8]], n: usize| -> Result<Vec<f64>, Error> {
        if toks.len() <= n {
            return Err(error(F, b, at, format!("expected {n} numbers after `{}`", text(toks[0]))));
        }
        toks[1..=n]
            .iter()
            .map(|t| number(t).ok_or_else(|| error(F, b, at, format!("`{}` is not a number", text(t)))))
            .collect()
    };
    let vec3 = |v: Vec<f64>| [v[0], v[1], v[2]];

    for (at, line) in lines(b) {
        let toks: Vec<&[u8]> = tokens(line).collect();
        if line[0] == b':' {
            section = toks[0][1..].to_ascii_lowercase();
            if section == b"hierarchy" {
                seen_hierarchy = true;
            }
            continue;
        }
        let key = toks[0].to_ascii_lowercase();
        match section.as_slice() {
            b"units" => match key.as_slice() {
                b"length" => {
                    length_unit = floats(at, &toks, 1)?[0];
                    if length_unit <= 0.0 {
                        return Err(error(F, b, at, format!("`length {length_unit}` is not a positive scale")));
                    }
                }
                b"angle" => match toks.get(1).map(|t| t.to_ascii_lowercase()) {
                    Some(a) if a.starts_with(b"deg") => radians = false,
                    Some(a) if a.starts_with(b"rad") => radians = true,
                    _ => return Err(error(F, b, at, "expected `angle deg` or `angle rad`")),
                },
                _ => {}
            },
            b"root" => match key.as_slice() {
                b"order" => {
                    root_order = toks[1..]
                        .iter()
                        .map(|t| match dof(t) {
                            Some(d @ (Dof::T(_) | Dof::R(_))) => Ok(d),
                            _ => Err(error(F, b, at, format!("unknown root channel `{}`", text(t)))),
                        })
                        .collect::<Result<_, _>>()?;
                }
                b"axis" => {
                    root_axis_order = toks
                        .get(1)
                        .and_then(|t| axis_order(t))
                        .ok_or_else(|| error(F, b, at, "expected an axis order such as `XYZ`"))?;
                }
                b"position" => root_position = vec3(floats(at, &toks, 3)?),
                b"orientation" => root_orientation = vec3(floats(at, &toks, 3)?),
                _ => {}
            },
            b"bonedata" => match key.as_slice() {
                b"begin" => {
                    if open.is_some() {
                        return Err(error(F, b, at, "`begin` inside a bone (missing `end`)"));
                    }
                    open = Some(RawBone { at, order: vec![0, 1, 2], ..RawBone::default() });
                }
                b"end" => {
                    let bone = open.take().ok_or_else(|| error(F, b, at, "`end` without `begin`"))?;
                    if bone.name.is_none() {
                        return Err(error(F, b, bone.at, "a bone without a name"));
                    }
                    raw.push(bone);
                }
                _ => {
                    let Some(bone) = open.as_mut() else {
                        return Err(error(F, b, at, format!("`{}` outside a bone's begin/end", text(toks[0]))));
                    };
                    match key.as_slice() {
                        b"name" => bone.name = toks.get(1).map(|t| text(t)),
                        b"direction" => bone.direction = vec3(floats(at, &toks, 3)?),
                        b"length" => bone.length = floats(at, &toks, 1)?[0],
                        b"axis" => {
                            bone.axis = vec3(floats(at, &toks, 3)?);
                            if let Some(t) = toks.get(4) {
                                bone.order = axis_order(t)
                                    .ok_or_else(|| error(F, b, at, format!("bad axis order `{}`", text(t))))?;
                            }
                        }
                        b"dof" => {
                            bone.dofs = toks[1..]
                                .iter()
                                .map(|t| dof(t).ok_or_else(|| error(F, b, at, format!("unknown dof `{}`", text(t)))))
                                .collect::<Result<_, _>>()?;
                        }
                        // id, limits and their continuation lines, bodymass, cofmass...
                        _ => {}
                    }
                }
            },
            b"hierarchy" => match key.as_slice() {
                b"begin" | b"end" => {}
                _ => hierarchy.push((at, toks)),
            },
            _ => {}
        }
    }
    if open.is_some() {
        return Err(error(F, b, b.len(), "the file ends inside a bone (missing `end`)"));
    }
    if !seen_hierarchy {
        return Err(error(F, b, b.len(), "no `:hierarchy` section (not an ASF file, or truncated)"));
    }

    // Parents from the hierarchy, then bones ordered depth first from the root.
    let index: HashMap<&str, usize> =
        raw.iter().enumerate().map(|(i, r)| (r.name.as_deref().unwrap_or_default(), i)).collect();
    if index.len() != raw.len() {
        return Err(error(F, b, 0, "two bones have the same name"));
    }
    let find = |at: usize, name: &[u8]| -> Result<Option<usize>, Error> {
        let name = text(name);
        if name.eq_ignore_ascii_case("root") {
            return Ok(None);
        }
        index
            .get(name.as_str())
            .map(|&i| Some(i))
            .ok_or_else(|| error(F, b, at, format!("the hierarchy names `{name}`, which is not a bone")))
    };
    let mut children: Vec<Vec<usize>> = vec![Vec::new(); raw.len() + 1]; // [0] is the root's
    let mut has_parent = vec![false; raw.len()];
    for (at, names) in &hierarchy {
        let p = find(*at, names[0])?.map_or(0, |i| i + 1);
        for kid in &names[1..] {
            let Some(k) = find(*at, kid)? else {
                return Err(error(F, b, *at, "the root cannot be a child"));
            };
            if std::mem::replace(&mut has_parent[k], true) {
                return Err(error(F, b, *at, format!("bone `{}` has two parents", text(kid))));
            }
            children[p].push(k);
        }
    }
    // `length 0.45` (CMU, HDM05) is the Acclaim unit; another scale is inches over it.
    let acclaim = (length_unit - 0.45).abs() < 1e-9;
    let scale = match options.unit {
        Some(u) => u.metres(),
        None if acclaim => LengthUnit::Acclaim.metres(),
        None => LengthUnit::Inch.metres() / length_unit,
    };
    let up = options.up.unwrap_or(UpAxis::Y);
    let mut bones: Vec<Bone> = Vec::with_capacity(raw.len());
    let mut joint_of = vec![usize::MAX; raw.len()];
    let mut stack: Vec<(usize, usize)> = children[0].iter().rev().map(|&k| (k, 0)).collect();
    while let Some((k, parent)) = stack.pop() {
        joint_of[k] = bones.len() + 1;
        let r = &raw[k];
        bones.push(Bone {
            name: r.name.clone().unwrap_or_default(),
            vector: r.direction.map(|d| d * r.length),
            axis: euler(r.axis, &r.order, radians),
            dofs: r.dofs.clone(),
            parent,
            leaf: children[k + 1].is_empty(),
        });
        stack.extend(children[k + 1].iter().rev().map(|&c| (c, joint_of[k])));
    }
    for (k, r) in raw.iter().enumerate() {
        if joint_of[k] == usize::MAX {
            let name = r.name.as_deref().unwrap_or_default();
            warnings.push(r.at as u64, format!("bone `{name}` is not reached from the root; ignored"));
        }
    }
    if bones.iter().any(|bone| bone.dofs.contains(&Dof::L)) {
        warnings.push(None, "length (`l`) dofs are not supported; their values are ignored");
    }
    let unit = options.unit.unwrap_or(if acclaim { LengthUnit::Acclaim } else { LengthUnit::Inch });
    Ok(Asf {
        scale,
        radians,
        up,
        root_axis: euler(root_orientation, &root_axis_order, radians),
        root_order,
        root_position,
        bones,
        source: Conventions { unit, up },
        warnings,
    })
}

impl Asf {
    fn vec(&self, v: [f64; 3]) -> Vec3 {
        let s = self.scale;
        self.up.to_z_up(Vec3::new((v[0] * s) as f32, (v[1] * s) as f32, (v[2] * s) as f32))
    }

    fn skeleton(&self) -> Skeleton {
        let mut joints =
            vec![Joint { name: "root".into(), parent: None, offset: self.vec(self.root_position), end_site: None }];
        for bone in &self.bones {
            let offset = match bone.parent {
                0 => Vec3::ZERO,
                p => self.vec(self.bones[p - 1].vector),
            };
            joints.push(Joint {
                name: bone.name.clone(),
                parent: Some(bone.parent),
                offset,
                end_site: bone.leaf.then(|| self.vec(bone.vector)),
            });
        }
        Skeleton { joints }
    }

    /// The local rotation C·M·C⁻¹ and the translation (C·t, in file units) of dof values.
    fn local(&self, axis: Rot, dofs: &[Dof], values: &[f64], radians: bool) -> (Quat, [f64; 3]) {
        let mut m = Rot::IDENTITY;
        let mut t = [0.0; 3];
        for (d, &v) in dofs.iter().zip(values) {
            match *d {
                Dof::R(a) => m = Rot::about(a, if radians { v } else { v.to_radians() }).mul(m),
                Dof::T(a) => t[a] += v,
                Dof::L => {}
            }
        }
        let rot = axis.mul(m).mul(axis.inverse()).to_z_up(self.up);
        (rot, axis.rotate(t))
    }
}

fn parse_amc(b: &[u8], asf: &Asf, skeleton: &Skeleton, warnings: &mut Warnings) -> Result<Motion, Error> {
    const F: Format = Format::Amc;
    let n = skeleton.len();
    let by_name: HashMap<&str, usize> = skeleton.joints.iter().enumerate().map(|(i, j)| (j.name.as_str(), i)).collect();
    let mut radians = asf.radians;
    let mut rotations: Vec<Quat> = Vec::new();
    let mut translations: Vec<Vec3> = Vec::new();
    // The frame being filled: its number and the joints set so far.
    let mut frame: Option<(i64, usize)> = None;
    let mut first_frame_lines = None;
    let mut gap_warned = false;
    let mut unknown: HashSet<String> = HashSet::new();
    let mut values: Vec<f64> = Vec::new();
    let all: Vec<(usize, &[u8])> = lines(b).collect();

    for (li, &(at, line)) in all.iter().enumerate() {
        let mut toks = tokens(line);
        let head = toks.next().unwrap_or_default();
        if head[0] == b':' {
            if frame.is_none() {
                match head.to_ascii_uppercase().as_slice() {
                    b":DEGREES" => radians = false,
                    b":RADIANS" => radians = true,
                    _ => {}
                }
                continue;
            }
            return Err(error(F, b, at, "a `:` header line among the frames"));
        }
        if let Some(number) = std::str::from_utf8(head).ok().and_then(|s| s.parse::<i64>().ok()) {
            if let Some((prev, lines)) = frame {
                first_frame_lines.get_or_insert(lines);
                if prev.checked_add(1) != Some(number) && !gap_warned {
                    warnings.push(at as u64, format!("frame {number} follows frame {prev}"));
                    gap_warned = true;
                }
            }
            if rotations.len() + n > MAX_TRANSFORMS {
                return Err(Error::Limit { format: F, reason: format!("more than {MAX_TRANSFORMS} joint transforms") });
            }
            let rest = skeleton.joints.iter().map(|j| j.offset);
            translations.extend(rest);
            rotations.extend(std::iter::repeat_n(Quat::IDENTITY, n));
            frame = Some((number, 0));
            continue;
        }
        let Some((_, set)) = frame.as_mut() else {
            return Err(error(F, b, at, format!("`{}` before the first frame number", text(head))));
        };
        let name = text(head);
        let Some(&j) = by_name.get(name.as_str()) else {
            if !unknown.contains(&name) {
                warnings.push(at as u64, format!("bone `{name}` is not in the skeleton; ignored"));
                unknown.insert(name);
            }
            continue;
        };
        values.clear();
        for t in toks {
            values.push(number(t).ok_or_else(|| error(F, b, at, format!("`{}` is not a number", text(t))))?);
        }
        let dofs = if j == 0 { &asf.root_order } else { &asf.bones[j - 1].dofs };
        if values.len() != dofs.len() {
            let reason = format!("bone `{name}` has {} values for its {} dofs", values.len(), dofs.len());
            if li + 1 == all.len() && values.len() < dofs.len() {
                warnings.push(at as u64, format!("{reason} (truncated file?); dropped the last frame"));
                rotations.truncate(rotations.len() - n);
                translations.truncate(translations.len() - n);
                frame = None;
                break;
            }
            return Err(error(F, b, at, reason));
        }
        *set += 1;
        let base = rotations.len() - n;
        if j == 0 {
            let (rot, _) = asf.local(asf.root_axis, dofs, &values, radians);
            let mut t = asf.root_position;
            for (d, &v) in dofs.iter().zip(&values) {
                if let Dof::T(a) = *d {
                    t[a] = v;
                }
            }
            rotations[base] = rot;
            translations[base] = asf.vec(t);
        } else {
            let bone = &asf.bones[j - 1];
            let (rot, t) = asf.local(bone.axis, dofs, &values, radians);
            rotations[base + j] = rot;
            translations[base + j] += asf.vec(t);
        }
    }
    if let (Some((number, set)), Some(full)) = (frame, first_frame_lines)
        && set < full
    {
        warnings.push(
            None,
            format!("the last frame ({number}) has {set} of {full} bone lines (truncated file?); dropped it"),
        );
        rotations.truncate(rotations.len() - n);
        translations.truncate(translations.len() - n);
    }
    warnings.push(None, format!("AMC files store no frame rate: assumed {ASSUMED_RATE} Hz"));
    Ok(Motion { frame_rate: ASSUMED_RATE, joint_count: n, rotations, translations })
}

#[cfg(test)]
mod tests {
    use super::*;

    const ASF: &str = "# test\r\n:version 1.10\r\n:units\r\n  mass 1.0\r\n  length 0.45\r\n  angle deg\r\n\
        :root\r\n   order TX TY TZ RX RY RZ\r\n   axis XYZ\r\n   position 0 0 0\r\n   orientation 0 0 0\r\n\
        :bonedata\r\n  begin\r\n     id 1\r\n     name up\r\n     direction 0 1 0\r\n     length 2\r\n\
        \x20    axis 0 0 90 XYZ\r\n    dof rx rz\r\n    limits (-160.0 20.0)\r\n           (-70.0 70.0)\r\n  end\r\n\
        \x20 begin\r\n     name tip\r\n     direction 1 0 0\r\n     length 1\r\n     axis 0 0 0 XYZ\r\n    dof rx ty\r\n  end\r\n\
        :hierarchy\r\n  begin\r\n    root up\r\n    up tip\r\n  end\r\n";

    #[test]
    fn asf_alone_is_a_rest_pose() {
        let f = read_asf(ASF.as_bytes(), &ReadOptions::default()).unwrap();
        let names: Vec<_> = f.skeleton.joints.iter().map(|j| j.name.as_str()).collect();
        assert_eq!(names, ["root", "up", "tip"]);
        let unit = 0.0254 / 0.45;
        // `up` runs 2 units along file +Y, which is our +Z; `tip` ends 1 unit along +X.
        let p = f.motion.world_positions(&f.skeleton, 0);
        assert!((p[2] - Vec3::new(0.0, 0.0, 2.0 * unit as f32)).length() < 1e-6);
        assert!((f.skeleton.joints[2].end_site.unwrap() - Vec3::new(unit as f32, 0.0, 0.0)).length() < 1e-6);
    }

    #[test]
    fn dofs_turn_about_the_bone_axis() {
        // `up`'s axis is turned 90° about Z, so its local rx turns about global Y.
        let amc = ":FULLY-SPECIFIED\r\n:DEGREES\r\n1\r\nroot 1 2 3 0 0 0\r\nup 90 0\r\ntip 0 0.5\r\n";
        let f = read_amc(ASF.as_bytes(), amc.as_bytes(), &ReadOptions::default()).unwrap();
        let unit = (0.0254 / 0.45) as f32;
        let p = f.motion.world_positions(&f.skeleton, 0);
        // root at file (1, 2, 3) -> ours (1, -3, 2).
        assert!((p[0] - Vec3::new(1.0, -3.0, 2.0) * unit).length() < 1e-6);
        // rx 90 about the bone's X, which is global Y: `up` still points along Y, so `tip`
        // starts 2 units up, moved by ty 0.5 along the `tip` axis (global Y).
        assert!((p[2] - p[0] - Vec3::new(0.0, 0.0, 2.5) * unit).length() < 1e-6, "{p:?}");
        // The end site (file +X) is turned 90° about global Y: file -Z, which is our +Y.
        let w = f.motion.world_transforms(&f.skeleton, 0);
        let tip = w[2].1 + w[2].0 * f.skeleton.joints[2].end_site.unwrap();
        assert!((tip - p[2] - Vec3::new(0.0, unit, 0.0)).length() < 1e-6, "{tip:?}");
    }

    #[test]
    fn a_truncated_last_frame_is_dropped() {
        let amc = "1\nroot 0 0 0 0 0 0\nup 1 2\ntip 0 0\n2\nroot 0 0 0 0 0 0\nup 1";
        let f = read_amc(ASF.as_bytes(), amc.as_bytes(), &ReadOptions::default()).unwrap();
        assert_eq!(f.motion.frame_count(), 1);
        assert!(f.warnings.iter().any(|w| w.message.contains("dropped")), "{:?}", f.warnings);
        let amc = "1\nroot 0 0 0 0 0 0\nup 1\ntip 0 0\n";
        let e = read_amc(ASF.as_bytes(), amc.as_bytes(), &ReadOptions::default()).unwrap_err().to_string();
        assert!(e.contains("line 3: bone `up` has 1 values for its 2 dofs"), "{e}");
    }

    /// Issue 11: `length 0.45` is the Acclaim unit and says so; another scale is inches
    /// over it; `--units` wins over both.
    #[test]
    fn r11_length_045_is_the_acclaim_unit() {
        let end = |f: &SkeletalFile| f.skeleton.joints[2].end_site.unwrap().x as f64;
        let f = read_asf(ASF.as_bytes(), &ReadOptions::default()).unwrap();
        assert_eq!(f.source.unit, LengthUnit::Acclaim);
        assert!((end(&f) - LengthUnit::Acclaim.metres()).abs() < 1e-7, "{}", end(&f));
        let inches = ASF.replace("length 0.45", "length 1.0");
        let f = read_asf(inches.as_bytes(), &ReadOptions::default()).unwrap();
        assert_eq!(f.source.unit, LengthUnit::Inch);
        assert!((end(&f) - 0.0254).abs() < 1e-7, "{}", end(&f));
        let halves = ASF.replace("length 0.45", "length 0.5");
        let f = read_asf(halves.as_bytes(), &ReadOptions::default()).unwrap();
        assert_eq!(f.source.unit, LengthUnit::Inch);
        assert!((end(&f) - 0.0508).abs() < 1e-7, "{}", end(&f));
        let metres = ReadOptions { unit: Some(LengthUnit::Metre), up: None };
        let f = read_asf(ASF.as_bytes(), &metres).unwrap();
        assert_eq!(f.source.unit, LengthUnit::Metre);
        assert!((end(&f) - 1.0).abs() < 1e-7, "{}", end(&f));
    }

    #[test]
    fn bad_hierarchies_are_errors() {
        let asf = ASF.replace("up tip", "up nothing");
        let e = read_asf(asf.as_bytes(), &ReadOptions::default()).unwrap_err().to_string();
        assert!(e.contains("`nothing`, which is not a bone"), "{e}");
        let asf = ASF.replace("up tip", "up tip\r\n root tip");
        let e = read_asf(asf.as_bytes(), &ReadOptions::default()).unwrap_err().to_string();
        assert!(e.contains("two parents"), "{e}");
    }
}
