//! `mocap solve` on the bundled raw sample (`formats-testdata/solve`, never trained on) with
//! the shipped model: the written animation reads back, has the capture's frames and rate,
//! and follows the ground truth within a bound; bad requests fail with a message.

use mocap_formats::{ReadOptions, read_skeletal};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn sample(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../formats-testdata/solve").join(name)
}

fn mocap(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mocap")).args(args).output().expect("run mocap")
}

#[test]
fn the_bundled_capture_solves_close_to_its_ground_truth() {
    let tmp = tempfile::tempdir().unwrap();
    let raw = sample("synthetic_cmu41_martial_raw.c3d");
    let truth = read_skeletal(&sample("synthetic_cmu41_martial_truth.bvh.gz"), &ReadOptions::default()).unwrap();
    // MoCap-Solver (the default) from the raw markers alone; the baseline with the mean
    // marker configuration.
    for (name, solver, limit_mm) in [
        ("solved.bvh", "mocap-solver", MOCAP_SOLVER_LIMIT_MM),
        ("solved.glb", "mocap-solver", MOCAP_SOLVER_LIMIT_MM),
        ("holden.bvh", "holden", 65.0),
    ] {
        let out = tmp.path().join(name);
        let run = mocap(&["solve", raw.to_str().unwrap(), out.to_str().unwrap(), "--solver", solver]);
        assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
        let solved = read_skeletal(&out, &ReadOptions::default()).unwrap();
        assert_eq!(solved.motion.frame_count(), truth.motion.frame_count());
        assert_eq!(solved.motion.frame_rate, truth.motion.frame_rate);
        let names: Vec<&str> = solved.skeleton.joints.iter().map(|j| j.name.as_str()).collect();
        let columns: Vec<usize> = names.iter().map(|n| truth.skeleton.index(n).expect("a body24 joint")).collect();
        let (mut sum, mut count) = (0.0f64, 0usize);
        for f in 0..truth.motion.frame_count() {
            let (s, t) =
                (solved.motion.world_positions(&solved.skeleton, f), truth.motion.world_positions(&truth.skeleton, f));
            for (i, &c) in columns.iter().enumerate() {
                sum += f64::from(s[i].distance(t[c]));
                count += 1;
            }
        }
        let jpe = 1000.0 * sum / count as f64;
        eprintln!("{name}: JPE {jpe:.1} mm against the ground truth over {} frames", truth.motion.frame_count());
        assert!(jpe < limit_mm, "{name}: JPE {jpe:.1} mm");
    }
}

/// The shipped MoCap-Solver's bound on the bundled sample: measured 13.3 mm (43.2 mm from
/// the networks alone, before the per-frame fit and calibration); the margin covers
/// floating-point differences between machines, not a worse model.
const MOCAP_SOLVER_LIMIT_MM: f64 = 18.0;

#[test]
fn truth_markers_and_report_come_with_the_solve() {
    let tmp = tempfile::tempdir().unwrap();
    let raw = sample("synthetic_cmu41_martial_raw.c3d");
    let truth = sample("synthetic_cmu41_martial_truth.bvh.gz");
    let (out, clean, report) = (tmp.path().join("s.fbx"), tmp.path().join("clean.c3d"), tmp.path().join("r.json"));
    let run = mocap(&[
        "solve",
        raw.to_str().unwrap(),
        out.to_str().unwrap(),
        "--truth",
        truth.to_str().unwrap(),
        "--markers-out",
        clean.to_str().unwrap(),
        "--report",
        report.to_str().unwrap(),
        "--solver",
        "mocap-solver",
    ]);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let stdout = String::from_utf8_lossy(&run.stdout);
    let jpe: f64 = stdout.split_whitespace().nth(1).and_then(|v| v.parse().ok()).expect("JPE <value> mm");
    assert!(stdout.starts_with("JPE ") && jpe < MOCAP_SOLVER_LIMIT_MM, "{stdout}");

    // The clean markers: the input's frames and the labels of its solved markers (the two
    // unlabelled points `*0` `*1` left out, never copied), every one present in every
    // frame (gaps filled).
    let input = mocap_formats::read_markers(&raw, &ReadOptions::default()).unwrap().take;
    let cleaned = mocap_formats::read_markers(&clean, &ReadOptions::default()).unwrap().take;
    let solved: Vec<&String> = input.labels.iter().filter(|l| !l.starts_with('*')).collect();
    assert_eq!(cleaned.labels.iter().collect::<Vec<_>>(), solved);
    assert_eq!((solved.len(), input.labels.len()), (41, 43));
    assert!(cleaned.valid.iter().all(|&v| v));
    assert_eq!(cleaned.frames, input.frames);
    assert!(input.valid.iter().any(|v| !v), "the sample has gaps");
    let lfhd = cleaned.marker_index("LFHD").unwrap();
    assert!((0..cleaned.frames).all(|f| cleaned.valid[f * cleaned.labels.len() + lfhd]));

    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert_eq!(v["solver"], "mocap-solver");
    assert_eq!((v["suit"]["name"].as_str(), v["suit"]["matched"].as_u64()), (Some("cmu41"), Some(41)));
    assert_eq!(v["ignored_points"], serde_json::json!(["*0", "*1"]));
    assert_eq!(v["markers"].as_array().unwrap().len(), 41);
    let femur = v["bone_lengths_m"]["left_knee"].as_f64().unwrap();
    assert!((0.3..0.6).contains(&femur), "left thigh {femur} m");
    // Each clean marker's residual is its distance from the input's point under that label,
    // but where a relabelled point moved; to half the file's residual step, |POINT:SCALE| mm
    // (0.1 mm, or coarser as far as the take's largest residuals need), the largest 0.1%
    // read as the step's 255 (the byte's top).
    let step = cleaned.parameters.get("POINT", "SCALE").and_then(|p| p.float()).unwrap().abs() * 1e-3;
    let moved: Vec<u64> = v["relabelled"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|r| {
            r["frames"].as_array().unwrap().iter().flat_map(|run| run[0].as_u64().unwrap()..=run[1].as_u64().unwrap())
        })
        .collect();
    let mut compared = 0;
    for f in (0..input.frames).filter(|&f| !moved.contains(&(f as u64))) {
        for (c, label) in cleaned.labels.iter().enumerate() {
            let i = f * input.labels.len() + input.marker_index(label).unwrap();
            if input.valid[i] {
                let cell = f * cleaned.labels.len() + c;
                let distance = input.positions[i].distance(cleaned.positions[cell]);
                assert!(
                    (cleaned.residuals[cell] - distance.min(255.0 * step)).abs() <= step / 2.0 + 1e-5,
                    "{label}, frame {f}: residual {} for {distance}",
                    cleaned.residuals[cell]
                );
                compared += 1;
            }
        }
    }
    assert!(compared > 20_000, "{compared} cells compared");
    let confidence = v["markers"][0]["mean_confidence"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&confidence));
    assert_eq!(v["confidence"]["per_frame"].as_array().unwrap().len(), input.frames);
}

#[test]
fn solve_refuses_what_it_cannot_do() {
    let tmp = tempfile::tempdir().unwrap();
    let raw = sample("synthetic_cmu41_martial_raw.c3d");
    let marker_only = tmp.path().join("out.c3d");
    let run = mocap(&["solve", raw.to_str().unwrap(), marker_only.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success() && stderr.contains(".bvh"), "{stderr}");

    // A capture no suit names says so, names the suits, and how to describe one's own.
    let other =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../formats-testdata/c3d/synthetic_10markers_240frames.c3d");
    let run = mocap(&["solve", other.to_str().unwrap(), tmp.path().join("x.bvh").to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success() && stderr.contains("no shipped suit names any of the capture's labels"), "{stderr}");
    assert!(stderr.contains("plug-in-gait") && stderr.contains("--markerset FILE"), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn symmetric_bones_bring_each_left_bone_near_its_right_twin() {
    let tmp = tempfile::tempdir().unwrap();
    let raw = sample("synthetic_cmu41_martial_raw.c3d");
    let unevenness = |extra: &[&str]| {
        let (out, report) = (tmp.path().join("s.bvh"), tmp.path().join("r.json"));
        let mut args = vec!["-q", "solve", raw.to_str().unwrap(), out.to_str().unwrap(), "--report"];
        args.extend([report.to_str().unwrap()]);
        args.extend(extra);
        let run = mocap(&args);
        assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
        let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
        let bone = |name: &str| v["bone_lengths_m"][name].as_f64().unwrap();
        ["knee", "ankle", "elbow", "wrist"]
            .iter()
            .map(|b| (bone(&format!("left_{b}")) - bone(&format!("right_{b}"))).abs())
            .sum::<f64>()
    };
    let (free, held) = (unevenness(&[]), unevenness(&["--symmetric-bones"]));
    eprintln!(
        "left-right difference over the long bones: {:.1} mm, {:.1} mm with --symmetric-bones",
        1e3 * free,
        1e3 * held
    );
    assert!(held < free / 2.0, "{free} m apart, {held} m with --symmetric-bones");

    let run = mocap(&[
        "solve",
        raw.to_str().unwrap(),
        tmp.path().join("h.bvh").to_str().unwrap(),
        "--solver",
        "holden",
        "--symmetric-bones",
    ]);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success() && stderr.contains("the Holden baseline has none"), "{stderr}");
}
