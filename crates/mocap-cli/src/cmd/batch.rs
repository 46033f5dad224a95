//! `mocap solve --out-dir`: many takes solved in one run, in parallel, each exactly as a
//! single `mocap solve` would solve it (the same `solve::solve_take`), with one progress
//! bar, a line per take, a summary table and `--report` JSON. A take that fails is
//! reported and the rest go on; `--skip-existing` resumes an interrupted batch (outputs are
//! written atomically, so an output that exists is whole), and `--shard I/N` splits a
//! sorted archive between the tasks of a scheduler's array job with no coordination.

use super::solve::{PerTake, SolveArgs, Solved, load_model, solve_take};
use anyhow::{Context, bail};
use clap::Args;
use mocap_formats::Format;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

#[derive(Args, Debug)]
pub struct BatchArgs {
    /// Solve every take named (files, or folders searched recursively for .c3d and .trc)
    /// into DIR, each output named after its take (a folder's takes keep their place
    /// below it).
    #[arg(long, value_name = "DIR")]
    pub out_dir: Option<PathBuf>,
    /// The outputs' format in a batch [bvh, fbx, glb, gltf] (default fbx).
    #[arg(long, value_name = "EXT", value_parser = ["bvh", "fbx", "glb", "gltf"])]
    pub format: Option<String>,
    /// Takes solved at once in a batch (default: one per core).
    #[arg(long, value_name = "N")]
    pub jobs: Option<usize>,
    /// In a batch, leave takes whose output exists (to resume an interrupted batch).
    #[arg(long)]
    pub skip_existing: bool,
    /// In a batch, solve only the takes I, I+N, I+2N... (from 1) of the sorted list: one
    /// task of a scheduler's array job of N (Slurm: --shard $((SLURM_ARRAY_TASK_ID+1))/N).
    #[arg(long, value_name = "I/N", value_parser = parse_shard)]
    pub shard: Option<(usize, usize)>,
}

fn parse_shard(s: &str) -> Result<(usize, usize), String> {
    let bad = || format!("`{s}` is not I/N with 1 <= I <= N (e.g. 3/8: the third of eight shards)");
    let (i, n) = s.split_once('/').ok_or_else(bad)?;
    let (i, n): (usize, usize) = (i.trim().parse().map_err(|_| bad())?, n.trim().parse().map_err(|_| bad())?);
    if i == 0 || n == 0 || i > n {
        return Err(bad());
    }
    Ok((i, n))
}

impl BatchArgs {
    /// Refuses the batch options on a single solve.
    pub fn check_single(&self) -> anyhow::Result<()> {
        if self.format.is_some() || self.jobs.is_some() || self.skip_existing || self.shard.is_some() {
            bail!("--format, --jobs, --skip-existing and --shard are for batches: add --out-dir DIR");
        }
        Ok(())
    }
}

/// One take of a batch: where it is read from and written to.
struct Job {
    input: PathBuf,
    output: PathBuf,
}

/// What became of one take.
#[derive(serde::Serialize)]
struct Outcome {
    input: String,
    output: String,
    /// `solved`, `skipped` (its output existed) or `failed`.
    status: &'static str,
    #[serde(skip_serializing_if = "Option::is_none")]
    error: Option<String>,
    #[serde(flatten, skip_serializing_if = "Option::is_none")]
    solved: Option<Solved>,
    seconds: f64,
}

fn is_take(path: &Path) -> bool {
    Format::from_path(path).is_some_and(Format::is_marker_format)
}

/// The takes below `dir`, recursively, as (path, path relative to `dir`).
fn takes_in(dir: &Path, below: &Path, out: &mut Vec<(PathBuf, PathBuf)>) -> anyhow::Result<()> {
    let entries = std::fs::read_dir(dir).with_context(|| format!("{}: cannot list", dir.display()))?;
    for entry in entries {
        let path = entry.with_context(|| format!("{}: cannot list", dir.display()))?.path();
        if path.is_dir() {
            takes_in(&path, below, out)?;
        } else if is_take(&path) {
            let relative = path.strip_prefix(below).unwrap_or(&path).to_path_buf();
            out.push((path, relative));
        }
    }
    Ok(())
}

/// Every take the paths name, sorted, each with its output under `out_dir`.
fn jobs(paths: &[PathBuf], out_dir: &Path, format: &str) -> anyhow::Result<Vec<Job>> {
    let mut found: Vec<(PathBuf, PathBuf)> = Vec::new();
    for path in paths {
        if path.is_dir() {
            takes_in(path, path, &mut found)?;
        } else if is_take(path) {
            let name = path.file_name().map(PathBuf::from).unwrap_or_else(|| path.clone());
            found.push((path.clone(), name));
        } else if path.exists() {
            bail!("{}: not a take (.c3d or .trc) nor a folder of takes", path.display());
        } else {
            bail!("{}: no such file or folder", path.display());
        }
    }
    found.sort();
    found.dedup_by(|a, b| a.0 == b.0);
    let mut jobs: Vec<Job> = found
        .into_iter()
        .map(|(input, relative)| Job { input, output: out_dir.join(relative.with_extension(format)) })
        .collect();
    let mut outputs: Vec<(&Path, &Path)> = jobs.iter().map(|j| (j.output.as_path(), j.input.as_path())).collect();
    outputs.sort();
    if let Some(w) = outputs.windows(2).find(|w| w[0].0 == w[1].0) {
        bail!(
            "{} and {} would both be written to {}: solve them in separate batches or folders",
            w[0].1.display(),
            w[1].1.display(),
            w[0].0.display()
        );
    }
    jobs.sort_by(|a, b| a.input.cmp(&b.input));
    Ok(jobs)
}

pub fn run(args: &SolveArgs, quiet: bool) -> anyhow::Result<()> {
    let batch = &args.batch;
    let out_dir = batch.out_dir.as_deref().expect("a batch");
    for (given, what) in [
        (args.markers_out.is_some(), "--markers-out"),
        (args.picture.is_some(), "--picture"),
        (args.truth.is_some(), "--truth"),
    ] {
        if given {
            bail!("{what} is written per take and a batch does not write it; solve that take alone");
        }
    }
    let format = batch.format.as_deref().unwrap_or("fbx");
    let mut all = jobs(&args.paths, out_dir, format)?;
    if all.is_empty() {
        bail!(
            "no takes (.c3d or .trc) in {}",
            args.paths.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ")
        );
    }
    let total = all.len();
    if let Some((i, n)) = batch.shard {
        all = all.into_iter().enumerate().filter(|(k, _)| k % n == i - 1).map(|(_, j)| j).collect();
    }
    let model = load_model(args)?;
    let threads = batch.jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())).max(1);
    let pool =
        rayon::ThreadPoolBuilder::new().num_threads(threads).build().context("cannot start the batch's threads")?;
    let bar = super::progress_bar(all.len() as u64, "takes", quiet);
    if let Some((i, n)) = batch.shard {
        bar.set_message(format!("shard {i}/{n}"));
    }
    let started = Instant::now();
    let outcomes: Mutex<Vec<(usize, Outcome)>> = Mutex::new(Vec::with_capacity(all.len()));
    pool.install(|| {
        use rayon::prelude::*;
        all.par_iter().enumerate().for_each(|(k, job)| {
            let t0 = Instant::now();
            let lines = Mutex::new(Vec::new());
            let say = |line: String| lines.lock().expect("lines").push(line);
            let result = if batch.skip_existing && job.output.exists() {
                Ok(None)
            } else {
                job.output
                    .parent()
                    .map_or(Ok(()), std::fs::create_dir_all)
                    .with_context(|| format!("{}: cannot make its folder", job.output.display()))
                    .and_then(|()| {
                        solve_take(&model, &job.input, &job.output, args, PerTake::Left, true, &say).map(Some)
                    })
            };
            let (status, error, solved) = match result {
                Ok(Some(solved)) => ("solved", None, Some(solved)),
                Ok(None) => ("skipped", None, None),
                Err(e) => ("failed", Some(crate::one_line(&e)), None),
            };
            if !quiet {
                // A hidden bar (stderr not a terminal: a scheduler's log) prints nothing.
                let print = |line: String| if bar.is_hidden() { eprintln!("{line}") } else { bar.println(line) };
                for line in lines.into_inner().expect("lines") {
                    print(line);
                }
                match (&error, status) {
                    (Some(e), _) => print(format!("mocap: error: {e}")),
                    (None, "skipped") => {
                        print(format!("{}: skipped, {} exists", job.input.display(), job.output.display()))
                    }
                    _ => {}
                }
            }
            bar.inc(1);
            let outcome = Outcome {
                input: job.input.display().to_string(),
                output: job.output.display().to_string(),
                status,
                error,
                solved,
                seconds: t0.elapsed().as_secs_f64(),
            };
            outcomes.lock().expect("outcomes").push((k, outcome));
        });
    });
    bar.finish_and_clear();
    let seconds = started.elapsed().as_secs_f64();
    let mut outcomes = outcomes.into_inner().expect("outcomes");
    outcomes.sort_by_key(|(k, _)| *k);
    let outcomes: Vec<Outcome> = outcomes.into_iter().map(|(_, o)| o).collect();
    let count = |status: &str| outcomes.iter().filter(|o| o.status == status).count();
    let (solved, skipped, failed) = (count("solved"), count("skipped"), count("failed"));
    if !quiet {
        print_table(&outcomes);
    }
    println!(
        "{} takes{}: {solved} solved, {skipped} skipped, {failed} failed in {seconds:.1} s ({:.2} takes/s, {threads} at once)",
        outcomes.len(),
        batch.shard.map_or(String::new(), |(i, n)| format!(" (shard {i}/{n} of {total})")),
        solved as f64 / seconds.max(1e-9),
    );
    if let Some(path) = &args.report {
        let json = serde_json::json!({
            "takes": outcomes,
            "shard": batch.shard.map(|(i, n)| serde_json::json!({"index": i, "of": n, "takes_in_archive": total})),
            "solved": solved,
            "skipped": skipped,
            "failed": failed,
            "seconds": seconds,
            "jobs": threads,
        });
        let text = serde_json::to_string_pretty(&json).expect("a report serialises");
        mocap_formats::write_atomically(path, |out| {
            use std::io::Write;
            out.write_all(text.as_bytes()).map_err(mocap_formats::Error::from)
        })
        .with_context(|| format!("{}: cannot write", path.display()))?;
    }
    if failed > 0 {
        bail!("{failed} of {} takes failed (each said why above)", outcomes.len());
    }
    Ok(())
}

fn print_table(outcomes: &[Outcome]) {
    let width = outcomes.iter().map(|o| o.input.len()).max().unwrap_or(4).max(4);
    println!(
        "{:width$}  {:20}  {:>7}  {:>11}  {:>14}  {:>7}  status",
        "take", "suit", "frames", "median (mm)", "frames > 30 mm", "seconds"
    );
    for o in outcomes {
        match &o.solved {
            Some(s) => println!(
                "{:width$}  {:20}  {:>7}  {:>11.1}  {:>13.1}%  {:>7.1}  {}",
                o.input,
                s.suit,
                s.frames,
                1e3 * s.residual_median_m,
                100.0 * s.share_of_frames_over,
                o.seconds,
                o.status
            ),
            None => println!(
                "{:width$}  {:20}  {:>7}  {:>11}  {:>14}  {:>7.1}  {}",
                o.input,
                "",
                "",
                "",
                "",
                o.seconds,
                o.error.as_deref().map_or(o.status.to_string(), |e| format!("{}: {e}", o.status))
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::parse_shard;

    #[test]
    fn shards_are_one_based_and_within_their_count() {
        assert_eq!(parse_shard("3/8"), Ok((3, 8)));
        assert_eq!(parse_shard("1/1"), Ok((1, 1)));
        for bad in ["0/4", "3/2", "2", "a/b", "1/0"] {
            assert!(parse_shard(bad).unwrap_err().contains("is not I/N"), "{bad}");
        }
    }
}
