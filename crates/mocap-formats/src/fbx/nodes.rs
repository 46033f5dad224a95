//! The binary FBX 7.4 node encoding: a tree of named records with typed properties,
//! serialised the way Blender's exporter (`io_scene_fbx/encode_bin.py`) does it, byte for
//! byte in the framing: the 27-byte header, 32-bit record headers, 13-byte null records,
//! and the footer with its fixed magic.
//!
//! Written by hand rather than with `fbxcel`'s writer: the format is small, a hand-written
//! encoder has no dependency to track and gives full control over the few quirks that
//! importers care about (where null records go, the footer padding), and its output is
//! deterministic by construction.

use crate::{Error, Format};
use std::io::Write;

/// File magic: "Kaydara FBX Binary", two spaces, NUL, 0x1A, NUL.
const HEAD_MAGIC: &[u8; 23] = b"Kaydara FBX Binary\x20\x20\x00\x1a\x00";

/// The 16 bytes that open the footer. The FBX SDK ties `FileId`, `CreationTime` and this
/// value together; these are the constants Blender writes, which every importer accepts.
const FOOT_ID: [u8; 16] = *b"\xfa\xbc\xab\x09\xd0\xc8\xd4\x66\xb1\x76\xfb\x83\x1c\xf7\x26\x7e";

/// The 16 bytes that end every binary FBX file.
const FOOT_MAGIC: [u8; 16] = *b"\xf8\x5a\x8c\x6a\xde\xf5\xd9\x7e\xec\xe9\x0c\xe3\x75\x8f\x29\x0b";

/// `FileId` matching [`FOOT_ID`] and [`CREATION_TIME`].
pub(crate) const FILE_ID: [u8; 16] = *b"\x28\xb3\x2a\xeb\xb6\x24\xcc\xc2\xbf\xc8\xb0\x2a\xa9\x2b\xfc\xf1";

/// `CreationTime` matching [`FILE_ID`]: files are stamped with this fixed time so that
/// writing the same scene twice gives the same bytes.
pub(crate) const CREATION_TIME: &str = "1970-01-01 10:00:00:000";

/// Bytes of a null record (the end of a nested list) in FBX 7.4: three u32 and a u8.
const NULL_RECORD: [u8; 13] = [0; 13];

/// Arrays longer than this many bytes are zlib-compressed, as the FBX SDK and Blender do.
const COMPRESS_OVER: usize = 128;

/// A property value of a node record.
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum Prop {
    /// `C`: a boolean byte.
    Bool(bool),
    /// `I`: a 32-bit integer.
    I32(i32),
    /// `L`: a 64-bit integer.
    I64(i64),
    /// `D`: a double.
    F64(f64),
    /// `S`: a string (FBX strings are bytes; names use `\0\x01` as class separator).
    Str(Vec<u8>),
    /// `R`: raw bytes.
    Raw(Vec<u8>),
    /// `f`: an array of floats.
    F32s(Vec<f32>),
    /// `d`: an array of doubles.
    F64s(Vec<f64>),
    /// `i`: an array of 32-bit integers.
    I32s(Vec<i32>),
    /// `l`: an array of 64-bit integers.
    I64s(Vec<i64>),
}

impl Prop {
    fn is_array(&self) -> bool {
        matches!(self, Prop::F32s(_) | Prop::F64s(_) | Prop::I32s(_) | Prop::I64s(_))
    }
}

impl From<&str> for Prop {
    fn from(s: &str) -> Prop {
        Prop::Str(s.as_bytes().to_vec())
    }
}

impl From<i32> for Prop {
    fn from(v: i32) -> Prop {
        Prop::I32(v)
    }
}

impl From<i64> for Prop {
    fn from(v: i64) -> Prop {
        Prop::I64(v)
    }
}

impl From<f64> for Prop {
    fn from(v: f64) -> Prop {
        Prop::F64(v)
    }
}

/// A node record: a name, properties and nested records.
#[derive(Clone, Debug, Default, PartialEq)]
pub(crate) struct Node {
    pub(crate) name: &'static str,
    pub(crate) props: Vec<Prop>,
    pub(crate) children: Vec<Node>,
}

impl Node {
    /// A node with properties and no children.
    pub(crate) fn new(name: &'static str, props: Vec<Prop>) -> Node {
        Node { name, props, children: Vec::new() }
    }

    /// A node with one property.
    pub(crate) fn value(name: &'static str, prop: impl Into<Prop>) -> Node {
        Node::new(name, vec![prop.into()])
    }

    /// Adds a child and returns `self`, for building trees in one expression.
    pub(crate) fn with(mut self, child: Node) -> Node {
        self.children.push(child);
        self
    }

    /// Adds children and returns `self`.
    pub(crate) fn with_all(mut self, children: impl IntoIterator<Item = Node>) -> Node {
        self.children.extend(children);
        self
    }
}

/// Encodes a whole file: header, top-level records, footer.
pub(crate) fn write_file(top: &[Node], version: u32, out: &mut impl Write) -> Result<(), Error> {
    use rayon::prelude::*;
    // Array properties (animation curves: most of a file's bytes and all of its zlib time)
    // are encoded first, in parallel, then placed in order.
    let mut arrays = Vec::new();
    array_props(top, &mut arrays);
    let encoded: Vec<Vec<u8>> = arrays
        .par_iter()
        .map(|p| {
            let mut bytes = Vec::new();
            encode_prop(p, &mut bytes);
            bytes
        })
        .collect();
    let mut buf = Vec::with_capacity(1 << 16);
    buf.extend_from_slice(HEAD_MAGIC);
    buf.extend_from_slice(&version.to_le_bytes());
    // The top level is a nested list like any other and ends with a null record.
    encode_list(top, &mut encoded.into_iter(), &mut buf);
    buf.extend_from_slice(&FOOT_ID);
    buf.extend_from_slice(&[0; 4]);
    // Pad to 16 bytes, a full 16 when already aligned, as files from the FBX SDK do.
    let pad = match buf.len() % 16 {
        0 => 16,
        r => 16 - r,
    };
    buf.resize(buf.len() + pad, 0);
    buf.extend_from_slice(&version.to_le_bytes());
    buf.extend_from_slice(&[0; 120]);
    buf.extend_from_slice(&FOOT_MAGIC);
    if u32::try_from(buf.len()).is_err() {
        return Err(Error::Limit {
            format: Format::Fbx,
            reason: format!("{} bytes do not fit FBX 7.4's 32-bit offsets (4 GiB)", buf.len()),
        });
    }
    crate::put(out, &buf)
}

/// The array properties of `nodes` and their descendants, in the order [`encode`] meets them.
fn array_props<'a>(nodes: &'a [Node], out: &mut Vec<&'a Prop>) {
    for node in nodes {
        out.extend(node.props.iter().filter(|p| p.is_array()));
        array_props(&node.children, out);
    }
}

/// Encodes `nodes`, taking each array property's bytes from `arrays` (see [`write_file`]).
fn encode_list(nodes: &[Node], arrays: &mut impl Iterator<Item = Vec<u8>>, buf: &mut Vec<u8>) {
    for (i, node) in nodes.iter().enumerate() {
        encode(node, i + 1 == nodes.len(), arrays, buf);
    }
    buf.extend_from_slice(&NULL_RECORD);
}

/// Record offsets are absolute u32s; a file over 4 GiB is rejected in [`write_file`]
/// after encoding, so truncation here never reaches the output.
fn offset(buf: &[u8]) -> u32 {
    buf.len() as u32
}

fn encode(node: &Node, is_last: bool, arrays: &mut impl Iterator<Item = Vec<u8>>, buf: &mut Vec<u8>) {
    let start = buf.len();
    buf.extend_from_slice(&[0; 12]);
    let name = node.name.as_bytes();
    buf.push(name.len() as u8);
    buf.extend_from_slice(name);
    let props_start = buf.len();
    for p in &node.props {
        match p.is_array().then(|| arrays.next()).flatten() {
            Some(bytes) => buf.extend_from_slice(&bytes),
            None => encode_prop(p, buf),
        }
    }
    let props_len = offset(buf) - props_start as u32;
    if !node.children.is_empty() {
        encode_list(&node.children, arrays, buf);
    } else if (node.props.is_empty() && !is_last) || matches!(node.name, "AnimationStack" | "AnimationLayer") {
        // Blender's rule: FBX SDK readers want a null record on empty records, and
        // always on these two types, even without children.
        buf.extend_from_slice(&NULL_RECORD);
    }
    let end = offset(buf);
    buf[start..start + 4].copy_from_slice(&end.to_le_bytes());
    buf[start + 4..start + 8].copy_from_slice(&(node.props.len() as u32).to_le_bytes());
    buf[start + 8..start + 12].copy_from_slice(&props_len.to_le_bytes());
}

fn encode_prop(p: &Prop, buf: &mut Vec<u8>) {
    match p {
        Prop::Bool(v) => {
            buf.push(b'C');
            buf.push(*v as u8);
        }
        Prop::I32(v) => {
            buf.push(b'I');
            buf.extend_from_slice(&v.to_le_bytes());
        }
        Prop::I64(v) => {
            buf.push(b'L');
            buf.extend_from_slice(&v.to_le_bytes());
        }
        Prop::F64(v) => {
            buf.push(b'D');
            buf.extend_from_slice(&v.to_le_bytes());
        }
        Prop::Str(s) | Prop::Raw(s) => {
            buf.push(if matches!(p, Prop::Str(_)) { b'S' } else { b'R' });
            buf.extend_from_slice(&(s.len() as u32).to_le_bytes());
            buf.extend_from_slice(s);
        }
        Prop::F32s(v) => encode_array(b'f', v.len(), v.iter().flat_map(|x| x.to_le_bytes()), buf),
        Prop::F64s(v) => encode_array(b'd', v.len(), v.iter().flat_map(|x| x.to_le_bytes()), buf),
        Prop::I32s(v) => encode_array(b'i', v.len(), v.iter().flat_map(|x| x.to_le_bytes()), buf),
        Prop::I64s(v) => encode_array(b'l', v.len(), v.iter().flat_map(|x| x.to_le_bytes()), buf),
    }
}

fn encode_array(kind: u8, len: usize, bytes: impl Iterator<Item = u8>, buf: &mut Vec<u8>) {
    let raw: Vec<u8> = bytes.collect();
    buf.push(kind);
    buf.extend_from_slice(&(len as u32).to_le_bytes());
    if raw.len() <= COMPRESS_OVER {
        buf.extend_from_slice(&0u32.to_le_bytes());
        buf.extend_from_slice(&(raw.len() as u32).to_le_bytes());
        buf.extend_from_slice(&raw);
        return;
    }
    // Level 1, like Blender: key arrays of dense motion compress little more at higher levels.
    let mut z = flate2::write::ZlibEncoder::new(Vec::with_capacity(raw.len() / 2), flate2::Compression::fast());
    // Writing into a Vec cannot fail.
    let packed = z.write_all(&raw).and_then(|_| z.finish()).unwrap_or_default();
    buf.extend_from_slice(&1u32.to_le_bytes());
    buf.extend_from_slice(&(packed.len() as u32).to_le_bytes());
    buf.extend_from_slice(&packed);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_have_absolute_end_offsets_and_null_records() {
        let top = [Node::value("A", 7i32).with(Node::value("B", "x")), Node::new("C", vec![])];
        let mut out = Vec::new();
        write_file(&top, 7400, &mut out).unwrap();
        assert_eq!(&out[..23], HEAD_MAGIC);
        assert_eq!(u32::from_le_bytes(out[23..27].try_into().unwrap()), 7400);
        // A: header 13 + name 1 + prop 5, then B (13 + 1 + 6 = 20, no null record: it
        // has a property), then A's null record.
        let a_end = u32::from_le_bytes(out[27..31].try_into().unwrap()) as usize;
        assert_eq!(a_end, 27 + 19 + 20 + 13);
        assert_eq!(u32::from_le_bytes(out[31..35].try_into().unwrap()), 1);
        assert_eq!(u32::from_le_bytes(out[35..39].try_into().unwrap()), 5);
        // C is last and empty: no null record of its own; then the top-level null record.
        let c_end = u32::from_le_bytes(out[a_end..a_end + 4].try_into().unwrap()) as usize;
        assert_eq!(c_end, a_end + 14);
        assert_eq!(&out[c_end..c_end + 13], &NULL_RECORD);
        assert_eq!(&out[c_end + 13..c_end + 29], &FOOT_ID);
        assert_eq!(&out[out.len() - 16..], &FOOT_MAGIC);
        assert_eq!((out.len() - 16 - 120 - 4) % 16, 0);
    }

    #[test]
    fn long_arrays_are_compressed() {
        let mut buf = Vec::new();
        encode_prop(&Prop::F64s(vec![1.0; 100]), &mut buf);
        assert_eq!(buf[0], b'd');
        assert_eq!(u32::from_le_bytes(buf[1..5].try_into().unwrap()), 100);
        assert_eq!(u32::from_le_bytes(buf[5..9].try_into().unwrap()), 1);
        let packed = u32::from_le_bytes(buf[9..13].try_into().unwrap()) as usize;
        assert_eq!(buf.len(), 13 + packed);
        let mut raw = Vec::new();
        std::io::Read::read_to_end(&mut flate2::read::ZlibDecoder::new(&buf[13..]), &mut raw).unwrap();
        assert_eq!(raw.len(), 800);
    }
}
