//! FBX. PLACEHOLDER: being written.

use crate::{Error, Format, ReadOptions, Scene, SkeletalFile, WriteOptions};
use std::io::Write;

/// Reads the skeleton, first animation stack and marker nulls of an FBX file.
pub fn read_bytes(_bytes: &[u8], _options: &ReadOptions) -> Result<SkeletalFile, Error> {
    Err(Error::Unsupported { format: Format::Fbx, reason: "not yet written".into() })
}

/// Writes a scene as binary FBX 7.4.
pub fn write(_scene: &Scene, _out: &mut impl Write, _options: &WriteOptions) -> Result<(), Error> {
    Err(Error::Unsupported { format: Format::Fbx, reason: "not yet written".into() })
}
