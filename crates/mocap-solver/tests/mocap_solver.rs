//! MoCap-Solver end to end on takes synthesised in memory: a tiny training run lowers every
//! stage's loss, resumes from its checkpoints, solves a take into constant bone lengths with
//! every frame covered, and a saved model solves the same after loading.

mod common;

use common::takes;
use mocap_solver::encoders::NetworkSizes;
use mocap_solver::refine::Refinement;
use mocap_solver::solver::{MocapSolverModel, SolverStage, SolverTraining, train_mocap_solver};
use mocap_solver::training::TrainingConfig;
use mocap_synth::shard::Split;

fn tiny(steps: usize) -> TrainingConfig {
    TrainingConfig::new().with_steps(steps).with_batch_size(16).with_log_every(5).with_learning_rate(2e-3)
}

fn recipe() -> SolverTraining {
    SolverTraining {
        sizes: NetworkSizes::new()
            .with_motion_channels([4, 8])
            .with_config_hidden(32)
            .with_config_latent(16)
            .with_solver_hidden(64)
            .with_solver_blocks(1),
        reliability: TrainingConfig::new().with_hidden(32).with_blocks(1).with_steps(20).with_log_every(10),
        skeleton: tiny(40),
        config: tiny(40),
        motion: tiny(30),
        solver: tiny(30),
        ..SolverTraining::default()
    }
}

/// [`recipe`] with two steps per stage: enough to make a model, not to train one.
fn two_step_recipe() -> SolverTraining {
    let mut r = recipe();
    for run in [&mut r.skeleton, &mut r.config, &mut r.motion, &mut r.solver] {
        *run = tiny(2);
    }
    r
}

/// The mean of the last third of the logged losses is below that of the first third: a
/// few dozen steps of small batches are noisy (and training threads add sums in any order),
/// so single log points may go either way.
fn decreased(losses: &[(usize, f32)]) -> bool {
    let third = (losses.len() / 3).max(1);
    let mean = |l: &[(usize, f32)]| l.iter().map(|x| x.1).sum::<f32>() / l.len() as f32;
    mean(&losses[losses.len() - third..]) < mean(&losses[..third])
}

#[test]
fn smoke_training_lowers_every_loss_resumes_and_solves() {
    let mut set = takes();
    set.takes.iter_mut().for_each(|t| t.split = Split::Train);
    let checkpoints = tempfile::tempdir().unwrap();
    let mut stages = Vec::new();
    let (mut model, report) =
        train_mocap_solver(&set, &recipe(), Some(checkpoints.path()), &mut |s, _| stages.push(s)).unwrap();
    for stage in &report.stages {
        eprintln!("{}: {:?} ({:.1} ms/step)", stage.stage, stage.run.losses, stage.run.step_ms);
        assert!(decreased(&stage.run.losses), "{}: {:?}", stage.stage, stage.run.losses);
        assert!(!stage.resumed);
    }
    assert_eq!(report.stages.len(), 4);
    assert!(stages.contains(&SolverStage::Reliability) && stages.contains(&SolverStage::Solver));
    // 240 frames at 60 Hz... the synthesiser's rate: both passes cut whole windows.
    assert!(report.windows >= set.takes.len() * 2, "{} windows", report.windows);

    // Run again with the same checkpoints: every stage is found finished.
    let (_, again) = train_mocap_solver(&set, &recipe(), Some(checkpoints.path()), &mut |_, _| {}).unwrap();
    assert!(again.stages.iter().all(|s| s.resumed), "{:?}", again.stages.iter().map(|s| s.resumed).collect::<Vec<_>>());

    let take = &set.takes[0];
    let solved = model.solve_frames(&take.raw, &take.valid).unwrap();
    let (j, m) = (set.joint_count(), set.marker_count());
    assert_eq!(solved.positions.len(), take.frames() * j);
    assert_eq!(solved.markers.len(), take.frames() * m);
    assert!(solved.positions.iter().all(|p| p.is_finite()));
    // One skeleton per take: every frame's bone lengths are the same.
    let parents = &set.meta.joint_parents;
    for (k, p) in parents.iter().enumerate() {
        let Some(p) = *p else { continue };
        let lengths: Vec<f32> = solved.positions.chunks(j).map(|f| f[k].distance(f[p])).collect();
        let (lo, hi) = lengths.iter().fold((f32::MAX, f32::MIN), |(a, b), &l| (a.min(l), b.max(l)));
        assert!(hi - lo < 1e-4, "bone {k}: {lo}..{hi}");
    }

    let dir = tempfile::tempdir().unwrap();
    model.save(dir.path()).unwrap();
    let mut loaded = MocapSolverModel::load(dir.path()).unwrap();
    assert_eq!(loaded.card.refinement, model.card.refinement);
    // Weights are stored in f16: the networks' solve within a few millimetres (compared
    // without the marker fit, which an untrained model's wild poses send to different
    // local minima from a millimetre apart).
    model.card.refinement = Refinement::OFF;
    loaded.card.refinement = Refinement::OFF;
    let (solved, reloaded) =
        (model.solve_frames(&take.raw, &take.valid).unwrap(), loaded.solve_frames(&take.raw, &take.valid).unwrap());
    let worst = solved.positions.iter().zip(&reloaded.positions).map(|(a, b)| a.distance(*b)).fold(0.0, f32::max);
    assert!(worst < 0.01, "reloaded model differs by {worst} m");

    // Markers that do not fit the model are an error, not a panic.
    assert!(model.solve_frames(&take.raw[..10], &take.valid[..10]).is_err());
}

#[test]
fn shorter_than_a_window_is_padded_and_cut_back() {
    let mut set = takes();
    set.takes.iter_mut().for_each(|t| t.split = Split::Train);
    let r = two_step_recipe();
    let (model, _) = train_mocap_solver(&set, &r, None, &mut |_, _| {}).unwrap();
    let take = &set.takes[1];
    let m = set.marker_count();
    let solved = model.solve_frames(&take.raw[..20 * m], &take.valid[..20 * m]).unwrap();
    assert_eq!(solved.poses.root.len(), 20);
}

#[test]
fn takes_shorter_than_a_window_are_left_out_of_training() {
    let mut set = takes();
    set.takes.iter_mut().for_each(|t| t.split = Split::Train);
    let mut r = two_step_recipe();
    let window = r.normalisation.window;
    // One take cut to less than a window: it would make a short window.
    let (j, m) = (set.joint_count(), set.marker_count());
    let short = &mut set.takes[0];
    let frames = window - 3;
    short.rotations.truncate(frames * j);
    short.root_translation.truncate(frames);
    for cells in [&mut short.clean, &mut short.raw] {
        cells.truncate(frames * m);
    }
    short.valid.truncate(frames * m);
    short.kind.truncate(frames * m);
    short.ghosts.retain(|g| (g.frame as usize) < frames);
    let (_, report) = train_mocap_solver(&set, &r, None, &mut |_, _| {}).unwrap();
    assert_eq!(report.takes, set.takes.len() - 1);

    // No take as long as a window: a clear error.
    r.normalisation.window = 10 * set.takes.iter().map(|t| t.frames()).max().unwrap();
    let Err(error) = train_mocap_solver(&set, &r, None, &mut |_, _| {}) else { panic!("trained with no whole window") };
    assert!(error.to_string().contains("frames (a window)"), "{error}");
}
