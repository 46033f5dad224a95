/*!
Outlier detection and replacement on a window of raw markers, by distance matrices (paper,
section 3.4, after Holden 2018). It sees the raw markers only: nothing here knows where the
clean markers are.

# Detection
1. **Typical distances.** For every marker pair, the *median* over the window's frames where
   both are visible of their distance, and the median absolute deviation from it (the pair's
   *spread*). The paper compares with the mean distance matrix; the median is used instead
   because an outlier shifts a pair by a large amount in a few frames, which drags a mean
   but not a median as long as fewer than half of the frames are corrupted (Holden's
   corruption shifts about 8% of the cells).
2. **Reference frame.** The frame whose distances are closest, in mean absolute difference
   over the pairs with a typical distance, to the typical ones; a pair the frame does not
   see counts as a disagreement of half the threshold, so complete frames are preferred.
   The reference frame's own outliers are found as in step 3 against the typical
   distances, and their pairs take the typical distance as reference; every other pair
   takes the reference frame's distance.
3. **Outliers.** In each frame, a pair *disagrees* when its distance differs from the
   reference by more than `threshold + pose_tolerance × spread`. Then, greedily, the marker
   in the most disagreeing pairs (ties: the larger mean relative disagreement over all its
   pairs) is an outlier and its pairs are dropped, until no pair disagrees.

The rule differs from a plain threshold in two ways, both measured on the synthetic walking
body of `tests/normalisation.rs` (41 markers, shifts of 300 to 600 mm in 5% of the cells).
*Any disagreeing pair counts*, removed greedily: a marker shifted by `s` changes its distance
to a partner by the projection of `s` on the pair's direction, whose median over partners
is only about `|s|/2`, so a rule on the median or the majority of a marker's pairs misses
most shifts below twice the threshold; the greedy removal keeps the clean partner of an
outlier from being blamed for their pair. Even so a shift barely above the threshold is
seen only when it points at a partner: recall is 0.59 for 300-400 mm shifts, 0.94 for
400-500 mm, 0.99 above. *The tolerance widens with the pair's spread*: pairs across joints
change length as the actor moves (foot to foot by the stride), and a fixed 300 mm flags
moving limbs (precision 0.66, recall 0.92 there); with three spreads, precision 0.997 and
recall 0.84 (two spreads: 0.989 and 0.853; five: 0.989 and 0.817). On a rigid body the
spread is zero and the rule is the paper's.

# Replacement (O2)
Each outlier and each missing marker is placed where its distances to the frame's clean
markers best match reference distances: Levenberg-Marquardt on
`Σ_j w_j (|x - p_j| - d_j)²`, `w_j = 1 / (1 cm² + spread_j²)`, reweighted by the Cauchy
weight of each residual (iteratively reweighted least squares).

- **Start.** The marker's position in the nearest frame where it is clean, carried into
  this frame by the rigid motion of its neighbours: a Kabsch fit weighted by nearness to the
  marker (neighbours beyond about 0.75 m, whose weight is below 1e-3, left out), trimmed
  of the neighbours it misses by more than 3 cm and then reweighted. The two nearest such
  frames are tried and the start that best agrees with the reference frame's distances
  wins (three cost a seventh more of a whole solve and did worse on the walking body: mean
  7.8 mm against 6.2; one saves an eighth of a solve's processor time but gives 8.7 mm).
- **Partners.** Only the neighbours that follow the carrying fit to within 3 cm. A partner
  with an undetected shift misses the fit by its whole shift, whereas its *distance* to the
  marker may change by anything from 0 to the shift; without this gate such partners bend
  the optimum by millimetres to centimetres.
- **Targets.** A pair of constant length (spread at most 3 mm) keeps the window's typical
  (median) length, which averages the noise over the frames and cannot carry an undetected
  shift of the reference frame; any other pair keeps the length it had in the source frame,
  whose pose is the nearest. With the reference frame's distances for every pair, as the
  paper describes, the pairs across joints pull the marker towards the reference pose: the
  median error on the walking body rose from 3.7 mm (the start alone) to 8 to 11 mm.

Measured (`tests/normalisation.rs`): on a rigid body without noise, replacement is exact
(max 0.001 mm over 2955 cells); with 1 mm jitter the optimisation brings the median error
from 1.6 mm (start alone) to 1.0 mm; on the walking body the median is 3.5 mm and the mean
6.2 mm, the start alone already as good (the lengths that change with the pose carry no
more information). A marker that is clean in no frame of the window stays missing.
*/

use crate::registration::{RigidFit, fit_rigid};
use mocap_core::Vec3;
use rayon::prelude::*;

/// The paper's outlier threshold: 300 mm, in metres.
pub const DEFAULT_THRESHOLD: f32 = 0.3;

/// What to do with the outliers of a window.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum OutlierStrategy {
    /// O0: nothing; the markers pass through (missing ones at zero).
    None,
    /// O1: detected outliers become missing (Holden's zero fill: the position is zeroed).
    MarkMissing,
    /// O2: outliers and missing markers are replaced by positions that agree with the
    /// reference distances (see the module documentation).
    Replace,
}

/// Settings of [`clean_window`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OutlierConfig {
    /// What to do with outliers.
    pub strategy: OutlierStrategy,
    /// How far (metres) a pair's distance may differ from the reference before the pair
    /// disagrees, for a pair of constant length.
    pub threshold: f32,
    /// How many spreads (median absolute deviations of the pair's distance over the window)
    /// are added to the threshold; 0 gives the paper's fixed threshold.
    pub pose_tolerance: f32,
    /// Levenberg-Marquardt iterations per replaced marker.
    pub iterations: usize,
}

impl Default for OutlierConfig {
    /// O2 at the paper's threshold, with three spreads of pose tolerance.
    fn default() -> Self {
        OutlierConfig {
            strategy: OutlierStrategy::Replace,
            threshold: DEFAULT_THRESHOLD,
            pose_tolerance: 3.0,
            iterations: 20,
        }
    }
}

/// A window after outlier handling.
///
/// All arrays are frame-major like the input: `frames * marker_count` entries.
#[derive(Clone, Debug, PartialEq)]
pub struct CleanedWindow {
    /// Marker positions in metres: replaced ones with their new positions, missing ones at
    /// zero.
    pub markers: Vec<Vec3>,
    /// Whether each position is usable: visible and not an outlier, or replaced.
    pub valid: Vec<bool>,
    /// Which visible markers were detected as outliers (all false for O0).
    pub outliers: Vec<bool>,
    /// Which positions were filled in by O2 (outliers and missing markers).
    pub filled: Vec<bool>,
    /// The reference frame, when outliers were looked for and the window had one.
    pub reference_frame: Option<usize>,
}

/// The spread below which (metres) all pairs weigh the same in the replacement: a
/// centimetre, above marker noise and skin sliding, so that noise alone does not decide.
const WEIGHT_FLOOR: f64 = 0.01;
/// Neighbourhood radius (metres) of the Kabsch fit that carries a marker between frames:
/// about a body segment.
const NEIGHBOURHOOD: f32 = 0.2;

/// Detects outliers in a window of raw markers and handles them by `config.strategy`.
///
/// # Shapes
/// `markers` and `valid` are frame-major: `frames * marker_count` entries, entry
/// `frame * marker_count + marker`; the positions of invalid entries are ignored.
///
/// # Panics
/// If the lengths differ or are not a whole number of frames.
pub fn clean_window(markers: &[Vec3], valid: &[bool], marker_count: usize, config: &OutlierConfig) -> CleanedWindow {
    assert_eq!(markers.len(), valid.len(), "markers and validity differ in length");
    assert!(marker_count > 0 && markers.len().is_multiple_of(marker_count), "not a whole number of frames");
    let cells = markers.len();
    let mut out = CleanedWindow {
        markers: markers.iter().zip(valid).map(|(&p, &v)| if v { p } else { Vec3::ZERO }).collect(),
        valid: valid.to_vec(),
        outliers: vec![false; cells],
        filled: vec![false; cells],
        reference_frame: None,
    };
    if config.strategy == OutlierStrategy::None {
        return out;
    }
    let Some(window) = Window::analyse(markers, valid, marker_count, config) else { return out };
    out.reference_frame = Some(window.reference);
    out.outliers = (0..window.frames).into_par_iter().flat_map_iter(|f| window.detect(f, &window.target)).collect();
    for i in 0..cells {
        if out.outliers[i] {
            out.valid[i] = false;
            out.markers[i] = Vec3::ZERO;
        }
    }
    if config.strategy == OutlierStrategy::Replace {
        let clean = out.valid.clone();
        let fills: Vec<(usize, Vec3)> =
            (0..window.frames).into_par_iter().flat_map_iter(|f| window.fill_frame(f, &clean)).collect();
        for (cell, p) in fills {
            out.markers[cell] = p;
            out.valid[cell] = true;
            out.filled[cell] = true;
        }
    }
    out
}

/// A window with its pair statistics and reference distances.
struct Window<'a> {
    markers: &'a [Vec3],
    valid: &'a [bool],
    m: usize,
    frames: usize,
    threshold: f32,
    pose_tolerance: f32,
    iterations: usize,
    /// Median absolute deviation of each pair's distance, `m * m`, symmetric.
    spread: Vec<f32>,
    /// Reference distance of each pair, `m * m`, symmetric; NaN where no frame sees it.
    target: Vec<f32>,
    /// Median of each pair's distance over the window, `m * m`, symmetric; NaN likewise.
    typical: Vec<f32>,
    reference: usize,
}

fn median(values: &mut [f32]) -> f32 {
    let mid = values.len() / 2;
    let (_, m, _) = values.select_nth_unstable_by(mid, f32::total_cmp);
    *m
}

impl<'a> Window<'a> {
    /// Pair statistics, reference frame and reference distances; `None` when no pair of
    /// markers is ever seen together.
    fn analyse(markers: &'a [Vec3], valid: &'a [bool], m: usize, config: &OutlierConfig) -> Option<Window<'a>> {
        let frames = markers.len() / m;
        let mut typical = vec![f32::NAN; m * m];
        let mut spread = vec![0.0f32; m * m];
        let mut buffer = Vec::with_capacity(frames);
        for i in 0..m {
            for j in i + 1..m {
                buffer.clear();
                buffer.extend(
                    (0..frames)
                        .filter(|&f| valid[f * m + i] && valid[f * m + j])
                        .map(|f| markers[f * m + i].distance(markers[f * m + j])),
                );
                if buffer.is_empty() {
                    continue;
                }
                let med = median(&mut buffer);
                buffer.iter_mut().for_each(|d| *d = (*d - med).abs());
                let mad = median(&mut buffer);
                (typical[i * m + j], typical[j * m + i]) = (med, med);
                (spread[i * m + j], spread[j * m + i]) = (mad, mad);
            }
        }
        let defined = typical.iter().filter(|d| d.is_finite()).count() / 2;
        if defined == 0 {
            return None;
        }

        let mut window = Window {
            markers,
            valid,
            m,
            frames,
            threshold: config.threshold,
            pose_tolerance: config.pose_tolerance,
            iterations: config.iterations,
            spread,
            target: Vec::new(),
            typical: Vec::new(),
            reference: 0,
        };
        let score = |f: usize| {
            let mut sum = 0.0f64;
            for i in 0..m {
                for j in (i + 1..m).filter(|&j| typical[i * m + j].is_finite()) {
                    sum += f64::from(match window.distance(f, i, j) {
                        Some(d) => (d - typical[i * m + j]).abs(),
                        None => 0.5 * config.threshold,
                    });
                }
            }
            sum
        };
        window.reference = (0..frames).map(|f| (f, score(f))).min_by(|a, b| a.1.total_cmp(&b.1)).map_or(0, |(f, _)| f);

        // The reference frame's own outliers would make every other frame disagree with
        // it: their pairs keep the typical distance.
        let r = window.reference;
        let reference_outliers = window.detect(r, &typical);
        let mut target = typical.clone();
        window.typical = typical;
        for i in 0..m {
            for j in (0..m).filter(|&j| j != i) {
                if let Some(d) = window.distance(r, i, j)
                    && !reference_outliers[i]
                    && !reference_outliers[j]
                {
                    target[i * m + j] = d;
                }
            }
        }
        window.target = target;
        Some(window)
    }

    /// Distance between two markers in one frame, when both are visible.
    fn distance(&self, f: usize, i: usize, j: usize) -> Option<f32> {
        let (a, b) = (f * self.m + i, f * self.m + j);
        (self.valid[a] && self.valid[b]).then(|| self.markers[a].distance(self.markers[b]))
    }

    /// The outliers of one frame against the reference distances `target` (`m * m`).
    fn detect(&self, f: usize, target: &[f32]) -> Vec<bool> {
        let m = self.m;
        // Disagreeing pairs with their relative disagreement; per marker, the sum and count
        // of relative disagreement over all its pairs (for ties).
        let mut disagreeing: Vec<(usize, usize, f32)> = Vec::new();
        let mut relative = vec![(0.0f32, 0u32); m];
        for i in 0..m {
            for j in i + 1..m {
                let t = target[i * m + j];
                let Some(d) = self.distance(f, i, j).filter(|_| t.is_finite()) else { continue };
                let ratio = (d - t).abs() / (self.threshold + self.pose_tolerance * self.spread[i * m + j]);
                for k in [i, j] {
                    relative[k].0 += ratio;
                    relative[k].1 += 1;
                }
                if ratio > 1.0 {
                    disagreeing.push((i, j, ratio));
                }
            }
        }
        let mean_relative = |k: usize| relative[k].0 / relative[k].1.max(1) as f32;
        let mut outliers = vec![false; m];
        let mut counts = vec![0u32; m];
        while !disagreeing.is_empty() {
            counts.iter_mut().for_each(|c| *c = 0);
            for &(i, j, _) in &disagreeing {
                counts[i] += 1;
                counts[j] += 1;
            }
            let worst = (0..m)
                .max_by(|&a, &b| counts[a].cmp(&counts[b]).then(mean_relative(a).total_cmp(&mean_relative(b))))
                .unwrap_or(0);
            outliers[worst] = true;
            disagreeing.retain(|&(i, j, _)| i != worst && j != worst);
        }
        outliers
    }

    /// Replacement positions for the unusable markers of one frame, as (cell, position).
    /// `clean` marks the usable cells of the whole window.
    fn fill_frame(&self, f: usize, clean: &[bool]) -> Vec<(usize, Vec3)> {
        let m = self.m;
        (0..m).filter(|&i| !clean[f * m + i]).filter_map(|i| self.fill(f, i, clean).map(|p| (f * m + i, p))).collect()
    }

    /// A position for marker `i` in frame `f`, if it is clean anywhere in the window.
    fn fill(&self, f: usize, i: usize, clean: &[bool]) -> Option<Vec3> {
        let m = self.m;
        let weight = |j: usize| 1.0 / (WEIGHT_FLOOR * WEIGHT_FLOOR + f64::from(self.spread[i * m + j]).powi(2));
        let references: Vec<(Vec3, f32, f64)> = (0..m)
            .filter(|&j| j != i && clean[f * m + j] && self.target[i * m + j].is_finite())
            .map(|j| (self.markers[f * m + j], self.target[i * m + j], weight(j)))
            .collect();
        // Candidates carried from the nearest frames where the marker is clean (the closest
        // poses); the one that best agrees with the reference distances wins, so that one
        // source frame with an undetected shift does not decide.
        let (start, followers) = (1..self.frames)
            .flat_map(|k| [f.checked_sub(k), Some(f + k)])
            .flatten()
            .filter(|&g| g < self.frames && clean[g * m + i])
            .filter_map(|g| self.carry(g, f, i, clean))
            .take(CANDIDATES)
            .map(|(x, followers)| (robust_cost(x, &references), x, followers))
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map(|(_, x, followers)| (x, followers))?;
        // Constant-length pairs keep the window's typical length (noise averaged over the
        // frames); the others, the length they had in the source frame's pose.
        let partners: Vec<(Vec3, f32, f64)> = followers
            .into_iter()
            .map(|(j, source_length)| {
                let typical = self.typical[i * m + j];
                let constant = typical.is_finite() && self.spread[i * m + j] <= CONSTANT_SPREAD;
                (self.markers[f * m + j], if constant { typical } else { source_length }, weight(j))
            })
            .collect();
        Some(refine(start, &partners, self.iterations))
    }

    /// Marker `i` of frame `g` carried into frame `f` by the rigid motion of its clean
    /// neighbours: a Kabsch fit weighted by nearness to the marker, reweighted twice to
    /// discount neighbours that do not follow it (undetected shifts, other segments). Also
    /// returns the neighbours that do follow it (within [`FOLLOW_GATE`]), each with its
    /// distance to the marker in frame `g`.
    fn carry(&self, g: usize, f: usize, i: usize, clean: &[bool]) -> Option<(Vec3, Vec<(usize, f32)>)> {
        let m = self.m;
        let at = |frame: usize, j: usize| self.markers[frame * m + j];
        let both: Vec<usize> = (0..m).filter(|&j| j != i && clean[f * m + j] && clean[g * m + j]).collect();
        if both.is_empty() {
            return None;
        }
        let source: Vec<Vec3> = both.iter().map(|&j| at(g, j)).collect();
        let dest: Vec<Vec3> = both.iter().map(|&j| at(f, j)).collect();
        let near: Vec<f32> = both
            .iter()
            .map(|&j| (-(at(g, j).distance_squared(at(g, i))) / (2.0 * NEIGHBOURHOOD * NEIGHBOURHOOD)).exp().max(1e-6))
            .collect();
        // Neighbours beyond about 0.75 m move the fit by less than a micrometre but cost as
        // much as near ones, and would use up the trims below: the fits leave them out
        // (when enough near ones remain), though they may still follow. The fits see only
        // the neighbours they weigh: the same sums in the same order (a zero weight adds
        // nothing), for a fraction of the work.
        let fitted: Vec<usize> = if near.iter().filter(|&&w| w >= NEGLIGIBLE_NEARNESS).count() >= 3 {
            (0..both.len()).filter(|&k| near[k] >= NEGLIGIBLE_NEARNESS).collect()
        } else {
            (0..both.len()).collect()
        };
        let fit_source: Vec<Vec3> = fitted.iter().map(|&k| source[k]).collect();
        let fit_dest: Vec<Vec3> = fitted.iter().map(|&k| dest[k]).collect();
        let fit_near: Vec<f32> = fitted.iter().map(|&k| near[k]).collect();
        let mut weights = fit_near.clone();
        let mut miss = vec![0.0f32; fitted.len()];
        let misses = |fit: &RigidFit, miss: &mut [f32]| {
            for ((m, &s), &d) in miss.iter_mut().zip(&fit_source).zip(&fit_dest) {
                *m = fit.transform.apply(s).distance(d);
            }
        };
        // A shifted neighbour close to the marker can drag the first fit far enough that
        // reweighting alone does not recover: first drop, one at a time, the neighbours that
        // miss by most (in weighted terms), then reweight.
        let mut fit = fit_rigid(&fit_source, &fit_dest, &weights);
        for _ in 0..TRIMS {
            misses(&fit, &mut miss);
            let worst = (0..fitted.len())
                .filter(|&k| weights[k] > 0.0 && miss[k] > FOLLOW_GATE)
                .max_by(|&a, &b| (fit_near[a] * miss[a]).total_cmp(&(fit_near[b] * miss[b])));
            let Some(worst) = worst else { break };
            weights[worst] = 0.0;
            fit = fit_rigid(&fit_source, &fit_dest, &weights);
        }
        let mut reweighted = vec![0.0f32; fitted.len()];
        for _ in 0..2 {
            misses(&fit, &mut miss);
            for ((r, &w), &m) in reweighted.iter_mut().zip(&weights).zip(&miss) {
                *r = w * cauchy(f64::from(m)) as f32;
            }
            fit = fit_rigid(&fit_source, &fit_dest, &reweighted);
        }
        let followers = (0..both.len())
            .filter(|&k| fit.transform.apply(source[k]).distance(dest[k]) < FOLLOW_GATE)
            .map(|k| (both[k], source[k].distance(at(g, i))))
            .collect();
        Some((fit.transform.apply(at(g, i)), followers))
    }
}

/// Residual scale (metres) of the robust weights: residuals well below it count fully,
/// those far above it (a shift, a limb that moved) hardly at all.
const ROBUST_SCALE: f64 = 0.02;
/// Nearness weight below which a neighbour is left out of the carrying fit.
const NEGLIGIBLE_NEARNESS: f32 = 1e-3;
/// How many neighbours the carrying fit may drop.
const TRIMS: usize = 4;
/// How many source frames the replacement compares.
const CANDIDATES: usize = 2;
/// A neighbour follows the carried marker when the carrying fit moves it to within this
/// (metres) of where it is: a shifted partner misses by its shift, whatever its direction.
const FOLLOW_GATE: f32 = 0.03;
/// A pair whose spread is at most this (metres, about marker noise) has a constant length.
const CONSTANT_SPREAD: f32 = 0.003;

/// The Cauchy weight of a residual: `1 / (1 + (r / c)²)`.
fn cauchy(r: f64) -> f64 {
    1.0 / (1.0 + (r / ROBUST_SCALE).powi(2))
}

fn residual(x: [f64; 3], p: Vec3, d: f32) -> f64 {
    let q = [f64::from(p.x), f64::from(p.y), f64::from(p.z)];
    ((x[0] - q[0]).powi(2) + (x[1] - q[1]).powi(2) + (x[2] - q[2]).powi(2)).sqrt() - f64::from(d)
}

/// The robust (Cauchy) disagreement of a position with the reference distances.
fn robust_cost(x: Vec3, partners: &[(Vec3, f32, f64)]) -> f64 {
    let x = [f64::from(x.x), f64::from(x.y), f64::from(x.z)];
    partners.iter().map(|&(p, d, w)| w * (1.0 + (residual(x, p, d) / ROBUST_SCALE).powi(2)).ln()).sum()
}

/// Robust trilateration: Levenberg-Marquardt rounds, each with the partners reweighted by the
/// Cauchy weight of their residual at the current position (iteratively reweighted least
/// squares), so that pairs whose length changed with the pose, or whose partner is an
/// undetected outlier, stop pulling.
fn refine(start: Vec3, partners: &[(Vec3, f32, f64)], iterations: usize) -> Vec3 {
    let mut x = start;
    for _ in 0..3 {
        let x64 = [f64::from(x.x), f64::from(x.y), f64::from(x.z)];
        let weighted: Vec<(Vec3, f32, f64)> =
            partners.iter().map(|&(p, d, w)| (p, d, w * cauchy(residual(x64, p, d)))).collect();
        x = levenberg_marquardt(x, &weighted, iterations);
    }
    x
}

/// Minimises `Σ w (|x - p| - d)²` over `x` from `start`, for partners `(p, d, w)`. With fewer
/// than three partners the problem is underdetermined and the damping keeps `x` near the
/// start.
fn levenberg_marquardt(start: Vec3, partners: &[(Vec3, f32, f64)], iterations: usize) -> Vec3 {
    let to64 = |v: Vec3| [f64::from(v.x), f64::from(v.y), f64::from(v.z)];
    let points: Vec<([f64; 3], f64, f64)> = partners.iter().map(|&(p, d, w)| (to64(p), f64::from(d), w)).collect();
    let cost = |x: &[f64; 3]| -> f64 {
        points
            .iter()
            .map(|(p, d, w)| {
                let r = ((x[0] - p[0]).powi(2) + (x[1] - p[1]).powi(2) + (x[2] - p[2]).powi(2)).sqrt() - d;
                w * r * r
            })
            .sum()
    };
    let mut x = to64(start);
    let mut current = cost(&x);
    let mut lambda = 1e-3;
    for _ in 0..iterations {
        let mut jtj = [[0.0f64; 3]; 3];
        let mut jtr = [0.0f64; 3];
        for (p, d, w) in &points {
            let diff = [x[0] - p[0], x[1] - p[1], x[2] - p[2]];
            let dist = (diff[0] * diff[0] + diff[1] * diff[1] + diff[2] * diff[2]).sqrt();
            if dist < 1e-9 {
                continue;
            }
            let g = diff.map(|c| c / dist);
            for r in 0..3 {
                jtr[r] += w * g[r] * (dist - d);
                for c in 0..3 {
                    jtj[r][c] += w * g[r] * g[c];
                }
            }
        }
        let trace = jtj[0][0] + jtj[1][1] + jtj[2][2];
        if trace <= 0.0 {
            break;
        }
        let mut improved = false;
        while lambda < 1e10 {
            let mut a = jtj;
            for k in 0..3 {
                // Marquardt's diagonal scaling, plus a sliver of the identity for the
                // directions no partner constrains.
                a[k][k] += lambda * (jtj[k][k] + 1e-9 * trace);
            }
            let Some(step) = solve3(&a, &jtr.map(|v| -v)) else { break };
            let candidate = [x[0] + step[0], x[1] + step[1], x[2] + step[2]];
            let c = cost(&candidate);
            if c < current {
                let moved = step.iter().map(|s| s * s).sum::<f64>().sqrt();
                (x, current) = (candidate, c);
                lambda = (lambda / 3.0).max(1e-12);
                // A step under a micrometre ends it: positions are kept as f32 metres.
                improved = moved > 1e-6;
                break;
            }
            lambda *= 4.0;
        }
        if !improved {
            break;
        }
    }
    Vec3::new(x[0] as f32, x[1] as f32, x[2] as f32)
}

/// Solves a 3x3 linear system by Cramer's rule; `None` when it is singular.
fn solve3(a: &[[f64; 3]; 3], b: &[f64; 3]) -> Option<[f64; 3]> {
    let det = |m: &[[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(a);
    if d.abs() < 1e-300 || !d.is_finite() {
        return None;
    }
    Some(std::array::from_fn(|k| {
        let mut m = *a;
        for r in 0..3 {
            m[r][k] = b[r];
        }
        det(&m) / d
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trilateration_recovers_a_point() {
        let truth = Vec3::new(0.1, 0.2, 0.3);
        let anchors = [Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::Z, Vec3::ONE];
        let partners: Vec<(Vec3, f32, f64)> = anchors.iter().map(|&p| (p, p.distance(truth), 1.0)).collect();
        let x = levenberg_marquardt(Vec3::new(0.3, 0.0, 0.5), &partners, 50);
        assert!(x.distance(truth) < 1e-5, "{x}");
    }

    #[test]
    fn single_shifted_marker_in_a_static_cloud_is_found_and_replaced() {
        let cloud: Vec<Vec3> =
            (0..10).map(|i| Vec3::new((i % 3) as f32 * 0.2, (i / 3) as f32 * 0.15, (i % 2) as f32 * 0.1)).collect();
        let frames = 8;
        let mut markers: Vec<Vec3> = (0..frames).flat_map(|_| cloud.iter().copied()).collect();
        let mut valid = vec![true; markers.len()];
        markers[3 * 10 + 4] += Vec3::new(0.5, 0.0, 0.0);
        valid[5 * 10 + 7] = false;
        let cleaned = clean_window(&markers, &valid, 10, &OutlierConfig::default());
        let flagged: Vec<usize> = (0..markers.len()).filter(|&c| cleaned.outliers[c]).collect();
        assert_eq!(flagged, vec![34]);
        assert!(cleaned.filled[34] && cleaned.filled[57] && cleaned.valid.iter().all(|&v| v));
        assert!(cleaned.markers[34].distance(cloud[4]) < 1e-4);
        assert!(cleaned.markers[57].distance(cloud[7]) < 1e-4);

        let marked = clean_window(
            &markers,
            &valid,
            10,
            &OutlierConfig { strategy: OutlierStrategy::MarkMissing, ..Default::default() },
        );
        assert!(
            marked.outliers[34]
                && !marked.valid[34]
                && marked.markers[34] == Vec3::ZERO
                && !marked.filled.iter().any(|&f| f)
        );
        let untouched = clean_window(
            &markers,
            &valid,
            10,
            &OutlierConfig { strategy: OutlierStrategy::None, ..Default::default() },
        );
        assert_eq!(untouched.markers[34], markers[34]);
        assert_eq!(untouched.reference_frame, None);
    }
}
