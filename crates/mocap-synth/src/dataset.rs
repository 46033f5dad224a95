//! The in-memory half of building a data set: takes into `<split>-NNN.mcshard` shards of a
//! bounded size, the choice of previews and joint maps, and the `manifest.json` that
//! describes it all. Reading motion files and writing the folder belong to the caller
//! (`mocap synth`): shards go to a [`ShardSink`], which owns where their bytes land.
//!
//! ```
//! use mocap_synth::dataset::{ShardSink, Shards};
//! use mocap_synth::shard::{ShardError, ShardMeta};
//!
//! /// Shards kept in memory.
//! #[derive(Default)]
//! struct Memory(Vec<(String, Vec<u8>)>);
//!
//! impl ShardSink for Memory {
//!     type Out = Vec<u8>;
//!     type Error = ShardError;
//!     fn create(&mut self, _file: &str) -> Result<Vec<u8>, ShardError> {
//!         Ok(Vec::new())
//!     }
//!     fn complete(&mut self, file: &str, out: Vec<u8>) -> Result<(), ShardError> {
//!         Ok(self.0.push((file.to_string(), out)))
//!     }
//!     fn discard(&mut self, _file: &str) {}
//! }
//!
//! let mut memory = Memory::default();
//! let shards = Shards::new(&mut memory, ShardMeta::default(), 256 << 20);
//! let listed = shards.finish()?;
//! assert_eq!(listed["train"][0].file, "train-000.mcshard");
//! assert_eq!(memory.0.len(), 3); // every split has a shard, empty or not
//! # Ok::<_, ShardError>(())
//! ```

use crate::generate::{MotionPlan, Plan, SubjectPlan, Summary, SynthConfig, Synthesizer, split_name};
use crate::rig::{BodyPart, END_SITE, JointMap};
use crate::shard::{ShardError, ShardMeta, ShardWriter, Split, TakeRecord};
use serde::Serialize;
use std::cell::Cell;
use std::collections::{BTreeMap, BTreeSet};
use std::io::Write;
use std::rc::Rc;

/// The joint map for a source skeleton: the first of `maps` for the rig `rig` whose joints
/// are all in the skeleton.
pub fn fitting_map<'a>(maps: &'a [JointMap], rig: &str, skeleton: &mocap_core::Skeleton) -> Option<&'a JointMap> {
    maps.iter().find(|m| m.rig == rig && map_fits(m, skeleton))
}

/// Whether every joint a map names is in the skeleton.
fn map_fits(map: &JointMap, skeleton: &mocap_core::Skeleton) -> bool {
    map.entries.iter().all(|e| {
        let toward = e.toward.as_ref().is_none_or(|(t, _)| t == END_SITE || skeleton.index(t).is_some());
        skeleton.index(&e.source).is_some()
            && toward
            && e.orientation.as_ref().is_none_or(|o| skeleton.index(o).is_some())
    })
}

/// The indices of `count` takes of `takes`, spread evenly, to write as previews.
pub fn preview_takes(count: usize, takes: usize) -> BTreeSet<usize> {
    (0..count.min(takes)).map(|i| i * takes / count).collect()
}

/// A file name made of a take name (`/` and anything odd become `_`).
pub fn file_stem(take: &str) -> String {
    take.chars().map(|c| if c.is_ascii_alphanumeric() || "._-".contains(c) { c } else { '_' }).collect()
}

/// The file name of a split's `index`th shard: `train-000.mcshard`.
pub fn shard_file(split: Split, index: usize) -> String {
    format!("{}-{index:03}.mcshard", split_name(split))
}

/// The size a take record will have in a shard (its layout in [`crate::shard`]).
pub fn record_bytes(t: &TakeRecord) -> u64 {
    let (f, m, j) = (t.frames() as u64, t.marker_joints.len() as u64, t.skeleton_offsets.len() as u64);
    let pad = |n: u64| n.next_multiple_of(4);
    4 + pad(t.name.len() as u64)
        + 24
        + m * 68
        + j * 12
        + f * j * 16
        + f * 12
        + f * m * 24
        + pad((f * m).div_ceil(8))
        + pad(f * m)
        + 4
        + t.ghosts.len() as u64 * 16
}

/// Where [`Shards`] puts the shards' bytes: files, memory.
pub trait ShardSink {
    /// Where one shard's bytes go.
    type Out: Write;
    /// Why a shard could not be made.
    type Error: From<ShardError>;
    /// Opens the shard named `file`.
    fn create(&mut self, file: &str) -> Result<Self::Out, Self::Error>;
    /// Completes the shard named `file`, all of whose bytes went to `out`.
    fn complete(&mut self, file: &str, out: Self::Out) -> Result<(), Self::Error>;
    /// Drops the shard named `file`, which will not be completed (its output is dropped
    /// after this call).
    fn discard(&mut self, file: &str);
}

impl<S: ShardSink> ShardSink for &mut S {
    type Out = S::Out;
    type Error = S::Error;
    fn create(&mut self, file: &str) -> Result<S::Out, S::Error> {
        (**self).create(file)
    }
    fn complete(&mut self, file: &str, out: S::Out) -> Result<(), S::Error> {
        (**self).complete(file, out)
    }
    fn discard(&mut self, file: &str) {
        (**self).discard(file)
    }
}

/// A finished shard, as the manifest lists it.
#[derive(Clone, Debug, Serialize)]
pub struct ShardInfo {
    /// Its file name in the output folder.
    pub file: String,
    /// Takes in it.
    pub takes: usize,
    /// Frames over its takes.
    pub frames: usize,
    /// Its size.
    pub bytes: u64,
}

/// The shards of a data set: each split's takes in `<split>-000.mcshard`, `-001`..., a new
/// shard started where the next take would pass the size limit.
pub struct Shards<S: ShardSink> {
    sink: S,
    meta: ShardMeta,
    limit: u64,
    splits: Vec<SplitShards<S::Out>>,
}

struct SplitShards<W: Write> {
    split: Split,
    open: Option<OpenShard<W>>,
    done: Vec<ShardInfo>,
}

struct OpenShard<W: Write> {
    writer: ShardWriter<Counted<W>>,
    /// Bytes written so far.
    bytes: Rc<Cell<u64>>,
    info: ShardInfo,
}

impl<S: ShardSink> Shards<S> {
    /// Shards of the marker set and rig of `meta` of at most `shard_bytes` each (a single
    /// larger take gets a shard of its own).
    pub fn new(sink: S, meta: ShardMeta, shard_bytes: u64) -> Shards<S> {
        let splits = [Split::Train, Split::Validation, Split::Test]
            .into_iter()
            .map(|split| SplitShards { split, open: None, done: Vec::new() })
            .collect();
        Shards { sink, meta, limit: shard_bytes.max(1), splits }
    }

    /// Appends a take to its split's shard, first completing that shard if the take would
    /// make it too large.
    pub fn push(&mut self, record: &TakeRecord) -> Result<(), S::Error> {
        let s = &mut self.splits[record.split as usize];
        let size = record_bytes(record);
        if s.open.as_ref().is_some_and(|o| o.info.takes > 0 && o.bytes.get() + size > self.limit) {
            s.finish(&mut self.sink)?;
        }
        let open = match s.open.as_mut() {
            Some(open) => open,
            None => s.start(&mut self.sink, &self.meta)?,
        };
        open.writer.push(record)?;
        open.info.takes += 1;
        open.info.frames += record.frames();
        Ok(())
    }

    /// Completes every shard (a split without takes gets an empty one) and lists them by
    /// split name (`train`, `val`, `test`).
    pub fn finish(mut self) -> Result<BTreeMap<&'static str, Vec<ShardInfo>>, S::Error> {
        for s in &mut self.splits {
            if s.open.is_none() && s.done.is_empty() {
                s.start(&mut self.sink, &self.meta)?;
            }
            s.finish(&mut self.sink)?;
        }
        Ok(self.splits.into_iter().map(|s| (split_name(s.split), s.done)).collect())
    }

    /// Drops the shards not yet completed (after an error).
    pub fn discard(mut self) {
        for s in &mut self.splits {
            if let Some(open) = s.open.take() {
                self.sink.discard(&open.info.file);
            }
        }
    }
}

impl<W: Write> SplitShards<W> {
    fn start<S: ShardSink<Out = W>>(&mut self, sink: &mut S, meta: &ShardMeta) -> Result<&mut OpenShard<W>, S::Error> {
        let file = shard_file(self.split, self.done.len());
        let out = sink.create(&file)?;
        let bytes = Rc::new(Cell::new(0));
        let writer = ShardWriter::new(Counted { inner: out, bytes: bytes.clone() }, meta)?;
        Ok(self.open.insert(OpenShard { writer, bytes, info: ShardInfo { file, takes: 0, frames: 0, bytes: 0 } }))
    }

    fn finish<S: ShardSink<Out = W>>(&mut self, sink: &mut S) -> Result<(), S::Error> {
        let Some(mut open) = self.open.take() else { return Ok(()) };
        let counted = open.writer.finish()?;
        open.info.bytes = open.bytes.get();
        sink.complete(&open.info.file, counted.inner)?;
        self.done.push(open.info);
        Ok(())
    }
}

/// A writer that counts what passes through it, where its owner can read the count.
struct Counted<W> {
    inner: W,
    bytes: Rc<Cell<u64>>,
}

impl<W: Write> Write for Counted<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.bytes.set(self.bytes.get() + n as u64);
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

/// What the manifest says of a motion.
#[derive(Clone, Debug, Serialize)]
pub struct MotionEntry {
    /// How the plan uses it.
    #[serde(flatten)]
    pub plan: MotionPlan,
    /// Its file, below the motions folder.
    pub file: String,
}

/// A motion file that was not used, and why.
#[derive(Clone, Debug, Serialize)]
pub struct Skipped {
    /// The file, below the motions folder.
    pub file: String,
    /// Why it was skipped.
    pub reason: String,
}

/// What the manifest records that the synthesizer and plan do not know: where things came
/// from and what was written.
#[derive(Clone, Debug, Default)]
pub struct Sources {
    /// The program and version that made the data set.
    pub generator: String,
    /// Where the marker set came from (a file name, `builtin:cmu41`).
    pub marker_set_source: String,
    /// The motions folder, as given.
    pub motions_dir: String,
    /// The file of each motion the plan was made from, below the motions folder.
    pub files: Vec<String>,
    /// Motion files not used, and why.
    pub skipped: Vec<Skipped>,
    /// The takes written as previews.
    pub preview: Vec<String>,
}

/// `manifest.json`: what was made, from what, and how.
#[derive(Clone, Debug, Serialize)]
pub struct Manifest {
    /// The program and version that made the data set ([`Sources::generator`]).
    pub generator: String,
    /// The shards' magic (`MCSHARD1`).
    pub shard_format: &'static str,
    /// The shards' layout version.
    pub shard_version: u32,
    /// The seed of every random choice.
    pub seed: u64,
    /// Frame rate of every take.
    pub frame_rate: f64,
    /// The rig's name.
    pub rig: String,
    /// The marker set's name.
    pub marker_set: String,
    /// Where the marker set came from ([`Sources::marker_set_source`]).
    pub marker_set_source: String,
    /// Marker names, in shard order.
    pub markers: Vec<String>,
    /// The reference markers' names.
    pub reference_markers: Vec<String>,
    /// Rig joint names, in shard order.
    pub joints: Vec<String>,
    /// Body-part names by the ids the shards use.
    pub body_parts: Vec<&'static str>,
    /// Every setting.
    pub config: SynthConfig,
    /// Counts per split.
    pub summary: Summary,
    /// The shards of each split (`train`, `val`, `test`).
    pub shards: BTreeMap<&'static str, Vec<ShardInfo>>,
    /// The motions folder, as given.
    pub motions_dir: String,
    /// Every motion used, with its plan.
    pub motions: Vec<MotionEntry>,
    /// Every synthetic subject.
    pub subjects: Vec<SubjectPlan>,
    /// Motion files not used, and why.
    pub skipped: Vec<Skipped>,
    /// The takes written as previews.
    pub preview: Vec<String>,
}

impl Manifest {
    /// The manifest of the takes `synth` made from `plan`, counted in `summary`, in `shards`.
    pub fn new(
        synth: &Synthesizer,
        plan: &Plan,
        summary: Summary,
        shards: BTreeMap<&'static str, Vec<ShardInfo>>,
        sources: Sources,
    ) -> Manifest {
        let set = synth.markers();
        Manifest {
            generator: sources.generator,
            shard_format: "MCSHARD1",
            shard_version: 1,
            seed: synth.config().seed,
            frame_rate: synth.config().frame_rate,
            rig: synth.rig().name().to_string(),
            marker_set: set.name.clone(),
            marker_set_source: sources.marker_set_source,
            markers: set.markers.iter().map(|m| m.name.clone()).collect(),
            reference_markers: set.references.iter().map(|&r| set.markers[r].name.clone()).collect(),
            joints: synth.rig().joints().iter().map(|j| j.name.clone()).collect(),
            body_parts: BodyPart::ALL.iter().map(|p| p.name()).collect(),
            config: synth.config().clone(),
            summary,
            shards,
            motions_dir: sources.motions_dir,
            motions: plan
                .motions
                .iter()
                .zip(&sources.files)
                .map(|(plan, file)| MotionEntry { plan: plan.clone(), file: file.clone() })
                .collect(),
            subjects: plan.subjects.clone(),
            skipped: sources.skipped,
            preview: sources.preview,
        }
    }

    /// The manifest as `manifest.json` holds it: pretty JSON and a newline.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("the manifest serialises") + "\n"
    }
}
