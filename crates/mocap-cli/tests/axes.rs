//! Axes and units from the body (issue #24, item 5): `mocap solve` on real captures from
//! the shared test data. A file that declares no axes and is Y up (a Vicon production suit)
//! is turned upright before solving, with a warning; `--up` overrules the body; files that
//! declare their axes correctly solve as before, without the warning.

use mocap_formats::{ReadOptions, read_skeletal};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn c3d(name: &str) -> Option<PathBuf> {
    Some(mocap_testdata::shared("testdata/c3d")?.join(name))
}

fn mocap(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mocap")).args(args).output().expect("run mocap")
}

/// Share of frames whose trunk (root joint to `head`, by forward kinematics of the written
/// animation) is within 60 degrees of +Z.
fn upright_share(animation: &Path) -> f64 {
    let f = read_skeletal(animation, &ReadOptions::default()).unwrap();
    let head = f.skeleton.index("head").expect("a head joint");
    mocap_core::orient::upright_share(&f.skeleton, &f.motion, head)
}

const BODY_WARNING: &str = "the labelled body says";

#[test]
fn a_y_up_capture_that_declares_no_axes_is_solved_upright_with_a_warning() {
    let Some(input) = c3d("nimble_nick_freeform_001.c3d") else { return };
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("nick.bvh");
    let run = mocap(&["solve", input.to_str().unwrap(), out.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stderr}");
    let warning =
        stderr.lines().find(|l| l.contains(BODY_WARNING)).unwrap_or_else(|| panic!("no axes warning in:\n{stderr}"));
    assert!(warning.starts_with("mocap: warning: "), "{warning}");
    assert!(warning.contains("declares no axes; the labelled body says Y is up"), "{warning}");
    assert!(warning.ends_with("solved with Y up (override with --up)"), "{warning}");
    let share = upright_share(&out);
    eprintln!("nimble_nick_freeform_001: {:.1}% of frames upright", 100.0 * share);
    assert!(share > 0.8, "only {:.1}% of frames upright", 100.0 * share);

    // The user's word wins: told Y up, nothing to assume and the same solve, byte for byte.
    let told = tmp.path().join("nick_y.bvh");
    let run = mocap(&["solve", input.to_str().unwrap(), told.to_str().unwrap(), "--up", "y"]);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stderr}");
    assert!(!stderr.contains(BODY_WARNING), "{stderr}");
    assert!(std::fs::read(&told).unwrap() == std::fs::read(&out).unwrap(), "--up y and the inferred Y up differ");
    // Told Z up (wrongly): the body is not consulted, and the solve lies down as the file does.
    let told = tmp.path().join("nick_z.bvh");
    let run = mocap(&["-q", "solve", input.to_str().unwrap(), told.to_str().unwrap(), "--up", "z"]);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    assert!(upright_share(&told) < 0.5);
}

#[test]
fn a_take_given_to_the_solve_comes_back_as_solved() {
    // nimble declares no axes and has a label held by another marker: the take is turned
    // upright and relabelled in place, and the solve is the one made on copies.
    let Some(input) = c3d("nimble_nick_freeform_001.c3d") else { return };
    use mocap_solver::capture::{Model, SolveOptions, SolverKind};
    let take = mocap_formats::read_markers(&input, &ReadOptions::default()).unwrap().take;
    let model = Model::embedded(SolverKind::DEFAULT).unwrap();
    let on_copies = model.solve_capture(&take, &SolveOptions::default()).unwrap();
    let (in_place, as_solved) = model.solve_capture_owned(take.clone(), &SolveOptions::default()).unwrap();
    assert!(in_place.assumed.is_some() && in_place.relabels.iter().any(|r| r.solved_again));
    assert_eq!((&in_place.skeleton, &in_place.motion), (&on_copies.skeleton, &on_copies.motion));
    assert_eq!(as_solved.take(), &*on_copies.oriented(&take), "upright, and no longer relabelled");
    // (Compared as printed: a frame with no marker is NaN.)
    let printed = |r: mocap_solver::capture::Residuals| format!("{r:?}");
    assert_eq!(printed(in_place.residuals(&as_solved).unwrap()), printed(on_copies.residuals(&take).unwrap()));
}

#[test]
fn captures_that_declare_their_axes_correctly_get_no_assumption() {
    for name in ["cmu_85_02.c3d", "hdm05_HDM_dg_06-03_03_120.c3d"] {
        let Some(input) = c3d(name) else { return };
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("solved.bvh");
        let run = mocap(&["solve", input.to_str().unwrap(), out.to_str().unwrap()]);
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert!(run.status.success(), "{name}: {stderr}");
        assert!(!stderr.contains(BODY_WARNING), "{name}: {stderr}");
        assert!(!stderr.contains("override with --units"), "{name}: {stderr}");
        let share = upright_share(&out);
        eprintln!("{name}: {:.1}% of frames upright", 100.0 * share);
        assert!(share > 0.8, "{name}: only {:.1}% of frames upright", 100.0 * share);
    }
}
