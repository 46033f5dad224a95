/*!
Occlusion-gap statistics of real takes, so that synthetic occlusions last as long as real
ones do.

A *gap* is a maximal run of frames in which one marker is invalid. Markers that are never
valid in a take are absent (an unused label), not occluded, and are left out, as are
labels that are not measured markers at all (see [`is_measured_marker`]).

Gaps come in two kinds:
- **interior** gaps have a valid frame on both sides, so their length is exact;
- **edge** gaps touch the first or last frame of the take. They are *censored*: the
  marker may have been hidden before the recording started or after it stopped, so the
  stored length is only a lower bound.

Both are kept, in separate histograms, but [`GapStatistics::sample`] draws from the
interior gaps only: mixing in lower bounds would bias lengths down, and most edge gaps in
real files are a subject walking into or out of the volume, which is not what occludes a
marker in the middle of a take. The per-take occlusion rate counts every invalid frame
(edge gaps included), since it describes how much of a real take is missing.

Lengths are counted in frames at [`GapStatistics::frame_rate`]; [`GapStatistics::sample_at`]
rescales a draw to another rate.

The statistics shipped with the crate ([`GapStatistics::default_measured`], the file
`assets/gap_lengths.json`) were measured from the real C3D takes of the shared test data
listed in the asset's `takes`; the example `regenerate_gap_asset`
(`cargo run -p mocap-synth --example regenerate_gap_asset`) rebuilds it.
*/

use mocap_core::{MarkerTake, split_subject};
use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};
use std::sync::OnceLock;

/// Gap-length histograms and per-take occlusion rates measured from real takes.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct GapStatistics {
    /// How the statistics were made (free text; the shipped asset says which files and why).
    pub description: String,
    /// The rate, in frames per second, that every length here is counted in.
    pub frame_rate: f64,
    /// One entry per measured take.
    pub takes: Vec<TakeGaps>,
    /// Interior gaps as `(length in frames, count)`, by ascending length, counts above zero.
    pub interior: Vec<(u32, u64)>,
    /// Edge (censored) gaps as `(observed length in frames, count)`, same form as `interior`.
    pub edge: Vec<(u32, u64)>,
    /// Cumulative interior counts, built on first use by [`GapStatistics::sample`].
    #[serde(skip)]
    cumulative: OnceLock<Vec<u64>>,
}

/// What one measured take contributed.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TakeGaps {
    /// Where the take came from (a file name; empty when the caller gave none).
    pub source: String,
    /// Frames per second of the take.
    pub frame_rate: f64,
    /// Number of frames.
    pub frames: usize,
    /// Markers measured: measured-marker labels valid in at least one frame.
    pub markers: usize,
    /// Measured-marker labels that are never valid (left out).
    pub absent_markers: usize,
    /// Share of the measured markers' cells (frames x markers) that are invalid.
    pub occlusion_rate: f64,
    /// Number of interior gaps.
    pub interior_gaps: u64,
    /// Number of edge gaps.
    pub edge_gaps: u64,
}

/// Summary numbers of a gap-length histogram, lengths in frames.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GapSummary {
    /// Number of gaps.
    pub count: u64,
    /// Mean length.
    pub mean: f64,
    /// Median length (the smallest length with at least half the gaps at or below it).
    pub median: u32,
    /// 95th percentile, defined like the median.
    pub p95: u32,
    /// Longest gap.
    pub max: u32,
    /// Share of gaps at least 200 frames long.
    pub share_200_plus: f64,
}

/// Whether a label names a measured marker: not an unlabelled point (`*12`, empty) and not
/// a model output that Plug-in Gait and similar pipelines store as points (joint angles,
/// forces, moments, powers; bare names ending in `Angle`, `Angles`, `Force`, `Moment`,
/// `Power` or `GRF`).
pub fn is_measured_marker(label: &str) -> bool {
    let (_, bare) = split_subject(label);
    if bare.is_empty() || bare.starts_with('*') {
        return false;
    }
    const OUTPUTS: [&str; 6] = ["Angle", "Angles", "Force", "Moment", "Power", "GRF"];
    !OUTPUTS.iter().any(|suffix| bare.ends_with(suffix))
}

impl GapStatistics {
    /// Measures the gaps of every measured marker (see [`is_measured_marker`]) in the takes.
    ///
    /// Lengths are counted at the first take's frame rate; a take at another rate has its
    /// lengths rescaled to it and rounded (at least one frame), which leaves holes in the
    /// histogram at short lengths when that take is slower. `description` and each take's
    /// `source` are left empty for the caller to fill.
    pub fn measure(takes: &[&MarkerTake]) -> GapStatistics {
        let frame_rate = takes.first().map_or(0.0, |t| t.frame_rate);
        let mut interior = std::collections::BTreeMap::<u32, u64>::new();
        let mut edge = std::collections::BTreeMap::<u32, u64>::new();
        let mut per_take = Vec::with_capacity(takes.len());
        for take in takes {
            let scale = if take.frame_rate > 0.0 { frame_rate / take.frame_rate } else { 1.0 };
            let rescale = |len: usize| ((len as f64 * scale).round() as u32).max(1);
            let (m, frames) = (take.marker_count(), take.frame_count());
            let mut summary = TakeGaps { frame_rate: take.frame_rate, frames, ..TakeGaps::default() };
            let mut invalid = 0usize;
            for marker in (0..m).filter(|&i| is_measured_marker(&take.labels[i])) {
                let valid = |f: usize| take.valid[f * m + marker];
                if !(0..frames).any(valid) {
                    summary.absent_markers += 1;
                    continue;
                }
                summary.markers += 1;
                let mut f = 0;
                while f < frames {
                    if valid(f) {
                        f += 1;
                        continue;
                    }
                    let start = f;
                    while f < frames && !valid(f) {
                        f += 1;
                    }
                    invalid += f - start;
                    if start == 0 || f == frames {
                        *edge.entry(rescale(f - start)).or_default() += 1;
                        summary.edge_gaps += 1;
                    } else {
                        *interior.entry(rescale(f - start)).or_default() += 1;
                        summary.interior_gaps += 1;
                    }
                }
            }
            let cells = summary.markers * frames;
            summary.occlusion_rate = if cells > 0 { invalid as f64 / cells as f64 } else { 0.0 };
            per_take.push(summary);
        }
        GapStatistics {
            description: String::new(),
            frame_rate,
            takes: per_take,
            interior: interior.into_iter().collect(),
            edge: edge.into_iter().collect(),
            cumulative: OnceLock::new(),
        }
    }

    /// The statistics shipped with the crate, measured from real C3D takes (see the module
    /// documentation); parsed once.
    pub fn default_measured() -> &'static GapStatistics {
        static MEASURED: OnceLock<GapStatistics> = OnceLock::new();
        MEASURED.get_or_init(|| {
            // The asset is checked by this crate's tests, so a failure here is a build defect.
            serde_json::from_str(include_str!("../assets/gap_lengths.json")).expect("embedded gap_lengths.json parses")
        })
    }

    /// Draws an interior gap length, in frames at [`GapStatistics::frame_rate`], with the
    /// probability of its share of the measured gaps; 0 when there are none.
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> usize {
        let cumulative = self.cumulative.get_or_init(|| {
            self.interior
                .iter()
                .scan(0u64, |total, &(_, count)| {
                    *total += count;
                    Some(*total)
                })
                .collect()
        });
        let Some(&total) = cumulative.last() else { return 0 };
        if total == 0 {
            return 0;
        }
        let u = rng.random_range(0..total);
        // The first bin whose cumulative count exceeds u.
        let bin = cumulative.partition_point(|&c| c <= u);
        self.interior[bin].0 as usize
    }

    /// Draws an interior gap length like [`GapStatistics::sample`], rescaled to
    /// `frame_rate` and rounded (at least one frame, 0 when there are no gaps).
    pub fn sample_at<R: Rng + ?Sized>(&self, rng: &mut R, frame_rate: f64) -> usize {
        let frames = self.sample(rng);
        if frames == 0 || self.frame_rate <= 0.0 {
            return frames;
        }
        self.rescale(frames, frame_rate)
    }

    /// The mean of [`GapStatistics::sample_at`] at `frame_rate` (0 when there are no gaps).
    pub fn mean_at(&self, frame_rate: f64) -> f64 {
        let total: u64 = self.interior.iter().map(|&(_, c)| c).sum();
        if total == 0 {
            return 0.0;
        }
        let sum: f64 =
            self.interior.iter().map(|&(len, c)| self.rescale(len as usize, frame_rate) as f64 * c as f64).sum();
        sum / total as f64
    }

    /// Summary of the interior gaps (the ones [`GapStatistics::sample`] draws from).
    pub fn interior_summary(&self) -> GapSummary {
        summarise(&self.interior)
    }

    /// Summary of the edge (censored) gaps.
    pub fn edge_summary(&self) -> GapSummary {
        summarise(&self.edge)
    }

    /// Occlusion rate over all measured takes: invalid cells over cells.
    pub fn occlusion_rate(&self) -> f64 {
        let cells: f64 = self.takes.iter().map(|t| (t.markers * t.frames) as f64).sum();
        let invalid: f64 = self.takes.iter().map(|t| t.occlusion_rate * (t.markers * t.frames) as f64).sum();
        if cells > 0.0 { invalid / cells } else { 0.0 }
    }

    fn rescale(&self, frames: usize, frame_rate: f64) -> usize {
        if self.frame_rate <= 0.0 {
            return frames;
        }
        ((frames as f64 * frame_rate / self.frame_rate).round() as usize).max(1)
    }
}

fn summarise(histogram: &[(u32, u64)]) -> GapSummary {
    let count: u64 = histogram.iter().map(|&(_, c)| c).sum();
    if count == 0 {
        return GapSummary::default();
    }
    let quantile = |q: f64| {
        let target = (q * count as f64).ceil().max(1.0) as u64;
        let mut seen = 0;
        for &(len, c) in histogram {
            seen += c;
            if seen >= target {
                return len;
            }
        }
        histogram.last().map_or(0, |&(len, _)| len)
    };
    let sum: f64 = histogram.iter().map(|&(len, c)| len as f64 * c as f64).sum();
    let long: u64 = histogram.iter().filter(|&&(len, _)| len >= 200).map(|&(_, c)| c).sum();
    GapSummary {
        count,
        mean: sum / count as f64,
        median: quantile(0.5),
        p95: quantile(0.95),
        max: histogram.last().map_or(0, |&(len, _)| len),
        share_200_plus: long as f64 / count as f64,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mocap_core::Vec3;
    use rand::SeedableRng;
    use rand::rngs::ChaCha8Rng;

    /// A one-marker take visible where `pattern` has `#`.
    fn take(pattern: &str) -> MarkerTake {
        let mut take = MarkerTake::new(100.0, vec!["S:LFWT".into(), "*3".into(), "LKneeAngles".into()], pattern.len());
        for (f, c) in pattern.chars().enumerate() {
            if c == '#' {
                take.set_position(f, 0, Vec3::ONE);
                take.set_position(f, 2, Vec3::ONE);
            }
        }
        take
    }

    #[test]
    fn interior_and_edge_gaps_are_told_apart() {
        let t = take("..##.###...#####..#..");
        let stats = GapStatistics::measure(&[&t]);
        assert_eq!(stats.interior, vec![(1, 1), (2, 1), (3, 1)]);
        assert_eq!(stats.edge, vec![(2, 2)]);
        let tg = &stats.takes[0];
        assert_eq!((tg.markers, tg.absent_markers, tg.interior_gaps, tg.edge_gaps), (1, 0, 3, 2));
        assert!((tg.occlusion_rate - 10.0 / 21.0).abs() < 1e-12);
        assert_eq!(stats.interior_summary().median, 2);
        assert_eq!(stats.interior_summary().max, 3);
    }

    #[test]
    fn unlabelled_points_and_model_outputs_are_not_markers() {
        assert!(is_measured_marker("Male:LFWT"));
        assert!(!is_measured_marker("*0"));
        assert!(!is_measured_marker("A22:LHipAngles"));
        assert!(!is_measured_marker("LAbsAnkleAngle"));
        assert!(!is_measured_marker("LGroundReactionForce"));
        assert!(!is_measured_marker("RNormalisedGRF"));
        assert!(!is_measured_marker("RHipPower"));
    }

    #[test]
    fn never_visible_markers_are_absent_not_occluded() {
        let mut t = take("#.#");
        t.labels[1] = "RFWT".into();
        let stats = GapStatistics::measure(&[&t]);
        assert_eq!(stats.takes[0].absent_markers, 1);
        assert_eq!(stats.takes[0].markers, 1);
    }

    #[test]
    fn samples_follow_the_histogram_and_rescale() {
        let stats = GapStatistics { frame_rate: 120.0, interior: vec![(10, 3), (40, 1)], ..GapStatistics::default() };
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let draws: Vec<usize> = (0..40_000).map(|_| stats.sample(&mut rng)).collect();
        let tens = draws.iter().filter(|&&d| d == 10).count() as f64 / draws.len() as f64;
        assert!((tens - 0.75).abs() < 0.01, "{tens}");
        assert!(draws.iter().all(|&d| d == 10 || d == 40));
        assert_eq!(stats.sample_at(&mut rng, 60.0) % 5, 0);
        assert!((stats.mean_at(60.0) - 8.75).abs() < 1e-12);
        assert_eq!(GapStatistics::default().sample(&mut rng), 0);
    }
}
