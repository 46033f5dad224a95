//! Corruption statistics against their parameters, determinism, gap statistics of the real
//! takes (and the shipped asset made from them), and the training-shard format.

use mocap_core::{MarkerTake, Quat, Vec3};
use mocap_synth::corruption::{
    CleanMarkers, Corrupted, CorruptionConfig, Corruptor, Events, ReferenceOverrides, kind, neighbours_from_rest,
};
use mocap_synth::gaps::GapStatistics;
use mocap_synth::shard::{NO_JOINT, ShardError, ShardMeta, ShardReader, ShardWriter, Split, TakeRecord};
use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};

#[path = "support/gaps.rs"]
mod gaps;
#[path = "support/takes.rs"]
mod takes;
use gaps::{measure_shared, shared_c3d};
use takes::{Fixture, MARKERS, RATE, clean_take, rest_pose};

/// E[min(|Z|, 2)] and E[min(|Z|, 2)^2] for Z ~ N(0, 1), from φ(0) = 0.3989422804,
/// φ(2) = 0.0539909665, Φ(2) = 0.9772498681:
/// E[Y] = 2(φ(0) − φ(2)) + 4(1 − Φ(2)), E[Y²] = (2Φ(2) − 1) − 4φ(2) + 8(1 − Φ(2)).
const E_Y: f64 = 0.780_903_155_4;
const E_Y2: f64 = 0.920_536_925_4;

fn close(measured: f64, expected: f64, relative: f64, what: &str) {
    let err = (measured - expected).abs() / expected;
    assert!(err <= relative, "{what}: measured {measured:.6}, expected {expected:.6} ({:.2}% off)", 100.0 * err);
    eprintln!("{what}: measured {measured:.6}, expected {expected:.6} ({:.2}% off)", 100.0 * err);
}

#[test]
fn holden_occlusion_and_shift_match_their_parameters() {
    let frames = 30_000;
    let fx = Fixture::new(frames);
    let config = CorruptionConfig::holden();
    let out = fx.corrupt(config.clone(), 1);
    let non_ref: Vec<usize> = (0..MARKERS).filter(|i| !fx.reference.contains(i)).collect();
    let cells = frames * MARKERS;

    // Occlusion: E[p_o] = σ_o E[Y]; the count per frame has the variance of a binomial
    // mixed over p_o, which tells per-frame draws from independent per-cell ones.
    let occluded = out.kind.iter().filter(|&&k| k == kind::OCCLUDED).count();
    let sigma_o = config.sigma_o as f64;
    close(occluded as f64 / cells as f64, sigma_o * E_Y, 0.03, "occlusion rate");
    let per_frame: Vec<f64> =
        out.kind.chunks(MARKERS).map(|f| f.iter().filter(|&&k| k == kind::OCCLUDED).count() as f64).collect();
    let mean = per_frame.iter().sum::<f64>() / frames as f64;
    let var = per_frame.iter().map(|c| (c - mean).powi(2)).sum::<f64>() / frames as f64;
    let (ep, ep2) = (sigma_o * E_Y, sigma_o * sigma_o * E_Y2);
    let m = MARKERS as f64;
    close(var, m * (ep - ep2) + m * m * (ep2 - ep * ep), 0.08, "per-frame occlusion count variance");
    assert!(out.valid.iter().zip(&out.kind).all(|(&v, &k)| v == (k & kind::MISSING == 0)));
    assert!(out.positions.iter().zip(&out.valid).all(|(p, &v)| v || *p == Vec3::ZERO));

    // Shift: the same share among visible cells (α_s is independent of α_o), each axis
    // uniform on [-σ_i, σ_i]: mean |d| = σ_i / 2, mean d² = σ_i² / 3.
    let visible = out.valid.iter().filter(|&&v| v).count();
    let shifted: Vec<Vec3> =
        (0..cells).filter(|&c| out.kind[c] == kind::SHIFTED).map(|c| out.positions[c] - fx.clean[c]).collect();
    close(shifted.len() as f64 / visible as f64, config.sigma_s as f64 * E_Y, 0.03, "shift rate");
    let axes: Vec<f64> = shifted.iter().flat_map(|d| d.to_array()).map(|a| a as f64).collect();
    let s = config.sigma_i as f64;
    assert!(axes.iter().all(|a| a.abs() <= s + 1e-5));
    close(axes.iter().map(|a| a.abs()).sum::<f64>() / axes.len() as f64, s / 2.0, 0.02, "mean |shift| per axis");
    close(axes.iter().map(|a| a * a).sum::<f64>() / axes.len() as f64, s * s / 3.0, 0.02, "mean shift² per axis");
    for decile in 1..10 {
        let edge = -s + 2.0 * s * decile as f64 / 10.0;
        let below = axes.iter().filter(|&&a| a < edge).count() as f64 / axes.len() as f64;
        assert!((below - decile as f64 / 10.0).abs() < 0.01, "shift CDF at {edge}: {below}");
    }
    // Everything else is untouched.
    for c in (0..cells).filter(|&c| out.kind[c] == kind::CLEAN) {
        assert_eq!(out.positions[c], fx.clean[c]);
    }
    assert!(out.ghosts.is_empty());
    assert!(non_ref.iter().all(|&i| out.kind.iter().skip(i).step_by(MARKERS).any(|&k| k != kind::CLEAN)));
}

#[test]
fn reference_overrides_apply_to_reference_markers_only() {
    let frames = 20_000;
    let fx = Fixture::new(frames);
    let rate = |out: &Corrupted, markers: &[usize], bit: u8| {
        let n = markers.iter().map(|&i| out.kind.iter().skip(i).step_by(MARKERS).filter(|&&k| k & bit != 0).count());
        n.sum::<usize>() as f64 / (markers.len() * frames) as f64
    };
    let others: Vec<usize> = (0..MARKERS).filter(|i| !fx.reference.contains(i)).collect();

    // Section 4.4.1 / the released code: reference markers uncorrupted.
    let untouched = ReferenceOverrides {
        sigma_o: Some(0.0),
        sigma_s: Some(0.0),
        jitter: Some(0.0),
        gap_occupancy: Some(0.0),
        swap_rate: Some(0.0),
        duplicate_rate: Some(0.0),
        ..ReferenceOverrides::default()
    };
    let out = fx.corrupt(CorruptionConfig { reference: untouched, ..CorruptionConfig::default() }, 2);
    for f in 0..frames {
        for &r in &fx.reference {
            let c = f * MARKERS + r;
            assert_eq!((out.kind[c], out.positions[c]), (kind::CLEAN, fx.clean[c]), "reference cell {c}");
        }
    }
    assert!(rate(&out, &others, kind::OCCLUDED) > 0.05);
    assert!(rate(&out, &others, kind::SWAPPED) > 0.0);

    // Fig. 11(a): σ_s = 0.25 on the reference markers, 0.1 elsewhere.
    let reference = ReferenceOverrides { sigma_s: Some(0.25), ..ReferenceOverrides::default() };
    let out = fx.corrupt(CorruptionConfig { reference, ..CorruptionConfig::holden() }, 3);
    let visible = 1.0 - 0.1 * E_Y;
    close(rate(&out, &fx.reference, kind::SHIFTED) / visible, 0.25 * E_Y, 0.05, "reference shift rate");
    close(rate(&out, &others, kind::SHIFTED) / visible, 0.1 * E_Y, 0.03, "non-reference shift rate");
    close(rate(&out, &fx.reference, kind::OCCLUDED), 0.1 * E_Y, 0.05, "reference occlusion rate");
}

#[test]
fn gaps_follow_the_measured_lengths_and_occupancy() {
    let stats = GapStatistics::default_measured();
    let frames = 100_000;
    let markers = 12;
    let clean = clean_take(frames, markers);
    let neighbours = vec![Vec::new(); markers];
    let input = CleanMarkers {
        positions: &clean,
        marker_count: markers,
        frame_rate: stats.frame_rate,
        reference: &[],
        neighbours: &neighbours,
    };
    let mut config = CorruptionConfig { sigma_o: 0.0, sigma_s: 0.0, ..CorruptionConfig::holden() };
    config.gaps.enabled = true;
    config.gaps.occupancy = 0.05;
    config.gaps.long_share = 0.0;
    let out = Corruptor::new(config.clone()).unwrap().corrupt(&input, &mut ChaCha8Rng::seed_from_u64(4)).unwrap();
    let gap_cells = out.kind.iter().filter(|&&k| k == kind::GAP).count();
    assert_eq!(gap_cells, out.valid.iter().filter(|&&v| !v).count());
    close(gap_cells as f64 / out.kind.len() as f64, 0.05, 0.05, "gap occupancy");

    let mut take = MarkerTake::new(stats.frame_rate, (0..markers).map(|i| format!("M{i}")).collect(), frames);
    take.valid = out.valid.clone();
    let made = GapStatistics::measure(&[&take]);
    let (want, got) = (stats.interior_summary(), made.interior_summary());
    close(got.mean, want.mean, 0.05, "mean gap length");
    assert_eq!(got.median, want.median, "median gap length");
    // Share of gaps at or below each measured length: within 1 point everywhere.
    let cdf = |h: &[(u32, u64)], len: u32| {
        let total: u64 = h.iter().map(|&(_, c)| c).sum();
        h.iter().filter(|&&(l, _)| l <= len).map(|&(_, c)| c).sum::<u64>() as f64 / total as f64
    };
    for &(len, _) in &stats.interior {
        let (a, b) = (cdf(&made.interior, len), cdf(&stats.interior, len));
        assert!((a - b).abs() < 0.01, "P(gap <= {len}): made {a:.4}, measured {b:.4}");
    }

    // The long tail: log-uniform between its bounds, at the share asked for.
    config.gaps.long_share = 0.3;
    let out = Corruptor::new(config.clone()).unwrap().corrupt(&input, &mut ChaCha8Rng::seed_from_u64(5)).unwrap();
    take.valid = out.valid.clone();
    let made = GapStatistics::measure(&[&take]);
    let long_min = (config.gaps.long_min_s as f64 * stats.frame_rate).round() as u32;
    let long = made.interior.iter().filter(|&&(l, _)| l >= long_min).map(|&(_, c)| c).sum::<u64>();
    let total = made.interior.iter().map(|&(_, c)| c).sum::<u64>();
    close(long as f64 / total as f64, 0.3, 0.1, "long-gap share");
    close(
        out.kind.iter().filter(|&&k| k == kind::GAP).count() as f64 / out.kind.len() as f64,
        0.05,
        0.1,
        "occupancy with long gaps",
    );
    assert!(made.interior.last().unwrap().0 <= (config.gaps.long_max_s as f64 * stats.frame_rate).round() as u32);
}

#[test]
fn swaps_exchange_neighbours_only() {
    let frames = 20_000;
    let fx = Fixture::new(frames);
    let config = CorruptionConfig {
        sigma_o: 0.0,
        sigma_s: 0.0,
        swaps: Events { rate: 0.2, min_s: 0.05, max_s: 0.5 },
        ..CorruptionConfig::holden()
    };
    let out = fx.corrupt(config, 6);
    let mut swapped = 0;
    for f in 0..frames {
        for a in 0..MARKERS {
            let c = f * MARKERS + a;
            if out.kind[c] == kind::CLEAN {
                assert_eq!(out.positions[c], fx.clean[c]);
                continue;
            }
            assert_eq!(out.kind[c], kind::SWAPPED);
            swapped += 1;
            let b =
                (0..MARKERS).find(|&b| fx.clean[f * MARKERS + b] == out.positions[c]).expect("another marker's point");
            assert!(fx.neighbours[a].contains(&b) || fx.neighbours[b].contains(&a), "{a} holds {b}, not a neighbour");
            assert_eq!(out.positions[f * MARKERS + b], fx.clean[c], "the swap is mutual");
        }
    }
    // About rate × mean span per marker, times two markers per swap, less the dropped overlaps.
    let share = swapped as f64 / out.kind.len() as f64;
    assert!(share > 0.02 && share < 0.1, "swapped share {share}");
}

#[test]
fn jitter_duplicates_and_strays() {
    let frames = 20_000;
    let fx = Fixture::new(frames);
    let config = CorruptionConfig {
        sigma_o: 0.0,
        sigma_s: 0.0,
        jitter: 0.0015,
        duplicates: Events { rate: 0.05, min_s: 0.02, max_s: 0.5 },
        strays: Events { rate: 2.0, min_s: 0.02, max_s: 1.0 },
        ..CorruptionConfig::holden()
    };
    let out = fx.corrupt(config.clone(), 8);
    let jitter: Vec<f64> = (0..out.kind.len())
        .filter(|&c| out.kind[c] == kind::JITTER)
        .flat_map(|c| (out.positions[c] - fx.clean[c]).to_array())
        .map(|a| a as f64)
        .collect();
    let sd = (jitter.iter().map(|a| a * a).sum::<f64>() / jitter.len() as f64).sqrt();
    close(sd, config.jitter as f64, 0.02, "jitter standard deviation");
    assert_eq!(out.summary().jitter_only + out.summary().ghost_labels, out.kind.len());

    // A labelled duplicate sits about duplicate_offset away per axis; its marker's own
    // point is then a ghost in the same frame.
    let labelled: Vec<usize> = (0..out.kind.len()).filter(|&c| out.kind[c] & kind::GHOST != 0).collect();
    assert!(!labelled.is_empty());
    let d: Vec<f64> =
        labelled.iter().flat_map(|&c| (out.positions[c] - fx.clean[c]).to_array()).map(|a| a as f64).collect();
    let sd = (d.iter().map(|a| a * a).sum::<f64>() / d.len() as f64).sqrt();
    assert!((sd - 0.01).abs() < 0.004, "duplicate offset sd {sd}");
    assert!(out.ghosts.windows(2).all(|w| w[0].frame <= w[1].frame));
    // Every ghost is near some marker of its frame: a duplicate or a stray within the radius.
    for g in &out.ghosts {
        let f = g.frame as usize;
        let near = (0..MARKERS).map(|i| fx.clean[f * MARKERS + i].distance(g.position)).fold(f32::MAX, f32::min);
        assert!(near <= config.stray_radius + 0.01, "ghost {near} m from the body");
    }
    let take = out.to_take(&(0..MARKERS).map(|i| format!("S:M{i}")).collect::<Vec<_>>(), RATE);
    assert!(take.marker_count() > MARKERS && take.labels[MARKERS] == "*0");
    assert_eq!(take.valid.iter().filter(|&&v| v).count(), out.kind.len() + out.ghosts.len());
}

#[test]
fn same_seed_same_output_whatever_the_threads() {
    let fx = Fixture::new(3_000);
    let config = CorruptionConfig::default();
    let run = |threads: usize, seed: u64| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| fx.corrupt(config.clone(), seed))
    };
    let one = run(1, 9);
    assert_eq!(one, run(1, 9));
    assert_eq!(one, run(3, 9));
    assert_eq!(one, run(8, 9));
    assert_ne!(one.positions, run(1, 10).positions);
    let s = one.summary();
    assert!(s.occluded > 0 && s.gap > 0 && s.shifted > 0 && s.swapped > 0 && s.ghosts > 0, "{s:?}");
}

#[test]
fn bad_input_and_config_are_errors() {
    let fx = Fixture::new(10);
    let corruptor = Corruptor::new(CorruptionConfig::default()).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut input = fx.input();
    input.positions = &fx.clean[..fx.clean.len() - 1];
    assert!(corruptor.corrupt(&input, &mut rng).is_err());
    let bad_neighbours = vec![vec![0]; MARKERS];
    let input = CleanMarkers { neighbours: &bad_neighbours, ..fx.input() };
    assert!(corruptor.corrupt(&input, &mut rng).is_err());
    let input = CleanMarkers { reference: &[MARKERS], ..fx.input() };
    assert!(corruptor.corrupt(&input, &mut rng).is_err());
    assert!(Corruptor::new(CorruptionConfig { sigma_o: 0.6, ..CorruptionConfig::default() }).is_err());
    assert!(Corruptor::new(CorruptionConfig { jitter: f32::NAN, ..CorruptionConfig::default() }).is_err());
    let empty = GapStatistics::default();
    assert!(Corruptor::with_gap_statistics(CorruptionConfig::default(), empty.clone()).is_err());
    assert!(Corruptor::with_gap_statistics(CorruptionConfig::holden(), empty).is_ok());
}

#[test]
fn config_round_trips_and_defaults_missing_fields() {
    let config = CorruptionConfig::default();
    let json = serde_json::to_string(&config).unwrap();
    assert_eq!(serde_json::from_str::<CorruptionConfig>(&json).unwrap(), config);
    let partial: CorruptionConfig =
        serde_json::from_str(r#"{"sigma_s": 0.2, "reference": {"sigma_s": 0.05}}"#).unwrap();
    assert_eq!(partial.sigma_s, 0.2);
    assert_eq!(partial.reference.sigma_s, Some(0.05));
    assert_eq!(partial.sigma_i, 0.3);
    assert_eq!(partial.gaps, config.gaps);
}

// ---------------------------------------------------------------- gap statistics

#[test]
fn shipped_gap_statistics_match_the_real_takes() {
    let shipped = GapStatistics::default_measured();
    assert!(shipped.frame_rate == 120.0 && !shipped.interior.is_empty());
    let s = shipped.interior_summary();
    eprintln!(
        "interior gaps: {s:?}; edge gaps: {:?}; occlusion rate {:.4}",
        shipped.edge_summary(),
        shipped.occlusion_rate()
    );
    let Some(dir) = shared_c3d() else { return };
    let measured = measure_shared(&dir);
    assert_eq!(measured.takes, shipped.takes);
    assert_eq!(measured.interior, shipped.interior);
    assert_eq!(measured.edge, shipped.edge);
    assert_eq!(measured.description, shipped.description);
}

// ---------------------------------------------------------------- shards

const JOINTS: usize = 24;

fn meta(markers: usize, joints: usize) -> ShardMeta {
    ShardMeta {
        marker_names: (0..markers).map(|i| format!("M{i}")).collect(),
        marker_body_parts: (0..markers).map(|i| (i % 7) as u8).collect(),
        reference_markers: vec![0, 1, 2, 3],
        joint_names: (0..joints).map(|i| format!("joint_{i}")).collect(),
        joint_parents: (0..joints).map(|i| i.checked_sub(1)).collect(),
        joint_body_parts: (0..joints).map(|i| (i % 7) as u8).collect(),
    }
}

fn record(markers: usize, joints: usize, frames: usize, seed: u64) -> TakeRecord {
    let clean = clean_take(frames, markers);
    let neighbours = neighbours_from_rest(&rest_pose(markers), 3);
    let input = CleanMarkers {
        positions: &clean,
        marker_count: markers,
        frame_rate: RATE,
        reference: &[0, 1, 2, 3],
        neighbours: &neighbours,
    };
    let corruptor = Corruptor::new(CorruptionConfig::default()).unwrap();
    let out = corruptor.corrupt(&input, &mut ChaCha8Rng::seed_from_u64(seed)).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut v = || Vec3::new(rng.random(), rng.random(), rng.random());
    TakeRecord {
        name: format!("take {seed} ü"),
        frame_rate: RATE as f32,
        subject: seed as u32,
        suit: 2,
        motion: 77,
        split: [Split::Train, Split::Validation, Split::Test][seed as usize % 3],
        mirrored: seed % 2 == 1,
        marker_joints: (0..markers)
            .map(|i| [(i % joints) as u8, ((i + 1) % joints) as u8, NO_JOINT, NO_JOINT])
            .collect(),
        marker_weights: (0..markers).map(|_| [0.75, 0.25, 0.0, 0.0]).collect(),
        marker_offsets: (0..markers).map(|_| [v(), v(), Vec3::ZERO, Vec3::ZERO]).collect(),
        skeleton_offsets: (0..joints).map(|_| v()).collect(),
        rotations: (0..frames * joints).map(|i| Quat::from_rotation_z(i as f32 * 0.01)).collect(),
        root_translation: (0..frames).map(|_| v()).collect(),
        raw: out.positions,
        valid: out.valid,
        kind: out.kind,
        ghosts: out.ghosts,
        clean,
    }
}

fn shard_bytes(meta: &ShardMeta, takes: &[TakeRecord]) -> Vec<u8> {
    let mut writer = ShardWriter::new(Vec::new(), meta).unwrap();
    for t in takes {
        writer.push(t).unwrap();
    }
    writer.finish().unwrap()
}

#[test]
fn shards_round_trip() {
    let meta = meta(MARKERS, JOINTS);
    let takes: Vec<_> = [300, 1, 0, 257].iter().zip(1..).map(|(&f, seed)| record(MARKERS, JOINTS, f, seed)).collect();
    assert!(!takes[0].ghosts.is_empty() && takes[0].valid.contains(&false));
    let bytes = shard_bytes(&meta, &takes);
    let reader = ShardReader::open(&bytes).unwrap();
    assert_eq!(reader.meta(), &meta);
    assert_eq!(reader.len(), 4);
    assert_eq!(reader.take(3).unwrap(), takes[3]);
    assert!(reader.take(4).is_err());
    let shard = ShardReader::read(bytes.as_slice()).unwrap();
    assert_eq!(shard.takes, takes);
    assert_eq!(shard.meta, meta);
    let per_frame = (bytes.len() as f64) / 558.0;
    eprintln!("{} bytes for 558 frames: {per_frame:.0} bytes per frame", bytes.len());
    let empty = shard_bytes(&meta, &[]);
    assert!(ShardReader::open(&empty).unwrap().is_empty());
}

#[test]
fn writer_rejects_takes_that_do_not_fit() {
    let mut writer = ShardWriter::new(Vec::new(), &meta(MARKERS, JOINTS)).unwrap();
    let mut t = record(MARKERS, JOINTS, 5, 1);
    t.kind.pop();
    assert!(matches!(writer.push(&t), Err(ShardError::Invalid(_))));
    let mut t = record(MARKERS, JOINTS, 5, 1);
    t.marker_joints[0][0] = JOINTS as u8;
    assert!(writer.push(&t).is_err());
    let mut m = meta(MARKERS, JOINTS);
    m.joint_parents[3] = Some(5);
    assert!(ShardWriter::new(Vec::new(), &m).is_err());
}

/// Every truncation and every single-bit flip is an error, never a panic; so is every
/// damaged word when the checksums are made to match again (what only the parser's bounds
/// checks can catch).
#[test]
fn damaged_shards_are_errors_not_panics() {
    // Small, since every check reads the whole shard.
    let bytes = shard_bytes(&meta(6, 3), &[record(6, 3, 12, 1), record(6, 3, 2, 2)]);
    let opens = |b: &[u8]| {
        std::panic::catch_unwind(|| ShardReader::read(b).map(|_| ())).unwrap_or_else(|_| panic!("reader panicked"))
    };
    for len in 0..bytes.len() {
        assert!(opens(&bytes[..len]).is_err(), "truncated to {len} bytes");
    }
    let mut damaged = bytes.clone();
    for i in 0..bytes.len() {
        for bit in [0, 3, 7] {
            damaged[i] ^= 1 << bit;
            assert!(opens(&damaged).is_err(), "bit {bit} of byte {i} flipped");
            damaged[i] ^= 1 << bit;
        }
    }
    assert!(matches!(ShardReader::open(b"MCSHARD0"), Err(ShardError::NotAShard)));

    let reseal = |b: &mut Vec<u8>| {
        let n = b.len();
        let header = crc32fast::hash(&b[..28]);
        b[28..32].copy_from_slice(&header.to_le_bytes());
        let body = crc32fast::hash(&b[..n - 32]);
        b[n - 16..n - 12].copy_from_slice(&body.to_le_bytes());
        let trailer = crc32fast::hash(&b[n - 32..n - 12]);
        b[n - 12..n - 8].copy_from_slice(&trailer.to_le_bytes());
    };
    let n = bytes.len();
    for at in (8..n - 12).step_by(4).filter(|&at| at != 28 && !(n - 16..n - 8).contains(&at)) {
        for word in [u32::MAX, 0x8000_0000, 7] {
            let mut b = bytes.clone();
            b[at..at + 4].copy_from_slice(&word.to_le_bytes());
            reseal(&mut b);
            let _ = opens(&b);
        }
    }
}
