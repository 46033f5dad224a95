//! Tiles a marker capture end to end into a long take, for the solver's speed and memory
//! benchmark (`bench/solver/speed.sh`).
//!
//! ```text
//! cargo run --release --example long_take -- IN.c3d OUT.c3d MINUTES
//! ```
//! Each copy is played forwards then backwards, so the take has no jumps where copies meet.

use mocap_formats::{ReadOptions, WriteOptions};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [input, output, minutes] = args.as_slice() else {
        eprintln!("usage: long_take IN.c3d OUT.c3d MINUTES");
        std::process::exit(2);
    };
    let minutes: f64 = minutes.parse().expect("MINUTES");
    let source = mocap_formats::read_markers(input.as_ref(), &ReadOptions::default()).expect("read").take;
    let (n, frames) = (source.labels.len(), source.frames);
    let wanted = (minutes * 60.0 * source.frame_rate).round() as usize;
    let mut take = mocap_core::MarkerTake::new(source.frame_rate, source.labels.clone(), wanted);
    take.source = source.source;
    for f in 0..wanted {
        let (lap, k) = (f / frames, f % frames);
        let from = if lap % 2 == 0 { k } else { frames - 1 - k };
        for m in 0..n {
            take.positions[f * n + m] = source.positions[from * n + m];
            take.valid[f * n + m] = source.valid[from * n + m];
        }
    }
    mocap_formats::write_markers(&take, output.as_ref(), &WriteOptions::default()).expect("write");
    println!("wrote {output}: {wanted} frames of {n} markers at {} Hz", source.frame_rate);
}
