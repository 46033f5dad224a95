//! Synthetic clean marker takes for the corruption tests and the `corrupt_million_frames`
//! example (each user takes a subset, hence the `dead_code` allowance).
#![allow(dead_code)]

use mocap_core::Vec3;
use mocap_synth::corruption::{CleanMarkers, Corrupted, CorruptionConfig, Corruptor, neighbours_from_rest};
use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};

pub const MARKERS: usize = 41;
pub const RATE: f64 = 120.0;

/// A rest pose of distinct points in a body-sized box.
pub fn rest_pose(markers: usize) -> Vec<Vec3> {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    (0..markers)
        .map(|_| Vec3::new(rng.random_range(-0.3..0.3), rng.random_range(-0.15..0.15), rng.random_range(0.0..1.8)))
        .collect()
}

/// Clean markers: the rest pose walking along X and swaying, so every cell is distinct.
pub fn clean_take(frames: usize, markers: usize) -> Vec<Vec3> {
    let rest = rest_pose(markers);
    (0..frames)
        .flat_map(|f| {
            let t = f as f32 / RATE as f32;
            let root = Vec3::new(1.2 * t, 0.1 * (2.0 * t).sin(), 0.02 * (7.0 * t).sin());
            rest.iter().map(move |&p| p + root).collect::<Vec<_>>()
        })
        .collect()
}

pub struct Fixture {
    pub clean: Vec<Vec3>,
    pub reference: Vec<usize>,
    pub neighbours: Vec<Vec<usize>>,
}

impl Fixture {
    pub fn new(frames: usize) -> Fixture {
        Fixture {
            clean: clean_take(frames, MARKERS),
            reference: vec![0, 1, 2, 3, 18, 19, 20, 21],
            neighbours: neighbours_from_rest(&rest_pose(MARKERS), 3),
        }
    }

    pub fn input(&self) -> CleanMarkers<'_> {
        CleanMarkers {
            positions: &self.clean,
            marker_count: MARKERS,
            frame_rate: RATE,
            reference: &self.reference,
            neighbours: &self.neighbours,
        }
    }

    pub fn corrupt(&self, config: CorruptionConfig, seed: u64) -> Corrupted {
        let corruptor = Corruptor::new(config).expect("valid config");
        corruptor.corrupt(&self.input(), &mut ChaCha8Rng::seed_from_u64(seed)).expect("valid input")
    }
}
