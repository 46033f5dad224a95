//! `mocap convert`: between formats, chosen by extension.

use super::{load, print_warnings, warnings, with_path};
use crate::ConvertArgs;
use anyhow::{Context, bail};
use mocap_core::MarkerTake;
use mocap_formats::{Contents, Format, ReadOptions, Scene, WriteOptions, c3d::Storage};
use std::borrow::Cow;

pub fn run(args: &ConvertArgs, quiet: bool) -> anyhow::Result<()> {
    refuse_to_overwrite_input(args)?;
    let out_format = Format::from_path(&args.output).with_context(|| {
        format!("{}: unknown output extension (expected one of {})", args.output.display(), mocap_formats::EXTENSIONS)
    })?;
    if let Some(fps) = args.fps
        && !(fps.is_finite() && fps > 0.0)
    {
        bail!("--fps must be a positive number of frames per second, not {fps}");
    }
    let read = ReadOptions { unit: args.input_conventions.units, up: args.input_conventions.up };
    let write = WriteOptions {
        unit: args.to_units,
        up: args.to_up,
        c3d_storage: if args.int16 { Storage::Int16 } else { Storage::Float },
    };
    let (in_format, contents) = load(&args.input, args.skeleton.as_deref(), &read)?;
    print_warnings(&args.input, warnings(&contents), quiet);
    let (skeleton, motion, markers) = match &contents {
        Contents::Markers(m) => (None, None, Some(resampled_take(&m.take, args.fps))),
        Contents::Skeletal(s) => {
            let motion = match args.fps {
                Some(fps) if s.motion.frame_rate > 0.0 && fps != s.motion.frame_rate => {
                    Cow::Owned(s.motion.resampled(fps))
                }
                _ => Cow::Borrowed(&s.motion),
            };
            (Some(&s.skeleton), Some(motion), s.markers.as_ref().map(|t| resampled_take(t, args.fps)))
        }
    };
    let scene = Scene { skeleton: skeleton.zip(motion.as_deref()), markers: markers.as_deref() };
    if out_format.is_marker_format() && scene.markers.is_none() {
        bail!(
            "{}: a {in_format} skeleton has no markers to write as {out_format}: write .bvh, .glb, .gltf or .fbx",
            args.output.display()
        );
    }
    if out_format == Format::Bvh && scene.skeleton.is_none() {
        bail!(
            "{}: a {in_format} file has no skeleton to write as BVH: write .c3d, .trc, .glb, .gltf or .fbx",
            args.output.display()
        );
    }
    let written =
        mocap_formats::write_with_warnings(&scene, &args.output, &write).map_err(|e| with_path(e, &args.output))?;
    print_warnings(&args.output, &written, quiet);
    Ok(())
}

/// The take at `fps`, borrowed when it is already at that rate: a take can be gigabytes,
/// and a copy costs as much as the whole conversion.
fn resampled_take(take: &MarkerTake, fps: Option<f64>) -> Cow<'_, MarkerTake> {
    match fps {
        Some(fps) if take.frame_rate > 0.0 && fps != take.frame_rate => Cow::Owned(take.resampled(fps)),
        _ => Cow::Borrowed(take),
    }
}

/// Never overwrite what we read: compare canonical paths (the output may not exist yet).
fn refuse_to_overwrite_input(args: &ConvertArgs) -> anyhow::Result<()> {
    let input = std::fs::canonicalize(&args.input).with_context(|| format!("{}: cannot open", args.input.display()))?;
    let inputs = std::iter::once(input).chain(args.skeleton.iter().filter_map(|s| std::fs::canonicalize(s).ok()));
    if let Ok(output) = std::fs::canonicalize(&args.output) {
        for i in inputs {
            if i == output {
                bail!("{}: refusing to overwrite an input file; choose another output", args.output.display());
            }
        }
    }
    Ok(())
}
