//! `mocap solve`: a labelled marker capture (C3D, TRC) solved into a skeleton animation
//! (mocap_solver::baseline::HoldenModel::solve_markers), written as BVH, FBX or glTF/GLB.

use super::print_warnings;
use anyhow::{Context, bail};
use clap::Args;
use mocap_formats::{Format, ReadOptions, Scene, WriteOptions};
use mocap_solver::baseline::HoldenModel;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct SolveArgs {
    /// The capture: a .c3d or .trc file whose labels name the model's markers (CMU 41-marker
    /// set: LFHD RFHD ... RTOE; a `Subject:` prefix is ignored).
    pub input: PathBuf,
    /// The animation to write: .bvh, .fbx, .glb or .gltf (FBX and glTF also carry the
    /// input markers, to compare in a DCC).
    pub output: PathBuf,
    /// Model folder (`mocap train --out`); default: the model shipped in the binary.
    #[arg(long, value_name = "DIR")]
    pub model: Option<PathBuf>,
    /// Turn off the temporal smoothing of the solve.
    #[arg(long)]
    pub no_smoothing: bool,
    #[command(flatten)]
    pub input_conventions: crate::InputConventions,
}

pub fn run(args: &SolveArgs, quiet: bool) -> anyhow::Result<()> {
    let format = Format::from_path(&args.output);
    if !matches!(format, Some(Format::Bvh | Format::Fbx | Format::Glb | Format::Gltf)) {
        bail!("{}: solve writes an animated skeleton: use .bvh, .fbx, .glb or .gltf", args.output.display());
    }
    if args.output.exists() && same_file(&args.input, &args.output) {
        bail!("{}: refusing to overwrite the input", args.output.display());
    }
    let options = ReadOptions { unit: args.input_conventions.units, up: args.input_conventions.up };
    let file = mocap_formats::read_markers(&args.input, &options).map_err(|e| super::with_path(e, &args.input))?;
    print_warnings(&args.input, &file.warnings, quiet);
    let model = match &args.model {
        Some(dir) => HoldenModel::load(dir)?,
        None => HoldenModel::embedded()?,
    };
    let smoothing = if args.no_smoothing { None } else { model.card.smoothing };
    let solved = model
        .solve_markers(&file.take, smoothing)
        .with_context(|| format!("{}: cannot solve", args.input.display()))?;
    if !quiet && !solved.missing.is_empty() {
        eprintln!(
            "mocap: warning: {}: no {} in the capture (solved as occluded)",
            args.input.display(),
            solved.missing.join(", ")
        );
    }
    let markers = (format != Some(Format::Bvh)).then_some(&file.take);
    let scene = Scene { skeleton: Some((&solved.skeleton, &solved.motion)), markers };
    mocap_formats::write(&scene, &args.output, &WriteOptions::default())
        .with_context(|| format!("{}: cannot write", args.output.display()))?;
    if !quiet {
        eprintln!(
            "solved {} frames at {} Hz ({} of {} markers matched) into {}",
            solved.motion.frame_count(),
            solved.motion.frame_rate,
            solved.matched.len(),
            model.card.marker_names.len(),
            args.output.display()
        );
    }
    Ok(())
}

fn same_file(a: &std::path::Path, b: &std::path::Path) -> bool {
    matches!((a.canonicalize(), b.canonicalize()), (Ok(x), Ok(y)) if x == y)
}
