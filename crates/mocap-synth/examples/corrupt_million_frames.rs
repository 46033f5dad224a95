//! Profiles the corruption: one million frames of 41 markers with every corruption on,
//! as one take and as 1,000 takes of 1,000 frames corrupted in parallel; prints both times
//! and fails if either takes a minute. Run from the repository root:
//!
//! ```text
//! cargo run --release -p mocap-synth --example corrupt_million_frames
//! ```

#[path = "../tests/support/takes.rs"]
mod takes;

use mocap_core::Vec3;
use mocap_synth::corruption::{CleanMarkers, CorruptionConfig, Corruptor};
use rand::SeedableRng;
use rand::rngs::ChaCha8Rng;
use rayon::prelude::*;
use takes::{Fixture, MARKERS};

fn main() {
    let frames = 1_000_000;
    let fx = Fixture::new(frames);
    let corruptor = Corruptor::new(CorruptionConfig::default()).unwrap();
    let start = std::time::Instant::now();
    let out = corruptor.corrupt(&fx.input(), &mut ChaCha8Rng::seed_from_u64(11)).unwrap();
    let one = start.elapsed();
    // The same frames as 1,000 takes of 1,000 frames, corrupted in parallel.
    let takes: Vec<&[Vec3]> = fx.clean.chunks(1000 * MARKERS).collect();
    let start = std::time::Instant::now();
    let many: usize = takes
        .par_iter()
        .enumerate()
        .map(|(i, t)| {
            let input = CleanMarkers { positions: t, ..fx.input() };
            corruptor.corrupt(&input, &mut ChaCha8Rng::seed_from_u64(i as u64)).unwrap().ghosts.len()
        })
        .sum();
    let split = start.elapsed();
    eprintln!(
        "1e6 x {MARKERS}: one take {:.2} s, 1000 takes {:.2} s ({} threads); {:?}, {many} ghosts",
        one.as_secs_f64(),
        split.as_secs_f64(),
        rayon::current_num_threads(),
        out.summary()
    );
    assert!(one.as_secs_f64() < 60.0 && split.as_secs_f64() < 60.0);
}
