//! `mocap train` and `mocap eval` end to end on a small synthetic set made from two shared
//! motions: a tiny training run writes a model folder that loads, and the evaluation of it
//! beside the shipped baseline prints, reports and plots what it says. Errors on bad input
//! are checked without the shared data.

use mocap_solver::training::TrainDevice;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn shared_motions() -> Option<PathBuf> {
    mocap_testdata::shared("motions/cmu_daz")
}

fn mocap(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mocap")).args(args).output().expect("run mocap")
}

/// A motions folder under `dir` holding copies of the shared motions `names` of `cmu`.
fn some_motions(cmu: &Path, dir: &Path, names: &[&str]) -> PathBuf {
    let motions = dir.join("motions");
    std::fs::create_dir_all(&motions).unwrap();
    for name in names {
        std::fs::copy(cmu.join(name), motions.join(name)).unwrap();
    }
    motions
}

fn ok(out: &Output) -> String {
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "{stderr}");
    String::from_utf8_lossy(&out.stdout).into_owned()
}

#[test]
fn train_then_eval_beside_the_shipped_baseline() {
    let Some(cmu) = shared_motions() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let motions = some_motions(&cmu, tmp.path(), &["09_01.bvh.gz", "02_01.bvh.gz"]);
    let data = tmp.path().join("data");
    let (motions_s, data_s) = (motions.to_str().unwrap(), data.to_str().unwrap());
    ok(&mocap(&[
        "synth",
        "--motions",
        motions_s,
        "--out",
        data_s,
        "--subjects",
        "6",
        "--seed",
        "0",
        "--split",
        "0.5,0.0,0.5",
        "--max-frames",
        "150",
    ]));

    let model = tmp.path().join("tiny");
    let model_s = model.to_str().unwrap();
    let tiny = [
        "--solver",
        "holden",
        "--steps",
        "40",
        "--reliability-steps",
        "20",
        "--hidden",
        "32",
        "--blocks",
        "1",
        "--stride",
        "4",
    ];
    let train: Vec<&str> = ["train", "--data", data_s, "--out", model_s].into_iter().chain(tiny).collect();
    ok(&mocap(&train));
    for file in ["model.json", "holden.bpk", "holden.json", "reliability.bpk", "reliability.json"] {
        assert!(model.join(file).is_file(), "{file} missing");
    }
    // A second run does not replace the model unless asked to.
    let again = mocap(&train);
    assert!(!again.status.success() && String::from_utf8_lossy(&again.stderr).contains("--force"));

    let report = tmp.path().join("eval.md");
    let plot = tmp.path().join("hist.png");
    let json = ok(&mocap(&[
        "eval",
        "--data",
        data_s,
        "--model",
        model_s,
        "--baseline",
        "holden",
        "--json",
        "--report",
        report.to_str().unwrap(),
        "--plot",
        plot.to_str().unwrap(),
    ]));
    let v: Value = serde_json::from_str(&json).unwrap();
    let rows = v["rows"].as_array().unwrap();
    let names: Vec<(&str, &str)> =
        rows.iter().map(|r| (r["solver"].as_str().unwrap(), r["protocol"].as_str().unwrap())).collect();
    let expected: Vec<(&str, &str)> = ["tiny, true config", "tiny, mean config", "holden (shipped), true config"]
        .into_iter()
        .chain(["holden (shipped), mean config"])
        .flat_map(|n| [(n, "ours"), (n, "paper")])
        .collect();
    assert_eq!(names, expected);
    assert!(rows.iter().all(|r| r["inputs"].as_str().unwrap().contains("configuration")), "{json}");
    for r in rows {
        let m = &r["metrics"];
        assert!(m["frames"].as_u64().unwrap() > 0);
        for key in ["jpe_mm", "joe_deg", "mpe_mm", "bone_std_mm", "jitter"] {
            let x = m[key].as_f64().unwrap();
            assert!(x.is_finite() && x > 0.0, "{key} = {x}");
        }
    }
    // The shipped model was trained for an hour, the tiny one for 40 steps.
    assert!(rows[4]["metrics"]["jpe_mm"].as_f64() < rows[0]["metrics"]["jpe_mm"].as_f64(), "{json}");
    let markdown = std::fs::read_to_string(&report).unwrap();
    assert!(markdown.contains("| tiny, true config | raw markers") && markdown.contains("JPE mm"), "{markdown}");
    assert_eq!(&std::fs::read(&plot).unwrap()[..8], b"\x89PNG\r\n\x1a\n");

    // A sweep gives one row per value and a curve plot.
    let curves = tmp.path().join("sweep.png");
    let table = ok(&mocap(&[
        "eval",
        "--data",
        data_s,
        "--model",
        model_s,
        "--protocol",
        "ours",
        "--sweep",
        "occlusion",
        "--plot",
        curves.to_str().unwrap(),
    ]));
    assert_eq!(table.lines().filter(|l| l.starts_with("| tiny, true config | sweep |")).count(), 4, "{table}");
    assert!(curves.is_file());

    // MoCap-Solver (the default) trains in a few seconds of budget, checkpointed, and its
    // model evaluates on raw markers alone.
    let ms = tmp.path().join("tinyms");
    let ms_s = ms.to_str().unwrap();
    ok(&mocap(&["train", "--data", data_s, "--out", ms_s, "--minutes", "0.1", "--reliability-steps", "20"]));
    for file in ["model.json", "networks.bpk", "reliability.bpk", "reliability.json"] {
        assert!(ms.join(file).is_file(), "{file} missing");
    }
    assert!(tmp.path().join("tinyms.checkpoints/solver.bpk").is_file());
    let json = ok(&mocap(&["eval", "--data", data_s, "--model", ms_s, "--protocol", "ours", "--json"]));
    let v: Value = serde_json::from_str(&json).unwrap();
    let row = &v["rows"][0];
    assert_eq!(row["solver"], "tinyms");
    assert_eq!(row["inputs"], "raw markers only");
    assert!(row["metrics"]["jpe_mm"].as_f64().unwrap().is_finite());
}

/// A data set of another suit (Plug-in Gait) evaluates the shipped MoCap-Solver, trained on
/// cmu41, as a capture of that suit is solved; the Holden row that needs the model's own
/// markers' true configuration is skipped, and says so.
#[test]
fn eval_of_another_suit() {
    let Some(cmu) = shared_motions() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let motions = some_motions(&cmu, tmp.path(), &["09_01.bvh.gz"]);
    let suit = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../mocap-synth/assets/markersets/plug-in-gait.json");
    let data = tmp.path().join("data");
    let data_s = data.to_str().unwrap();
    ok(&mocap(&[
        "synth",
        "--motions",
        motions.to_str().unwrap(),
        "--out",
        data_s,
        "--subjects",
        "4",
        "--seed",
        "0",
        "--split",
        "0.5,0.0,0.5",
        "--max-frames",
        "150",
        "--markerset",
        suit.to_str().unwrap(),
    ]));
    let table = ok(&mocap(&["eval", "--data", data_s, "--max-takes", "2", "--protocol", "ours"]));
    assert!(table.contains("suit plug-in-gait (39 markers)") && table.contains("true config: skipped"), "{table}");
    for solver in ["mocap-solver (shipped)", "holden (shipped), mean config"] {
        let row = format!("| {solver} | raw markers of the suit only | ours |");
        let line = table.lines().find(|l| l.starts_with(&row)).unwrap_or_else(|| panic!("no {row} in {table}"));
        let numbers: Vec<f64> = line[row.len()..]
            .split('|')
            .map(|c| c.trim().trim_end_matches('%'))
            .filter(|c| !c.is_empty())
            .map(|c| c.parse().unwrap_or_else(|e| panic!("{c}: {e} in {line}")))
            .collect();
        assert_eq!(numbers.len(), 6, "{line}");
        assert!(numbers.iter().all(|x| x.is_finite()), "{line}");
        assert!(numbers[0] > 0.0 && numbers[2] > 0.0, "{line}");
    }
    assert!(!table.contains("| holden (shipped), true config |"), "{table}");
}

#[test]
fn eval_and_train_say_what_is_wrong() {
    let tmp = tempfile::tempdir().unwrap();
    let missing = tmp.path().join("nothing");
    let out = mocap(&["eval", "--data", missing.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && stderr.contains("nothing"), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");

    std::fs::create_dir_all(tmp.path().join("empty")).unwrap();
    let empty = tmp.path().join("empty");
    let out = mocap(&["train", "--data", empty.to_str().unwrap(), "--out", tmp.path().join("m").to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && stderr.contains("no .mcshard files"), "{stderr}");

    // A GPU device whose backend this build lacks is refused, saying how to build it in.
    for device in TrainDevice::ALL.into_iter().filter(|d| !d.compiled_in()) {
        let out = mocap(&[
            "train",
            "--data",
            empty.to_str().unwrap(),
            "--out",
            tmp.path().join("m").to_str().unwrap(),
            "--device",
            device.name(),
        ]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        let how = format!("--features {device}");
        assert!(!out.status.success() && stderr.contains(&how) && !stderr.contains("panicked"), "{stderr}");
    }
}
