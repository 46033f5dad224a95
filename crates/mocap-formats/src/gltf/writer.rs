//! The glTF writer: a JSON document built with `gltf::json` over one binary buffer that
//! is filled by direct little-endian writes (no allocation per value).

use super::{EXTRA_FRAME_RATE, EXTRA_MARKER_FRAME_RATE, MARKERS_NODE, ROOT_NODE, from_z_up, rot_from_z_up};
use crate::{Error, Format, Scene, WriteOptions};
use base64::Engine as _;
use gltf::json::{self, Index, validation::Checked::Valid, validation::USize64};
use json::accessor::{ComponentType, GenericComponentType, Type};
use json::animation::{Interpolation, Property};
use mocap_core::{MarkerTake, Motion, Quat, Skeleton, Vec3};
use std::io::Write;

/// A joint translation channel is written only where some frame moves the joint this far
/// (in metres) from its rest offset, as the BVH writer decides its position channels.
const MOVED: f32 = 1e-6;

/// Writes a scene as glTF (`binary = false`, buffer embedded as a data: URI) or GLB.
pub(super) fn write(scene: &Scene, binary: bool, out: &mut impl Write, _options: &WriteOptions) -> Result<(), Error> {
    let format = if binary { Format::Glb } else { Format::Gltf };
    let unsupported = |reason: String| Error::Unsupported { format, reason };
    // The reader gives a markers-only file an empty skeleton: treat it as none.
    let skeleton = scene.skeleton.filter(|(s, _)| !s.is_empty());
    if let Some((skeleton, motion)) = skeleton {
        motion.check(skeleton).map_err(|e| unsupported(e.0))?;
    }
    if let Some(markers) = scene.markers {
        markers.check().map_err(unsupported)?;
    }
    if skeleton.is_none() && scene.markers.is_none() {
        return Err(unsupported("there is neither a skeleton nor markers to write".into()));
    }

    let mut b = Builder::new();
    let mut scene_nodes = Vec::new();
    let mut extras = Vec::new();
    if let Some((skeleton, motion)) = skeleton {
        scene_nodes.push(b.skeleton(skeleton, motion));
        extras.push(format!("\"{EXTRA_FRAME_RATE}\":{}", motion.frame_rate));
    }
    if let Some(markers) = scene.markers {
        scene_nodes.push(b.markers(markers));
        if markers.frames > 0 {
            extras.push(format!("\"{EXTRA_MARKER_FRAME_RATE}\":{}", markers.frame_rate));
        }
    }
    b.finish(scene_nodes, &extras, binary, format, out)
}

/// The document being built and its binary buffer. Every value written is an f32, so
/// every buffer view starts 4-byte aligned without padding.
struct Builder {
    root: json::Root,
    bin: Vec<u8>,
    channels: Vec<json::animation::Channel>,
    samplers: Vec<json::animation::Sampler>,
    /// Time accessors already written, by (frame rate bits, frame count).
    times: Vec<((u64, usize), Index<json::Accessor>)>,
}

impl Builder {
    fn new() -> Builder {
        Builder {
            root: json::Root::default(),
            bin: Vec::new(),
            channels: Vec::new(),
            samplers: Vec::new(),
            times: Vec::new(),
        }
    }

    /// Appends `count` elements of `ty` written by `fill` as one accessor with its own view.
    fn accessor(
        &mut self,
        count: usize,
        ty: Type,
        bounds: Option<(f32, f32)>,
        fill: impl FnOnce(&mut Vec<u8>),
    ) -> Index<json::Accessor> {
        let start = self.bin.len();
        fill(&mut self.bin);
        let view = self.root.push(json::buffer::View {
            buffer: Index::new(0),
            byte_length: USize64::from(self.bin.len() - start),
            byte_offset: Some(USize64::from(start)),
            byte_stride: None,
            name: None,
            target: None,
            extensions: None,
            extras: None,
        });
        let bound = |v: f32| Some(json::Value::from(vec![v]));
        self.root.push(json::Accessor {
            buffer_view: Some(view),
            byte_offset: None,
            count: USize64::from(count),
            component_type: Valid(GenericComponentType(ComponentType::F32)),
            extensions: None,
            extras: None,
            type_: Valid(ty),
            min: bounds.and_then(|(lo, _)| bound(lo)),
            max: bounds.and_then(|(_, hi)| bound(hi)),
            name: None,
            normalized: false,
            sparse: None,
        })
    }

    /// The keyframe times `f / rate` of `frames` frames, shared by every sampler at that rate.
    fn time_accessor(&mut self, rate: f64, frames: usize) -> Index<json::Accessor> {
        let key = (rate.to_bits(), frames);
        if let Some(&(_, index)) = self.times.iter().find(|(k, _)| *k == key) {
            return index;
        }
        let last = ((frames - 1) as f64 / rate) as f32;
        let index = self.accessor(frames, Type::Scalar, Some((0.0, last)), |buf| {
            buf.reserve(frames * 4);
            for f in 0..frames {
                put(buf, &[(f as f64 / rate) as f32]);
            }
        });
        self.times.push((key, index));
        index
    }

    fn channel(
        &mut self,
        node: Index<json::Node>,
        path: Property,
        input: Index<json::Accessor>,
        output: Index<json::Accessor>,
        interpolation: Interpolation,
    ) {
        let sampler = Index::push(
            &mut self.samplers,
            json::animation::Sampler {
                extensions: None,
                extras: None,
                input,
                interpolation: Valid(interpolation),
                output,
            },
        );
        self.channels.push(json::animation::Channel {
            sampler,
            target: json::animation::Target { extensions: None, extras: None, node, path: Valid(path) },
            extensions: None,
            extras: None,
        });
    }

    /// The `Armature` node with one node per joint, the skin, and the joint channels.
    fn skeleton(&mut self, skeleton: &Skeleton, motion: &Motion) -> Index<json::Node> {
        let n = skeleton.len();
        let frames = motion.frame_count();
        let armature = self.root.push(json::Node { name: Some(ROOT_NODE.into()), ..Default::default() });
        // Joint i is node `first + i`, so parents and children are known before they exist.
        let first = armature.value() as u32 + 1;
        let node = |i: usize| Index::<json::Node>::new(first + i as u32);
        // End sites are static leaf joints `<joint>_end` after the joints (nodes
        // `first + n + k`), as the FBX writer stores them, so importers see each leaf
        // bone's length; the reader folds them back.
        let ends: Vec<(usize, Vec3)> =
            skeleton.joints.iter().enumerate().filter_map(|(i, j)| j.end_site.map(|e| (i, e))).collect();
        let mut children = vec![Vec::new(); n];
        let mut roots = Vec::new();
        for (i, j) in skeleton.joints.iter().enumerate() {
            match j.parent {
                Some(p) => children[p].push(node(i)),
                None => roots.push(node(i)),
            }
        }
        for (k, &(i, _)) in ends.iter().enumerate() {
            children[i].push(node(n + k));
        }
        for (j, kids) in skeleton.joints.iter().zip(children) {
            self.root.push(json::Node {
                name: Some(j.name.clone()),
                translation: Some(from_z_up(j.offset).to_array()),
                children: (!kids.is_empty()).then_some(kids),
                ..Default::default()
            });
        }
        for &(i, end) in &ends {
            self.root.push(json::Node {
                name: Some(format!("{}{}", skeleton.joints[i].name, super::END_SUFFIX)),
                translation: Some(from_z_up(end).to_array()),
                ..Default::default()
            });
        }
        self.root.nodes[armature.value()].children = Some(roots);

        // Rest rotations are identity, so a joint's rest world matrix is a translation by
        // its rest position and the inverse bind matrix the opposite translation.
        let mut rest = skeleton.rest_positions();
        let tips: Vec<Vec3> = ends.iter().map(|&(i, end)| rest[i] + end).collect();
        rest.extend(tips);
        let ibm = self.accessor(rest.len(), Type::Mat4, None, |buf| {
            buf.reserve(rest.len() * 64);
            for p in &rest {
                let p = from_z_up(*p);
                put(buf, &[1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -p.x, -p.y, -p.z, 1.0]);
            }
        });
        self.root.push(json::Skin {
            extensions: None,
            extras: None,
            inverse_bind_matrices: Some(ibm),
            joints: (0..rest.len()).map(node).collect(),
            name: Some(ROOT_NODE.into()),
            skeleton: Some(armature),
        });

        if frames == 0 {
            return armature;
        }
        let times = self.time_accessor(motion.frame_rate, frames);
        for (i, joint) in skeleton.joints.iter().enumerate() {
            let at = |f: usize| f * n + i;
            let moved = joint.parent.is_none()
                || (0..frames).any(|f| (motion.translations[at(f)] - joint.offset).abs().max_element() > MOVED);
            if moved {
                let output = self.accessor(frames, Type::Vec3, None, |buf| {
                    buf.reserve(frames * 12);
                    for f in 0..frames {
                        put(buf, &from_z_up(motion.translations[at(f)]).to_array());
                    }
                });
                self.channel(node(i), Property::Translation, times, output, Interpolation::Linear);
            }
            let output = self.accessor(frames, Type::Vec4, None, |buf| {
                buf.reserve(frames * 16);
                let mut previous = Quat::IDENTITY;
                for f in 0..frames {
                    let mut q = rot_from_z_up(motion.rotations[at(f)]);
                    // Keep neighbours in one hemisphere so LINEAR (slerp) takes the short way.
                    if q.dot(previous) < 0.0 {
                        q = -q;
                    }
                    previous = q;
                    put(buf, &q.to_array());
                }
            });
            self.channel(node(i), Property::Rotation, times, output, Interpolation::Linear);
        }
        armature
    }

    /// The `Markers` node with one animated node per marker. A marker's invalid frames
    /// hold its last valid position (its first before any) and scale it to 0 (STEP), so
    /// viewers hide it.
    fn markers(&mut self, take: &MarkerTake) -> Index<json::Node> {
        let m = take.labels.len();
        let frames = take.frames;
        let parent = self.root.push(json::Node { name: Some(MARKERS_NODE.into()), ..Default::default() });
        let times = (frames > 0).then(|| self.time_accessor(take.frame_rate, frames));
        let mut kids = Vec::with_capacity(m);
        for (k, label) in take.labels.iter().enumerate() {
            let at = |f: usize| f * m + k;
            let first_valid = (0..frames).find(|&f| take.valid[at(f)]);
            let start = first_valid.map_or(Vec3::ZERO, |f| take.positions[at(f)]);
            let node = self.root.push(json::Node {
                name: Some(label.clone()),
                translation: Some(from_z_up(start).to_array()),
                ..Default::default()
            });
            kids.push(node);
            let Some(times) = times else { continue };
            let output = self.accessor(frames, Type::Vec3, None, |buf| {
                buf.reserve(frames * 12);
                let mut held = start;
                for f in 0..frames {
                    if take.valid[at(f)] {
                        held = take.positions[at(f)];
                    }
                    put(buf, &from_z_up(held).to_array());
                }
            });
            self.channel(node, Property::Translation, times, output, Interpolation::Linear);
            if (0..frames).any(|f| !take.valid[at(f)]) {
                let output = self.accessor(frames, Type::Vec3, None, |buf| {
                    buf.reserve(frames * 12);
                    for f in 0..frames {
                        let s = if take.valid[at(f)] { 1.0 } else { 0.0 };
                        put(buf, &[s, s, s]);
                    }
                });
                self.channel(node, Property::Scale, times, output, Interpolation::Step);
            }
        }
        self.root.nodes[parent.value()].children = (!kids.is_empty()).then_some(kids);
        parent
    }

    fn finish(
        mut self,
        scene_nodes: Vec<Index<json::Node>>,
        extras: &[String],
        binary: bool,
        format: Format,
        out: &mut impl Write,
    ) -> Result<(), Error> {
        let json_error = |e: json::Error| Error::Unsupported { format, reason: format!("cannot build the JSON: {e}") };
        if !self.channels.is_empty() {
            let extras =
                json::extras::RawValue::from_string(format!("{{{}}}", extras.join(","))).map_err(json_error)?;
            self.root.animations.push(json::Animation {
                extensions: None,
                extras: Some(extras),
                channels: std::mem::take(&mut self.channels),
                name: Some("take".into()),
                samplers: std::mem::take(&mut self.samplers),
            });
        }
        let scene = self.root.push(json::Scene { extensions: None, extras: None, name: None, nodes: scene_nodes });
        self.root.scene = Some(scene);
        self.root.asset.generator = Some(format!("mocap-toolkit {}", env!("CARGO_PKG_VERSION")));
        if !self.bin.is_empty() {
            let uri = (!binary).then(|| {
                let mut uri = String::from("data:application/octet-stream;base64,");
                base64::engine::general_purpose::STANDARD.encode_string(&self.bin, &mut uri);
                uri
            });
            self.root.buffers.push(json::Buffer {
                byte_length: USize64::from(self.bin.len()),
                name: None,
                uri,
                extensions: None,
                extras: None,
            });
        }
        let text = self.root.to_vec().map_err(json_error)?;
        if !binary {
            return crate::put(out, &text);
        }

        // GLB: a 12-byte header, the JSON chunk padded with spaces, the BIN chunk with zeros.
        let json_len = text.len().next_multiple_of(4);
        let bin_len = self.bin.len().next_multiple_of(4);
        let total = 12 + 8 + json_len + if self.bin.is_empty() { 0 } else { 8 + bin_len };
        let total = u32::try_from(total)
            .map_err(|_| Error::Limit { format, reason: format!("{total} bytes exceed the 4 GiB a GLB can hold") })?;
        let mut head = Vec::with_capacity(20);
        head.extend_from_slice(b"glTF");
        head.extend_from_slice(&2u32.to_le_bytes());
        head.extend_from_slice(&total.to_le_bytes());
        head.extend_from_slice(&(json_len as u32).to_le_bytes());
        head.extend_from_slice(b"JSON");
        crate::put(out, &head)?;
        crate::put(out, &text)?;
        crate::put(out, &b"   "[..json_len - text.len()])?;
        if !self.bin.is_empty() {
            let mut head = (bin_len as u32).to_le_bytes().to_vec();
            head.extend_from_slice(b"BIN\0");
            crate::put(out, &head)?;
            crate::put(out, &self.bin)?;
            crate::put(out, &[0; 3][..bin_len - self.bin.len()])?;
        }
        Ok(())
    }
}

/// Appends f32 values, little-endian.
#[inline]
fn put(buf: &mut Vec<u8>, values: &[f32]) {
    for v in values {
        buf.extend_from_slice(&v.to_le_bytes());
    }
}
