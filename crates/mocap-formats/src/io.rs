//! File plumbing beside the format dispatch: reading a file's bytes (mapped when large),
//! writing a file atomically, and writing bytes with this crate's errors.

use crate::Error;
use std::io::Write;
use std::path::Path;

/// A file's contents: memory-mapped when large (mocap takes reach gigabytes, and copying
/// them costs as much as decoding), read into memory when small.
pub(crate) enum FileBytes {
    Mapped(memmap2::Mmap),
    Read(Vec<u8>),
}

impl FileBytes {
    pub(crate) fn open(path: &Path) -> Result<FileBytes, Error> {
        let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
        let len = file.metadata().map_err(|e| Error::io(path, e))?.len();
        if len >= 1 << 20 {
            // SAFETY: the map is read-only and dropped before this call returns; a file
            // truncated meanwhile by another process would fault, as with any mmap reader
            // (ripgrep makes the same trade).
            // Not populated up front: a reader that hands back what it has decoded
            // (`done_with`) then never holds the whole file. Read ahead, as it reads in order.
            if let Ok(map) = unsafe { memmap2::MmapOptions::new().map(&file) } {
                #[cfg(unix)]
                let _ = map.advise(memmap2::Advice::Sequential);
                return Ok(FileBytes::Mapped(map));
            }
        }
        let mut bytes = Vec::with_capacity(len as usize);
        std::io::Read::read_to_end(&mut &file, &mut bytes).map_err(|e| Error::io(path, e))?;
        Ok(FileBytes::Read(bytes))
    }
}

impl FileBytes {
    /// Hands back the pages of `range`, which the reader is done with, so that a mapped
    /// hour-long take is not held twice, as the file and as decoded. Touched again, they are
    /// read again from the file.
    pub(crate) fn done_with(&self, range: std::ops::Range<usize>) {
        #[cfg(unix)]
        if let FileBytes::Mapped(map) = self {
            // SAFETY: the map is a read-only file mapping: pages dropped from it (MADV_DONTNEED)
            // are read from the file again if touched, so no byte changes. Failing leaves them.
            let _ = unsafe { map.unchecked_advise_range(memmap2::UncheckedAdvice::DontNeed, range.start, range.len()) };
        }
        #[cfg(not(unix))]
        let _ = range;
    }
}

impl std::ops::Deref for FileBytes {
    type Target = [u8];
    fn deref(&self) -> &[u8] {
        match self {
            FileBytes::Mapped(m) => m,
            FileBytes::Read(v) => v,
        }
    }
}

/// Runs `write` into a temporary file next to `path`, then renames it to `path`.
pub fn write_atomically<T>(
    path: &Path,
    write: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> Result<T, Error>,
) -> Result<T, Error> {
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .ok_or_else(|| Error::io(path, std::io::Error::new(std::io::ErrorKind::InvalidInput, "not a file path")))?;
    let tmp = dir.join(format!(".{}.{}.tmp", name.to_string_lossy(), std::process::id()));
    // Errors name `path`, what the caller asked for, never the hidden temporary file.
    let result = (|| {
        let file = std::fs::File::create(&tmp).map_err(|e| Error::io(path, e))?;
        let mut out = std::io::BufWriter::with_capacity(1 << 20, file);
        let value = write(&mut out)?;
        let file = out.into_inner().map_err(|e| Error::io(path, e.into_error()))?;
        file.sync_all().map_err(|e| Error::io(path, e))?;
        std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))?;
        Ok(value)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Writes all of `bytes`, mapping failures to [`Error::Io`].
pub(crate) fn put(out: &mut impl Write, bytes: &[u8]) -> Result<(), Error> {
    out.write_all(bytes).map_err(Error::from)
}
