//! glTF 2.0. PLACEHOLDER: being written.

use crate::{Error, Format, ReadOptions, Scene, SkeletalFile, WriteOptions};
use std::io::Write;

/// Reads the skeleton and first animation of a glTF or GLB file.
pub fn read_bytes(_bytes: &[u8], _options: &ReadOptions) -> Result<SkeletalFile, Error> {
    Err(Error::Unsupported { format: Format::Gltf, reason: "not yet written".into() })
}

/// Writes a scene as glTF (`binary = false`, buffers embedded) or GLB.
pub fn write(_scene: &Scene, _binary: bool, _out: &mut impl Write, _options: &WriteOptions) -> Result<(), Error> {
    Err(Error::Unsupported { format: Format::Gltf, reason: "not yet written".into() })
}
