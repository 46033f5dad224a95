//! `mocap synth` end to end on three small motions from `../shared/motions` (and one that
//! must be skipped): shards that read back and agree with the manifest, previews that our
//! readers read back and that match the shards, determinism byte for byte, and the
//! refusal to overwrite. Where the Python of `MOCAP_TEST_PYTHON` (default
//! `<repo>/.venv/bin/python`) has ezc3d or bpy, the preview C3D is read by ezc3d and the
//! preview BVH imported by Blender; otherwise those checks print `SKIPPED: ...`.

use mocap_formats::{ReadOptions, read_markers, read_skeletal};
use mocap_synth::generate::record_skeleton;
use mocap_synth::rig::Rig;
use mocap_synth::shard::{ShardReader, Split, TakeRecord};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn shared() -> Option<PathBuf> {
    mocap_testdata::shared("motions")?;
    mocap_testdata::shared("testdata/asf_amc")?;
    Some(mocap_testdata::root())
}

fn mocap(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mocap")).args(args).output().expect("run mocap")
}

/// The arguments of one run; the seed puts a motion and subjects in every split.
fn args<'a>(motions: &'a str, out: &'a str, asf_dir: &'a str) -> Vec<&'a str> {
    let split = "0.4,0.3,0.3";
    vec!["synth", "--motions", motions, "--out", out, "--asf-dir", asf_dir, "--subjects", "12", "--seed", "0"]
        .into_iter()
        .chain(["--split", split, "--max-frames", "40", "--preview", "1", "--shard-mib", "1"])
        .collect()
}

fn read_shards(out: &Path, files: &[Value]) -> Vec<TakeRecord> {
    files
        .iter()
        .flat_map(|f| {
            let bytes = std::fs::read(out.join(f["file"].as_str().unwrap())).unwrap();
            let shard = ShardReader::read(&bytes[..]).unwrap();
            assert_eq!(shard.takes.len() as u64, f["takes"].as_u64().unwrap());
            assert_eq!(bytes.len() as u64, f["bytes"].as_u64().unwrap());
            assert_eq!(shard.meta.marker_names.len(), 41);
            shard.takes
        })
        .collect()
}

/// Every file under `dir`, by path relative to it, with its bytes.
fn tree(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(tree(&p).into_iter().map(|(q, b)| (Path::new(p.file_name().unwrap()).join(q), b)));
        } else {
            out.push((PathBuf::from(p.file_name().unwrap()), std::fs::read(&p).unwrap()));
        }
    }
    out.sort();
    out
}

#[test]
fn synth_writes_shards_manifest_and_previews() {
    let Some(shared) = shared() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("motions");
    mocap_testdata::motion_library(&dir).expect("checked above");
    let out = tmp.path().join("out");
    let asf_dir = shared.join("testdata/asf_amc");
    let (d, o, a) = (dir.to_str().unwrap(), out.to_str().unwrap(), asf_dir.to_str().unwrap());
    let run = mocap(&args(d, o, a));
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stderr}");
    assert!(stderr.contains("HDM_tr_rotate_015_120.amc.gz: skipped: no ASF skeleton"), "{stderr}");

    let manifest: Value = serde_json::from_slice(&std::fs::read(out.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["rig"], "body24");
    assert_eq!(manifest["marker_set"], "cmu41");
    assert_eq!(manifest["seed"], 0);
    assert_eq!(manifest["config"]["subjects"], 12);
    assert_eq!(manifest["config"]["corruption"]["sigma_i"], 0.3);
    assert!(manifest["generator"].as_str().unwrap().starts_with("mocap "));
    assert_eq!(manifest["skipped"].as_array().unwrap().len(), 1);
    let names: Vec<&str> =
        manifest["motions"].as_array().unwrap().iter().map(|m| m["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["cmu/09_01", "hdm05/HDM_bd_hopBothLegs1hops_005_120", "hdm05/HDM_dg_hopBothLegs1hops_026_120"]);

    let rig = Rig::body24();
    let mut all = Vec::new();
    for (key, split) in [("train", Split::Train), ("val", Split::Validation), ("test", Split::Test)] {
        let files = manifest["shards"][key].as_array().unwrap();
        assert!(!files.is_empty(), "{key}: no shard");
        assert!(files.iter().all(|f| f["file"].as_str().unwrap().starts_with(&format!("{key}-"))));
        let takes = read_shards(&out, files);
        let summary = &manifest["summary"][if key == "val" { "validation" } else { key }];
        assert_eq!(takes.len() as u64, summary["takes"].as_u64().unwrap(), "{key}");
        assert!(!takes.is_empty(), "{key}: the seed should give every split a take");
        let frames: usize = takes.iter().map(TakeRecord::frames).sum();
        assert_eq!(frames as u64, summary["frames"].as_u64().unwrap());
        for t in &takes {
            assert_eq!(t.split, split, "{}", t.name);
            assert_eq!(manifest["motions"][t.motion as usize]["split"], key, "{}", t.name);
            assert_eq!(manifest["subjects"][t.subject as usize]["split"], key, "{}", t.name);
            assert!(t.frames() <= 40 && t.frame_rate == 60.0);
        }
        all.extend(takes);
    }
    // --shard-mib 1 splits the training takes over several shards.
    assert!(manifest["shards"]["train"].as_array().unwrap().len() > 1);

    // The preview: raw and clean markers and the skeleton of one take, as files.
    let preview: Vec<&str> = manifest["preview"].as_array().unwrap().iter().map(|p| p.as_str().unwrap()).collect();
    assert_eq!(preview.len(), 1);
    let record = all.iter().find(|t| t.name == preview[0]).unwrap();
    let stem = out.join("preview").join(preview[0].replace('/', "_"));
    let file = |suffix: &str| PathBuf::from(format!("{}_{suffix}", stem.display()));
    let ro = ReadOptions::default();
    let clean = read_markers(&file("clean.c3d"), &ro).unwrap().take;
    assert_eq!((clean.frame_count(), clean.labels.len()), (record.frames(), 41));
    for (i, p) in record.clean.iter().enumerate() {
        let got = clean.position(i / 41, i % 41).expect("clean markers are all there");
        assert!((got - *p).length() < 1e-4, "clean marker {i}: {got} vs {p}");
    }
    let raw = read_markers(&file("raw.c3d"), &ro).unwrap().take;
    assert!(raw.labels.len() >= 41 && raw.labels[..41] == clean.labels[..]);
    for (i, (p, v)) in record.raw.iter().zip(&record.valid).enumerate() {
        match raw.position(i / 41, i % 41) {
            Some(got) => assert!(*v && (got - *p).length() < 1e-4, "raw marker {i}"),
            None => assert!(!v, "raw marker {i} lost"),
        }
    }
    let ghosts =
        (0..raw.frame_count()).map(|f| (41..raw.labels.len()).filter(|&m| raw.position(f, m).is_some()).count());
    assert_eq!(ghosts.sum::<usize>(), record.ghosts.len());
    let bvh = read_skeletal(&file("skeleton.bvh"), &ro).unwrap();
    let (skeleton, motion) = record_skeleton(&rig, record).unwrap();
    assert_eq!(bvh.motion.frame_count(), record.frames());
    for f in [0, record.frames() - 1] {
        let want = motion.world_positions(&skeleton, f);
        let got = bvh.motion.world_positions(&bvh.skeleton, f);
        for (j, joint) in skeleton.joints.iter().enumerate() {
            let k = bvh.skeleton.index(&joint.name).unwrap();
            assert!((got[k] - want[j]).length() < 1e-4, "BVH frame {f} {}: {} vs {}", joint.name, got[k], want[j]);
        }
    }
    python_checks(&file("raw.c3d"), &file("skeleton.bvh"), &skeleton, &motion, tmp.path());

    // Not over a finished run without --force; with it, the same files byte for byte, as
    // a run into a fresh folder gives.
    let before = tree(&out);
    let again = mocap(&args(d, o, a));
    assert_eq!(again.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&again.stderr);
    assert!(stderr.contains("not empty (pass --force"), "{stderr}");
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    let forced = mocap(&[&args(d, o, a)[..], &["--force", "--quiet"]].concat());
    assert!(forced.status.success(), "{}", String::from_utf8_lossy(&forced.stderr));
    let mut after = tree(&out);
    after.retain(|(p, _)| p != Path::new("notes.txt"));
    assert!(before == after, "a forced rerun changed the files");
    assert_eq!(std::fs::read_to_string(out.join("notes.txt")).unwrap(), "mine");
}

/// The interpreter of the Python checks.
fn python() -> PathBuf {
    match std::env::var_os("MOCAP_TEST_PYTHON") {
        Some(p) if !p.is_empty() => PathBuf::from(p),
        _ => root().join(".venv/bin/python"),
    }
}

/// Whether the interpreter imports `module`; says why not otherwise.
fn has(python: &Path, module: &str) -> bool {
    match Command::new(python).args(["-c", &format!("import {module}")]).output() {
        Ok(o) if o.status.success() => true,
        _ => {
            eprintln!("SKIPPED: {} cannot import {module} (set MOCAP_TEST_PYTHON)", python.display());
            false
        }
    }
}

/// ezc3d reads the raw preview; Blender imports the skeleton preview and puts its joints
/// where our forward kinematics does.
fn python_checks(c3d: &Path, bvh: &Path, skeleton: &mocap_core::Skeleton, motion: &mocap_core::Motion, tmp: &Path) {
    let python = python();
    if has(&python, "ezc3d") {
        let code = "import ezc3d,sys; c=ezc3d.c3d(sys.argv[1]); print(c['data']['points'].shape)";
        let out = Command::new(&python).args(["-c", code]).arg(c3d).output().unwrap();
        assert!(out.status.success(), "ezc3d: {}", String::from_utf8_lossy(&out.stderr));
        let shape = String::from_utf8_lossy(&out.stdout);
        let frames = motion.frame_count();
        assert!(shape.trim().starts_with("(4, ") && shape.trim().ends_with(&format!(", {frames})")), "{shape}");
    }
    if has(&python, "bpy") {
        let json = tmp.join("blender.json");
        let last = motion.frame_count() - 1;
        let out = Command::new(&python)
            .arg(root().join("tests/python/blender_pose.py"))
            .args(["--format", "bvh"])
            .arg(bvh)
            .arg(&json)
            .args(["--frames", &format!("0,{last}")])
            .env("BLENDER_USER_RESOURCES", tmp.join("blender/resources"))
            .env("XDG_CACHE_HOME", tmp.join("blender/cache"))
            .output()
            .unwrap();
        assert!(out.status.success(), "Blender: {}", String::from_utf8_lossy(&out.stderr));
        let v: Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
        for f in [0, last] {
            let want = motion.world_positions(skeleton, f);
            let frame = &v["frames"][f.to_string()];
            for (j, joint) in skeleton.joints.iter().enumerate() {
                let p = &frame[&joint.name];
                let got = mocap_core::Vec3::new(
                    p[0].as_f64().unwrap() as f32,
                    p[1].as_f64().unwrap() as f32,
                    p[2].as_f64().unwrap() as f32,
                );
                assert!((got - want[j]).length() < 1e-4, "Blender frame {f} {}: {got} vs {}", joint.name, want[j]);
            }
        }
    }
}

#[test]
fn synth_says_what_is_wrong() {
    let tmp = tempfile::tempdir().unwrap();
    let empty = tmp.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let out = tmp.path().join("out");
    let (e, o) = (empty.to_str().unwrap(), out.to_str().unwrap());
    let r = mocap(&["synth", "--motions", e, "--out", o]);
    assert_eq!(r.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&r.stderr).contains("no usable motion files"));
    let r = mocap(&["synth", "--motions", e, "--out", o, "--sigma-o", "0.7"]);
    assert!(String::from_utf8_lossy(&r.stderr).contains("sigma_o = 0.7 is out of range"));
    let config = tmp.path().join("c.json");
    std::fs::write(&config, r#"{"sigma_o": 0.2, "gaps": {"ocupancy": 0.1}}"#).unwrap();
    let r = mocap(&["synth", "--motions", e, "--out", o, "--config", config.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&r.stderr);
    assert!(stderr.contains("not a corruption config: unknown field `ocupancy`"), "{stderr}");
    let r = mocap(&["synth", "--motions", e, "--out", o, "--split", "0.5,0.5"]);
    assert!(String::from_utf8_lossy(&r.stderr).contains("expected 3 numbers"));
}
