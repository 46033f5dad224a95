//! `mocap_synth::dataset::build` as a library call, on two small motions from
//! `../shared/motions` (a CMU Daz BVH, an HDM05 AMC with its ASF beside it, one whose ASF
//! is in another folder) and an AMC without one: the manifest it returns is the one it writes, the progress it reports adds up, the
//! unusable file is skipped and listed, and a second run into the same folder is refused
//! unless forced. (`mocap synth`'s own test proves the command's output byte for byte.)
#![cfg(feature = "dataset")]

use mocap_synth::dataset::{DatasetError, DatasetOptions, Progress, build};
use mocap_synth::generate::SynthConfig;
use mocap_synth::markerset::MarkerSet;
use mocap_synth::rig::Rig;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

fn motions() -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/motions");
    if p.is_dir() {
        Some(p)
    } else {
        eprintln!("SKIPPED: {} not found (the shared data is present in CI)", p.display());
        None
    }
}

#[test]
fn build_returns_the_manifest_it_writes_and_reports_progress() {
    let Some(shared) = motions() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("motions");
    for (from, to) in [
        ("cmu_daz/09_01.bvh.gz", "cmu/09_01.bvh.gz"),
        ("hdm05_cuts/HDM_bd_hopBothLegs1hops_005_120.amc.gz", "hdm05/HDM_bd_hopBothLegs1hops_005_120.amc.gz"),
        ("hdm05_cuts/HDM_bd.asf.gz", "hdm05/HDM_bd.asf.gz"),
        ("hdm05_cuts/HDM_dg_hopBothLegs1hops_026_120.amc.gz", "hdm05/HDM_dg_hopBothLegs1hops_026_120.amc.gz"),
        ("hdm05_cuts/HDM_tr_rotateArmsBothBackward1Reps_015_120.amc.gz", "hdm05/HDM_tr_rotate_015_120.amc.gz"),
    ] {
        let to = dir.join(to);
        std::fs::create_dir_all(to.parent().unwrap()).unwrap();
        std::fs::copy(shared.join(from), to).unwrap();
    }
    let out = tmp.path().join("out");
    let config = SynthConfig {
        subjects: 12,
        seed: 0,
        max_frames: Some(40),
        splits: mocap_synth::generate::SplitFractions { train: 0.4, validation: 0.3, test: 0.3 },
        ..SynthConfig::default()
    };
    let options = DatasetOptions {
        // HDM05's dg actor, whose ASF is in testdata.
        asf_dirs: vec![shared.join("../testdata/asf_amc")],
        preview: 1,
        marker_set_source: "builtin:cmu41".into(),
        ..DatasetOptions::new(dir.clone(), out.clone(), Rig::body24(), MarkerSet::cmu41(), config)
    };
    #[derive(Default)]
    struct Seen {
        files: usize,
        read: usize,
        skipped: Vec<String>,
        frames: usize,
        made: usize,
        order: Vec<&'static str>,
    }
    let seen = Mutex::new(Seen::default());
    let progress = |p: Progress<'_>| {
        let mut s = seen.lock().unwrap();
        match p {
            Progress::Reading { files } => (s.files, s.order) = (files, vec!["reading"]),
            Progress::FileRead => s.read += 1,
            Progress::Read { skipped, .. } => {
                s.skipped = skipped.iter().map(|k| k.file.clone()).collect();
                s.order.push("read");
            }
            Progress::Making { frames } => (s.frames, _) = (frames, s.order.push("making")),
            Progress::Frames(n) => s.made += n,
            Progress::Made => s.order.push("made"),
            _ => {}
        }
    };
    let dataset = build(&options, &progress).unwrap();
    let s = seen.into_inner().unwrap();
    assert_eq!(s.order, ["reading", "read", "making", "made"]);
    assert_eq!((s.files, s.read), (4, 4));
    assert_eq!(s.skipped, ["hdm05/HDM_tr_rotate_015_120.amc.gz"]);
    assert_eq!(dataset.motions_read, 3);
    assert_eq!((s.frames, s.made), (dataset.frames, dataset.frames));
    assert!(dataset.frames > 0);

    let m = &dataset.manifest;
    let written = std::fs::read_to_string(out.join("manifest.json")).unwrap();
    assert_eq!(written, serde_json::to_string_pretty(m).unwrap() + "\n");
    assert_eq!(m.generator, format!("mocap-synth {}", env!("CARGO_PKG_VERSION")));
    assert_eq!(m.skipped.len(), 1);
    assert!(m.skipped[0].reason.contains("no ASF skeleton"), "{}", m.skipped[0].reason);
    let files: Vec<&str> = m.motions.iter().map(|e| e.file.as_str()).collect();
    let expect = [
        "cmu/09_01.bvh.gz",
        "hdm05/HDM_bd_hopBothLegs1hops_005_120.amc.gz",
        "hdm05/HDM_dg_hopBothLegs1hops_026_120.amc.gz",
    ];
    assert_eq!(files, expect);
    let mut frames = 0;
    for (split, shards) in &m.shards {
        assert!(!shards.is_empty(), "{split}: every split has a shard");
        for shard in shards {
            let len = std::fs::metadata(out.join(&shard.file)).unwrap().len();
            assert_eq!(len, shard.bytes, "{}", shard.file);
            frames += shard.frames;
        }
    }
    assert_eq!(frames, dataset.frames);
    assert_eq!(m.preview.len(), 1);
    let stem: String =
        m.preview[0].chars().map(|c| if c.is_ascii_alphanumeric() || "._-".contains(c) { c } else { '_' }).collect();
    assert!(out.join("preview").join(format!("{stem}_raw.c3d")).is_file());

    let again = build(&options, &|_| {}).unwrap_err();
    assert!(matches!(&again, DatasetError::NotEmpty(p) if p == &out), "{again}");
    assert!(again.to_string().contains("not empty (pass --force"), "{again}");
    let forced = build(&DatasetOptions { force: true, ..options.clone() }, &|_| {}).unwrap();
    assert_eq!(
        std::fs::read_to_string(out.join("manifest.json")).unwrap(),
        written,
        "the same options, the same files"
    );
    assert_eq!(forced.frames, dataset.frames);

    let missing = DatasetOptions { motions: tmp.path().join("nothing"), out: tmp.path().join("o2"), ..options };
    assert!(matches!(build(&missing, &|_| {}), Err(DatasetError::NotAFolder(_))));
}
