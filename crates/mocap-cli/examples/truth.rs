//! A solve against its ground truth with the shipped MoCap-Solver, its per-take fit
//! changed from the command line: for trying refinement settings on the real takes that
//! have a Vicon solve (CMU 135_02, HDM05) without rebuilding the model. Prints the JPE
//! after one rigid alignment, per joint, and the bone lengths against the truth's.
//!
//! `cargo run --release -p mocap-cli --example truth -- TAKE.c3d TRUTH.amc SKELETON.asf
//! [refinement_field=value ...]` (fields of `mocap_solver::refine::Refinement`, e.g.
//! `calibration_rounds=0`)

use mocap_formats::ReadOptions;
use mocap_solver::capture::{Model, SolveOptions};
use mocap_solver::solver::MocapSolverModel;
use std::path::Path;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [take, amc, asf, settings @ ..] = args.as_slice() else {
        anyhow::bail!("usage: truth TAKE.c3d TRUTH.amc SKELETON.asf [refinement_field=value ...]");
    };
    let mut model = MocapSolverModel::embedded()?;
    let mut refinement = serde_json::to_value(model.card.refinement)?;
    for setting in settings {
        let (field, value) =
            setting.split_once('=').ok_or_else(|| anyhow::anyhow!("{setting}: expected field=value"))?;
        refinement[field] = serde_json::from_str(value)?;
    }
    model.card.refinement = serde_json::from_value(refinement)?;
    let model = Model::MocapSolver(Box::new(model));
    let options = ReadOptions::default();
    let capture = mocap_formats::read_markers(Path::new(take), &options)?.take;
    let truth = mocap_formats::read_amc(Path::new(amc), Path::new(asf), &options)?;
    let solved = model.solve_capture(&capture, &SolveOptions::default())?;
    let e = solved.error_against(&capture, &truth.skeleton, &truth.motion)?;
    let residuals = solved.residuals(&capture)?;
    println!("{}: JPE {:.1} mm aligned; {}", take, e.aligned_mm, residuals.summary());
    for ((name, mm), (_, ours, theirs)) in e.per_joint_mm.iter().skip(1).zip(&e.bone_lengths_m) {
        println!("  {name:15} {mm:5.0} mm   bone {:4.0} / {:4.0} mm", 1000.0 * ours, 1000.0 * theirs);
    }
    Ok(())
}
