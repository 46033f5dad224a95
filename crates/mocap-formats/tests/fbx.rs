//! FBX against the shared test files: every BVH and ASF/AMC take survives write -> read
//! through our FBX writer and reader, ufbx itself (not our reader) sees the world positions
//! our forward kinematics gives, the reference FBX files read with sensible joint counts
//! or fail with a clear error, no mutation or truncation of them panics, markers keep
//! their gaps, and output is deterministic.
#![cfg(feature = "fbx")]

use mocap_core::{LengthUnit, MarkerTake, Motion, Skeleton, UpAxis, Vec3};
use mocap_formats::{Error, ReadOptions, Scene, SkeletalFile, WriteOptions, amc, bvh, fbx};
use mocap_testdata::{files, name, shared};
use std::collections::HashMap;
use std::path::Path;

/// Largest distance between two joint positions that are the same, in metres (0.1 mm).
const TOLERANCE: f32 = 1e-4;

/// Every BVH and ASF/AMC take of the test data, read with our readers.
fn sources(dir: &Path) -> Vec<(String, SkeletalFile)> {
    let mut out: Vec<(String, SkeletalFile)> = files(&dir.join("bvh"), ".bvh")
        .iter()
        .map(|p| (name(p), bvh::read_bytes(&std::fs::read(p).unwrap(), &ReadOptions::default()).unwrap()))
        .collect();
    for (asf, amc) in [("cmu_11.asf", "cmu_11_01.amc"), ("hdm05_HDM_dg.asf", "hdm05_HDM_dg_06-03_03_120.amc")] {
        let d = dir.join("asf_amc");
        let f = amc::read_amc(
            &std::fs::read(d.join(asf)).unwrap(),
            &std::fs::read(d.join(amc)).unwrap(),
            &ReadOptions::default(),
        )
        .unwrap();
        out.push((amc.to_string(), f));
    }
    out
}

fn write_fbx(skeleton: &Skeleton, motion: &Motion, markers: Option<&MarkerTake>, options: &WriteOptions) -> Vec<u8> {
    let mut out = std::io::Cursor::new(Vec::new());
    fbx::write(&Scene { skeleton: Some((skeleton, motion)), markers }, &mut out, options).unwrap();
    out.into_inner()
}

/// World positions of every joint and every end site, by name.
fn world(skeleton: &Skeleton, motion: &Motion, frame: usize) -> HashMap<String, Vec3> {
    let w = motion.world_transforms(skeleton, frame);
    let mut out = HashMap::new();
    for (j, (r, p)) in skeleton.joints.iter().zip(&w) {
        out.insert(j.name.clone(), *p);
        if let Some(e) = j.end_site {
            out.insert(format!("{}_end", j.name), *p + *r * e);
        }
    }
    out
}

/// Every 10th frame and the last.
fn checked_frames(frames: usize) -> impl Iterator<Item = usize> {
    (0..frames).step_by(10).chain(frames.checked_sub(1))
}

/// The largest distance between two poses over the checked frames.
fn max_error(a: (&Skeleton, &Motion), b: (&Skeleton, &Motion)) -> f32 {
    let mut worst = 0.0f32;
    for f in checked_frames(a.1.frame_count()) {
        let (wa, wb) = (world(a.0, a.1, f), world(b.0, b.1, f));
        assert_eq!(wa.len(), wb.len(), "frame {f}: joint and end-site counts differ");
        for (k, p) in &wa {
            let q = wb.get(k).unwrap_or_else(|| panic!("`{k}` is missing after the round trip"));
            worst = worst.max((*p - *q).length());
        }
    }
    worst
}

#[test]
fn bvh_and_amc_takes_survive_fbx_write_and_read() {
    let Some(dir) = shared("testdata") else {
        return;
    };
    let all = sources(&dir);
    assert_eq!(all.len(), 11);
    let mut report = String::new();
    for (file, src) in &all {
        let bytes = write_fbx(&src.skeleton, &src.motion, None, &WriteOptions::default());
        let back = fbx::read_bytes(&bytes, &ReadOptions::default()).unwrap_or_else(|e| panic!("{file}: {e}"));
        back.skeleton.validate().unwrap();
        assert_eq!(back.skeleton.len(), src.skeleton.len(), "{file}");
        assert_eq!(back.motion.frame_count(), src.motion.frame_count(), "{file}");
        assert_eq!(back.motion.frame_rate, src.motion.frame_rate, "{file}");
        assert_eq!(back.source.unit, LengthUnit::Centimetre, "{file}");
        assert_eq!(back.source.up, UpAxis::Y, "{file}");
        assert!(back.markers.is_none());
        let e = max_error((&src.skeleton, &src.motion), (&back.skeleton, &back.motion));
        report += &format!(
            "{file}: {} joints, {} frames, {} bytes, max error {:.2e} m\n",
            src.skeleton.len(),
            src.motion.frame_count(),
            bytes.len(),
            e
        );
        assert!(e < TOLERANCE, "{file}: {e} m");
        // Joints keep their names, parents and (where not rotated at rest) offsets.
        for (a, b) in src.skeleton.joints.iter().zip(&back.skeleton.joints) {
            assert_eq!((&a.name, a.parent), (&b.name, b.parent), "{file}");
            assert!((a.offset - b.offset).length() < TOLERANCE, "{file}: {} {} vs {}", a.name, a.offset, b.offset);
        }
    }
    eprintln!("{report}");
}

#[test]
fn other_units_and_axes_round_trip() {
    let Some(dir) = shared("testdata") else {
        return;
    };
    let src = bvh::read_bytes(
        &std::fs::read(dir.join("bvh/cmu_131_03_cmuconvert-max.bvh")).unwrap(),
        &ReadOptions::default(),
    )
    .unwrap();
    for (unit, up) in [
        (LengthUnit::Metre, UpAxis::Z),
        (LengthUnit::Millimetre, UpAxis::X),
        (LengthUnit::Inch, UpAxis::Y),
        (LengthUnit::Acclaim, UpAxis::Y),
    ] {
        let bytes = write_fbx(
            &src.skeleton,
            &src.motion,
            None,
            &WriteOptions { unit: Some(unit), up: Some(up), ..Default::default() },
        );
        let back = fbx::read_bytes(&bytes, &ReadOptions::default()).unwrap();
        assert_eq!((back.source.unit, back.source.up), (unit, up));
        let e = max_error((&src.skeleton, &src.motion), (&back.skeleton, &back.motion));
        assert!(e < TOLERANCE, "{unit} {up}: {e} m");
        // Overriding what the file declares with what it declares changes nothing.
        let same = fbx::read_bytes(&bytes, &ReadOptions { unit: Some(unit), up: Some(up) }).unwrap();
        let e = max_error((&src.skeleton, &src.motion), (&same.skeleton, &same.motion));
        assert!(e < TOLERANCE, "{unit} {up} overridden: {e} m");
    }
    // A wrong override scales the take: read centimetres as millimetres.
    let bytes = write_fbx(&src.skeleton, &src.motion, None, &WriteOptions::default());
    let small =
        fbx::read_bytes(&bytes, &ReadOptions { unit: Some(LengthUnit::Millimetre), ..Default::default() }).unwrap();
    let (a, b) = (src.motion.world_positions(&src.skeleton, 0), small.motion.world_positions(&small.skeleton, 0));
    assert!(a.iter().zip(&b).all(|(a, b)| (*a * 0.1 - *b).length() < TOLERANCE));
}

/// ufbx's world transform of a node, as a position in metres, Z up.
fn ufbx_position(node: &ufbx::Node) -> Vec3 {
    let m = &node.node_to_world;
    Vec3::new(m.m03 as f32, m.m13 as f32, m.m23 as f32)
}

#[test]
fn ufbx_evaluates_the_positions_our_kinematics_gives() {
    let Some(dir) = shared("testdata") else {
        return;
    };
    for (file, src) in sources(&dir) {
        let bytes = write_fbx(&src.skeleton, &src.motion, None, &WriteOptions::default());
        let opts = ufbx::LoadOpts {
            target_axes: ufbx::CoordinateAxes {
                right: ufbx::CoordinateAxis::PositiveX,
                up: ufbx::CoordinateAxis::PositiveZ,
                front: ufbx::CoordinateAxis::NegativeY,
            },
            target_unit_meters: 1.0,
            ..Default::default()
        };
        let scene = ufbx::load_memory(&bytes, opts).unwrap_or_else(|e| panic!("{file}: {}", &*e.description));
        assert_eq!(scene.anim_stacks.len(), 1);
        let stack = &scene.anim_stacks[0];
        let frames = src.motion.frame_count();
        assert!((stack.time_end - (frames - 1) as f64 / src.motion.frame_rate).abs() < 1e-9, "{file}");
        for f in [0, frames / 3, frames / 2, frames - 1] {
            let t = f as f64 / src.motion.frame_rate;
            let evaluated = ufbx::evaluate_scene(&scene, &stack.anim, t, ufbx::EvaluateOpts::default()).unwrap();
            let ours = src.motion.world_transforms(&src.skeleton, f);
            for (j, joint) in src.skeleton.joints.iter().enumerate() {
                let node = ufbx::find_node(&evaluated, &joint.name)
                    .unwrap_or_else(|| panic!("{file}: no node {}", joint.name));
                assert!(node.bone.is_some(), "{file}: {} is not a bone", joint.name);
                let d = (ufbx_position(node) - ours[j].1).length();
                assert!(d < TOLERANCE, "{file} frame {f} {}: {d} m", joint.name);
                if let Some(e) = joint.end_site {
                    let tip = ufbx::find_node(&evaluated, &format!("{}_end", joint.name)).unwrap();
                    let d = (ufbx_position(tip) - (ours[j].1 + ours[j].0 * e)).length();
                    assert!(d < TOLERANCE, "{file} frame {f} {} end: {d} m", joint.name);
                }
            }
        }
        // The bind pose holds the rest pose.
        let pose = scene.poses.iter().find(|p| p.is_bind_pose).expect("a bind pose");
        let rest = src.skeleton.rest_positions();
        for (j, joint) in src.skeleton.joints.iter().enumerate() {
            let bp = pose.bone_poses.iter().find(|b| b.bone_node.element.name == joint.name.as_str()).unwrap();
            let m = &bp.bone_to_world;
            let d = (Vec3::new(m.m03 as f32, m.m13 as f32, m.m23 as f32) - rest[j]).length();
            assert!(d < TOLERANCE, "{file}: bind pose of {}: {d} m", joint.name);
        }
    }
}

#[test]
fn writing_twice_gives_identical_bytes() {
    let Some(dir) = shared("testdata") else {
        return;
    };
    let src =
        bvh::read_bytes(&std::fs::read(dir.join("bvh/bandai1_walk_normal_002.bvh")).unwrap(), &ReadOptions::default())
            .unwrap();
    let a = write_fbx(&src.skeleton, &src.motion, None, &WriteOptions::default());
    let b = write_fbx(&src.skeleton, &src.motion, None, &WriteOptions::default());
    assert!(a == b);
    assert!(a.starts_with(b"Kaydara FBX Binary  \0\x1a\0"));
    assert_eq!(u32::from_le_bytes(a[23..27].try_into().unwrap()), 7400);
}

/// A two-marker take with gaps: one marker unseen at the start and in the middle, one
/// always seen.
fn markers_with_gaps(frames: usize, rate: f64) -> MarkerTake {
    let mut take = MarkerTake::new(rate, vec!["Subject:LFHD".into(), "RFHD".into()], frames);
    for f in 0..frames {
        let t = f as f32 / rate as f32;
        if !(f < 3 || (10..15).contains(&f)) {
            take.set_position(f, 0, Vec3::new(0.1 + t, 0.2, 1.6 + 0.1 * t.sin()));
        }
        take.set_position(f, 1, Vec3::new(-0.1, 0.2 - t, 1.6));
    }
    take
}

#[test]
fn markers_keep_positions_and_gaps() {
    let Some(dir) = shared("testdata") else {
        return;
    };
    let src =
        bvh::read_bytes(&std::fs::read(dir.join("bvh/fairmotion_sinusoidal.bvh")).unwrap(), &ReadOptions::default())
            .unwrap();
    let frames = src.motion.frame_count();
    let take = markers_with_gaps(frames, src.motion.frame_rate);
    for scene in [
        Scene { skeleton: Some((&src.skeleton, &src.motion)), markers: Some(&take) },
        Scene { skeleton: None, markers: Some(&take) },
    ] {
        let mut bytes = std::io::Cursor::new(Vec::new());
        fbx::write(&scene, &mut bytes, &WriteOptions::default()).unwrap();
        let bytes = bytes.into_inner();
        let back = fbx::read_bytes(&bytes, &ReadOptions::default()).unwrap();
        assert_eq!(back.skeleton.len(), if scene.skeleton.is_some() { src.skeleton.len() } else { 0 });
        let m = back.markers.expect("markers");
        assert_eq!(m.labels, take.labels);
        assert_eq!(m.frame_count(), frames);
        assert_eq!(m.frame_rate, take.frame_rate);
        assert_eq!(m.valid, take.valid);
        // What was read writes again, an empty skeleton being no skeleton.
        let again = Scene { skeleton: Some((&back.skeleton, &back.motion)), markers: Some(&m) };
        fbx::write(&again, &mut std::io::Cursor::new(Vec::new()), &WriteOptions::default()).unwrap();
        for f in 0..frames {
            for k in 0..2 {
                if let (Some(a), Some(b)) = (take.position(f, k), m.position(f, k)) {
                    assert!((a - b).length() < TOLERANCE, "frame {f} marker {k}: {a} vs {b}");
                }
            }
        }
    }
    // Nothing to write is an error, not an empty file.
    let e = fbx::write(&Scene::default(), &mut std::io::Cursor::new(Vec::new()), &WriteOptions::default()).unwrap_err();
    assert!(matches!(e, Error::Unsupported { .. }), "{e}");
}

/// Joint counts of the reference files: (joints at least, at most); `None` for files
/// without bones, which must fail with `Error::Unsupported`.
fn expected_joints(file: &str) -> Option<(usize, usize)> {
    match file {
        "isaacgym_cmu_07_01.fbx" => Some((30, 40)),
        "lafan1resolved_Geno.fbx" => Some((75, 75)),
        "threejs_mixamo_Flair.fbx" => Some((52, 68)),
        "assimp_animation_with_skeleton.fbx" => Some((10, 17)),
        "ufbx_blender_279_sausage_7400_binary.fbx"
        | "ufbx_maya_game_sausage_7500_binary_wiggle.fbx"
        | "ufbx_maya_game_sausage_7500_ascii_deform.fbx" => Some((3, 5)),
        _ => None,
    }
}

#[test]
fn reference_files_read_with_sensible_skeletons_or_fail_clearly() {
    let Some(dir) = shared("testdata/fbx") else {
        return;
    };
    let all = files(&dir, ".fbx");
    assert_eq!(all.len(), 16);
    let mut report = String::new();
    for path in &all {
        let file = name(path);
        let result = fbx::read_bytes(&std::fs::read(path).unwrap(), &ReadOptions::default());
        match (expected_joints(&file), result) {
            (Some((lo, hi)), Ok(f)) => {
                f.skeleton.validate().unwrap();
                let n = f.skeleton.len();
                report += &format!(
                    "{file}: {n} joints ({} end sites), {} frames at {} fps, {} {}, root `{}`, {} warnings\n",
                    f.skeleton.joints.iter().filter(|j| j.end_site.is_some()).count(),
                    f.motion.frame_count(),
                    f.motion.frame_rate,
                    f.source.unit,
                    f.source.up,
                    f.skeleton.joints[0].name,
                    f.warnings.0.len()
                );
                assert!((lo..=hi).contains(&n), "{file}: {n} joints");
                assert!(f.motion.frame_count() >= 1);
                assert!(f.motion.rotations.iter().all(|q| q.is_finite() && (q.length() - 1.0).abs() < 1e-4));
                assert!(f.motion.translations.iter().all(|t| t.is_finite()));
                // The human figures are human-sized, not centimetres read as metres. (The
                // assimp and sausage scenes are test rigs of any size, and IsaacGym's CMU
                // take is 24 m tall: its armature scales CMU units by 100 in a cm file.)
                let p = f.motion.world_positions(&f.skeleton, 0);
                let (lo, hi) = p.iter().fold((Vec3::MAX, Vec3::MIN), |(a, b), p| (a.min(*p), b.max(*p)));
                let size = (hi - lo).max_element();
                if ["lafan1", "threejs_mixamo"].iter().any(|h| file.starts_with(h)) {
                    assert!(size > 1.0 && size < 2.5, "{file}: extent {size} m");
                }
            }
            (None, Err(e)) => {
                report += &format!("{file}: {e}\n");
                assert!(
                    matches!(&e, Error::Unsupported { reason, .. } if reason.contains("no skeleton")),
                    "{file}: {e}"
                );
            }
            (want, got) => panic!("{file}: expected {want:?}, got {:?}", got.map(|f| f.skeleton.len())),
        }
    }
    eprintln!("{report}");
}

#[test]
fn lafan1_geno_fbx_and_bvh_hold_the_same_rig() {
    let Some(dir) = shared("testdata") else {
        return;
    };
    let f = fbx::read_bytes(&std::fs::read(dir.join("fbx/lafan1resolved_Geno.fbx")).unwrap(), &ReadOptions::default())
        .unwrap();
    let b =
        bvh::read_bytes(&std::fs::read(dir.join("bvh/lafan1resolved_Geno_bind.bvh")).unwrap(), &ReadOptions::default())
            .unwrap();
    assert_eq!(f.skeleton.len(), b.skeleton.len());
    // The FBX rests in a T pose, the BVH in an A pose: compare what does not depend on the
    // pose, the hierarchy and every bone's length, and the hips' height.
    for j in &b.skeleton.joints {
        let k = &f.skeleton.joints[f.skeleton.index(&j.name).unwrap_or_else(|| panic!("no {}", j.name))];
        let parent = |s: &Skeleton, p: Option<usize>| p.map(|p| s.joints[p].name.clone());
        assert_eq!(parent(&f.skeleton, k.parent), parent(&b.skeleton, j.parent), "{}", j.name);
        // (A root's offset is where it stands, which is pose.)
        if j.parent.is_some() {
            assert!(
                (k.offset.length() - j.offset.length()).abs() < TOLERANCE,
                "{}: {} vs {}",
                j.name,
                k.offset.length(),
                j.offset.length()
            );
        }
    }
    let hips = |s: &SkeletalFile| s.motion.world_positions(&s.skeleton, 0)[s.skeleton.index("Hips").unwrap()].z;
    assert!((hips(&f) - hips(&b)).abs() < 1e-3, "{} vs {}", hips(&f), hips(&b));
}

/// A small deterministic generator, so failures reproduce.
struct Lcg(u64);

impl Lcg {
    fn below(&mut self, n: usize) -> usize {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((self.0 >> 33) as usize) % n.max(1)
    }
}

#[test]
fn mutated_and_truncated_files_never_panic() {
    let Some(dir) = shared("testdata") else {
        return;
    };
    let mut inputs: Vec<(String, Vec<u8>)> =
        files(&dir.join("fbx"), ".fbx").iter().map(|p| (name(p), std::fs::read(p).unwrap())).collect();
    let src =
        bvh::read_bytes(&std::fs::read(dir.join("bvh/fairmotion_sinusoidal.bvh")).unwrap(), &ReadOptions::default())
            .unwrap();
    let take = markers_with_gaps(src.motion.frame_count(), src.motion.frame_rate);
    inputs.push(("ours".into(), write_fbx(&src.skeleton, &src.motion, Some(&take), &WriteOptions::default())));
    let mut rng = Lcg(17);
    let (mut ok, mut failed) = (0, 0);
    for (file, bytes) in &inputs {
        for i in 0..100 {
            let mut b = bytes.clone();
            if i % 4 == 0 {
                b.truncate(rng.below(bytes.len()));
            } else {
                for _ in 0..1 + rng.below(8) {
                    let at = rng.below(b.len());
                    b[at] = match rng.below(3) {
                        0 => rng.below(256) as u8,
                        1 => b[at] ^ 0x80,
                        _ => 0xff,
                    };
                }
            }
            let r = std::panic::catch_unwind(|| fbx::read_bytes(&b, &ReadOptions::default()));
            match r {
                Ok(Ok(_)) => ok += 1,
                Ok(Err(_)) => failed += 1,
                Err(_) => panic!("{file}: mutation {i} panicked"),
            }
        }
    }
    eprintln!("{ok} mutated files read, {failed} rejected");
}

#[test]
fn a_small_file_cannot_ask_for_endless_frames() {
    let Some(dir) = shared("testdata") else {
        return;
    };
    let src =
        bvh::read_bytes(&std::fs::read(dir.join("bvh/fairmotion_sinusoidal.bvh")).unwrap(), &ReadOptions::default())
            .unwrap();
    let mut bytes = write_fbx(&src.skeleton, &src.motion, None, &WriteOptions::default());
    // Stretch the take's end (stack, takes and global time span) to 23 days.
    let stop = ((src.motion.frame_count() - 1) as f64 / src.motion.frame_rate * 46_186_158_000.0).round() as i64;
    let (old, new) = (stop.to_le_bytes(), (stop * 1_000_000).to_le_bytes());
    let mut at = 0;
    while let Some(i) = bytes[at..].windows(8).position(|w| w == old) {
        bytes[at + i..at + i + 8].copy_from_slice(&new);
        at += i + 8;
    }
    let e = fbx::read_bytes(&bytes, &ReadOptions::default()).unwrap_err();
    assert!(matches!(e, Error::Limit { .. }), "{e}");
}
