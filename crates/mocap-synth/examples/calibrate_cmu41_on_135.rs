//! Calibrates the `cmu41` set on the other real pair, CMU 135_02 (C3D + CMU's Vicon solve),
//! rather than on HDM05 as the shipped set is, and writes it to OUT: a set whose places were
//! never measured on HDM05, to judge HDM05 with (`bench/runs/2026-12-25-held-out-places.md`).
//! The world transform is fitted (CMU's lab axes are Vicon's, as HDM05's, but its origin is
//! not given). Needs `../shared/testdata` (or `$MOCAP_SHARED`). Run from the repository root:
//!
//! ```text
//! cargo run --release -p mocap-synth --example calibrate_cmu41_on_135 -- OUT.json
//! ```

#[path = "../tests/support/hdm05.rs"]
mod hdm05;

use hdm05::{acclaim, print_report};
use mocap_formats::{ReadOptions, read_markers};
use mocap_synth::markerset::{CalibrationOptions, MarkerSet, WorldFrame, calibrate};
use mocap_synth::retarget::retarget;
use mocap_synth::rig::{JointMap, Rig};
use mocap_testdata::shared;

fn main() {
    let out = std::env::args().nth(1).expect("usage: calibrate_cmu41_on_135 OUT.json");
    let (s, m) =
        acclaim("testdata/asf_amc/cmu_135_02.amc", "testdata/asf_amc/cmu_135.asf").expect("the shared test data");
    let rig = Rig::body24();
    let (skeleton, motion) = retarget(&s, &m, &JointMap::acclaim(), &rig).unwrap();
    let take = read_markers(&shared("testdata/c3d/cmu_135_02.c3d").unwrap(), &ReadOptions::default()).unwrap().take;
    // AMC frame i is C3D frame i (SOURCES.md); the first 10 s, as the kata's first moves.
    let options = CalibrationOptions { world: WorldFrame::Fit, frames: Some(0..1200), ..CalibrationOptions::default() };
    let (mut set, fit) = calibrate(&MarkerSet::cmu41(), &rig, &skeleton, &motion, &take, &options).unwrap();
    print_report("calibrated on CMU 135_02", &fit);
    set.description = "The 41-marker Vicon layout of CMU, on body24, calibrated from CMU 135_02 (C3D + CMU's \
        Vicon solve of subject 135, retargeted with the acclaim map): for judging HDM05 with places measured elsewhere."
        .into();
    set.measured_on = Some(skeleton.joints.iter().map(|j| j.offset).collect());
    std::fs::write(&out, set.to_json(&rig)).unwrap();
    eprintln!("wrote {out}");
}
