//! Trains the Holden 2018 baseline (scaled down) on a folder of shards and reports its
//! validation JPE/JOE (local frame, before mapping back).
//!
//! `cargo run --release --example train_holden -- DATA_DIR [STEPS] [HIDDEN] [BLOCKS] [OUT]`

use mocap_solver::data::{HoldenDataConfig, TakeSet, holden_examples};
use mocap_solver::inference::{HoldenNet, Network};
use mocap_solver::metrics::{joe_deg, jpe_mm};
use mocap_solver::training::{Loss, TrainingConfig, train};
use mocap_synth::shard::Split;
use std::path::PathBuf;
use std::time::Instant;

fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().collect();
    let dir = PathBuf::from(args.get(1).ok_or("usage: train_holden DATA_DIR [STEPS] [HIDDEN] [BLOCKS] [OUT]")?);
    let num = |i: usize, d: usize| args.get(i).map_or(Ok(d), |s| s.parse()).map_err(|e| format!("{e}"));
    let (steps, hidden, blocks) = (num(2, 2000)?, num(3, 512)?, num(4, 3)?);
    let t = Instant::now();
    let set = TakeSet::load_dir(&dir)?;
    let data = HoldenDataConfig::default();
    let train_ex = holden_examples(&set, &set.split(Split::Train), &data);
    let val_ex = holden_examples(&set, &set.split(Split::Validation), &data);
    eprintln!(
        "{} train / {} val frames; {} inputs, {} outputs; O2+R1 data {:.1} s",
        train_ex.len(),
        val_ex.len(),
        train_ex.input_width,
        train_ex.target_width,
        t.elapsed().as_secs_f32()
    );
    let config = TrainingConfig::new().with_steps(steps).with_hidden(hidden).with_blocks(blocks).with_log_every(100);
    let trained = train(&train_ex, Loss::L1, &config);
    let report = trained.report.clone();
    let net = HoldenNet(Network::new(trained, hidden, blocks));
    let parents = &set.meta.joint_parents;
    let j = parents.len();
    let (mut jpe, mut joe) = (0.0f32, 0.0f32);
    let poses = net.poses(&val_ex.inputs, parents);
    for (pose, truth) in poses.iter().zip(val_ex.targets.chunks(12 * j)) {
        let gt_p: Vec<_> = truth.chunks(12).map(|r| mocap_core::Vec3::new(r[9], r[10], r[11])).collect();
        let gt_r: Vec<_> = truth.chunks(12).map(mocap_solver::inference::orthogonalise).collect();
        jpe += jpe_mm(&pose.positions, &gt_p) / poses.len() as f32;
        joe += joe_deg(&pose.global_rotations, &gt_r) / poses.len() as f32;
    }
    if let Some(out) = args.get(5) {
        net.0.save(&PathBuf::from(out))?;
    }
    println!("{}", serde_json::json!({ "config": config, "train": report, "val_jpe_mm": jpe, "val_joe_deg": joe }));
    Ok(())
}
