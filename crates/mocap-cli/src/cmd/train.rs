//! `mocap train`: trains MoCap-Solver (F_MR, the three encoders, the solver;
//! mocap_solver::solver) or the Holden 2018 baseline (mocap_solver::baseline) on `mocap synth`
//! shards and writes a model folder.

use super::progress_bar;
use anyhow::{Context, bail};
use clap::Args;
use mocap_solver::baseline::{HoldenTraining, train_holden};
use mocap_solver::capture::SolverKind;
use mocap_solver::data::TakeSet;
use mocap_solver::normalise::RegistrationStrategy;
use mocap_solver::outliers::OutlierStrategy;
use mocap_solver::solver::{SolverTraining, train_mocap_solver};
use mocap_solver::training::{TrainDevice, TrainReport};
use std::path::{Path, PathBuf};

#[derive(Args, Debug)]
pub struct TrainArgs {
    /// Folder of training shards (`mocap synth --out`); the train split is used.
    #[arg(long, value_name = "DIR")]
    pub data: PathBuf,
    /// Model folder to write (model.json, holden.bpk/.json, reliability.bpk/.json).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Replace an existing model folder.
    #[arg(long)]
    pub force: bool,
    /// Which solver to train: mocap-solver (the default) or holden.
    #[arg(long, default_value = "mocap-solver", value_parser = parse_solver)]
    pub solver: SolverKind,
    /// Time budget in minutes for the networks, whatever the step counts say (each
    /// learning-rate decay follows its budget). MoCap-Solver splits it over its stages in
    /// the shipped recipe's proportions (skeleton 2%, configuration 7%, motion 33%,
    /// solver 58%); the Holden baseline spends it on its network. 0: the recipe's own
    /// budgets (MoCap-Solver: 100 min) or no limit (Holden).
    #[arg(long, value_name = "MIN", default_value_t = 0.0)]
    pub minutes: f64,
    /// MoCap-Solver: folder for checkpoints (default: OUT.checkpoints beside the model);
    /// an interrupted run started again with the same folder resumes where it stopped.
    #[arg(long, value_name = "DIR")]
    pub checkpoints: Option<PathBuf>,
    /// MoCap-Solver: frames per window (a multiple of 4). The paper uses 64; 16 learns far
    /// faster on a CPU budget (see the ablations in bench/runs).
    #[arg(long, default_value_t = mocap_solver::solver::TRAINING_WINDOW)]
    pub window: usize,
    /// MoCap-Solver: predict skeleton, configuration and motion directly, without the
    /// encoders (the paper's Table 3 ablation).
    #[arg(long)]
    pub direct: bool,
    /// MoCap-Solver: solve each window with its own skeleton and configuration instead of
    /// one per take.
    #[arg(long)]
    pub no_aggregate: bool,
    /// Train on at most this many takes of the train split (spread over it); 0: all.
    #[arg(long, default_value_t = 0)]
    pub max_takes: usize,
    /// Optimiser steps. Holden: of the baseline network (default 100000). MoCap-Solver: of
    /// each stage, with no time budget, so a run repeats step for step (on another device
    /// too); not with --minutes (default: the recipe's steps and time budgets).
    #[arg(long)]
    pub steps: Option<usize>,
    /// Optimiser steps of F_MR.
    #[arg(long, default_value_t = HoldenTraining::default().reliability.steps)]
    pub reliability_steps: usize,
    /// Units per hidden layer (Holden 2018: 2048).
    #[arg(long, default_value_t = HoldenTraining::default().network.hidden)]
    pub hidden: usize,
    /// Residual blocks (Holden 2018: 5 to 6).
    #[arg(long, default_value_t = HoldenTraining::default().network.blocks)]
    pub blocks: usize,
    /// Examples per step.
    #[arg(long, default_value_t = HoldenTraining::default().network.batch_size)]
    pub batch: usize,
    /// Every how many frames an example is cut.
    #[arg(long, default_value_t = HoldenTraining::default().stride)]
    pub stride: usize,
    /// Outlier handling: o0 none, o1 mark missing, o2 replace (the paper's).
    #[arg(long, value_name = "O", default_value = "o2", value_parser = parse_outliers)]
    pub outliers: OutlierStrategy,
    /// Registration: r0 none, r1 first frame, r2 F_MR-chosen frame (the paper's).
    #[arg(long, value_name = "R", default_value = "r2", value_parser = parse_registration)]
    pub registration: RegistrationStrategy,
    /// Seed of the initialisation and minibatch order.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Where the networks train: cpu (burn-flex, the shipped models'), wgpu (Vulkan, Metal or
    /// DX12) or cuda. The GPU backends need a build with `--features wgpu` or `cuda`; the
    /// model is saved from the CPU and solves there either way.
    #[arg(long, default_value = "cpu", value_parser = parse_device)]
    pub device: TrainDevice,
}

pub fn parse_outliers(s: &str) -> Result<OutlierStrategy, String> {
    match s.to_ascii_lowercase().as_str() {
        "o0" | "none" => Ok(OutlierStrategy::None),
        "o1" | "missing" => Ok(OutlierStrategy::MarkMissing),
        "o2" | "replace" => Ok(OutlierStrategy::Replace),
        _ => Err(format!("{s:?}: expected o0, o1 or o2")),
    }
}

pub fn parse_registration(s: &str) -> Result<RegistrationStrategy, String> {
    match s.to_ascii_lowercase().as_str() {
        "r0" | "none" => Ok(RegistrationStrategy::None),
        "r1" | "first" => Ok(RegistrationStrategy::FirstFrame),
        "r2" | "reliable" => Ok(RegistrationStrategy::Reliable),
        _ => Err(format!("{s:?}: expected r0, r1 or r2")),
    }
}

fn parse_solver(s: &str) -> Result<SolverKind, String> {
    s.parse()
}

/// A device this build can train on, so a missing backend is refused before data loads.
fn parse_device(s: &str) -> Result<TrainDevice, String> {
    let device: TrainDevice = s.parse()?;
    device.available().map_err(|e| e.to_string())?;
    Ok(device)
}

pub fn run(args: &TrainArgs, quiet: bool) -> anyhow::Result<()> {
    if args.out.exists() && !args.force {
        bail!("{}: already exists (pass --force to replace it)", args.out.display());
    }
    let set = TakeSet::load_dir(&args.data).map_err(|e| anyhow::anyhow!(e))?;
    match args.solver {
        SolverKind::MocapSolver => run_mocap_solver(args, &set, quiet),
        SolverKind::Holden => run_holden(args, &set, quiet),
    }
}

fn run_mocap_solver(args: &TrainArgs, set: &TakeSet, quiet: bool) -> anyhow::Result<()> {
    if args.window < 8 || !args.window.is_multiple_of(4) {
        bail!("--window {}: use a multiple of 4, at least 8", args.window);
    }
    let mut recipe = SolverTraining::default();
    recipe.normalisation.outliers = args.outliers;
    recipe.normalisation.registration = args.registration;
    recipe.normalisation.window = args.window;
    recipe.direct = args.direct;
    recipe.aggregate = !args.no_aggregate;
    recipe.max_takes = args.max_takes;
    recipe.device = args.device;
    recipe.reliability = recipe.reliability.with_steps(args.reliability_steps).with_seed(args.seed);
    recipe.solver = recipe.solver.with_seed(args.seed);
    match (args.steps, args.minutes > 0.0) {
        (Some(_), true) => bail!("--steps and --minutes: give one (steps run without a time budget)"),
        (Some(steps), false) => recipe.fix_steps(steps),
        (None, true) => recipe.scale_time(60.0 * args.minutes / recipe.budget_seconds()),
        (None, false) => {}
    }
    let checkpoints = args.checkpoints.clone().unwrap_or_else(|| {
        let name = args.out.file_name().map_or_else(|| "model".into(), |n| n.to_string_lossy().into_owned());
        args.out.with_file_name(format!("{name}.checkpoints"))
    });
    let bar = progress_bar(1000, "permille", quiet);
    let (model, report) = train_mocap_solver(set, &recipe, Some(&checkpoints), &mut |stage, progress| {
        let name = stage.name();
        match progress {
            Some(p) => {
                bar.set_position((1000.0 * p.done) as u64);
                bar.set_message(format!("{name} {:.3}", p.loss));
            }
            None => {
                bar.set_message(name);
                bar.set_position(0);
            }
        }
    })?;
    bar.finish_and_clear();
    write_model_dir(&args.out, |dir| model.save(dir).map_err(anyhow::Error::from))?;
    if !quiet {
        eprintln!(
            "trained on {} takes, {} windows ({:.0} s preparing them) on {}:",
            report.takes, report.windows, report.preparation_seconds, args.device
        );
        if let Some(run) = &report.reliability {
            eprintln!("  {}", stage_line("F_MR", run, false));
        }
        for s in &report.stages {
            eprintln!("  {}", stage_line(&s.stage, &s.run, s.resumed));
        }
        eprintln!("wrote {} (checkpoints in {}, safe to delete)", args.out.display(), checkpoints.display());
    }
    Ok(())
}

fn run_holden(args: &TrainArgs, set: &TakeSet, quiet: bool) -> anyhow::Result<()> {
    let mut recipe = HoldenTraining::default();
    recipe.normalisation.outliers = args.outliers;
    recipe.normalisation.registration = args.registration;
    recipe.stride = args.stride;
    recipe.device = args.device;
    recipe.reliability = recipe.reliability.with_steps(args.reliability_steps).with_seed(args.seed);
    let steps = args.steps.unwrap_or(recipe.network.steps);
    recipe.network = recipe
        .network
        .with_steps(steps)
        .with_hidden(args.hidden)
        .with_blocks(args.blocks)
        .with_batch_size(args.batch)
        .with_max_seconds(60.0 * args.minutes)
        .with_seed(args.seed);

    let bar = progress_bar(1000, "permille", quiet);
    let (model, report) = train_holden(set, &recipe, &mut |stage, progress| {
        let name = stage.name();
        bar.set_message(name);
        match progress {
            Some(p) => {
                bar.set_position((1000.0 * p.done) as u64);
                bar.set_message(format!("{name} {:.3}", p.loss));
            }
            None => bar.set_position(0),
        }
    })?;
    bar.finish_and_clear();
    write_model_dir(&args.out, |dir| model.save(dir).map_err(anyhow::Error::from))?;
    if !quiet {
        eprintln!("trained on {} takes, {} examples on {}:", report.takes, report.examples, args.device);
        if let Some(run) = &report.reliability {
            eprintln!("  {}", stage_line("F_MR", run, false));
        }
        eprintln!("  {}", stage_line("network", &report.network, false));
        eprintln!("wrote {}", args.out.display());
    }
    Ok(())
}

/// One stage's line of the training summary (`bench/gpu/lavapipe.sh` reads the final losses).
fn stage_line(stage: &str, run: &TrainReport, resumed: bool) -> String {
    format!(
        "{stage:<9} {:>6} steps in {:>5.0} s ({:.1} ms/step), final loss {:.4}{}",
        run.steps,
        run.seconds,
        run.step_ms,
        run.losses.last().map_or(f32::NAN, |l| l.1),
        if resumed { " (resumed)" } else { "" }
    )
}

/// Writes a model folder next to `out` and renames it into place, so a crash never leaves
/// half a model (an older `out` is replaced only once the new one is complete).
fn write_model_dir(out: &Path, write: impl FnOnce(&Path) -> anyhow::Result<()>) -> anyhow::Result<()> {
    let name = out.file_name().context("the model folder needs a name")?.to_string_lossy();
    let temporary = out.with_file_name(format!(".{name}.tmp-{}", std::process::id()));
    write(&temporary)?;
    if out.exists() {
        std::fs::remove_dir_all(out).with_context(|| format!("{}: cannot replace", out.display()))?;
    }
    std::fs::rename(&temporary, out).with_context(|| format!("{}: cannot rename into place", out.display()))
}
