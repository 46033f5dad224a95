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
use std::collections::{HashMap, VecDeque};
use std::io::{Seek, SeekFrom, Write};
use std::sync::Arc;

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
#[derive(Clone)]
pub(crate) enum Prop<'a> {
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
    /// An array made only when it is encoded and dropped right after, so that a file's
    /// curves (most of its bytes) are never all in memory at once.
    Lazy(Arc<dyn Fn() -> Prop<'static> + Send + Sync + 'a>),
    /// An array that many records hold (every curve's key times): encoded once per file.
    Shared(Arc<Prop<'static>>),
}

impl Prop<'_> {
    fn is_array(&self) -> bool {
        matches!(self, Prop::F32s(_) | Prop::F64s(_) | Prop::I32s(_) | Prop::I64s(_) | Prop::Lazy(_) | Prop::Shared(_))
    }
}

impl From<&str> for Prop<'_> {
    fn from(s: &str) -> Self {
        Prop::Str(s.as_bytes().to_vec())
    }
}

impl From<i32> for Prop<'_> {
    fn from(v: i32) -> Self {
        Prop::I32(v)
    }
}

impl From<i64> for Prop<'_> {
    fn from(v: i64) -> Self {
        Prop::I64(v)
    }
}

impl From<f64> for Prop<'_> {
    fn from(v: f64) -> Self {
        Prop::F64(v)
    }
}

/// A node record: a name, properties and nested records.
#[derive(Clone, Default)]
pub(crate) struct Node<'a> {
    pub(crate) name: &'static str,
    pub(crate) props: Vec<Prop<'a>>,
    pub(crate) children: Vec<Node<'a>>,
}

impl<'a> Node<'a> {
    /// A node with properties and no children.
    pub(crate) fn new(name: &'static str, props: Vec<Prop<'a>>) -> Node<'a> {
        Node { name, props, children: Vec::new() }
    }

    /// A node with one property.
    pub(crate) fn value(name: &'static str, prop: impl Into<Prop<'a>>) -> Node<'a> {
        Node::new(name, vec![prop.into()])
    }

    /// Adds a child and returns `self`, for building trees in one expression.
    pub(crate) fn with(mut self, child: Node<'a>) -> Node<'a> {
        self.children.push(child);
        self
    }

    /// Adds children and returns `self`.
    pub(crate) fn with_all(mut self, children: impl IntoIterator<Item = Node<'a>>) -> Node<'a> {
        self.children.extend(children);
        self
    }
}

/// Encodes a whole file: header, top-level records, footer. The file is written as it is
/// encoded; only the end offsets of records still open when their start was written out
/// (the few that hold the curves) are patched afterwards, by seeking back.
pub(crate) fn write_file<W: Write + Seek>(top: &[Node], version: u32, out: &mut W) -> Result<(), Error> {
    write_flushing(top, version, out, FLUSH_OVER)
}

/// [`write_file`], writing out whenever more than `flush_over` bytes are waiting.
fn write_flushing<W: Write + Seek>(top: &[Node], version: u32, out: &mut W, flush_over: usize) -> Result<(), Error> {
    let mut props = Vec::new();
    array_props(top, &mut props);
    let mut file = Sink {
        out,
        buf: Vec::with_capacity(flush_over.min(FLUSH_OVER) + (1 << 16)),
        flush_over,
        base: 0,
        late: Vec::new(),
    };
    let mut arrays = Arrays { props: props.into_iter(), ready: VecDeque::new(), shared: HashMap::new() };
    file.buf.extend_from_slice(HEAD_MAGIC);
    file.buf.extend_from_slice(&version.to_le_bytes());
    // The top level is a nested list like any other and ends with a null record.
    file.list(top, &mut arrays)?;
    file.buf.extend_from_slice(&FOOT_ID);
    file.buf.extend_from_slice(&[0; 4]);
    // Pad to 16 bytes, a full 16 when already aligned, as files from the FBX SDK do.
    let pad = match file.position() % 16 {
        0 => 16,
        r => 16 - r as usize,
    };
    file.buf.resize(file.buf.len() + pad, 0);
    file.buf.extend_from_slice(&version.to_le_bytes());
    file.buf.extend_from_slice(&[0; 120]);
    file.buf.extend_from_slice(&FOOT_MAGIC);
    let size = file.position();
    if u32::try_from(size).is_err() {
        return Err(Error::Limit {
            format: Format::Fbx,
            reason: format!("{size} bytes do not fit FBX 7.4's 32-bit offsets (4 GiB)"),
        });
    }
    file.finish()
}

/// Encoded bytes kept before they are written out.
const FLUSH_OVER: usize = 4 << 20;

/// Array properties encoded (and, over [`COMPRESS_OVER`], compressed) in parallel at a time.
const ARRAY_BATCH: usize = 16;

/// The output being written: `buf` holds the bytes from file offset `base` on.
struct Sink<'w, W> {
    out: &'w mut W,
    buf: Vec<u8>,
    flush_over: usize,
    base: u64,
    /// (file offset, value) of end offsets whose record header was already written out.
    late: Vec<(u64, u32)>,
}

impl<W: Write + Seek> Sink<'_, W> {
    fn position(&self) -> u64 {
        self.base + self.buf.len() as u64
    }

    /// Record offsets are absolute u32s; a file over 4 GiB is rejected in [`write_file`]
    /// before it is finished, so truncation here never reaches a kept file.
    fn offset(&self) -> u32 {
        self.position() as u32
    }

    fn flush(&mut self) -> Result<(), Error> {
        crate::put(self.out, &self.buf)?;
        self.base += self.buf.len() as u64;
        self.buf.clear();
        Ok(())
    }

    /// Writes what is left, then the late end offsets.
    fn finish(mut self) -> Result<(), Error> {
        self.flush()?;
        for &(at, value) in &self.late {
            self.out.seek(SeekFrom::Start(at)).map_err(Error::from)?;
            crate::put(self.out, &value.to_le_bytes())?;
        }
        self.out.seek(SeekFrom::End(0)).map_err(Error::from)?;
        Ok(())
    }

    /// Encodes `nodes` and the null record that ends their list.
    fn list(&mut self, nodes: &[Node], arrays: &mut Arrays) -> Result<(), Error> {
        for (i, node) in nodes.iter().enumerate() {
            self.node(node, i + 1 == nodes.len(), arrays)?;
            if self.buf.len() > self.flush_over {
                self.flush()?;
            }
        }
        self.buf.extend_from_slice(&NULL_RECORD);
        Ok(())
    }

    fn node(&mut self, node: &Node, is_last: bool, arrays: &mut Arrays) -> Result<(), Error> {
        let start = self.position();
        let header = self.buf.len();
        self.buf.extend_from_slice(&[0; 4]);
        self.buf.extend_from_slice(&(node.props.len() as u32).to_le_bytes());
        self.buf.extend_from_slice(&[0; 4]);
        let name = node.name.as_bytes();
        self.buf.push(name.len() as u8);
        self.buf.extend_from_slice(name);
        let props_start = self.buf.len();
        for p in &node.props {
            if p.is_array() {
                let bytes = arrays.next();
                self.buf.extend_from_slice(&bytes);
            } else {
                encode_prop(p, &mut self.buf);
            }
        }
        // Nothing is written out before a record's properties are in: its header is still here.
        let props_len = (self.buf.len() - props_start) as u32;
        self.buf[header + 8..header + 12].copy_from_slice(&props_len.to_le_bytes());
        if !node.children.is_empty() {
            self.list(&node.children, arrays)?;
        } else if (node.props.is_empty() && !is_last) || matches!(node.name, "AnimationStack" | "AnimationLayer") {
            // Blender's rule: FBX SDK readers want a null record on empty records, and
            // always on these two types, even without children.
            self.buf.extend_from_slice(&NULL_RECORD);
        }
        let end = self.offset();
        match start.checked_sub(self.base) {
            Some(at) => self.buf[at as usize..at as usize + 4].copy_from_slice(&end.to_le_bytes()),
            None => self.late.push((start, end)),
        }
        Ok(())
    }
}

/// The array properties of `nodes` and their descendants, in the order the encoder meets
/// them.
fn array_props<'p, 'a>(nodes: &'p [Node<'a>], out: &mut Vec<&'p Prop<'a>>) {
    for node in nodes {
        out.extend(node.props.iter().filter(|p| p.is_array()));
        array_props(&node.children, out);
    }
}

/// A file's array properties, encoded [`ARRAY_BATCH`] at a time in parallel as the
/// encoder asks for them in order (arrays are most of a file's bytes and all of its zlib
/// time).
struct Arrays<'p, 'a> {
    props: std::vec::IntoIter<&'p Prop<'a>>,
    ready: VecDeque<Arc<Vec<u8>>>,
    /// Each [`Prop::Shared`] array's bytes, by the address of what it shares.
    shared: HashMap<usize, Arc<Vec<u8>>>,
}

impl Arrays<'_, '_> {
    /// The next array's bytes.
    fn next(&mut self) -> Arc<Vec<u8>> {
        use rayon::prelude::*;
        if self.ready.is_empty() {
            let batch: Vec<&Prop> = self.props.by_ref().take(ARRAY_BATCH).collect();
            for p in &batch {
                if let Prop::Shared(shared) = p {
                    self.shared.entry(Arc::as_ptr(shared) as usize).or_insert_with(|| Arc::new(encoded(shared)));
                }
            }
            let shared = &self.shared;
            let bytes: Vec<Arc<Vec<u8>>> = batch
                .par_iter()
                .map(|p| match p {
                    Prop::Shared(s) => Arc::clone(&shared[&(Arc::as_ptr(s) as usize)]),
                    Prop::Lazy(make) => Arc::new(encoded(&make())),
                    p => Arc::new(encoded(p)),
                })
                .collect();
            self.ready.extend(bytes);
        }
        // `array_props` listed exactly the arrays the encoder meets.
        self.ready.pop_front().unwrap_or_default()
    }
}

fn encoded(p: &Prop) -> Vec<u8> {
    let mut bytes = Vec::new();
    encode_prop(p, &mut bytes);
    bytes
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
        Prop::Lazy(make) => encode_prop(&make(), buf),
        Prop::Shared(p) => encode_prop(p, buf),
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
        let mut out = std::io::Cursor::new(Vec::new());
        write_file(&top, 7400, &mut out).unwrap();
        let out = out.into_inner();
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
    fn records_written_out_early_get_their_offsets_by_seeking_back() {
        let times = Arc::new(Prop::I64s((0..300).collect()));
        let curve = |k: i32| {
            Node::value("Curve", k)
                .with(Node::value("KeyTime", Prop::Shared(Arc::clone(&times))))
                .with(Node::value("KeyValueFloat", Prop::Lazy(Arc::new(move || Prop::F32s(vec![k as f32; 300])))))
        };
        let top = |_| [Node::value("Header", "h"), Node::new("Objects", vec![]).with_all((0..40).map(curve))];
        let write = |flush_over: usize| {
            let mut out = std::io::Cursor::new(Vec::new());
            write_flushing(&top(()), 7400, &mut out, flush_over).unwrap();
            out.into_inner()
        };
        // Written out after every record, or all at the end: the same bytes.
        let streamed = write(0);
        assert_eq!(streamed, write(usize::MAX));
        // And the same as the arrays spelled out in each record.
        let spelled = [
            Node::value("Header", "h"),
            Node::new("Objects", vec![]).with_all((0..40).map(|k| {
                Node::value("Curve", k)
                    .with(Node::value("KeyTime", Prop::I64s((0..300).collect())))
                    .with(Node::value("KeyValueFloat", Prop::F32s(vec![k as f32; 300])))
            })),
        ];
        let mut out = std::io::Cursor::new(Vec::new());
        write_file(&spelled, 7400, &mut out).unwrap();
        assert_eq!(streamed, out.into_inner());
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
