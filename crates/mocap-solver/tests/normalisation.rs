//! Normalisation on synthetic takes: outlier detection (precision and recall on injected
//! shifts), O2 replacement error, the Kabsch/Horn fit, and window registration R0/R1/R2.
//!
//! The takes are a small articulated body (41 markers on ten rigid segments: torso, head,
//! upper and lower arms and legs) walking at 60 fps with arms and legs swinging at 1 Hz, or
//! the same body moving rigidly. Everything is seeded, so the printed numbers are stable.

use mocap_core::{Quat, Vec3};
use mocap_solver::outliers::{OutlierConfig, OutlierStrategy, clean_window};
use mocap_solver::registration::{
    Degeneracy, FrameChoice, Normaliser, RELIABLE_THRESHOLD, ReferenceLayout, Registration, ReliabilityModel,
    RigidTransform, fit_rigid,
};

/// SplitMix64: a tiny deterministic generator, enough for test data.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    fn unit(&mut self) -> f32 {
        (self.next() >> 40) as f32 / (1u64 << 24) as f32
    }
    fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.unit()
    }
    fn gaussian(&mut self) -> f32 {
        let (u, v) = (self.unit().max(1e-7), self.unit());
        (-2.0 * u.ln()).sqrt() * (std::f32::consts::TAU * v).cos()
    }
    fn direction(&mut self) -> Vec3 {
        loop {
            let v = Vec3::new(self.gaussian(), self.gaussian(), self.gaussian());
            if v.length() > 1e-3 {
                return v.normalize();
            }
        }
    }
    fn rotation(&mut self) -> Quat {
        Quat::from_axis_angle(self.direction(), self.range(0.0, std::f32::consts::PI))
    }
}

const RATE: f32 = 60.0;
const WINDOW: usize = 64;

/// One rigid segment: parent, joint offset in the parent's frame, and its swing (amplitude
/// and phase, radians, about the body's lateral X axis) as a function of time.
struct Segment {
    parent: Option<usize>,
    offset: Vec3,
    swing: (f32, f32, f32),
}

/// The body: segments, and markers as (segment, position in the segment's frame).
struct Body {
    segments: Vec<Segment>,
    markers: Vec<(usize, Vec3)>,
}

impl Body {
    fn new(rng: &mut Rng) -> Body {
        let seg = |parent, offset, swing| Segment { parent, offset, swing };
        let segments = vec![
            seg(None, Vec3::ZERO, (0.0, 0.0, 0.0)),                   // 0 torso
            seg(Some(0), Vec3::new(0.0, 0.0, 0.6), (0.0, 0.15, 0.0)), // 1 head
            seg(Some(0), Vec3::new(0.2, 0.0, 0.5), (0.0, 0.5, 0.0)),  // 2 left upper arm
            seg(Some(2), Vec3::new(0.0, 0.0, -0.3), (0.3, 0.3, 0.5)), // 3 left forearm
            seg(Some(0), Vec3::new(-0.2, 0.0, 0.5), (0.0, 0.5, std::f32::consts::PI)), // 4 right upper arm
            seg(Some(4), Vec3::new(0.0, 0.0, -0.3), (0.3, 0.3, 0.5 + std::f32::consts::PI)), // 5 right forearm
            seg(Some(0), Vec3::new(0.1, 0.0, -0.05), (0.0, 0.4, std::f32::consts::PI)), // 6 left thigh
            seg(Some(6), Vec3::new(0.0, 0.0, -0.45), (-0.4, 0.4, 1.0 + std::f32::consts::PI)), // 7 left shank
            seg(Some(0), Vec3::new(-0.1, 0.0, -0.05), (0.0, 0.4, 0.0)), // 8 right thigh
            seg(Some(8), Vec3::new(0.0, 0.0, -0.45), (-0.4, 0.4, 1.0)), // 9 right shank
        ];
        // (segment, count, box centre, half extents): 10 + 3 + 2 * (3 + 4 + 3 + 4) = 41.
        let groups = [
            (0, 10, Vec3::new(0.0, 0.0, 0.3), Vec3::new(0.18, 0.12, 0.28)),
            (1, 3, Vec3::new(0.0, 0.0, 0.12), Vec3::new(0.09, 0.09, 0.08)),
            (2, 3, Vec3::new(0.0, 0.0, -0.15), Vec3::new(0.05, 0.05, 0.13)),
            (3, 4, Vec3::new(0.0, 0.0, -0.2), Vec3::new(0.05, 0.05, 0.18)),
            (4, 3, Vec3::new(0.0, 0.0, -0.15), Vec3::new(0.05, 0.05, 0.13)),
            (5, 4, Vec3::new(0.0, 0.0, -0.2), Vec3::new(0.05, 0.05, 0.18)),
            (6, 3, Vec3::new(0.0, 0.0, -0.22), Vec3::new(0.07, 0.07, 0.2)),
            (7, 4, Vec3::new(0.0, 0.0, -0.25), Vec3::new(0.06, 0.06, 0.2)),
            (8, 3, Vec3::new(0.0, 0.0, -0.22), Vec3::new(0.07, 0.07, 0.2)),
            (9, 4, Vec3::new(0.0, 0.0, -0.25), Vec3::new(0.06, 0.06, 0.2)),
        ];
        let mut markers = Vec::new();
        for (s, n, centre, half) in groups {
            for _ in 0..n {
                let u = Vec3::new(rng.range(-1.0, 1.0), rng.range(-1.0, 1.0), rng.range(-1.0, 1.0));
                markers.push((s, centre + u * half));
            }
        }
        Body { segments, markers }
    }

    /// Clean markers of a window starting at time `t0`, frame-major. `articulated` false
    /// freezes the joints, leaving a rigid body moving as the torso does.
    fn window(&self, t0: f32, articulated: bool) -> Vec<Vec3> {
        let omega = std::f32::consts::TAU;
        let mut out = Vec::with_capacity(WINDOW * self.markers.len());
        for f in 0..WINDOW {
            let t = t0 + f as f32 / RATE;
            // The torso walks along Y at 1.2 m/s, turns slowly, bobs and rolls a little.
            let root = RigidTransform {
                rotation: Quat::from_rotation_z(0.4 * t) * Quat::from_rotation_y(0.08 * (omega * t).sin()),
                translation: Vec3::new(0.3 * (0.5 * t).sin(), 1.2 * t, 1.0 + 0.03 * (2.0 * omega * t).sin()),
            };
            let mut world: Vec<RigidTransform> = Vec::with_capacity(self.segments.len());
            for s in &self.segments {
                let (bias, amplitude, phase) = s.swing;
                let angle = if articulated { bias + amplitude * (omega * t + phase).sin() } else { 0.0 };
                let local = Quat::from_rotation_x(angle);
                world.push(match s.parent {
                    None => RigidTransform { rotation: root.rotation * local, translation: root.translation },
                    Some(p) => {
                        RigidTransform { rotation: world[p].rotation * local, translation: world[p].apply(s.offset) }
                    }
                });
            }
            out.extend(self.markers.iter().map(|&(s, p)| world[s].apply(p)));
        }
        out
    }
}

/// A raw window: validity, raw positions, and which cells were shifted (with the shift).
struct Raw {
    markers: Vec<Vec3>,
    valid: Vec<bool>,
    shifted: Vec<Option<f32>>,
}

/// Occludes cells with probability `occlusion`, shifts visible ones with probability
/// `shift` by 0.3 to 0.6 m in a random direction, and adds Gaussian jitter of `noise` metres.
fn corrupt(clean: &[Vec3], rng: &mut Rng, occlusion: f32, shift: f32, noise: f32) -> Raw {
    let mut raw = Raw { markers: clean.to_vec(), valid: vec![true; clean.len()], shifted: vec![None; clean.len()] };
    for c in 0..clean.len() {
        if rng.unit() < occlusion {
            raw.valid[c] = false;
            raw.markers[c] = Vec3::ZERO;
            continue;
        }
        if rng.unit() < shift {
            let size = rng.range(0.3, 0.6);
            raw.markers[c] += rng.direction() * size;
            raw.shifted[c] = Some(size);
        }
        raw.markers[c] += Vec3::new(rng.gaussian(), rng.gaussian(), rng.gaussian()) * noise;
    }
    raw
}

#[derive(Default)]
struct Tally {
    true_positive: usize,
    false_positive: usize,
    false_negative: usize,
    /// Per 100 mm bucket of shift size (300-400, 400-500, 500-600 mm): found, injected.
    buckets: [(usize, usize); 3],
    /// Replacement errors (metres) of shifted cells and of occluded cells.
    outlier_errors: Vec<f32>,
    missing_errors: Vec<f32>,
    /// Cells O2 left unfilled.
    unfilled: usize,
}

impl Tally {
    fn add(&mut self, clean: &[Vec3], raw: &Raw, config: &OutlierConfig) {
        let cleaned = clean_window(&raw.markers, &raw.valid, clean.len() / WINDOW, config);
        for (c, truth) in clean.iter().enumerate() {
            let flagged = cleaned.outliers[c];
            match (raw.shifted[c], flagged) {
                (Some(_), true) => self.true_positive += 1,
                (None, true) => self.false_positive += 1,
                (Some(_), false) => self.false_negative += 1,
                (None, false) => {}
            }
            if let Some(size) = raw.shifted[c] {
                let b = (((size - 0.3) / 0.1) as usize).min(2);
                self.buckets[b].1 += 1;
                self.buckets[b].0 += usize::from(flagged);
            }
            if cleaned.filled[c] {
                let e = cleaned.markers[c].distance(*truth);
                if raw.valid[c] { self.outlier_errors.push(e) } else { self.missing_errors.push(e) }
            } else if !cleaned.valid[c] {
                self.unfilled += 1;
            }
        }
    }
    fn precision(&self) -> f32 {
        self.true_positive as f32 / (self.true_positive + self.false_positive).max(1) as f32
    }
    fn recall(&self) -> f32 {
        self.true_positive as f32 / (self.true_positive + self.false_negative).max(1) as f32
    }
}

/// Mean, median, 90th percentile and maximum of errors in metres, in millimetres.
fn summary_mm(errors: &[f32]) -> [f32; 4] {
    let mut e: Vec<f32> = errors.iter().map(|e| 1000.0 * e).collect();
    e.sort_by(f32::total_cmp);
    let q = |p: f32| e[((e.len() - 1) as f32 * p).round() as usize];
    [e.iter().sum::<f32>() / e.len() as f32, q(0.5), q(0.9), q(1.0)]
}

/// Runs `windows` corrupted windows of the body through `config` and tallies.
fn run(seed: u64, windows: usize, articulated: bool, noise: f32, config: &OutlierConfig) -> Tally {
    let mut rng = Rng(seed);
    let body = Body::new(&mut rng);
    let mut tally = Tally::default();
    for w in 0..windows {
        let clean = body.window(w as f32 * 0.37, articulated);
        let raw = corrupt(&clean, &mut rng, 0.05, 0.05, noise);
        tally.add(&clean, &raw, config);
    }
    tally
}

#[test]
fn detection_finds_injected_outliers_on_a_walking_body() {
    let tally = run(7, 24, true, 0.001, &OutlierConfig::default());
    let (p, r) = (tally.precision(), tally.recall());
    println!(
        "articulated, 1 mm jitter, threshold 300 mm: precision {p:.3}, recall {r:.3} \
         ({} found, {} false, {} missed)",
        tally.true_positive, tally.false_positive, tally.false_negative
    );
    for (b, (found, injected)) in tally.buckets.iter().enumerate() {
        println!(
            "  shifts {}-{} mm: recall {:.3} of {injected}",
            300 + 100 * b,
            400 + 100 * b,
            *found as f32 / *injected as f32
        );
    }
    // A shift changes a pair's length by its projection on the pair's direction, so a shift
    // barely above the threshold is only seen when it points at a partner: recall is near
    // one from 400 mm up, and about 0.6 between 300 and 400 mm.
    assert!(p > 0.95, "precision {p}");
    assert!(r > 0.8, "recall {r}");
    for (found, injected) in &tally.buckets[1..] {
        assert!(*found as f32 > 0.9 * *injected as f32);
    }

    // The paper's fixed threshold (no pose tolerance) blames moving limbs.
    let fixed = run(7, 24, true, 0.001, &OutlierConfig { pose_tolerance: 0.0, ..Default::default() });
    println!("  fixed threshold: precision {:.3}, recall {:.3}", fixed.precision(), fixed.recall());
    assert!(fixed.precision() < p);
}

#[test]
fn replacement_restores_markers_on_a_walking_body() {
    let refined = run(11, 24, true, 0.001, &OutlierConfig::default());
    // The starting point alone (the neighbours' rigid motion), to show what the distance
    // optimisation adds.
    let carried = run(11, 24, true, 0.001, &OutlierConfig { iterations: 0, ..Default::default() });
    for (name, t) in [("outliers", &refined.outlier_errors), ("missing", &refined.missing_errors)] {
        let [mean, median, p90, max] = summary_mm(t);
        println!(
            "articulated O2, {name} ({}): mean {mean:.1} mm, median {median:.1}, p90 {p90:.1}, max {max:.0}",
            t.len()
        );
    }
    let all = |t: &Tally| [t.outlier_errors.clone(), t.missing_errors.clone()].concat();
    let [mean, median, p90, max] = summary_mm(&all(&refined));
    let [c_mean, c_median, c_p90, c_max] = summary_mm(&all(&carried));
    println!("  all: mean {mean:.1} mm, median {median:.1}, p90 {p90:.1}, max {max:.0}; {} unfilled", refined.unfilled);
    println!("  start alone: mean {c_mean:.1} mm, median {c_median:.1}, p90 {c_p90:.1}, max {c_max:.0}");
    assert!(mean < 10.0 && median < 5.0, "mean {mean} median {median}");
    // On a moving body the start is already as good as the distances allow (the lengths
    // that change with the pose carry no more information): the optimisation must not hurt.
    assert!(mean <= c_mean + 0.5 && median <= c_median + 0.5);
    assert_eq!(refined.unfilled, 0);
}

#[test]
fn replacement_is_exact_on_a_rigid_body() {
    let tally = run(5, 12, false, 0.0, &OutlierConfig::default());
    let errors = [tally.outlier_errors.clone(), tally.missing_errors.clone()].concat();
    let [mean, median, p90, max] = summary_mm(&errors);
    println!(
        "rigid O2, no noise: precision {:.3}, recall {:.3}; replaced {} cells: mean {mean:.4} mm, median {median:.4}, \
         p90 {p90:.4}, max {max:.4}",
        tally.precision(),
        tally.recall(),
        errors.len()
    );
    assert!(tally.precision() > 0.99);
    // Exact up to f32 rounding of positions metres from the origin.
    assert!(max < 0.1, "max {max} mm");

    // With 1 mm jitter the distances to many partners average the noise that the carried
    // start inherits from one frame.
    let noisy = run(5, 12, false, 0.001, &OutlierConfig::default());
    let carried = run(5, 12, false, 0.001, &OutlierConfig { iterations: 0, ..Default::default() });
    let all = |t: &Tally| [t.outlier_errors.clone(), t.missing_errors.clone()].concat();
    let [mean, median, p90, max] = summary_mm(&all(&noisy));
    let [c_mean, c_median, ..] = summary_mm(&all(&carried));
    println!(
        "rigid O2, 1 mm jitter: mean {mean:.2} mm, median {median:.2}, p90 {p90:.2}, max {max:.1}; \
         start alone: mean {c_mean:.2}, median {c_median:.2}"
    );
    assert!(median < c_median && mean < 2.0);
}

#[test]
fn mark_missing_zeroes_outliers_and_fills_nothing() {
    let mut rng = Rng(3);
    let body = Body::new(&mut rng);
    let clean = body.window(0.0, true);
    let raw = corrupt(&clean, &mut rng, 0.05, 0.05, 0.001);
    let config = OutlierConfig { strategy: OutlierStrategy::MarkMissing, ..Default::default() };
    let cleaned = clean_window(&raw.markers, &raw.valid, body.markers.len(), &config);
    assert!(cleaned.filled.iter().all(|&f| !f));
    for c in 0..clean.len() {
        assert_eq!(cleaned.valid[c], raw.valid[c] && !cleaned.outliers[c]);
        if !cleaned.valid[c] {
            assert_eq!(cleaned.markers[c], Vec3::ZERO);
        }
    }
    assert!(cleaned.outliers.iter().any(|&o| o));
}

/// Geodesic angle in degrees, as `2 atan2(|v|, |w|)` of the relative rotation: glam's
/// `angle_between` goes through `acos` near 1 and cannot resolve below about 0.05° in f32.
fn rotation_error_deg(a: Quat, b: Quat) -> f32 {
    RigidTransform { rotation: a.inverse() * b, translation: Vec3::ZERO }.angle().to_degrees()
}

#[test]
fn kabsch_recovers_a_known_transform() {
    let mut rng = Rng(42);
    let (mut worst_clean, mut worst_noisy, mut worst_noisy_t) = (0.0f32, 0.0f32, 0.0f32);
    for _ in 0..200 {
        let source: Vec<Vec3> =
            (0..8).map(|_| Vec3::new(rng.range(-0.2, 0.2), rng.range(-0.15, 0.15), rng.range(-0.3, 0.3))).collect();
        let truth = RigidTransform {
            rotation: rng.rotation(),
            translation: Vec3::new(rng.range(-3.0, 3.0), rng.range(-3.0, 3.0), rng.range(0.0, 2.0)),
        };
        let target: Vec<Vec3> = source.iter().map(|&p| truth.apply(p)).collect();
        let fit = fit_rigid(&source, &target, &[1.0; 8]);
        assert_eq!(fit.degeneracy, Degeneracy::None);
        worst_clean = worst_clean.max(rotation_error_deg(fit.transform.rotation, truth.rotation));
        assert!((fit.transform.translation - truth.translation).length() < 1e-4);

        let noisy: Vec<Vec3> =
            target.iter().map(|&p| p + Vec3::new(rng.gaussian(), rng.gaussian(), rng.gaussian()) * 0.002).collect();
        let fit = fit_rigid(&source, &noisy, &[1.0; 8]);
        worst_noisy = worst_noisy.max(rotation_error_deg(fit.transform.rotation, truth.rotation));
        let centre = source.iter().sum::<Vec3>() / 8.0;
        worst_noisy_t = worst_noisy_t.max(fit.transform.apply(centre).distance(truth.apply(centre)));
    }
    println!(
        "Kabsch over 200 random transforms of 8 points: worst rotation error {worst_clean:.5}° noise-free; \
         with 2 mm noise {worst_noisy:.3}° and {:.2} mm at the centroid",
        1000.0 * worst_noisy_t
    );
    assert!(worst_clean < 0.01);
    assert!(worst_noisy < 2.0 && worst_noisy_t < 0.005);
}

#[test]
fn kabsch_weights_exclude_points_and_degenerate_sets_are_flagged() {
    let source = [Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::Z, Vec3::ONE];
    let truth = RigidTransform { rotation: Quat::from_rotation_x(1.0), translation: Vec3::new(0.5, 0.0, -1.0) };
    let mut target: Vec<Vec3> = source.iter().map(|&p| truth.apply(p)).collect();
    target[4] += Vec3::splat(10.0); // excluded by its zero weight
    let fit = fit_rigid(&source, &target, &[1.0, 1.0, 1.0, 1.0, 0.0]);
    assert!(rotation_error_deg(fit.transform.rotation, truth.rotation) < 1e-3 && fit.rms < 1e-5);

    // Collinear: flagged, and the line is still mapped onto the line.
    let line = [Vec3::ZERO, Vec3::X * 0.5, Vec3::X];
    let moved: Vec<Vec3> = line.iter().map(|&p| truth.apply(p)).collect();
    let fit = fit_rigid(&line, &moved, &[1.0; 3]);
    assert_eq!(fit.degeneracy, Degeneracy::Collinear);
    assert!(fit.rms < 1e-5);
    // A single point: translation only.
    let fit = fit_rigid(&[Vec3::X], &[Vec3::Y], &[1.0]);
    assert_eq!(fit.degeneracy, Degeneracy::Coincident);
    assert_eq!(fit.transform.rotation, Quat::IDENTITY);
    assert!((fit.transform.apply(Vec3::X) - Vec3::Y).length() < 1e-6);
    // Nothing: identity.
    assert_eq!(fit_rigid(&[Vec3::X], &[Vec3::Y], &[0.0]).degeneracy, Degeneracy::Empty);
    // A mirror image cannot be matched by a rotation: a proper rotation comes back anyway.
    let mirrored: Vec<Vec3> = source[..4].iter().map(|&p| Vec3::new(-p.x, p.y, p.z)).collect();
    let fit = fit_rigid(&source[..4], &mirrored, &[1.0; 4]);
    assert!((fit.transform.rotation.length() - 1.0).abs() < 1e-5 && fit.rms > 0.1);
}

/// Reference markers 0..4 of a 5-marker set; marker 4 carries the reliability the mock
/// model reports (its x coordinate), which a real F_MR would infer from the pose.
struct FlagModel;

impl ReliabilityModel for FlagModel {
    fn reliabilities(&self, markers: &[Vec3], _valid: &[bool], marker_count: usize) -> Vec<f32> {
        markers.chunks(marker_count).flat_map(|frame| [frame[4].x; 4]).collect()
    }
}

fn layout() -> ReferenceLayout {
    let rest =
        vec![Vec3::new(0.1, 0.0, 1.0), Vec3::new(-0.1, 0.0, 1.0), Vec3::new(0.0, 0.1, 1.2), Vec3::new(0.0, -0.1, 1.3)];
    ReferenceLayout { markers: vec![0, 1, 2, 3], rest }
}

/// A window whose frame f holds the rest layout moved by `pose(angles[f])`, with the mock
/// reliability `reliability[f]` in marker 4.
fn reference_window(angles: &[f32], reliability: &[f32]) -> Vec<Vec3> {
    let rest = layout().rest;
    angles
        .iter()
        .zip(reliability)
        .flat_map(|(&a, &r)| {
            let pose = pose(a);
            rest.iter().map(move |&p| pose.apply(p)).chain([Vec3::new(r, 0.0, 0.0)])
        })
        .collect()
}

fn pose(angle: f32) -> RigidTransform {
    RigidTransform { rotation: Quat::from_rotation_z(angle), translation: Vec3::new(2.0, -1.0, 0.0) }
}

#[test]
fn registration_strategies_pick_their_frames() {
    let markers = reference_window(&[0.1, 0.4, 0.2, 0.3], &[0.5, 0.9, 0.95, 0.85]);
    let valid = vec![true; markers.len()];

    let r0 = Normaliser::new(layout(), Registration::None).normalise(&markers, &valid, 5);
    assert_eq!((r0.transform, r0.choice), (RigidTransform::IDENTITY, FrameChoice::Identity));
    assert_eq!(r0.markers, markers);

    let r1 = Normaliser::new(layout(), Registration::FirstFrame).normalise(&markers, &valid, 5);
    assert_eq!(r1.choice, FrameChoice::Frame(0));
    for (k, rest) in layout().rest.iter().enumerate() {
        assert!(r1.markers[k].distance(*rest) < 1e-5);
    }
    assert!(r1.transform.angle() - 0.1 < 1e-4);

    // R2: frame 0 has the smallest rotation but is unreliable; of the reliable ones, frame 2.
    let mut r2 = Normaliser::new(layout(), Registration::Reliable { model: &FlagModel, threshold: RELIABLE_THRESHOLD });
    let first = r2.normalise(&markers, &valid, 5);
    assert_eq!(first.choice, FrameChoice::Frame(2));
    assert!((first.transform.angle() - 0.2).abs() < 1e-4);
    // The next window has no reliable frame: the previous window's transform is reused.
    let bad = reference_window(&[0.0, 0.5], &[0.3, 0.7]);
    let second = r2.normalise(&bad, &vec![true; bad.len()], 5);
    assert_eq!(second.choice, FrameChoice::Previous);
    assert_eq!(second.transform, first.transform);
    // Without a previous window, the least unreliable frame stands in.
    r2.reset();
    assert_eq!(r2.normalise(&bad, &vec![true; bad.len()], 5).choice, FrameChoice::Frame(1));

    // Outputs go back to global coordinates with the inverse.
    let mut points = first.markers[..4].to_vec();
    first.points_to_global(&mut points);
    for (k, p) in points.iter().enumerate() {
        assert!(p.distance(markers[k]) < 1e-5);
    }
    let mut rotations = vec![first.transform.rotation];
    first.rotations_to_global(&mut rotations);
    assert!(rotation_error_deg(rotations[0], Quat::IDENTITY) < 1e-2);
}

#[test]
fn registration_skips_ill_posed_frames_and_zero_fills_invalid_markers() {
    let markers = reference_window(&[0.1, 0.3], &[1.0, 1.0]);
    let mut valid = vec![true; markers.len()];
    valid[0] = false;
    valid[1] = false; // frame 0 keeps two reference markers: ill posed
    let mut r1 = Normaliser::new(layout(), Registration::FirstFrame);
    let w = r1.normalise(&markers, &valid, 5);
    assert_eq!(w.choice, FrameChoice::Frame(1));
    assert_eq!(w.markers[0], Vec3::ZERO);

    let mut blind = vec![true; markers.len()];
    for f in 0..2 {
        blind[f * 5..f * 5 + 3].iter_mut().for_each(|v| *v = false);
    }
    let mut fresh = Normaliser::new(layout(), Registration::FirstFrame);
    assert_eq!(fresh.normalise(&markers, &blind, 5).choice, FrameChoice::Unregistered);
    assert_eq!(r1.normalise(&markers, &blind, 5).choice, FrameChoice::Previous);
}

#[test]
fn cleaning_before_registration_protects_r1_from_a_shifted_reference() {
    // The torso's markers serve as references; in the first frame one is shifted 0.5 m.
    let mut rng = Rng(9);
    let body = Body::new(&mut rng);
    let m = body.markers.len();
    let clean = body.window(0.0, true);
    let refs: Vec<usize> = (0..8).collect();
    let rest: Vec<Vec3> = refs.iter().map(|&k| body.markers[k].1).collect();
    let mut raw = clean.clone();
    raw[2] += Vec3::new(0.0, 0.5, 0.0);
    let valid = vec![true; raw.len()];

    let layout = ReferenceLayout { markers: refs, rest };
    let truth = fit_rigid(&clean[..8], &layout.rest, &[1.0; 8]).transform;
    let naive = Normaliser::new(layout.clone(), Registration::FirstFrame).normalise(&raw, &valid, m);
    let cleaned = clean_window(&raw, &valid, m, &OutlierConfig::default());
    assert!(cleaned.outliers[2]);
    let robust = Normaliser::new(layout, Registration::FirstFrame).normalise(&cleaned.markers, &cleaned.valid, m);
    let (e_naive, e_robust) = (
        rotation_error_deg(naive.transform.rotation, truth.rotation),
        rotation_error_deg(robust.transform.rotation, truth.rotation),
    );
    println!("R1 rotation error with a 0.5 m shifted reference: raw {e_naive:.2}°, after O2 {e_robust:.3}°");
    assert!(e_robust < 0.1 && e_naive > 5.0);
}
