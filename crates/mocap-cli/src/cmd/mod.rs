//! One module per subcommand, each a short call into the library.

pub mod convert;
pub mod info;

use mocap_formats::{Error, Format, Warnings};
use std::path::Path;

/// What a subcommand read: markers or a skeleton with its motion.
pub enum Loaded {
    Markers(mocap_formats::MarkerFile),
    Skeletal(mocap_formats::SkeletalFile),
}

/// Reads any supported file, naming the file in the error.
pub fn load(path: &Path, skeleton: Option<&Path>, options: &mocap_formats::ReadOptions) -> anyhow::Result<(Format, Loaded)> {
    let format = Format::from_path(path).ok_or_else(|| {
        anyhow::anyhow!("{}: unknown file extension (expected .c3d, .trc, .bvh, .bvh.gz, .asf or .amc)", path.display())
    })?;
    let loaded = match format {
        Format::C3d | Format::Trc => mocap_formats::read_markers(path, options).map(Loaded::Markers),
        Format::Amc => match skeleton {
            Some(asf) => mocap_formats::read_amc(path, asf, options).map(Loaded::Skeletal),
            None => anyhow::bail!("{}: an AMC motion needs its skeleton: add --skeleton FILE.asf", path.display()),
        },
        _ => mocap_formats::read_skeletal(path, options).map(Loaded::Skeletal),
    };
    Ok((format, loaded.map_err(|e| with_path(e, path))?))
}

/// Prefixes the file name unless the error already names it.
pub fn with_path(e: Error, path: &Path) -> anyhow::Error {
    match e {
        Error::Io { path: Some(_), .. } => anyhow::Error::new(e),
        e => anyhow::anyhow!("{}: {e}", path.display()),
    }
}

pub fn print_warnings(path: &Path, warnings: &Warnings, quiet: bool) {
    if quiet {
        return;
    }
    for w in warnings.iter() {
        eprintln!("mocap: warning: {}: {w}", path.display());
    }
}
