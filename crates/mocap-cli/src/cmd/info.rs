//! `mocap info`: what is in a file.

use super::{load, print_warnings, warnings};
use crate::{InfoArgs, output};
use mocap_formats::{Contents, ReadOptions};

pub fn run(args: &InfoArgs, quiet: bool) -> anyhow::Result<()> {
    let options = ReadOptions { unit: args.input.units, up: args.input.up };
    let (format, contents) = load(&args.file, args.skeleton.as_deref(), &options)?;
    print_warnings(&args.file, warnings(&contents), quiet);
    let mut summary = output::Summary::new(format, &contents);
    if args.parameters
        && let Contents::Markers(m) = &contents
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
