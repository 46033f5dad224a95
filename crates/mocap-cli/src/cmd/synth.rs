//! `mocap synth`: synthetic training data from a motion library (mocap_synth::generate),
//! written as training shards with a manifest, and optionally a few takes as files to look at.

use super::progress_bar;
use anyhow::{Context, bail};
use clap::Args;
use mocap_formats::{ReadOptions, Scene, SkeletalFile, WriteOptions};
use mocap_synth::corruption::{CorruptionConfig, Events};
use mocap_synth::gaps::GapStatistics;
use mocap_synth::generate::{
    MotionPlan, Plan, PreparedMotion, SourceMotion, SubjectPlan, Summary, SynthConfig, Synthesizer, clean_take,
    raw_take, record_skeleton, split_name,
};
use mocap_synth::markerset::MarkerSet;
use mocap_synth::rig::{BodyPart, END_SITE, JointMap, Rig};
use mocap_synth::shard::{ShardWriter, Split, TakeRecord};
use rayon::prelude::*;
use serde::Serialize;
use std::cell::Cell;
use std::collections::{BTreeMap, BTreeSet};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::rc::Rc;
use std::time::Instant;

/// The marker-set argument naming the set shipped with the program.
const BUILTIN_CMU41: &str = "builtin:cmu41";

#[derive(Args, Debug)]
pub struct SynthArgs {
    /// Folder of motions, searched recursively: .bvh and .bvh.gz files (the CMU "Daz"
    /// skeleton, or any a --map fits) and .amc and .amc.gz files (CMU/HDM05 Acclaim), each
    /// with an ASF skeleton beside it or in an --asf-dir.
    #[arg(long, value_name = "DIR")]
    pub motions: PathBuf,
    /// Marker-set file (JSON; format in the mocap_synth::markerset docs), or
    /// `builtin:cmu41` for the shipped 41-marker CMU/HDM05 Vicon set.
    #[arg(long, value_name = "FILE", default_value = BUILTIN_CMU41)]
    pub markerset: String,
    /// Output folder; must be empty or absent unless --force.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Replace the shards, manifest and previews of an earlier run in OUT (other files
    /// there are left alone).
    #[arg(long)]
    pub force: bool,
    /// Another folder to look for ASF skeletons in (repeatable). An AMC file `X_01.amc`
    /// takes the ASF whose name, or its end after an underscore, starts its name
    /// (`X.asf`, `hdm05_X.asf`), from its own folder first.
    #[arg(long, value_name = "DIR")]
    pub asf_dir: Vec<PathBuf>,
    /// A joint-map file (JSON; format in the mocap_synth::rig docs) for another source
    /// skeleton (repeatable); tried before the shipped cmu_daz and acclaim maps.
    #[arg(long, value_name = "FILE")]
    pub map: Vec<PathBuf>,
    /// Synthetic subjects (bodies) over all splits; frames grow in proportion.
    #[arg(long, default_value_t = SynthConfig::default().subjects)]
    pub subjects: u32,
    /// Seed of every random choice: the same seed and inputs give the same files.
    #[arg(long, default_value_t = SynthConfig::default().seed)]
    pub seed: u64,
    /// Frame rate of the takes, frames per second.
    #[arg(long, value_name = "FPS", default_value_t = SynthConfig::default().frame_rate)]
    pub fps: f64,
    /// Cut every motion to its first N frames (at --fps).
    #[arg(long, value_name = "N")]
    pub max_frames: Option<u32>,
    /// Marker configurations (suits) per subject.
    #[arg(long, default_value_t = SynthConfig::default().suits_per_subject)]
    pub suits: u32,
    /// Motions each suit performs.
    #[arg(long, value_name = "N", default_value_t = SynthConfig::default().motions_per_suit)]
    pub motions_per_suit: u32,
    /// Range of the subjects' standing heights, metres [default: 1.5,1.95].
    #[arg(long, value_name = "MIN,MAX", value_parser = pair)]
    pub height: Option<[f32; 2]>,
    /// Largest relative change of one bone's length against the source's proportions.
    #[arg(long, value_name = "FRACTION", default_value_t = SynthConfig::default().body.segment)]
    pub segment_scale: f32,
    /// Range of each marker's displacement along the skin between suits, metres
    /// [default: 0.01,0.03].
    #[arg(long, value_name = "MIN,MAX", value_parser = pair)]
    pub suit_offset: Option<[f32; 2]>,
    /// Range of a suit's marker radius, metres [default: 0.007,0.012].
    #[arg(long, value_name = "MIN,MAX", value_parser = pair)]
    pub marker_radius: Option<[f32; 2]>,
    /// Marker radius the marker set's offsets were measured with, metres.
    #[arg(long, value_name = "M", default_value_t = SynthConfig::default().suit.set_radius)]
    pub set_radius: f32,
    /// Shares of subjects and motions in train, validation and test [default: 0.8,0.1,0.1].
    #[arg(long, value_name = "TRAIN,VAL,TEST", value_parser = triple)]
    pub split: Option<[f64; 3]>,
    /// Do not add mirrored copies of the training motions.
    #[arg(long)]
    pub no_mirror: bool,
    /// Also write N takes (spread over the data set) to OUT/preview/ as TAKE_raw.c3d (raw
    /// markers and ghosts), TAKE_clean.c3d and TAKE_skeleton.bvh (the ground truth), to open
    /// in Blender.
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub preview: usize,
    /// Largest shard, MiB: a split's takes go to as many shards as needed.
    #[arg(long, value_name = "MIB", default_value_t = 256)]
    pub shard_mib: u64,
    #[command(flatten)]
    pub corruption: CorruptionArgs,
}

/// Every corruption parameter (mocap_synth::corruption): the defaults, or Holden's function
/// alone with --holden, then a --config file, then these options.
#[derive(Args, Debug)]
#[command(next_help_heading = "Corruption")]
pub struct CorruptionArgs {
    /// Corruption settings, JSON (fields of mocap_synth::corruption::CorruptionConfig;
    /// missing ones take their defaults, unknown ones are an error).
    #[arg(long, value_name = "FILE", conflicts_with = "holden")]
    pub config: Option<PathBuf>,
    /// Start from Holden's function alone (no gaps, swaps, jitter or ghosts).
    #[arg(long)]
    pub holden: bool,
    /// Gap-length statistics, JSON (mocap_synth::gaps::GapStatistics) [default: measured
    /// from real takes, shipped].
    #[arg(long, value_name = "FILE")]
    pub gap_stats: Option<PathBuf>,
    /// Holden's σ_o: per-frame occlusion probability scale [default: 0.1].
    #[arg(long, value_name = "P")]
    pub sigma_o: Option<f32>,
    /// Holden's σ_s: per-frame shift probability scale [default: 0.1].
    #[arg(long, value_name = "P")]
    pub sigma_s: Option<f32>,
    /// Holden's σ_i (β): largest shift per axis, metres [default: 0.3].
    #[arg(long, value_name = "M")]
    pub sigma_i: Option<f32>,
    /// Gaussian jitter on every visible marker, standard deviation per axis, mm [default: 1.5].
    #[arg(long, value_name = "MM")]
    pub jitter_mm: Option<f32>,
    /// No contiguous occlusion gaps.
    #[arg(long)]
    pub no_gaps: bool,
    /// Share of each marker's frames inside gaps [default: 0.03].
    #[arg(long, value_name = "SHARE")]
    pub gap_occupancy: Option<f32>,
    /// Share of gaps drawn from the long-gap tail [default: 0.005].
    #[arg(long, value_name = "SHARE")]
    pub gap_long_share: Option<f32>,
    /// Length range of long gaps, seconds (log-uniform) [default: 1.5,8].
    #[arg(long, value_name = "MIN,MAX", value_parser = pair)]
    pub gap_long_s: Option<[f32; 2]>,
    /// Label swaps with a neighbouring marker, per marker per second [default: 0.01].
    #[arg(long, value_name = "RATE")]
    pub swap_rate: Option<f32>,
    /// Length range of a swap, seconds [default: 0.05,1].
    #[arg(long, value_name = "MIN,MAX", value_parser = pair)]
    pub swap_s: Option<[f32; 2]>,
    /// Duplicates (ghosts near a marker), per marker per second [default: 0.01].
    #[arg(long, value_name = "RATE")]
    pub duplicate_rate: Option<f32>,
    /// Length range of a duplicate, seconds [default: 0.02,0.5].
    #[arg(long, value_name = "MIN,MAX", value_parser = pair)]
    pub duplicate_s: Option<[f32; 2]>,
    /// Standard deviation of a duplicate's offset per axis, mm [default: 10].
    #[arg(long, value_name = "MM")]
    pub duplicate_offset_mm: Option<f32>,
    /// Probability that the label sits on the duplicate [default: 0.5].
    #[arg(long, value_name = "P")]
    pub duplicate_label: Option<f32>,
    /// Stray ghost points near the body, per take per second [default: 0.5].
    #[arg(long, value_name = "RATE")]
    pub stray_rate: Option<f32>,
    /// Length range of a stray, seconds [default: 0.02,1].
    #[arg(long, value_name = "MIN,MAX", value_parser = pair)]
    pub stray_s: Option<[f32; 2]>,
    /// Largest distance of a stray from the marker it follows, metres [default: 0.3].
    #[arg(long, value_name = "M")]
    pub stray_radius: Option<f32>,
    /// σ_o of the reference markers [default: as the others].
    #[arg(long, value_name = "P")]
    pub ref_sigma_o: Option<f32>,
    /// σ_s of the reference markers [default: as the others].
    #[arg(long, value_name = "P")]
    pub ref_sigma_s: Option<f32>,
    /// σ_i of the reference markers, metres [default: as the others].
    #[arg(long, value_name = "M")]
    pub ref_sigma_i: Option<f32>,
    /// Jitter of the reference markers, mm [default: as the others].
    #[arg(long, value_name = "MM")]
    pub ref_jitter_mm: Option<f32>,
    /// Gap occupancy of the reference markers [default: as the others].
    #[arg(long, value_name = "SHARE")]
    pub ref_gap_occupancy: Option<f32>,
    /// Swap rate of the reference markers [default: as the others].
    #[arg(long, value_name = "RATE")]
    pub ref_swap_rate: Option<f32>,
    /// Duplicate rate of the reference markers [default: as the others].
    #[arg(long, value_name = "RATE")]
    pub ref_duplicate_rate: Option<f32>,
}

fn numbers<T: std::str::FromStr, const N: usize>(s: &str) -> Result<[T; N], String> {
    let parts: Vec<&str> = s.split([',', ':']).map(str::trim).collect();
    let values: Vec<T> = parts.iter().filter_map(|p| p.parse().ok()).collect();
    values.try_into().map_err(|_| format!("expected {N} numbers separated by commas, got `{s}`"))
}

fn pair(s: &str) -> Result<[f32; 2], String> {
    numbers(s)
}

fn triple(s: &str) -> Result<[f64; 3], String> {
    numbers(s)
}

impl CorruptionArgs {
    /// The corruption settings: base, file, then options.
    fn config(&self) -> anyhow::Result<CorruptionConfig> {
        let mut c = match &self.config {
            Some(path) => read_corruption_file(path)?,
            None if self.holden => CorruptionConfig::holden(),
            None => CorruptionConfig::default(),
        };
        let set = |field: &mut f32, value: Option<f32>| {
            if let Some(v) = value {
                *field = v;
            }
        };
        let span = |events: &mut Events, value: Option<[f32; 2]>| {
            if let Some([lo, hi]) = value {
                (events.min_s, events.max_s) = (lo, hi);
            }
        };
        let mm = |v: Option<f32>| v.map(|v| v / 1000.0);
        set(&mut c.sigma_o, self.sigma_o);
        set(&mut c.sigma_s, self.sigma_s);
        set(&mut c.sigma_i, self.sigma_i);
        set(&mut c.jitter, mm(self.jitter_mm));
        if self.no_gaps {
            c.gaps.enabled = false;
        }
        set(&mut c.gaps.occupancy, self.gap_occupancy);
        set(&mut c.gaps.long_share, self.gap_long_share);
        if let Some([lo, hi]) = self.gap_long_s {
            (c.gaps.long_min_s, c.gaps.long_max_s) = (lo, hi);
        }
        set(&mut c.swaps.rate, self.swap_rate);
        span(&mut c.swaps, self.swap_s);
        set(&mut c.duplicates.rate, self.duplicate_rate);
        span(&mut c.duplicates, self.duplicate_s);
        set(&mut c.duplicate_offset, mm(self.duplicate_offset_mm));
        set(&mut c.duplicate_label, self.duplicate_label);
        set(&mut c.strays.rate, self.stray_rate);
        span(&mut c.strays, self.stray_s);
        set(&mut c.stray_radius, self.stray_radius);
        let r = &mut c.reference;
        let over = |field: &mut Option<f32>, value: Option<f32>| {
            if value.is_some() {
                *field = value;
            }
        };
        over(&mut r.sigma_o, self.ref_sigma_o);
        over(&mut r.sigma_s, self.ref_sigma_s);
        over(&mut r.sigma_i, self.ref_sigma_i);
        over(&mut r.jitter, mm(self.ref_jitter_mm));
        over(&mut r.gap_occupancy, self.ref_gap_occupancy);
        over(&mut r.swap_rate, self.ref_swap_rate);
        over(&mut r.duplicate_rate, self.ref_duplicate_rate);
        c.validate()?;
        Ok(c)
    }
}

/// Reads a corruption config, refusing settings it does not know (a misspelt one would
/// otherwise silently take its default).
fn read_corruption_file(path: &Path) -> anyhow::Result<CorruptionConfig> {
    let text = std::fs::read_to_string(path).with_context(|| format!("{}: cannot read", path.display()))?;
    let value: serde_json::Value = serde_json::from_str(&text).with_context(|| format!("{}", path.display()))?;
    let config: CorruptionConfig = serde_json::from_value(value.clone())
        .with_context(|| format!("{}: not a corruption config", path.display()))?;
    let known = serde_json::to_value(&config)?;
    if let Some(key) = unknown_key(&value, &known, "") {
        bail!("{}: unknown corruption setting `{key}`", path.display());
    }
    Ok(config)
}

/// The first key path of `value` that `known` lacks.
fn unknown_key(value: &serde_json::Value, known: &serde_json::Value, at: &str) -> Option<String> {
    let (serde_json::Value::Object(v), serde_json::Value::Object(k)) = (value, known) else { return None };
    v.iter().find_map(|(key, sub)| {
        let path = if at.is_empty() { key.clone() } else { format!("{at}.{key}") };
        match k.get(key) {
            None => Some(path),
            Some(known) => unknown_key(sub, known, &path),
        }
    })
}

impl SynthArgs {
    fn config(&self) -> anyhow::Result<SynthConfig> {
        let d = SynthConfig::default();
        let config = SynthConfig {
            seed: self.seed,
            subjects: self.subjects,
            suits_per_subject: self.suits,
            motions_per_suit: self.motions_per_suit,
            frame_rate: self.fps,
            max_frames: self.max_frames,
            mirror: !self.no_mirror,
            body: mocap_synth::generate::BodyVariation {
                height: self.height.unwrap_or(d.body.height),
                segment: self.segment_scale,
            },
            suit: mocap_synth::generate::SuitVariation {
                offset: self.suit_offset.unwrap_or(d.suit.offset),
                radius: self.marker_radius.unwrap_or(d.suit.radius),
                set_radius: self.set_radius,
            },
            splits: match self.split {
                Some([train, validation, test]) => mocap_synth::generate::SplitFractions { train, validation, test },
                None => d.splits,
            },
            corruption: self.corruption.config()?,
        };
        config.validate()?;
        Ok(config)
    }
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
fn walk(root: &Path) -> anyhow::Result<(Vec<Found>, AsfFiles)> {
    let mut motions = Vec::new();
    let mut asfs = AsfFiles::new();
    let mut stack = vec![root.to_path_buf()];
    // Folder links are followed, each folder once, so a link loop ends.
    let mut seen = BTreeSet::new();
    while let Some(dir) = stack.pop() {
        if !seen.insert(std::fs::canonicalize(&dir).unwrap_or_else(|_| dir.clone())) {
            continue;
        }
        let mut entries: Vec<PathBuf> = std::fs::read_dir(&dir)
            .with_context(|| format!("{}: cannot list", dir.display()))?
            .map(|e| e.map(|e| e.path()))
            .collect::<Result<_, _>>()
            .with_context(|| format!("{}: cannot list", dir.display()))?;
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
#[derive(Serialize)]
struct ShardInfo {
    file: String,
    takes: usize,
    frames: usize,
    bytes: u64,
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
    fn start(&mut self, out: &Path, meta: &mocap_synth::shard::ShardMeta) -> anyhow::Result<&mut OpenShard> {
        let file = format!("{}-{:03}.mcshard", split_name(self.split), self.done.len());
        let tmp = out.join(format!(".{file}.tmp"));
        let f = File::create(&tmp).with_context(|| format!("{}: cannot create", tmp.display()))?;
        let bytes = Rc::new(Cell::new(0));
        let counted = Counted { inner: BufWriter::with_capacity(1 << 20, f), bytes: bytes.clone() };
        let writer = ShardWriter::new(counted, meta)?;
        Ok(self.open.insert(OpenShard { writer, bytes, tmp, info: ShardInfo { file, takes: 0, frames: 0, bytes: 0 } }))
    }

    fn finish(&mut self, out: &Path) -> anyhow::Result<()> {
        let Some(mut open) = self.open.take() else { return Ok(()) };
        let counted = open.writer.finish()?;
        open.info.bytes = open.bytes.get();
        let file = counted.inner.into_inner().map_err(|e| e.into_error())?;
        file.sync_all()?;
        let path = out.join(&open.info.file);
        std::fs::rename(&open.tmp, &path).with_context(|| format!("{}: cannot write", path.display()))?;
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
fn ours(out: &Path) -> anyhow::Result<Vec<PathBuf>> {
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
fn prepare_out(out: &Path, force: bool) -> anyhow::Result<()> {
    if out.exists() {
        let empty = std::fs::read_dir(out).with_context(|| format!("{}: cannot list", out.display()))?.next().is_none();
        if !empty && !force {
            bail!("{}: the output folder is not empty (pass --force to replace an earlier run's files)", out.display());
        }
        let mut old = ours(out)?;
        old.sort_by_key(|p| p.file_name().is_none_or(|n| n != "manifest.json"));
        for path in old {
            std::fs::remove_file(&path).with_context(|| format!("{}: cannot remove", path.display()))?;
        }
        let preview = out.join("preview");
        if preview.is_dir() && std::fs::read_dir(&preview)?.next().is_none() {
            std::fs::remove_dir(&preview)?;
        }
    }
    std::fs::create_dir_all(out).with_context(|| format!("{}: cannot create", out.display()))
}

/// A file name made of a take name (`/` and anything odd become `_`).
fn file_stem(take: &str) -> String {
    take.chars().map(|c| if c.is_ascii_alphanumeric() || "._-".contains(c) { c } else { '_' }).collect()
}

/// Writes one take as files a person can open: raw and clean markers as C3D, the
/// ground-truth skeleton as BVH.
fn write_preview(dir: &Path, record: &TakeRecord, synth: &Synthesizer, labels: &[String]) -> anyhow::Result<()> {
    let stem = file_stem(&record.name);
    let options = WriteOptions::default();
    let write = |scene: &Scene, suffix: &str| {
        let path = dir.join(format!("{stem}_{suffix}"));
        mocap_formats::write(scene, &path, &options).with_context(|| format!("{}: cannot write", path.display()))
    };
    let raw = raw_take(record, labels);
    write(&Scene { skeleton: None, markers: Some(&raw) }, "raw.c3d")?;
    let clean = clean_take(record, labels);
    write(&Scene { skeleton: None, markers: Some(&clean) }, "clean.c3d")?;
    let (skeleton, motion) = record_skeleton(synth.rig(), record)?;
    write(&Scene { skeleton: Some((&skeleton, &motion)), markers: None }, "skeleton.bvh")
}

/// What the manifest says of a motion.
#[derive(Serialize)]
struct MotionEntry<'a> {
    #[serde(flatten)]
    plan: &'a MotionPlan,
    file: String,
}

#[derive(Serialize)]
struct Skipped {
    file: String,
    reason: String,
}

/// `manifest.json`: what was made, from what, and how.
#[derive(Serialize)]
struct Manifest<'a> {
    generator: String,
    shard_format: &'static str,
    shard_version: u32,
    seed: u64,
    frame_rate: f64,
    rig: &'a str,
    marker_set: &'a str,
    marker_set_source: &'a str,
    markers: Vec<&'a str>,
    reference_markers: Vec<&'a str>,
    joints: Vec<&'a str>,
    /// Body-part names by the ids the shards use.
    body_parts: Vec<&'static str>,
    config: &'a SynthConfig,
    summary: Summary,
    shards: BTreeMap<&'static str, Vec<ShardInfo>>,
    motions_dir: String,
    motions: Vec<MotionEntry<'a>>,
    subjects: &'a [SubjectPlan],
    skipped: Vec<Skipped>,
    preview: Vec<String>,
}

/// Prints reader warnings compactly: one line per kind of message (digits aside), with a
/// count and the first file that had it.
fn print_warnings(warnings: &[(String, String)]) {
    let mut kinds: BTreeMap<String, (usize, &str, &str)> = BTreeMap::new();
    for (file, message) in warnings {
        let key: String = message.chars().filter(|c| !c.is_ascii_digit()).collect();
        kinds.entry(key).or_insert((0, file, message)).0 += 1;
    }
    for (count, file, message) in kinds.values() {
        let others = if *count > 1 { format!(" (and {} more files)", count - 1) } else { String::new() };
        eprintln!("mocap: warning: {file}{others}: {message}");
    }
}

pub fn run(args: &SynthArgs, quiet: bool) -> anyhow::Result<()> {
    let started = Instant::now();
    let config = args.config()?;
    let rig = Rig::body24();
    let markers = if args.markerset == BUILTIN_CMU41 {
        MarkerSet::cmu41()
    } else {
        let text =
            std::fs::read_to_string(&args.markerset).with_context(|| format!("{}: cannot read", args.markerset))?;
        MarkerSet::from_json(&text, &rig).with_context(|| args.markerset.clone())?
    };
    let gaps = match &args.corruption.gap_stats {
        Some(path) => {
            let text = std::fs::read_to_string(path).with_context(|| format!("{}: cannot read", path.display()))?;
            serde_json::from_str(&text).with_context(|| format!("{}: not gap statistics", path.display()))?
        }
        None => GapStatistics::default_measured().clone(),
    };
    let synth = Synthesizer::with_gap_statistics(rig, markers, config, gaps)?;
    let mut maps = Vec::new();
    for path in &args.map {
        let text = std::fs::read_to_string(path).with_context(|| format!("{}: cannot read", path.display()))?;
        maps.push(JointMap::from_json(&text).with_context(|| format!("{}", path.display()))?);
    }
    maps.extend([JointMap::cmu_daz(), JointMap::acclaim()]);
    if !args.motions.is_dir() {
        bail!("{}: not a folder of motions", args.motions.display());
    }
    prepare_out(&args.out, args.force)?;

    // Read every motion file in parallel, straight onto the rig at the target rate.
    let (found, asfs) = walk(&args.motions)?;
    let mut extra = Vec::new();
    for dir in &args.asf_dir {
        let (_, more) = walk(dir)?;
        extra.push(more.into_values().flatten().collect::<Vec<_>>());
    }
    let bar = progress_bar(found.len() as u64, "files", quiet);
    bar.set_message("reading");
    let loaded: Vec<_> = found
        .par_iter()
        .map(|f| {
            let asf = if f.amc { find_asf(&f.path, &asfs, &extra) } else { None };
            let r = load(f, asf.as_deref(), &maps, &synth);
            bar.inc(1);
            r
        })
        .collect();
    bar.finish_and_clear();
    let rel = |p: &Path| p.strip_prefix(&args.motions).unwrap_or(p).display().to_string();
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
    if !quiet {
        print_warnings(&warnings);
        for s in &skipped {
            eprintln!("mocap: warning: {}: skipped: {}", s.file, s.reason);
        }
    }
    if motions.is_empty() {
        bail!("{}: no usable motion files (.bvh, .bvh.gz, .amc, .amc.gz) found", args.motions.display());
    }
    let read_s = started.elapsed().as_secs_f64();

    let plan: Plan = synth.plan(&motions)?;
    if plan.takes.is_empty() {
        bail!("the plan has no takes: use more subjects, or more motions for every split");
    }
    let preview: BTreeSet<usize> =
        (0..args.preview.min(plan.takes.len())).map(|i| i * plan.takes.len() / args.preview).collect();
    let preview_dir = args.out.join("preview");
    if !preview.is_empty() {
        std::fs::create_dir_all(&preview_dir).with_context(|| format!("{}: cannot create", preview_dir.display()))?;
    }
    let meta = synth.shard_meta();
    let labels = meta.marker_names.clone();
    let limit = args.shard_mib.max(1) << 20;
    let mut shards: Vec<SplitShards> = [Split::Train, Split::Validation, Split::Test]
        .into_iter()
        .map(|split| SplitShards { split, open: None, done: Vec::new() })
        .collect();
    let mut previews = Vec::new();
    let total = plan.frames();
    let bar = progress_bar(total as u64, "frames", quiet);
    bar.set_message("making");
    let making = Instant::now();
    let mut index = 0usize;
    let result = synth.generate(
        &motions,
        &plan,
        |record: TakeRecord| -> anyhow::Result<()> {
            if preview.contains(&index) {
                write_preview(&preview_dir, &record, &synth, &labels)?;
                previews.push(record.name.clone());
            }
            index += 1;
            let s = &mut shards[record.split as usize];
            let size = record_bytes(&record);
            if s.open.as_ref().is_some_and(|o| o.info.takes > 0 && o.bytes.get() + size > limit) {
                s.finish(&args.out)?;
            }
            let open = match s.open.as_mut() {
                Some(open) => open,
                None => s.start(&args.out, &meta)?,
            };
            open.writer.push(&record)?;
            open.info.takes += 1;
            open.info.frames += record.frames();
            Ok(())
        },
        |frames| bar.inc(frames as u64),
    );
    bar.finish_and_clear();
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
            s.start(&args.out, &meta)?; // every split has a shard, empty or not
        }
        s.finish(&args.out)?;
    }
    let make_s = making.elapsed().as_secs_f64();

    let set = synth.markers();
    let manifest = Manifest {
        generator: format!("mocap {}", env!("CARGO_PKG_VERSION")),
        shard_format: "MCSHARD1",
        shard_version: 1,
        seed: synth.config().seed,
        frame_rate: synth.config().frame_rate,
        rig: synth.rig().name(),
        marker_set: &set.name,
        marker_set_source: &args.markerset,
        markers: set.markers.iter().map(|m| m.name.as_str()).collect(),
        reference_markers: set.references.iter().map(|&r| set.markers[r].name.as_str()).collect(),
        joints: synth.rig().joints().iter().map(|j| j.name.as_str()).collect(),
        body_parts: BodyPart::ALL.iter().map(|p| p.name()).collect(),
        config: synth.config(),
        summary: summary.clone(),
        shards: shards.into_iter().map(|s| (split_name(s.split), s.done)).collect(),
        motions_dir: args.motions.display().to_string(),
        motions: plan.motions.iter().zip(&files).map(|(plan, file)| MotionEntry { plan, file: file.clone() }).collect(),
        subjects: &plan.subjects,
        skipped,
        preview: previews,
    };
    let path = args.out.join("manifest.json");
    let json = serde_json::to_string_pretty(&manifest)? + "\n";
    mocap_formats::write_atomically(&path, |out| out.write_all(json.as_bytes()).map_err(Into::into))
        .with_context(|| format!("{}: cannot write", path.display()))?;

    println!("read {} motions ({} skipped) in {read_s:.1} s", motions.len(), manifest.skipped.len());
    for split in [Split::Train, Split::Validation, Split::Test] {
        let s = summary.split(split);
        println!(
            "{:<5} {:>6} takes {:>10} frames {:>5} subjects {:>4} motions{}",
            split_name(split),
            s.takes,
            s.frames,
            s.subjects,
            s.motions,
            if s.unused_motions > 0 {
                format!(" ({} unused: too few subjects)", s.unused_motions)
            } else {
                String::new()
            }
        );
    }
    let bytes: u64 = manifest.shards.values().flatten().map(|s| s.bytes).sum();
    println!(
        "wrote {} shards ({:.1} MiB) to {} in {make_s:.1} s ({:.0} frames/s); {:.1} s in all",
        manifest.shards.values().map(Vec::len).sum::<usize>(),
        bytes as f64 / (1 << 20) as f64,
        args.out.display(),
        total as f64 / make_s.max(1e-9),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The defaults the help text states by hand are the library's.
    #[test]
    fn help_states_the_library_defaults() {
        let cmd = SynthArgs::augment_args(clap::Command::new("synth"));
        let help = |id: &str| {
            let arg = cmd.get_arguments().find(|a| a.get_id() == id).unwrap_or_else(|| panic!("no --{id}"));
            arg.get_help().map(|h| h.to_string()).unwrap_or_default()
        };
        let num = |v: f32| format!("{}", (v as f64 * 1e6).round() / 1e6);
        let two = |[a, b]: [f32; 2]| format!("{},{}", num(a), num(b));
        let span = |e: Events| two([e.min_s, e.max_s]);
        let c = CorruptionConfig::default();
        let s = SynthConfig::default();
        let sp = &s.splits;
        for (id, value) in [
            ("sigma_o", num(c.sigma_o)),
            ("sigma_s", num(c.sigma_s)),
            ("sigma_i", num(c.sigma_i)),
            ("jitter_mm", num(c.jitter * 1000.0)),
            ("gap_occupancy", num(c.gaps.occupancy)),
            ("gap_long_share", num(c.gaps.long_share)),
            ("gap_long_s", two([c.gaps.long_min_s, c.gaps.long_max_s])),
            ("swap_rate", num(c.swaps.rate)),
            ("swap_s", span(c.swaps)),
            ("duplicate_rate", num(c.duplicates.rate)),
            ("duplicate_s", span(c.duplicates)),
            ("duplicate_offset_mm", num(c.duplicate_offset * 1000.0)),
            ("duplicate_label", num(c.duplicate_label)),
            ("stray_rate", num(c.strays.rate)),
            ("stray_s", span(c.strays)),
            ("stray_radius", num(c.stray_radius)),
            ("height", two(s.body.height)),
            ("suit_offset", two(s.suit.offset)),
            ("marker_radius", two(s.suit.radius)),
            ("split", format!("{},{},{}", sp.train, sp.validation, sp.test)),
        ] {
            let text = help(id);
            assert!(text.contains(&format!("[default: {value}]")), "--{id}: `{text}` should say [default: {value}]");
        }
    }
}
