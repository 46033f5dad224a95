//! BVH (Biovision Hierarchy) skeletal animation: a reader and a writer.
//!
//! # What is read
//! `HIERARCHY` with `ROOT`, `JOINT` and `End Site` blocks, `OFFSET`, and `CHANNELS` with
//! any subset and order of `Xposition Yposition Zposition Xrotation Yrotation Zrotation`
//! on any joint (several roots are accepted); then `MOTION` with `Frames:` and
//! `Frame Time:` and one frame of channel values per line. A joint's name is the rest of
//! its line, so names may hold spaces and colons (`mixamorig:Hips`). Keywords are
//! case-insensitive, lines may end in CRLF or LF, and the bytes may be gzip-compressed.
//!
//! Rotation channels compose in the order listed, each about the joint's own (already
//! rotated) axis, in degrees: `Zrotation Xrotation Yrotation` is R = Rz · Rx · Ry.
//! Position channels replace the matching component of the joint's OFFSET, as
//! MotionBuilder and Blender read them, so a joint's local translation is its OFFSET
//! unless the file animates it. The frame rate is the whole (or NTSC) rate whose frame
//! time prints as the file's `Frame Time` digits (`0.008333` is 120 Hz), else its exact
//! reciprocal.
//!
//! # Units and axes
//! BVH declares neither. Up is Y unless [`ReadOptions::up`] says otherwise. The unit is
//! [`ReadOptions::unit`] when given; otherwise it is guessed from the rest-pose height `h`
//! (the extent of joint and end-site rest positions along the up axis): `h` in (0.3, 3] is
//! metres, (30, 300] centimetres, (300, 3000] millimetres, anything else centimetres with
//! a warning that the height is implausible. CMU's skeleton (joints `LHipJoint` and
//! `RHipJoint`, as cgspeed's "3dsMax" and "MotionBuilder" conversions of the CMU library
//! name them) with `h` in [15, 45] is in Acclaim units ([`LengthUnit::Acclaim`], 1 unit =
//! 0.0254/0.45 m: a person of 0.85 to 2.54 m, where centimetres would make a doll). A
//! guessed unit is always reported as a warning.
//!
//! Conversion into metres, Z up, is a change of basis by the proper rotation R that takes
//! the file's axes to ours, applied to everything: every OFFSET, end site and translation
//! `v` becomes `R·v` (scaled to metres) and every local rotation `q` becomes `R·q·R⁻¹`.
//! Forward kinematics then gives exactly R times the file's world positions, and each
//! local rotation still turns about the same bone axis it did in the file (rotating only
//! the root would move the pose correctly but leave local axes meaning file axes).
//!
//! # What is written
//! See [`write()`]: Y up and centimetres unless [`WriteOptions`] say otherwise, `Zrotation
//! Xrotation Yrotation` on every joint, positions only where they are needed.

use crate::text::{MAX_TRANSFORMS, Rot, gunzip, line_at, number, text};
use crate::{Error, Format, ReadOptions, SkeletalFile, Warnings, WriteOptions};
use mocap_core::{Conventions, Joint, LengthUnit, Motion, Quat, Skeleton, UpAxis, Vec3};
use rayon::prelude::*;
use std::borrow::Cow;
use std::fmt::Write as _;
use std::io::Write;

const FORMAT: Format = Format::Bvh;

/// Motion data is parsed in chunks of about this many bytes, in parallel.
const CHUNK: usize = 1 << 20;

/// Reads a BVH file (plain, or gzip-compressed: detected by its magic bytes).
pub fn read_bytes(bytes: &[u8], options: &ReadOptions) -> Result<SkeletalFile, Error> {
    let bytes = gunzip(bytes, FORMAT)?;
    let b: &[u8] = &bytes;
    let mut warnings = Warnings::default();
    let mut lx = Lexer { b, pos: 0 };
    let joints = parse_hierarchy(&mut lx, &mut warnings)?;
    let (declared_frames, frame_rate) = parse_motion_header(&mut lx)?;

    let up = options.up.unwrap_or(UpAxis::Y);
    let unit = match options.unit {
        Some(unit) => unit,
        None => {
            let (unit, message) = guess_unit(rest_height(&joints, up), cmu_style(&joints));
            warnings.push(None, message);
            unit
        }
    };
    let scale = unit.metres();

    let mut specs = Vec::with_capacity(joints.len());
    let mut channel_count = 0;
    for j in &joints {
        specs.push(Spec { offset: j.offset, first: channel_count, channels: j.channels.clone() });
        channel_count += j.channels.len();
    }
    if channel_count == 0 {
        return Err(error(b, lx.pos, "the hierarchy declares no channels, so frames hold nothing"));
    }
    let rows = parse_frames(b, lx.pos, &specs, channel_count, scale, up, &mut warnings)?;
    if declared_frames != rows.frames as u64 {
        warnings.push(
            None,
            format!("the header says {declared_frames} frames but {} follow; kept {}", rows.frames, rows.frames),
        );
    }

    let skeleton = build_skeleton(joints, scale, up, &mut warnings);
    let motion =
        Motion { frame_rate, joint_count: skeleton.len(), rotations: rows.rotations, translations: rows.translations };
    Ok(SkeletalFile { skeleton, motion, source: Conventions { unit, up }, markers: None, warnings })
}

/// Writes a skeleton and its motion as BVH.
///
/// Lengths are stored in [`WriteOptions::unit`] (centimetres by default, the unit of most
/// BVH files) with [`WriteOptions::up`] up (Y by default, as BVH expects). Every joint's
/// rotation is written as `Zrotation Xrotation Yrotation`: the order of the original
/// Biovision format and the one Poser/Daz, Bandai-Namco and cgspeed's Daz releases use, so
/// most tools read it without surprises; the decomposition is exact, gimbal lock included.
/// Roots get six channels (positions first); another joint gets positions too only when
/// some frame moves it away from its OFFSET by more than a micrometre. End sites are
/// written where the skeleton has them. Values have six decimals, and `Frame Time` the
/// shortest decimal that reads back as the same double.
pub fn write(skeleton: &Skeleton, motion: &Motion, out: &mut impl Write, options: &WriteOptions) -> Result<(), Error> {
    let unsupported = |reason: String| Error::Unsupported { format: FORMAT, reason };
    skeleton.validate().map_err(|e| unsupported(e.0))?;
    let n = skeleton.len();
    if n == 0 {
        return Err(unsupported("the skeleton has no joints".into()));
    }
    if motion.joint_count != n
        || motion.rotations.len() != motion.translations.len()
        || !motion.rotations.len().is_multiple_of(n)
    {
        return Err(unsupported(format!(
            "the motion ({} joints, {} rotations, {} translations) does not fit the {n}-joint skeleton",
            motion.joint_count,
            motion.rotations.len(),
            motion.translations.len()
        )));
    }
    if !(motion.frame_rate.is_finite() && motion.frame_rate > 0.0) {
        return Err(unsupported(format!("the frame rate {} is not positive", motion.frame_rate)));
    }
    let unit = options.unit.unwrap_or(LengthUnit::Centimetre);
    let up = options.up.unwrap_or(UpAxis::Y);
    let scale = 1.0 / unit.metres();
    let frames = motion.frame_count();
    let to_file = |v: Vec3| {
        let p = up.from_z_up(v);
        [p.x as f64 * scale, p.y as f64 * scale, p.z as f64 * scale]
    };

    let mut children = vec![Vec::new(); n];
    for (i, j) in skeleton.joints.iter().enumerate() {
        if let Some(p) = j.parent {
            children[p].push(i);
        }
    }
    let positioned: Vec<bool> = (0..n)
        .map(|j| {
            let joint = &skeleton.joints[j];
            joint.parent.is_none()
                || (0..frames).any(|f| (motion.translations[f * n + j] - joint.offset).abs().max_element() > 1e-6)
        })
        .collect();

    // The hierarchy, depth first; the frame values follow the same joint order.
    let mut s = String::from("HIERARCHY\n");
    let mut order = Vec::with_capacity(n);
    // (joint, depth, whether its block is finished and only needs closing)
    let mut stack: Vec<(usize, usize, bool)> =
        (0..n).rev().filter(|&i| skeleton.joints[i].parent.is_none()).map(|i| (i, 0, false)).collect();
    while let Some((j, depth, close)) = stack.pop() {
        let joint = &skeleton.joints[j];
        let tabs = "\t".repeat(depth);
        if close {
            if let Some(e) = joint.end_site {
                let [x, y, z] = to_file(e);
                let _ = write!(s, "{tabs}\tEnd Site\n{tabs}\t{{\n{tabs}\t\tOFFSET {x:.6} {y:.6} {z:.6}\n{tabs}\t}}\n");
            }
            let _ = writeln!(s, "{tabs}}}");
            continue;
        }
        order.push(j);
        let keyword = if joint.parent.is_none() { "ROOT" } else { "JOINT" };
        let [x, y, z] = to_file(joint.offset);
        let channels = if positioned[j] {
            "6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"
        } else {
            "3 Zrotation Xrotation Yrotation"
        };
        let _ = write!(
            s,
            "{tabs}{keyword} {}\n{tabs}{{\n{tabs}\tOFFSET {x:.6} {y:.6} {z:.6}\n{tabs}\tCHANNELS {channels}\n",
            clean_name(&joint.name, j)
        );
        stack.push((j, depth, true));
        stack.extend(children[j].iter().rev().map(|&c| (c, depth + 1, false)));
    }
    let _ = write!(s, "MOTION\nFrames: {frames}\nFrame Time: {}\n", 1.0 / motion.frame_rate);
    crate::put(out, s.as_bytes())?;

    for f in 0..frames {
        s.clear();
        for &j in &order {
            if positioned[j] {
                let [x, y, z] = to_file(motion.translations[f * n + j]);
                let _ = write!(s, "{x:.6} {y:.6} {z:.6} ");
            }
            let [z, x, y] = euler_zxy(Rot::from_z_up(motion.rotations[f * n + j], up)).map(f64::to_degrees);
            let _ = write!(s, "{z:.6} {x:.6} {y:.6} ");
        }
        s.pop();
        s.push('\n');
        crate::put(out, s.as_bytes())?;
    }
    Ok(())
}

/// Angles `[z, x, y]` in radians with R = Rz(z) · Rx(x) · Ry(y), x in [-π/2, π/2].
///
/// z comes from the second column; then Rz(-z) · R = Rx(x) · Ry(y), whose first row
/// `[cos y, 0, sin y]` gives y and whose second column `[0, cos x, sin x]` gives x. Both are
/// unit-length pairs, so the result rebuilds R to rounding even at gimbal lock (x = ±π/2),
/// where z is arbitrary and y absorbs the rest.
fn euler_zxy(r: Rot) -> [f64; 3] {
    let m = r.matrix();
    let z = (-m[0][1]).atan2(m[1][1]);
    let (s, c) = z.sin_cos();
    let row0 = [c * m[0][0] + s * m[1][0], c * m[0][2] + s * m[1][2]];
    let cos_x = -s * m[0][1] + c * m[1][1];
    [z, m[2][1].atan2(cos_x), row0[1].atan2(row0[0])]
}

/// A BVH channel: a translation or rotation along axis 0 (X), 1 (Y) or 2 (Z).
#[derive(Clone, Copy, Debug, PartialEq)]
enum Channel {
    Position(usize),
    Rotation(usize),
}

/// A joint as the hierarchy gives it, in file units and axes.
struct FileJoint {
    name: String,
    name_at: usize,
    parent: Option<usize>,
    offset: [f64; 3],
    end_site: Option<[f64; 3]>,
    channels: Vec<Channel>,
}

/// Byte tokens over the file, split at ASCII whitespace.
struct Lexer<'a> {
    b: &'a [u8],
    pos: usize,
}

impl<'a> Lexer<'a> {
    fn token(&mut self) -> Option<(usize, &'a [u8])> {
        while self.pos < self.b.len() && self.b[self.pos].is_ascii_whitespace() {
            self.pos += 1;
        }
        let start = self.pos;
        while self.pos < self.b.len() && !self.b[self.pos].is_ascii_whitespace() {
            self.pos += 1;
        }
        (self.pos > start).then(|| (start, &self.b[start..self.pos]))
    }

    /// The rest of the line up to a `{` (left to be read next), trimmed: a joint name.
    fn name(&mut self) -> (usize, &'a [u8]) {
        let start = self.pos;
        while self.pos < self.b.len() && !matches!(self.b[self.pos], b'\n' | b'{') {
            self.pos += 1;
        }
        let raw = &self.b[start..self.pos];
        let lead = raw.iter().take_while(|c| c.is_ascii_whitespace()).count();
        (start + lead, raw.trim_ascii())
    }

    /// The next line, trimmed, skipping blank ones; `None` at the end.
    fn line(&mut self) -> Option<(usize, &'a [u8])> {
        loop {
            if self.pos >= self.b.len() {
                return None;
            }
            let start = self.pos;
            let end = self.b[start..].iter().position(|&c| c == b'\n').map_or(self.b.len(), |i| start + i);
            self.pos = (end + 1).min(self.b.len());
            let line = self.b[start..end].trim_ascii();
            if !line.is_empty() {
                return Some((start, line));
            }
        }
    }
}

fn error(b: &[u8], offset: usize, reason: impl std::fmt::Display) -> Error {
    Error::parse(FORMAT, offset as u64, format!("line {}: {reason}", line_at(b, offset)))
}

/// An open `ROOT`/`JOINT`/`End Site` block.
struct Block {
    /// The joint, or for an end site the joint it ends.
    joint: usize,
    end_site: bool,
    /// Whether its `{` has been read.
    opened: bool,
    offset: [f64; 3],
}

/// Parses from `HIERARCHY` up to and including the `MOTION` keyword.
fn parse_hierarchy(lx: &mut Lexer, warnings: &mut Warnings) -> Result<Vec<FileJoint>, Error> {
    let b = lx.b;
    if b.starts_with(b"\xEF\xBB\xBF") {
        lx.pos = 3;
    }
    match lx.token() {
        Some((_, t)) if t.eq_ignore_ascii_case(b"HIERARCHY") => {}
        Some((at, _)) => return Err(error(b, at, "expected `HIERARCHY`: not a BVH file")),
        None => return Err(error(b, 0, "the file is empty")),
    }
    let mut joints: Vec<FileJoint> = Vec::new();
    let mut stack: Vec<Block> = Vec::new();
    loop {
        let Some((at, tok)) = lx.token() else {
            return Err(error(b, b.len(), "the file ends inside the hierarchy (no MOTION section)"));
        };
        if let Some(top) = stack.last_mut()
            && !top.opened
        {
            if tok != b"{" {
                return Err(error(b, at, format!("expected `{{`, found `{}`", text(tok))));
            }
            top.opened = true;
            continue;
        }
        let upper = tok.to_ascii_uppercase();
        match upper.as_slice() {
            b"ROOT" | b"JOINT" => {
                let parent = match stack.last() {
                    Some(top) if top.end_site => {
                        return Err(error(b, at, "a joint inside an End Site"));
                    }
                    Some(top) => Some(top.joint),
                    None => None,
                };
                // A JOINT outside any block is tolerated as another root, like a ROOT.
                if upper == b"ROOT" && parent.is_some() {
                    return Err(error(b, at, "ROOT inside another joint"));
                }
                let (name_at, name) = lx.name();
                if name.is_empty() {
                    return Err(error(b, at, format!("{} without a name", text(tok))));
                }
                stack.push(Block { joint: joints.len(), end_site: false, opened: false, offset: [0.0; 3] });
                joints.push(FileJoint {
                    name: text(name),
                    name_at,
                    parent,
                    offset: [0.0; 3],
                    end_site: None,
                    channels: Vec::new(),
                });
            }
            b"END" => {
                match lx.token() {
                    Some((_, t)) if t.eq_ignore_ascii_case(b"Site") => {}
                    _ => return Err(error(b, at, "expected `End Site`")),
                }
                match stack.last() {
                    Some(top) if !top.end_site => {
                        let joint = top.joint;
                        stack.push(Block { joint, end_site: true, opened: false, offset: [0.0; 3] });
                    }
                    _ => return Err(error(b, at, "End Site outside a joint")),
                }
            }
            b"}" => {
                let Some(block) = stack.pop() else {
                    return Err(error(b, at, "`}` without an open block"));
                };
                let joint = &mut joints[block.joint];
                if block.end_site {
                    if joint.end_site.is_some() {
                        warnings
                            .push(at as u64, format!("joint `{}` has a second End Site; kept the last", joint.name));
                    }
                    joint.end_site = Some(block.offset);
                } else {
                    joint.offset = block.offset;
                }
            }
            b"OFFSET" => {
                let Some(top) = stack.last_mut() else {
                    return Err(error(b, at, "OFFSET outside a joint"));
                };
                for v in &mut top.offset {
                    let Some((o, t)) = lx.token() else {
                        return Err(error(b, b.len(), "the file ends inside an OFFSET"));
                    };
                    *v = number(t).ok_or_else(|| error(b, o, format!("OFFSET value `{}` is not a number", text(t))))?;
                }
            }
            b"CHANNELS" => {
                let joint = match stack.last() {
                    Some(top) if !top.end_site => top.joint,
                    _ => return Err(error(b, at, "CHANNELS outside a joint")),
                };
                let Some((o, t)) = lx.token() else {
                    return Err(error(b, b.len(), "the file ends inside CHANNELS"));
                };
                let count = std::str::from_utf8(t).ok().and_then(|s| s.parse::<usize>().ok());
                let count = count.ok_or_else(|| error(b, o, format!("channel count `{}` is not a number", text(t))))?;
                let mut channels = Vec::new();
                for _ in 0..count {
                    let Some((o, t)) = lx.token() else {
                        return Err(error(b, b.len(), "the file ends inside CHANNELS"));
                    };
                    channels.push(channel(t).ok_or_else(|| {
                        error(
                            b,
                            o,
                            format!(
                                "unknown channel `{}` (expected Xposition, Yposition, Zposition, Xrotation, Yrotation or Zrotation)",
                                text(t)
                            ),
                        )
                    })?);
                }
                joints[joint].channels = channels;
            }
            b"MOTION" => {
                if let Some(top) = stack.last() {
                    let name = &joints[top.joint].name;
                    return Err(error(b, at, format!("MOTION before the block of `{name}` is closed (missing `}}`)")));
                }
                if joints.is_empty() {
                    return Err(error(b, at, "the hierarchy has no joints"));
                }
                return Ok(joints);
            }
            _ => {
                return Err(error(b, at, format!("unexpected `{}` in the hierarchy", text(tok))));
            }
        }
    }
}

fn channel(t: &[u8]) -> Option<Channel> {
    if t.len() != 9 {
        return None;
    }
    let axis = match t[0].to_ascii_uppercase() {
        b'X' => 0,
        b'Y' => 1,
        b'Z' => 2,
        _ => return None,
    };
    let kind = &t[1..];
    if kind.eq_ignore_ascii_case(b"position") {
        Some(Channel::Position(axis))
    } else if kind.eq_ignore_ascii_case(b"rotation") {
        Some(Channel::Rotation(axis))
    } else {
        None
    }
}

/// Reads the `Frames:` and `Frame Time:` lines (in either order) after `MOTION`.
fn parse_motion_header(lx: &mut Lexer) -> Result<(u64, f64), Error> {
    let b = lx.b;
    // Anything after MOTION on its own line is ignored.
    while lx.pos < b.len() && b[lx.pos] != b'\n' {
        lx.pos += 1;
    }
    let (mut frames, mut frame_time) = (None, None);
    while frames.is_none() || frame_time.is_none() {
        let Some((at, line)) = lx.line() else {
            return Err(error(b, b.len(), "the file ends before `Frames:` and `Frame Time:`"));
        };
        let (key, value) = match line.iter().position(|&c| c == b':') {
            Some(i) => (&line[..i], line[i + 1..].trim_ascii()),
            None => {
                let i = line.iter().rposition(|c| c.is_ascii_whitespace()).unwrap_or(0);
                (&line[..i], line[i..].trim_ascii())
            }
        };
        let key: Vec<u8> =
            key.split(|c| c.is_ascii_whitespace()).flat_map(|w| w.iter().map(u8::to_ascii_lowercase)).collect();
        match key.as_slice() {
            b"frames" if frames.is_none() => {
                let n = std::str::from_utf8(value).ok().and_then(|s| s.parse::<u64>().ok());
                frames = Some(n.ok_or_else(|| error(b, at, format!("bad frame count `{}`", text(value))))?);
            }
            b"frametime" if frame_time.is_none() => {
                let t = number(value).filter(|&t| t > 0.0);
                let t = t.ok_or_else(|| {
                    error(b, at, format!("bad Frame Time `{}` (expected a positive number of seconds)", text(value)))
                })?;
                frame_time = Some(rate_from_frame_time(t, value));
            }
            _ => {
                return Err(error(b, at, format!("expected `Frames:` or `Frame Time:`, found `{}`", text(line))));
            }
        }
    }
    Ok((frames.unwrap_or_default(), frame_time.unwrap_or_default()))
}

/// The frame rate a `Frame Time` stands for. Files print the time rounded (`0.008333`),
/// so its reciprocal (120.0048) is not the capture rate: when a whole rate or an NTSC
/// rate (24000/1001...) prints as exactly the file's digits, that rate is meant.
/// Otherwise the exact reciprocal is kept.
fn rate_from_frame_time(t: f64, printed: &[u8]) -> f64 {
    let Some(decimals) = std::str::from_utf8(printed)
        .ok()
        .filter(|s| !s.contains(['e', 'E']))
        .and_then(|s| s.split_once('.'))
        .map(|(_, frac)| frac.len())
    else {
        return 1.0 / t;
    };
    let whole = (1.0 / t).round();
    let ntsc = ((1.0 / t) * 1.001).round() / 1.001;
    [whole, ntsc]
        .into_iter()
        .filter(|&r| r > 0.0)
        .find(|&r| (format!("{:.*}", decimals, 1.0 / r).parse::<f64>().ok()) == Some(t))
        .unwrap_or(1.0 / t)
}

/// What turns one joint's channel values into its local transform.
struct Spec {
    offset: [f64; 3],
    /// Index of the joint's first value in a frame row.
    first: usize,
    channels: Vec<Channel>,
}

/// Frames parsed from a stretch of motion data.
#[derive(Default)]
struct Rows {
    frames: usize,
    rotations: Vec<Quat>,
    translations: Vec<Vec3>,
    /// A row with too few values: (byte offset, value count). Only the last row of the
    /// whole file may be one (a truncated file); it is dropped.
    short: Option<(usize, usize)>,
}

/// Parses the frame rows from `start` to the end, splitting the work into chunks at line
/// breaks and parsing them in parallel.
fn parse_frames(
    b: &[u8],
    start: usize,
    specs: &[Spec],
    channel_count: usize,
    scale: f64,
    up: UpAxis,
    warnings: &mut Warnings,
) -> Result<Rows, Error> {
    // Every frame holds at least a digit and a separator per channel.
    let lines = b[start..].iter().filter(|&&c| c == b'\n').count() + 1;
    let max_rows = lines.min((b.len() - start) / (2 * channel_count) + 1);
    if max_rows.saturating_mul(specs.len()) > MAX_TRANSFORMS {
        return Err(Error::Limit {
            format: FORMAT,
            reason: format!(
                "up to {max_rows} frames of {} joints exceed {MAX_TRANSFORMS} joint transforms",
                specs.len()
            ),
        });
    }
    let mut bounds = vec![start];
    let mut at = start;
    while b.len() - at > CHUNK {
        at = b[at + CHUNK..].iter().position(|&c| c == b'\n').map_or(b.len(), |i| at + CHUNK + i + 1);
        bounds.push(at);
    }
    if *bounds.last().unwrap_or(&0) != b.len() {
        bounds.push(b.len());
    }
    let parts: Vec<Result<Rows, (usize, String)>> =
        bounds.par_windows(2).map(|w| parse_rows(&b[..w[1]], w[0], specs, channel_count, scale, up)).collect();
    let mut all = Rows::default();
    let values: usize = parts.iter().map(|p| p.as_ref().map_or(0, |r| r.rotations.len())).sum();
    all.rotations.reserve_exact(values);
    all.translations.reserve_exact(values);
    for part in parts {
        if let Some((o, k)) = all.short
            && !matches!(&part, Ok(r) if r.frames == 0 && r.short.is_none())
        {
            return Err(error(b, o, format!("a frame has {k} values, expected {channel_count}")));
        }
        let part = part.map_err(|(o, reason)| error(b, o, reason))?;
        all.frames += part.frames;
        all.rotations.extend(part.rotations);
        all.translations.extend(part.translations);
        all.short = part.short;
    }
    if let Some((o, k)) = all.short.take() {
        warnings
            .push(o as u64, format!("the last frame has {k} of {channel_count} values (truncated file?); dropped it"));
    }
    Ok(all)
}

/// Parses the rows of `b[start..]` (which starts at a line start and ends at a line end).
fn parse_rows(
    b: &[u8],
    start: usize,
    specs: &[Spec],
    channel_count: usize,
    scale: f64,
    up: UpAxis,
) -> Result<Rows, (usize, String)> {
    let mut rows = Rows::default();
    let lines = b[start..].iter().filter(|&&c| c == b'\n').count() + 1;
    let max_rows = lines.min((b.len() - start) / (2 * channel_count) + 1);
    rows.rotations.reserve(max_rows * specs.len());
    rows.translations.reserve(max_rows * specs.len());
    let mut row = vec![0.0f64; channel_count];
    let (mut i, mut k, mut line_start) = (start, 0usize, start);
    let end_line = |rows: &mut Rows, row: &[f64], k: usize, line_start: usize| -> Result<(), (usize, String)> {
        if k == 0 {
            return Ok(());
        }
        if let Some((o, k)) = rows.short {
            return Err((o, format!("a frame has {k} values, expected {channel_count}")));
        }
        if k < channel_count {
            rows.short = Some((line_start, k));
            return Ok(());
        }
        rows.frames += 1;
        for s in specs {
            let mut t = s.offset;
            let mut r = Rot::IDENTITY;
            for (c, &v) in s.channels.iter().zip(&row[s.first..]) {
                match *c {
                    Channel::Position(a) => t[a] = v,
                    Channel::Rotation(a) => r = r.mul(Rot::about(a, v.to_radians())),
                }
            }
            rows.translations.push(up.to_z_up(to_vec3(t, scale)));
            rows.rotations.push(r.to_z_up(up));
        }
        Ok(())
    };
    while i < b.len() {
        let c = b[i];
        if c == b'\n' {
            end_line(&mut rows, &row, k, line_start)?;
            k = 0;
            i += 1;
            line_start = i;
            continue;
        }
        if c <= b' ' {
            i += 1;
            continue;
        }
        let ts = i;
        while i < b.len() && b[i] > b' ' {
            i += 1;
        }
        let tok = &b[ts..i];
        if k == channel_count {
            return Err((ts, format!("a frame has more than {channel_count} values")));
        }
        row[k] = number(tok).ok_or_else(|| (ts, format!("`{}` is not a number", text(tok))))?;
        k += 1;
    }
    end_line(&mut rows, &row, k, line_start)?;
    Ok(rows)
}

#[inline]
fn to_vec3(v: [f64; 3], scale: f64) -> Vec3 {
    Vec3::new((v[0] * scale) as f32, (v[1] * scale) as f32, (v[2] * scale) as f32)
}

/// The extent of the rest pose along the up axis, in file units.
fn rest_height(joints: &[FileJoint], up: UpAxis) -> f64 {
    let axis = match up {
        UpAxis::X => 0,
        UpAxis::Y => 1,
        UpAxis::Z => 2,
    };
    let mut heights: Vec<f64> = Vec::with_capacity(joints.len());
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for j in joints {
        let h = j.parent.map_or(0.0, |p| heights[p]) + j.offset[axis];
        heights.push(h);
        for v in std::iter::once(h).chain(j.end_site.map(|e| h + e[axis])) {
            lo = lo.min(v);
            hi = hi.max(v);
        }
    }
    hi - lo
}

/// Whether a skeleton is CMU's Acclaim skeleton as its BVH conversions name it: hip
/// joints `LHipJoint` and `RHipJoint` (CMU's ASF bones `lhipjoint`, `rhipjoint`, kept by
/// cgspeed's "3dsMax" and "MotionBuilder" conversions; no other common skeleton has them).
fn cmu_style(joints: &[FileJoint]) -> bool {
    let has = |name: &str| joints.iter().any(|j| j.name.trim().eq_ignore_ascii_case(name));
    has("lhipjoint") && has("rhipjoint")
}

/// Rest-pose heights, in file units, of a person in Acclaim units (0.85 m to 2.54 m): as
/// centimetres they would be a doll of 15 to 45 cm.
const ACCLAIM_HEIGHTS: std::ops::RangeInclusive<f64> = 15.0..=45.0;

/// The unit a rest-pose height suggests (and, for a CMU-style skeleton, its names), and the
/// warning that says so.
fn guess_unit(h: f64, cmu_style: bool) -> (LengthUnit, String) {
    if cmu_style && ACCLAIM_HEIGHTS.contains(&h) {
        let metres = h * LengthUnit::Acclaim.metres();
        return (
            LengthUnit::Acclaim,
            format!(
                "BVH declares no unit: guessed acclaim (1 unit = 0.0254/0.45 m) from the CMU skeleton (LHipJoint, \
                 RHipJoint) and its rest-pose height of {h:.4} units ({metres:.2} m; {h:.1} cm would be a doll); \
                 give --units if that is wrong"
            ),
        );
    }
    let unit = match h {
        h if h > 0.3 && h <= 3.0 => Some(LengthUnit::Metre),
        h if h > 30.0 && h <= 300.0 => Some(LengthUnit::Centimetre),
        h if h > 300.0 && h <= 3000.0 => Some(LengthUnit::Millimetre),
        _ => None,
    };
    match unit {
        Some(u) => (u, format!("BVH declares no unit: guessed {u} from the rest-pose height of {h:.4} units")),
        None => (
            LengthUnit::Centimetre,
            format!(
                "BVH declares no unit and the rest-pose height of {h:.4} units fits none (m, cm, mm): assumed cm; \
                 give the unit explicitly if that is wrong"
            ),
        ),
    }
}

fn build_skeleton(joints: Vec<FileJoint>, scale: f64, up: UpAxis, warnings: &mut Warnings) -> Skeleton {
    let mut seen = std::collections::HashSet::new();
    // The next suffix to try for each repeated name, so many repeats stay linear.
    let mut next: std::collections::HashMap<String, usize> = std::collections::HashMap::new();
    let joints = joints
        .into_iter()
        .map(|j| {
            let mut name = j.name;
            if !seen.insert(name.clone()) {
                let i = next.entry(name.clone()).or_insert(2);
                let unique = loop {
                    let candidate = format!("{name}_{i}");
                    *i += 1;
                    if !seen.contains(&candidate) {
                        break candidate;
                    }
                };
                warnings.push(j.name_at as u64, format!("joint name `{name}` is used twice; renamed `{unique}`"));
                seen.insert(unique.clone());
                name = unique;
            }
            Joint {
                name,
                parent: j.parent,
                offset: up.to_z_up(to_vec3(j.offset, scale)),
                end_site: j.end_site.map(|e| up.to_z_up(to_vec3(e, scale))),
            }
        })
        .collect();
    Skeleton { joints }
}

/// A joint name the reader gives back unchanged: one line, no braces, not empty.
fn clean_name(name: &str, index: usize) -> Cow<'_, str> {
    let bad = |c: char| c.is_control() || c == '{' || c == '}';
    let trimmed = name.trim();
    if trimmed.is_empty() {
        Cow::Owned(format!("joint{index}"))
    } else if trimmed.len() != name.len() || name.contains(bad) {
        Cow::Owned(trimmed.replace(bad, "_"))
    } else {
        Cow::Borrowed(name)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small deterministic generator, so failures reproduce.
    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> f64 {
            self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    fn angle_between(a: Rot, b: Rot) -> f64 {
        let d = a.0.iter().zip(&b.0).map(|(x, y)| x * y).sum::<f64>().abs().min(1.0);
        2.0 * d.acos()
    }

    fn zxy(a: [f64; 3]) -> Rot {
        Rot::about(2, a[0]).mul(Rot::about(0, a[1])).mul(Rot::about(1, a[2]))
    }

    #[test]
    fn zxy_decomposition_rebuilds_random_rotations() {
        let mut rng = Lcg(7);
        for _ in 0..10_000 {
            let q = [rng.next() - 0.5, rng.next() - 0.5, rng.next() - 0.5, rng.next() - 0.5];
            let n = q.iter().map(|x| x * x).sum::<f64>().sqrt();
            let r = Rot(q.map(|x| x / n));
            let a = euler_zxy(r);
            assert!(a[1].abs() <= std::f64::consts::FRAC_PI_2 + 1e-12);
            assert!(angle_between(zxy(a), r) < 1e-7, "{r:?} -> {a:?}");
        }
    }

    #[test]
    fn zxy_decomposition_is_exact_at_gimbal_lock() {
        let mut rng = Lcg(11);
        for x in [90.0f64, -90.0, 89.9999999, -89.99999] {
            for _ in 0..200 {
                let a = [(rng.next() - 0.5) * 360.0, x, (rng.next() - 0.5) * 360.0].map(f64::to_radians);
                let r = zxy(a);
                assert!(angle_between(zxy(euler_zxy(r)), r) < 1e-7, "{a:?}");
            }
        }
        assert_eq!(euler_zxy(Rot::IDENTITY), [0.0, 0.0, 0.0]);
    }

    /// A standing skeleton `height` units tall: legs down from the hips under `hip`-named
    /// joints, a spine up to the head.
    fn standing(hip: [&str; 2], height: f64) -> String {
        let (down, up) = (height * 0.5, height * 0.5);
        let leg = |name: &str, x: f64| {
            format!(
                "\tJOINT {name}\n\t{{\n\t\tOFFSET 0 0 0\n\t\tCHANNELS 3 Zrotation Yrotation Xrotation\n\
                 \t\tJOINT {name}Knee\n\t\t{{\n\t\t\tOFFSET {x} {} 0\n\t\t\tCHANNELS 3 Zrotation Yrotation Xrotation\n\
                 \t\t\tEnd Site\n\t\t\t{{\n\t\t\t\tOFFSET 0 {} 0\n\t\t\t}}\n\t\t}}\n\t}}\n",
                -down / 2.0,
                -down / 2.0
            )
        };
        format!(
            "HIERARCHY\nROOT Hips\n{{\n\tOFFSET 0 0 0\n\tCHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation\n\
             {}{}\tJOINT Neck\n\t{{\n\t\tOFFSET 0 {up} 0\n\t\tCHANNELS 3 Zrotation Yrotation Xrotation\n\
             \t\tEnd Site\n\t\t{{\n\t\t\tOFFSET 0 0 0\n\t\t}}\n\t}}\n}}\n\
             MOTION\nFrames: 1\nFrame Time: 0.008333\n0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0\n",
            leg(hip[0], 1.0),
            leg(hip[1], -1.0)
        )
    }

    /// Issue 11: CMU's skeleton 30 units tall is in Acclaim units (a guess, warned); the
    /// same skeleton in centimetres, or another skeleton 30 units tall, is not.
    #[test]
    fn r11_a_cmu_skeleton_of_acclaim_size_is_read_in_acclaim_units() {
        let read = |text: &str| read_bytes(text.as_bytes(), &ReadOptions::default()).unwrap();
        let cmu = read(&standing(["LHipJoint", "RHipJoint"], 30.0));
        assert_eq!(cmu.source.unit, LengthUnit::Acclaim);
        let guess = cmu.warnings.iter().find(|w| w.message.contains("guessed acclaim")).expect("a warning");
        assert!(guess.message.contains("30.0000 units (1.69 m"), "{}", guess.message);
        // 15 units up to the neck, 7.5 down to each knee: 0.0254/0.45 m each.
        let expect = (15.0 * LengthUnit::Acclaim.metres()) as f32;
        let neck = cmu.skeleton.index("Neck").unwrap();
        assert!((cmu.skeleton.joints[neck].offset.z - expect).abs() < 1e-6);
        let knee = cmu.skeleton.index("LHipJointKnee").unwrap();
        assert!((cmu.skeleton.joints[knee].offset.z + expect / 2.0).abs() < 1e-6);

        let centimetres = read(&standing(["LHipJoint", "RHipJoint"], 169.0));
        assert_eq!(centimetres.source.unit, LengthUnit::Centimetre);
        let other = read(&standing(["LeftUpLeg", "RightUpLeg"], 30.0));
        assert_eq!(other.source.unit, LengthUnit::Centimetre);
        assert!(other.warnings.iter().all(|w| !w.message.contains("acclaim")), "{:?}", other.warnings);
        let giant = read(&standing(["LHipJoint", "RHipJoint"], 60.0));
        assert_eq!(giant.source.unit, LengthUnit::Centimetre);
        let given = ReadOptions { unit: Some(LengthUnit::Centimetre), up: None };
        let f = read_bytes(standing(["LHipJoint", "RHipJoint"], 30.0).as_bytes(), &given).unwrap();
        assert_eq!(f.source.unit, LengthUnit::Centimetre);
        assert!(f.warnings.is_empty(), "{:?}", f.warnings);
    }

    const SMALL: &str = "HIERARCHY\r\nROOT Hips\r\n{\r\n\tOFFSET 0 90 0\r\n\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\r\n\
        \tJOINT Left Up Leg:1 {\r\n\t\tOFFSET 10 -1e-05 -0\r\n\t\tCHANNELS 3 Xrotation Zrotation Yrotation\r\n\
        \t\tEnd Site\r\n\t\t{\r\n\t\t\tOFFSET 0 -80 0\r\n\t\t}\r\n\t}\r\n}\r\n\
        MOTION\r\nFrames:\t2\r\nFrame Time:\t0.008333\r\n\
        1 90 2 0 0 0 90 0 0\r\n  1.5\t91 2 -0 0 0 0 0 90  \r\n";

    #[test]
    fn reads_a_small_file() {
        let f = read_bytes(SMALL.as_bytes(), &ReadOptions::default()).unwrap();
        let s = &f.skeleton;
        assert_eq!(s.len(), 2);
        assert_eq!(s.joints[1].name, "Left Up Leg:1");
        assert_eq!(s.joints[1].parent, Some(0));
        // cm (height 170), Y up: file (10, 0, 0) -> (0.1, 0, 0); end site (0, -80, 0) -> (0, 0, -0.8).
        assert!((s.joints[1].offset - Vec3::new(0.1, 0.0, 0.0)).length() < 1e-6);
        assert!((s.joints[1].end_site.unwrap() - Vec3::new(0.0, 0.0, -0.8)).length() < 1e-6);
        assert_eq!(f.source, Conventions { unit: LengthUnit::Centimetre, up: UpAxis::Y });
        assert!(f.warnings.iter().any(|w| w.message.contains("guessed cm")), "{:?}", f.warnings);
        assert_eq!(f.motion.frame_count(), 2);
        assert_eq!(f.motion.frame_rate, 120.0, "0.008333 is 1/120 printed to six decimals");
        // Frame 0: root at file (1, 90, 2) -> (0.01, -0.02, 0.9); the leg turns 90° about X.
        assert!((f.motion.root_translation(0) - Vec3::new(0.01, -0.02, 0.9)).length() < 1e-6);
        let p = f.motion.world_positions(s, 0);
        assert!((p[1] - Vec3::new(0.11, -0.02, 0.9)).length() < 1e-6);
        // File X is our X, so the rotation is still 90° about X.
        let q = f.motion.frame_rotations(0)[1];
        assert!(q.angle_between(Quat::from_rotation_x(std::f32::consts::FRAC_PI_2)) < 1e-6);
        // Frame 1: the leg's channels are X Z Y: 90° about local Y.
        let q = f.motion.frame_rotations(1)[1];
        assert!(q.angle_between(Quat::from_rotation_z(std::f32::consts::FRAC_PI_2)) < 1e-6);
    }

    #[test]
    fn reads_gzip_input() {
        let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
        gz.write_all(SMALL.as_bytes()).unwrap();
        let f = read_bytes(&gz.finish().unwrap(), &ReadOptions::default()).unwrap();
        assert_eq!(f.motion.frame_count(), 2);
    }

    #[test]
    fn rotation_channels_compose_in_listed_order() {
        let file = "HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 3 Yrotation Xrotation Zrotation\n\
            End Site\n{\nOFFSET 0 100 0\n}\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\n30 40 50\n";
        let f = read_bytes(file.as_bytes(), &ReadOptions { up: Some(UpAxis::Z), ..Default::default() }).unwrap();
        let want = Quat::from_rotation_y(30f32.to_radians())
            * Quat::from_rotation_x(40f32.to_radians())
            * Quat::from_rotation_z(50f32.to_radians());
        assert!(f.motion.rotations[0].angle_between(want) < 1e-6);
    }

    #[test]
    fn tolerates_truncation_and_frame_count_mismatch() {
        let cut = &SMALL[..SMALL.len() - 12];
        let f = read_bytes(cut.as_bytes(), &ReadOptions::default()).unwrap();
        assert_eq!(f.motion.frame_count(), 1);
        assert!(f.warnings.iter().any(|w| w.message.contains("dropped")), "{:?}", f.warnings);
        assert!(f.warnings.iter().any(|w| w.message.contains("header says 2 frames but 1")));
    }

    #[test]
    fn errors_say_where() {
        let bad = SMALL.replace("Xrotation Zrotation", "Xrotation Wrotation");
        let e = read_bytes(bad.as_bytes(), &ReadOptions::default()).unwrap_err().to_string();
        assert!(e.contains("line 8: unknown channel `Wrotation`"), "{e}");
        let bad = SMALL.replace("90 0 0\r\n", "90 0 x\r\n");
        let e = read_bytes(bad.as_bytes(), &ReadOptions::default()).unwrap_err().to_string();
        assert!(e.contains("line 18: `x` is not a number"), "{e}");
        let bad = SMALL.replace("1 90 2 0 0 0 90 0 0", "1 90 2 0 0 0 90 0");
        let e = read_bytes(bad.as_bytes(), &ReadOptions::default()).unwrap_err().to_string();
        assert!(e.contains("line 18: a frame has 8 values, expected 9"), "{e}");
        let e = read_bytes(b"HIERARCHY\nROOT a\nOFFSET", &ReadOptions::default()).unwrap_err().to_string();
        assert!(e.contains("expected `{`"), "{e}");
    }

    #[test]
    fn a_small_file_cannot_ask_for_a_huge_motion() {
        let mut file = String::from("HIERARCHY\nROOT r\n{\nCHANNELS 1 Xrotation\n");
        file += &"JOINT j\n{\n".repeat(2000);
        file += &"}\n".repeat(2001);
        file += "MOTION\nFrames: 70000\nFrame Time: 0.1\n";
        file += &"0\n".repeat(70_000);
        let e = read_bytes(file.as_bytes(), &ReadOptions::default()).unwrap_err();
        assert!(matches!(e, Error::Limit { .. }), "{e}");
    }

    #[test]
    fn several_roots_and_duplicate_names() {
        let file = "HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n}\n\
            ROOT a\n{\nOFFSET 1 0 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n}\n\
            MOTION\nFrames: 1\nFrame Time: 0.1\n0 0 0 0 0 0\n";
        let f =
            read_bytes(file.as_bytes(), &ReadOptions { unit: Some(LengthUnit::Metre), ..Default::default() }).unwrap();
        assert_eq!(f.skeleton.joints[1].parent, None);
        assert_eq!(f.skeleton.joints[1].name, "a_2");
        f.skeleton.validate().unwrap();
    }

    #[test]
    fn writes_positions_only_where_animated() {
        let f = read_bytes(SMALL.as_bytes(), &ReadOptions::default()).unwrap();
        let mut motion = f.motion.clone();
        let mut out = Vec::new();
        write(&f.skeleton, &motion, &mut out, &WriteOptions::default()).unwrap();
        let text = String::from_utf8(out).unwrap();
        assert!(
            text.contains(
                "\tJOINT Left Up Leg:1\n\t{\n\t\tOFFSET 10.000000 -0.000010 -0.000000\n\t\tCHANNELS 3 Zrotation"
            ),
            "{text}"
        );
        motion.translations[1].x += 0.01;
        let mut out = Vec::new();
        write(&f.skeleton, &motion, &mut out, &WriteOptions::default()).unwrap();
        let text = String::from_utf8(out).unwrap();
        assert!(text.contains("\t\tCHANNELS 6 Xposition"), "{text}");
        let back = read_bytes(text.as_bytes(), &ReadOptions::default()).unwrap();
        let (a, b) = (motion.world_positions(&f.skeleton, 0), back.motion.world_positions(&back.skeleton, 0));
        assert!(a.iter().zip(&b).all(|(a, b)| (*a - *b).length() < 1e-6));
    }

    #[test]
    fn writer_rejects_mismatched_motion() {
        let f = read_bytes(SMALL.as_bytes(), &ReadOptions::default()).unwrap();
        let mut motion = f.motion.clone();
        motion.rotations.pop();
        assert!(matches!(
            write(&f.skeleton, &motion, &mut Vec::new(), &WriteOptions::default()),
            Err(Error::Unsupported { .. })
        ));
    }
}
