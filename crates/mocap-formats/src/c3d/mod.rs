//! C3D files. PLACEHOLDER: being written.

use crate::{Error, MarkerFile, ReadOptions, WriteOptions};
use mocap_core::MarkerTake;
use std::io::Write;

/// How a C3D writer stores point and analog values.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Storage {
    /// 32-bit IEEE floats (exact, twice the size).
    #[default]
    Float,
    /// 16-bit integers times `POINT:SCALE`.
    Int16,
}

/// Reads a C3D file from its bytes.
pub fn read_bytes(_bytes: &[u8], _options: &ReadOptions) -> Result<MarkerFile, Error> {
    Err(Error::Unsupported { format: crate::Format::C3d, reason: "not yet written".into() })
}

/// Writes a take as C3D.
pub fn write(_take: &MarkerTake, _out: &mut impl Write, _options: &WriteOptions) -> Result<(), Error> {
    Err(Error::Unsupported { format: crate::Format::C3d, reason: "not yet written".into() })
}
