//! The template rig, retargeting and marker sets on real files from `../shared/`
//! (skipped, with a note, where that folder is absent).

use glam::{Mat4, Quat, Vec3};
use mocap_core::{Motion, Skeleton};
use mocap_formats::{ReadOptions, read_skeletal};
use mocap_synth::markerset::{CalibrationOptions, Influence, Marker, MarkerSet, calibrate, evaluate};
use mocap_synth::retarget::{mirror, retarget};
use mocap_synth::rig::{BodyPart, BoneLengths, END_SITE, JointMap, Rig};
use mocap_testdata::shared;

#[path = "support/hdm05.rs"]
mod hdm05;
use hdm05::{acclaim, hdm05_options, hdm05_pair, print_report};

fn daz(take: &str) -> Option<(Skeleton, Motion)> {
    let f = read_skeletal(&shared(&format!("motions/cmu_daz/{take}.bvh.gz"))?, &ReadOptions::default()).unwrap();
    Some((f.skeleton, f.motion))
}

/// Where the map puts each rig joint on the source, computed from the map's entries
/// independently of the retargeting code.
fn mapped_points(source: &Skeleton, motion: &Motion, map: &JointMap, rig: &Rig, frame: usize) -> Vec<Vec3> {
    let world = motion.world_transforms(source, frame);
    let rest = source.rest_positions();
    rig.joints()
        .iter()
        .map(|j| {
            let e = map.entries.iter().find(|e| e.target == j.name).unwrap();
            let s = source.index(&e.source).unwrap();
            let local = match &e.toward {
                None => Vec3::ZERO,
                Some((to, f)) if to == END_SITE => source.joints[s].end_site.unwrap() * *f,
                Some((to, f)) => (rest[source.index(to).unwrap()] - rest[s]) * *f,
            };
            world[s].1 + world[s].0 * local
        })
        .collect()
}

/// Retargets and checks, at every frame: FK of the result puts every rig joint within
/// 1 mm of its source point, and its world orientation differs from its orientation
/// source's by a constant rotation (the rest alignment), within 0.5° (a joint whose child
/// the source does not carry quite rigidly is swung onto it). Returns the largest
/// position error in metres and the largest orientation change in degrees.
fn check_retarget(source: &Skeleton, motion: &Motion, map: &JointMap) -> (f32, f32) {
    let rig = Rig::body24();
    let (skeleton, out) = retarget(source, motion, map, &rig).unwrap();
    assert!(rig.matches(&skeleton));
    assert_eq!(out.frame_count(), motion.frame_count());
    let orientation: Vec<usize> = rig
        .joints()
        .iter()
        .map(|j| {
            let e = map.entries.iter().find(|e| e.target == j.name).unwrap();
            source.index(e.orientation.as_deref().unwrap_or(&e.source)).unwrap()
        })
        .collect();
    let mut worst = 0.0f32;
    let mut turned = 0.0f32;
    let mut align: Vec<Quat> = Vec::new();
    for f in 0..motion.frame_count() {
        let want = mapped_points(source, motion, map, &rig, f);
        let got = out.world_transforms(&skeleton, f);
        let src = motion.world_transforms(source, f);
        for j in 0..rig.joints().len() {
            let e = (got[j].1 - want[j]).length();
            worst = worst.max(e);
            assert!(e < 1e-3, "{}: frame {f}, {} off by {e} m", map.name, rig.joints()[j].name);
            let a = src[orientation[j]].0.inverse() * got[j].0;
            if f == 0 {
                align.push(a);
            } else {
                // 2 asin |xyz| of the difference: exact near zero, where acos of a dot is not.
                let d = a * align[j].inverse();
                let angle = 2.0 * d.xyz().length().min(1.0).asin().to_degrees();
                turned = turned.max(angle);
                assert!(
                    angle < 0.5,
                    "{}: frame {f}, {} turned {angle}° off its source",
                    map.name,
                    rig.joints()[j].name
                );
            }
        }
    }
    // The output rest pose is the rig's: every bone along the rig's direction.
    for (o, r) in skeleton.joints.iter().zip(rig.joints()).skip(1) {
        let single = rig.joints().iter().filter(|c| c.parent == r.parent).count() == 1;
        if single && o.offset.length() > 1e-4 {
            let angle = o.offset.cross(r.offset).length().atan2(o.offset.dot(r.offset)).to_degrees();
            assert!(angle < 0.01, "{}: {} rests {angle}° off the rig", map.name, r.name);
        }
    }
    (worst, turned)
}

#[test]
fn body24_has_the_issue_joints_in_order() {
    let rig = Rig::body24();
    let names: Vec<&str> = rig.joints().iter().map(|j| j.name.as_str()).collect();
    let expected = "pelvis left_hip right_hip spine1 left_knee right_knee spine2 left_ankle right_ankle spine3 \
        left_foot right_foot neck left_collar right_collar head left_shoulder right_shoulder left_elbow right_elbow \
        left_wrist right_wrist left_hand right_hand";
    assert_eq!(names, expected.split_whitespace().collect::<Vec<_>>());
    assert_eq!(rig.joints()[rig.index("left_collar").unwrap()].part, BodyPart::Shoulder);
    assert_eq!(rig.joints()[rig.index("neck").unwrap()].part, BodyPart::Head);
}

#[test]
fn retarget_keeps_cmu_daz_joints_within_a_millimetre() {
    for take in ["02_01", "05_02", "13_01"] {
        let Some((s, m)) = daz(take) else { return };
        // Positions are exact on the source's own lengths; the shipped map trades them for the rig's.
        let map = JointMap { lengths: BoneLengths::Source, ..JointMap::cmu_daz() };
        let (worst, turned) = check_retarget(&s, &m, &map);
        eprintln!(
            "cmu_daz {take}: {} frames, largest joint position error {:.4} mm, orientation change {turned:.3}°",
            m.frame_count(),
            worst * 1e3
        );
    }
}

#[test]
fn rig_lengths_keep_the_source_motion_on_the_template_proportions() {
    let Some((s, m)) = daz("05_02") else { return };
    let rig = Rig::body24();
    let daz = JointMap::cmu_daz();
    assert_eq!(daz.lengths, BoneLengths::Rig);
    let (own, own_motion) = retarget(&s, &m, &JointMap { lengths: BoneLengths::Source, ..daz.clone() }, &rig).unwrap();
    let (fixed, motion) = retarget(&s, &m, &daz, &rig).unwrap();
    let template = rig.skeleton();
    let bone = |k: &Skeleton, name: &str| k.joints[k.index(name).unwrap()].offset.length();
    // Daz's shin is longer than its thigh; the template's, as people's, about as long.
    let shin_to_thigh = |k: &Skeleton| bone(k, "left_ankle") / bone(k, "left_knee");
    assert!(shin_to_thigh(&own) > 1.2, "Daz shin/thigh {}", shin_to_thigh(&own));
    assert!((shin_to_thigh(&fixed) - shin_to_thigh(&template)).abs() < 1e-4);
    // Every bone the template's times one size, in the source's direction.
    let size = bone(&fixed, "left_knee") / bone(&template, "left_knee");
    for ((f, o), t) in fixed.joints.iter().zip(&own.joints).zip(&template.joints).skip(1) {
        assert!((f.offset.length() - t.offset.length() * size).abs() < 1e-5, "{}", f.name);
        assert!(f.offset.cross(o.offset).length() < 1e-5 * o.offset.length().max(1e-3), "{} turned", f.name);
    }
    // The same world rotations, frame by frame, and the feet near the floor where the source's
    // were (the root moves with the legs' length), within the few centimetres that the new
    // thigh-to-shin and foot ratios lift or sink them in a bent pose.
    let lowest = |k: &Skeleton, mo: &Motion, f: usize| {
        mo.world_transforms(k, f).iter().map(|t| t.1.z).fold(f32::INFINITY, f32::min)
    };
    let (mut turned, mut floor) = (0.0f32, Vec::new());
    for f in (0..m.frame_count()).step_by(7) {
        let (a, b) = (own_motion.world_transforms(&own, f), motion.world_transforms(&fixed, f));
        for (x, y) in a.iter().zip(&b) {
            // 2 asin |xyz| of the difference: exact near zero, where acos of a dot is not.
            let d = x.0.inverse() * y.0;
            turned = turned.max(2.0 * d.xyz().length().min(1.0).asin().to_degrees());
        }
        floor.push((lowest(&fixed, &motion, f) - lowest(&own, &own_motion, f) * size).abs());
    }
    floor.sort_by(f32::total_cmp);
    let (median, worst) = (floor[floor.len() / 2], floor[floor.len() - 1]);
    eprintln!(
        "cmu_daz 05_02 on rig lengths: size {size:.3}, rotations within {turned:.4}°, lowest joint off the \
         source's by {:.1} mm (median) and {:.1} mm (worst)",
        median * 1e3,
        worst * 1e3
    );
    assert!(turned < 0.01, "rotations changed by {turned}°");
    assert!(median < 0.03 && worst < 0.05, "the feet moved off the source's floor: {median} m median, {worst} m worst");
}

#[test]
fn retarget_keeps_hdm05_joints_within_a_millimetre() {
    let takes = [
        ("motions/hdm05_cuts/HDM_dg_kickLFront1Reps_013_120.amc.gz", "testdata/asf_amc/hdm05_HDM_dg.asf"),
        ("motions/hdm05_cuts/HDM_bd_rotateArmsBothBackward1Reps_001_120.amc.gz", "motions/hdm05_cuts/HDM_bd.asf.gz"),
        ("testdata/asf_amc/hdm05_HDM_dg_06-03_03_120.amc", "testdata/asf_amc/hdm05_HDM_dg.asf"),
    ];
    for (amc, asf) in takes {
        let Some((s, m)) = acclaim(amc, asf) else { return };
        let (worst, turned) = check_retarget(&s, &m, &JointMap::acclaim());
        eprintln!(
            "acclaim {amc}: {} frames, largest joint position error {:.4} mm, orientation change {turned:.3}°",
            m.frame_count(),
            worst * 1e3
        );
    }
}

#[test]
fn mirroring_reflects_and_undoes_itself() {
    let Some((s, m)) = daz("02_01") else { return };
    let rig = Rig::body24();
    let (skeleton, motion) = retarget(&s, &m, &JointMap::cmu_daz(), &rig).unwrap();
    let (ms, mm) = mirror(&skeleton, &motion, &rig).unwrap();
    let (back_s, back_m) = mirror(&ms, &mm, &rig).unwrap();
    assert_eq!(back_s, skeleton);
    assert_eq!(back_m, motion);
    let x = Vec3::new(-1.0, 1.0, 1.0);
    for f in (0..motion.frame_count()).step_by(7) {
        let p = motion.world_transforms(&skeleton, f);
        // Plain FK of the mirrored skeleton and rotations (the translations beyond the
        // root being its offsets), as a shard stores them.
        let q = mm.world_transforms(&ms, f);
        let r = glam::Mat3::from_diagonal(x);
        for (j, (rotation, position)) in q.iter().enumerate() {
            let k = rig.mirror_of(j);
            assert!((*position - p[k].1 * x).length() < 1e-5, "frame {f} joint {j}");
            // A reflected frame: the rotation conjugated by the reflection.
            let want = r * glam::Mat3::from_quat(p[k].0) * r;
            let got = glam::Mat3::from_quat(*rotation);
            assert!((want - got).to_cols_array().iter().all(|d| d.abs() < 1e-5), "frame {f} joint {j}");
        }
        assert!(ms.joints.iter().zip(mm.frame_translations(f)).skip(1).all(|(j, t)| j.offset == *t));
    }
}

/// FK and LBS with 4x4 matrices, written apart from the library's quaternion code.
fn markers_by_matrices(set: &MarkerSet, skeleton: &Skeleton, motion: &Motion, frame: usize) -> Vec<Vec3> {
    let mut world: Vec<Mat4> = Vec::new();
    for (j, joint) in skeleton.joints.iter().enumerate() {
        let i = frame * motion.joint_count + j;
        let local = Mat4::from_translation(motion.translations[i]) * Mat4::from_quat(motion.rotations[i]);
        world.push(joint.parent.map_or(local, |p| world[p] * local));
    }
    set.markers
        .iter()
        .map(|m| m.influences.iter().map(|i| i.weight * world[i.joint].transform_point3(i.offset)).sum())
        .collect()
}

#[test]
fn skinning_agrees_with_matrices() {
    let rig = Rig::body24();
    let mut set = MarkerSet::cmu41();
    // Add markers skinned to two, three and four joints.
    let joint = |n: &str| rig.index(n).unwrap();
    let inf =
        |n: &str, weight: f32, offset: [f32; 3]| Influence { joint: joint(n), weight, offset: Vec3::from(offset) };
    set.markers.push(Marker {
        name: "X4".into(),
        aliases: Vec::new(),
        stands_for: None,
        placed: true,
        part: BodyPart::Arm,
        influences: vec![
            inf("left_elbow", 0.4, [0.05, 0.02, 0.03]),
            inf("left_shoulder", 0.3, [0.3, 0.02, 0.03]),
            inf("left_wrist", 0.2, [-0.2, 0.0, 0.04]),
            inf("spine3", 0.1, [0.5, 0.0, 0.2]),
        ],
    });
    set.markers.push(Marker {
        name: "X2".into(),
        aliases: Vec::new(),
        stands_for: None,
        placed: true,
        part: BodyPart::Thigh,
        influences: vec![inf("right_knee", 0.5, [0.0, -0.05, 0.0]), inf("right_hip", 0.5, [0.0, -0.05, -0.4])],
    });
    set.validate(&rig).unwrap();
    let (skeleton, motion) = match daz("02_01") {
        Some((s, m)) => retarget(&s, &m, &JointMap::cmu_daz(), &rig).unwrap(),
        None => {
            // No shared data: a made-up motion of the rig.
            let s = rig.skeleton();
            let mut m = Motion::rest(&s, 30.0, 5);
            for (i, q) in m.rotations.iter_mut().enumerate() {
                *q = Quat::from_euler(glam::EulerRot::XYZ, (i as f32).sin(), (i as f32 * 0.3).cos(), 0.2);
            }
            (s, m)
        }
    };
    let batch = set.markers_for_motion(&skeleton, &motion);
    let n = set.markers.len();
    for f in 0..motion.frame_count() {
        let want = markers_by_matrices(&set, &skeleton, &motion, f);
        let one = set.markers_world(&motion.world_transforms(&skeleton, f));
        for i in 0..n {
            assert!((one[i] - want[i]).length() < 1e-5, "frame {f} marker {}", set.markers[i].name);
            assert_eq!(batch[f * n + i], one[i]);
        }
    }
}

/// The shipped cmu41 set against the take it was calibrated on (see cmu41_fit.md for the
/// numbers; these bounds leave a little room over them).
#[test]
fn cmu41_reproduces_the_hdm05_markers() {
    let Some((skeleton, motion, take)) = hdm05_pair() else { return };
    let set = MarkerSet::cmu41();
    let report = evaluate(&set, &skeleton, &motion, &take, &hdm05_options()).unwrap();
    print_report("cmu41 on HDM_dg_06-03_03_120", &report);
    assert!(report.mean_rms() < 0.015, "mean RMS {} m", report.mean_rms());
    for m in &report.markers {
        assert_eq!(m.frames, 202, "{}", m.name);
        assert!(m.rms < 0.03, "{}: RMS {} m", m.name, m.rms);
    }
    // The SOURCES.md frame alignment (AMC frame 1 = C3D frame 2925, its first) is the
    // best one: shifting the take either way fits worse.
    for shift in [-2i64, -1, 1, 2] {
        let options = CalibrationOptions { frame_offset: shift, ..hdm05_options() };
        let shifted = evaluate(&set, &skeleton, &motion, &take, &options).unwrap();
        assert!(shifted.mean_rms() > report.mean_rms(), "shift {shift}: {} m", shifted.mean_rms());
    }
}

#[test]
fn calibration_fits_half_a_take_and_holds_on_the_other_half() {
    let Some((skeleton, motion, take)) = hdm05_pair() else { return };
    let rig = Rig::body24();
    let first = CalibrationOptions { frames: Some(0..101), ..hdm05_options() };
    let (set, fit) = calibrate(&MarkerSet::cmu41(), &rig, &skeleton, &motion, &take, &first).unwrap();
    print_report("calibrated on frames 0..101", &fit);
    let second = CalibrationOptions { frames: Some(101..202), ..hdm05_options() };
    let held = evaluate(&set, &skeleton, &motion, &take, &second).unwrap();
    print_report("evaluated on frames 101..202", &held);
    assert!(fit.mean_rms() < 0.015, "{}", fit.mean_rms());
    assert!(held.mean_rms() < 0.02, "{}", held.mean_rms());
}

#[test]
fn every_shipped_suit_is_valid_and_round_trips_its_file() {
    let rig = Rig::body24();
    let suits = MarkerSet::shipped();
    let names: Vec<&str> = suits.iter().map(|s| s.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "cmu41",
            "plug-in-gait",
            "production53",
            "paper56",
            "optitrack-baseline",
            "motion-analysis",
            "qualisys-anatomical"
        ]
    );
    let cmu41 = MarkerSet::cmu41();
    for suit in &suits {
        assert_eq!(MarkerSet::from_json(&suit.to_json(&rig), &rig).unwrap(), *suit, "{}", suit.name);
        // What a marker stands for is a cmu41 marker, stood for once.
        let stood: Vec<&str> = suit.markers.iter().filter_map(|m| m.stands_for.as_deref()).collect();
        for (k, s) in stood.iter().enumerate() {
            assert!(cmu41.index(s).is_some() && !stood[..k].contains(s), "{}: {s}", suit.name);
        }
        // Every suit's offsets are on the skeleton cmu41's were measured on (HDM05's), so a
        // marker copied from cmu41 is scaled to a synthetic body as cmu41's own is: placed
        // by body24's bones, the copies sat 4 cm off along the shank.
        assert_eq!(suit.measured_on, cmu41.measured_on, "{}", suit.name);
    }
    let sizes: Vec<usize> = suits.iter().map(|s| s.markers.len()).collect();
    assert_eq!(sizes, [41, 39, 53, 56, 41, 26, 55]);
}

#[test]
fn a_suit_may_name_only_each_markers_segment() {
    let rig = Rig::body24();
    let suit = MarkerSet::from_json(
        r#"{"name": "mine", "rig": "body24", "markers": [
        {"name": "HEADTOP", "aliases": ["TOPHEAD"], "segment": "head"},
        {"name": "LKNEE", "stands_for": "LKNE", "segment": "left_hip", "part": "thigh"}]}"#,
        &rig,
    )
    .unwrap();
    assert!(suit.markers.iter().all(|m| !m.placed && m.influences.len() == 1));
    assert_eq!(suit.markers[0].part, mocap_synth::rig::BodyPart::Head);
    assert!(suit.markers[0].is_called("tophead") && suit.markers[1].stands_for.as_deref() == Some("LKNE"));
    assert_eq!(MarkerSet::from_json(&suit.to_json(&rig), &rig).unwrap(), suit);
    // Either a segment or influences; a label names one marker.
    let both = r#"{"name": "s", "rig": "body24", "markers": [{"name": "A", "segment": "head",
        "influences": [{"joint": "head", "weight": 1, "offset": [0, 0, 0]}]}]}"#;
    assert!(MarkerSet::from_json(both, &rig).unwrap_err().to_string().contains("not both"));
    let twice = r#"{"name": "s", "rig": "body24", "markers": [{"name": "A", "segment": "head"},
        {"name": "B", "aliases": ["a"], "segment": "head"}]}"#;
    assert_eq!(MarkerSet::from_json(twice, &rig).unwrap_err().to_string(), "markers `A` and `B` share a name or alias");
}
