//! `mocap solve`: a labelled marker capture (C3D, TRC) solved into a skeleton animation by the
//! one library call every front end shares (mocap_solver::capture::Model::solve_capture),
//! written as BVH, FBX or glTF/GLB, with optional clean markers, a JSON report and the error
//! against a ground truth.

use super::print_warnings;
use anyhow::{Context, bail};
use clap::Args;
use mocap_formats::{Format, ReadOptions, Scene, WriteOptions};
use mocap_solver::capture::{Model, SolveOptions, SolvedCapture, SolverKind};
use std::path::{Path, PathBuf};

#[derive(Args, Debug)]
pub struct SolveArgs {
    /// The capture: a .c3d or .trc file whose labels name the model's markers (CMU 41-marker
    /// set: LFHD RFHD ... RTOE; a `Subject:` prefix is ignored).
    pub input: PathBuf,
    /// The animation to write: .bvh, .fbx, .glb or .gltf (FBX and glTF also carry the
    /// input markers, to compare in a DCC).
    pub output: PathBuf,
    /// Which solver: mocap-solver (the network: skeleton, marker configuration and motion
    /// from the markers) or holden (the 2018 per-frame baseline with the training set's
    /// mean marker configuration).
    #[arg(long, default_value = SolverKind::DEFAULT.name(), value_parser = parse_solver)]
    pub solver: SolverKind,
    /// Model folder (`mocap train --out`); default: the model of --solver shipped in the
    /// binary. The folder's model.json says which solver it is.
    #[arg(long, value_name = "DIR")]
    pub model: Option<PathBuf>,
    /// Also write the clean markers (.c3d or .trc): the input's labels and frames, gaps
    /// filled; the C3D residual of each point is the solve's distance from the captured
    /// position.
    #[arg(long, value_name = "FILE")]
    pub markers_out: Option<PathBuf>,
    /// Also write a JSON report: per-marker confidence, the estimated bone lengths and
    /// marker offsets, the markers the input lacked and the points it ignored.
    #[arg(long, value_name = "FILE.json")]
    pub report: Option<PathBuf>,
    /// A ground-truth animation (.bvh, .bvh.gz, .fbx, .glb) of the same take: print the
    /// solve's mean joint position error (JPE) against it, joints matched by name.
    #[arg(long, value_name = "FILE")]
    pub truth: Option<PathBuf>,
    /// Turn off the temporal smoothing of the Holden baseline.
    #[arg(long)]
    pub no_smoothing: bool,
    #[command(flatten)]
    pub input_conventions: crate::InputConventions,
}

fn parse_solver(s: &str) -> Result<SolverKind, String> {
    s.parse()
}

pub fn run(args: &SolveArgs, quiet: bool) -> anyhow::Result<()> {
    let format = Format::from_path(&args.output);
    if !matches!(format, Some(Format::Bvh | Format::Fbx | Format::Glb | Format::Gltf)) {
        bail!("{}: solve writes an animated skeleton: use .bvh, .fbx, .glb or .gltf", args.output.display());
    }
    for out in [Some(&args.output), args.markers_out.as_ref(), args.report.as_ref()].into_iter().flatten() {
        if out.exists() && same_file(&args.input, out) {
            bail!("{}: refusing to overwrite the input", out.display());
        }
    }
    if let Some(m) = &args.markers_out
        && !matches!(Format::from_path(m), Some(Format::C3d | Format::Trc))
    {
        bail!("{}: clean markers are written as .c3d or .trc", m.display());
    }
    let options = ReadOptions { unit: args.input_conventions.units, up: args.input_conventions.up };
    let file = mocap_formats::read_markers(&args.input, &options).map_err(|e| super::with_path(e, &args.input))?;
    print_warnings(&args.input, &file.warnings, quiet);
    let model = match &args.model {
        Some(dir) => Model::load(dir)?,
        None => Model::embedded(args.solver)?,
    };
    let solved = model
        .solve_capture(&file.take, &SolveOptions { smoothing: !args.no_smoothing })
        .with_context(|| format!("{}: cannot solve", args.input.display()))?;
    if !quiet && !solved.missing.is_empty() {
        eprintln!(
            "mocap: warning: {}: no {} in the capture (solved as occluded)",
            args.input.display(),
            solved.missing.join(", ")
        );
    }
    if !quiet && !solved.ignored.is_empty() {
        eprintln!(
            "mocap: warning: {}: ignored {} point(s) the model does not know: {}",
            args.input.display(),
            solved.ignored.len(),
            solved.ignored.join(", ")
        );
    }
    let markers = (format != Some(Format::Bvh)).then_some(&file.take);
    let scene = Scene { skeleton: Some((&solved.skeleton, &solved.motion)), markers };
    mocap_formats::write(&scene, &args.output, &WriteOptions::default())
        .with_context(|| format!("{}: cannot write", args.output.display()))?;
    if let Some(path) = &args.markers_out {
        mocap_formats::write_markers(&solved.clean_markers, path, &WriteOptions::default())
            .with_context(|| format!("{}: cannot write", path.display()))?;
    }
    if let Some(path) = &args.report {
        let json = serde_json::to_string_pretty(&report(&args.input, &solved)).expect("a report serialises");
        mocap_formats::write_atomically(path, |out| {
            use std::io::Write;
            out.write_all(json.as_bytes()).map_err(mocap_formats::Error::from)
        })
        .with_context(|| format!("{}: cannot write", path.display()))?;
    }
    if !quiet {
        eprintln!(
            "solved {} frames at {} Hz with {} ({} of {} markers matched) into {}",
            solved.motion.frame_count(),
            solved.motion.frame_rate,
            solved.solver.name(),
            solved.matched.len(),
            solved.model_markers.len(),
            args.output.display()
        );
    }
    if let Some(truth) = &args.truth {
        let (jpe, joints, frames) = truth_error(truth, &solved, &options)?;
        println!("JPE {jpe:.1} mm against {} ({joints} joints, {frames} frames)", truth.display());
    }
    Ok(())
}

/// The mean joint position error (mm) of the solve against a ground-truth animation, over
/// the joints both name and the frames both have.
fn truth_error(path: &Path, solved: &SolvedCapture, options: &ReadOptions) -> anyhow::Result<(f64, usize, usize)> {
    let truth = mocap_formats::read_skeletal(path, options).map_err(|e| super::with_path(e, path))?;
    let pairs: Vec<(usize, usize)> = solved
        .skeleton
        .joints
        .iter()
        .enumerate()
        .filter_map(|(i, j)| truth.skeleton.index(&j.name).map(|t| (i, t)))
        .collect();
    let frames = truth.motion.frame_count().min(solved.motion.frame_count());
    if pairs.is_empty() || frames == 0 {
        bail!("{}: no joints or frames in common with the solve", path.display());
    }
    let mut sum = 0.0f64;
    for f in 0..frames {
        let ours = solved.motion.world_positions(&solved.skeleton, f);
        let theirs = truth.motion.world_positions(&truth.skeleton, f);
        sum += pairs.iter().map(|&(i, t)| f64::from(ours[i].distance(theirs[t]))).sum::<f64>();
    }
    Ok((1000.0 * sum / (frames * pairs.len()) as f64, pairs.len(), frames))
}

/// What `--report` writes.
fn report(input: &Path, solved: &SolvedCapture) -> serde_json::Value {
    let confidence = solved.mean_confidence();
    let labels = &solved.clean_markers.labels;
    let joint_names: Vec<&str> = solved.skeleton.joints.iter().map(|j| j.name.as_str()).collect();
    serde_json::json!({
        "input": input.display().to_string(),
        "solver": solved.solver.name(),
        "frames": solved.motion.frame_count(),
        "frame_rate": solved.motion.frame_rate,
        "missing_markers": solved.missing,
        "ignored_points": solved.ignored,
        "markers": solved.matched.iter().map(|(name, label)| {
            let column = labels.iter().position(|l| l == label).expect("a matched label");
            let model = solved.model_markers.iter().position(|m| m == name).expect("a model marker");
            serde_json::json!({
                "name": name,
                "label": label,
                "mean_confidence": confidence[column],
                "influences": solved.configuration[model].iter().map(|i| serde_json::json!({
                    "joint": joint_names.get(i.joint),
                    "weight": i.weight,
                    "offset_m": i.offset.to_array(),
                })).collect::<Vec<_>>(),
            })
        }).collect::<Vec<_>>(),
        "bone_lengths_m": solved.bone_lengths().into_iter()
            .map(|(name, length)| (name, serde_json::json!(length)))
            .collect::<serde_json::Map<String, serde_json::Value>>(),
        "confidence": {
            "labels": labels,
            "per_frame": solved.confidence.chunks(labels.len().max(1)).collect::<Vec<_>>(),
        },
    })
}

fn same_file(a: &Path, b: &Path) -> bool {
    matches!((a.canonicalize(), b.canonicalize()), (Ok(x), Ok(y)) if x == y)
}
