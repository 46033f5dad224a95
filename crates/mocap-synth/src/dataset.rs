//! The data-set builder: a motion library in, training shards and their manifest out.
//!
//! [`build`] walks a folder of motion files (BVH, and AMC paired with their ASF skeletons),
//! reads each one with `mocap-formats` in parallel, retargets it onto the rig, plans and
//! generates the takes ([`Synthesizer`]), and writes them to `<split>-NNN.mcshard` files of
//! at most [`DatasetOptions::shard_bytes`] each, an optional few previews (raw and clean
//! C3D, ground-truth BVH) and `manifest.json`, which it also returns. The same options and
//! files give byte-identical output. Files that cannot be used are skipped and listed in
//! the manifest; how far it has got is reported through a [`Progress`] callback.
//!
//! Behind the `dataset` feature, since it pulls in `mocap-formats`.
//!
//! ```no_run
//! use mocap_synth::dataset::{DatasetOptions, build};
//! use mocap_synth::generate::SynthConfig;
//! use mocap_synth::markerset::MarkerSet;
//! use mocap_synth::rig::Rig;
//!
//! let options = DatasetOptions::new("motions".into(), "data".into(), Rig::body24(), MarkerSet::cmu41(), SynthConfig::default());
//! let dataset = build(&options, &|_| {})?;
//! println!("{} takes", dataset.manifest.summary.train.takes);
//! # Ok::<_, mocap_synth::dataset::DatasetError>(())
//! ```

use crate::gaps::GapStatistics;
use crate::generate::{
    GenerateError, MotionPlan, PreparedMotion, SourceMotion, SubjectPlan, Summary, SynthConfig, Synthesizer,
    clean_take, raw_take, record_skeleton, split_name,
};
use crate::markerset::MarkerSet;
use crate::rig::{BodyPart, END_SITE, JointMap, Rig};
use crate::shard::{ShardError, ShardMeta, ShardWriter, Split, TakeRecord};
use mocap_formats::{ReadOptions, Scene, SkeletalFile, WriteOptions};
use rayon::prelude::*;
use serde::Serialize;
use std::cell::Cell;
use std::collections::{BTreeMap, BTreeSet};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::rc::Rc;
use std::time::Instant;

/// What [`build`] needs.
#[derive(Clone, Debug)]
pub struct DatasetOptions {
    /// Folder of motions, searched recursively: `.bvh` and `.bvh.gz` files and `.amc` and
    /// `.amc.gz` files, each AMC with an ASF skeleton beside it or in an
    /// [`asf_dirs`](Self::asf_dirs) folder.
    pub motions: PathBuf,
    /// More folders to look for ASF skeletons in. An AMC file `X_01.amc` takes the ASF whose
    /// name, or its end after an underscore, starts its name (`X.asf`, `hdm05_X.asf`), from
    /// its own folder first.
    pub asf_dirs: Vec<PathBuf>,
    /// Output folder; must be empty or absent unless [`force`](Self::force).
    pub out: PathBuf,
    /// Replace the shards, manifest and previews of an earlier run in `out` (other files
    /// there are left alone).
    pub force: bool,
    /// The rig the motions are retargeted onto.
    pub rig: Rig,
    /// The marker set.
    pub markers: MarkerSet,
    /// Where the marker set came from, for the manifest (a file name, `builtin:cmu41`).
    pub marker_set_source: String,
    /// Joint maps for source skeletons, tried in order before the shipped `cmu_daz` and
    /// `acclaim` maps.
    pub maps: Vec<JointMap>,
    /// Every generator setting.
    pub config: SynthConfig,
    /// Gap-length statistics of the corruption.
    pub gaps: GapStatistics,
    /// Takes (spread over the data set) also written to `out/preview/` as files to look at.
    pub preview: usize,
    /// Largest shard, bytes: a split's takes go to as many shards as needed.
    pub shard_bytes: u64,
    /// The manifest's `generator` (the program and its version).
    pub generator: String,
}

impl DatasetOptions {
    /// Options with the defaults: no extra ASF folders or maps, the measured gap
    /// statistics, no previews, shards of 256 MiB, and this crate as the generator.
    pub fn new(motions: PathBuf, out: PathBuf, rig: Rig, markers: MarkerSet, config: SynthConfig) -> DatasetOptions {
        DatasetOptions {
            motions,
            asf_dirs: Vec::new(),
            out,
            force: false,
            rig,
            markers,
            marker_set_source: String::new(),
            maps: Vec::new(),
            config,
            gaps: GapStatistics::default_measured().clone(),
            preview: 0,
            shard_bytes: 256 << 20,
            generator: format!("mocap-synth {}", env!("CARGO_PKG_VERSION")),
        }
    }
}

/// How far [`build`] has got, in the order it happens.
#[derive(Debug)]
#[non_exhaustive]
pub enum Progress<'a> {
    /// Reading this many motion files starts.
    Reading {
        /// Files found.
        files: usize,
    },
    /// One more file is read (from any thread).
    FileRead,
    /// Every file is read: the readers' warnings (file below the motions folder, message)
    /// and the files skipped.
    Read {
        /// `(file, message)` for every reader warning.
        warnings: &'a [(String, String)],
        /// The files that cannot be used.
        skipped: &'a [Skipped],
    },
    /// Making takes starts: this many frames in all.
    Making {
        /// Frames over all takes.
        frames: usize,
    },
    /// This many more frames are made (from any thread).
    Frames(usize),
    /// Every take is made and written.
    Made,
}

/// What [`build`] made.
#[derive(Clone, Debug)]
pub struct Dataset {
    /// `manifest.json`, as written.
    pub manifest: Manifest,
    /// Motions read and used.
    pub motions_read: usize,
    /// Frames made, over all takes.
    pub frames: usize,
    /// Seconds spent reading the motions.
    pub read_seconds: f64,
    /// Seconds spent making and writing the takes.
    pub make_seconds: f64,
}

/// Why [`build`] stopped.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DatasetError {
    /// A file or folder could not be listed, created, written or removed.
    #[error("{}: {what}: {error}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// What could not be done (`cannot list`...).
        what: &'static str,
        /// The OS error.
        error: std::io::Error,
    },
    /// The motions folder is not a folder.
    #[error("{}: not a folder of motions", .0.display())]
    NotAFolder(PathBuf),
    /// The motions folder holds no usable motion file.
    #[error("{}: no usable motion files (.bvh, .bvh.gz, .amc, .amc.gz) found", .0.display())]
    NoMotions(PathBuf),
    /// The output folder holds other files and [`DatasetOptions::force`] is not set.
    #[error("{}: the output folder is not empty (pass --force to replace an earlier run's files)", .0.display())]
    NotEmpty(PathBuf),
    /// The settings and motions make no takes.
    #[error("the plan has no takes: use more subjects, or more motions for every split")]
    NoTakes,
    /// A preview file could not be written.
    #[error("{}: cannot write: {error}", path.display())]
    Preview {
        /// The preview file.
        path: PathBuf,
        /// Why.
        error: mocap_formats::Error,
    },
    /// The generator stopped.
    #[error(transparent)]
    Generate(#[from] GenerateError),
    /// A shard could not be written.
    #[error(transparent)]
    Shard(#[from] ShardError),
    /// The manifest could not be serialised or written.
    #[error("{}: cannot write: {error}", path.display())]
    Manifest {
        /// `manifest.json`.
        path: PathBuf,
        /// Why.
        error: mocap_formats::Error,
    },
}

impl DatasetError {
    fn io(path: &Path, what: &'static str, error: std::io::Error) -> DatasetError {
        DatasetError::Io { path: path.to_path_buf(), what, error }
    }
}

/// Builds a data set: reads every motion under [`DatasetOptions::motions`], makes the
/// takes and writes shards, previews and `manifest.json` to [`DatasetOptions::out`].
pub fn build(options: &DatasetOptions, progress: &(dyn Fn(Progress<'_>) + Sync)) -> Result<Dataset, DatasetError> {
    let started = Instant::now();
    let synth = Synthesizer::with_gap_statistics(
        options.rig.clone(),
        options.markers.clone(),
        options.config.clone(),
        options.gaps.clone(),
    )?;
    let mut maps = options.maps.clone();
    maps.extend([JointMap::cmu_daz(), JointMap::acclaim()]);
    if !options.motions.is_dir() {
        return Err(DatasetError::NotAFolder(options.motions.clone()));
    }
    prepare_out(&options.out, options.force)?;

    // Read every motion file in parallel, straight onto the rig at the target rate.
    let (found, asfs) = walk(&options.motions)?;
    let mut extra = Vec::new();
    for dir in &options.asf_dirs {
        let (_, more) = walk(dir)?;
        extra.push(more.into_values().flatten().collect::<Vec<_>>());
    }
    progress(Progress::Reading { files: found.len() });
    let loaded: Vec<_> = found
        .par_iter()
        .map(|f| {
            let asf = if f.amc { find_asf(&f.path, &asfs, &extra) } else { None };
            let r = load(f, asf.as_deref(), &maps, &synth);
            progress(Progress::FileRead);
            r
        })
        .collect();
    let rel = |p: &Path| p.strip_prefix(&options.motions).unwrap_or(p).display().to_string();
    let (mut motions, mut files, mut skipped, mut warnings) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for (f, r) in found.iter().zip(loaded) {
        match r {
            Ok((motion, w)) => {
                motions.push(motion);
                files.push(rel(&f.path));
                warnings.extend(w.into_iter().map(|w| (rel(&f.path), w)));
            }
            Err(reason) => skipped.push(Skipped { file: rel(&f.path), reason }),
        }
    }
    progress(Progress::Read { warnings: &warnings, skipped: &skipped });
    if motions.is_empty() {
        return Err(DatasetError::NoMotions(options.motions.clone()));
    }
    let read_seconds = started.elapsed().as_secs_f64();

    let plan = synth.plan(&motions)?;
    if plan.takes.is_empty() {
        return Err(DatasetError::NoTakes);
    }
    let preview: BTreeSet<usize> =
        (0..options.preview.min(plan.takes.len())).map(|i| i * plan.takes.len() / options.preview).collect();
    let preview_dir = options.out.join("preview");
    if !preview.is_empty() {
        std::fs::create_dir_all(&preview_dir).map_err(|e| DatasetError::io(&preview_dir, "cannot create", e))?;
    }
    let meta = synth.shard_meta();
    let labels = meta.marker_names.clone();
    let limit = options.shard_bytes.max(1);
    let mut shards: Vec<SplitShards> = [Split::Train, Split::Validation, Split::Test]
        .into_iter()
        .map(|split| SplitShards { split, open: None, done: Vec::new() })
        .collect();
    let mut previews = Vec::new();
    let frames = plan.frames();
    progress(Progress::Making { frames });
    let making = Instant::now();
    let mut index = 0usize;
    let result = synth.generate(
        &motions,
        &plan,
        |record: TakeRecord| -> Result<(), DatasetError> {
            if preview.contains(&index) {
                write_preview(&preview_dir, &record, &synth, &labels)?;
                previews.push(record.name.clone());
            }
            index += 1;
            let s = &mut shards[record.split as usize];
            let size = record_bytes(&record);
            if s.open.as_ref().is_some_and(|o| o.info.takes > 0 && o.bytes.get() + size > limit) {
                s.finish(&options.out)?;
            }
            let open = match s.open.as_mut() {
                Some(open) => open,
                None => s.start(&options.out, &meta)?,
            };
            open.writer.push(&record)?;
            open.info.takes += 1;
            open.info.frames += record.frames();
            Ok(())
        },
        |frames| progress(Progress::Frames(frames)),
    );
    progress(Progress::Made);
    let summary = match result {
        Ok(summary) => summary,
        Err(e) => {
            for s in &mut shards {
                if let Some(open) = s.open.take() {
                    let _ = std::fs::remove_file(&open.tmp);
                }
            }
            return Err(e.into());
        }
    };
    for s in &mut shards {
        if s.open.is_none() && s.done.is_empty() {
            s.start(&options.out, &meta)?; // every split has a shard, empty or not
        }
        s.finish(&options.out)?;
    }
    let make_seconds = making.elapsed().as_secs_f64();

    let set = synth.markers();
    let manifest = Manifest {
        generator: options.generator.clone(),
        shard_format: "MCSHARD1",
        shard_version: 1,
        seed: synth.config().seed,
        frame_rate: synth.config().frame_rate,
        rig: synth.rig().name().to_string(),
        marker_set: set.name.clone(),
        marker_set_source: options.marker_set_source.clone(),
        markers: set.markers.iter().map(|m| m.name.clone()).collect(),
        reference_markers: set.references.iter().map(|&r| set.markers[r].name.clone()).collect(),
        joints: synth.rig().joints().iter().map(|j| j.name.clone()).collect(),
        body_parts: BodyPart::ALL.iter().map(|p| p.name()).collect(),
        config: synth.config().clone(),
        summary,
        shards: shards.into_iter().map(|s| (split_name(s.split), s.done)).collect(),
        motions_dir: options.motions.display().to_string(),
        motions: plan
            .motions
            .iter()
            .zip(&files)
            .map(|(plan, file)| MotionEntry { plan: plan.clone(), file: file.clone() })
            .collect(),
        subjects: plan.subjects.clone(),
        skipped,
        preview: previews,
    };
    let path = options.out.join("manifest.json");
    let json = serde_json::to_string_pretty(&manifest).expect("the manifest serialises") + "\n";
    mocap_formats::write_atomically(&path, |out| out.write_all(json.as_bytes()).map_err(Into::into))
        .map_err(|error| DatasetError::Manifest { path, error })?;
    Ok(Dataset { manifest, motions_read: motions.len(), frames, read_seconds, make_seconds })
}

/// A motion file found under the motions folder.
struct Found {
    path: PathBuf,
    /// Path below the motions folder without the extensions, `/`-separated: the motion's name.
    name: String,
    amc: bool,
}

/// Lower-case file name with `.gz` and then the format extension removed, and that extension.
fn split_name_ext(path: &Path) -> Option<(String, String)> {
    let name = path.file_name()?.to_str()?;
    let lower = name.to_ascii_lowercase();
    let stem_len = lower.strip_suffix(".gz").unwrap_or(&lower).rfind('.')?;
    let ext = lower[stem_len + 1..].trim_end_matches(".gz").to_string();
    Some((name[..stem_len].to_string(), ext))
}

/// The ASF files of each folder.
type AsfFiles = BTreeMap<PathBuf, Vec<PathBuf>>;

/// Every motion file (sorted by path) and every ASF file by folder, below `root`.
fn walk(root: &Path) -> Result<(Vec<Found>, AsfFiles), DatasetError> {
    let mut motions = Vec::new();
    let mut asfs = AsfFiles::new();
    let mut stack = vec![root.to_path_buf()];
    // Folder links are followed, each folder once, so a link loop ends.
    let mut seen = BTreeSet::new();
    while let Some(dir) = stack.pop() {
        if !seen.insert(std::fs::canonicalize(&dir).unwrap_or_else(|_| dir.clone())) {
            continue;
        }
        let list = |e| DatasetError::io(&dir, "cannot list", e);
        let mut entries: Vec<PathBuf> = std::fs::read_dir(&dir)
            .map_err(list)?
            .map(|e| e.map(|e| e.path()))
            .collect::<Result<_, _>>()
            .map_err(list)?;
        entries.sort();
        for path in entries {
            if path.is_dir() {
                stack.push(path);
                continue;
            }
            let Some((stem, ext)) = split_name_ext(&path) else { continue };
            match ext.as_str() {
                "bvh" | "amc" => {
                    let rel = path.parent().and_then(|p| p.strip_prefix(root).ok()).unwrap_or(Path::new(""));
                    let mut name: Vec<String> = rel.iter().map(|c| c.to_string_lossy().into_owned()).collect();
                    name.push(stem);
                    motions.push(Found { path, name: name.join("/"), amc: ext == "amc" });
                }
                "asf" => asfs.entry(dir.clone()).or_default().push(path),
                _ => {}
            }
        }
    }
    motions.sort_by(|a, b| a.path.cmp(&b.path));
    Ok((motions, asfs))
}

/// The ASF of an AMC file: from its folder, then the --asf-dir folders, the candidate whose
/// name (or its end after an underscore) is the longest start of the AMC's name, followed
/// by `_` or nothing.
fn find_asf(amc: &Path, asfs: &AsfFiles, extra: &[Vec<PathBuf>]) -> Option<PathBuf> {
    let (stem, _) = split_name_ext(amc)?;
    let stem = stem.to_ascii_lowercase();
    let score = |asf: &PathBuf| -> Option<usize> {
        let (name, _) = split_name_ext(asf)?;
        let name = name.to_ascii_lowercase();
        let starts = std::iter::once(0).chain(name.match_indices('_').map(|(i, _)| i + 1));
        starts
            .map(|i| &name[i..])
            .filter(|key| {
                !key.is_empty() && stem.starts_with(*key) && matches!(stem.as_bytes().get(key.len()), None | Some(b'_'))
            })
            .map(str::len)
            .max()
    };
    let own = amc.parent().and_then(|d| asfs.get(d)).into_iter();
    own.chain(extra.iter()).find_map(|candidates| {
        candidates.iter().filter_map(|a| Some((score(a)?, a))).max_by_key(|(s, _)| *s).map(|(_, a)| a.clone())
    })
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

/// Reads, retargets and resamples one motion file; the reader's warnings beside it.
fn load(
    found: &Found,
    asf: Option<&Path>,
    maps: &[JointMap],
    synth: &Synthesizer,
) -> Result<(PreparedMotion, Vec<String>), String> {
    let options = ReadOptions::default();
    let file: SkeletalFile = if found.amc {
        let asf = asf.ok_or("no ASF skeleton found for it (put it beside the file or pass --asf-dir)")?;
        mocap_formats::read_amc(&found.path, asf, &options)
    } else {
        mocap_formats::read_skeletal(&found.path, &options)
    }
    .map_err(|e| e.to_string())?;
    let map = maps
        .iter()
        .find(|m| m.rig == synth.rig().name() && map_fits(m, &file.skeleton))
        .ok_or_else(|| format!("no joint map fits its {}-joint skeleton (add one with --map)", file.skeleton.len()))?;
    let source =
        SourceMotion { name: found.name.clone(), skeleton: file.skeleton, motion: file.motion, map: Some(map.clone()) };
    let prepared = synth.prepare(&source).map_err(|e| e.to_string())?;
    Ok((prepared, file.warnings.iter().map(|w| w.to_string()).collect()))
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

struct OpenShard {
    writer: ShardWriter<Counted<BufWriter<File>>>,
    /// Bytes written so far.
    bytes: Rc<Cell<u64>>,
    tmp: PathBuf,
    info: ShardInfo,
}

/// The shards of one split: `<split>-000.mcshard`, `-001`..., each written to a temporary
/// file and renamed into place when complete.
struct SplitShards {
    split: Split,
    open: Option<OpenShard>,
    done: Vec<ShardInfo>,
}

impl SplitShards {
    fn start(&mut self, out: &Path, meta: &ShardMeta) -> Result<&mut OpenShard, DatasetError> {
        let file = format!("{}-{:03}.mcshard", split_name(self.split), self.done.len());
        let tmp = out.join(format!(".{file}.tmp"));
        let f = File::create(&tmp).map_err(|e| DatasetError::io(&tmp, "cannot create", e))?;
        let bytes = Rc::new(Cell::new(0));
        let counted = Counted { inner: BufWriter::with_capacity(1 << 20, f), bytes: bytes.clone() };
        let writer = ShardWriter::new(counted, meta)?;
        Ok(self.open.insert(OpenShard { writer, bytes, tmp, info: ShardInfo { file, takes: 0, frames: 0, bytes: 0 } }))
    }

    fn finish(&mut self, out: &Path) -> Result<(), DatasetError> {
        let Some(mut open) = self.open.take() else { return Ok(()) };
        let counted = open.writer.finish()?;
        open.info.bytes = open.bytes.get();
        let path = out.join(&open.info.file);
        let write = |e| DatasetError::io(&path, "cannot write", e);
        let file = counted.inner.into_inner().map_err(|e| write(e.into_error()))?;
        file.sync_all().map_err(write)?;
        std::fs::rename(&open.tmp, &path).map_err(write)?;
        self.done.push(open.info);
        Ok(())
    }
}

/// The size a take record will have in a shard (its layout in mocap_synth::shard).
fn record_bytes(t: &TakeRecord) -> u64 {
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

/// The shards, manifest and previews an earlier run left in `out`, and its temporary files.
fn ours(out: &Path) -> std::io::Result<Vec<PathBuf>> {
    let mut found = Vec::new();
    let is_shard = |n: &str| {
        let Some(rest) = ["train-", "val-", "test-"].iter().find_map(|p| n.strip_prefix(p)) else { return false };
        rest.strip_suffix(".mcshard").is_some_and(|d| d.len() >= 3 && d.bytes().all(|b| b.is_ascii_digit()))
    };
    for entry in std::fs::read_dir(out)? {
        let path = entry?.path();
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or_default().to_string();
        // Temporary files of a run that stopped half-way: `.train-000.mcshard.tmp`, and
        // `.manifest.json.<pid>.tmp` from mocap_formats::write_atomically.
        let tmp = name.strip_prefix('.').and_then(|n| n.strip_suffix(".tmp")).unwrap_or_default();
        let tmp = is_shard(tmp) || tmp.starts_with("manifest.json.");
        if name == "manifest.json" || is_shard(&name) || tmp {
            found.push(path);
        }
    }
    let preview = out.join("preview");
    if preview.is_dir() {
        for entry in std::fs::read_dir(&preview)? {
            let path = entry?.path();
            let name = path.file_name().and_then(|n| n.to_str()).unwrap_or_default();
            if ["_raw.c3d", "_clean.c3d", "_skeleton.bvh"].iter().any(|s| name.ends_with(s)) {
                found.push(path);
            }
        }
    }
    found.sort();
    Ok(found)
}

/// Makes `out` ready: created if absent; if not empty, refused unless `force`, and then
/// cleared of an earlier run's files (the manifest first, so a half-cleared folder never
/// has one).
fn prepare_out(out: &Path, force: bool) -> Result<(), DatasetError> {
    if out.exists() {
        let list = |e| DatasetError::io(out, "cannot list", e);
        let empty = std::fs::read_dir(out).map_err(list)?.next().is_none();
        if !empty && !force {
            return Err(DatasetError::NotEmpty(out.to_path_buf()));
        }
        let mut old = ours(out).map_err(list)?;
        old.sort_by_key(|p| p.file_name().is_none_or(|n| n != "manifest.json"));
        for path in old {
            std::fs::remove_file(&path).map_err(|e| DatasetError::io(&path, "cannot remove", e))?;
        }
        let preview = out.join("preview");
        let clear = |e| DatasetError::io(&preview, "cannot remove", e);
        if preview.is_dir() && std::fs::read_dir(&preview).map_err(clear)?.next().is_none() {
            std::fs::remove_dir(&preview).map_err(clear)?;
        }
    }
    std::fs::create_dir_all(out).map_err(|e| DatasetError::io(out, "cannot create", e))
}

/// A file name made of a take name (`/` and anything odd become `_`).
fn file_stem(take: &str) -> String {
    take.chars().map(|c| if c.is_ascii_alphanumeric() || "._-".contains(c) { c } else { '_' }).collect()
}

/// Writes one take as files a person can open: raw and clean markers as C3D, the
/// ground-truth skeleton as BVH.
fn write_preview(dir: &Path, record: &TakeRecord, synth: &Synthesizer, labels: &[String]) -> Result<(), DatasetError> {
    let stem = file_stem(&record.name);
    let options = WriteOptions::default();
    let write = |scene: &Scene, suffix: &str| {
        let path = dir.join(format!("{stem}_{suffix}"));
        mocap_formats::write(scene, &path, &options).map_err(|error| DatasetError::Preview { path, error })
    };
    let raw = raw_take(record, labels);
    write(&Scene { skeleton: None, markers: Some(&raw) }, "raw.c3d")?;
    let clean = clean_take(record, labels);
    write(&Scene { skeleton: None, markers: Some(&clean) }, "clean.c3d")?;
    let (skeleton, motion) = record_skeleton(synth.rig(), record)?;
    write(&Scene { skeleton: Some((&skeleton, &motion)), markers: None }, "skeleton.bvh")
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

/// `manifest.json`: what was made, from what, and how.
#[derive(Clone, Debug, Serialize)]
pub struct Manifest {
    /// The program and version that made the data set ([`DatasetOptions::generator`]).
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
    /// Where the marker set came from ([`DatasetOptions::marker_set_source`]).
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
