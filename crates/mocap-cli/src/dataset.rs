//! `mocap synth`'s files: a folder of motion files in, a data-set folder out.
//!
//! [`build`] walks a folder of motion files (BVH, and AMC paired with their ASF skeletons),
//! reads each one in parallel, retargets it onto the rig, plans and generates the takes
//! ([`Synthesizer`]), and writes them as shards of at most [`DatasetOptions::shard_bytes`]
//! each ([`Shards`]), an optional few previews (raw and clean C3D, ground-truth BVH) and
//! `manifest.json` ([`Manifest`]), which it also returns. The same options and files give
//! byte-identical output. Files that cannot be used are skipped and listed in the manifest;
//! how far it has got is reported through a [`Progress`] callback.

use mocap_formats::{ReadOptions, Scene, SkeletalFile, WriteOptions};
use mocap_synth::dataset::{Manifest, ShardSink, Shards, Skipped, Sources, file_stem, fitting_map, preview_takes};
use mocap_synth::gaps::GapStatistics;
use mocap_synth::generate::{
    GenerateError, PreparedMotion, SourceMotion, SynthConfig, Synthesizer, clean_take, raw_take, record_skeleton,
};
use mocap_synth::markerset::MarkerSet;
use mocap_synth::rig::{JointMap, Rig};
use mocap_synth::shard::{ShardError, TakeRecord};
use rayon::prelude::*;
use std::collections::{BTreeMap, BTreeSet};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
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
    /// statistics, no previews, shards of 256 MiB, and this program as the generator.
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
            generator: format!("mocap {}", env!("CARGO_PKG_VERSION")),
        }
    }
}

/// How far [`build`] has got, in the order it happens.
#[derive(Debug)]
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
    let preview = preview_takes(options.preview, plan.takes.len());
    let preview_dir = options.out.join("preview");
    if !preview.is_empty() {
        std::fs::create_dir_all(&preview_dir).map_err(|e| DatasetError::io(&preview_dir, "cannot create", e))?;
    }
    let meta = synth.shard_meta();
    let labels = meta.marker_names.clone();
    let mut shards = Shards::new(Folder { out: &options.out }, meta, options.shard_bytes);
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
            shards.push(&record)
        },
        |frames| progress(Progress::Frames(frames)),
    );
    progress(Progress::Made);
    let summary = match result {
        Ok(summary) => summary,
        Err(e) => {
            shards.discard();
            return Err(e.into());
        }
    };
    let shards = shards.finish()?; // every split has a shard, empty or not
    let make_seconds = making.elapsed().as_secs_f64();

    let sources = Sources {
        generator: options.generator.clone(),
        marker_set_source: options.marker_set_source.clone(),
        motions_dir: options.motions.display().to_string(),
        files,
        skipped,
        preview: previews,
    };
    let manifest = Manifest::new(&synth, &plan, summary, shards, sources);
    let path = options.out.join("manifest.json");
    let json = manifest.to_json();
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
    let map = fitting_map(maps, synth.rig().name(), &file.skeleton)
        .ok_or_else(|| format!("no joint map fits its {}-joint skeleton (add one with --map)", file.skeleton.len()))?;
    let source =
        SourceMotion { name: found.name.clone(), skeleton: file.skeleton, motion: file.motion, map: Some(map.clone()) };
    let prepared = synth.prepare(&source).map_err(|e| e.to_string())?;
    Ok((prepared, file.warnings.iter().map(|w| w.to_string()).collect()))
}

/// The shards' files in the output folder, each written to a temporary file
/// (`.train-000.mcshard.tmp`) and renamed into place when complete.
struct Folder<'a> {
    out: &'a Path,
}

impl Folder<'_> {
    fn tmp(&self, file: &str) -> PathBuf {
        self.out.join(format!(".{file}.tmp"))
    }
}

impl ShardSink for Folder<'_> {
    type Out = BufWriter<File>;
    type Error = DatasetError;

    fn create(&mut self, file: &str) -> Result<BufWriter<File>, DatasetError> {
        let tmp = self.tmp(file);
        let f = File::create(&tmp).map_err(|e| DatasetError::io(&tmp, "cannot create", e))?;
        Ok(BufWriter::with_capacity(1 << 20, f))
    }

    fn complete(&mut self, file: &str, out: BufWriter<File>) -> Result<(), DatasetError> {
        let path = self.out.join(file);
        let write = |e| DatasetError::io(&path, "cannot write", e);
        let written = out.into_inner().map_err(|e| write(e.into_error()))?;
        written.sync_all().map_err(write)?;
        std::fs::rename(self.tmp(file), &path).map_err(write)
    }

    fn discard(&mut self, file: &str) {
        let _ = std::fs::remove_file(self.tmp(file));
    }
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

/// [`build`] on two small motions from `../shared/motions` (a CMU Daz BVH, an HDM05 AMC with
/// its ASF beside it, one whose ASF is in another folder) and an AMC without one: the
/// manifest it returns is the one it writes, the progress it reports adds up, the unusable
/// file is skipped and listed, and a second run into the same folder is refused unless
/// forced. (`tests/synth.rs` proves the command's output byte for byte.)
#[cfg(test)]
mod tests {
    use super::*;
    use mocap_synth::markerset::MarkerSet;
    use mocap_synth::rig::Rig;
    use std::sync::Mutex;

    #[test]
    fn build_returns_the_manifest_it_writes_and_reports_progress() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("motions");
        if mocap_testdata::motion_library(&dir).is_none() {
            return;
        }
        let out = tmp.path().join("out");
        let config = SynthConfig {
            subjects: 12,
            seed: 0,
            max_frames: Some(40),
            splits: mocap_synth::generate::SplitFractions { train: 0.4, validation: 0.3, test: 0.3 },
            ..SynthConfig::default()
        };
        let options = DatasetOptions {
            // HDM05's dg actor, whose ASF is in testdata.
            asf_dirs: vec![mocap_testdata::root().join("testdata/asf_amc")],
            preview: 1,
            marker_set_source: "builtin:cmu41".into(),
            ..DatasetOptions::new(dir.clone(), out.clone(), Rig::body24(), MarkerSet::cmu41(), config)
        };
        #[derive(Default)]
        struct Seen {
            files: usize,
            read: usize,
            skipped: Vec<String>,
            frames: usize,
            made: usize,
            order: Vec<&'static str>,
        }
        let seen = Mutex::new(Seen::default());
        let progress = |p: Progress<'_>| {
            let mut s = seen.lock().unwrap();
            match p {
                Progress::Reading { files } => (s.files, s.order) = (files, vec!["reading"]),
                Progress::FileRead => s.read += 1,
                Progress::Read { skipped, .. } => {
                    s.skipped = skipped.iter().map(|k| k.file.clone()).collect();
                    s.order.push("read");
                }
                Progress::Making { frames } => (s.frames, _) = (frames, s.order.push("making")),
                Progress::Frames(n) => s.made += n,
                Progress::Made => s.order.push("made"),
            }
        };
        let dataset = build(&options, &progress).unwrap();
        let s = seen.into_inner().unwrap();
        assert_eq!(s.order, ["reading", "read", "making", "made"]);
        assert_eq!((s.files, s.read), (4, 4));
        assert_eq!(s.skipped, ["hdm05/HDM_tr_rotate_015_120.amc.gz"]);
        assert_eq!(dataset.motions_read, 3);
        assert_eq!((s.frames, s.made), (dataset.frames, dataset.frames));
        assert!(dataset.frames > 0);

        let m = &dataset.manifest;
        let written = std::fs::read_to_string(out.join("manifest.json")).unwrap();
        assert_eq!(written, serde_json::to_string_pretty(m).unwrap() + "\n");
        assert_eq!(m.generator, format!("mocap {}", env!("CARGO_PKG_VERSION")));
        assert_eq!(m.skipped.len(), 1);
        assert!(m.skipped[0].reason.contains("no ASF skeleton"), "{}", m.skipped[0].reason);
        let files: Vec<&str> = m.motions.iter().map(|e| e.file.as_str()).collect();
        let expect = [
            "cmu/09_01.bvh.gz",
            "hdm05/HDM_bd_hopBothLegs1hops_005_120.amc.gz",
            "hdm05/HDM_dg_hopBothLegs1hops_026_120.amc.gz",
        ];
        assert_eq!(files, expect);
        let mut frames = 0;
        for (split, shards) in &m.shards {
            assert!(!shards.is_empty(), "{split}: every split has a shard");
            for shard in shards {
                let len = std::fs::metadata(out.join(&shard.file)).unwrap().len();
                assert_eq!(len, shard.bytes, "{}", shard.file);
                frames += shard.frames;
            }
        }
        assert_eq!(frames, dataset.frames);
        assert_eq!(m.preview.len(), 1);
        let stem: String = m.preview[0]
            .chars()
            .map(|c| if c.is_ascii_alphanumeric() || "._-".contains(c) { c } else { '_' })
            .collect();
        assert!(out.join("preview").join(format!("{stem}_raw.c3d")).is_file());

        let again = build(&options, &|_| {}).unwrap_err();
        assert!(matches!(&again, DatasetError::NotEmpty(p) if p == &out), "{again}");
        assert!(again.to_string().contains("not empty (pass --force"), "{again}");
        let forced = build(&DatasetOptions { force: true, ..options.clone() }, &|_| {}).unwrap();
        assert_eq!(
            std::fs::read_to_string(out.join("manifest.json")).unwrap(),
            written,
            "the same options, the same files"
        );
        assert_eq!(forced.frames, dataset.frames);

        let missing = DatasetOptions { motions: tmp.path().join("nothing"), out: tmp.path().join("o2"), ..options };
        assert!(matches!(build(&missing, &|_| {}), Err(DatasetError::NotAFolder(_))));
    }
}
