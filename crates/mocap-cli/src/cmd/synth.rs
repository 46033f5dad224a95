//! `mocap synth`: synthetic training data from a motion library, written as training shards
//! with a manifest and optionally a few takes as files to look at (crate::dataset);
//! this command parses the options and prints progress.

use super::progress_bar;
use crate::dataset::{self, DatasetOptions, Progress};
use anyhow::Context;
use clap::Args;
use indicatif::ProgressBar;
use mocap_synth::corruption::{CorruptionConfig, Events};
use mocap_synth::gaps::GapStatistics;
use mocap_synth::generate::{SynthConfig, split_name};
use mocap_synth::markerset::MarkerSet;
use mocap_synth::rig::{JointMap, Rig};
use mocap_synth::shard::Split;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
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

/// Reads a corruption config; a setting it does not know is an error (serde's
/// `deny_unknown_fields`), since a misspelt one would otherwise silently take its default.
fn read_corruption_file(path: &Path) -> anyhow::Result<CorruptionConfig> {
    let text = std::fs::read_to_string(path).with_context(|| format!("{}: cannot read", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{}: not a corruption config", path.display()))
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
    let mut maps = Vec::new();
    for path in &args.map {
        let text = std::fs::read_to_string(path).with_context(|| format!("{}: cannot read", path.display()))?;
        maps.push(JointMap::from_json(&text).with_context(|| format!("{}", path.display()))?);
    }
    let options = DatasetOptions {
        asf_dirs: args.asf_dir.clone(),
        force: args.force,
        marker_set_source: args.markerset.clone(),
        maps,
        gaps,
        preview: args.preview,
        shard_bytes: args.shard_mib.max(1) << 20,
        generator: format!("mocap {}", env!("CARGO_PKG_VERSION")),
        ..DatasetOptions::new(args.motions.clone(), args.out.clone(), rig, markers, config)
    };
    let bar = Mutex::new(ProgressBar::hidden());
    let start_bar = |len: usize, what: &str, message: &'static str| {
        let b = progress_bar(len as u64, what, quiet);
        b.set_message(message);
        *bar.lock().expect("the bar") = b;
    };
    let progress = |p: Progress<'_>| match p {
        Progress::Reading { files } => start_bar(files, "files", "reading"),
        Progress::FileRead => bar.lock().expect("the bar").inc(1),
        Progress::Read { warnings, skipped } => {
            bar.lock().expect("the bar").finish_and_clear();
            if !quiet {
                print_warnings(warnings);
                for s in skipped {
                    eprintln!("mocap: warning: {}: skipped: {}", s.file, s.reason);
                }
            }
        }
        Progress::Making { frames } => start_bar(frames, "frames", "making"),
        Progress::Frames(n) => bar.lock().expect("the bar").inc(n as u64),
        Progress::Made => bar.lock().expect("the bar").finish_and_clear(),
    };
    let built = dataset::build(&options, &progress)?;
    let (manifest, make_s) = (&built.manifest, built.make_seconds);

    println!("read {} motions ({} skipped) in {:.1} s", built.motions_read, manifest.skipped.len(), built.read_seconds);
    for split in [Split::Train, Split::Validation, Split::Test] {
        let s = manifest.summary.split(split);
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
        built.frames as f64 / make_s.max(1e-9),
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
