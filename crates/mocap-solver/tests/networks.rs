//! Smoke tests of the two per-frame networks on takes synthesised in memory (no files):
//! a few training steps on a few hundred frames must lower the loss, and the
//! post-processing must give proper rotations.

mod common;

use common::takes;
use mocap_core::Quat;
use mocap_solver::baseline::{HoldenModel, HoldenTraining, Stage, train_holden};
use mocap_solver::data::{clean_takes, reliability_examples};
use mocap_solver::inference::{Network, ReliabilityNet, local_rotations, orthogonalise, score_reliability};
use mocap_solver::normalise::Normalisation;
use mocap_solver::outliers::OutlierStrategy;
use mocap_solver::registration::ReliabilityModel;
use mocap_solver::training::{Loss, TrainDevice, TrainingConfig, train};
use mocap_synth::shard::Split;

fn decreased(losses: &[(usize, f32)]) -> bool {
    let (first, last) = (losses[0].1, losses[losses.len() - 1].1);
    last < 0.8 * first
}

fn tiny(steps: usize) -> TrainingConfig {
    TrainingConfig::new().with_hidden(64).with_blocks(1).with_steps(steps).with_batch_size(64).with_log_every(10)
}

#[test]
fn holden_smoke_training_lowers_the_loss_and_solves() {
    let mut set = takes();
    set.takes.iter_mut().for_each(|t| t.split = Split::Train);
    let recipe = HoldenTraining { reliability: tiny(30), network: tiny(80), stride: 1, ..HoldenTraining::default() };
    let mut stages = Vec::new();
    let (model, report) = train_holden(&set, &recipe, &mut |stage, _| stages.push(stage)).unwrap();
    eprintln!("holden smoke: {:?}, {:.1} ms/step", report.network.losses, report.network.step_ms);
    assert!(decreased(&report.network.losses), "{:?}", report.network.losses);
    assert!(stages.contains(&Stage::Reliability) && stages.contains(&Stage::Network));
    assert_eq!(report.examples, set.takes.iter().map(|t| t.frames()).sum::<usize>());

    let take = &set.takes[0];
    let solved = model.solve_take(&set, take, &take.raw, &take.valid, None).unwrap();
    assert_eq!(solved.positions.len(), take.frames() * set.joint_count());
    assert!(solved.global_rotations(&set.meta.joint_parents).iter().all(|q| (q.length() - 1.0).abs() < 1e-4));
    assert_eq!(solved.registration.len(), take.frames().div_ceil(64));

    // Saved and reloaded, the model solves the same.
    let dir = tempfile::tempdir().unwrap();
    model.save(dir.path()).unwrap();
    let loaded = HoldenModel::load(dir.path()).unwrap();
    let again = loaded.solve_take(&set, take, &take.raw, &take.valid, None).unwrap();
    assert!(solved.positions.iter().zip(&again.positions).all(|(a, b)| a.distance(*b) < 1e-5));

    // A take with the wrong marker count is an error, not a panic.
    let err = model.solve(&take.raw[..10], &take.valid[..10], &take.raw[..10], None).unwrap_err();
    assert!(err.to_string().contains("markers"), "{err}");
}

#[test]
fn reliability_smoke_training_lowers_the_loss_and_beats_a_constant() {
    let set = takes();
    let all: Vec<_> = set.takes.iter().collect();
    // Without outlier handling (O0) the shifted reference markers are left for F_MR to find,
    // which a few hundred steps can learn; after O2 too few unreliable ones remain in a set
    // this small for the held-out score to mean much.
    let o0 = Normalisation { outliers: OutlierStrategy::None, ..Normalisation::default() };
    let cleaned = clean_takes(&set, &all, &o0);
    let ex = reliability_examples(&set, &all, &cleaned, 1);
    assert!(ex.len() > 800, "{} frames", ex.len());
    // Trained on the first takes' frames, scored on the last ones'.
    let (train_ex, held_out) = ex.split_at(ex.len() - 300);
    let config = tiny(400).with_hidden(128).with_learning_rate(3e-3).with_final_learning_rate(3e-4);
    let trained =
        train(&train_ex, Loss::BinaryCrossEntropy, &config, &TrainDevice::Cpu.autodiff_device().unwrap(), &mut |_| {});
    eprintln!("F_MR smoke: {:?}", trained.report.losses);
    assert!(decreased(&trained.report.losses), "{:?}", trained.report.losses);
    let net = ReliabilityNet(Network::new(trained, 128, 1));
    let score = score_reliability(&net, &held_out, &train_ex.target_means());
    eprintln!("F_MR smoke, held out: {score:?}");
    assert!(score.bce < score.constant_bce && score.mae < score.constant_mae, "{score:?}");

    let m = set.marker_count();
    let r = net.reliabilities(&set.takes[0].raw[..3 * m], &set.takes[0].valid[..3 * m], m);
    assert_eq!(r.len(), 3 * set.reference_markers().len());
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
