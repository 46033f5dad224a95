//! Profiles the BVH reader: parses the largest BVH of the training corpus
//! (`../shared/motions/cmu_daz*`, or under `$MOCAP_SHARED`) 20 times and prints its speed.
//! Run from the repository root:
//!
//! ```text
//! cargo run --release -p mocap-formats --example bvh_parse_speed
//! ```

use mocap_formats::{ReadOptions, bvh};
use mocap_testdata::{files, shared};
use std::path::PathBuf;

fn main() {
    let dir = shared("motions").expect("the shared motions");
    let mut all: Vec<PathBuf> = files(&dir.join("cmu_daz"), ".bvh.gz");
    all.extend(files(&dir.join("cmu_daz_acrnn"), ".bvh.gz"));
    let gz = all.iter().map(|p| std::fs::read(p).unwrap()).max_by_key(Vec::len).unwrap();
    let mut bytes = vec![];
    std::io::Read::read_to_end(&mut flate2::read::GzDecoder::new(&gz[..]), &mut bytes).unwrap();
    let motion_at = bytes.windows(6).position(|w| w == b"MOTION").unwrap();
    let rounds = 20;
    let t = std::time::Instant::now();
    for _ in 0..rounds {
        std::hint::black_box(bvh::read_bytes(&bytes, &ReadOptions::default()).unwrap());
    }
    let s = t.elapsed().as_secs_f64() / rounds as f64;
    eprintln!(
        "BVH read: {:.2} MB ({:.2} MB of MOTION data) in {:.1} ms: {:.0} MB/s whole file, {:.0} MB/s of MOTION data",
        bytes.len() as f64 / 1e6,
        (bytes.len() - motion_at) as f64 / 1e6,
        s * 1e3,
        bytes.len() as f64 / 1e6 / s,
        (bytes.len() - motion_at) as f64 / 1e6 / s
    );
}
