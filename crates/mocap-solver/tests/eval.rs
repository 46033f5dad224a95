//! The evaluation harness on takes made in memory: an oracle solver scores zero, a solver
//! off by a known amount scores that amount, the protocols corrupt what they say, and the
//! skinning used for MPE reproduces the synthesised clean markers.

mod common;

use common::takes;
use mocap_core::{Quat, Vec3};
use mocap_solver::capture::SolveOptions;
use mocap_solver::data::{TakeSet, global_joints, skin_markers};
use mocap_solver::eval::{EvalSettings, Protocol, Solution, Solver, Sweep, corrupt_take, evaluate};
use mocap_solver::inference::ModelError;
use mocap_solver::interface::Animation;
use mocap_synth::shard::TakeRecord;

/// Returns the ground truth, rotated by `angle` about Z per joint and moved by `offset`.
struct Oracle {
    offset: Vec3,
    angle: f32,
}

/// An oracle solves synthetic takes only: it has no model to solve a capture with.
impl Solver for Oracle {
    fn marker_names(&self) -> &[String] {
        &[]
    }

    fn joint_names(&self) -> &[String] {
        &[]
    }

    fn reference_markers(&self) -> &[usize] {
        &[]
    }

    fn frame_rate(&self) -> f32 {
        0.0
    }

    fn solve_animation(&self, _: Vec<Vec3>, _: Vec<bool>, _: &SolveOptions) -> Result<Animation, ModelError> {
        Err(ModelError::Incompatible("an oracle solves synthetic takes only".into()))
    }

    fn solve_synthetic(
        &self,
        set: &TakeSet,
        take: &TakeRecord,
        _raw: &[Vec3],
        _valid: &[bool],
    ) -> Result<Solution, ModelError> {
        let (mut r, mut p) = (Vec::new(), Vec::new());
        for f in 0..take.frames() {
            for (q, x) in global_joints(&set.meta, take, f) {
                r.push(q * Quat::from_rotation_z(self.angle));
                p.push(x + self.offset);
            }
        }
        Ok(Solution { rotations: r, positions: p, markers: None })
    }

    fn inputs(&self) -> &'static str {
        "the ground truth"
    }
}

fn settings(protocol: Protocol) -> EvalSettings {
    EvalSettings { corruption: protocol.corruption(), seed: 3 }
}

#[test]
fn skinning_the_true_pose_gives_the_clean_markers() {
    let set = takes();
    let j = set.joint_count();
    for take in &set.takes {
        let (mut r, mut p) = (Vec::new(), Vec::new());
        for f in 0..take.frames() {
            for (q, x) in global_joints(&set.meta, take, f) {
                r.push(q);
                p.push(x);
            }
        }
        let markers = skin_markers(take, &r, &p, j);
        let worst = markers.iter().zip(&take.clean).map(|(a, b)| a.distance(*b)).fold(0.0f32, f32::max);
        assert!(worst < 1e-4, "{}: {worst} m", take.name);
    }
}

#[test]
fn the_oracle_scores_zero_and_an_offset_scores_its_length() {
    let set = takes();
    let all: Vec<&TakeRecord> = set.takes.iter().collect();
    let exact =
        evaluate(&Oracle { offset: Vec3::ZERO, angle: 0.0 }, &set, &all, &settings(Protocol::Ours), &|_| {}).unwrap();
    assert_eq!(exact.frames, all.iter().map(|t| t.frames()).sum::<usize>());
    assert!(exact.jpe_mm < 1e-3 && exact.joe_deg < 0.05 && exact.mpe_mm < 0.1, "{exact:?}");
    assert_eq!(exact.artefact_share, 0.0);
    assert!(exact.jitter < 1e-2 && exact.bone_std_mm < 1e-2, "{exact:?}");

    // 3-4-0 cm off everywhere: JPE and MPE 50 mm, every frame past the 30 mm line, bone
    // lengths and accelerations untouched.
    let off = Oracle { offset: Vec3::new(0.03, 0.04, 0.0), angle: 0.0 };
    let m = evaluate(&off, &set, &all, &settings(Protocol::Ours), &|_| {}).unwrap();
    assert!((m.jpe_mm - 50.0).abs() < 1e-2 && (m.mpe_mm - 50.0).abs() < 0.1, "{m:?}");
    assert_eq!(m.artefact_share, 1.0);
    assert!(m.jitter < 1e-2 && m.bone_std_mm < 1e-2, "{m:?}");
    // Every joint turned 10 degrees: JOE 10 degrees, positions exact.
    let turned = Oracle { offset: Vec3::ZERO, angle: 10f32.to_radians() };
    let t = evaluate(&turned, &set, &all, &settings(Protocol::Ours), &|_| {}).unwrap();
    assert!((t.joe_deg - 10.0).abs() < 0.05 && t.jpe_mm < 1e-3, "{t:?}");
    assert_eq!(m.frame_jpe_mm.len(), m.frames);
}

#[test]
fn protocols_corrupt_what_they_say() {
    let set = takes();
    let take = &set.takes[0];
    let m = set.marker_count();
    let refs = set.reference_markers();
    let changed = |protocol: Protocol, reference: bool| {
        let (raw, valid) = corrupt_take(&set, take, &settings(protocol)).unwrap();
        let mut n = 0;
        for (i, (p, v)) in raw.iter().zip(&valid).enumerate() {
            if refs.contains(&(i % m)) == reference && (!v || p.distance(take.clean[i]) > 1e-6) {
                n += 1;
            }
        }
        n
    };
    assert!(changed(Protocol::Ours, true) > 0 && changed(Protocol::Ours, false) > 0);
    assert_eq!(changed(Protocol::Paper, true), 0);
    assert!(changed(Protocol::Paper, false) > 0);
    // The same seed gives the same input, so solvers are compared on equal terms.
    assert_eq!(
        corrupt_take(&set, take, &settings(Protocol::Ours)).unwrap(),
        corrupt_take(&set, take, &settings(Protocol::Ours)).unwrap()
    );
    // Sweeps fix the other parameters as the paper does.
    let occlusion = Sweep::Occlusion.corruption(0.15);
    assert_eq!((occlusion.sigma_o, occlusion.sigma_s, occlusion.sigma_i), (0.15, 0.2, 0.2));
    assert_eq!((occlusion.reference.sigma_o, occlusion.reference.sigma_s), (Some(0.0), Some(0.0)));
    let reference = Sweep::ReferenceShift.corruption(0.25);
    assert_eq!((reference.sigma_s, reference.reference.sigma_s, reference.reference.sigma_o), (0.1, Some(0.25), None));
}
