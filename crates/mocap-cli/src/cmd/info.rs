//! `mocap info`: what is in a file.

use super::{Loaded, load, print_warnings};
use crate::{InfoArgs, output};
use mocap_formats::ReadOptions;

pub fn run(args: &InfoArgs, quiet: bool) -> anyhow::Result<()> {
    let options = ReadOptions { unit: args.input.units, up: args.input.up };
    let (format, loaded) = load(&args.file, args.skeleton.as_deref(), &options)?;
    let warnings = match &loaded {
        Loaded::Markers(m) => &m.warnings,
        Loaded::Skeletal(s) => &s.warnings,
    };
    print_warnings(&args.file, warnings, quiet);
    let mut summary = output::Summary::new(format, &loaded);
    if args.parameters
        && let Loaded::Markers(m) = &loaded
    {
        summary.parameters = Some(output::parameter_listing(&m.take.parameters));
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        print!("{}", summary.human());
    }
    Ok(())
}
