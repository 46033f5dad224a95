//! `mocap solve`: a labelled marker capture (C3D, TRC) solved into a skeleton animation by the
//! one library call every front end shares (mocap_solver::capture::Model::solve_capture),
//! written as BVH, FBX or glTF/GLB, with optional clean markers, a JSON report and the error
//! against a ground truth.

use anyhow::{Context, bail};
use clap::Args;
use mocap_core::MarkerTake;
use mocap_formats::{Format, ReadOptions, WriteOptions};
use mocap_solver::capture::{CleanMarkers, FLAG_RESIDUAL, Model, Residuals, SolveOptions, SolvedCapture, SolverKind};
use std::path::{Path, PathBuf};

#[derive(Args, Debug)]
pub struct SolveArgs {
    /// The capture and the animation to write: TAKE OUTPUT. TAKE is a labelled .c3d or .trc
    /// file in one of the shipped suits (chosen by its labels: cmu41, plug-in-gait,
    /// production53, paper56, optitrack-baseline, motion-analysis, qualisys-anatomical) or
    /// one described with --markerset (a `Subject:` prefix is ignored); OUTPUT is .bvh, .fbx,
    /// .glb or .gltf (FBX and glTF also carry the input markers, to compare in a DCC). With
    /// --out-dir, every path is a take or a folder of takes (searched recursively), solved
    /// as a batch.
    #[arg(required = true, value_name = "TAKE OUTPUT | TAKES")]
    pub paths: Vec<PathBuf>,
    #[command(flatten)]
    pub batch: super::batch::BatchArgs,
    /// Which solver: mocap-solver (the network: skeleton, marker configuration and motion
    /// from the markers) or holden (the 2018 per-frame baseline with the training set's
    /// mean marker configuration).
    #[arg(long, default_value = SolverKind::DEFAULT.name(), value_parser = parse_solver)]
    pub solver: SolverKind,
    /// Model folder (`mocap train --out`); default: the model of --solver shipped in the
    /// binary (for MoCap-Solver, a suit with a shipped model of its own, such as
    /// optitrack-baseline, is solved by that one). The folder's model.json says which
    /// solver it is; a folder's model solves every suit itself.
    #[arg(long, value_name = "DIR")]
    pub model: Option<PathBuf>,
    /// Also write the clean markers (.c3d or .trc): the solved markers under the input's
    /// labels, every frame, gaps filled (points the suit does not know are left out); the
    /// C3D residual of each point is the solve's distance from the captured position.
    #[arg(long, value_name = "FILE")]
    pub markers_out: Option<PathBuf>,
    /// Also write a JSON report: residuals (per frame, per marker, the frame ranges over 30
    /// mm), per-marker confidence, the estimated bone lengths and
    /// marker offsets, the markers the input lacked, the points it ignored and the points
    /// relabelled (a label on the point of a marker lost in that frame, given back to it and
    /// counted so; a warning names each).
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
    /// The suit the capture wears: a shipped suit's name, or a JSON file describing one's
    /// own (each label's segment, the joint it moves with; optionally its place and the
    /// cmu41 marker it stands for; see crates/mocap-synth/assets/markersets/suits.md).
    /// Default: the shipped suit that names most of the capture's labels.
    #[arg(long, value_name = "NAME|FILE")]
    pub markerset: Option<String>,
    #[command(flatten)]
    pub onto: super::retarget::OntoArgs,
    /// Turn off the temporal smoothing of the Holden baseline.
    #[arg(long)]
    pub no_smoothing: bool,
    /// Calibrate the body with each marker held where a real suit puts it from its joints
    /// (measured on a Vicon solve), rather than only kept within 35 mm of it as by default,
    /// the torso markers held from the hips and collars too: joints and bone lengths closer
    /// to a Vicon solve on real captures (CMU 135_02: 43.5 -> 38.8 mm), farther from the
    /// synthetic validation split's bodies (10.1 -> 15.4 mm), whose hips and collars sit
    /// otherwise. MoCap-Solver, on takes in its own suit (cmu41).
    #[arg(long)]
    pub anatomical_calibration: bool,
    /// Calibrate each left bone near its right twin's length and direction (a body is near
    /// symmetric): where the markers settle one side and not the other (a wrist bar sitting
    /// low on one hand), the other follows its twin. CMU 135_02's long bones come within 5%
    /// of its Vicon skeleton's (the left forearm from 11% short); off by default, as the
    /// synthetic validation bodies, as uneven as their sources, come out 0.1-0.2 mm worse
    /// (HDM05 against Vicon 14.9 -> 15.2 mm). MoCap-Solver, every suit.
    #[arg(long)]
    pub symmetric_bones: bool,
    #[command(flatten)]
    pub input_conventions: crate::InputConventions,
}

fn parse_solver(s: &str) -> Result<SolverKind, String> {
    s.parse()
}

pub fn run(args: &SolveArgs, quiet: bool) -> anyhow::Result<()> {
    if args.batch.out_dir.is_some() {
        return super::batch::run(args, quiet);
    }
    let [input, output] = args.paths.as_slice() else {
        bail!(
            "solve takes TAKE OUTPUT ({} paths given); to solve several takes, name a folder with --out-dir",
            args.paths.len()
        );
    };
    args.batch.check_single()?;
    if !Format::from_path(output).is_some_and(Format::is_animation_format) {
        bail!("{}: solve writes an animated skeleton: use .bvh, .fbx, .glb or .gltf", output.display());
    }
    for out in
        [Some(output), args.markers_out.as_ref(), args.report.as_ref(), args.picture.as_ref()].into_iter().flatten()
    {
        if out.exists() && same_file(input, out) {
            bail!("{}: refusing to overwrite the input", out.display());
        }
    }
    if let Some(m) = &args.markers_out
        && !Format::from_path(m).is_some_and(Format::is_marker_format)
    {
        bail!("{}: clean markers are written as .c3d or .trc", m.display());
    }
    let model = load_model(args)?;
    let say = |line: String| {
        if !quiet {
            eprintln!("{line}");
        }
    };
    solve_take(&model, input, output, args, PerTake::Written, quiet, &say).map(drop)
}

/// The model `--model` or `--solver` names, calibrating as `--anatomical-calibration` says
/// (and refusing calibration options for a model without a calibration).
pub fn load_model(args: &SolveArgs) -> anyhow::Result<Model> {
    let mut model = match &args.model {
        Some(dir) => Model::load(dir)?,
        None => Model::embedded(args.solver)?,
    };
    if args.anatomical_calibration {
        let Model::MocapSolver(solver) = &mut model else {
            bail!("--anatomical-calibration calibrates MoCap-Solver's body; the Holden baseline has none");
        };
        solver.card.refinement = solver.card.refinement.held_at_anchors();
    }
    if args.symmetric_bones && matches!(model, Model::Holden(_)) {
        bail!("--symmetric-bones calibrates MoCap-Solver's body; the Holden baseline has none");
    }
    Ok(model)
}

/// Whether a solve writes the per-take extras `args` names (--markers-out, --report,
/// --picture, --truth): a single solve does, a batch's takes do not (its --report is the
/// batch's).
#[derive(Clone, Copy, PartialEq, Eq)]
pub enum PerTake {
    Written,
    Left,
}

/// What a solve of one take came to, for a batch's summary.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Solved {
    /// The suit solved as.
    pub suit: String,
    pub frames: usize,
    pub frame_rate: f64,
    pub residual_median_m: f32,
    pub residual_p95_m: f32,
    pub share_of_frames_over: f32,
}

/// Solves `input` into `output` with the extra outputs `args` asks for, saying what it
/// did through `say` (warnings and the summary lines; the `--onto` table goes to stdout
/// unless `quiet`): the one path single solves and batches share, so a batch writes what
/// separate runs would, byte for byte.
pub fn solve_take(
    model: &Model,
    input: &Path,
    output: &Path,
    args: &SolveArgs,
    extras: PerTake,
    quiet: bool,
    say: &dyn Fn(String),
) -> anyhow::Result<Solved> {
    fn wanted(path: &Option<PathBuf>, extras: PerTake) -> Option<&PathBuf> {
        path.as_ref().filter(|_| extras == PerTake::Written)
    }
    let (markers_out, report_path, picture, truth) = (
        wanted(&args.markers_out, extras),
        wanted(&args.report, extras),
        wanted(&args.picture, extras),
        wanted(&args.truth, extras),
    );
    let options = ReadOptions { unit: args.input_conventions.units, up: args.input_conventions.up };
    let file = mocap_formats::read_markers(input, &options).map_err(|e| super::with_path(e, input))?;
    for w in file.warnings.iter() {
        say(format!("mocap: warning: {}: {w}", input.display()));
    }
    let suit = args.markerset.as_deref().map(mocap_solver::io::read_suit).transpose()?;
    // The take goes into the solve and comes back as solved (turned upright, rescaled, where
    // the body overruled the file): an hour-long take is never copied whole.
    let (solved, as_solved) = model
        .solve_capture_owned(
            file.take,
            &SolveOptions { smoothing: !args.no_smoothing, suit, symmetric_bones: args.symmetric_bones },
        )
        .with_context(|| format!("{}: cannot solve", input.display()))?;
    for warning in solved.warnings() {
        say(format!("mocap: warning: {}: {warning}", input.display()));
    }
    let residuals = solved.residuals(&as_solved)?;
    let input_take = as_solved.take();
    // Clean markers are as large as the capture: made only when asked for.
    let clean =
        (markers_out.is_some() || report_path.is_some()).then(|| solved.clean_markers(&as_solved)).transpose()?;
    // The animation written: the solve itself, or carried onto the animator's character.
    let character = match &args.onto.character {
        Some(path) => {
            super::retarget::check_output(output, &[path])?;
            let (skeleton, out) =
                super::retarget::onto(&solved.skeleton, &solved.motion, &args.onto, Default::default(), quiet)?;
            Some((skeleton, out.motion))
        }
        None => None,
    };
    let (skeleton, motion) = character.as_ref().map_or((&solved.skeleton, &solved.motion), |(s, m)| (s, m));
    let write = |path: &Path, clean: &MarkerTake| {
        mocap_formats::write_solve(skeleton, motion, Some(input_take), clean, path, &WriteOptions::default())
            .with_context(|| format!("{}: cannot write", path.display()))
    };
    // The output is an animation format (checked above): it never holds clean markers.
    write(output, input_take)?;
    if let (Some(path), Some(clean)) = (markers_out, &clean) {
        write(path, &clean.take)?;
    }
    if let (Some(path), Some(clean)) = (report_path, &clean) {
        let json =
            serde_json::to_string_pretty(&report(input, &solved, clean, &residuals)).expect("a report serialises");
        mocap_formats::write_atomically(path, |out| {
            use std::io::Write;
            out.write_all(json.as_bytes()).map_err(mocap_formats::Error::from)
        })
        .with_context(|| format!("{}: cannot write", path.display()))?;
    }
    say(format!(
        "solved {} frames at {} Hz with {} into {}; {}",
        solved.motion.frame_count(),
        solved.motion.frame_rate,
        solved.solver.name(),
        output.display(),
        solved.suit.summary()
    ));
    let kind = if residuals.frames_over(FLAG_RESIDUAL).is_empty() { "" } else { "mocap: warning: " };
    say(format!("{kind}{}: {}", input.display(), residuals.summary()));
    if let Some(path) = picture {
        crate::plot::solve_picture(path, input_take, &solved.skeleton, &solved.motion, &input.display().to_string())?;
    }
    if let Some(truth) = truth {
        let (truth_skeleton, truth_motion) = match &args.truth_skeleton {
            Some(asf) => mocap_formats::read_amc(truth, asf, &options).map(|f| (f.skeleton, f.motion)),
            None => mocap_formats::read_skeletal(truth, &options).map(|f| (f.skeleton, f.motion)),
        }
        .map_err(|e| super::with_path(e, truth))?;
        let e = solved
            .error_against(&as_solved, &truth_skeleton, &truth_motion)
            .with_context(|| format!("{}: cannot be compared with the solve", truth.display()))?;
        println!(
            "JPE {:.1} mm against {} ({} joints, {} frames); {:.1} mm after one rigid alignment",
            e.jpe_mm,
            truth.display(),
            e.joints,
            e.frames,
            e.aligned_mm
        );
        let joints: Vec<String> = e.per_joint_mm.iter().map(|(name, mm)| format!("{name} {mm:.0}")).collect();
        println!("per joint, aligned (mm): {}", joints.join(", "));
        let bones: Vec<String> = e
            .bone_lengths_m
            .iter()
            .map(|(name, ours, theirs)| format!("{name} {:.0}/{:.0}", 1000.0 * ours, 1000.0 * theirs))
            .collect();
        println!("bone lengths, solve/truth (mm): {}", bones.join(", "));
        if let Some((solve, truth)) = e.marker_spread_mm {
            println!(
                "markers in the segments carrying them, mean wander (mm): solve {solve:.1}, truth {truth:.1} \
                 (a truth above skin motion, a few mm, does not follow the markers itself)"
            );
        }
    }
    Ok(Solved {
        suit: solved.suit.name.clone(),
        frames: solved.motion.frame_count(),
        frame_rate: solved.motion.frame_rate,
        residual_median_m: residuals.median,
        residual_p95_m: residuals.p95,
        share_of_frames_over: residuals.share_over(FLAG_RESIDUAL),
    })
}

/// What `--report` writes.
fn report(input: &Path, solved: &SolvedCapture, clean: &CleanMarkers, residuals: &Residuals) -> serde_json::Value {
    let confidence = clean.mean_confidence();
    let labels = &clean.take.labels;
    let joint_names: Vec<&str> = solved.skeleton.joints.iter().map(|j| j.name.as_str()).collect();
    serde_json::json!({
        "input": input.display().to_string(),
        "solver": solved.solver.name(),
        "frames": solved.motion.frame_count(),
        "frame_rate": solved.motion.frame_rate,
        "suit": solved.suit,
        "missing_markers": solved.missing,
        "ignored_points": solved.ignored,
        "relabelled": solved.relabels,
        "markers": solved.markers.iter().zip(&solved.columns).enumerate().filter_map(|(k, (name, column))| {
            let column = clean.columns.binary_search(&(*column)?).ok()?;
            Some(serde_json::json!({
                "name": name,
                "label": labels[column],
                "mean_confidence": confidence[column],
                "influences": solved.configuration[k].iter().map(|i| serde_json::json!({
                    "joint": joint_names.get(i.joint),
                    "weight": i.weight,
                    "offset_m": i.offset.to_array(),
                })).collect::<Vec<_>>(),
            }))
        }).collect::<Vec<_>>(),
        "bone_lengths_m": solved.bone_lengths().into_iter()
            .map(|(name, length)| (name, serde_json::json!(length)))
            .collect::<serde_json::Map<String, serde_json::Value>>(),
        "residual_m": {
            "median": residuals.median,
            "p95": residuals.p95,
            "per_marker_median": residuals.per_marker_median.iter()
                .map(|(name, r)| (name.clone(), serde_json::json!(r)))
                .collect::<serde_json::Map<String, serde_json::Value>>(),
            "flag_threshold": FLAG_RESIDUAL,
            "share_of_frames_over": residuals.share_over(FLAG_RESIDUAL),
            "frames_over": residuals.frames_over(FLAG_RESIDUAL).iter()
                .map(|&(first, last)| serde_json::json!({ "first": first, "last": last }))
                .collect::<Vec<_>>(),
            "per_frame": &residuals.per_frame,
            "far_threshold": mocap_solver::capture::FAR_RESIDUAL,
            "per_frame_without_far_markers": &residuals.per_frame_near,
            "far_markers_frames": residuals.far_markers.iter()
                .map(|(name, frames)| (name.clone(), serde_json::json!(frames)))
                .collect::<serde_json::Map<String, serde_json::Value>>(),
            "frames_over_only_by_far_markers": residuals.frames_only_by_far_markers(FLAG_RESIDUAL),
        },
        "confidence": {
            "labels": labels,
            "per_frame": clean.confidence.chunks(labels.len().max(1)).collect::<Vec<_>>(),
        },
    })
}

fn same_file(a: &Path, b: &Path) -> bool {
    matches!((a.canonicalize(), b.canonicalize()), (Ok(x), Ok(y)) if x == y)
}
