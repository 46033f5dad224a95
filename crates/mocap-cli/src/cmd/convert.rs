//! `mocap convert`: between formats, chosen by extension.

use super::{Loaded, load, print_warnings, with_path};
use crate::ConvertArgs;
use anyhow::{Context, bail};
use mocap_formats::{Format, ReadOptions, WriteOptions, c3d::Storage};

pub fn run(args: &ConvertArgs, quiet: bool) -> anyhow::Result<()> {
    refuse_to_overwrite_input(args)?;
    let out_format = Format::from_path(&args.output).with_context(|| {
        format!("{}: unknown output extension (expected .c3d, .trc or .bvh)", args.output.display())
    })?;
    let read = ReadOptions { unit: args.input_conventions.units, up: args.input_conventions.up };
    let write = WriteOptions {
        unit: args.to_units,
        up: args.to_up,
        c3d_storage: if args.int16 { Storage::Int16 } else { Storage::Float },
    };
    let (in_format, loaded) = load(&args.input, args.skeleton.as_deref(), &read)?;
    match loaded {
        Loaded::Markers(file) => {
            print_warnings(&args.input, &file.warnings, quiet);
            if !matches!(out_format, Format::C3d | Format::Trc) {
                bail!("{}: cannot write the markers of a {in_format} file as {out_format}: use .c3d or .trc", args.output.display());
            }
            mocap_formats::write_markers(&file.take, &args.output, &write).map_err(|e| with_path(e, &args.output))
        }
        Loaded::Skeletal(file) => {
            print_warnings(&args.input, &file.warnings, quiet);
            if out_format != Format::Bvh {
                bail!("{}: cannot write a {in_format} skeleton as {out_format}: use .bvh", args.output.display());
            }
            mocap_formats::write_skeletal(&file.skeleton, &file.motion, &args.output, &write)
                .map_err(|e| with_path(e, &args.output))
        }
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
