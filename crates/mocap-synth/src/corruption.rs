/*!
Corruption: what an optical capture system does to clean markers, applied to synthetic
takes so the solver learns from raw-looking input.

This is the only place that sees clean and raw markers together. Everything downstream
(outlier detection, the reliability network) sees the raw markers alone; the per-cell
[`kind`] codes and the clean markers travel beside them as training *targets*, never as
inputs.

# Holden's corruption function
The paper (MoCap-Solver, section 4.1.1) corrupts its synthetic data with the function of
Holden 2018 ("Robust solving of optical motion capture data by denoising", Algorithm 1),
with σ_o = 0.1, σ_s = 0.1 and σ_i = 0.3 m (σ_i is Holden's β). Holden defines, for one pose
of `m` markers:

```text
α_o ~ N(0, σ_o),  α_s ~ N(0, σ_s)
X_o ~ Bernoulli(min(|α_o|, 2σ_o))^m          which markers are occluded
X_s ~ Bernoulli(min(|α_s|, 2σ_s))^m          which markers are shifted
X_v ~ U(-β, β)^(m×3)                         the shifts
corrupt(X) = (X + X_s ⊙ X_v) ⊙ (1 - X_o)
```

[`Corruptor::corrupt`] does exactly this for every frame: one pair (α_o, α_s) per frame,
shared by all its markers, so some frames are much worse than others; an occluded marker is
moved to the origin in Holden's formula, and here is marked invalid (its position zero),
which is the same information. With σ = 0.1 the expected share of occluded markers is
E[min(|α|, 2σ)] = σ·(2(φ(0) − φ(2)) + 4(1 − Φ(2))) ≈ 0.781·σ = 0.0781 (φ, Φ: the standard
normal density and distribution), the same share is shifted among the visible markers, and
each shift is uniform on [-σ_i, σ_i] per axis. The released MoCap-Solver code implements the
same function (`corrupt` in `io/parse_data.py`) but then restores the reference markers to
their clean positions; the paper says the reference markers are corrupted too, and so they
are here unless [`ReferenceOverrides`] says otherwise.

Reference markers may get their own σ_o, σ_s, σ_i ([`ReferenceOverrides`]), for the paper's
protocols: Fig. 11(a) varies σ_s of the reference markers alone, and section 4.4.1 leaves
them uncorrupted. Both groups use the same per-frame draws (α_o, α_s) scaled by their own
σ, so with equal σ the function is Holden's exactly.

# Beyond Holden
Real data also has, all optional and off in [`CorruptionConfig::holden`]:
- **gaps**: contiguous occlusions whose lengths follow gap lengths measured in real takes
  ([`crate::gaps`]), with an optional tail of long gaps ([`GapConfig`]);
- **label swaps** between neighbouring markers (on the body, from the rest pose) over a
  span of frames;
- **jitter**: small Gaussian noise on every visible marker (1 to 2 mm);
- **ghosts**: duplicates of a marker a centimetre or so away (and the label sometimes lands
  on the duplicate), and stray points near the body, as unlabelled [`Ghost`] points.

The order is: swaps, gaps, duplicates, strays, then per frame Holden's occlusion and shift,
and jitter.

# Determinism
Every random stream is a ChaCha8 generator keyed by one number drawn from the caller's
generator and by what the stream is for (per-frame noise of a block of frames, the swaps of
one marker...), so the output depends on the seed only, never on the number of threads.
*/

use crate::gaps::GapStatistics;
use mocap_core::{MarkerTake, Vec3};
use rand::rngs::ChaCha8Rng;
use rand::{Rng, RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// What happened to a cell (one marker in one frame): a bit set, 0 for untouched.
///
/// An invalid cell carries only [`kind::OCCLUDED`] or [`kind::GAP`]: what it held no longer
/// matters. A valid cell may carry several of the others (a swapped marker is jittered too).
pub mod kind {
    /// Untouched: the raw position is the clean one.
    pub const CLEAN: u8 = 0;
    /// Gaussian jitter was added.
    pub const JITTER: u8 = 1 << 0;
    /// Occluded by Holden's per-frame occlusion.
    pub const OCCLUDED: u8 = 1 << 1;
    /// Occluded by a contiguous gap.
    pub const GAP: u8 = 1 << 2;
    /// Shifted by Holden's uniform offset.
    pub const SHIFTED: u8 = 1 << 3;
    /// Holds the trajectory of a neighbouring marker (label swap).
    pub const SWAPPED: u8 = 1 << 4;
    /// Holds a duplicate of the marker a small distance away (the label landed on a ghost).
    pub const GHOST: u8 = 1 << 5;
    /// Either occlusion: the cell is invalid.
    pub const MISSING: u8 = OCCLUDED | GAP;
}

/// Every parameter of the corruption. The defaults are Holden's three (the paper's values)
/// plus moderate amounts of the other kinds; [`CorruptionConfig::holden`] is Holden's
/// function alone. Missing fields in a serialised config take their default.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CorruptionConfig {
    /// Holden's σ_o: the per-frame occlusion probability is min(|α_o|, 2σ_o) with
    /// α_o ~ N(0, σ_o). At most 0.5. Default 0.1.
    pub sigma_o: f32,
    /// Holden's σ_s: the per-frame shift probability is min(|α_s|, 2σ_s) with
    /// α_s ~ N(0, σ_s). At most 0.5. Default 0.1.
    pub sigma_s: f32,
    /// Holden's β (the paper's σ_i), metres: a shifted marker moves by U(-σ_i, σ_i) on each
    /// axis. Default 0.3.
    pub sigma_i: f32,
    /// Standard deviation of the Gaussian jitter added on each axis of every visible
    /// marker, metres (0: none). Default 0.0015.
    pub jitter: f32,
    /// Contiguous occlusion gaps.
    pub gaps: GapConfig,
    /// Label swaps between neighbouring markers; `rate` is per marker.
    pub swaps: Events,
    /// Duplicates of a marker; `rate` is per marker.
    pub duplicates: Events,
    /// Standard deviation of a duplicate's offset from its marker on each axis, metres
    /// (fixed over the duplicate's span). Default 0.01.
    pub duplicate_offset: f32,
    /// Probability that the label sits on the duplicate rather than the marker for the
    /// span (the marker itself then becomes the unlabelled ghost). Default 0.5.
    pub duplicate_label: f32,
    /// Stray ghost points near the body; `rate` is per take.
    pub strays: Events,
    /// A stray point lies uniformly within this distance of a marker it follows, metres.
    /// Default 0.3.
    pub stray_radius: f32,
    /// Separate parameters for the reference markers.
    pub reference: ReferenceOverrides,
}

/// Contiguous occlusion gaps: each marker alternates between visible runs and gaps, gap
/// lengths drawn from measured statistics.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GapConfig {
    /// Whether gaps are made at all. Default true.
    pub enabled: bool,
    /// Target share of each marker's frames inside gaps, below 0.95 (visible runs are
    /// geometric with the mean that gives this share). Default 0.03, about the occlusion
    /// rate measured in the real takes of `assets/gap_lengths.json`.
    pub occupancy: f32,
    /// Share of gaps drawn from a long-gap tail instead of the measured lengths. The real
    /// takes measured are at most 9 s long and hold no interior gap over 0.85 s, yet gaps of
    /// seconds occur (a marker under a chair or a body on the floor): this tail is a
    /// modelling choice, not a measurement. Default 0.005.
    pub long_share: f32,
    /// Shortest long gap, seconds. Default 1.5.
    pub long_min_s: f32,
    /// Longest long gap, seconds (long gaps are log-uniform between the two). Default 8.
    pub long_max_s: f32,
}

/// Events that start at a rate and last a span of frames: swaps, duplicates, strays.
///
/// In every frame outside an event, a new one starts with probability `rate / frame_rate`;
/// its length is uniform in frames between `min_s` and `max_s` seconds (at least one frame).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Events {
    /// Events per second (0: none).
    pub rate: f32,
    /// Shortest span, seconds.
    pub min_s: f32,
    /// Longest span, seconds.
    pub max_s: f32,
}

/// Parameters that replace the general ones for the reference markers (`None`: same as the
/// others). The paper's protocols: Fig. 11(a) sets `sigma_s` alone; the released
/// MoCap-Solver training data corresponds to every field `Some(0.0)`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ReferenceOverrides {
    /// Replaces [`CorruptionConfig::sigma_o`].
    pub sigma_o: Option<f32>,
    /// Replaces [`CorruptionConfig::sigma_s`].
    pub sigma_s: Option<f32>,
    /// Replaces [`CorruptionConfig::sigma_i`].
    pub sigma_i: Option<f32>,
    /// Replaces [`CorruptionConfig::jitter`].
    pub jitter: Option<f32>,
    /// Replaces [`GapConfig::occupancy`].
    pub gap_occupancy: Option<f32>,
    /// Replaces the swap rate. A reference marker with rate 0 is never a swap partner
    /// either; with another rate it can still be picked as a partner by its neighbours.
    pub swap_rate: Option<f32>,
    /// Replaces the duplicate rate.
    pub duplicate_rate: Option<f32>,
}

impl Default for CorruptionConfig {
    fn default() -> CorruptionConfig {
        CorruptionConfig {
            sigma_o: 0.1,
            sigma_s: 0.1,
            sigma_i: 0.3,
            jitter: 0.0015,
            gaps: GapConfig::default(),
            swaps: Events { rate: 0.01, min_s: 0.05, max_s: 1.0 },
            duplicates: Events { rate: 0.01, min_s: 0.02, max_s: 0.5 },
            duplicate_offset: 0.01,
            duplicate_label: 0.5,
            strays: Events { rate: 0.5, min_s: 0.02, max_s: 1.0 },
            stray_radius: 0.3,
            reference: ReferenceOverrides::default(),
        }
    }
}

impl Default for GapConfig {
    fn default() -> GapConfig {
        GapConfig { enabled: true, occupancy: 0.03, long_share: 0.005, long_min_s: 1.5, long_max_s: 8.0 }
    }
}

impl Events {
    /// No events.
    pub const NONE: Events = Events { rate: 0.0, min_s: 0.05, max_s: 0.05 };
}

impl CorruptionConfig {
    /// Holden's function alone with the paper's parameters: no gaps, swaps, jitter or ghosts.
    pub fn holden() -> CorruptionConfig {
        CorruptionConfig {
            jitter: 0.0,
            gaps: GapConfig { enabled: false, ..GapConfig::default() },
            swaps: Events::NONE,
            duplicates: Events::NONE,
            strays: Events::NONE,
            ..CorruptionConfig::default()
        }
    }

    /// Checks every parameter's range.
    pub fn validate(&self) -> Result<(), CorruptionError> {
        let bad = |what: &str, value: f32| CorruptionError::Config(format!("{what} = {value} is out of range"));
        let check = |what: &str, value: f32, max: f32| {
            if value.is_finite() && (0.0..=max).contains(&value) { Ok(()) } else { Err(bad(what, value)) }
        };
        let r = &self.reference;
        for (what, value, general) in [("sigma_o", r.sigma_o, self.sigma_o), ("sigma_s", r.sigma_s, self.sigma_s)] {
            check(what, general, 0.5)?;
            if let Some(v) = value {
                check(&format!("reference {what}"), v, 0.5)?;
            }
        }
        for (what, value, general) in [
            ("sigma_i", r.sigma_i, self.sigma_i),
            ("jitter", r.jitter, self.jitter),
            ("swap rate", r.swap_rate, self.swaps.rate),
            ("duplicate rate", r.duplicate_rate, self.duplicates.rate),
        ] {
            check(what, general, f32::MAX)?;
            if let Some(v) = value {
                check(&format!("reference {what}"), v, f32::MAX)?;
            }
        }
        check("gap occupancy", self.gaps.occupancy, 0.95)?;
        if let Some(v) = r.gap_occupancy {
            check("reference gap occupancy", v, 0.95)?;
        }
        check("gap long_share", self.gaps.long_share, 1.0)?;
        check("duplicate_offset", self.duplicate_offset, f32::MAX)?;
        check("duplicate_label", self.duplicate_label, 1.0)?;
        check("stray_radius", self.stray_radius, f32::MAX)?;
        check("stray rate", self.strays.rate, f32::MAX)?;
        for (what, lo, hi) in [
            ("gap long", self.gaps.long_min_s, self.gaps.long_max_s),
            ("swap", self.swaps.min_s, self.swaps.max_s),
            ("duplicate", self.duplicates.min_s, self.duplicates.max_s),
            ("stray", self.strays.min_s, self.strays.max_s),
        ] {
            if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo <= hi) {
                return Err(CorruptionError::Config(format!("{what} span {lo}..{hi} s is not a positive range")));
            }
        }
        Ok(())
    }

    /// The parameters in force for one group of markers.
    fn group(&self, reference: bool) -> Group {
        let r = if reference { self.reference } else { ReferenceOverrides::default() };
        Group {
            sigma_o: r.sigma_o.unwrap_or(self.sigma_o),
            sigma_s: r.sigma_s.unwrap_or(self.sigma_s),
            sigma_i: r.sigma_i.unwrap_or(self.sigma_i),
            jitter: r.jitter.unwrap_or(self.jitter),
            gap_occupancy: if self.gaps.enabled { r.gap_occupancy.unwrap_or(self.gaps.occupancy) } else { 0.0 },
            swap_rate: r.swap_rate.unwrap_or(self.swaps.rate),
            duplicate_rate: r.duplicate_rate.unwrap_or(self.duplicates.rate),
        }
    }
}

/// Parameters of one marker group (reference or not), overrides resolved.
#[derive(Clone, Copy)]
struct Group {
    sigma_o: f32,
    sigma_s: f32,
    sigma_i: f32,
    jitter: f32,
    gap_occupancy: f32,
    swap_rate: f32,
    duplicate_rate: f32,
}

/// Why corruption could not run.
#[derive(Debug, thiserror::Error)]
pub enum CorruptionError {
    /// A parameter is out of range.
    #[error("corruption config: {0}")]
    Config(String),
    /// The clean markers, reference list or neighbour lists do not fit together.
    #[error("corruption input: {0}")]
    Input(String),
}

/// The clean markers of one take and what the corruption needs to know about them.
#[derive(Clone, Copy, Debug)]
pub struct CleanMarkers<'a> {
    /// Positions, frame-major (`frame * marker_count + marker`), metres.
    pub positions: &'a [Vec3],
    /// Markers per frame.
    pub marker_count: usize,
    /// Frames per second (turns the seconds and rates of the config into frames).
    pub frame_rate: f64,
    /// Indices of the reference markers (those [`ReferenceOverrides`] applies to).
    pub reference: &'a [usize],
    /// For each marker, the markers it may swap labels with: its nearest markers on the
    /// body, e.g. from [`neighbours_from_rest`]. One list per marker.
    pub neighbours: &'a [Vec<usize>],
}

/// An unlabelled point: a duplicate or a stray.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ghost {
    /// The frame it appears in.
    pub frame: u32,
    /// Where, metres.
    pub position: Vec3,
}

/// Corrupted markers of one take.
#[derive(Clone, Debug, PartialEq)]
pub struct Corrupted {
    /// Markers per frame.
    pub marker_count: usize,
    /// Raw positions, frame-major like the input; zero where invalid.
    pub positions: Vec<Vec3>,
    /// Whether each cell is measured (`kind & MISSING == 0`).
    pub valid: Vec<bool>,
    /// What happened to each cell, a [`kind`] bit set.
    pub kind: Vec<u8>,
    /// Unlabelled points, by frame.
    pub ghosts: Vec<Ghost>,
}

/// Counts of cells by what happened to them.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CorruptionSummary {
    /// All cells (frames x markers).
    pub cells: usize,
    /// Occluded by Holden's per-frame occlusion.
    pub occluded: usize,
    /// Occluded by a gap.
    pub gap: usize,
    /// Shifted (valid).
    pub shifted: usize,
    /// Swapped (valid).
    pub swapped: usize,
    /// Label on a duplicate (valid).
    pub ghost_labels: usize,
    /// Valid with jitter and nothing else.
    pub jitter_only: usize,
    /// Untouched.
    pub clean: usize,
    /// Unlabelled points.
    pub ghosts: usize,
}

/// Applies a [`CorruptionConfig`] to takes; holds the gap-length statistics it draws from.
#[derive(Clone, Debug)]
pub struct Corruptor {
    config: CorruptionConfig,
    gaps: GapStatistics,
}

/// Frames per block of the per-frame pass: each block has its own random stream.
const BLOCK_FRAMES: usize = 256;

/// What a random stream is for (part of its key).
#[derive(Clone, Copy)]
enum Stream {
    Frames = 1,
    Swaps = 2,
    Gaps = 3,
    Duplicates = 4,
    Strays = 5,
}

/// An independent generator for one purpose and index: ChaCha keyed by (base, stream,
/// index), so no two streams overlap.
fn stream(base: u64, what: Stream, index: usize) -> ChaCha8Rng {
    let mut key = [0u8; 32];
    key[..8].copy_from_slice(&base.to_le_bytes());
    key[8..16].copy_from_slice(&(what as u64).to_le_bytes());
    key[16..24].copy_from_slice(&(index as u64).to_le_bytes());
    ChaCha8Rng::from_seed(key)
}

/// Failures before the first success of a Bernoulli(p) process (p in (0, 1]).
fn geometric(rng: &mut ChaCha8Rng, p: f64) -> usize {
    if p >= 1.0 {
        return 0;
    }
    let u = 1.0 - rng.random::<f64>(); // in (0, 1]: ln stays finite
    let k = (u.ln() / (1.0 - p).ln()).floor();
    if k < usize::MAX as f64 { k as usize } else { usize::MAX }
}

/// The spans of an [`Events`] process over `frames` frames: starts and lengths.
fn spans(rng: &mut ChaCha8Rng, events: Events, rate: f32, frame_rate: f64, frames: usize) -> Vec<(usize, usize)> {
    let p = rate as f64 / frame_rate;
    if p <= 0.0 || frames == 0 {
        return Vec::new();
    }
    let lo = ((events.min_s as f64 * frame_rate).round() as usize).max(1);
    let hi = ((events.max_s as f64 * frame_rate).round() as usize).max(lo);
    let mut out = Vec::new();
    let mut f = geometric(rng, p.min(1.0));
    while f < frames {
        let len = rng.random_range(lo..=hi).min(frames - f);
        out.push((f, len));
        f = f.saturating_add(len).saturating_add(geometric(rng, p.min(1.0)));
    }
    out
}

impl Corruptor {
    /// A corruptor drawing gap lengths from the measured statistics shipped with the crate.
    pub fn new(config: CorruptionConfig) -> Result<Corruptor, CorruptionError> {
        Corruptor::with_gap_statistics(config, GapStatistics::default_measured().clone())
    }

    /// A corruptor drawing gap lengths from the given statistics (measured from the user's
    /// own takes, say).
    pub fn with_gap_statistics(config: CorruptionConfig, gaps: GapStatistics) -> Result<Corruptor, CorruptionError> {
        config.validate()?;
        let occupied = config.group(false).gap_occupancy > 0.0 || config.group(true).gap_occupancy > 0.0;
        if occupied && config.gaps.long_share < 1.0 && gaps.interior.is_empty() {
            return Err(CorruptionError::Config("gaps are enabled but the gap statistics hold no gap".into()));
        }
        Ok(Corruptor { config, gaps })
    }

    /// The configuration in force.
    pub fn config(&self) -> &CorruptionConfig {
        &self.config
    }

    /// Corrupts one take. Draws one number from `rng` and derives every random stream from
    /// it, so equal generator states give equal output whatever the thread count.
    pub fn corrupt<R: Rng + ?Sized>(&self, take: &CleanMarkers, rng: &mut R) -> Result<Corrupted, CorruptionError> {
        let m = take.marker_count;
        check_input(take)?;
        let base = rng.next_u64();
        let mut is_reference = vec![false; m];
        for &r in take.reference {
            is_reference[r] = true;
        }
        let groups = [self.config.group(false), self.config.group(true)];
        let group = |marker: usize| &groups[is_reference[marker] as usize];

        let mut out = Corrupted {
            marker_count: m,
            positions: take.positions.to_vec(),
            valid: Vec::new(),
            kind: vec![kind::CLEAN; take.positions.len()],
            ghosts: Vec::new(),
        };
        self.swap_labels(take, &mut out, base, &|i| group(i).swap_rate);
        self.occlude_gaps(take, &mut out, base, &|i| group(i).gap_occupancy);
        self.duplicate(take, &mut out, base, &|i| group(i).duplicate_rate);
        self.strays(take, &mut out, base);
        out.ghosts.sort_by_key(|g| g.frame);

        // Per frame: Holden's occlusion and shift, then jitter, block by block in parallel.
        let block = BLOCK_FRAMES * m;
        let reference = &is_reference;
        out.positions.par_chunks_mut(block).zip(out.kind.par_chunks_mut(block)).enumerate().for_each(
            |(b, (positions, kinds))| {
                let mut rng = stream(base, Stream::Frames, b);
                for (frame, kinds) in positions.chunks_mut(m).zip(kinds.chunks_mut(m)) {
                    let z_o: f32 = rng.sample::<f32, _>(StandardNormal).abs();
                    let z_s: f32 = rng.sample::<f32, _>(StandardNormal).abs();
                    let p = groups
                        .map(|g| ((z_o * g.sigma_o).min(2.0 * g.sigma_o), (z_s * g.sigma_s).min(2.0 * g.sigma_s)));
                    for (i, (pos, kind)) in frame.iter_mut().zip(kinds.iter_mut()).enumerate() {
                        if *kind & kind::GAP != 0 {
                            continue;
                        }
                        let g = reference[i] as usize;
                        let (p_o, p_s) = p[g];
                        let occluded = rng.random::<f32>() < p_o;
                        let shifted = rng.random::<f32>() < p_s;
                        if occluded {
                            *kind = kind::OCCLUDED;
                            *pos = Vec3::ZERO;
                            continue;
                        }
                        if shifted {
                            let s = groups[g].sigma_i;
                            let mut u = || (2.0 * rng.random::<f32>() - 1.0) * s;
                            *pos += Vec3::new(u(), u(), u());
                            *kind |= kind::SHIFTED;
                        }
                        let j = groups[g].jitter;
                        if j > 0.0 {
                            let mut n = || rng.sample::<f32, _>(StandardNormal) * j;
                            *pos += Vec3::new(n(), n(), n());
                            *kind |= kind::JITTER;
                        }
                    }
                }
            },
        );
        out.valid = out.kind.par_iter().map(|&k| k & kind::MISSING == 0).collect();
        out.positions.par_iter_mut().zip(out.valid.par_iter()).for_each(|(p, &v)| {
            if !v {
                *p = Vec3::ZERO;
            }
        });
        Ok(out)
    }

    /// Label swaps: marker by marker, spans in which the marker and a neighbour exchange
    /// trajectories. A span that overlaps another swap of either marker is dropped, so a
    /// label only ever holds a neighbour's trajectory.
    fn swap_labels(&self, take: &CleanMarkers, out: &mut Corrupted, base: u64, rate: &dyn Fn(usize) -> f32) {
        let m = take.marker_count;
        let frames = take.positions.len() / m;
        for a in 0..m {
            let mut rng = stream(base, Stream::Swaps, a);
            let partners: Vec<usize> = take.neighbours[a].iter().copied().filter(|&b| rate(b) > 0.0).collect();
            for (start, len) in spans(&mut rng, self.config.swaps, rate(a), take.frame_rate, frames) {
                if partners.is_empty() {
                    continue;
                }
                let b = partners[rng.random_range(0..partners.len())];
                let cells = |marker: usize| (start..start + len).map(move |f| f * m + marker);
                if cells(a).chain(cells(b)).any(|c| out.kind[c] & kind::SWAPPED != 0) {
                    continue;
                }
                for (ca, cb) in cells(a).zip(cells(b)) {
                    out.positions.swap(ca, cb);
                    out.kind[ca] |= kind::SWAPPED;
                    out.kind[cb] |= kind::SWAPPED;
                }
            }
        }
    }

    /// Contiguous gaps: per marker, visible runs (geometric) alternate with gaps whose
    /// lengths come from the measured statistics or the long tail.
    fn occlude_gaps(&self, take: &CleanMarkers, out: &mut Corrupted, base: u64, occupancy: &dyn Fn(usize) -> f32) {
        let m = take.marker_count;
        let frames = take.positions.len() / m;
        let cfg = &self.config.gaps;
        let rate = take.frame_rate;
        let (lo, hi) = (cfg.long_min_s as f64 * rate, cfg.long_max_s as f64 * rate);
        let long_mean = if hi > lo { (hi - lo) / (hi / lo).ln() } else { lo };
        let measured_mean = self.gaps.mean_at(rate);
        let share = cfg.long_share as f64;
        let mean_gap = (1.0 - share) * measured_mean + share * long_mean;
        for marker in 0..m {
            let r = occupancy(marker) as f64;
            if r <= 0.0 || mean_gap <= 0.0 {
                continue;
            }
            // Visible runs of mean L(1-r)/r (at least one frame) give a share r in gaps.
            let p = (r / (mean_gap * (1.0 - r))).min(1.0);
            let mut rng = stream(base, Stream::Gaps, marker);
            let mut f = geometric(&mut rng, p);
            while f < frames {
                let len = if rng.random::<f64>() < share {
                    (lo * (hi / lo).powf(rng.random::<f64>())).round().max(1.0) as usize
                } else {
                    self.gaps.sample_at(&mut rng, rate).max(1)
                };
                let end = f.saturating_add(len).min(frames);
                for frame in f..end {
                    out.kind[frame * m + marker] = kind::GAP;
                }
                f = end.saturating_add(1).saturating_add(geometric(&mut rng, p));
            }
        }
    }

    /// Duplicates: for a span, a second point near the marker; one of the two is labelled,
    /// the other becomes a ghost.
    fn duplicate(&self, take: &CleanMarkers, out: &mut Corrupted, base: u64, rate: &dyn Fn(usize) -> f32) {
        let m = take.marker_count;
        let frames = take.positions.len() / m;
        let sigma = self.config.duplicate_offset;
        for marker in 0..m {
            let mut rng = stream(base, Stream::Duplicates, marker);
            for (start, len) in spans(&mut rng, self.config.duplicates, rate(marker), take.frame_rate, frames) {
                let mut n = || rng.sample::<f32, _>(StandardNormal) * sigma;
                let offset = Vec3::new(n(), n(), n());
                let on_duplicate = rng.random::<f32>() < self.config.duplicate_label;
                for f in start..start + len {
                    let c = f * m + marker;
                    if out.kind[c] & kind::GAP != 0 {
                        continue;
                    }
                    let (marker_point, duplicate) = (out.positions[c], out.positions[c] + offset);
                    let ghost = if on_duplicate {
                        out.positions[c] = duplicate;
                        out.kind[c] |= kind::GHOST;
                        marker_point
                    } else {
                        duplicate
                    };
                    out.ghosts.push(Ghost { frame: f as u32, position: ghost });
                }
            }
        }
    }

    /// Strays: for a span, a point at a fixed offset (uniform in a ball) from a random
    /// marker it follows.
    fn strays(&self, take: &CleanMarkers, out: &mut Corrupted, base: u64) {
        let m = take.marker_count;
        let frames = take.positions.len() / m;
        let mut rng = stream(base, Stream::Strays, 0);
        let radius = self.config.stray_radius;
        let events = self.config.strays;
        for (start, len) in spans(&mut rng, events, events.rate, take.frame_rate, frames) {
            let anchor = rng.random_range(0..m);
            let offset = loop {
                let mut u = || 2.0 * rng.random::<f32>() - 1.0;
                let v = Vec3::new(u(), u(), u());
                if v.length_squared() <= 1.0 {
                    break v * radius;
                }
            };
            for f in start..start + len {
                out.ghosts.push(Ghost { frame: f as u32, position: take.positions[f * m + anchor] + offset });
            }
        }
    }
}

fn check_input(take: &CleanMarkers) -> Result<(), CorruptionError> {
    let m = take.marker_count;
    let bad = |why: String| Err(CorruptionError::Input(why));
    if m == 0 {
        return bad("no markers".into());
    }
    if !take.positions.len().is_multiple_of(m) {
        return bad(format!("{} positions are not whole frames of {m} markers", take.positions.len()));
    }
    if take.positions.len() / m > u32::MAX as usize {
        return bad("more than 2^32 frames".into());
    }
    if !(take.frame_rate.is_finite() && take.frame_rate > 0.0) {
        return bad(format!("frame rate {} is not positive", take.frame_rate));
    }
    if let Some(r) = take.reference.iter().find(|&&r| r >= m) {
        return bad(format!("reference marker {r} of {m} markers"));
    }
    if take.neighbours.len() != m {
        return bad(format!("{} neighbour lists for {m} markers", take.neighbours.len()));
    }
    for (a, list) in take.neighbours.iter().enumerate() {
        if let Some(b) = list.iter().find(|&&b| b >= m || b == a) {
            return bad(format!("marker {a} lists {b} as a neighbour"));
        }
    }
    Ok(())
}

/// For each marker, the `k` nearest other markers in a rest pose, nearest first (ties by
/// index): the candidates for label swaps.
pub fn neighbours_from_rest(rest: &[Vec3], k: usize) -> Vec<Vec<usize>> {
    (0..rest.len())
        .map(|a| {
            let mut others: Vec<usize> = (0..rest.len()).filter(|&b| b != a).collect();
            others.sort_by(|&x, &y| rest[a].distance_squared(rest[x]).total_cmp(&rest[a].distance_squared(rest[y])));
            others.truncate(k);
            others
        })
        .collect()
}

impl Corrupted {
    /// Number of frames.
    pub fn frame_count(&self) -> usize {
        self.positions.len().checked_div(self.marker_count).unwrap_or(0)
    }

    /// Counts of cells by kind.
    pub fn summary(&self) -> CorruptionSummary {
        let mut s = CorruptionSummary { cells: self.kind.len(), ghosts: self.ghosts.len(), ..Default::default() };
        for &k in &self.kind {
            match k {
                kind::CLEAN => s.clean += 1,
                kind::JITTER => s.jitter_only += 1,
                _ => {}
            }
            s.occluded += (k & kind::OCCLUDED != 0) as usize;
            s.gap += (k & kind::GAP != 0) as usize;
            s.shifted += (k & kind::SHIFTED != 0) as usize;
            s.swapped += (k & kind::SWAPPED != 0) as usize;
            s.ghost_labels += (k & kind::GHOST != 0) as usize;
        }
        s
    }

    /// The raw markers as a take (for writing a preview C3D): the labelled markers, then as
    /// many unlabelled slots (`*0`, `*1`...) as the most ghosts in one frame.
    pub fn to_take(&self, labels: &[String], frame_rate: f64) -> MarkerTake {
        let (m, frames) = (self.marker_count, self.frame_count());
        let mut per_frame = vec![0usize; frames];
        for g in &self.ghosts {
            per_frame[g.frame as usize] += 1;
        }
        let slots = per_frame.iter().copied().max().unwrap_or(0);
        let mut names: Vec<String> = labels.iter().take(m).cloned().collect();
        names.resize(m, String::new());
        names.extend((0..slots).map(|i| format!("*{i}")));
        let mut take = MarkerTake::new(frame_rate, names, frames);
        for f in 0..frames {
            for i in 0..m {
                if self.valid[f * m + i] {
                    take.set_position(f, i, self.positions[f * m + i]);
                }
            }
        }
        per_frame.fill(0);
        for g in &self.ghosts {
            let f = g.frame as usize;
            take.set_position(f, m + per_frame[f], g.position);
            per_frame[f] += 1;
        }
        take
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn neighbours_are_nearest_first() {
        let rest = [Vec3::ZERO, Vec3::X, Vec3::X * 3.0, Vec3::X * 3.5];
        assert_eq!(neighbours_from_rest(&rest, 2), vec![vec![1, 2], vec![0, 2], vec![3, 1], vec![2, 1]]);
        assert_eq!(neighbours_from_rest(&rest, 9)[0], vec![1, 2, 3]);
    }

    #[test]
    fn geometric_runs_have_their_mean() {
        let mut rng = stream(1, Stream::Gaps, 0);
        let n = 200_000;
        let mean = (0..n).map(|_| geometric(&mut rng, 0.05) as f64).sum::<f64>() / n as f64;
        assert!((mean - 19.0).abs() < 0.3, "{mean}");
        assert_eq!(geometric(&mut rng, 1.0), 0);
    }

    #[test]
    fn spans_stay_inside_the_take_and_apart() {
        let mut rng = stream(2, Stream::Swaps, 0);
        let events = Events { rate: 5.0, min_s: 0.1, max_s: 0.2 };
        let spans = spans(&mut rng, events, events.rate, 100.0, 1000);
        assert!(!spans.is_empty());
        assert!(spans.iter().all(|&(s, l)| (1..=20).contains(&l) && s + l <= 1000));
        assert!(spans.windows(2).all(|w| w[0].0 + w[0].1 <= w[1].0));
        assert!(spans.iter().all(|&(s, l)| l >= 10 || s + l == 1000));
    }
}
