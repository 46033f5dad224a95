//! glTF 2.0 (`.gltf` JSON with embedded buffers, `.glb` binary): skeletons, their first
//! animation, and marker nodes.
//!
//! # Conventions
//! glTF fixes its own: metres, right-handed, **Y up**, seconds. Ours are metres, Z up, so
//! with R = [`UpAxis::Y`]`.rotation_to_z_up()` (file (x, y, z) is (x, -z, y) here) a
//! position `p` in the file is `R·p` here and a rotation `q` is `R·q·R⁻¹`; the writer applies
//! the inverse. [`WriteOptions::unit`] and [`WriteOptions::up`] are ignored, since the
//! format allows no other unit or axis; [`ReadOptions::unit`] and [`ReadOptions::up`] are
//! honoured, for files exported with the wrong scale or axes.
//!
//! # What is written ([`write()`])
//! - A root node `Armature` holding one node per joint (named as the joint, rest translation
//!   = offset, identity rest rotation), and a skin over those nodes whose inverse bind
//!   matrices invert each joint's rest world matrix. There is no mesh: the validator accepts
//!   a skin without one, and importers such as Blender's build the armature from the skin.
//!   A joint's end site is a static leaf joint `<joint>_end` (in the skin, after the
//!   joints), as the FBX writer and Blender store bone tips.
//! - One animation, `take`: per joint a rotation channel, and a translation channel for the
//!   root and for joints that some frame moves off their rest offset; LINEAR interpolation
//!   at times `frame / frame_rate` (one time accessor per rate), rotations kept in one
//!   hemisphere from frame to frame so interpolation takes the short way. Its `extras`
//!   hold the exact `frameRate` (and `markerFrameRate`), which f32 key times cannot.
//! - Markers: a root node `Markers` with one node per marker, named by label, with a
//!   translation channel; a marker with gaps holds its last valid position there and has
//!   a STEP scale channel that is 0 where it is invalid, so viewers hide it.
//! - GLB: one BIN chunk; `.gltf`: one buffer as a base64 `data:` URI. Every value is an f32.
//!
//! # What is read ([`read_bytes()`])
//! - The skeleton is the first skin's joints (parents first, each joint's parent its
//!   nearest ancestor that is also a joint); without a skin, the nodes of the first scene
//!   that the animation moves (outside `Markers`). Our joints have no rest rotation, so the
//!   transforms of everything between a joint and its parent joint (for the root, every
//!   ancestor: FBX2glTF and Mixamo files scale and turn an `Armature` node) are folded into
//!   the joint's motion; uniform scale is folded into offsets and translations, and a
//!   non-uniform one is replaced by its mean with a warning. Offsets are the rest-pose
//!   (node TRS) translations.
//! - A leaf joint named after its parent joint plus `_end` whose translation never leaves
//!   its rest offset becomes the parent's end site instead of a joint.
//! - The first animation (others are listed in a warning), sampled at a rate inferred from
//!   the most common keyframe spacing: the stored `frameRate` where it agrees, else a common
//!   rate (24, 25, 30, 60, 120, ...) within 0.1%, else the spacing itself. Frame 0 is the
//!   earliest key. LINEAR (slerp for rotations), STEP and CUBICSPLINE (Hermite) are
//!   interpolated as the specification defines them.
//! - Marker nodes under a root `Markers` node become [`SkeletalFile::markers`]; a marker
//!   is invalid in frames where its world scale is 0.
//! - Buffers come from the GLB BIN chunk or base64 `data:` URIs; an external file cannot be
//!   resolved from bytes alone and is reported as [`Error::Unsupported`]. Accessor data is
//!   read with checked offsets, so hostile files give [`Error::Parse`], never a panic.

mod reader;
mod writer;

use crate::{Error, ReadOptions, Scene, SkeletalFile, WriteOptions};
use mocap_core::{Quat, UpAxis, Vec3};
use std::io::Write;

/// Suffix of the leaf joint that stores a joint's end site.
const END_SUFFIX: &str = "_end";
/// Name of the root node above the joints.
const ROOT_NODE: &str = "Armature";
/// Name of the root node above the marker nodes.
const MARKERS_NODE: &str = "Markers";
/// Key in the animation's `extras` for the exact skeleton frame rate.
const EXTRA_FRAME_RATE: &str = "frameRate";
/// Key in the animation's `extras` for the exact marker frame rate.
const EXTRA_MARKER_FRAME_RATE: &str = "markerFrameRate";

/// Reads the skeleton, first animation and marker nodes of a glTF or GLB file (told
/// apart by the GLB magic bytes).
pub fn read_bytes(bytes: &[u8], options: &ReadOptions) -> Result<SkeletalFile, Error> {
    reader::read_bytes(bytes, options)
}

/// Writes a scene as glTF (`binary = false`, buffers embedded) or GLB. Positions are
/// always metres, Y up: `options` has nothing to choose for glTF.
pub fn write(scene: &Scene, binary: bool, out: &mut impl Write, options: &WriteOptions) -> Result<(), Error> {
    writer::write(scene, binary, out, options)
}

/// A Z-up position in glTF's Y-up axes.
fn from_z_up(p: Vec3) -> Vec3 {
    UpAxis::Y.from_z_up(p)
}

/// A Z-up rotation in glTF's Y-up axes, R⁻¹·q·R: the vector part turns like a position and
/// the scalar part stays.
fn rot_from_z_up(q: Quat) -> Quat {
    let v = from_z_up(Vec3::new(q.x, q.y, q.z));
    Quat::from_xyzw(v.x, v.y, v.z, q.w)
}
