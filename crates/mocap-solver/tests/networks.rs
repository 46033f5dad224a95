//! Smoke tests of the two per-frame networks on takes synthesised in memory (no files):
//! a few training steps on a few hundred frames must lower the loss, and the
//! post-processing must give proper rotations.

use mocap_core::{Motion, Quat};
use mocap_solver::data::{HoldenDataConfig, TakeSet, holden_examples, reliability_examples};
use mocap_solver::inference::{HoldenNet, Network, ReliabilityNet, local_rotations, orthogonalise};
use mocap_solver::registration::ReliabilityModel;
use mocap_solver::training::{Loss, TrainingConfig, train};
use mocap_synth::generate::{SourceMotion, SynthConfig, Synthesizer};
use mocap_synth::markerset::MarkerSet;
use mocap_synth::rig::Rig;

/// A few synthetic takes of a swaying body (4 subjects, 2 s at 60 Hz each).
fn takes() -> TakeSet {
    let rig = Rig::body24();
    let mut motion = Motion::rest(&rig.skeleton(), 120.0, 240);
    let n = rig.skeleton().len();
    for (i, q) in motion.rotations.iter_mut().enumerate() {
        let (f, j) = ((i / n) as f32, i % n);
        *q = Quat::from_rotation_x(0.3 * (0.05 * f + j as f32).sin()) * Quat::from_rotation_z(0.004 * f);
    }
    let config = SynthConfig { subjects: 4, seed: 7, ..SynthConfig::default() };
    let synth = Synthesizer::new(rig.clone(), MarkerSet::cmu41(), config).unwrap();
    let source = SourceMotion { name: "sway".into(), skeleton: rig.skeleton(), motion, map: None };
    let motions = vec![synth.prepare(&source).unwrap()];
    let plan = synth.plan(&motions).unwrap();
    let mut takes = Vec::new();
    synth
        .generate(
            &motions,
            &plan,
            |t| {
                takes.push(t);
                Ok::<_, std::io::Error>(())
            },
            |_| {},
        )
        .unwrap();
    TakeSet { meta: synth.shard_meta(), takes }
}

fn decreased(losses: &[(usize, f32)]) -> bool {
    let (first, last) = (losses[0].1, losses[losses.len() - 1].1);
    last < 0.8 * first
}

#[test]
fn holden_smoke_training_lowers_the_loss() {
    let set = takes();
    let all: Vec<_> = set.takes.iter().collect();
    let ex = holden_examples(&set, &all, &HoldenDataConfig { stride: 1, ..HoldenDataConfig::default() }).truncate(300);
    assert!(ex.len() >= 200, "{} frames", ex.len());
    let config =
        TrainingConfig::new().with_hidden(64).with_blocks(1).with_steps(60).with_batch_size(64).with_log_every(10);
    let trained = train(&ex, Loss::L1, &config);
    eprintln!("holden smoke: {:?}, {:.1} ms/step", trained.report.losses, trained.report.step_ms);
    assert!(decreased(&trained.report.losses), "{:?}", trained.report.losses);

    let net = HoldenNet(Network::new(trained, 64, 1));
    let poses = net.poses(&ex.inputs[..ex.input_width * 2], &set.meta.joint_parents);
    assert_eq!(poses.len(), 2);
    for q in &poses[0].global_rotations {
        assert!((q.length() - 1.0).abs() < 1e-4);
    }

    // Saved and reloaded, the network predicts the same.
    let dir = std::env::temp_dir().join(format!("mocap-solver-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("holden");
    net.0.save(&path).unwrap();
    let loaded = Network::load(&path).unwrap();
    let (a, b) = (net.0.predict(&ex.inputs[..ex.input_width]), loaded.predict(&ex.inputs[..ex.input_width]));
    assert!(a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-4));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn reliability_smoke_training_lowers_the_loss() {
    let set = takes();
    let all: Vec<_> = set.takes.iter().collect();
    let ex = reliability_examples(&set, &all, 1).truncate(400);
    let config =
        TrainingConfig::new().with_hidden(64).with_blocks(1).with_steps(60).with_batch_size(64).with_log_every(10);
    let trained = train(&ex, Loss::BinaryCrossEntropy, &config);
    eprintln!("F_MR smoke: {:?}", trained.report.losses);
    assert!(decreased(&trained.report.losses), "{:?}", trained.report.losses);
    let net = ReliabilityNet(Network::new(trained, 64, 1));
    let m = set.marker_count();
    let r = net.reliabilities(&set.takes[0].raw[..m], &set.takes[0].valid[..m]);
    assert_eq!(r.len(), set.reference_markers().len());
    assert!(r.iter().all(|p| (0.0..=1.0).contains(p)));
}

#[test]
fn orthogonalisation_recovers_a_rotation_and_locals_invert_fk() {
    let q = Quat::from_euler(glam::EulerRot::XYZ, 0.3, -1.1, 2.0);
    let mut rows = glam::Mat3::from_quat(q).transpose().to_cols_array();
    rows.iter_mut().enumerate().for_each(|(i, v)| *v += 0.05 * ((i as f32) * 1.7).sin()); // noise
    let r = orthogonalise(&rows);
    assert!(r.angle_between(q) < 0.1, "{}", r.angle_between(q));
    // A reflection is turned into the nearest proper rotation.
    let mirror = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -1.0];
    assert!((orthogonalise(&mirror).length() - 1.0).abs() < 1e-5);

    let parents = [None, Some(0), Some(1)];
    let local = [Quat::from_rotation_z(0.5), Quat::from_rotation_x(0.2), Quat::from_rotation_y(-0.7)];
    let global = [local[0], local[0] * local[1], local[0] * local[1] * local[2]];
    for (a, b) in local_rotations(&global, &parents).iter().zip(&local) {
        assert!(a.angle_between(*b) < 1e-4);
    }
}
