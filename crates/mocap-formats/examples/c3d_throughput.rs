//! C3D read/write throughput, in process (the counterpart of `bench/c3d/ezc3d_read.py`).
//!
//! ```text
//! cargo run --release --example c3d_throughput -- make big.c3d [MARKERS FRAMES]
//! cargo run --release --example c3d_throughput -- time big.c3d [REPEAT]
//! ```
//! `make` writes a synthetic take (default 100 markers x 65,000 frames at 120 Hz with
//! 8 analog channels at 480 Hz, about 150 MB in float storage) with our writer; `time`
//! prints the best of REPEAT reads and writes in MB/s (1 MB = 10^6 bytes).

use mocap_core::{Analog, AnalogChannel, MarkerTake, Vec3};
use mocap_formats::{ReadOptions, WriteOptions, c3d};
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.first().map(String::as_str) {
        Some("make") if args.len() >= 2 => {
            let markers = args.get(2).map_or(100, |s| s.parse().expect("MARKERS"));
            let frames = args.get(3).map_or(65_000, |s| s.parse().expect("FRAMES"));
            let take = synthetic(markers, frames);
            let path = std::path::Path::new(&args[1]);
            mocap_formats::write_markers(&take, path, &WriteOptions::default()).expect("write");
            println!("wrote {} ({} bytes)", path.display(), std::fs::metadata(path).unwrap().len());
        }
        Some("time") if args.len() >= 2 => {
            let repeat = args.get(2).map_or(3, |s| s.parse().expect("REPEAT"));
            let bytes = std::fs::read(&args[1]).expect("read file");
            let mb = bytes.len() as f64 / 1e6;
            let mut take = None;
            let read =
                best(repeat, || take = Some(c3d::read_bytes(&bytes, &ReadOptions::default()).expect("parse").take));
            let take = take.unwrap();
            let mut out = Vec::with_capacity(bytes.len());
            let write = best(repeat, || {
                out.clear();
                c3d::write(&take, &mut out, &WriteOptions::default()).expect("encode");
            });
            println!(
                "read  {:.4} s, {:.0} MB/s ({} bytes, {} threads)",
                read,
                mb / read,
                bytes.len(),
                rayon::current_num_threads()
            );
            println!("write {:.4} s, {:.0} MB/s ({} bytes)", write, out.len() as f64 / 1e6 / write, out.len());
        }
        _ => {
            eprintln!("usage: c3d_throughput make OUT.c3d [MARKERS FRAMES] | time FILE.c3d [REPEAT]");
            std::process::exit(2);
        }
    }
}

fn best(repeat: usize, mut f: impl FnMut()) -> f64 {
    (0..repeat.max(1))
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min)
}

/// Smooth trajectories with a few gaps, and analog noise, so nothing compresses away.
fn synthetic(markers: usize, frames: usize) -> MarkerTake {
    let labels = (0..markers).map(|i| format!("Bench:M{i:03}")).collect();
    let mut take = MarkerTake::new(120.0, labels, frames);
    for f in 0..frames {
        let t = f as f32 / 120.0;
        for m in 0..markers {
            if (f / 50 + m) % 37 != 0 {
                let phase = m as f32 * 0.1;
                take.set_position(
                    f,
                    m,
                    Vec3::new((t + phase).sin(), (t * 0.7 + phase).cos(), 1.0 + 0.3 * (t * 2.0 + phase).sin()),
                );
            }
        }
    }
    let channels = 8;
    let samples = frames * 4;
    take.analog = Analog {
        rate: 480.0,
        channels: (0..channels)
            .map(|c| AnalogChannel {
                label: format!("EMG{c}"),
                unit: "V".into(),
                scale: 1.0,
                ..AnalogChannel::default()
            })
            .collect(),
        sample_count: samples,
        values: (0..channels * samples).map(|i| ((i * 2_654_435_761) % 1000) as f32 * 1e-3).collect(),
        general_scale: 1.0,
    };
    take
}
