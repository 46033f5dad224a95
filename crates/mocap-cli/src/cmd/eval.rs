//! `mocap eval`: the evaluation harness (mocap_solver::eval) with tables, JSON, Markdown
//! reports and plots.

use super::progress_bar;
use crate::plot;
use anyhow::{Context, bail};
use clap::{Args, ValueEnum};
use mocap_solver::baseline::{HoldenModel, HoldenTraining, Stage};
use mocap_solver::capture::Model;
use mocap_solver::data::TakeSet;
use mocap_solver::eval::{AblationSettings, ablations};
use mocap_solver::eval::{
    Configuration, EvalSettings, GridCell, GridSettings, HoldenSolving, Metrics, Protocol, Row, Solver, SuitSolver,
    Sweep, evaluate, grid, test_takes,
};
use mocap_solver::io::read_suit;
use mocap_solver::smoothing::SavitzkyGolay;
use mocap_solver::solver::{MocapSolverModel, SolverTraining};
use mocap_synth::markerset::MarkerSet;
use serde::Serialize;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};

#[derive(Args, Debug)]
pub struct EvalArgs {
    /// Folder of shards (`mocap synth --out`); the test split is evaluated on (the
    /// validation split if there is none), the train split is used by --grid.
    #[arg(long, value_name = "DIR")]
    pub data: PathBuf,
    /// Model folder to evaluate (`mocap train --out`, either solver); default: the shipped
    /// MoCap-Solver (the suit's own where the data set's suit has one, as `mocap solve`
    /// picks it), beside the shipped Holden baseline. A Holden model is evaluated twice:
    /// with each take's true marker configuration and with the training set's mean one.
    #[arg(long, value_name = "DIR")]
    pub model: Option<PathBuf>,
    /// With --model: also evaluate this baseline, side by side on the same corrupted input
    /// (the shipped Holden 2018 model).
    #[arg(long, value_enum)]
    pub baseline: Option<Baseline>,
    /// Corruption protocol: ours (reference markers corrupted too), paper (reference markers
    /// kept clean), or both.
    #[arg(long, value_enum, default_value = "both")]
    pub protocol: ProtocolChoice,
    /// Vary one corruption parameter and plot the error against it, the others fixed as in
    /// the paper: Fig. 10 (occlusion, shift, intensity; reference markers clean) and Fig. 11a
    /// (reference-shift). Ignores --protocol.
    #[arg(long, value_enum)]
    pub sweep: Option<SweepChoice>,
    /// The normalisation ablation (paper Table 4): train one reduced-size baseline per
    /// outlier x registration strategy (O0/O1/O2 x R0/R1/R2) and evaluate each.
    #[arg(long, conflicts_with = "sweep")]
    pub grid: bool,
    /// The MoCap-Solver ablations (paper Tables 2 and 3, and what goes beyond the paper):
    /// train one model per variant (windows 16, 32, 64, 128; without the encoders) with the
    /// same reduced budget on --grid-takes training takes, and evaluate each (the 16-frame
    /// model also without the per-frame fit and calibration, and without per-take
    /// aggregation).
    #[arg(long, conflicts_with_all = ["sweep", "grid"])]
    pub ablations: bool,
    /// Minutes of network training per ablation row.
    #[arg(long, default_value_t = 4.0, requires = "ablations")]
    pub ablation_minutes: f64,
    /// Training steps per grid cell.
    #[arg(long, default_value_t = 3000, requires = "grid")]
    pub grid_steps: usize,
    /// Training takes per grid cell (spread over the train split).
    #[arg(long, default_value_t = 400)]
    pub grid_takes: usize,
    /// Solve the data set's suit as another suit than a model's is solved (its markers
    /// through the model's inputs, the per-take fit on the suit's markers), even where it
    /// is the model's own: the reference for the rows of other suits.
    #[arg(long)]
    pub as_other_suit: bool,
    /// Evaluate at most this many test takes (spread over the split); default all.
    #[arg(long, value_name = "N")]
    pub max_takes: Option<usize>,
    /// Turn off the Savitzky-Golay smoothing of the baseline's output.
    #[arg(long)]
    pub no_smoothing: bool,
    /// Seed of the test corruption.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Print JSON instead of a Markdown table.
    #[arg(long)]
    pub json: bool,
    /// Also write the Markdown report to this file.
    #[arg(long, value_name = "FILE")]
    pub report: Option<PathBuf>,
    /// Draw a PNG: error histograms (paper Fig. 8), the sweep's curves, or the grid.
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum Baseline {
    /// Holden 2018, the model shipped in the binary.
    Holden,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum ProtocolChoice {
    Ours,
    Paper,
    Both,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum SweepChoice {
    Occlusion,
    Shift,
    Intensity,
    ReferenceShift,
}

impl SweepChoice {
    fn sweep(self) -> Sweep {
        match self {
            SweepChoice::Occlusion => Sweep::Occlusion,
            SweepChoice::Shift => Sweep::Shift,
            SweepChoice::Intensity => Sweep::Intensity,
            SweepChoice::ReferenceShift => Sweep::ReferenceShift,
        }
    }
}

#[derive(Serialize)]
struct Report<'a> {
    data: &'a Path,
    seed: u64,
    #[serde(skip_serializing_if = "Option::is_none")]
    sweep: Option<Sweep>,
    rows: &'a [Row],
    #[serde(skip_serializing_if = "<[GridCell]>::is_empty")]
    grid: &'a [GridCell],
}

pub fn run(args: &EvalArgs, quiet: bool) -> anyhow::Result<()> {
    for out in [&args.report, &args.plot].into_iter().flatten() {
        if out == &args.data {
            bail!("{}: refusing to overwrite the data folder", out.display());
        }
    }
    let set = TakeSet::load_dir(&args.data).map_err(|e| anyhow::anyhow!(e))?;
    let test = test_takes(&set, args.max_takes);
    if test.is_empty() {
        bail!("{}: no test or validation takes to evaluate on", args.data.display());
    }
    if args.ablations {
        return run_ablations(args, &set, &test, quiet);
    }
    let mut models: Vec<(String, Model)> = Vec::new();
    match &args.model {
        Some(dir) => models.push((display_name(dir), Model::load(dir)?)),
        None => {
            let (name, model) = shipped_solver(&set)?;
            models.push((name, Model::MocapSolver(Box::new(model))));
            models.push(("holden (shipped)".into(), Model::Holden(Box::new(HoldenModel::embedded()?))));
        }
    }
    if let (Some(Baseline::Holden), Some(_)) = (args.baseline, &args.model) {
        models.push(("holden (shipped)".into(), Model::Holden(Box::new(HoldenModel::embedded()?))));
    }
    // Each solver with whether it needs the take's true configuration of its own markers.
    let mut solvers: Vec<(String, Box<dyn Solver + '_>, bool)> = Vec::new();
    for (name, model) in &models {
        match model {
            Model::MocapSolver(m) => solvers.push((name.clone(), Box::new(m.as_ref()), false)),
            Model::Holden(h) => {
                let smoothing = if args.no_smoothing { None } else { h.card.smoothing };
                for (configuration, what) in
                    [(Configuration::True, "true config"), (Configuration::Mean, "mean config")]
                {
                    let solver = HoldenModel { solving: HoldenSolving { smoothing, configuration }, ..(**h).clone() };
                    solvers.push((format!("{name}, {what}"), Box::new(solver), configuration == Configuration::True));
                }
            }
        }
    }
    // A data set of another suit than a model's is solved as a capture of that suit is.
    let other = |s: &dyn Solver| args.as_other_suit || s.marker_names() != set.meta.marker_names.as_slice();
    let other_suit = solvers.iter().any(|(_, s, _)| other(s.as_ref()));
    let suit = if other_suit { Some(data_suit(&args.data)?) } else { None };
    let mut notes = Vec::new();
    let mut evaluated: Vec<(String, Box<dyn Solver + '_>)> = Vec::new();
    for (name, solver, true_config) in &solvers {
        let solver: &dyn Solver = solver.as_ref();
        match &suit {
            Some(suit) if other(solver) => {
                if *true_config {
                    notes.push(format!(
                        "{name}: skipped (it needs each take's true configuration of the model's markers, and a solve \
                         as suit {} has none)",
                        suit.name
                    ));
                    continue;
                }
                let wrapped = SuitSolver::new(solver, suit, &set).map_err(|e| anyhow::anyhow!("{name}: {e}"))?;
                notes.push(format!(
                    "{name}: suit {} ({} markers) on a model trained on {} markers: the suit fills {} of the \
                     model's {} inputs, the per-take fit works on all {} of its markers (each placed from the \
                     take), MPE on the suit's markers",
                    suit.name,
                    wrapped.suit().markers.len(),
                    solver.marker_names().len(),
                    wrapped.filled_inputs(),
                    solver.marker_names().len(),
                    wrapped.suit().markers.len()
                ));
                evaluated.push((name.clone(), Box::new(wrapped)));
            }
            _ => evaluated.push((name.clone(), Box::new(solver))),
        }
    }
    let solvers = evaluated;
    let protocols: &[Protocol] = match args.protocol {
        ProtocolChoice::Ours => &[Protocol::Ours],
        ProtocolChoice::Paper => &[Protocol::Paper],
        ProtocolChoice::Both => &[Protocol::Ours, Protocol::Paper],
    };
    let sweep = args.sweep.map(SweepChoice::sweep);

    let mut rows = Vec::new();
    let mut cells = Vec::new();
    if args.grid {
        cells = run_grid(args, &set, &test, protocols[0], quiet)?;
    } else {
        // A sweep fixes its own corruption (the paper's), so it has one "protocol".
        let runs: Vec<(&'static str, Option<f32>, mocap_synth::corruption::CorruptionConfig)> = match sweep {
            Some(s) => s.values().iter().map(|&v| ("sweep", Some(v), s.corruption(v))).collect(),
            None => protocols.iter().map(|p| (p.name(), None, p.corruption())).collect(),
        };
        let total = (solvers.len() * runs.len() * test.len()) as u64;
        let bar = progress_bar(total, "takes", quiet);
        for (name, solver) in &solvers {
            for (protocol, value, corruption) in &runs {
                bar.set_message(format!("{protocol} {}", value.map_or(String::new(), |v| v.to_string())));
                let offset = bar.position();
                let settings = EvalSettings { corruption: corruption.clone(), seed: args.seed };
                let metrics =
                    evaluate(solver.as_ref(), &set, &test, &settings, &|n| bar.set_position(offset + n as u64))?;
                rows.push(Row { solver: name.clone(), inputs: solver.inputs(), protocol, value: *value, metrics });
            }
        }
        bar.finish_and_clear();
    }

    let markdown = markdown(args, sweep, &rows, &cells, smoothing_note(args, &models), &notes, &set.meta.joint_names);
    if args.json {
        let report = Report { data: &args.data, seed: args.seed, sweep, rows: &rows, grid: &cells };
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{markdown}");
    }
    if let Some(path) = &args.report {
        mocap_formats::write_atomically(path, |out| Ok(out.write_all(markdown.as_bytes())?))
            .with_context(|| format!("{}: cannot write the report", path.display()))?;
    }
    if let Some(path) = &args.plot {
        if args.grid {
            plot::grid(path, &cells)?;
        } else if let Some(s) = sweep {
            plot::sweep(path, s, &rows)?;
        } else {
            plot::histograms(path, &rows)?;
        }
    }
    Ok(())
}

/// The suit a data set was made with: the shipped suit its manifest names, else the suit
/// file it was made from (as given to `mocap synth`, or beside the data set).
fn data_suit(dir: &Path) -> anyhow::Result<MarkerSet> {
    let path = dir.join("manifest.json");
    let manifest: serde_json::Value = serde_json::from_slice(
        &std::fs::read(&path)
            .with_context(|| format!("{}: its markers are not the model's, and it names no suit", path.display()))?,
    )
    .with_context(|| format!("{}: not JSON", path.display()))?;
    let field = |key: &str| manifest.get(key).and_then(|v| v.as_str()).unwrap_or_default().to_owned();
    let (name, source) = (field("marker_set"), field("marker_set_source"));
    if let Some(suit) = MarkerSet::shipped().into_iter().find(|s| s.name.eq_ignore_ascii_case(&name)) {
        return Ok(suit);
    }
    for file in [PathBuf::from(&source), dir.join(&source)] {
        if !source.is_empty() && file.is_file() {
            return read_suit(&file.to_string_lossy()).map_err(|e| anyhow::anyhow!(e));
        }
    }
    bail!(
        "{}: the data set's suit {name:?} is no shipped suit and its file {source:?} is not found: its markers are \
         not the model's",
        dir.display()
    )
}

/// The shipped MoCap-Solver model a capture of the data set's suit is solved with: the
/// suit's own where it has one ([`mocap_solver::io::SUIT_MODELS`]), else the general one.
fn shipped_solver(set: &TakeSet) -> anyhow::Result<(String, MocapSolverModel)> {
    for suit in mocap_solver::io::SUIT_MODELS {
        if let Some(model) = MocapSolverModel::embedded_for_suit(suit)?
            && model.card.marker_names == set.meta.marker_names
        {
            return Ok((format!("mocap-solver (shipped, {suit}'s own)"), model));
        }
    }
    Ok(("mocap-solver (shipped)".into(), MocapSolverModel::embedded()?))
}

fn display_name(dir: &Path) -> String {
    dir.file_name().map_or_else(|| dir.display().to_string(), |n| n.to_string_lossy().into_owned())
}

fn smoothing_note(args: &EvalArgs, models: &[(String, Model)]) -> String {
    let holden = models.iter().find_map(|(_, m)| match m {
        Model::Holden(h) => Some(h.card.smoothing),
        Model::MocapSolver(_) => None,
    });
    let ms = "MoCap-Solver: overlapping windows blended, no filter";
    match holden {
        None => ms.into(),
        Some(_) if args.no_smoothing => format!("{ms}; Holden: no smoothing"),
        Some(Some(SavitzkyGolay { half_width, order })) => {
            format!("{ms}; Holden: Savitzky-Golay smoothing ({} frames, order {order})", 2 * half_width + 1)
        }
        Some(None) => format!("{ms}; Holden: no smoothing"),
    }
}

fn run_ablations(
    args: &EvalArgs,
    set: &TakeSet,
    test: &[&mocap_synth::shard::TakeRecord],
    quiet: bool,
) -> anyhow::Result<()> {
    let mut recipe = SolverTraining { max_takes: args.grid_takes, ..SolverTraining::default() };
    recipe.reliability = recipe.reliability.with_steps(1000);
    recipe.scale_time(60.0 * args.ablation_minutes / recipe.budget_seconds());
    let protocol = match args.protocol {
        ProtocolChoice::Paper => Protocol::Paper,
        _ => Protocol::Ours,
    };
    let settings =
        AblationSettings { recipe, eval: EvalSettings { corruption: protocol.corruption(), seed: args.seed } };
    let scratch = tempfile::tempdir().context("cannot make a scratch folder")?;
    let bar = progress_bar(5000, "permille of rows", quiet);
    let mut row = 0u64;
    let mut last = String::new();
    let rows = ablations(set, test, &settings, scratch.path(), &mut |name, stage, p| {
        if name != last {
            if !last.is_empty() {
                row += 1;
            }
            last = name.to_owned();
        }
        bar.set_message(format!("{name}: {}", stage.name()));
        bar.set_position(row * 1000 + (1000.0 * p.map_or(0.0, |p| p.done)) as u64);
    })?;
    bar.finish_and_clear();
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# MoCap-Solver ablations on {} ({} takes, seed {}, protocol {})\n\nEvery row trained with the same \
         reduced budget: {:.1} min of networks on {} training takes (F_MR: 1000 steps, shared).\n",
        args.data.display(),
        test.len(),
        args.seed,
        protocol.name(),
        args.ablation_minutes,
        args.grid_takes
    );
    let _ = writeln!(
        s,
        "| variant | train s | JPE mm | JOE deg | MPE mm | frames > 30 mm | bone std mm |\n|---|---:|---:|---:|---:|---:|---:|"
    );
    for r in &rows {
        let m = &r.metrics;
        let _ = writeln!(
            s,
            "| {} | {:.0} | {:.1} | {:.2} | {:.1} | {:.1}% | {:.2} |",
            r.name,
            r.train_seconds,
            m.jpe_mm,
            m.joe_deg,
            m.mpe_mm,
            100.0 * m.artefact_share,
            m.bone_std_mm
        );
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&rows)?);
    } else {
        print!("{s}");
    }
    if let Some(path) = &args.report {
        mocap_formats::write_atomically(path, |out| Ok(out.write_all(s.as_bytes())?))
            .with_context(|| format!("{}: cannot write the report", path.display()))?;
    }
    Ok(())
}

fn run_grid(
    args: &EvalArgs,
    set: &TakeSet,
    test: &[&mocap_synth::shard::TakeRecord],
    protocol: Protocol,
    quiet: bool,
) -> anyhow::Result<Vec<GridCell>> {
    let mut recipe = HoldenTraining::default();
    recipe.network = recipe.network.with_hidden(256).with_blocks(2).with_steps(args.grid_steps);
    recipe.reliability = recipe.reliability.with_steps(args.grid_steps.min(2000));
    recipe.stride = 4;
    let settings = GridSettings {
        recipe,
        train_takes: args.grid_takes,
        eval: EvalSettings { corruption: protocol.corruption(), seed: args.seed },
    };
    let bar = progress_bar(9000, "permille of cells", quiet);
    let mut cell = 0u64;
    let mut last = String::new();
    let cells = grid(set, test, &settings, &mut |code, stage, p| {
        if code != last {
            if !last.is_empty() {
                cell += 1;
            }
            last = code.to_owned();
        }
        bar.set_message(format!("{code} {}", stage.name()));
        let within = if stage == Stage::Network { p.map_or(0.0, |p| p.done) } else { 0.0 };
        bar.set_position(cell * 1000 + (1000.0 * within) as u64);
    })?;
    bar.finish_and_clear();
    Ok(cells)
}

fn markdown(
    args: &EvalArgs,
    sweep: Option<Sweep>,
    rows: &[Row],
    cells: &[GridCell],
    smoothing: String,
    notes: &[String],
    joint_names: &[String],
) -> String {
    let mut s = String::new();
    let takes = rows.first().map(|r| r.metrics.takes).or(cells.first().map(|c| c.metrics.takes)).unwrap_or(0);
    let frames = rows.first().map(|r| r.metrics.frames).or(cells.first().map(|c| c.metrics.frames)).unwrap_or(0);
    let _ =
        writeln!(s, "# Evaluation on {} ({takes} takes, {frames} frames, seed {})\n", args.data.display(), args.seed);
    let header = "| JPE mm | JOE deg | MPE mm | frames > 30 mm | bone std mm | jitter m/s² |";
    let rule = "|---:|---:|---:|---:|---:|---:|";
    let metrics = |m: &Metrics| {
        format!(
            "| {:.1} | {:.2} | {:.1} | {:.1}% | {:.2} | {:.2} |",
            m.jpe_mm,
            m.joe_deg,
            m.mpe_mm,
            100.0 * m.artefact_share,
            m.bone_std_mm,
            m.jitter
        )
    };
    if !cells.is_empty() {
        let _ = writeln!(
            s,
            "Normalisation grid (paper Table 4): one reduced-size baseline (256 x 2) trained and tested per \
             strategy pair, protocol {}, no smoothing.\n",
            match args.protocol {
                ProtocolChoice::Paper => "paper",
                _ => "ours",
            }
        );
        let _ = writeln!(s, "| normalisation | train s {header}\n|---|---:{rule}");
        for c in cells {
            let _ = writeln!(s, "| {} | {:.0} {}", c.code, c.train_seconds, metrics(&c.metrics));
        }
        return s;
    }
    let _ = writeln!(s, "Output: {smoothing}.\n");
    for note in notes {
        let _ = writeln!(s, "Note: {note}.\n");
    }
    match sweep {
        Some(sw) => {
            let _ = writeln!(s, "| solver | protocol | {} {header}\n|---|---|---:{rule}", sw.label());
            for r in rows {
                let _ =
                    writeln!(s, "| {} | {} | {} {}", r.solver, r.protocol, r.value.unwrap_or(0.0), metrics(&r.metrics));
            }
        }
        None => {
            let _ = writeln!(s, "| solver | input | protocol {header}\n|---|---|---{rule}");
            for r in rows {
                let _ = writeln!(s, "| {} | {} | {} {}", r.solver, r.inputs, r.protocol, metrics(&r.metrics));
            }
            per_joint(&mut s, rows, joint_names);
        }
    }
    s
}

/// The per-joint errors of the first protocol's rows: where a solver's JPE and JOE come from.
fn per_joint(s: &mut String, rows: &[Row], joint_names: &[String]) {
    let Some(first) = rows.first() else { return };
    let rows: Vec<&Row> = rows.iter().filter(|r| r.protocol == first.protocol).collect();
    let _ = writeln!(s, "\nPer joint, protocol {} (JPE mm / JOE deg):\n", first.protocol);
    let _ = writeln!(s, "| joint |{}", rows.iter().map(|r| format!(" {} |", r.solver)).collect::<String>());
    let _ = writeln!(s, "|---|{}", "---:|".repeat(rows.len()));
    for (k, name) in joint_names.iter().enumerate() {
        let cells: String = rows
            .iter()
            .map(|r| match (r.metrics.joint_jpe_mm.get(k), r.metrics.joint_joe_deg.get(k)) {
                (Some(p), Some(o)) => format!(" {p:.1} / {o:.1} |"),
                _ => " |".into(),
            })
            .collect();
        let _ = writeln!(s, "| {name} |{cells}");
    }
}
