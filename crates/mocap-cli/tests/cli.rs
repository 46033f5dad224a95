//! The `mocap` binary end to end: `info --json` snapshots of every shared test file,
//! conversions, and the error contract (one line naming the file, exit status 1, never
//! a panic).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn mocap(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mocap")).args(args).output().expect("run mocap")
}

fn shared(dir: &str) -> Option<PathBuf> {
    mocap_testdata::shared(&format!("testdata/{dir}"))
}

fn files(dir: &Path) -> Vec<PathBuf> {
    mocap_testdata::files(dir, "")
}

/// What `info --json` says of a file, or the error it gives: the snapshot of one file.
fn info_snapshot(path: &Path) -> String {
    let mut args = vec!["info", "--json", "--quiet", path.to_str().unwrap()];
    let skeleton = asf_for(path);
    if let Some(asf) = &skeleton {
        args.extend(["--skeleton", asf.to_str().unwrap()]);
    }
    let out = mocap(&args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    match out.status.code() {
        Some(0) => String::from_utf8(out.stdout).unwrap(),
        Some(1) => {
            let name = path.file_name().unwrap().to_string_lossy();
            assert_eq!(stderr.lines().count(), 1, "{name}: the error must be one line: {stderr}");
            assert!(stderr.contains(name.as_ref()), "{name}: the error must name the file: {stderr}");
            // The folder differs between machines; the file name and message do not.
            format!("error: {}", stderr.trim().replace(&path.parent().unwrap().display().to_string(), "<testdata>"))
        }
        code => panic!("{}: exit status {code:?} (a panic?): {stderr}", path.display()),
    }
}

/// The skeleton of an AMC motion: the ASF beside it whose name starts its name
/// (`cmu_11_01.amc` -> `cmu_11.asf`, `hdm05_HDM_dg_06-03_03_120.amc` -> `hdm05_HDM_dg.asf`).
fn asf_for(amc: &Path) -> Option<PathBuf> {
    if !amc.extension().is_some_and(|e| e.eq_ignore_ascii_case("amc")) {
        return None;
    }
    let stem = amc.file_stem()?.to_string_lossy().to_string();
    files(amc.parent()?)
        .into_iter()
        .filter(|p| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("asf")))
        .filter(|p| stem.starts_with(p.file_stem().unwrap().to_string_lossy().as_ref()))
        .max_by_key(|p| p.as_os_str().len())
}

fn snapshot_corpus(dir: &str, at_least: usize) {
    let Some(root) = shared(dir) else { return };
    let files = files(&root);
    assert!(files.len() >= at_least, "expected at least {at_least} files in {dir}, found {}", files.len());
    for path in files {
        let name = path.file_name().unwrap().to_string_lossy().replace('.', "_");
        insta::assert_snapshot!(format!("{dir}__{name}"), info_snapshot(&path));
    }
}

#[test]
fn info_json_of_every_c3d_file() {
    snapshot_corpus("c3d", 40);
}

#[test]
fn info_json_of_every_trc_file() {
    snapshot_corpus("trc", 8);
}

#[test]
fn info_json_of_every_bvh_file() {
    snapshot_corpus("bvh", 9);
}

#[test]
fn info_json_of_every_asf_amc_file() {
    snapshot_corpus("asf_amc", 4);
}

#[test]
fn info_json_of_every_fbx_file() {
    snapshot_corpus("fbx", 16);
}

#[test]
fn info_json_of_every_gltf_file() {
    snapshot_corpus("gltf", 5);
}

#[test]
fn info_json_has_the_documented_fields() {
    let Some(dir) = shared("c3d") else { return };
    let out = mocap(&["info", "--json", dir.join("cmu_85_02.c3d").to_str().unwrap()]);
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for key in ["format", "frame_rate", "frame_count", "first_frame", "units", "markers", "analog_channels", "events"] {
        assert!(v.get(key).is_some(), "missing `{key}` in {v}");
    }
    assert_eq!(v["format"], "c3d");
    assert_eq!(v["frame_count"], 810);
    assert_eq!(v["markers"][0], "Male:LFWT");
}

#[test]
fn convert_c3d_to_c3d_and_trc_and_back() {
    let Some(dir) = shared("c3d") else { return };
    let tmp = tempfile::tempdir().unwrap();
    let input = dir.join("c3dorg_s01_Eb015vi.c3d");
    let c3d = tmp.path().join("out.c3d");
    let trc = tmp.path().join("out.trc");
    let back = tmp.path().join("back.c3d");
    for (from, to) in [(&input, &c3d), (&c3d, &trc), (&trc, &back)] {
        let out = mocap(&["convert", from.to_str().unwrap(), to.to_str().unwrap()]);
        assert!(
            out.status.success(),
            "{} -> {}: {}",
            from.display(),
            to.display(),
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let summary = |p: &Path| -> serde_json::Value {
        serde_json::from_slice(&mocap(&["info", "--json", "-q", p.to_str().unwrap()]).stdout).unwrap()
    };
    let (a, b) = (summary(&input), summary(&back));
    for key in ["frame_rate", "frame_count", "markers", "valid_ratio"] {
        assert_eq!(a[key], b[key], "{key} changed through C3D -> TRC -> C3D");
    }
    // No temporary files are left beside the outputs.
    let names: Vec<String> =
        std::fs::read_dir(tmp.path()).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into()).collect();
    assert_eq!(names.len(), 3, "{names:?}");
}

#[test]
fn convert_never_overwrites_its_input() {
    let Some(dir) = shared("c3d") else { return };
    let tmp = tempfile::tempdir().unwrap();
    let copy = tmp.path().join("take.c3d");
    std::fs::copy(dir.join("btk_MyCube.c3d"), &copy).unwrap();
    let before = std::fs::read(&copy).unwrap();
    let same = tmp.path().join(".").join("take.c3d");
    let out = mocap(&["convert", copy.to_str().unwrap(), same.to_str().unwrap(), "--int16"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("refusing to overwrite"));
    assert_eq!(std::fs::read(&copy).unwrap(), before);
}

#[test]
fn bad_input_is_one_line_and_exit_1() {
    let tmp = tempfile::tempdir().unwrap();
    let junk = tmp.path().join("junk.c3d");
    std::fs::write(&junk, vec![7u8; 1000]).unwrap();
    let missing = tmp.path().join("missing.c3d");
    let unknown = tmp.path().join("take.xyz");
    std::fs::write(&unknown, b"x").unwrap();
    for (path, expect) in [(&junk, "not a C3D file"), (&missing, "No such file"), (&unknown, "unknown file extension")]
    {
        let out = mocap(&["info", path.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{err}");
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(err.contains(expect) && err.contains(path.file_name().unwrap().to_str().unwrap()), "{err}");
    }
}

/// Issue 11: one message each, naming what the user gave: the OS error once for a
/// missing file, the output path (not the hidden temporary file) for an output folder
/// that does not exist, and "is a directory" for a folder.
#[test]
fn r11_error_messages_name_what_the_user_gave_once() {
    let tmp = tempfile::tempdir().unwrap();
    let missing = tmp.path().join("missing.c3d");
    let out = mocap(&["info", missing.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert_eq!(err.matches("No such file or directory").count(), 1, "{err}");
    assert_eq!(err.trim(), format!("mocap: error: {}: No such file or directory (os error 2)", missing.display()));

    let input = tmp.path().join("in.c3d");
    let mut take = mocap_core::MarkerTake::new(100.0, vec!["A".into()], 3);
    take.set_position(0, 0, mocap_core::Vec3::ONE);
    mocap_formats::write_markers(&take, &input, &Default::default()).unwrap();
    let output = tmp.path().join("missing_dir/x.trc");
    let out = mocap(&["convert", input.to_str().unwrap(), output.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains(&format!("{}: No such file or directory", output.display())), "{err}");
    // The temporary folder's own name starts with `.tmp`: look only past it.
    let shown = err.replace(&tmp.path().display().to_string(), "<tmp>");
    assert!(!shown.contains(".tmp") && !shown.contains(".x.trc"), "{err}");

    for folder in [tmp.path().to_path_buf(), tmp.path().join("takes.c3d")] {
        std::fs::create_dir_all(&folder).unwrap();
        let out = mocap(&["info", folder.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{err}");
        assert_eq!(err.trim(), format!("mocap: error: {}: is a directory; give a file in it", folder.display()));
    }
}

/// Issue 11: Acclaim units. An ASF that says `length 0.45` is read in them, `--units
/// acclaim` is accepted (and named when a unit is not known), and a BVH given in them has
/// its lengths scaled by 0.0254/0.45 m.
#[test]
fn r11_acclaim_units() {
    let tmp = tempfile::tempdir().unwrap();
    let asf = tmp.path().join("subject.asf");
    std::fs::write(
        &asf,
        ":version 1.10\n:units\n  mass 1.0\n  length 0.45\n  angle deg\n:root\n  order TX TY TZ RX RY RZ\n  \
         axis XYZ\n  position 0 0 0\n  orientation 0 0 0\n:bonedata\n  begin\n    id 1\n    name up\n    \
         direction 0 1 0\n    length 10\n    axis 0 0 0 XYZ\n    dof rx\n  end\n:hierarchy\n  begin\n    root up\n  end\n",
    )
    .unwrap();
    let info = |args: &[&str]| -> serde_json::Value {
        let out = mocap(&[&["info", "--json", "-q"], args].concat());
        assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
        serde_json::from_slice(&out.stdout).unwrap()
    };
    assert_eq!(info(&[asf.to_str().unwrap()])["read_as"]["unit"], "acclaim");

    // The ASF as BVH (centimetres): the bone's 10 units are 56.44 cm. Read back in acclaim
    // units, those 56.44 units are 318.6 cm.
    let bvh = tmp.path().join("subject.bvh");
    let out = mocap(&["convert", "-q", asf.to_str().unwrap(), bvh.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    let text = std::fs::read_to_string(&bvh).unwrap();
    assert!(text.contains(" 56.44444"), "{text}");
    let v = info(&["--units", "acclaim", bvh.to_str().unwrap()]);
    assert_eq!(v["read_as"]["unit"], "acclaim");
    let back = tmp.path().join("back.bvh");
    let out = mocap(&["convert", "-q", "--units", "acclaim", bvh.to_str().unwrap(), back.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    let text = std::fs::read_to_string(&back).unwrap();
    assert!(text.contains(" 318.59"), "56.444444 acclaim units are 318.5975 cm: {text}");

    let out = mocap(&["info", "--units", "furlong", bvh.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("use mm, cm, m, in or acclaim"));
}

#[test]
fn units_and_up_overrides_apply() {
    let Some(dir) = shared("c3d") else { return };
    let file = dir.join("c3dorg_s16_basketball.c3d");
    let out = mocap(&["info", "--json", "-q", "--units", "m", "--up", "y", file.to_str().unwrap()]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["read_as"]["unit"], "m");
    assert_eq!(v["read_as"]["up"], "y");
}
