//! TRC marker files (OpenSim / Motion Analysis). PLACEHOLDER: being written.

use crate::{Error, MarkerFile, ReadOptions, WriteOptions};
use mocap_core::MarkerTake;
use std::io::Write;

/// Reads a TRC file from its bytes.
pub fn read_bytes(_bytes: &[u8], _options: &ReadOptions) -> Result<MarkerFile, Error> {
    Err(Error::Unsupported { format: crate::Format::Trc, reason: "not yet written".into() })
}

/// Writes a take as TRC.
pub fn write(_take: &MarkerTake, _out: &mut impl Write, _options: &WriteOptions) -> Result<(), Error> {
    Err(Error::Unsupported { format: crate::Format::Trc, reason: "not yet written".into() })
}
