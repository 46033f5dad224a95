//! The suits studios use (issue #24, items 1-3): every full-body real capture of the
//! shared test data gets its suit chosen by its labels, a suit described only by each
//! label's segment solves the production-suit take, and a suit with a shipped model of its
//! own is solved by it. With them, what a real take's Vicon solve can tell of the solver's.

use mocap_formats::{ReadOptions, read_markers};
use mocap_solver::capture::{FLAG_RESIDUAL, Model, SolveOptions, SolverKind};
use mocap_solver::refine::Refinement;
use mocap_solver::suit::choose_suit;
use mocap_synth::markerset::MarkerSet;
use std::path::{Path, PathBuf};

fn c3d(name: &str) -> Option<PathBuf> {
    Some(mocap_testdata::shared("testdata/c3d")?.join(name))
}

#[test]
fn every_full_body_real_capture_gets_its_suit_by_its_labels() {
    let Some(dir) = mocap_testdata::shared("testdata/c3d") else { return };
    let model = Model::embedded(SolverKind::DEFAULT).unwrap();
    let solver = model.solver();
    let suits = MarkerSet::shipped();
    // (capture, suit, markers of the suit in it, model inputs they fill)
    let expected = [
        ("cmu_85_02.c3d", "cmu41", 41, 41),
        ("cmu_135_02.c3d", "cmu41", 41, 41),
        ("hdm05_HDM_dg_06-03_03_120.c3d", "cmu41", 41, 41),
        ("ktk_kinematics_tennis_serve_nan.c3d", "plug-in-gait", 39, 39),
        ("nimble_nick_freeform_001.c3d", "production53", 53, 40),
        ("c3dorg_s00_MotionAnalysis_Walk1.c3d", "motion-analysis", 25, 25),
        ("c3dorg_s11_evart.c3d", "motion-analysis", 22, 22),
        ("ezc3d_Qualisys.c3d", "qualisys-anatomical", 55, 40),
    ];
    for (file, suit, matched, filled) in expected {
        let take = read_markers(&dir.join(file), &ReadOptions::default()).unwrap().take;
        let found = choose_suit(&suits, solver.marker_names(), solver.reference_markers(), &take)
            .unwrap_or_else(|e| panic!("{file}: {e}"));
        assert_eq!(
            (found.suit.name.as_str(), found.matched_count(), found.filled_inputs()),
            (suit, matched, filled),
            "{file}: ranking {:?}",
            found.ranking
        );
        // The production suit names none of cmu41's shoulder and radial wrist markers; its
        // front shoulder and outer wrist markers, 56-87 mm from them on their segments,
        // stand in for them.
        if suit == "production53" {
            let expected = [("LFSH", "LSHO"), ("LOWR", "LWRA"), ("RFSH", "RSHO"), ("ROWR", "RWRA")];
            let expected: Vec<(String, String)> =
                expected.iter().map(|(a, b)| (a.to_string(), b.to_string())).collect();
            assert_eq!(found.stand_ins(solver.marker_names()), expected);
        }
    }
}

#[test]
fn a_suit_given_only_by_segments_solves_the_production_take() {
    let Some(input) = c3d("nimble_nick_freeform_001.c3d") else { return };
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../formats-testdata/suits/segments_only.json");
    let suit = mocap_solver::io::read_suit(path.to_str().unwrap()).unwrap();
    assert!(suit.markers.iter().all(|m| !m.placed && m.stands_for.is_none()));
    let take = read_markers(&input, &ReadOptions::default()).unwrap().take;
    let model = Model::embedded(SolverKind::DEFAULT).unwrap();
    let solved = model.solve_capture(&take, &SolveOptions { suit: Some(suit), ..SolveOptions::default() }).unwrap();
    assert_eq!(solved.suit.name, "my-production-suit");
    assert!(solved.suit.forced && solved.suit.matched == 53, "{}", solved.suit.summary());
    // From frame 975 the label RTOE sits on the right inner-wrist marker (RIWR is gone
    // there): given back to RIWR in all 115 of those frames where RTOE has a point, the
    // first three followed along its path (the solve's RIWR was not within 3 cm there yet).
    // Then no frame is over 30 mm: without following, 975-977 were; without the fit of
    // frame 519 at the model's rate (one arm marker 10 cm off), 1037 was, the capture's
    // frame between two of the model's. Without the relabelling, 8.8% were.
    let relabels: Vec<(&str, &str)> = solved.relabels.iter().map(|r| (r.label.as_str(), r.marker.as_str())).collect();
    assert_eq!(relabels, [("Nick01:RTOE", "RIWR")]);
    assert_eq!(solved.relabels[0].frames.first().map(|run| run.0), Some(975));
    assert!(solved.relabels[0].frame_count() >= 115, "{}", solved.relabels[0].summary());
    // Every marker is placed on its segment from the take: solved markers land near the
    // captured ones (measured: median 4.1 mm, every marker's median under 13 mm).
    let residuals = solved.residuals(&take).unwrap();
    assert!(residuals.median < 0.008, "{}", residuals.summary());
    let worst = residuals.worst_marker().unwrap();
    assert!(worst.1 < 0.02, "{}", residuals.summary());
    assert_eq!(residuals.share_over(FLAG_RESIDUAL), 0.0, "{}", residuals.summary());
}

#[test]
fn the_anatomical_calibration_brings_the_skeleton_closer_to_vicon() {
    let (Some(input), Some(asf_amc)) =
        (c3d("hdm05_HDM_dg_06-03_03_120.c3d"), mocap_testdata::shared("testdata/asf_amc"))
    else {
        return;
    };
    let options = ReadOptions::default();
    let take = read_markers(&input, &options).unwrap().take;
    let truth = mocap_formats::read_amc(
        &asf_amc.join("hdm05_HDM_dg_06-03_03_120.amc"),
        &asf_amc.join("hdm05_HDM_dg.asf"),
        &options,
    )
    .unwrap();
    let error = |refinement: fn(Refinement) -> Refinement| {
        let mut model = mocap_solver::solver::MocapSolverModel::embedded().unwrap();
        model.card.refinement = refinement(model.card.refinement);
        let solved = Model::MocapSolver(Box::new(model)).solve_capture(&take, &SolveOptions::default()).unwrap();
        solved.error_against(&take, &truth.skeleton, &truth.motion).unwrap().aligned_mm
    };
    // Measured: 14.9 mm with the network's skeleton, 14.9 with the shipped anchors (this
    // suit is where the network thinks: within their slack, they do nothing), 11.5 held at
    // the anchors. (The anchors were measured on this take's Vicon solve, so this checks
    // that they hold, not how well they carry to other takes: CMU 135_02, held out, went
    // from 51.7 to 43.5 mm with the shipped anchors and 38.8 held.)
    let free = error(|r| Refinement { anchor_prior: 0.0, ..r });
    let (shipped, held) = (error(|r| r), error(Refinement::held_at_anchors));
    assert!((shipped - free).abs() < 0.5, "JPE against Vicon: {free:.1} mm free, {shipped:.1} mm shipped");
    assert!(held < free - 2.5, "JPE against Vicon: {free:.1} mm free, {held:.1} mm held at the anchors");
}

#[test]
fn a_truth_that_does_not_follow_its_markers_shows_in_how_far_they_wander_in_it() {
    let (truth, take) = sample_in_suit(&MarkerSet::cmu41());
    let solved = Model::embedded(SolverKind::DEFAULT).unwrap().solve_capture(&take, &SolveOptions::default()).unwrap();
    let spread = |motion: &mocap_core::Motion| {
        solved.error_against(&take, &truth.skeleton, motion).unwrap().marker_spread_mm.expect("markers seen")
    };
    let (solve, worn) = spread(&truth.motion);
    // The same body swaying 30 mm about its markers, as a Vicon solve that does not hold
    // them would (CMU 135_02's pelvis markers wander 22 mm in its Vicon pelvis).
    let mut swaying = truth.motion.clone();
    let (n, root) = (swaying.joint_count, truth.skeleton.joints.iter().position(|j| j.parent.is_none()).unwrap());
    for f in 0..swaying.frame_count() {
        swaying.translations[f * n + root].x += 0.03 * (f as f32 * 0.05).sin();
    }
    let (same_solve, swayed) = spread(&swaying);
    eprintln!("markers' wander: solve {solve:.1} mm, the truth wearing them {worn:.1}, swaying {swayed:.1}");
    // Measured: the solve 2.0 mm, the truth wearing them 2.3 (its markers skinned to two
    // joints move in the first's frame), swaying 19.6.
    assert_eq!(solve, same_solve, "the solve's figure is the solve's alone");
    assert!(solve < 10.0 && worn < 3.0, "solve {solve:.1} mm, truth {worn:.1} mm");
    assert!(swayed > worn + 12.0, "swaying 30 mm: {swayed:.1} mm (worn: {worn:.1})");
}

/// The bundled sample's true motion worn in `suit`: each marker skinned at its nominal
/// place, every frame seen, no noise.
fn sample_in_suit(suit: &MarkerSet) -> (mocap_formats::SkeletalFile, mocap_core::MarkerTake) {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../formats-testdata/solve/synthetic_cmu41_martial_truth.bvh.gz");
    let truth = mocap_formats::read_skeletal(&path, &ReadOptions::default()).unwrap();
    let rig = mocap_synth::rig::Rig::body24();
    let joints: Vec<usize> = rig.joints().iter().map(|j| truth.skeleton.index(&j.name).unwrap()).collect();
    let frames = truth.motion.frame_count();
    let labels = suit.markers.iter().map(|m| format!("Skeleton_{}", m.name)).collect();
    let mut take = mocap_core::MarkerTake::new(truth.motion.frame_rate, labels, frames);
    for f in 0..frames {
        let world = truth.motion.world_transforms(&truth.skeleton, f);
        let world: Vec<_> = joints.iter().map(|&j| world[j]).collect();
        for (m, marker) in suit.markers.iter().enumerate() {
            take.set_position(f, m, mocap_synth::markerset::skin(&marker.influences, &world));
        }
    }
    (truth, take)
}

#[test]
fn a_suit_with_a_model_of_its_own_is_solved_by_it() {
    let suit = MarkerSet::shipped().into_iter().find(|s| s.name == "optitrack-baseline").unwrap();
    let (truth, take) = sample_in_suit(&suit);
    let jpe = |model: &Model| {
        let solved = model.solve_capture(&take, &SolveOptions::default()).unwrap();
        let error = solved.error_against(&take, &truth.skeleton, &truth.motion).unwrap();
        (solved.suit, error.jpe_mm)
    };
    let (chosen, own) = jpe(&Model::embedded(SolverKind::DEFAULT).unwrap());
    assert_eq!(chosen.name, "optitrack-baseline");
    assert!(chosen.suit_model && !chosen.forced, "{}", chosen.summary());
    assert!(chosen.summary().contains("its own model's 41 inputs"), "{}", chosen.summary());
    // The general model from its folder solves the suit through its inputs.
    let folder = Path::new(env!("CARGO_MANIFEST_DIR")).join("../mocap-solver/assets/mocap_solver");
    let (through_inputs, general) = jpe(&Model::load(&folder).unwrap());
    assert!(!through_inputs.suit_model, "{}", through_inputs.summary());
    // Measured: 13.1 mm by the suit's own model, 17.5 by the general one.
    eprintln!("JPE against the truth: {own:.1} mm by the suit's model, {general:.1} mm by the general one");
    assert!(own < general, "JPE: {own:.1} mm by the suit's own model, {general:.1} mm by the general one");
}

#[test]
fn the_real_takes_in_a_suit_with_a_model_of_its_own_are_solved_by_it() {
    let Some(dir) = mocap_testdata::shared("testdata/c3d") else { return };
    let model = Model::embedded(SolverKind::DEFAULT).unwrap();
    // Measured: Walk1 median 2.3 mm, worst marker RTHI 10.4; EVaRT 2.0 and RTHI 5.5; nimble
    // 3.9 and RBSH 13.1; no frame over 30 mm in any (the shared model: worst 13.7, 8.2 and
    // 13.2 mm, 0.8% of EVaRT's frames over).
    for (file, suit, worst_mm) in [
        ("c3dorg_s00_MotionAnalysis_Walk1.c3d", "motion-analysis", 12.0),
        ("c3dorg_s11_evart.c3d", "motion-analysis", 12.0),
        ("nimble_nick_freeform_001.c3d", "production53", 15.0),
    ] {
        let take = read_markers(&dir.join(file), &ReadOptions::default()).unwrap().take;
        let solved = model.solve_capture(&take, &SolveOptions::default()).unwrap();
        assert!(solved.suit.name == suit && solved.suit.suit_model, "{file}: {}", solved.suit.summary());
        let residuals = solved.residuals(&take).unwrap();
        assert!(residuals.median < 0.004, "{file}: {}", residuals.summary());
        assert!(residuals.worst_marker().unwrap().1 < worst_mm / 1000.0, "{file}: {}", residuals.summary());
        assert_eq!(residuals.share_over(FLAG_RESIDUAL), 0.0, "{file}: {}", residuals.summary());
    }
}
