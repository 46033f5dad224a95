//! Per-frame residuals of a solve: solves each capture given with the embedded
//! MoCap-Solver (as `mocap solve` does, default conventions) and compares the clean markers
//! with the captured ones. Residual = the solved marker's distance from the captured marker,
//! at frames where the capture has it; a frame's residual is the mean over its solved
//! markers. Prints per take: the share of frames over 30 mm, the median residual (all
//! marker-frames), the worst marker's median, the frame ranges over 30 mm and the solve's
//! wall time.
//!
//! `cargo run --release -p mocap-cli --example residuals -- FILE.c3d... [--frames OUT.tsv]`

use mocap_formats::ReadOptions;
use mocap_solver::capture::{FLAG_RESIDUAL, Model, SolveOptions, SolverKind};
use std::time::Instant;

fn main() -> anyhow::Result<()> {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let frames_out = args.iter().position(|a| a == "--frames").map(|k| {
        let p = args.remove(k + 1);
        args.remove(k);
        p
    });
    let model = Model::embedded(SolverKind::DEFAULT)?;
    let mut per_frame_lines = String::new();
    println!("| take | frames | > 30 mm | median (mm) | worst marker median (mm) | frames over 30 mm | solve s |");
    println!("|---|---|---|---|---|---|---|");
    for path in &args {
        let file = mocap_formats::read_markers(std::path::Path::new(path), &ReadOptions::default())?;
        let take = &file.take;
        let t = Instant::now();
        let solved = model.solve_capture(take, &SolveOptions::default())?;
        let seconds = t.elapsed().as_secs_f64();
        let residuals = solved.residuals(take)?;
        let frame_mean = &residuals.per_frame;
        let ranges = residuals.frames_over(FLAG_RESIDUAL);
        let ranges_text: Vec<String> = ranges
            .iter()
            .map(|&(a, b)| {
                let peak = frame_mean[a..=b].iter().copied().fold(0.0f32, f32::max);
                if a == b { format!("{a} ({:.0})", peak * 1e3) } else { format!("{a}-{b} ({:.0})", peak * 1e3) }
            })
            .collect();
        let worst = residuals.worst_marker().map_or(f32::NAN, |(_, r)| r);
        let name = std::path::Path::new(path).file_name().map_or(path.clone(), |s| s.to_string_lossy().into_owned());
        println!(
            "| {name} | {} | {:.1}% | {:.1} | {:.1} | {} | {seconds:.2} |",
            take.frames,
            100.0 * residuals.share_over(FLAG_RESIDUAL),
            residuals.median * 1e3,
            worst * 1e3,
            if ranges_text.is_empty() { "-".to_string() } else { ranges_text.join(", ") },
        );
        for (f, r) in frame_mean.iter().enumerate() {
            per_frame_lines.push_str(&format!("{name}\t{f}\t{:.2}\n", r * 1e3));
        }
    }
    if let Some(out) = frames_out {
        std::fs::write(out, per_frame_lines)?;
    }
    Ok(())
}
