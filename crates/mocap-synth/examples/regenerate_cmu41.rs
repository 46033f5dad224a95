//! Rewrites the shipped marker set, `assets/markersets/cmu41.json`, by calibrating the
//! template on the HDM05 take with both markers and a solved skeleton, with the skeleton it
//! was measured on (HDM05's on `body24`, its `measured_on`: what synthetic suits scale from
//! and the markers' anatomical anchors are measured from), and its fit report
//! `assets/markersets/cmu41_fit.md`. Needs `../shared/testdata` (or
//! `$MOCAP_SHARED`). Run from the repository root:
//!
//! ```text
//! cargo run -p mocap-synth --example regenerate_cmu41
//! ```

#[path = "../tests/support/hdm05.rs"]
mod hdm05;

use glam::Quat;
use hdm05::{hdm05_options, hdm05_pair, print_report};
use mocap_synth::markerset::{CalibrationOptions, MarkerSet, WorldFrame, calibrate, evaluate};
use mocap_synth::rig::Rig;
use std::path::Path;

fn main() {
    let (skeleton, motion, take) = hdm05_pair().expect("the shared test data");
    let rig = Rig::body24();
    let mut template = MarkerSet::cmu41();
    template.description = "The 41-marker Vicon layout of CMU and HDM05, on body24. Calibrated from HDM05 \
        HDM_dg_06-03_03_120 (C3D + ASF/AMC retargeted with the acclaim map); fit errors in cmu41_fit.md."
        .into();
    let calibrate_with =
        |options: &CalibrationOptions| calibrate(&template, &rig, &skeleton, &motion, &take, options).unwrap();
    let (mut set, fit) = calibrate_with(&hdm05_options());
    print_report("calibrated", &fit);
    // The skeleton the offsets were measured on: where each marker sits from its joints.
    set.measured_on = Some(skeleton.joints.iter().map(|j| j.offset).collect());
    let assets = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/markersets");
    std::fs::write(assets.join("cmu41.json"), set.to_json(&rig)).unwrap();

    let (first, _) = calibrate_with(&CalibrationOptions { frames: Some(0..101), ..hdm05_options() });
    let held =
        evaluate(&first, &skeleton, &motion, &take, &CalibrationOptions { frames: Some(101..202), ..hdm05_options() })
            .unwrap();
    let (_, single) = calibrate_with(&CalibrationOptions { blend: false, ..hdm05_options() });
    let (_, fitted) = calibrate_with(&CalibrationOptions { world: WorldFrame::Fit, ..hdm05_options() });
    let shifts: Vec<String> = (-3i64..=3)
        .map(|shift| {
            let (_, r) = calibrate_with(&CalibrationOptions { frame_offset: shift, blend: false, ..hdm05_options() });
            format!("| {shift:+} | {:.1} |", r.mean_rms() * 1e3)
        })
        .collect();
    let (axis, angle) = fitted.world.0.to_axis_angle();
    // As a turn of at most 180°, and its distance from the permutation (2 asin |xyz|).
    let (axis, angle) =
        if angle > std::f32::consts::PI { (-axis, std::f32::consts::TAU - angle) } else { (axis, angle) };
    let turn = 2.0 * (fitted.world.0 * Quat::from_rotation_z(std::f32::consts::FRAC_PI_2)).xyz().length().asin();
    let mut md = String::new();
    md.push_str("# cmu41 calibration fit\n\n");
    md.push_str(
        "Written by `cargo run -p mocap-synth --example regenerate_cmu41` (crates/mocap-synth/examples/regenerate_cmu41.rs).\n\n\
        Data: HDM05 `HDM_dg_06-03_03_120` from `shared/testdata/` (a walk of about 3 m): the C3D markers (`Daniel:` \
        labels, 202 frames at 120 Hz) and the Vicon solve `hdm05_HDM_dg.asf` + `.amc`, retargeted onto body24 with \
        `assets/maps/acclaim.json`.\n\n\
        Frames: AMC frame 1 is C3D frame 2925, the file's first (SOURCES.md). Shifting the take against the motion fits \
        worse (single-joint fits, mean RMS):\n\n| take shift (frames) | mean RMS (mm) |\n|---|---|\n",
    );
    md.push_str(&shifts.join("\n"));
    md.push_str(&format!(
        "\n\nWorld frames: Vicon wrote the ASF/AMC with the lab axes permuted cyclically (file x, y, z = lab Y, Z, X), \
        so after the ASF reader's Y-up conversion the C3D maps onto the skeleton by a -90° turn about Z and no \
        translation (`WorldFrame::hdm05`); the calibration uses that. Fitting the transform instead finds a turn of \
        {:.2}° about ({:.3}, {:.3}, {:.3}) ({:.2}° from the permutation) and a shift of ({:.1}, {:.1}, {:.1}) mm, \
        with a mean RMS of {:.1} mm: no better, because in a straight walk the trunk hardly turns and the transform \
        trades against the trunk markers' offsets.\n\n",
        angle.to_degrees(),
        axis.x,
        axis.y,
        axis.z,
        turn.to_degrees(),
        fitted.world.1.x * 1e3,
        fitted.world.1.y * 1e3,
        fitted.world.1.z * 1e3,
        fitted.mean_rms() * 1e3,
    ));
    md.push_str(&format!(
        "Mean per-marker RMS: **{:.1} mm** ({:.1} mm with single joints only). Calibrated on frames 0..101 and \
        evaluated on 101..202: {:.1} mm.\n\n\
        What remains is mostly the Vicon solve's own misfit, not the skinning: the four pelvis markers share one \
        residual, a vertical bounce of up to 2 cm over the gait cycle that the solved skeleton does not follow (its \
        ankles fit the ankle markers to 2 mm), and the trunk and head markers carry the same. On top come soft tissue \
        and marker wobble, and the head sitting at Acclaim's upperneck (its head markers also carry the upper neck's \
        rotation). Joints are chosen from the template's joint and its parent and children, moving only for a tenth \
        less error: a walk cannot tell the spine joints apart.\n\n\
        | marker | part | joints (weight) | frames | RMS (mm) | max (mm) | single joint RMS (mm) |\n|---|---|---|---|---|---|---|\n",
        fit.mean_rms() * 1e3,
        single.mean_rms() * 1e3,
        held.mean_rms() * 1e3
    ));
    for ((m, f), s) in set.markers.iter().zip(&fit.markers).zip(&single.markers) {
        let joints: Vec<String> =
            m.influences.iter().map(|i| format!("{} ({:.2})", rig.joints()[i.joint].name, i.weight)).collect();
        md.push_str(&format!(
            "| {} | {} | {} | {} | {:.1} | {:.1} | {:.1} |\n",
            m.name,
            m.part.name(),
            joints.join(", "),
            f.frames,
            f.rms * 1e3,
            f.max * 1e3,
            s.rms * 1e3
        ));
    }
    std::fs::write(assets.join("cmu41_fit.md"), md).unwrap();
}
