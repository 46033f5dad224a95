/*!
Test-only helpers: where the integration tests find the shared test data, a folder kept
beside the repository (`<repo>/../shared`) because it is too large to commit.

- `MOCAP_SHARED=<dir>` puts the folder elsewhere (a relative path is taken from the
  repository root).
- Where the data is absent, [`shared`] prints a visible `SKIPPED: ...` line and the test
  passes without it; with `MOCAP_REQUIRE_SHARED=1` (set by CI) it panics instead, so
  missing data fails the run.
*/
#![deny(missing_docs)]

use std::path::{Path, PathBuf};

/// The repository root.
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The shared data folder: `$MOCAP_SHARED` when set, else `<repo>/../shared`.
pub fn root() -> PathBuf {
    match std::env::var_os("MOCAP_SHARED").filter(|p| !p.is_empty()) {
        Some(p) => repo().join(p),
        None => repo().join("../shared"),
    }
}

/// Whether `MOCAP_REQUIRE_SHARED=1`: missing shared data is a failure, not a skip.
pub fn required() -> bool {
    std::env::var_os("MOCAP_REQUIRE_SHARED").is_some_and(|v| v == "1")
}

/// `<shared>/<sub>` (a file or folder) when it exists. Otherwise `None` after a visible
/// `SKIPPED` line, or a panic when [`required`].
pub fn shared(sub: &str) -> Option<PathBuf> {
    let p = root().join(sub);
    if p.exists() {
        return Some(p);
    }
    if required() {
        panic!("{} is absent and MOCAP_REQUIRE_SHARED=1 (set MOCAP_SHARED to the shared data folder)", p.display());
    }
    eprintln!("SKIPPED: {} is absent (the shared test data is present in CI)", p.display());
    None
}

/// The files of `dir` whose names end in `ext` (`""` for all), sorted.
pub fn files(dir: &Path, ext: &str) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.to_string_lossy().ends_with(ext))
        .collect();
    v.sort();
    v
}

/// A path's file name.
pub fn name(p: &Path) -> String {
    p.file_name().unwrap().to_string_lossy().into_owned()
}

/// Fills `dir` with a small motion library from `<shared>/motions`, laid out as users keep
/// one: a BVH, an AMC with its ASF, an AMC whose ASF is elsewhere (HDM05's dg actor, whose
/// ASF is in testdata), and an AMC with no ASF anywhere. `None` (skipped) without the data.
pub fn motion_library(dir: &Path) -> Option<()> {
    let motions = shared("motions")?;
    for (from, to) in [
        ("cmu_daz/09_01.bvh.gz", "cmu/09_01.bvh.gz"),
        ("hdm05_cuts/HDM_bd_hopBothLegs1hops_005_120.amc.gz", "hdm05/HDM_bd_hopBothLegs1hops_005_120.amc.gz"),
        ("hdm05_cuts/HDM_bd.asf.gz", "hdm05/HDM_bd.asf.gz"),
        ("hdm05_cuts/HDM_dg_hopBothLegs1hops_026_120.amc.gz", "hdm05/HDM_dg_hopBothLegs1hops_026_120.amc.gz"),
        ("hdm05_cuts/HDM_tr_rotateArmsBothBackward1Reps_015_120.amc.gz", "hdm05/HDM_tr_rotate_015_120.amc.gz"),
    ] {
        let to = dir.join(to);
        std::fs::create_dir_all(to.parent().unwrap()).unwrap();
        std::fs::copy(motions.join(from), to).unwrap();
    }
    Some(())
}
