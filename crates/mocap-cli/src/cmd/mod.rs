//! One module per subcommand, each a short call into the library.

pub mod batch;
pub mod convert;
pub mod eval;
pub mod info;
pub mod retarget;
pub mod solve;
pub mod synth;
pub mod train;

use anyhow::bail;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use mocap_formats::{Contents, Error, Format, ReadOptions, Warnings};
use std::path::Path;

/// Reads any supported file (an AMC with its `--skeleton`), naming the file in errors.
pub fn load(path: &Path, skeleton: Option<&Path>, options: &ReadOptions) -> anyhow::Result<(Format, Contents)> {
    if path.is_dir() {
        bail!("{}: is a directory; give a file in it", path.display());
    }
    let Some(format) = Format::from_path(path) else {
        bail!("{}: unknown file extension (expected one of {})", path.display(), mocap_formats::EXTENSIONS);
    };
    let contents = match (format, skeleton) {
        (Format::Amc, Some(asf)) => mocap_formats::read_amc(path, asf, options).map(Contents::Skeletal),
        (Format::Amc, None) => bail!("{}: an AMC motion needs its skeleton: add --skeleton FILE.asf", path.display()),
        _ => mocap_formats::read(path, options),
    };
    Ok((format, contents.map_err(|e| with_path(e, path))?))
}

/// Prefixes the file name unless the error already names it. An I/O error's message
/// already holds the OS error, so it is kept as one message, not as a chain that
/// `{:#}` would print twice.
pub fn with_path(e: Error, path: &Path) -> anyhow::Error {
    match e {
        Error::Io { path: Some(_), .. } => anyhow::anyhow!("{e}"),
        e => anyhow::anyhow!("{}: {e}", path.display()),
    }
}

pub fn warnings(contents: &Contents) -> &Warnings {
    match contents {
        Contents::Markers(m) => &m.warnings,
        Contents::Skeletal(s) => &s.warnings,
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

/// A progress bar on stderr (hidden with `--quiet`, and by indicatif when stderr is not a
/// terminal) counting `what`.
pub fn progress_bar(len: u64, what: &str, quiet: bool) -> ProgressBar {
    let target = if quiet { ProgressDrawTarget::hidden() } else { ProgressDrawTarget::stderr() };
    let bar = ProgressBar::with_draw_target(Some(len), target);
    let template = format!("{{msg:>10}} [{{bar:40}}] {{human_pos}}/{{human_len}} {what} ({{per_sec}}, {{eta}} left)");
    bar.set_style(ProgressStyle::with_template(&template).expect("a valid template").progress_chars("=> "));
    bar
}
