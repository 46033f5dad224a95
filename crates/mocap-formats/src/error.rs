//! Errors and warnings of the format readers and writers.

use std::fmt;
use std::path::PathBuf;

use crate::Format;

/// Why a file could not be read or written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The operating system failed to read or write.
    #[error("{}{source}", path.as_ref().map(|p| format!("{}: ", p.display())).unwrap_or_default())]
    Io {
        /// The file, when known.
        path: Option<PathBuf>,
        /// What the OS said.
        source: std::io::Error,
    },
    /// The bytes are not a valid file of the format.
    #[error("{format}: {}{reason}", offset.map(|o| format!("at byte {o}: ")).unwrap_or_default())]
    Parse {
        /// The format being read.
        format: Format,
        /// Byte offset where the problem is, when one place is to blame.
        offset: Option<u64>,
        /// What is wrong.
        reason: String,
    },
    /// A valid file uses something this toolkit does not handle, or a conversion
    /// makes no sense (markers into a format without markers).
    #[error("{format}: unsupported: {reason}")]
    Unsupported {
        /// The format concerned.
        format: Format,
        /// What is not supported.
        reason: String,
    },
    /// The data is too large for the format (C3D counts are 16-bit).
    #[error("{format}: too large: {reason}")]
    Limit {
        /// The format concerned.
        format: Format,
        /// Which limit was hit.
        reason: String,
    },
}

impl Error {
    pub(crate) fn parse(format: Format, offset: impl Into<Option<u64>>, reason: impl Into<String>) -> Error {
        Error::Parse { format, offset: offset.into(), reason: reason.into() }
    }

    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Error {
        Error::Io { path: Some(path.into()), source }
    }
}

impl From<std::io::Error> for Error {
    fn from(source: std::io::Error) -> Error {
        Error::Io { path: None, source }
    }
}

/// Something odd in a file that the reader recovered from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Warning {
    /// Byte offset the warning is about, when one place is to blame.
    pub offset: Option<u64>,
    /// What was odd and what the reader did about it.
    pub message: String,
}

impl fmt::Display for Warning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.offset {
            Some(o) => write!(f, "at byte {o}: {}", self.message),
            None => f.write_str(&self.message),
        }
    }
}

/// The warnings of one read, in the order they arose.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Warnings(pub Vec<Warning>);

impl Warnings {
    pub(crate) fn push(&mut self, offset: impl Into<Option<u64>>, message: impl Into<String>) {
        self.0.push(Warning { offset: offset.into(), message: message.into() });
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// Iterates over the warnings.
    pub fn iter(&self) -> std::slice::Iter<'_, Warning> {
        self.0.iter()
    }
}
