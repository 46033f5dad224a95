//! Rewrites `assets/gap_lengths.json` (the gap statistics `GapStatistics::default_measured`
//! embeds) from the real takes in the shared test data, and prints what it measured.
//! Needs `../shared/testdata/c3d` (or `$MOCAP_SHARED`). Run from the repository root:
//!
//! ```text
//! cargo run -p mocap-synth --example regenerate_gap_asset
//! ```
//!
//! `cargo test -p mocap-synth --test corruption` then checks the asset against the takes.

#[path = "../tests/support/gaps.rs"]
mod gaps;

use std::path::Path;

fn main() {
    let dir = gaps::shared_c3d().expect("the shared test data");
    let stats = gaps::measure_shared(&dir);
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/gap_lengths.json");
    std::fs::write(&path, serde_json::to_string_pretty(&stats).unwrap() + "\n").unwrap();
    for t in &stats.takes {
        eprintln!("{t:?}");
    }
    eprintln!(
        "interior {:?}\nedge {:?}\nocclusion rate {:.4}",
        stats.interior_summary(),
        stats.edge_summary(),
        stats.occlusion_rate()
    );
}
