//! `mocap solve --out-dir` (issue #25): many takes in one run, each written as a single
//! solve writes it, a failure reported while the rest go on, resumable and shardable.

use std::path::Path;
use std::process::{Command, Output};

fn mocap(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mocap")).args(args).output().expect("run mocap")
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn a_folder_of_takes_solves_as_separate_runs_would_and_a_bad_take_does_not_stop_it() {
    let tmp = tempfile::tempdir().unwrap();
    let (takes, out) = (tmp.path().join("takes"), tmp.path().join("solved"));
    std::fs::create_dir_all(takes.join("day2")).unwrap();
    let sample = mocap_testdata::repo().join("formats-testdata/solve/synthetic_cmu41_martial_raw.c3d");
    std::fs::copy(&sample, takes.join("martial.c3d")).unwrap();
    std::fs::copy(&sample, takes.join("day2/martial_again.c3d")).unwrap();
    std::fs::write(takes.join("day2/broken.c3d"), b"not a c3d").unwrap();
    std::fs::write(takes.join("notes.txt"), b"not a take").unwrap();
    let report = tmp.path().join("batch.json");

    let run =
        mocap(&["solve", s(&takes), "--out-dir", s(&out), "--format", "bvh", "--report", s(&report), "--jobs", "2"]);
    let (stdout, stderr) = (String::from_utf8_lossy(&run.stdout), String::from_utf8_lossy(&run.stderr));
    assert_eq!(run.status.code(), Some(1), "one take failed: {stdout}\n{stderr}");
    assert!(stdout.contains("3 takes: 2 solved, 0 skipped, 1 failed"), "{stdout}");
    assert!(stderr.contains("broken.c3d") && stderr.contains("1 of 3 takes failed"), "{stderr}");
    // A line per take even without a terminal.
    assert!(stderr.contains("solved 600 frames") && stderr.contains("martial_again.bvh"), "{stderr}");
    let json: serde_json::Value = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    let statuses: Vec<&str> = json["takes"].as_array().unwrap().iter().map(|t| t["status"].as_str().unwrap()).collect();
    assert_eq!(statuses, ["failed", "solved", "solved"], "sorted: day2/broken, day2/martial_again, martial");
    assert_eq!(json["takes"][2]["suit"], "cmu41");

    // Byte for byte what a single solve writes; a folder's takes keep their place below it.
    let single = tmp.path().join("single.bvh");
    assert!(mocap(&["-q", "solve", s(&sample), s(&single)]).status.success());
    let single = std::fs::read(&single).unwrap();
    assert_eq!(std::fs::read(out.join("martial.bvh")).unwrap(), single);
    assert_eq!(std::fs::read(out.join("day2/martial_again.bvh")).unwrap(), single);

    // Resuming leaves what exists; a shard takes every N-th of the sorted takes.
    std::fs::remove_file(takes.join("day2/broken.c3d")).unwrap();
    let run = mocap(&["solve", s(&takes), "--out-dir", s(&out), "--format", "bvh", "--skip-existing"]);
    assert!(run.status.success() && String::from_utf8_lossy(&run.stdout).contains("0 solved, 2 skipped"));
    let shard = tmp.path().join("shard");
    let run = mocap(&["solve", s(&takes), "--out-dir", s(&shard), "--shard", "2/2"]);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    assert!(shard.join("martial.fbx").exists() && !shard.join("day2/martial_again.fbx").exists());
    let run = mocap(&["solve", s(&takes), "--out-dir", s(&shard), "--shard", "0/4"]);
    assert!(!run.status.success() && String::from_utf8_lossy(&run.stderr).contains("is not I/N"));
}
