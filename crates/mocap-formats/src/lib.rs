/*!
Readers and writers for motion-capture files, one module per format, all over the
`mocap-core` data model: a reader converts the file's units and axes into metres, Z up,
and a writer converts back out.

| format | module | reads | writes |
|---|---|---|---|
| C3D (Intel, DEC, MIPS; int and float) | [`c3d`] | markers, analog, events, every parameter | Intel float or int16 |
| TRC (OpenSim / Motion Analysis) | [`trc`] | markers | markers |
| BVH (plain or gzip) | [`bvh`] | skeleton, motion | skeleton, motion |
| Acclaim ASF/AMC (plain or gzip) | [`amc`] | skeleton, motion | - |
| glTF 2.0 (`.gltf`, `.glb`) | [`gltf`] | skeleton, motion | skeleton, motion, marker nodes |
| FBX (binary and ASCII 6100-7700; feature `fbx`) | [`fbx`] | skeleton, motion, marker nulls | binary 7.4 skeleton, motion, marker nulls |

Readers never panic on hostile input: every count is checked against the bytes present
before anything is allocated from it. Recoverable oddities (a header that disagrees with
the parameters, a truncated last frame) become [`Warning`]s; the rest are [`Error`]s
that say what is wrong and at which byte.

# Example
```
use mocap_formats::{c3d, ReadOptions, WriteOptions};
use mocap_core::{MarkerTake, Vec3};

let mut take = MarkerTake::new(100.0, vec!["LFWT".into()], 2);
take.set_position(1, 0, Vec3::new(0.5, 0.25, 1.0));
let mut bytes = Vec::new();
c3d::write(&take, &mut bytes, &WriteOptions::default()).unwrap();
let back = c3d::read_bytes(&bytes, &ReadOptions::default()).unwrap();
assert_eq!(back.take.position(0, 0), None);
assert!((back.take.position(1, 0).unwrap() - Vec3::new(0.5, 0.25, 1.0)).length() < 1e-6);
```
*/
#![deny(missing_docs)]

pub mod amc;
pub mod bvh;
pub mod c3d;
mod error;
#[cfg(feature = "fbx")]
pub mod fbx;
pub mod gltf;
mod io;
mod text;
pub mod trc;

pub use error::{Error, Warning, Warnings};
pub use io::write_atomically;
pub(crate) use io::{FileBytes, put};

use mocap_core::{Conventions, LengthUnit, MarkerTake, Motion, Skeleton, UpAxis};
use std::fmt;
use std::path::Path;

/// A file format this crate knows.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Format {
    /// C3D binary marker/analog files.
    C3d,
    /// TRC marker text files.
    Trc,
    /// BVH skeletal animation (plain or gzip-compressed).
    Bvh,
    /// Acclaim ASF skeleton.
    Asf,
    /// Acclaim AMC motion (needs its ASF skeleton).
    Amc,
    /// glTF 2.0 JSON with embedded buffers.
    Gltf,
    /// glTF 2.0 binary container.
    Glb,
    /// Autodesk FBX.
    Fbx,
}

impl Format {
    /// The format a path's extension names (case-insensitive), if any.
    pub fn from_path(path: &Path) -> Option<Format> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "c3d" => Some(Format::C3d),
            "trc" => Some(Format::Trc),
            "bvh" => Some(Format::Bvh),
            "asf" => Some(Format::Asf),
            "amc" => Some(Format::Amc),
            "gltf" => Some(Format::Gltf),
            "glb" => Some(Format::Glb),
            "fbx" => Some(Format::Fbx),
            // `take.bvh.gz`: the format is the extension before `.gz`.
            "gz" => Format::from_path(Path::new(path.file_stem()?)),
            _ => None,
        }
    }

    /// The lower-case name used in messages and JSON (`c3d`).
    pub fn name(self) -> &'static str {
        match self {
            Format::C3d => "c3d",
            Format::Trc => "trc",
            Format::Bvh => "bvh",
            Format::Asf => "asf",
            Format::Amc => "amc",
            Format::Gltf => "gltf",
            Format::Glb => "glb",
            Format::Fbx => "fbx",
        }
    }

    /// Whether files of this format hold labelled marker trajectories only.
    pub fn is_marker_format(self) -> bool {
        matches!(self, Format::C3d | Format::Trc)
    }

    /// Whether this format is written with an animated skeleton (what a solve becomes).
    pub fn is_animation_format(self) -> bool {
        matches!(self, Format::Bvh | Format::Fbx | Format::Glb | Format::Gltf)
    }
}

/// The extensions [`Format::from_path`] knows, for messages.
pub const EXTENSIONS: &str = ".c3d, .trc, .bvh, .bvh.gz, .asf, .amc, .amc.gz, .gltf, .glb, .fbx";

impl fmt::Display for Format {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// How to read a file: overrides for what the file declares.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ReadOptions {
    /// Treat stored coordinates as this unit, whatever the file says.
    pub unit: Option<LengthUnit>,
    /// Treat this axis as up, whatever the file says.
    pub up: Option<UpAxis>,
}

/// How a reader records one convention: the user's override, else what the file states,
/// else the reader's default.
pub(crate) fn declaration(user: bool, stated: bool) -> mocap_core::Declaration {
    use mocap_core::Declaration;
    if user {
        Declaration::User
    } else if stated {
        Declaration::File
    } else {
        Declaration::Assumed
    }
}

/// How to write a file.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct WriteOptions {
    /// Unit to store coordinates in; by default the take's source unit.
    pub unit: Option<LengthUnit>,
    /// Up axis to store coordinates in; by default the take's source axis.
    pub up: Option<UpAxis>,
    /// C3D only: how to store point and analog values.
    pub c3d_storage: c3d::Storage,
}

/// A marker take read from a file, with what the file declared and what was odd.
#[derive(Clone, Debug)]
pub struct MarkerFile {
    /// The take, in metres, Z up.
    pub take: MarkerTake,
    /// The unit text the file declares (`mm`), or `None` when it declares none.
    pub declared_units: Option<String>,
    /// What the reader recovered from.
    pub warnings: Warnings,
    /// How the file stores its numbers (`intel-float`, `dec-int16`), for formats with a choice.
    pub storage: Option<String>,
}

/// A skeleton and its motion read from a file, with the file's convention and what was odd.
#[derive(Clone, Debug)]
pub struct SkeletalFile {
    /// The joint hierarchy in rest pose, in metres, Z up.
    pub skeleton: Skeleton,
    /// Local joint transforms per frame, for `skeleton`.
    pub motion: Motion,
    /// The unit and up axis the file stored (or was read as storing) lengths in.
    pub source: Conventions,
    /// Marker trajectories stored beside the skeleton (FBX nulls, glTF marker nodes).
    pub markers: Option<MarkerTake>,
    /// What the reader recovered from or guessed.
    pub warnings: Warnings,
}

/// What a file holds, read by [`read`].
#[derive(Clone, Debug)]
pub enum Contents {
    /// A marker take (C3D, TRC).
    Markers(MarkerFile),
    /// A skeleton with its motion, perhaps with markers beside it (BVH, ASF/AMC, glTF, FBX).
    Skeletal(SkeletalFile),
}

/// What to write: a skeleton animation, a marker take, or both (scene formats hold both;
/// BVH only the skeleton, C3D and TRC only the markers).
#[derive(Clone, Copy, Debug, Default)]
pub struct Scene<'a> {
    /// A skeleton and its motion.
    pub skeleton: Option<(&'a Skeleton, &'a Motion)>,
    /// Marker trajectories, written as animated nodes by scene formats.
    pub markers: Option<&'a MarkerTake>,
}

/// Reads any supported file, choosing the reader by extension. An AMC motion needs its
/// skeleton: use [`read_amc`].
pub fn read(path: &Path, options: &ReadOptions) -> Result<Contents, Error> {
    let format = Format::from_path(path).ok_or_else(|| unknown_extension(path))?;
    if format.is_marker_format() {
        read_markers(path, options).map(Contents::Markers)
    } else {
        read_skeletal(path, options).map(Contents::Skeletal)
    }
}

/// Writes a scene, choosing the writer by extension, atomically (see [`write_atomically`]).
/// What the writer changed to keep the file consistent is not reported: use
/// [`write_with_warnings`] to show it.
pub fn write(scene: &Scene, path: &Path, options: &WriteOptions) -> Result<(), Error> {
    write_with_warnings(scene, path, options).map(drop)
}

/// [`write`], returning what the writer had to change to keep the file consistent
/// (a C3D analog rate rounded to whole samples per frame).
pub fn write_with_warnings(scene: &Scene, path: &Path, options: &WriteOptions) -> Result<Warnings, Error> {
    let format = Format::from_path(path).ok_or_else(|| unknown_extension(path))?;
    let missing = |what: &str| Error::Unsupported {
        format,
        reason: format!("{format} files need {what}, and there is none to write"),
    };
    match format {
        Format::C3d | Format::Trc => write_markers(scene.markers.ok_or_else(|| missing("markers"))?, path, options),
        Format::Bvh => {
            let (skeleton, motion) = scene.skeleton.ok_or_else(|| missing("a skeleton"))?;
            write_skeletal(skeleton, motion, path, options).map(|()| Warnings::default())
        }
        Format::Gltf | Format::Glb => {
            if scene.skeleton.is_none() && scene.markers.is_none() {
                return Err(missing("a skeleton or markers"));
            }
            write_atomically(path, |out| gltf::write(scene, format == Format::Glb, out, options))
                .map(|()| Warnings::default())
        }
        #[cfg(feature = "fbx")]
        Format::Fbx => {
            if scene.skeleton.is_none() && scene.markers.is_none() {
                return Err(missing("a skeleton or markers"));
            }
            write_atomically(path, |out| fbx::write(scene, out, options)).map(|()| Warnings::default())
        }
        #[cfg(not(feature = "fbx"))]
        Format::Fbx => Err(Error::Unsupported { format, reason: "built without the `fbx` feature".into() }),
        Format::Asf | Format::Amc => {
            Err(Error::Unsupported { format, reason: "ASF/AMC is read, not written (write BVH)".into() })
        }
    }
}

/// Writes a solve by the path's extension, as every front end saves one: an animation
/// format (.bvh, .fbx, .glb, .gltf) gets the skeleton animation, with the `captured`
/// markers beside it where the format carries markers (FBX, glTF: to compare in a DCC); a
/// marker format (.c3d, .trc) gets the `clean` markers.
pub fn write_solve(
    skeleton: &Skeleton,
    motion: &Motion,
    captured: Option<&MarkerTake>,
    clean: &MarkerTake,
    path: &Path,
    options: &WriteOptions,
) -> Result<(), Error> {
    let format = Format::from_path(path).ok_or_else(|| unknown_extension(path))?;
    if format.is_marker_format() {
        return write_markers(clean, path, options).map(drop);
    }
    if !format.is_animation_format() {
        return Err(Error::Unsupported {
            format,
            reason: "a solve is written as .bvh, .fbx, .glb, .gltf (animation) or .c3d, .trc (clean markers)".into(),
        });
    }
    write(&Scene { skeleton: Some((skeleton, motion)), markers: captured }, path, options)
}

/// Reads a skeletal file, choosing the reader by extension: BVH (`.bvh`, `.bvh.gz`),
/// glTF, FBX, or an ASF skeleton alone, which gives its rest pose as a one-frame motion.
/// An AMC motion needs its skeleton: use [`read_amc`].
pub fn read_skeletal(path: &Path, options: &ReadOptions) -> Result<SkeletalFile, Error> {
    let format = Format::from_path(path).ok_or_else(|| unknown_extension(path))?;
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    match format {
        Format::Bvh => bvh::read_bytes(&bytes, options),
        Format::Asf => amc::read_asf(&bytes, options),
        Format::Gltf | Format::Glb => gltf::read_bytes(&bytes, options),
        #[cfg(feature = "fbx")]
        Format::Fbx => fbx::read_bytes(&bytes, options),
        #[cfg(not(feature = "fbx"))]
        Format::Fbx => Err(Error::Unsupported { format, reason: "built without the `fbx` feature".into() }),
        Format::Amc => {
            Err(Error::Unsupported { format, reason: "an AMC motion needs its ASF skeleton (use read_amc)".into() })
        }
        _ => Err(Error::Unsupported { format, reason: "the file holds no skeleton".into() }),
    }
}

/// Reads an Acclaim AMC motion (plain or gzip) with its ASF skeleton.
pub fn read_amc(amc: &Path, asf: &Path, options: &ReadOptions) -> Result<SkeletalFile, Error> {
    let asf_bytes = std::fs::read(asf).map_err(|e| Error::io(asf, e))?;
    let amc_bytes = std::fs::read(amc).map_err(|e| Error::io(amc, e))?;
    amc::read_amc(&asf_bytes, &amc_bytes, options)
}

/// Writes a skeleton and its motion, choosing the writer by extension (BVH only; a
/// `.bvh.gz` path is gzip-compressed). Written atomically, like [`write_markers`].
pub fn write_skeletal(skeleton: &Skeleton, motion: &Motion, path: &Path, options: &WriteOptions) -> Result<(), Error> {
    let format = Format::from_path(path).ok_or_else(|| unknown_extension(path))?;
    if format != Format::Bvh {
        return Err(Error::Unsupported { format, reason: "only BVH is written for skeletons".into() });
    }
    let gzip = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("gz"));
    write_atomically(path, |out| {
        if gzip {
            let mut gz = flate2::write::GzEncoder::new(out, flate2::Compression::default());
            bvh::write(skeleton, motion, &mut gz, options)?;
            gz.finish()?;
            Ok(())
        } else {
            bvh::write(skeleton, motion, out, options)
        }
    })
}

/// Reads a marker file, choosing the reader by extension.
pub fn read_markers(path: &Path, options: &ReadOptions) -> Result<MarkerFile, Error> {
    let format = Format::from_path(path).ok_or_else(|| unknown_extension(path))?;
    let bytes = FileBytes::open(path)?;
    match format {
        Format::C3d => c3d::read_file_bytes(&bytes, options),
        Format::Trc => trc::read_bytes(&bytes, options),
        _ => Err(Error::Unsupported {
            format,
            reason: "a skeletal file holds no marker take (read it with `read`)".into(),
        }),
    }
}

/// Writes a marker take, choosing the writer by extension. The file is written to a
/// temporary file beside the target and renamed over it only when complete, so a
/// failed write never leaves a half-written file. Returns what the writer had to change
/// to keep the file consistent.
pub fn write_markers(take: &MarkerTake, path: &Path, options: &WriteOptions) -> Result<Warnings, Error> {
    let format = Format::from_path(path).ok_or_else(|| unknown_extension(path))?;
    write_atomically(path, |out| match format {
        Format::C3d => c3d::write(take, out, options),
        Format::Trc => trc::write(take, out, options).map(|()| Warnings::default()),
        _ => Err(Error::Unsupported { format, reason: "not a marker format (write scenes with `write`)".into() }),
    })
}

fn unknown_extension(path: &Path) -> Error {
    Error::io(
        path,
        std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            format!("unknown file extension (expected one of {EXTENSIONS})"),
        ),
    )
}
