//! How MoCap-Solver is trained (the shipped recipe) and what training reports.

use crate::encoders::NetworkSizes;
use crate::normalise::Normalisation;
use crate::training::{TrainDevice, TrainReport, TrainingConfig};

/// Frames per window of the shipped recipe.
pub const TRAINING_WINDOW: usize = 16;

/// How to train MoCap-Solver.
#[derive(Clone, Debug)]
pub struct SolverTraining {
    /// The normalisation (window length included).
    pub normalisation: Normalisation,
    /// Network sizes.
    pub sizes: NetworkSizes,
    /// F_MR's run.
    pub reliability: TrainingConfig,
    /// The template-skeleton autoencoder's run.
    pub skeleton: TrainingConfig,
    /// The marker-configuration autoencoder's run.
    pub config: TrainingConfig,
    /// The motion autoencoder's run.
    pub motion: TrainingConfig,
    /// The solver's run.
    pub solver: TrainingConfig,
    /// Predict skeleton, configuration and motion directly (the "without encoders"
    /// ablation).
    pub direct: bool,
    /// One skeleton and configuration per take when solving.
    pub aggregate: bool,
    /// At most this many training takes (spread over the split; 0: all).
    pub max_takes: usize,
    /// Where F_MR, the encoders and the solver train.
    pub device: TrainDevice,
}

impl Default for SolverTraining {
    /// The shipped model's recipe (sizes in [`NetworkSizes`]'s defaults).
    fn default() -> Self {
        let run = |steps, batch, lr, seconds| {
            TrainingConfig::new()
                .with_steps(steps)
                .with_batch_size(batch)
                .with_learning_rate(lr)
                .with_final_learning_rate(lr / 20.0)
                .with_max_seconds(seconds)
                .with_log_every(50)
        };
        SolverTraining {
            // 16-frame windows, not the paper's 64: at an equal CPU budget they learn far
            // faster (bench/runs/2026-12-17-mocap-solver.md, ablations), and the per-take
            // skeleton and configuration make up for the shorter context.
            normalisation: Normalisation { window: TRAINING_WINDOW, ..Normalisation::default() },
            sizes: NetworkSizes::new(),
            reliability: TrainingConfig::new().with_hidden(256).with_blocks(2).with_steps(4000).with_log_every(100),
            // 100 minutes of networks, about 102 in all on 1,000 takes: the 2-hour budget with
            // room for a busier machine.
            skeleton: run(3000, 128, 1e-3, 100.0),
            config: run(3000, 128, 1e-3, 400.0),
            motion: run(20_000, 64, 1e-3, 2000.0),
            solver: run(100_000, 64, 1e-3, 3500.0),
            direct: false,
            aggregate: true,
            max_takes: 0,
            device: TrainDevice::Cpu,
        }
    }
}

impl SolverTraining {
    /// Scales every stage's time budget by `factor` (e.g. to fit `mocap train --minutes`).
    pub fn scale_time(&mut self, factor: f64) {
        for run in [&mut self.skeleton, &mut self.config, &mut self.motion, &mut self.solver] {
            run.max_seconds *= factor;
        }
    }

    /// Every stage (not F_MR) runs `steps` optimiser steps with no time budget: a run that
    /// repeats step for step on any machine or device.
    pub fn fix_steps(&mut self, steps: usize) {
        for run in [&mut self.skeleton, &mut self.config, &mut self.motion, &mut self.solver] {
            run.steps = steps;
            run.max_seconds = 0.0;
        }
    }

    /// The sum of the stages' time budgets, seconds.
    pub fn budget_seconds(&self) -> f64 {
        self.skeleton.max_seconds + self.config.max_seconds + self.motion.max_seconds + self.solver.max_seconds
    }
}

/// A stage of [`train_mocap_solver`], for progress display.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum SolverStage {
    /// Outlier handling for F_MR.
    Cleaning,
    /// Training F_MR.
    Reliability,
    /// Normalising the training windows.
    Windows,
    /// [E_T, D_T].
    SkeletonAe,
    /// [E_C, D_C].
    ConfigAe,
    /// [E_M, D_M].
    MotionAe,
    /// The solver.
    Solver,
}

impl SolverStage {
    /// A short name for progress messages and checkpoint files.
    pub fn name(self) -> &'static str {
        match self {
            SolverStage::Cleaning => "cleaning",
            SolverStage::Reliability => "reliability",
            SolverStage::Windows => "windows",
            SolverStage::SkeletonAe => "skeleton",
            SolverStage::ConfigAe => "config",
            SolverStage::MotionAe => "motion",
            SolverStage::Solver => "solver",
        }
    }
}

/// What training measured.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct SolverTrainingReport {
    /// Training takes.
    pub takes: usize,
    /// Training windows.
    pub windows: usize,
    /// Seconds spent cleaning and normalising.
    pub preparation_seconds: f32,
    /// F_MR's run.
    pub reliability: Option<TrainReport>,
    /// Each network's run (stage name, report, held-out error where measured).
    pub stages: Vec<StageReport>,
}

/// One network's training run.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct StageReport {
    /// [`SolverStage::name`].
    pub stage: String,
    /// The run.
    pub run: TrainReport,
    /// Resumed from a checkpoint (steps before the interruption are not in `run`).
    pub resumed: bool,
}
