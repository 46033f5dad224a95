//! Adds the pose prior ([`mocap_solver::pose_prior`]) of a folder of shards' training takes to a
//! MoCap-Solver model folder trained before the prior existed; `mocap train` computes it
//! itself. The shipped model got its prior this way, from the takes it was trained on:
//!
//! ```text
//! cargo run --release -p mocap-solver --example add_pose_prior -- data crates/mocap-solver/assets/mocap_solver
//! ```
//!
//! Only `model.json` changes (written to a temporary file, then renamed over it).

use mocap_solver::data::TakeSet;
use mocap_solver::pose_prior::PosePrior;
use mocap_solver::solver::SolverCard;
use mocap_synth::shard::Split;
use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<PathBuf> = std::env::args_os().skip(1).map(PathBuf::from).collect();
    let [data, model] = args.as_slice() else {
        return Err("usage: add_pose_prior <shards folder> <model folder>".into());
    };
    let set = TakeSet::load_dir(data)?;
    let path = model.join("model.json");
    let mut card: SolverCard = serde_json::from_str(&std::fs::read_to_string(&path)?)?;
    if card.joint_parents != set.meta.joint_parents {
        return Err(format!("{}: the model's rig is not the shards'", path.display()).into());
    }
    let train = set.split(Split::Train);
    card.pose_prior = Some(PosePrior::from_takes(&card.joint_parents, &train));
    let temporary = path.with_extension("json.tmp");
    std::fs::write(&temporary, serde_json::to_string_pretty(&card)?)?;
    std::fs::rename(&temporary, &path)?;
    println!("{}: pose prior of {} training takes", path.display(), train.len());
    Ok(())
}
