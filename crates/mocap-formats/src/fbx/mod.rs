//! FBX (Autodesk Filmbox): a reader for binary and ASCII files (6100 to 7700) through
//! the [`ufbx`] library, and a writer of binary FBX 7.4 (version 7400).
//!
//! # What is read
//! [`read_bytes`] loads the file with ufbx as it is stored and converts it to metres,
//! Z up, right-handed from the unit (`UnitScaleFactor`) and axes (`UpAxis`, `FrontAxis`,
//! `CoordAxis`) the file declares, or those [`ReadOptions`] name instead. The axis change
//! is a change of basis A, as in the BVH reader: positions become A·p and rotations
//! A·R·Aᵀ, so local rotations keep turning about the same bone axes (ufbx's own
//! conversion only turns the root, which would leave every local axis in file axes).
//! A left-handed file gives a mirror A and reads as the mirrored motion. Then it takes:
//!
//! - **The skeleton**: the nodes that are bones (`LimbNode`, `Limb`, `Root` attributes).
//!   Bones whose parent is not a bone start a hierarchy; hierarchies under the same parent
//!   node form one skeleton (several roots), and of those groups the one with the most
//!   bones is read (a warning names how many bones were left out). Joints are ordered
//!   parents first, children in file order; a duplicate name gets a `_2`, `_3`... suffix.
//!   A leaf bone named after its parent plus `_end` (Blender's and this writer's way of
//!   storing a bone tip) becomes its parent's end site instead of a joint.
//! - **Rest offsets** from the nodes' static (unanimated) transforms. Our joints have no
//!   rest orientation, so each offset is the rest position in the parent joint's rest
//!   frame, and everything that orients a joint in FBX (pre- and post-rotation, pivots,
//!   rotation order, the rest rotation itself) ends up in the motion's local rotations.
//! - **The motion**: the first animation stack (a warning names the others), evaluated by
//!   ufbx at `start + i / rate` for i in 0..n, where `rate` is the scene's frame rate
//!   (`TimeMode`, or `CustomFrameRate`) and `n` covers the stack's time span (or, for a
//!   stack whose span is empty, its keys'). Each joint's world transform is taken from
//!   ufbx (layers, pivots, pre- and post-rotation and inherit modes applied) and turned
//!   into a local rotation and translation relative to the parent joint, so forward
//!   kinematics reproduces ufbx's world joint positions exactly.
//!   Whatever sits above the root (an `Armature` null with Blender's 0.01 scale and -90° X
//!   turn, a Maya group) is folded into the root's transform; scale is not kept. A file
//!   without animation gives one frame, the rest pose.
//! - **Markers**: nulls (no attribute, or a `Null` attribute) outside the skeleton, with
//!   no children and an animated translation, become a [`MarkerTake`] of their world
//!   positions per frame, labelled by node name. A frame where an animated `Visibility`
//!   is below 0.5 is unmeasured, so takes written here read back with their gaps.
//!
//! A file with no bones but with marker nulls reads as an empty skeleton and motion
//! beside the markers. A file with neither is [`Error::Unsupported`]: FBX files of meshes
//! or cameras (plain transform hierarchies) are not read as skeletons, since almost every
//! node would become a joint. Hostile input cannot panic: ufbx validates every count and
//! offset, and frames × nodes is bounded (2²⁵ evaluations) before anything is sampled.
//!
//! # What is written
//! [`write()`] stores binary FBX 7.4, the version every current importer (Blender, Maya,
//! MotionBuilder, Unreal, Unity, ufbx, assimp) reads; Blender refuses ASCII FBX.
//!
//! - Y up, front +Z, right +X (`UpAxis` 1) and centimetres (`UnitScaleFactor` 1) unless
//!   [`WriteOptions::up`] / [`WriteOptions::unit`] say otherwise; both are declared in
//!   `GlobalSettings`, and values are converted into them the way the BVH writer does it
//!   (offsets and translations turned by the axis change R, rotations conjugated by it).
//! - Each joint is a `LimbNode` model with a `LimbNode` node attribute, parented like the
//!   skeleton (roots under the scene root), `Lcl Translation` = rest offset, rotation
//!   order XYZ, no pre-rotation; a joint's end site is a leaf `LimbNode` named
//!   `<joint>_end`, as Blender writes bone tips. A `BindPose` holds each joint's rest
//!   world matrix.
//! - One animation stack `take` with one layer; per joint a rotation curve node `R`
//!   (Euler XYZ in degrees, per frame the solution closest to the previous frame so
//!   curves never jump by a turn) and, for roots and joints whose translation leaves the
//!   rest offset, a translation curve node `T`; one linear key per frame at
//!   `i / rate` seconds (46 186 158 000 FBX ticks a second). Standard rates get their
//!   `TimeMode`; others are written as custom with `CustomFrameRate`. (Blender turns key
//!   times into frames at the rate rounded to an integer, so at a rate like 120.0048 its
//!   keys fall slightly off whole frames; readers that work in seconds see them exactly.)
//!   The file has one rate, the motion's (else the markers'); markers at another rate
//!   keep their own key times, and read back resampled at the file's rate.
//! - Markers are `Null` models under a `Markers` null, with translation curves of their
//!   positions. Where a marker is unmeasured its curve holds the last measured position
//!   (the first, before any) and a `Visibility` curve is 0 there, 1 elsewhere.
//! - Output is deterministic: `CreationTime`, `FileId` and the footer are Blender's fixed
//!   constants (a 1970-01-01 timestamp), object ids are sequential, and arrays over
//!   128 bytes are zlib-compressed at a fixed level. Writing the same scene twice gives
//!   the same bytes.

use crate::{Error, ReadOptions, Scene, SkeletalFile, WriteOptions};
use std::io::{Seek, Write};

mod nodes;
mod reader;
mod writer;

#[cfg(doc)]
use mocap_core::MarkerTake;

/// Suffix of the leaf bone that stores a joint's end site (`<joint>_end`, Blender's bone tips).
const END_SUFFIX: &str = "_end";

/// The name of the leaf bone that stores `joint`'s end site.
fn end_site_name(joint: &str) -> String {
    format!("{joint}{END_SUFFIX}")
}

/// Whether a leaf bone named `leaf` stores the end site of the joint named `parent`.
fn is_end_site_of(leaf: &str, parent: &str) -> bool {
    leaf.strip_suffix(END_SUFFIX) == Some(parent)
}

/// Reads the skeleton, first animation stack and marker nulls of an FBX file (binary or
/// ASCII); see the [module documentation](self).
pub fn read_bytes(bytes: &[u8], options: &ReadOptions) -> Result<SkeletalFile, Error> {
    reader::read(bytes, options)
}

/// Writes a scene (skeleton and motion, markers, or both) as binary FBX 7.4; see the
/// [module documentation](self). The file is written as it is encoded, a few curves at a
/// time, and `out` is seeked back to fill in the offsets of the records that hold them, so
/// a long take never needs its whole file in memory (a `Vec<u8>` goes in a
/// `std::io::Cursor`).
pub fn write(scene: &Scene, out: &mut (impl Write + Seek), options: &WriteOptions) -> Result<(), Error> {
    writer::write(scene, out, options)
}
