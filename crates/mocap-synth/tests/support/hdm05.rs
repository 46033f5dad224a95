//! The HDM05 take with both markers and a solved skeleton, which the marker set is
//! calibrated on: for the rig tests and the `regenerate_cmu41` example (each uses a
//! subset, hence the `dead_code` allowance).
#![allow(dead_code)]

use mocap_core::{MarkerTake, Motion, Skeleton};
use mocap_formats::{ReadOptions, read_amc, read_markers};
use mocap_synth::markerset::{CalibrationOptions, FitReport, WorldFrame};
use mocap_synth::retarget::retarget;
use mocap_synth::rig::{JointMap, Rig};
use mocap_testdata::shared;

/// An Acclaim ASF/AMC pair from the shared data.
pub fn acclaim(amc: &str, asf: &str) -> Option<(Skeleton, Motion)> {
    let f = read_amc(&shared(amc)?, &shared(asf)?, &ReadOptions::default()).unwrap();
    Some((f.skeleton, f.motion))
}

/// The HDM05 take with both markers and solved skeleton: the AMC on body24, and the C3D.
pub fn hdm05_pair() -> Option<(Skeleton, Motion, MarkerTake)> {
    // AMC frame 1 is C3D frame 2925, the C3D's first (SOURCES.md): index 0 for both.
    let (s, m) = acclaim("testdata/asf_amc/hdm05_HDM_dg_06-03_03_120.amc", "testdata/asf_amc/hdm05_HDM_dg.asf")?;
    let (skeleton, motion) = retarget(&s, &m, &JointMap::acclaim(), &Rig::body24()).unwrap();
    let take = read_markers(&shared("testdata/c3d/hdm05_HDM_dg_06-03_03_120.c3d")?, &ReadOptions::default()).unwrap();
    Some((skeleton, motion, take.take))
}

/// The HDM05 pair's alignment: same frame index, Vicon's axis permutation.
pub fn hdm05_options() -> CalibrationOptions {
    CalibrationOptions { world: WorldFrame::hdm05(), ..CalibrationOptions::default() }
}

pub fn print_report(what: &str, report: &FitReport) {
    let (axis, angle) = report.world.0.to_axis_angle();
    eprintln!(
        "{what}: mean RMS {:.1} mm; take -> skeleton world: {:.2}° about {axis:.3}, then {:.4}",
        report.mean_rms() * 1e3,
        angle.to_degrees(),
        report.world.1
    );
    for m in &report.markers {
        eprintln!("  {:5} {:4} frames  RMS {:5.1} mm  max {:5.1} mm", m.name, m.frames, m.rms * 1e3, m.max * 1e3);
    }
}
