//! C3D files: the biomechanics and optical-capture standard (c3d.org), read and
//! written by hand because no crate does both correctly (see the workspace notes).
//!
//! The reader takes all three processor formats (Intel, DEC, MIPS/SGI), integer and
//! float storage, analog channels with their scaling (signed and unsigned), continued
//! label lists (`LABELS2`...), header and `EVENT`-group events, and frame counts beyond
//! 65535 (`TRIAL:ACTUAL_*_FIELD`). Where header and parameters disagree it believes the
//! parameters and warns. Every parameter group is kept in the take, so a file read and
//! written again keeps what it had.
//!
//! The writer produces Intel files, float by default or int16 on request.

mod header;
mod params;
mod processor;
mod reader;
mod writer;

pub use processor::Processor;
pub use reader::read_bytes;
pub(crate) use reader::read_file_bytes;
pub use writer::write;

/// How a C3D writer stores point and analog values.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Storage {
    /// 32-bit IEEE floats: exact, twice the size of int16.
    #[default]
    Float,
    /// 16-bit integers times `POINT:SCALE`: about 0.03 mm resolution over +-1 m.
    Int16,
}
