//! Synthetic takes made in memory for the network and evaluation tests (no files needed).

use mocap_core::{Motion, Quat};
use mocap_solver::data::TakeSet;
use mocap_synth::generate::{SourceMotion, SynthConfig, Synthesizer};
use mocap_synth::markerset::MarkerSet;
use mocap_synth::rig::Rig;

/// A few synthetic takes of a swaying body (4 subjects, 2 s at 60 Hz each).
pub fn takes() -> TakeSet {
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
