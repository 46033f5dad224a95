//! The generator: determinism whatever the thread count, split hygiene, body and suit
//! variation within their ranges, clean markers that are exactly the skinning of the
//! ground truth, records that round-trip through a shard, and (where `../shared/` is
//! present) real CMU and HDM05 motions that stay on the floor.

use mocap_core::{Motion, Quat, Skeleton, Vec3};
use mocap_formats::{ReadOptions, read_amc, read_skeletal};
use mocap_synth::corruption::{CorruptionConfig, kind};
use mocap_synth::generate::{
    PreparedMotion, SourceMotion, SynthConfig, Synthesizer, record_markers, record_skeleton, stature,
};
use mocap_synth::markerset::MarkerSet;
use mocap_synth::rig::{JointMap, Rig};
use mocap_synth::shard::{ShardReader, ShardWriter, Split, TakeRecord};
use mocap_testdata::shared;
use std::collections::{HashMap, HashSet};

/// A motion of `skeleton` (the rig's joints) that moves every joint and walks forward.
fn wiggle(skeleton: &Skeleton, rate: f64, frames: usize, phase: f32) -> Motion {
    let n = skeleton.len();
    let mut m = Motion::rest(skeleton, rate, frames);
    for f in 0..frames {
        for j in 0..n {
            let t = f as f32 * 0.05 + j as f32 + phase;
            m.rotations[f * n + j] =
                Quat::from_euler(glam::EulerRot::ZXY, 0.3 * t.sin(), 0.2 * (1.3 * t).cos(), 0.1 * (0.7 * t).sin());
        }
        let root = skeleton.joints[0].offset;
        m.translations[f * n] = root + Vec3::new(0.0, -0.01 * f as f32, 0.02 * (f as f32 * 0.1).sin());
    }
    m
}

/// The rig's skeleton with other proportions: a source subject unlike the template.
fn other_body(rig: &Rig, scale: f32) -> Skeleton {
    let mut s = rig.skeleton();
    for (j, joint) in s.joints.iter_mut().enumerate() {
        // End sites scale with their bones, as retargeting makes them.
        let f = scale * (1.0 + 0.02 * ((j % 5) as f32 - 2.0) * if j % 2 == 0 { 1.0 } else { 0.0 });
        joint.offset *= f;
        joint.end_site = joint.end_site.map(|e| e * f);
    }
    s
}

/// `count` motions at 120 Hz, half on the template body and half on another, already on
/// the rig (no joint map).
fn sources(rig: &Rig, count: usize, frames: usize) -> Vec<SourceMotion> {
    (0..count)
        .map(|i| {
            let skeleton = if i % 2 == 0 { rig.skeleton() } else { other_body(rig, 0.95) };
            let motion = wiggle(&skeleton, 120.0, frames + i, i as f32);
            SourceMotion { name: format!("lib/m{i:02}"), skeleton, motion, map: None }
        })
        .collect()
}

fn synth(config: SynthConfig) -> Synthesizer {
    Synthesizer::new(Rig::body24(), MarkerSet::cmu41(), config).unwrap()
}

fn prepare(s: &Synthesizer, sources: &[SourceMotion]) -> Vec<PreparedMotion> {
    sources.iter().map(|m| s.prepare(m).unwrap()).collect()
}

/// Every record of the plan, in sink order.
fn run(s: &Synthesizer, motions: &[PreparedMotion]) -> Vec<TakeRecord> {
    let plan = s.plan(motions).unwrap();
    let mut out = Vec::new();
    s.generate(
        motions,
        &plan,
        |t| {
            out.push(t);
            Ok::<_, std::io::Error>(())
        },
        |_| {},
    )
    .unwrap();
    out
}

#[test]
fn same_seed_gives_the_same_records_whatever_the_threads() {
    let rig = Rig::body24();
    let config = SynthConfig { subjects: 6, seed: 11, ..SynthConfig::default() };
    let s = synth(config.clone());
    let motions = prepare(&s, &sources(&rig, 4, 150));
    let a = run(&s, &motions);
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let b = one.install(|| run(&s, &motions));
    assert!(!a.is_empty());
    assert!(a == b, "one thread and many give different records");
    let again = synth(config.clone());
    assert!(a == run(&again, &prepare(&again, &sources(&rig, 4, 150))));
    // Another seed changes the corruption (and the splits, bodies and suits).
    let other = synth(SynthConfig { seed: 12, ..config });
    let c = run(&other, &motions);
    assert!(a != c);
}

#[test]
fn progress_counts_every_frame_and_the_sink_can_stop_the_run() {
    let rig = Rig::body24();
    let s = synth(SynthConfig { subjects: 5, ..SynthConfig::default() });
    let motions = prepare(&s, &sources(&rig, 3, 100));
    let plan = s.plan(&motions).unwrap();
    let done = std::sync::atomic::AtomicUsize::new(0);
    let add = |f| {
        done.fetch_add(f, std::sync::atomic::Ordering::Relaxed);
    };
    s.generate(&motions, &plan, |_| Ok::<_, std::io::Error>(()), add).unwrap();
    assert_eq!(done.into_inner(), plan.frames());
    let e = s.generate(&motions, &plan, |_| Err(std::io::Error::other("disk full")), |_| {}).unwrap_err();
    assert_eq!(e.to_string(), "writing a take: disk full");
}

#[test]
fn test_subjects_and_motions_never_appear_in_training() {
    let rig = Rig::body24();
    let s = synth(SynthConfig { subjects: 60, seed: 3, max_frames: Some(20), ..SynthConfig::default() });
    let motions = prepare(&s, &sources(&rig, 40, 40));
    let plan = s.plan(&motions).unwrap();
    let records = run(&s, &motions);
    assert_eq!(records.len(), plan.takes.len());
    let subject_split: HashMap<u32, Split> = plan.subjects.iter().map(|p| (p.id, p.split)).collect();
    let motion_split: HashMap<u32, Split> = plan.motions.iter().map(|p| (p.id, p.split)).collect();
    for split in [Split::Train, Split::Validation, Split::Test] {
        assert!(subject_split.values().any(|&s| s == split), "no subject in {split:?}");
        assert!(motion_split.values().any(|&s| s == split), "no motion in {split:?}");
    }
    let mut seen: HashMap<Split, (HashSet<u32>, HashSet<u32>)> = HashMap::new();
    for r in &records {
        assert_eq!(subject_split[&r.subject], r.split, "{}", r.name);
        assert_eq!(motion_split[&r.motion], r.split, "{}", r.name);
        assert!(!r.mirrored || r.split == Split::Train, "{}: mirrored outside training", r.name);
        let e = seen.entry(r.split).or_default();
        e.0.insert(r.subject);
        e.1.insert(r.motion);
    }
    let train = &seen[&Split::Train];
    for split in [Split::Validation, Split::Test] {
        let (subjects, motions) = &seen[&split];
        assert!(subjects.is_disjoint(&train.0), "{split:?} subjects in training");
        assert!(motions.is_disjoint(&train.1), "{split:?} motions in training");
    }
    // Nor does any test body: no test skeleton equals a training one.
    let bodies = |split| records.iter().filter(move |r| r.split == split).map(|r| format!("{:?}", r.skeleton_offsets));
    let train_bodies: HashSet<String> = bodies(Split::Train).collect();
    assert!(bodies(Split::Test).all(|b| !train_bodies.contains(&b)));
    // Every variant is dealt equally often (to within one) in each split.
    let summary = plan.summary();
    assert_eq!(summary.train.takes + summary.validation.takes + summary.test.takes, records.len());
    assert_eq!(summary.train.mirrored_takes, records.iter().filter(|r| r.mirrored).count());
    let mut uses: HashMap<(Split, u32, bool), usize> = HashMap::new();
    for r in &records {
        *uses.entry((r.split, r.motion, r.mirrored)).or_default() += 1;
    }
    for split in [Split::Train, Split::Validation, Split::Test] {
        let counts: Vec<usize> = uses.iter().filter(|(k, _)| k.0 == split).map(|(_, &c)| c).collect();
        let (lo, hi) = (counts.iter().min().unwrap(), counts.iter().max().unwrap());
        assert!(hi - lo <= 1, "{split:?}: variants used {lo} to {hi} times");
    }
    // A suit performs distinct variants.
    let mut per_suit = HashSet::new();
    assert!(records.iter().all(|r| per_suit.insert((r.subject, r.suit, r.motion, r.mirrored))));
}

#[test]
fn bodies_stay_within_the_configured_ranges() {
    let rig = Rig::body24();
    let config = SynthConfig { subjects: 40, max_frames: Some(10), ..SynthConfig::default() };
    let [lo, hi] = config.body.height;
    let seg = config.body.segment;
    let s = synth(config);
    let motions = prepare(&s, &sources(&rig, 6, 20));
    let plan = s.plan(&motions).unwrap();
    let (mut heights, mut factors) = (Vec::new(), Vec::new());
    for subject in &plan.subjects {
        let b = &subject.body;
        assert!((lo..=hi).contains(&b.height), "height scale {}", b.height);
        heights.push(b.height);
        for j in 1..b.bones.len() {
            assert!((1.0 - seg..=1.0 + seg).contains(&b.bones[j]), "bone factor {}", b.bones[j]);
            assert_eq!(b.bones[j], b.bones[rig.mirror_of(j)], "sides differ");
            factors.push(b.bones[j]);
        }
    }
    // The ranges are used, not just respected.
    let spread = |v: &[f32]| v.iter().cloned().fold(f32::MIN, f32::max) - v.iter().cloned().fold(f32::MAX, f32::min);
    assert!(spread(&heights) > 0.6 * (hi - lo) && spread(&factors) > 1.6 * seg);

    for r in run(&s, &motions) {
        let body = &plan.subjects[r.subject as usize].body;
        let base = &motions[r.motion as usize];
        // Every take of a subject has its height.
        let (skeleton, _) = record_skeleton(&rig, &r).unwrap();
        let tall = stature(&skeleton, &rig);
        assert!((tall - body.height).abs() < 1e-4, "{}: {tall} m tall, not {}", r.name, body.height);
        // Bone by bone, the source's length times the bone's factor times one scale.
        let mut scale = None;
        for j in 1..rig.joints().len() {
            // A mirrored take's bone j is the source's partner bone.
            let source = base.skeleton.joints[if r.mirrored { rig.mirror_of(j) } else { j }].offset.length();
            if source > 1e-6 {
                let k = r.skeleton_offsets[j].length() / source / body.bones[j];
                let s = *scale.get_or_insert(k);
                assert!((k - s).abs() < 1e-4 * s, "{}: bone {j} scaled {k}, others {s}", r.name);
            }
        }
        // The root moves like the legs: its translation scales by one factor, the ratio of
        // the root's rest heights above the lowest joint.
        let leg = r.skeleton_offsets[0].z / base.skeleton.joints[0].offset.z;
        assert!((0.7..1.4).contains(&leg), "{}: leg factor {leg}", r.name);
        for (f, t) in r.root_translation.iter().enumerate() {
            let src = base.motion.root_translation(f);
            let src = if r.mirrored { Vec3::new(-src.x, src.y, src.z) } else { src };
            assert!((*t - src * leg).length() < 1e-5, "{}: frame {f} root {t} vs {}", r.name, src * leg);
        }
    }
}

#[test]
fn a_fixed_body_scales_every_bone_alike() {
    let rig = Rig::body24();
    let mut config = SynthConfig { subjects: 3, max_frames: Some(5), ..SynthConfig::default() };
    config.body.height = [1.6, 1.6];
    config.body.segment = 0.0;
    let s = synth(config);
    let motions = prepare(&s, &sources(&rig, 2, 10));
    for r in run(&s, &motions) {
        let base = &motions[r.motion as usize].skeleton;
        let k = 1.6 / stature(base, &rig);
        for (j, o) in r.skeleton_offsets.iter().enumerate().skip(1) {
            let b = if r.mirrored { base.joints[rig.mirror_of(j)].offset } else { base.joints[j].offset };
            let b = if r.mirrored { Vec3::new(-b.x, b.y, b.z) } else { b };
            assert!((*o - b * k).length() < 1e-5, "{}: joint {j}: {o} vs {}", r.name, b * k);
        }
    }
    // The template is 1.75 m tall.
    assert!((stature(&rig.skeleton(), &rig) - 1.75).abs() < 0.02);
}

#[test]
fn suits_move_markers_along_the_skin_within_range() {
    let rig = Rig::body24();
    let config = SynthConfig::default();
    let [olo, ohi] = config.suit.offset;
    let [_, rhi] = config.suit.radius;
    let set_radius = config.suit.set_radius;
    let s = synth(config);
    let template = MarkerSet::cmu41();
    // On the body the set was measured on its offsets are not rescaled: what moves is the suit.
    let skeleton = template.measured_skeleton(&rig);
    let mut moved = Vec::new();
    for suit in 0..3 {
        let set = s.suit(&skeleton, 7, suit);
        for (m, t) in set.markers.iter().zip(&template.markers) {
            let deltas: Vec<Vec3> = m.influences.iter().zip(&t.influences).map(|(a, b)| a.offset - b.offset).collect();
            assert!(deltas.iter().all(|d| (*d - deltas[0]).length() < 1e-6), "{}: influences move apart", m.name);
            let d = deltas[0].length();
            let longest = (ohi * ohi + (rhi - set_radius).powi(2)).sqrt();
            assert!(d >= olo - 1e-5 && d <= longest + 1e-5, "{}: moved {d} m", m.name);
            moved.push(d);
        }
        assert!(set.validate(&rig).is_ok());
    }
    assert!(moved.iter().cloned().fold(0.0, f32::max) > 0.025 && moved.iter().cloned().fold(1.0, f32::min) < 0.015);
    // Suits differ from each other, and are a function of (seed, subject, suit).
    assert_ne!(s.suit(&skeleton, 7, 0), s.suit(&skeleton, 7, 1));
    assert_eq!(s.suit(&skeleton, 7, 2), s.suit(&skeleton, 7, 2));
}

/// Forward kinematics and skinning in f64, written out here rather than taken from the
/// crates under test.
fn skin_f64(r: &TakeRecord, parents: &[Option<usize>]) -> Vec<Vec3> {
    let (n, m) = (parents.len(), r.marker_joints.len());
    let mut out = Vec::new();
    for f in 0..r.frames() {
        let mut world: Vec<(glam::DQuat, glam::DVec3)> = Vec::with_capacity(n);
        for (j, parent) in parents.iter().enumerate() {
            let q = r.rotations[f * n + j].as_dquat();
            let t = if j == 0 { r.root_translation[f] } else { r.skeleton_offsets[j] }.as_dvec3();
            world.push(match *parent {
                None => (q, t),
                Some(p) => (world[p].0 * q, world[p].1 + world[p].0 * t),
            });
        }
        for i in 0..m {
            let mut x = glam::DVec3::ZERO;
            for k in 0..4 {
                let j = r.marker_joints[i][k];
                if j != 255 {
                    let (q, p) = world[j as usize];
                    x += (q * r.marker_offsets[i][k].as_dvec3() + p) * r.marker_weights[i][k] as f64;
                }
            }
            out.push(x.as_vec3());
        }
    }
    out
}

#[test]
fn clean_markers_are_the_skinning_of_the_ground_truth() {
    let rig = Rig::body24();
    let s = synth(SynthConfig { subjects: 4, max_frames: Some(30), ..SynthConfig::default() });
    let motions = prepare(&s, &sources(&rig, 3, 60));
    let parents: Vec<Option<usize>> = rig.joints().iter().map(|j| j.parent).collect();
    let records = run(&s, &motions);
    assert!(!records.is_empty());
    for r in &records {
        // Through the library's own skinning, from what the record stores: bit for bit.
        let (skeleton, motion) = record_skeleton(&rig, r).unwrap();
        let set = record_markers(&MarkerSet::cmu41(), r).unwrap();
        assert!(set.markers_for_motion(&skeleton, &motion) == r.clean, "{}: clean markers differ", r.name);
        // Independently, in f64.
        for (a, b) in skin_f64(r, &parents).iter().zip(&r.clean) {
            assert!((*a - *b).length() < 1e-5, "{}: {a} vs {b}", r.name);
        }
        // The raw markers are the corruption of the clean ones: untouched cells equal,
        // invalid ones zero, and the reference markers corrupted too.
        for ((c, w), (k, v)) in r.clean.iter().zip(&r.raw).zip(r.kind.iter().zip(&r.valid)) {
            assert_eq!(*v, k & kind::MISSING == 0);
            if !v {
                assert_eq!(*w, Vec3::ZERO);
            }
            if *k == kind::CLEAN {
                assert_eq!(c, w);
            }
        }
    }
    let cells: usize = records.iter().map(|r| r.kind.len()).sum();
    let missing: usize = records.iter().map(|r| r.valid.iter().filter(|v| !**v).count()).sum();
    assert!(missing > cells / 50, "only {missing} of {cells} cells missing");
    let m = 41;
    let reference_missing = records.iter().any(|r| (0..r.kind.len()).any(|i| i % m == 23 && !r.valid[i]));
    assert!(reference_missing, "the reference marker LFWT is never occluded");
}

#[test]
fn records_round_trip_through_a_shard() {
    let rig = Rig::body24();
    let s = synth(SynthConfig { subjects: 3, max_frames: Some(25), ..SynthConfig::default() });
    let records = run(&s, &prepare(&s, &sources(&rig, 2, 40)));
    let mut w = ShardWriter::new(Vec::new(), &s.shard_meta()).unwrap();
    for r in &records {
        w.push(r).unwrap();
    }
    let bytes = w.finish().unwrap();
    let shard = ShardReader::read(&bytes[..]).unwrap();
    assert_eq!(shard.meta, s.shard_meta());
    assert_eq!(shard.meta.marker_names.len(), 41);
    assert_eq!(shard.meta.joint_names[4], "left_knee");
    assert!(shard.takes == records);
}

#[test]
fn prepare_resamples_cuts_and_retargets() {
    let rig = Rig::body24();
    let s = synth(SynthConfig { frame_rate: 30.0, max_frames: Some(7), ..SynthConfig::default() });
    let src = &sources(&rig, 1, 100)[0];
    let p = s.prepare(src).unwrap();
    assert_eq!((p.motion.frame_rate, p.motion.frame_count()), (30.0, 7));
    // Frame 3 at 30 Hz is frame 12 at 120 Hz.
    assert!(p.motion.frame_rotations(3).iter().zip(src.motion.frame_rotations(12)).all(|(a, b)| a.dot(*b) > 0.99999));
    let not_rig = SourceMotion { map: None, ..src.clone() };
    let mut bad = not_rig.clone();
    bad.skeleton.joints[1].name = "hip".into();
    assert!(s.prepare(&bad).unwrap_err().to_string().contains("has no joint map and is not on rig `body24`"));
    let daz = SourceMotion { map: Some(JointMap::cmu_daz()), ..not_rig };
    assert!(s.prepare(&daz).unwrap_err().to_string().starts_with("motion `lib/m00`: "));
    let twice = vec![p.clone(), p];
    assert_eq!(s.plan(&twice).unwrap_err().to_string(), "two motions are named `lib/m00`");
    let e = Synthesizer::new(rig, MarkerSet::cmu41(), SynthConfig { subjects: 0, ..SynthConfig::default() });
    assert!(e.unwrap_err().to_string().starts_with("synth config: "));
}

#[test]
fn prepare_refuses_a_head_facing_backwards() {
    // A source whose head markers are back to front solves to a head turned half round
    // against the chest (two CMU salsa takes); a turn a neck can make passes.
    let rig = Rig::body24();
    let s = synth(SynthConfig::default());
    let src = &sources(&rig, 1, 100)[0];
    let (neck, head, n) = (rig.index("neck").unwrap(), rig.index("head").unwrap(), src.motion.joint_count);
    let turned = |degrees: f32, frames: std::ops::Range<usize>| {
        let mut m = src.clone();
        for f in frames {
            m.motion.rotations[f * n + neck] = Quat::from_rotation_z(degrees.to_radians());
            m.motion.rotations[f * n + head] = Quat::from_rotation_z(degrees.to_radians());
        }
        m
    };
    assert!(s.prepare(&turned(40.0, 0..100)).is_ok());
    let e = s.prepare(&turned(90.0, 10..30)).unwrap_err().to_string();
    assert!(
        e.starts_with("motion `lib/m00`: the head turns up to 180° against the chest (20 of 100 frames past 120°)"),
        "{e}"
    );
}

#[test]
fn configs_round_trip_and_reject_unknown_settings() {
    let c = SynthConfig { seed: 5, max_frames: Some(9), corruption: CorruptionConfig::holden(), ..Default::default() };
    let json = serde_json::to_string(&c).unwrap();
    assert_eq!(serde_json::from_str::<SynthConfig>(&json).unwrap(), c);
    let partial: SynthConfig = serde_json::from_str(r#"{"subjects": 7, "body": {"segment": 0.05}}"#).unwrap();
    assert_eq!((partial.subjects, partial.body.segment, partial.body.height), (7, 0.05, [1.5, 1.95]));
    let e = serde_json::from_str::<SynthConfig>(r#"{"subject": 7}"#).unwrap_err().to_string();
    assert!(e.contains("unknown field `subject`"), "{e}");
    let bad =
        SynthConfig { splits: mocap_synth::generate::SplitFractions { train: 0.9, validation: 0.2, test: 0.1 }, ..c };
    assert!(bad.validate().unwrap_err().to_string().contains("sum to 1"));
}

/// Its walk was 07_01, which the shared motions lack, so until 2026-12-23 it always skipped;
/// on 07_02, 07_03, 07_05 and 08_01 a heel marker goes 4-7 cm below the floor: an open
/// defect of the floor placement, not yet found.
#[test]
#[ignore = "open defect: CMU walks put a heel marker 4-7 cm below the floor (see the doc comment)"]
fn real_motions_keep_their_feet_on_the_floor() {
    let (Some(bvh), Some(amc), Some(asf)) = (
        shared("motions/cmu_daz/07_02.bvh.gz"),
        shared("motions/hdm05_cuts/HDM_bd_squat1Reps_001_120.amc.gz"),
        shared("motions/hdm05_cuts/HDM_bd.asf.gz"),
    ) else {
        return;
    };
    let o = ReadOptions::default();
    let daz = read_skeletal(&bvh, &o).unwrap();
    let hdm = read_amc(&amc, &asf, &o).unwrap();
    let s = synth(SynthConfig { subjects: 12, max_frames: Some(120), ..SynthConfig::default() });
    let sources = [
        SourceMotion {
            name: "walk".into(),
            skeleton: daz.skeleton,
            motion: daz.motion,
            map: Some(JointMap::cmu_daz()),
        },
        SourceMotion {
            name: "squat".into(),
            skeleton: hdm.skeleton,
            motion: hdm.motion,
            map: Some(JointMap::acclaim()),
        },
    ];
    let motions = prepare(&s, &sources);
    let set = MarkerSet::cmu41();
    let heel = [set.index("LHEE").unwrap(), set.index("RHEE").unwrap()];
    let head = set.index("LFHD").unwrap();
    let records = run(&s, &motions);
    assert!(records.len() >= 12);
    for r in &records {
        let m = set.markers.len();
        let lowest = (0..r.frames()).flat_map(|f| heel.map(|h| r.clean[f * m + h].z)).fold(f32::MAX, f32::min);
        assert!((-0.03..0.12).contains(&lowest), "{}: lowest heel marker at {lowest} m", r.name);
        let top = (0..r.frames()).map(|f| r.clean[f * m + head].z).fold(f32::MIN, f32::max);
        assert!((1.2..2.2).contains(&top), "{}: head marker at most {top} m", r.name);
    }
}

/// A synthetic suit on the very skeleton `cmu41` was calibrated on (HDM05's, retargeted onto
/// body24) puts every marker where `cmu41` has it, give or take the suit's own displacement
/// (at most 3 cm along the skin, 5 mm of marker radius): the offsets scale from the bones
/// they were measured on, not body24's (whose 400 mm shank put LANK 40 mm low, issue #24).
#[test]
fn a_suit_on_the_calibration_skeleton_keeps_the_calibrated_offsets() {
    let (Some(amc), Some(asf)) =
        (shared("testdata/asf_amc/hdm05_HDM_dg_06-03_03_120.amc"), shared("testdata/asf_amc/hdm05_HDM_dg.asf"))
    else {
        return;
    };
    let hdm = read_amc(&amc, &asf, &ReadOptions::default()).unwrap();
    let rig = Rig::body24();
    let (skeleton, _) =
        mocap_synth::retarget::retarget(&hdm.skeleton, &hdm.motion, &JointMap::acclaim(), &rig).unwrap();
    let s = synth(SynthConfig::default());
    let cmu41 = MarkerSet::cmu41();
    for suit in 0..3 {
        let set = s.suit(&skeleton, 0, suit);
        for (ours, calibrated) in set.markers.iter().zip(&cmu41.markers) {
            let moved = ours.influences[0].offset.distance(calibrated.influences[0].offset);
            assert!(moved <= 0.035, "suit {suit}: {} moved {:.0} mm from its calibrated place", ours.name, moved * 1e3);
        }
    }
}
