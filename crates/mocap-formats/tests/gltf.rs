//! glTF reader and writer: the reference files in `../shared/testdata/gltf`, round trips
//! from the BVH corpus, an FK check of our GLB that bypasses our reader, the Khronos
//! validator over every file written, and hostile input. Missing test data or a missing
//! validator is reported as SKIPPED (set MOCAP_TEST_GLTF_VALIDATOR=1 to fail instead).

use glam::{Mat4, Quat as GQuat, Vec3 as GVec3};
use mocap_core::{Joint, MarkerTake, Motion, Quat, Skeleton, UpAxis, Vec3};
use mocap_formats::{Error, ReadOptions, Scene, SkeletalFile, WriteOptions, bvh, gltf};

use std::path::{Path, PathBuf};
use std::process::Command;

/// Position tolerance of every comparison: 0.1 mm.
const TOLERANCE: f32 = 1e-4;

fn testdata(dir: &str) -> Option<PathBuf> {
    mocap_testdata::shared(&format!("testdata/{dir}"))
}

fn files(dir: &str, extensions: &[&str]) -> Vec<PathBuf> {
    let Some(dir) = testdata(dir) else { return Vec::new() };
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| extensions.iter().any(|x| e.eq_ignore_ascii_case(x))))
        .collect();
    files.sort();
    files
}

fn write(scene: &Scene, binary: bool) -> Vec<u8> {
    let mut out = Vec::new();
    gltf::write(scene, binary, &mut out, &WriteOptions::default()).unwrap();
    out
}

fn read(bytes: &[u8]) -> SkeletalFile {
    gltf::read_bytes(bytes, &ReadOptions::default()).unwrap()
}

/// Whether two unit quaternions are one rotation, to about 20 µrad (glam's
/// `angle_between` loses precision near zero).
fn same_rotation(a: Quat, b: Quat) -> bool {
    (a - b).length().min((a + b).length()) < 1e-5
}

/// The largest distance between the two motions' world joint positions over all frames.
fn worst_distance(a: (&Skeleton, &Motion), b: (&Skeleton, &Motion)) -> f32 {
    assert_eq!(a.1.frame_count(), b.1.frame_count(), "frame counts");
    let mut worst = 0.0f32;
    for f in 0..a.1.frame_count() {
        let (pa, pb) = (a.1.world_positions(a.0, f), b.1.world_positions(b.0, f));
        for (p, q) in pa.iter().zip(&pb) {
            worst = worst.max(p.distance(*q));
        }
    }
    worst
}

/// Runs the Khronos validator (tests/js) over the files, asserting zero errors.
struct Validator {
    dir: tempfile::TempDir,
    files: Vec<PathBuf>,
}

impl Validator {
    fn new() -> Validator {
        Validator { dir: tempfile::tempdir().unwrap(), files: Vec::new() }
    }

    /// Keeps a written file to validate at the end.
    fn add(&mut self, name: &str, bytes: &[u8]) {
        let path = self.dir.path().join(name);
        std::fs::write(&path, bytes).unwrap();
        self.files.push(path);
    }

    fn run(self) {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let script = root.join("tests/js/validate.mjs");
        let installed = root.join("tests/js/node_modules/gltf-validator").is_dir();
        let node = Command::new("node").arg("--version").output().is_ok_and(|o| o.status.success());
        if !(installed && node) {
            let why = if node {
                "tests/js/node_modules/gltf-validator is missing (npm ci in tests/js)"
            } else {
                "node is missing"
            };
            if std::env::var("MOCAP_TEST_GLTF_VALIDATOR").as_deref() == Ok("1") {
                panic!("MOCAP_TEST_GLTF_VALIDATOR=1 but {why}");
            }
            eprintln!("SKIPPED: Khronos glTF validation of {} files: {why}", self.files.len());
            return;
        }
        let out = Command::new("node").arg(&script).args(&self.files).output().unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout);
        let mut checked = 0;
        for line in stdout.lines() {
            let report: serde_json::Value = serde_json::from_str(line).unwrap();
            let errors = report["numErrors"].as_u64().unwrap();
            assert_eq!(errors, 0, "validator errors: {line}");
            if report["numWarnings"].as_u64().unwrap() > 0 {
                eprintln!("validator warnings: {line}");
            }
            checked += 1;
        }
        assert!(out.status.success(), "validator failed: {stdout}{}", String::from_utf8_lossy(&out.stderr));
        assert_eq!(checked, self.files.len(), "one report per file: {stdout}");
        eprintln!("validated {checked} files: 0 errors");
    }
}

#[test]
fn reference_files_read_with_their_joint_counts() {
    let expected = [
        ("assimp_simple_skin.gltf", 2),
        ("bevy_Fox.glb", 24),
        ("bevy_SimpleSkin.gltf", 2),
        ("khronos_CesiumMan.glb", 19),
        ("threejs_RobotExpressive.glb", 43),
    ];
    let files = files("gltf", &["gltf", "glb"]);
    for path in &files {
        let name = path.file_name().unwrap().to_str().unwrap();
        let file = match gltf::read_bytes(&std::fs::read(path).unwrap(), &ReadOptions::default()) {
            Ok(file) => file,
            Err(e) => panic!("{name}: {e}"),
        };
        let (s, m) = (&file.skeleton, &file.motion);
        s.validate().unwrap();
        eprintln!(
            "{name}: {} joints, {} frames at {} fps; warnings: {:?}",
            s.len(),
            m.frame_count(),
            m.frame_rate,
            file.warnings.iter().map(|w| w.to_string()).collect::<Vec<_>>()
        );
        if let Some(&(_, joints)) = expected.iter().find(|(n, _)| *n == name) {
            assert_eq!(s.len(), joints, "{name}");
        }
        assert!(m.frame_count() > 1, "{name}: the animation has frames");
        assert!(m.translations.iter().all(|t| t.is_finite()) && m.rotations.iter().all(|q| q.is_normalized()));
    }
}

/// Read into Z up, standing figures are tallest along Z and the Fox longest along Y.
#[test]
fn characters_stand_along_z() {
    let Some(dir) = testdata("gltf") else { return };
    for name in ["khronos_CesiumMan.glb", "threejs_RobotExpressive.glb", "bevy_Fox.glb"] {
        let file = read(&std::fs::read(dir.join(name)).unwrap());
        let rest: Vec<Vec3> = file.motion.world_positions(&file.skeleton, 0);
        let (lo, hi) = rest.iter().fold((Vec3::MAX, Vec3::MIN), |(lo, hi), p| (lo.min(*p), hi.max(*p)));
        let extent = hi - lo;
        if name == "bevy_Fox.glb" {
            // Modelled about a hundred units long, in no particular unit.
            assert!(extent.y > extent.z && extent.y > extent.x, "{name}: {extent}");
        } else {
            assert!((0.5..5.0).contains(&extent.z), "{name}: not human-sized: {extent}");
            assert!(extent.z > extent.y && extent.z > 0.5 * extent.x, "{name}: {extent}");
        }
    }
}

#[test]
fn bvh_round_trips_through_glb_and_gltf() {
    let mut validator = Validator::new();
    for path in files("bvh", &["bvh"]) {
        let name = path.file_name().unwrap().to_str().unwrap().to_owned();
        let source = bvh::read_bytes(&std::fs::read(&path).unwrap(), &ReadOptions::default()).unwrap();
        let scene = Scene { skeleton: Some((&source.skeleton, &source.motion)), markers: None };
        for binary in [true, false] {
            let bytes = write(&scene, binary);
            let back = read(&bytes);
            let ext = if binary { "glb" } else { "gltf" };
            assert_eq!(back.motion.frame_count(), source.motion.frame_count(), "{name}.{ext}");
            assert_eq!(back.motion.frame_rate, source.motion.frame_rate, "{name}.{ext}");
            let names: Vec<&str> = back.skeleton.joints.iter().map(|j| j.name.as_str()).collect();
            let source_names: Vec<&str> = source.skeleton.joints.iter().map(|j| j.name.as_str()).collect();
            assert_eq!(names, source_names, "{name}.{ext}");
            // End sites come back from their `<joint>_end` leaves (issue 11).
            for (a, b) in source.skeleton.joints.iter().zip(&back.skeleton.joints) {
                let (x, y) = (a.end_site, b.end_site);
                assert_eq!(x.is_some(), y.is_some(), "{name}.{ext}: {} end site", a.name);
                if let (Some(x), Some(y)) = (x, y) {
                    assert!(x.distance(y) < TOLERANCE, "{name}.{ext}: {} end site {x} vs {y}", a.name);
                }
            }
            let worst = worst_distance((&source.skeleton, &source.motion), (&back.skeleton, &back.motion));
            assert!(worst < TOLERANCE, "{name}.{ext}: joints move {worst} m");
            assert!(back.warnings.is_empty(), "{name}.{ext}: {:?}", back.warnings);
            validator.add(&format!("{name}.{ext}"), &bytes);
        }
    }
    validator.run();
}

#[test]
fn reference_files_round_trip() {
    let mut validator = Validator::new();
    for path in files("gltf", &["gltf", "glb"]) {
        let name = path.file_name().unwrap().to_str().unwrap().to_owned();
        let first = read(&std::fs::read(&path).unwrap());
        for binary in [true, false] {
            let bytes = write(&Scene { skeleton: Some((&first.skeleton, &first.motion)), markers: None }, binary);
            let back = read(&bytes);
            let worst = worst_distance((&first.skeleton, &first.motion), (&back.skeleton, &back.motion));
            assert!(worst < TOLERANCE, "{name}: joints move {worst} m");
            assert_eq!(back.motion.frame_rate, first.motion.frame_rate, "{name}");
            validator.add(&format!("{name}.{}", if binary { "glb" } else { "gltf" }), &bytes);
        }
    }
    validator.run();
}

/// The accessor's floats, read straight from our GLB's BIN chunk (tightly packed f32).
fn floats(accessor: &::gltf::Accessor, blob: &[u8]) -> Vec<f32> {
    let view = accessor.view().unwrap();
    let start = view.offset() + accessor.offset();
    let len = accessor.count() * accessor.dimensions().multiplicity();
    blob[start..start + 4 * len].chunks_exact(4).map(|b| f32::from_le_bytes(b.try_into().unwrap())).collect()
}

/// World positions from our GLB with the `gltf` crate and glam matrices, bypassing our
/// reader: they must be the source's FK positions turned from Y up to Z up.
#[test]
fn glb_world_matrices_match_forward_kinematics() {
    let Some(dir) = testdata("bvh") else { return };
    let source =
        bvh::read_bytes(&std::fs::read(dir.join("bandai1_walk_normal_002.bvh")).unwrap(), &ReadOptions::default())
            .unwrap();
    let (skeleton, motion) = (&source.skeleton, &source.motion);
    let bytes = write(&Scene { skeleton: Some((skeleton, motion)), markers: None }, true);
    let file = ::gltf::Gltf::from_slice(&bytes).unwrap();
    let blob = file.blob.as_deref().unwrap();
    let nodes: Vec<::gltf::Node> = file.nodes().collect();
    let mut parent = vec![None; nodes.len()];
    for n in &nodes {
        for c in n.children() {
            parent[c.index()] = Some(n.index());
        }
    }
    // Per node: rest TRS, overridden per key by the channels.
    let mut trs: Vec<Vec<(GVec3, GQuat, GVec3)>> = Vec::new();
    let frames = motion.frame_count();
    for n in &nodes {
        let (t, r, s) = n.transform().decomposed();
        trs.push(vec![(GVec3::from(t), GQuat::from_array(r), GVec3::from(s)); frames]);
    }
    let anim = file.animations().next().unwrap();
    for ch in anim.channels() {
        let times = floats(&ch.sampler().input(), blob);
        assert_eq!(times.len(), frames);
        assert!(times.iter().enumerate().all(|(f, t)| *t == (f as f64 / motion.frame_rate) as f32));
        let values = floats(&ch.sampler().output(), blob);
        let node = ch.target().node().index();
        for f in 0..frames {
            match ch.target().property() {
                ::gltf::animation::Property::Translation => trs[node][f].0 = GVec3::from_slice(&values[3 * f..]),
                ::gltf::animation::Property::Rotation => trs[node][f].1 = GQuat::from_slice(&values[4 * f..]),
                _ => panic!("unexpected channel"),
            }
        }
    }
    let skin = file.skins().next().unwrap();
    let joints: Vec<usize> = skin.joints().map(|j| j.index()).collect();
    // The joints, then one static leaf joint `<joint>_end` per end site (issue 11).
    let ends: Vec<usize> = (0..skeleton.len()).filter(|&k| skeleton.joints[k].end_site.is_some()).collect();
    assert!(!ends.is_empty());
    assert_eq!(joints.len(), skeleton.len() + ends.len());
    for (e, &k) in ends.iter().enumerate() {
        let node = &nodes[joints[skeleton.len() + e]];
        assert_eq!(node.name().unwrap(), format!("{}_end", skeleton.joints[k].name));
        assert_eq!(parent[node.index()], Some(joints[k]));
    }
    let ibm = floats(&skin.inverse_bind_matrices().unwrap(), blob);
    for f in [0, frames / 3, frames / 2, frames - 1] {
        let world = |mut i: usize| {
            let mut m = Mat4::IDENTITY;
            loop {
                let (t, r, s) = trs[i][f];
                m = Mat4::from_scale_rotation_translation(s, r, t) * m;
                match parent[i] {
                    Some(p) => i = p,
                    None => break m,
                }
            }
        };
        let expected = motion.world_positions(skeleton, f);
        for (k, &node) in joints.iter().take(skeleton.len()).enumerate() {
            assert_eq!(nodes[node].name(), Some(skeleton.joints[k].name.as_str()));
            let p = UpAxis::Y.to_z_up(world(node).w_axis.truncate());
            assert!(p.distance(expected[k]) < TOLERANCE, "frame {f} joint {k}: {p} vs {}", expected[k]);
        }
        if f == 0 {
            // Inverse bind matrices undo the rest pose: rest world × IBM = identity.
            let rest = skeleton.rest_positions();
            for (k, p) in rest.iter().enumerate() {
                let m = Mat4::from_cols_slice(&ibm[16 * k..16 * k + 16]);
                let at = m.transform_point3(UpAxis::Y.from_z_up(*p));
                assert!(at.length() < 1e-5, "joint {k}: IBM maps its rest position to {at}");
            }
        }
    }
}

/// The buffers of a reference file: its GLB BIN chunk or base64 data: URIs.
fn buffers(file: &::gltf::Gltf) -> Vec<Vec<u8>> {
    use base64::Engine as _;
    file.buffers()
        .map(|b| match b.source() {
            ::gltf::buffer::Source::Bin => file.blob.clone().unwrap(),
            ::gltf::buffer::Source::Uri(uri) => {
                let data = uri.split_once(";base64,").unwrap().1;
                base64::engine::general_purpose::STANDARD.decode(data).unwrap()
            }
        })
        .collect()
}

/// A float accessor's values, honouring its view's stride.
fn strided_floats(accessor: &::gltf::Accessor, buffers: &[Vec<u8>]) -> Vec<f32> {
    assert_eq!(accessor.data_type(), ::gltf::accessor::DataType::F32);
    let view = accessor.view().unwrap();
    let data = &buffers[view.buffer().index()][view.offset()..];
    let dims = accessor.dimensions().multiplicity();
    let stride = view.stride().unwrap_or(4 * dims);
    (0..accessor.count())
        .flat_map(|i| (0..dims).map(move |c| accessor.offset() + i * stride + 4 * c))
        .map(|at| f32::from_le_bytes(data[at..at + 4].try_into().unwrap()))
        .collect()
}

/// Each reference file's first-skin joints at the animation's first key (where every
/// channel holds its first value), from glam matrices over the whole node tree (Y up
/// turned to Z up): our reader's frame 0 must agree, which checks how it folds rest
/// rotations, scales and non-joint ancestors.
#[test]
fn reference_files_match_independent_world_matrices_at_the_first_key() {
    use ::gltf::animation::{Interpolation, Property};
    for path in files("gltf", &["gltf", "glb"]) {
        let name = path.file_name().unwrap().to_str().unwrap().to_owned();
        let bytes = std::fs::read(&path).unwrap();
        let file = ::gltf::Gltf::from_slice(&bytes).unwrap();
        let buffers = buffers(&file);
        let mut trs: Vec<(GVec3, GQuat, GVec3)> = file
            .nodes()
            .map(|n| {
                let (t, r, s) = n.transform().decomposed();
                (GVec3::from(t), GQuat::from_array(r), GVec3::from(s))
            })
            .collect();
        let anim = file.animations().next().unwrap();
        for ch in anim.channels() {
            let values = strided_floats(&ch.sampler().output(), &buffers);
            // CUBICSPLINE keys are (in-tangent, value, out-tangent).
            let first = if ch.sampler().interpolation() == Interpolation::CubicSpline { 1 } else { 0 };
            let node = ch.target().node().index();
            match ch.target().property() {
                Property::Translation => trs[node].0 = GVec3::from_slice(&values[3 * first..]),
                Property::Rotation => trs[node].1 = GQuat::from_slice(&values[4 * first..]).normalize(),
                Property::Scale => trs[node].2 = GVec3::from_slice(&values[3 * first..]),
                Property::MorphTargetWeights => {}
            }
        }
        let mut parent = vec![None; trs.len()];
        for n in file.nodes() {
            for c in n.children() {
                parent[c.index()] = Some(n.index());
            }
        }
        let world = |mut i: usize| {
            let mut m = Mat4::IDENTITY;
            loop {
                let (t, r, s) = trs[i];
                m = Mat4::from_scale_rotation_translation(s, r, t) * m;
                match parent[i] {
                    Some(p) => i = p,
                    None => break UpAxis::Y.to_z_up(m.w_axis.truncate()),
                }
            }
        };
        let ours = read(&bytes);
        let positions = ours.motion.world_positions(&ours.skeleton, 0);
        let skin = file.skins().next().unwrap();
        let mut worst = 0.0f32;
        for joint in skin.joints() {
            // Our reader names unnamed nodes by index.
            let joint_name = joint.name().map_or_else(|| format!("node{}", joint.index()), str::to_owned);
            let k = ours.skeleton.index(&joint_name).unwrap();
            let want = world(joint.index());
            // Relative to the figure's size: the Fox is about a hundred units long.
            let tolerance = TOLERANCE.max(2e-6 * want.length());
            assert!(positions[k].distance(want) < tolerance, "{name}: `{joint_name}`: {} vs {want}", positions[k]);
            worst = worst.max(positions[k].distance(want));
        }
        eprintln!("{name}: frame 0 agrees with the node tree within {worst}");
    }
}

fn marker_take() -> MarkerTake {
    let mut take = MarkerTake::new(100.0, vec!["Subject:LFWT".into(), "RFWT".into(), "NEVER".into()], 50);
    for f in 0..50 {
        let t = f as f32 / 100.0;
        take.set_position(f, 0, Vec3::new(t, 0.5, 1.0 + 0.1 * t));
        // A gap in the middle and an invalid start.
        if !(20..30).contains(&f) && f > 2 {
            take.set_position(f, 1, Vec3::new(-t, 0.25, 0.9));
        }
    }
    take
}

#[test]
fn markers_round_trip_with_gaps() {
    let take = marker_take();
    let skeleton = Skeleton {
        joints: vec![
            Joint { name: "Hips".into(), parent: None, offset: Vec3::new(0.0, 0.0, 1.0), end_site: None },
            Joint { name: "Spine".into(), parent: Some(0), offset: Vec3::new(0.0, 0.0, 0.2), end_site: None },
        ],
    };
    let mut motion = Motion::rest(&skeleton, 30.0, 10);
    for f in 0..10 {
        motion.rotations[2 * f + 1] = Quat::from_rotation_x(f as f32 * 0.1);
    }
    let mut validator = Validator::new();
    for (scene, what) in [
        (Scene { skeleton: None, markers: Some(&take) }, "markers"),
        (Scene { skeleton: Some((&skeleton, &motion)), markers: Some(&take) }, "both"),
    ] {
        for binary in [true, false] {
            let bytes = write(&scene, binary);
            let back = read(&bytes);
            let markers = back.markers.as_ref().expect("markers read back");
            assert_eq!(markers.labels, take.labels);
            assert_eq!((markers.frames, markers.frame_rate), (take.frames, take.frame_rate));
            assert_eq!(markers.valid, take.valid, "{what}");
            for (i, (p, q)) in markers.positions.iter().zip(&take.positions).enumerate() {
                assert!(!take.valid[i] || p.distance(*q) < 1e-6, "{what} {i}: {p} vs {q}");
            }
            if scene.skeleton.is_some() {
                assert_eq!(back.motion.frame_rate, 30.0);
                assert!(worst_distance((&skeleton, &motion), (&back.skeleton, &back.motion)) < 1e-6);
            } else {
                assert!(back.skeleton.is_empty());
            }
            validator.add(&format!("{what}.{}", if binary { "glb" } else { "gltf" }), &bytes);
        }
    }
    validator.run();
}

/// Our .gltf as JSON, to edit as other exporters would have written it.
fn gltf_json(scene: &Scene) -> serde_json::Value {
    serde_json::from_slice(&write(scene, false)).unwrap()
}

fn two_joints() -> (Skeleton, Motion) {
    let skeleton = Skeleton {
        joints: vec![
            Joint { name: "root".into(), parent: None, offset: Vec3::new(0.1, 0.2, 0.9), end_site: None },
            Joint { name: "arm".into(), parent: Some(0), offset: Vec3::new(0.0, 0.5, 0.0), end_site: None },
        ],
    };
    let mut motion = Motion::rest(&skeleton, 24.0, 12);
    for f in 0..12 {
        motion.rotations[2 * f] = Quat::from_rotation_z(f as f32 * 0.2);
        motion.rotations[2 * f + 1] = Quat::from_rotation_y(f as f32 * -0.15);
        motion.translations[2 * f] += Vec3::new(0.05 * f as f32, 0.0, 0.0);
    }
    (skeleton, motion)
}

/// Issue 11, defect 6: end sites are written as static leaf joints `<joint>_end` and
/// folded back on read; a `_end` joint that moves, or whose parent is not its namesake,
/// stays a joint.
#[test]
fn r11_end_sites_are_leaf_joints_folded_back_on_read() {
    let (mut skeleton, motion) = two_joints();
    skeleton.joints[1].end_site = Some(Vec3::new(0.0, 0.25, 0.05));
    let scene = Scene { skeleton: Some((&skeleton, &motion)), markers: None };
    let json = gltf_json(&scene);
    let end = json["nodes"].as_array().unwrap().iter().position(|n| n["name"] == "arm_end").expect("an arm_end node");
    assert_eq!(json["skins"][0]["joints"].as_array().unwrap().len(), 3);
    assert!(json["skins"][0]["joints"].as_array().unwrap().contains(&end.into()));
    let t = &json["nodes"][end]["translation"];
    // Y up in the file: ours (0, 0.25, 0.05) is (0, 0.05, -0.25) there.
    assert_eq!(t, &serde_json::json!([0.0, 0.05, -0.25]));
    for binary in [true, false] {
        let back = read(&write(&scene, binary));
        assert_eq!(back.skeleton.len(), 2);
        let e = back.skeleton.joints[1].end_site.expect("arm's end site");
        assert!(e.distance(Vec3::new(0.0, 0.25, 0.05)) < 1e-6, "{e}");
        assert_eq!(back.skeleton.joints[0].end_site, None);
        assert!(worst_distance((&skeleton, &motion), (&back.skeleton, &back.motion)) < TOLERANCE);
    }
    // A joint that only looks like a tip: `root_end` under `arm` is not arm's; kept.
    let mut odd = skeleton.clone();
    odd.joints[1].end_site = None;
    odd.joints.push(Joint { name: "root_end".into(), parent: Some(1), offset: Vec3::X, end_site: None });
    let odd_motion = Motion::rest(&odd, 24.0, 3);
    let back = read(&write(&Scene { skeleton: Some((&odd, &odd_motion)), markers: None }, true));
    assert_eq!(back.skeleton.len(), 3);
    assert_eq!(back.skeleton.joints[1].end_site, None);
}

/// An `Armature` ancestor with a rotation and a 0.01 scale (as FBX2glTF writes one) is
/// folded into the root, so world positions are the file's.
#[test]
fn ancestor_rotation_and_scale_are_folded_into_the_root() {
    let (skeleton, motion) = two_joints();
    let mut doc = gltf_json(&Scene { skeleton: Some((&skeleton, &motion)), markers: None });
    let turn = GQuat::from_rotation_x(-std::f32::consts::FRAC_PI_2) * GQuat::from_rotation_y(0.3);
    doc["nodes"][0]["rotation"] = serde_json::json!(turn.to_array());
    doc["nodes"][0]["scale"] = serde_json::json!([0.01, 0.01, 0.01]);
    // Nor does the frame rate come from extras now: it is inferred (and snapped) from times.
    doc["animations"][0].as_object_mut().unwrap().remove("extras");
    let back = read(&serde_json::to_vec(&doc).unwrap());
    assert_eq!(back.motion.frame_rate, 24.0);
    assert!(back.warnings.iter().any(|w| w.message.contains("24 fps")), "{:?}", back.warnings);
    for f in 0..motion.frame_count() {
        let expected = motion.world_positions(&skeleton, f);
        let got = back.motion.world_positions(&back.skeleton, f);
        for (p, q) in expected.iter().zip(&got) {
            let in_file = 0.01 * (turn * UpAxis::Y.from_z_up(*p));
            let want = UpAxis::Y.to_z_up(in_file);
            assert!(want.distance(*q) < 1e-6, "frame {f}: {q} vs {want}");
        }
    }
}

/// A joint's rest rotation (which our joints cannot hold) is baked into its motion.
#[test]
fn rest_rotations_are_baked_into_the_motion() {
    let (skeleton, motion) = two_joints();
    let mut doc = gltf_json(&Scene { skeleton: Some((&skeleton, &motion)), markers: None });
    let rest = GQuat::from_rotation_z(0.7);
    doc["nodes"][2]["rotation"] = serde_json::json!(rest.to_array());
    // Without its rotation channel, the arm holds its rest rotation in every frame.
    let channels = doc["animations"][0]["channels"].as_array_mut().unwrap();
    channels.retain(|c| !(c["target"]["node"] == 2 && c["target"]["path"] == "rotation"));
    let back = read(&serde_json::to_vec(&doc).unwrap());
    let r = UpAxis::Y.rotation_to_z_up();
    let want = r * rest * r.inverse();
    for f in 0..motion.frame_count() {
        let (root, arm) = (back.motion.frame_rotations(f)[0], back.motion.frame_rotations(f)[1]);
        assert!(same_rotation(arm, want), "frame {f}");
        assert!(same_rotation(root, motion.frame_rotations(f)[0]), "frame {f}");
    }
}

/// One hand-made channel: node, path, interpolation, key times, values.
type HandChannel<'a> = (usize, &'a str, &'a str, Vec<f32>, Vec<f32>);

/// A glTF file written by hand: `nodes` as given, and one animation with these channels,
/// in an embedded buffer.
fn handmade(nodes: serde_json::Value, channels: &[HandChannel]) -> Vec<u8> {
    use base64::Engine as _;
    let mut bin: Vec<u8> = Vec::new();
    let (mut views, mut accessors, mut samplers, mut targets) = (vec![], vec![], vec![], vec![]);
    for (node, path, interpolation, times, values) in channels {
        let width = if *path == "rotation" { 4 } else { 3 };
        for (data, ty, count) in
            [(times, "SCALAR", times.len()), (values, if width == 4 { "VEC4" } else { "VEC3" }, values.len() / width)]
        {
            views.push(serde_json::json!({"buffer": 0, "byteOffset": bin.len(), "byteLength": data.len() * 4}));
            let mut accessor =
                serde_json::json!({"bufferView": views.len() - 1, "componentType": 5126, "count": count, "type": ty});
            if ty == "SCALAR" {
                accessor["min"] = serde_json::json!([data[0]]);
                accessor["max"] = serde_json::json!([data[data.len() - 1]]);
            }
            accessors.push(accessor);
            bin.extend(data.iter().flat_map(|v| v.to_le_bytes()));
        }
        let a = accessors.len();
        samplers.push(serde_json::json!({"input": a - 2, "output": a - 1, "interpolation": interpolation}));
        targets.push(serde_json::json!({"sampler": samplers.len() - 1, "target": {"node": node, "path": path}}));
    }
    let uri =
        format!("data:application/octet-stream;base64,{}", base64::engine::general_purpose::STANDARD.encode(&bin));
    let doc = serde_json::json!({
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": nodes,
        "buffers": [{"byteLength": bin.len(), "uri": uri}],
        "bufferViews": views,
        "accessors": accessors,
        "animations": [{"channels": targets, "samplers": samplers}],
    });
    serde_json::to_vec(&doc).unwrap()
}

/// Without a skin the animated nodes are the joints; STEP holds the key before, and
/// CUBICSPLINE follows the Hermite curve of its values and tangents.
#[test]
fn step_and_cubic_spline_are_interpolated_as_specified() {
    let nodes = serde_json::json!([
        {"name": "root", "children": [1]},
        {"name": "child", "translation": [0.0, 1.0, 0.0]},
    ]);
    let tenths: Vec<f32> = (0..=10).map(|k| k as f32 / 10.0).collect();
    let root_x: Vec<f32> = tenths.iter().flat_map(|&t| [t, 0.0, 0.0]).collect();
    let quarter = GQuat::from_rotation_y(std::f32::consts::FRAC_PI_2);
    let step_rot: Vec<f32> = [GQuat::IDENTITY, quarter].iter().flat_map(|q| q.to_array()).collect();
    // Keys at 0 and 1 s: (in-tangent, value, out-tangent) each.
    let cubic: Vec<f32> =
        vec![0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 0.0];
    let bytes = handmade(
        nodes,
        &[
            (0, "translation", "LINEAR", tenths.clone(), root_x),
            (1, "rotation", "STEP", vec![0.0, 0.5], step_rot),
            (1, "translation", "CUBICSPLINE", vec![0.0, 1.0], cubic),
        ],
    );
    let file = read(&bytes);
    let names: Vec<&str> = file.skeleton.joints.iter().map(|j| j.name.as_str()).collect();
    assert_eq!(names, ["root", "child"]);
    assert_eq!((file.motion.frame_rate, file.motion.frame_count()), (10.0, 11));
    let m = &file.motion;
    let r = UpAxis::Y.rotation_to_z_up();
    assert!(same_rotation(m.frame_rotations(4)[1], Quat::IDENTITY), "STEP holds the first key until 0.5 s");
    assert!(same_rotation(m.frame_rotations(5)[1], r * quarter * r.inverse()));
    assert!(m.root_translation(3).distance(Vec3::new(0.3, 0.0, 0.0)) < 1e-6);
    // At u = 0.5: 0.5·v0 + 0.125·m0 + 0.5·v1 − 0.125·m1 = (0.125, 1.5, 0) in Y up.
    let child = m.frame_translations(5)[1];
    assert!(child.distance(UpAxis::Y.to_z_up(Vec3::new(0.125, 1.5, 0.0))) < 1e-6, "{child}");
    assert!(m.frame_translations(10)[1].distance(UpAxis::Y.to_z_up(Vec3::new(0.0, 2.0, 0.0))) < 1e-6);
}

#[test]
fn hostile_and_unsupported_input_gives_clear_errors() {
    let (skeleton, motion) = two_joints();
    let mut doc = gltf_json(&Scene { skeleton: Some((&skeleton, &motion)), markers: None });
    doc["buffers"][0]["uri"] = "take.bin".into();
    let err = gltf::read_bytes(&serde_json::to_vec(&doc).unwrap(), &ReadOptions::default()).unwrap_err();
    assert!(matches!(&err, Error::Unsupported { reason, .. } if reason.contains("`take.bin`")), "{err}");

    for (bytes, needle) in [
        (&b""[..], "not a glTF"),
        (b"{}", "not a glTF"),
        (b"glTF\x02\0\0\0\xff\xff\0\0", "declares"),
        (b"glTF\x01\0\0\0\x0c\0\0\0", "version 1"),
    ] {
        let err = gltf::read_bytes(bytes, &ReadOptions::default()).unwrap_err();
        assert!(err.to_string().contains(needle), "{err}");
    }

    // A cycle in the hierarchy, and an accessor past its buffer.
    let mut cyclic = gltf_json(&Scene { skeleton: Some((&skeleton, &motion)), markers: None });
    cyclic["nodes"][2]["children"] = serde_json::json!([0]);
    let err = gltf::read_bytes(&serde_json::to_vec(&cyclic).unwrap(), &ReadOptions::default()).unwrap_err();
    assert!(err.to_string().contains("child of both") || err.to_string().contains("cycle"), "{err}");
    let mut long = gltf_json(&Scene { skeleton: Some((&skeleton, &motion)), markers: None });
    long["accessors"][1]["count"] = 100000.into();
    let err = gltf::read_bytes(&serde_json::to_vec(&long).unwrap(), &ReadOptions::default()).unwrap_err();
    assert!(err.to_string().contains("past the end"), "{err}");
}

/// Found by fuzzing: gltf-json's mesh validation indexed a POSITION accessor unchecked and
/// panicked. Meshes are dropped unread, so such a file is a skeleton like any other.
#[test]
fn r_fuzz_mesh_with_a_missing_position_accessor_does_not_panic() {
    let (skeleton, motion) = two_joints();
    let mut doc = gltf_json(&Scene { skeleton: Some((&skeleton, &motion)), markers: None });
    doc["meshes"] = serde_json::json!([{ "primitives": [{ "attributes": { "POSITION": 999 } }] }]);
    doc["nodes"][1]["mesh"] = 0.into();
    let file = gltf::read_bytes(&serde_json::to_vec(&doc).unwrap(), &ReadOptions::default()).unwrap();
    assert_eq!(file.skeleton.len(), skeleton.len());
}

/// A small xorshift generator, so mutations are the same in every run.
fn xorshift(mut seed: u64) -> impl FnMut() -> u64 {
    move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        seed
    }
}

/// Reads every input under `catch_unwind`: each must read or fail with a message.
fn never_panics(name: &str, cases: &[Vec<u8>]) -> (usize, usize) {
    let (mut reads, mut errors) = (0, 0);
    for case in cases {
        match std::panic::catch_unwind(|| gltf::read_bytes(case, &ReadOptions::default())) {
            Ok(Ok(_)) => reads += 1,
            Ok(Err(e)) => {
                errors += 1;
                assert!(!e.to_string().is_empty());
            }
            Err(_) => panic!("{name}: the reader panicked on a mutated input"),
        }
    }
    (reads, errors)
}

#[test]
fn mutated_reference_files_never_panic() {
    let mut inputs: Vec<(String, Vec<u8>)> =
        files("gltf", &["gltf", "glb"]).iter().map(|p| (p.display().to_string(), std::fs::read(p).unwrap())).collect();
    let (skeleton, motion) = two_joints();
    let take = marker_take();
    inputs
        .push(("ours.glb".into(), write(&Scene { skeleton: Some((&skeleton, &motion)), markers: Some(&take) }, true)));
    let mut next = xorshift(0x9e37_79b9_7f4a_7c15);
    let (mut reads, mut errors) = (0, 0);
    for (name, bytes) in &inputs {
        let mut cases: Vec<Vec<u8>> = (1..=10).map(|k| bytes[..bytes.len() * k / 11].to_vec()).collect();
        for _ in 0..100 {
            let mut m = bytes.clone();
            for _ in 0..1 + next() % 4 {
                let at = (next() % m.len() as u64) as usize;
                // Digits and structural characters mutate JSON into other valid JSON often.
                m[at] = match next() % 4 {
                    0 => b"0123456789-.e,[]{}\""[(next() % 19) as usize],
                    1 => m[at] ^ (1 << (next() % 8)),
                    2 => 0xff,
                    _ => next() as u8,
                };
            }
            cases.push(m);
        }
        let (r, e) = never_panics(name, &cases);
        (reads, errors) = (reads + r, errors + e);
    }
    eprintln!("byte mutations: {reads} read, {errors} rejected");
}

/// Mutations that keep the JSON valid reach the accessor, hierarchy and animation code:
/// each case sets one to three numbers of our file (counts, offsets, indices, times'
/// bounds, strides...) to an edge value, or drops a member.
#[test]
fn mutated_documents_never_panic() {
    let (skeleton, motion) = two_joints();
    let take = marker_take();
    let doc = gltf_json(&Scene { skeleton: Some((&skeleton, &motion)), markers: Some(&take) });
    fn numbers(v: &serde_json::Value, path: &mut Vec<String>, out: &mut Vec<Vec<String>>) {
        match v {
            serde_json::Value::Object(m) => m.iter().for_each(|(k, v)| {
                path.push(k.clone());
                numbers(v, path, out);
                path.pop();
            }),
            serde_json::Value::Array(a) => a.iter().enumerate().for_each(|(i, v)| {
                path.push(i.to_string());
                numbers(v, path, out);
                path.pop();
            }),
            serde_json::Value::Number(_) => out.push(path.clone()),
            _ => {}
        }
    }
    let mut paths = Vec::new();
    numbers(&doc, &mut Vec::new(), &mut paths);
    let pointer = |p: &[String]| p.iter().map(|k| format!("/{k}")).collect::<String>();
    let mut edges: Vec<serde_json::Value> =
        [0, -1, 1, 2, 3, 4, 5, 7, 12, 255, 5121, 5123, 5125, 100_000, 4_294_967_295].map(|v: i64| v.into()).to_vec();
    edges.extend([0.5, -0.25, 1e300].map(serde_json::Value::from));
    let mut next = xorshift(0x2545_f491_4f6c_dd1d);
    let mut cases = Vec::new();
    for _ in 0..400 {
        let mut d = doc.clone();
        for _ in 0..1 + next() % 3 {
            let path = &paths[(next() % paths.len() as u64) as usize];
            if next().is_multiple_of(8) {
                let (last, parent) = path.split_last().unwrap();
                if let Some(serde_json::Value::Object(m)) = d.pointer_mut(&pointer(parent)) {
                    m.remove(last);
                }
            } else if let Some(v) = d.pointer_mut(&pointer(path)) {
                *v = edges[(next() % edges.len() as u64) as usize].clone();
            }
        }
        cases.push(serde_json::to_vec(&d).unwrap());
    }
    let (reads, errors) = never_panics("our .gltf", &cases);
    eprintln!("document mutations: {reads} read, {errors} rejected");
}

#[test]
fn writer_rejects_what_it_cannot_write() {
    let (skeleton, mut motion) = two_joints();
    motion.frame_rate = 0.0;
    let mut out = Vec::new();
    let err = gltf::write(
        &Scene { skeleton: Some((&skeleton, &motion)), markers: None },
        true,
        &mut out,
        &WriteOptions::default(),
    )
    .unwrap_err();
    assert!(err.to_string().contains("frame rate"), "{err}");
    let err = gltf::write(&Scene::default(), false, &mut out, &WriteOptions::default()).unwrap_err();
    assert!(matches!(err, Error::Unsupported { .. }), "{err}");
}
