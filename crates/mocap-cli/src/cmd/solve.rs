//! `mocap solve`: a labelled marker capture (C3D, TRC) solved into a skeleton animation by the
//! one library call every front end shares (mocap_solver::capture::Model::solve_capture),
//! written as BVH, FBX or glTF/GLB, with optional clean markers, a JSON report and the error
//! against a ground truth.

use super::print_warnings;
use anyhow::{Context, bail};
use clap::Args;
use mocap_formats::{Format, ReadOptions, Scene, WriteOptions};
use mocap_solver::capture::{CleanMarkers, Model, SolveOptions, SolvedCapture, SolverKind};
use mocap_synth::retarget::retarget;
use mocap_synth::rig::{JointMap, Rig};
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
    /// A ground-truth animation of the same take (.bvh, .bvh.gz, .fbx, .glb, or an .amc with
    /// --truth-skeleton), frame 0 on the capture's first frame: print the solve's mean joint
    /// position error (JPE) against it, joints matched by name (an Acclaim skeleton is first
    /// mapped onto the solver's rig), as is and after one rigid alignment of the whole take.
    #[arg(long, value_name = "FILE")]
    pub truth: Option<PathBuf>,
    /// The .asf skeleton of an .amc --truth.
    #[arg(long, value_name = "FILE.asf", requires = "truth")]
    pub truth_skeleton: Option<PathBuf>,
    /// Also draw a PNG of the solved skeleton over the raw markers at a few frames (front
    /// and side views).
    #[arg(long, value_name = "FILE.png")]
    pub picture: Option<PathBuf>,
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
    for out in [Some(&args.output), args.markers_out.as_ref(), args.report.as_ref(), args.picture.as_ref()]
        .into_iter()
        .flatten()
    {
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
    if !quiet {
        for w in solved.assumption_warnings() {
            eprintln!("mocap: warning: {}: {w}", args.input.display());
        }
    }
    // The capture as solved (turned upright, rescaled, where the body overruled the file).
    let input = solved.oriented(&file.take);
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
    let markers = (format != Some(Format::Bvh)).then_some(&*input);
    let scene = Scene { skeleton: Some((&solved.skeleton, &solved.motion)), markers };
    mocap_formats::write(&scene, &args.output, &WriteOptions::default())
        .with_context(|| format!("{}: cannot write", args.output.display()))?;
    // Clean markers are as large as the capture: made only when asked for.
    let clean =
        (args.markers_out.is_some() || args.report.is_some()).then(|| solved.clean_markers(&file.take)).transpose()?;
    if let (Some(path), Some(clean)) = (&args.markers_out, &clean) {
        mocap_formats::write_markers(&clean.take, path, &WriteOptions::default())
            .with_context(|| format!("{}: cannot write", path.display()))?;
    }
    if let (Some(path), Some(clean)) = (&args.report, &clean) {
        let json = serde_json::to_string_pretty(&report(&args.input, &solved, clean)).expect("a report serialises");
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
    if let Some(path) = &args.picture {
        crate::plot::solve_picture(path, &input, &solved.skeleton, &solved.motion, &args.input.display().to_string())?;
    }
    if let Some(truth) = &args.truth {
        let e = truth_error(truth, args.truth_skeleton.as_deref(), &solved, &options)?;
        println!(
            "JPE {:.1} mm against {} ({} joints, {} frames); {:.1} mm after one rigid alignment",
            e.jpe_mm,
            truth.display(),
            e.joints,
            e.frames,
            e.aligned_mm
        );
    }
    Ok(())
}

/// How far a solve is from a ground truth.
struct TruthError {
    jpe_mm: f64,
    aligned_mm: f64,
    joints: usize,
    frames: usize,
}

/// The mean joint position error (mm) of the solve against a ground-truth animation, over
/// the joints both name and the frames both have, as is and after the rigid transform that
/// best lines the truth up with the solve over the whole take (Horn).
fn truth_error(
    path: &Path,
    skeleton: Option<&Path>,
    solved: &SolvedCapture,
    options: &ReadOptions,
) -> anyhow::Result<TruthError> {
    let (mut truth_skeleton, mut truth_motion) = match skeleton {
        Some(asf) => {
            let f = mocap_formats::read_amc(path, asf, options).map_err(|e| super::with_path(e, path))?;
            (f.skeleton, f.motion)
        }
        None => {
            let f = mocap_formats::read_skeletal(path, options).map_err(|e| super::with_path(e, path))?;
            (f.skeleton, f.motion)
        }
    };
    let known = solved.skeleton.joints.iter().filter(|j| truth_skeleton.index(&j.name).is_some()).count();
    if 2 * known < solved.skeleton.joints.len() {
        // An Acclaim (ASF) skeleton: mapped onto body24 as the training data are.
        let (s, m) =
            retarget(&truth_skeleton, &truth_motion, &JointMap::acclaim(), &Rig::body24()).with_context(|| {
                format!("{}: its joints are not the solver's and do not map onto body24", path.display())
            })?;
        (truth_skeleton, truth_motion) = (s, m);
    }
    if (truth_motion.frame_rate - solved.motion.frame_rate).abs() > 1e-6 {
        truth_motion = truth_motion.resampled(solved.motion.frame_rate);
    }
    let pairs: Vec<(usize, usize)> = solved
        .skeleton
        .joints
        .iter()
        .enumerate()
        .filter_map(|(i, j)| truth_skeleton.index(&j.name).map(|t| (i, t)))
        .collect();
    let frames = truth_motion.frame_count().min(solved.motion.frame_count());
    if pairs.is_empty() || frames == 0 {
        bail!("{}: no joints or frames in common with the solve", path.display());
    }
    let (mut ours, mut theirs) = (Vec::new(), Vec::new());
    for f in 0..frames {
        let o = solved.motion.world_positions(&solved.skeleton, f);
        let t = truth_motion.world_positions(&truth_skeleton, f);
        for &(i, k) in &pairs {
            ours.push(o[i].as_dvec3());
            theirs.push(t[k].as_dvec3());
        }
    }
    let mean = |v: &[glam::DVec3]| v.iter().sum::<glam::DVec3>() / v.len() as f64;
    let (co, ct) = (mean(&ours), mean(&theirs));
    let truth_onto_ours: Vec<(glam::DVec3, glam::DVec3)> = theirs.iter().copied().zip(ours.iter().copied()).collect();
    let (rotation, _) = mocap_core::rigid::rigid_fit(&truth_onto_ours);
    let n = ours.len() as f64;
    let jpe_mm = 1000.0 * ours.iter().zip(&theirs).map(|(o, t)| o.distance(*t)).sum::<f64>() / n;
    let aligned_mm =
        1000.0 * ours.iter().zip(&theirs).map(|(o, t)| o.distance(rotation * (*t - ct) + co)).sum::<f64>() / n;
    Ok(TruthError { jpe_mm, aligned_mm, joints: pairs.len(), frames })
}

/// What `--report` writes.
fn report(input: &Path, solved: &SolvedCapture, clean: &CleanMarkers) -> serde_json::Value {
    let confidence = clean.mean_confidence();
    let labels = &clean.take.labels;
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
            "per_frame": clean.confidence.chunks(labels.len().max(1)).collect::<Vec<_>>(),
        },
    })
}

fn same_file(a: &Path, b: &Path) -> bool {
    matches!((a.canonicalize(), b.canonicalize()), (Ok(x), Ok(y)) if x == y)
}
