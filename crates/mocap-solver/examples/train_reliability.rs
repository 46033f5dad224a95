//! Trains F_MR on a folder of shards and scores it on the validation split against the
//! constant predictor.
//!
//! `cargo run --release --example train_reliability -- DATA_DIR [STEPS] [OUT]`

use mocap_solver::data::{TakeSet, reliability_examples};
use mocap_solver::inference::{Network, ReliabilityNet, score_reliability};
use mocap_solver::training::{Loss, TrainingConfig, train};
use mocap_synth::shard::Split;
use std::path::PathBuf;
use std::time::Instant;

fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().collect();
    let dir = PathBuf::from(args.get(1).ok_or("usage: train_reliability DATA_DIR [STEPS] [OUT]")?);
    let steps: usize = args.get(2).map_or(Ok(2000), |s| s.parse()).map_err(|e| format!("{e}"))?;
    let out = args.get(3).map(PathBuf::from);
    let t = Instant::now();
    let set = TakeSet::load_dir(&dir)?;
    let train_ex = reliability_examples(&set, &set.split(Split::Train), 2);
    let val_ex = reliability_examples(&set, &set.split(Split::Validation), 2);
    eprintln!(
        "{} takes; {} train / {} val frames; {} inputs, {} outputs; data {:.1} s",
        set.takes.len(),
        train_ex.len(),
        val_ex.len(),
        train_ex.input_width,
        train_ex.target_width,
        t.elapsed().as_secs_f32()
    );
    let w = train_ex.target_width;
    let constant: Vec<f32> =
        (0..w).map(|k| train_ex.targets.iter().skip(k).step_by(w).sum::<f32>() / train_ex.len() as f32).collect();
    let config = TrainingConfig::new().with_steps(steps).with_hidden(256).with_blocks(2).with_log_every(100);
    let trained = train(&train_ex, Loss::BinaryCrossEntropy, &config);
    let report = trained.report.clone();
    let net = ReliabilityNet(Network::new(trained, config.hidden, config.blocks));
    let score = score_reliability(&net, &val_ex, &constant);
    if let Some(out) = out {
        net.0.save(&out)?;
    }
    println!("{}", serde_json::json!({ "config": config, "constant": constant, "train": report, "validation": score }));
    Ok(())
}
