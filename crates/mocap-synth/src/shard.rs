/*!
Training shards: compact binary files of whole synthetic takes, raw and clean markers with
everything the solver trains on beside them.

A shard holds whole takes, not windows, with an index of where each take starts, so a
loader can cut windows of any length (the paper uses 64 frames) and seek to any take. One
shard has one marker set and one rig (their names, parents and body parts are stored once,
in [`ShardMeta`]); every take carries its own subject (skeleton offsets), suit (marker
configuration), motion and corruption.

The writer streams: [`ShardWriter::push`] writes a take as soon as it is given, and the take
count, index and checksum go in a trailer written by [`ShardWriter::finish`]. A reader
checks the header, the trailer and a CRC-32 of the whole file before it parses anything, so
a truncated or damaged shard is rejected with a [`ShardError`], never a panic.

# Layout
Little-endian throughout. `pad4` is zero bytes up to the next multiple of 4 bytes from the
start of the file, `pad8` likewise; every section and record starts at a multiple of 4, so
each array can be mapped in place (numpy `frombuffer` with the offsets below). A `string` is
a `u32` byte length, that many UTF-8 bytes, then `pad4`. `F` is a take's frame count, `M`
the marker count, `J` the joint count, cells are frame-major (`frame * M + marker`).

Header, 32 bytes at offset 0:

| offset | size | field |
|---|---|---|
| 0 | 8 | magic `MCSHARD1` |
| 8 | 4 | `u32` format version, 1 |
| 12 | 4 | `u32` M, markers per frame |
| 16 | 4 | `u32` J, joints (at most 255: joint indices are `u8`, 255 is "none") |
| 20 | 4 | `u32` length of the meta section in bytes (a multiple of 4) |
| 24 | 4 | `u32` reserved, 0 |
| 28 | 4 | `u32` CRC-32 (IEEE) of bytes 0..28 |

Meta section, at offset 32:
- M `string`: marker names;
- M `u8`: marker body-part ids (as the marker set numbers them), `pad4`;
- `u32` R, then R `u32`: indices of the reference markers;
- J `string`: joint names;
- J `u8`: joint parents (255 for a root; a parent precedes its children), `pad4`;
- J `u8`: joint body-part ids, `pad4`.

Take records, one after another, each at the offset the index gives:
- `string`: take name;
- `u32` F; `f32` frame rate (frames per second);
- `u32` subject id, `u32` suit id (marker configuration), `u32` motion id;
- `u8` split (0 train, 1 validation, 2 test), `u8` flags (bit 0: left-right mirrored; other
  bits 0), 2 zero bytes;
- M × 4 `u8`: for each marker, the joints it is skinned to (255 for an unused slot);
- M × 4 `f32`: the skinning weights of those slots (0 for an unused slot);
- M × 4 × 3 `f32`: the marker's offset in each slot joint's frame, metres;
- J × 3 `f32`: template skeleton: each joint's rest offset from its parent, metres;
- F × J × 4 `f32`: local joint rotations, unit quaternions (x, y, z, w);
- F × 3 `f32`: root translation, metres;
- F × M × 3 `f32`: clean markers, metres;
- F × M × 3 `f32`: raw (corrupted) markers, metres, zero where invalid;
- ⌈F·M / 8⌉ bytes: validity, one bit per cell, cell `i` in bit `i % 8` of byte `i / 8`;
  `pad4`;
- F × M `u8`: corruption kind per cell ([`crate::corruption::kind`] bits); `pad4`;
- `u32` G, then G × (`u32` frame, 3 `f32` position): ghost points (unlabelled).

Then `pad8` and the index: T `u64`, the offset of each take record from the start of the
file.

Trailer, the last 32 bytes:

| offset | size | field |
|---|---|---|
| 0 | 8 | `u64` offset of the index |
| 8 | 4 | `u32` T, number of takes |
| 12 | 4 | `u32` reserved, 0 |
| 16 | 4 | `u32` CRC-32 of every byte of the file before the trailer |
| 20 | 4 | `u32` CRC-32 of trailer bytes 0..20 |
| 24 | 8 | magic `MCSHEND1` |
*/

use crate::corruption::Ghost;
use mocap_core::{Quat, Vec3};
use std::io::{Read, Write};

const MAGIC: &[u8; 8] = b"MCSHARD1";
const END_MAGIC: &[u8; 8] = b"MCSHEND1";
const VERSION: u32 = 1;
const HEADER_LEN: usize = 32;
const TRAILER_LEN: usize = 32;
/// Joint index meaning "no joint" (an unused skinning slot, a root's parent).
pub const NO_JOINT: u8 = 255;

/// Which part of the data set a take belongs to.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Split {
    /// Training data.
    #[default]
    Train,
    /// Validation data (model selection).
    Validation,
    /// Test data: subjects and motions never seen in training.
    Test,
}

/// What every take of a shard shares: the marker set and the rig.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ShardMeta {
    /// Marker names, in cell order.
    pub marker_names: Vec<String>,
    /// Body-part id of each marker (for loss weighting; the marker set defines the ids).
    pub marker_body_parts: Vec<u8>,
    /// Indices of the reference markers (for rigid registration).
    pub reference_markers: Vec<u32>,
    /// Joint names, parents first.
    pub joint_names: Vec<String>,
    /// Parent of each joint, `None` for a root; a parent precedes its children.
    pub joint_parents: Vec<Option<usize>>,
    /// Body-part id of each joint.
    pub joint_body_parts: Vec<u8>,
}

/// One synthetic take. Sizes: `F` frames (the length of `root_translation`), `M` markers
/// and `J` joints of the shard's [`ShardMeta`]; cells are frame-major.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TakeRecord {
    /// A name for people (source motion and variant).
    pub name: String,
    /// Frames per second.
    pub frame_rate: f32,
    /// Synthetic subject (body) id.
    pub subject: u32,
    /// Suit (marker configuration) id.
    pub suit: u32,
    /// Source motion id.
    pub motion: u32,
    /// Train, validation or test.
    pub split: Split,
    /// Whether the motion was mirrored left-right.
    pub mirrored: bool,
    /// M entries: the joints each marker is skinned to, [`NO_JOINT`] for unused slots.
    pub marker_joints: Vec<[u8; 4]>,
    /// M entries: the weights of those slots (0 for unused ones).
    pub marker_weights: Vec<[f32; 4]>,
    /// M entries: the marker's offset in each slot joint's frame, metres.
    pub marker_offsets: Vec<[Vec3; 4]>,
    /// J entries: each joint's rest offset from its parent, metres.
    pub skeleton_offsets: Vec<Vec3>,
    /// F × J local joint rotations.
    pub rotations: Vec<Quat>,
    /// F root translations, metres.
    pub root_translation: Vec<Vec3>,
    /// F × M clean markers, metres.
    pub clean: Vec<Vec3>,
    /// F × M raw markers, metres, zero where invalid.
    pub raw: Vec<Vec3>,
    /// F × M validity of the raw markers.
    pub valid: Vec<bool>,
    /// F × M corruption kinds ([`crate::corruption::kind`] bits).
    pub kind: Vec<u8>,
    /// Unlabelled points, frames below F.
    pub ghosts: Vec<Ghost>,
}

impl TakeRecord {
    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.root_translation.len()
    }
}

/// Why a shard could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum ShardError {
    /// Reading or writing failed.
    #[error("shard I/O: {0}")]
    Io(#[from] std::io::Error),
    /// The bytes do not start with `MCSHARD1`.
    #[error("not a training shard (no MCSHARD1 magic)")]
    NotAShard,
    /// A shard of a version this build does not read.
    #[error("shard format version {0} is not supported (this build reads version 1)")]
    Version(u32),
    /// Truncated, damaged or inconsistent.
    #[error("corrupt shard: {0}")]
    Corrupt(String),
    /// What was handed to the writer does not fit the format or the shard's meta.
    #[error("invalid shard content: {0}")]
    Invalid(String),
}

fn invalid<T>(why: String) -> Result<T, ShardError> {
    Err(ShardError::Invalid(why))
}

/// Writes takes to a shard as they come; [`ShardWriter::finish`] completes the file.
pub struct ShardWriter<W: Write> {
    out: W,
    crc: crc32fast::Hasher,
    written: u64,
    offsets: Vec<u64>,
    markers: usize,
    joints: usize,
}

impl<W: Write> ShardWriter<W> {
    /// Starts a shard for a marker set and rig, writing its header and meta section.
    pub fn new(out: W, meta: &ShardMeta) -> Result<ShardWriter<W>, ShardError> {
        let (m, j) = (meta.marker_names.len(), meta.joint_names.len());
        if j > NO_JOINT as usize {
            return invalid(format!("{j} joints: at most 255 fit u8 joint indices"));
        }
        if m > u32::MAX as usize {
            return invalid(format!("{m} markers"));
        }
        if meta.marker_body_parts.len() != m {
            return invalid(format!("{} marker body parts for {m} markers", meta.marker_body_parts.len()));
        }
        if meta.joint_parents.len() != j || meta.joint_body_parts.len() != j {
            return invalid(format!("joint parents and body parts do not match {j} joints"));
        }
        if let Some(&r) = meta.reference_markers.iter().find(|&&r| r as usize >= m) {
            return invalid(format!("reference marker {r} of {m} markers"));
        }
        for (i, p) in meta.joint_parents.iter().enumerate() {
            if p.is_some_and(|p| p >= i) {
                return invalid(format!("joint {i} has parent {p:?}, which does not precede it"));
            }
        }
        let mut body = Buf::default();
        for name in &meta.marker_names {
            body.string(name)?;
        }
        body.bytes(&meta.marker_body_parts);
        body.pad(4);
        body.u32(meta.reference_markers.len() as u32);
        meta.reference_markers.iter().for_each(|&r| body.u32(r));
        for name in &meta.joint_names {
            body.string(name)?;
        }
        let parents: Vec<u8> = meta.joint_parents.iter().map(|p| p.map_or(NO_JOINT, |p| p as u8)).collect();
        body.bytes(&parents);
        body.pad(4);
        body.bytes(&meta.joint_body_parts);
        body.pad(4);
        let meta_len = u32::try_from(body.0.len()).or_else(|_| invalid("meta section over 4 GiB".into()))?;

        let mut header = Buf::default();
        header.bytes(MAGIC);
        header.u32(VERSION);
        header.u32(m as u32);
        header.u32(j as u32);
        header.u32(meta_len);
        header.u32(0);
        header.u32(crc32fast::hash(&header.0));
        let mut writer =
            ShardWriter { out, crc: crc32fast::Hasher::new(), written: 0, offsets: Vec::new(), markers: m, joints: j };
        writer.emit(&header.0)?;
        writer.emit(&body.0)?;
        Ok(writer)
    }

    fn emit(&mut self, bytes: &[u8]) -> Result<(), ShardError> {
        self.out.write_all(bytes)?;
        self.crc.update(bytes);
        self.written += bytes.len() as u64;
        Ok(())
    }

    /// Appends a take, after checking that its sizes fit the shard.
    pub fn push(&mut self, take: &TakeRecord) -> Result<(), ShardError> {
        let (m, j, f) = (self.markers, self.joints, take.frames());
        let cells = f.checked_mul(m).ok_or_else(|| ShardError::Invalid("frame count overflows".into()))?;
        for (what, len, want) in [
            ("marker_joints", take.marker_joints.len(), m),
            ("marker_weights", take.marker_weights.len(), m),
            ("marker_offsets", take.marker_offsets.len(), m),
            ("skeleton_offsets", take.skeleton_offsets.len(), j),
            ("rotations", take.rotations.len(), f.saturating_mul(j)),
            ("clean", take.clean.len(), cells),
            ("raw", take.raw.len(), cells),
            ("valid", take.valid.len(), cells),
            ("kind", take.kind.len(), cells),
        ] {
            if len != want {
                return invalid(format!("take {:?}: {what} has {len} entries, not {want}", take.name));
            }
        }
        if f > u32::MAX as usize || take.ghosts.len() > u32::MAX as usize {
            return invalid(format!("take {:?} is too long", take.name));
        }
        if let Some(g) = take.ghosts.iter().find(|g| g.frame as usize >= f) {
            return invalid(format!("take {:?}: ghost in frame {} of {f}", take.name, g.frame));
        }
        if let Some(slot) = take.marker_joints.iter().flatten().find(|&&i| i != NO_JOINT && i as usize >= j) {
            return invalid(format!("take {:?}: marker skinned to joint {slot} of {j}", take.name));
        }
        let mut b = Buf::default();
        b.string(&take.name)?;
        b.u32(f as u32);
        b.f32(take.frame_rate);
        b.u32(take.subject);
        b.u32(take.suit);
        b.u32(take.motion);
        b.bytes(&[take.split as u8, take.mirrored as u8, 0, 0]);
        take.marker_joints.iter().for_each(|s| b.bytes(s));
        take.marker_weights.iter().flatten().for_each(|&w| b.f32(w));
        take.marker_offsets.iter().flatten().for_each(|&o| b.vec3(o));
        take.skeleton_offsets.iter().for_each(|&o| b.vec3(o));
        take.rotations.iter().for_each(|q| q.to_array().iter().for_each(|&c| b.f32(c)));
        take.root_translation.iter().for_each(|&t| b.vec3(t));
        take.clean.iter().for_each(|&p| b.vec3(p));
        take.raw.iter().for_each(|&p| b.vec3(p));
        let mut bits = vec![0u8; cells.div_ceil(8)];
        for (i, _) in take.valid.iter().enumerate().filter(|(_, v)| **v) {
            bits[i / 8] |= 1 << (i % 8);
        }
        b.bytes(&bits);
        b.pad(4);
        b.bytes(&take.kind);
        b.pad(4);
        b.u32(take.ghosts.len() as u32);
        for g in &take.ghosts {
            b.u32(g.frame);
            b.vec3(g.position);
        }
        self.offsets.push(self.written);
        self.emit(&b.0)
    }

    /// Writes the index and trailer, flushes, and hands the output back.
    pub fn finish(mut self) -> Result<W, ShardError> {
        let mut index = Buf(vec![0; (8 - self.written as usize % 8) % 8]);
        let index_offset = self.written + index.0.len() as u64;
        self.offsets.iter().for_each(|&o| index.0.extend_from_slice(&o.to_le_bytes()));
        self.emit(&index.0)?;
        let mut trailer = Buf::default();
        trailer.0.extend_from_slice(&index_offset.to_le_bytes());
        trailer.u32(self.offsets.len() as u32);
        trailer.u32(0);
        trailer.u32(self.crc.clone().finalize());
        trailer.u32(crc32fast::hash(&trailer.0));
        trailer.bytes(END_MAGIC);
        self.out.write_all(&trailer.0)?;
        self.out.flush()?;
        Ok(self.out)
    }
}

/// A growing little-endian byte buffer; offsets are relative to the file start because
/// every buffer starts at a multiple of 4.
#[derive(Default)]
struct Buf(Vec<u8>);

impl Buf {
    fn bytes(&mut self, b: &[u8]) {
        self.0.extend_from_slice(b);
    }
    fn u32(&mut self, v: u32) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn f32(&mut self, v: f32) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn vec3(&mut self, v: Vec3) {
        v.to_array().iter().for_each(|&c| self.f32(c));
    }
    fn pad(&mut self, to: usize) {
        self.0.resize(self.0.len().next_multiple_of(to), 0);
    }
    fn string(&mut self, s: &str) -> Result<(), ShardError> {
        let len = u32::try_from(s.len()).or_else(|_| invalid("string over 4 GiB".into()))?;
        self.u32(len);
        self.bytes(s.as_bytes());
        self.pad(4);
        Ok(())
    }
}

/// A shard read whole.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Shard {
    /// The marker set and rig.
    pub meta: ShardMeta,
    /// The takes, in file order.
    pub takes: Vec<TakeRecord>,
}

/// Reads a shard held in memory, after checking it: takes one by one or all at once.
pub struct ShardReader<'a> {
    bytes: &'a [u8],
    meta: ShardMeta,
    /// Start and end of each take record.
    extents: Vec<(usize, usize)>,
}

impl<'a> ShardReader<'a> {
    /// Checks the header, trailer and checksums, and reads the meta section and index.
    pub fn open(bytes: &'a [u8]) -> Result<ShardReader<'a>, ShardError> {
        if bytes.len() < MAGIC.len() || &bytes[..MAGIC.len()] != MAGIC {
            return Err(ShardError::NotAShard);
        }
        if bytes.len() < HEADER_LEN + TRAILER_LEN {
            return corrupt("shorter than a header and a trailer (truncated)");
        }
        let mut h = Cursor { bytes, at: 8, end: HEADER_LEN };
        let version = h.u32()?;
        let (m, j, meta_len) = (h.u32()? as usize, h.u32()? as usize, h.u32()? as usize);
        let _reserved = h.u32()?;
        if h.u32()? != crc32fast::hash(&bytes[..28]) {
            return corrupt("header checksum mismatch");
        }
        if version != VERSION {
            return Err(ShardError::Version(version));
        }
        let trailer_at = bytes.len() - TRAILER_LEN;
        let trailer = &bytes[trailer_at..];
        if &trailer[24..] != END_MAGIC {
            return corrupt("no end marker (truncated or not finished)");
        }
        let mut t = Cursor { bytes, at: trailer_at, end: bytes.len() };
        let index_offset = t.u64()?;
        let takes = t.u32()? as usize;
        let _reserved = t.u32()?;
        let body_crc = t.u32()?;
        if t.u32()? != crc32fast::hash(&trailer[..20]) {
            return corrupt("trailer checksum mismatch");
        }
        if body_crc != crc32fast::hash(&bytes[..trailer_at]) {
            return corrupt("checksum mismatch (damaged)");
        }
        let meta_end = HEADER_LEN.checked_add(meta_len).filter(|&e| e <= trailer_at);
        let Some(meta_end) = meta_end else { return corrupt("meta section runs past the end") };
        if j > NO_JOINT as usize {
            return corrupt(format!("{j} joints"));
        }
        let index_offset = usize::try_from(index_offset).ok().filter(|&o| o >= meta_end && o <= trailer_at);
        let Some(index_offset) = index_offset else { return corrupt("index offset out of range") };
        if takes.checked_mul(8) != Some(trailer_at - index_offset) {
            return corrupt("index size does not match the take count");
        }
        let meta = read_meta(Cursor { bytes, at: HEADER_LEN, end: meta_end }, m, j)?;
        let mut index = Cursor { bytes, at: index_offset, end: trailer_at };
        let mut starts = Vec::with_capacity(takes);
        for _ in 0..takes {
            let start = usize::try_from(index.u64()?).map_err(|_| bad("take offset out of range"))?;
            starts.push(start);
        }
        let mut extents = Vec::with_capacity(takes);
        for (i, &start) in starts.iter().enumerate() {
            let end = starts.get(i + 1).copied().unwrap_or(index_offset);
            if start < meta_end || start > end || end > index_offset {
                return corrupt(format!("take {i} has a bad offset"));
            }
            extents.push((start, end));
        }
        Ok(ShardReader { bytes, meta, extents })
    }

    /// Reads a whole shard from a reader (a file) and parses every take.
    pub fn read(mut input: impl Read) -> Result<Shard, ShardError> {
        let mut bytes = Vec::new();
        input.read_to_end(&mut bytes)?;
        let reader = ShardReader::open(&bytes)?;
        let takes = reader.iter().collect::<Result<Vec<_>, _>>()?;
        Ok(Shard { meta: reader.meta, takes })
    }

    /// The marker set and rig shared by the takes.
    pub fn meta(&self) -> &ShardMeta {
        &self.meta
    }

    /// Number of takes.
    pub fn len(&self) -> usize {
        self.extents.len()
    }

    /// Whether the shard holds no take.
    pub fn is_empty(&self) -> bool {
        self.extents.is_empty()
    }

    /// Parses take `i` (an error past the end).
    pub fn take(&self, i: usize) -> Result<TakeRecord, ShardError> {
        let &(start, end) = self.extents.get(i).ok_or_else(|| bad(format!("no take {i}")))?;
        read_take(
            Cursor { bytes: self.bytes, at: start, end },
            self.meta.marker_names.len(),
            self.meta.joint_names.len(),
            i + 1 == self.len(),
        )
    }

    /// Parses the takes in order.
    pub fn iter(&self) -> impl Iterator<Item = Result<TakeRecord, ShardError>> + '_ {
        (0..self.len()).map(|i| self.take(i))
    }
}

fn bad(why: impl Into<String>) -> ShardError {
    ShardError::Corrupt(why.into())
}

fn corrupt<T>(why: impl Into<String>) -> Result<T, ShardError> {
    Err(bad(why))
}

/// Bounds-checked little-endian reads from `bytes[at..end]`.
#[derive(Clone, Copy)]
struct Cursor<'a> {
    bytes: &'a [u8],
    at: usize,
    end: usize,
}

impl<'a> Cursor<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], ShardError> {
        let stop =
            self.at.checked_add(n).filter(|&s| s <= self.end).ok_or_else(|| bad("a record runs past its end"))?;
        let out = &self.bytes[self.at..stop];
        self.at = stop;
        Ok(out)
    }
    /// Takes `count * size` bytes, checking the product first so a damaged count cannot
    /// make the reader allocate.
    fn array(&mut self, count: usize, size: usize) -> Result<&'a [u8], ShardError> {
        let n = count.checked_mul(size).ok_or_else(|| bad("an array size overflows"))?;
        self.take(n)
    }
    fn u32(&mut self) -> Result<u32, ShardError> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into().expect("4 bytes")))
    }
    fn u64(&mut self) -> Result<u64, ShardError> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into().expect("8 bytes")))
    }
    fn f32(&mut self) -> Result<f32, ShardError> {
        Ok(f32::from_bits(self.u32()?))
    }
    fn pad(&mut self, to: usize) -> Result<(), ShardError> {
        let n = self.at.next_multiple_of(to) - self.at;
        self.take(n).map(|_| ())
    }
    fn string(&mut self) -> Result<String, ShardError> {
        let len = self.u32()? as usize;
        let s = std::str::from_utf8(self.take(len)?).map_err(|_| bad("a name is not UTF-8"))?.to_owned();
        self.pad(4)?;
        Ok(s)
    }
}

fn f32s(bytes: &[u8]) -> impl Iterator<Item = f32> + '_ {
    bytes.chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes")))
}

fn vec3s(bytes: &[u8]) -> Vec<Vec3> {
    let f: Vec<f32> = f32s(bytes).collect();
    f.chunks_exact(3).map(Vec3::from_slice).collect()
}

fn read_meta(mut c: Cursor, m: usize, j: usize) -> Result<ShardMeta, ShardError> {
    // Names are pushed as they parse, and each takes at least 4 bytes: a damaged count
    // runs out of bytes before it can allocate much.
    let mut marker_names = Vec::new();
    for _ in 0..m {
        marker_names.push(c.string()?);
    }
    let marker_body_parts = c.take(m)?.to_vec();
    c.pad(4)?;
    let r = c.u32()? as usize;
    let reference_markers: Vec<u32> =
        c.array(r, 4)?.chunks_exact(4).map(|b| u32::from_le_bytes(b.try_into().expect("4 bytes"))).collect();
    if reference_markers.iter().any(|&r| r as usize >= m) {
        return corrupt("a reference marker index is out of range");
    }
    let mut joint_names = Vec::new();
    for _ in 0..j {
        joint_names.push(c.string()?);
    }
    let mut joint_parents = Vec::with_capacity(j);
    for (i, &p) in c.take(j)?.iter().enumerate() {
        if p != NO_JOINT && p as usize >= i {
            return corrupt(format!("joint {i} has parent {p}, which does not precede it"));
        }
        joint_parents.push((p != NO_JOINT).then_some(p as usize));
    }
    c.pad(4)?;
    let joint_body_parts = c.take(j)?.to_vec();
    c.pad(4)?;
    if c.at != c.end {
        return corrupt("meta section has trailing bytes");
    }
    Ok(ShardMeta { marker_names, marker_body_parts, reference_markers, joint_names, joint_parents, joint_body_parts })
}

/// Parses a take record from `c`; the `last` one is followed by the `pad8` before the index.
fn read_take(mut c: Cursor, m: usize, j: usize, last: bool) -> Result<TakeRecord, ShardError> {
    let name = c.string()?;
    let f = c.u32()? as usize;
    let frame_rate = c.f32()?;
    let (subject, suit, motion) = (c.u32()?, c.u32()?, c.u32()?);
    let flags = c.take(4)?;
    let split = match flags[0] {
        0 => Split::Train,
        1 => Split::Validation,
        2 => Split::Test,
        s => return corrupt(format!("take {name:?}: split {s}")),
    };
    if flags[1] > 1 {
        return corrupt(format!("take {name:?}: unknown flags {:#x}", flags[1]));
    }
    let mirrored = flags[1] == 1;
    let cells = f.checked_mul(m).ok_or_else(|| bad("frame count overflows"))?;
    let marker_joints: Vec<[u8; 4]> = c.array(m, 4)?.chunks_exact(4).map(|s| s.try_into().expect("4 bytes")).collect();
    if marker_joints.iter().flatten().any(|&i| i != NO_JOINT && i as usize >= j) {
        return corrupt(format!("take {name:?}: a marker is skinned to a joint out of range"));
    }
    let weights: Vec<f32> = f32s(c.array(m, 16)?).collect();
    let marker_weights = weights.chunks_exact(4).map(|w| w.try_into().expect("4 weights")).collect();
    let offsets = vec3s(c.array(m, 48)?);
    let marker_offsets = offsets.chunks_exact(4).map(|o| o.try_into().expect("4 offsets")).collect();
    let skeleton_offsets = vec3s(c.array(j, 12)?);
    let rotations = {
        let q: Vec<f32> = f32s(c.array(f.checked_mul(j).ok_or_else(|| bad("frame count overflows"))?, 16)?).collect();
        q.chunks_exact(4).map(Quat::from_slice).collect()
    };
    let root_translation = vec3s(c.array(f, 12)?);
    let clean = vec3s(c.array(cells, 12)?);
    let raw = vec3s(c.array(cells, 12)?);
    let bits = c.take(cells.div_ceil(8))?;
    let valid = (0..cells).map(|i| bits[i / 8] >> (i % 8) & 1 == 1).collect();
    c.pad(4)?;
    let kind = c.take(cells)?.to_vec();
    c.pad(4)?;
    let g = c.u32()? as usize;
    let mut ghosts = Vec::with_capacity(g.min((c.end - c.at) / 16));
    for _ in 0..g {
        let frame = c.u32()?;
        let position = Vec3::new(c.f32()?, c.f32()?, c.f32()?);
        if frame as usize >= f {
            return corrupt(format!("take {name:?}: ghost in frame {frame} of {f}"));
        }
        ghosts.push(Ghost { frame, position });
    }
    let pad8 = last && c.end - c.at < 8 && c.end.is_multiple_of(8) && c.bytes[c.at..c.end].iter().all(|&b| b == 0);
    if c.at != c.end && !pad8 {
        return corrupt(format!("take {name:?} has trailing bytes"));
    }
    Ok(TakeRecord {
        name,
        frame_rate,
        subject,
        suit,
        motion,
        split,
        mirrored,
        marker_joints,
        marker_weights,
        marker_offsets,
        skeleton_offsets,
        rotations,
        root_translation,
        clean,
        raw,
        valid,
        kind,
        ghosts,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The header, meta section and trailer byte for byte as the module documents them.
    #[test]
    fn layout_is_as_documented() {
        let meta = ShardMeta {
            marker_names: vec!["AB".into()],
            marker_body_parts: vec![3],
            reference_markers: vec![0],
            joint_names: vec!["root".into()],
            joint_parents: vec![None],
            joint_body_parts: vec![4],
        };
        let bytes = ShardWriter::new(Vec::new(), &meta).unwrap().finish().unwrap();
        let word = |at: usize| u32::from_le_bytes(bytes[at..at + 4].try_into().unwrap());
        assert_eq!(&bytes[..8], MAGIC);
        assert_eq!((word(8), word(12), word(16), word(20), word(24)), (1, 1, 1, 36, 0));
        assert_eq!(word(28), crc32fast::hash(&bytes[..28]));
        #[rustfmt::skip]
        let meta_bytes = [
            2, 0, 0, 0, b'A', b'B', 0, 0, // marker name, padded
            3, 0, 0, 0, // marker body part, padded
            1, 0, 0, 0, 0, 0, 0, 0, // one reference marker: 0
            4, 0, 0, 0, b'r', b'o', b'o', b't', // joint name
            255, 0, 0, 0, 4, 0, 0, 0, // parent (root), body part
        ];
        assert_eq!(&bytes[32..68], &meta_bytes);
        // No takes: pad8 (4 bytes), an empty index, then the trailer.
        assert_eq!(bytes.len(), 72 + 32);
        let trailer = &bytes[72..];
        assert_eq!(u64::from_le_bytes(trailer[..8].try_into().unwrap()), 72);
        assert_eq!(word(72 + 8), 0);
        assert_eq!(word(72 + 16), crc32fast::hash(&bytes[..72]));
        assert_eq!(word(72 + 20), crc32fast::hash(&trailer[..20]));
        assert_eq!(&trailer[24..], END_MAGIC);
        assert!(ShardReader::open(&bytes).unwrap().is_empty());
    }
}
