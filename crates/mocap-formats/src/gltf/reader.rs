//! The glTF reader: `gltf` parses and validates the document; accessor bytes, the node
//! hierarchy and the animation sampling are handled here with every offset checked.

use super::{EXTRA_FRAME_RATE, EXTRA_MARKER_FRAME_RATE, MARKERS_NODE};
use crate::text::MAX_TRANSFORMS;
use crate::{Error, Format, ReadOptions, SkeletalFile, Warnings};
use base64::Engine as _;
use glam::{DQuat, DVec3};
use gltf::accessor::{DataType, Dimensions};
use gltf::animation::{Interpolation, Property};
use mocap_core::{Conventions, Joint, LengthUnit, MarkerTake, Motion, Quat, Skeleton, UpAxis, Vec3};
use std::cell::OnceCell;
use std::collections::{HashMap, HashSet};

/// The rate assumed when keyframes do not show one (a single key, or no animation).
const DEFAULT_RATE: f64 = 30.0;

/// Rates that an inferred rate within 0.1% is taken to be.
const COMMON_RATES: [f64; 24] = [
    10.0,
    12.0,
    15.0,
    24000.0 / 1001.0,
    24.0,
    25.0,
    30000.0 / 1001.0,
    30.0,
    48.0,
    50.0,
    60000.0 / 1001.0,
    60.0,
    72.0,
    90.0,
    96.0,
    100.0,
    120.0,
    144.0,
    180.0,
    200.0,
    240.0,
    250.0,
    480.0,
    1000.0,
];

/// base64 as `data:` URIs hold it, with or without padding.
const BASE64: base64::engine::GeneralPurpose = base64::engine::GeneralPurpose::new(
    &base64::alphabet::STANDARD,
    base64::engine::GeneralPurposeConfig::new()
        .with_decode_padding_mode(base64::engine::DecodePaddingMode::Indifferent),
);

/// Reads the skeleton, first animation and marker nodes of a glTF or GLB file.
pub(super) fn read_bytes(bytes: &[u8], options: &ReadOptions) -> Result<SkeletalFile, Error> {
    let format = if bytes.starts_with(b"glTF") { Format::Glb } else { Format::Gltf };
    let (json, bin) = if format == Format::Glb { split_glb(bytes)? } else { (bytes, None) };
    let mut root = gltf::json::Root::from_slice(json)
        .map_err(|e| Error::parse(format, None, format!("not a glTF 2.0 document: {e}")))?;
    // Meshes play no part in a skeleton animation, and gltf-json's mesh validation
    // indexes accessors unchecked (a fuzzed file made it panic): drop them unread.
    root.meshes.clear();
    for node in &mut root.nodes {
        node.mesh = None;
        node.weights = None;
    }
    if !root.asset.version.starts_with("2.") {
        return Err(Error::Unsupported {
            format,
            reason: format!("glTF version {} (only 2.x is read)", root.asset.version),
        });
    }
    let doc = gltf::Document::from_json(root).map_err(|e| Error::parse(format, None, e.to_string()))?;
    let file =
        File { format, doc: &doc, bin, size: bytes.len(), decoded: doc.buffers().map(|_| OnceCell::new()).collect() };
    let up = options.up.unwrap_or(UpAxis::Y);
    let unit = options.unit.unwrap_or(LengthUnit::Metre);
    let mut warnings = Warnings::default();
    let (skeleton, motion, markers) = file.read(&mut warnings, up, unit.metres())?;
    Ok(SkeletalFile { skeleton, motion, source: Conventions { unit, up }, markers, warnings })
}

/// The JSON chunk and the BIN chunk (if any) of a GLB container.
fn split_glb(bytes: &[u8]) -> Result<(&[u8], Option<&[u8]>), Error> {
    let err = |offset: usize, reason: String| Error::parse(Format::Glb, offset as u64, reason);
    let u32_at = |at: usize| bytes.get(at..at + 4).map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize);
    let version = u32_at(4).ok_or_else(|| err(4, "the 12-byte header is cut short".into()))?;
    if version != 2 {
        return Err(Error::Unsupported {
            format: Format::Glb,
            reason: format!("GLB version {version} (only 2 is read)"),
        });
    }
    let length = u32_at(8).ok_or_else(|| err(8, "the 12-byte header is cut short".into()))?;
    if length > bytes.len() {
        return Err(err(8, format!("the header declares {length} bytes but the file has {}", bytes.len())));
    }
    let bytes = &bytes[..length];
    let mut at = 12;
    let mut json = None;
    let mut bin = None;
    // Chunks: 4-byte length, 4-byte type, data. Unknown types are skipped, as the
    // specification asks; JSON must come first.
    while at < bytes.len() {
        let (len, kind) = match (u32_at(at), bytes.get(at + 4..at + 8)) {
            (Some(len), Some(kind)) => (len, kind),
            _ => return Err(err(at, "a chunk header is cut short".into())),
        };
        let data = bytes
            .get(at + 8..)
            .and_then(|rest| rest.get(..len))
            .ok_or_else(|| err(at, format!("a {len}-byte chunk runs past the end of the file")))?;
        match kind {
            b"JSON" if json.is_none() => json = Some(data),
            _ if json.is_none() => return Err(err(at, "the first chunk is not the JSON chunk".into())),
            b"BIN\0" if bin.is_none() => bin = Some(data),
            _ => {}
        }
        at += 8 + len.next_multiple_of(4);
    }
    let json = json.ok_or_else(|| err(12, "the file has no JSON chunk".into()))?;
    Ok((json, bin))
}

/// A similarity transform: rotation, uniform scale, translation (applied in that order).
#[derive(Clone, Copy, Debug)]
struct Sim {
    r: DQuat,
    s: f64,
    t: DVec3,
}

impl Sim {
    const IDENTITY: Sim = Sim { r: DQuat::IDENTITY, s: 1.0, t: DVec3::ZERO };

    /// `self` then `child` in `self`'s frame.
    fn then(self, child: Sim) -> Sim {
        Sim { r: self.r * child.r, s: self.s * child.s, t: self.t + self.s * (self.r * child.t) }
    }
}

/// One animation channel's keys.
struct Curve {
    times: Vec<f32>,
    /// `width` values per key (three per key for CUBICSPLINE: in-tangent, value, out-tangent).
    values: Vec<f32>,
    width: usize,
    interpolation: Interpolation,
}

/// The animated properties of one node.
#[derive(Default)]
struct Tracks {
    translation: Option<Curve>,
    rotation: Option<Curve>,
    scale: Option<Curve>,
}

impl Tracks {
    fn curves(&self) -> impl Iterator<Item = &Curve> {
        [&self.translation, &self.rotation, &self.scale].into_iter().flatten()
    }
}

/// A node's transform in every frame: sampled where animated, the rest value elsewhere.
struct Sampled {
    translation: Option<Vec<DVec3>>,
    rotation: Option<Vec<DQuat>>,
    scale: Option<Vec<f64>>,
}

/// The exact frame rates our writer stores: (skeleton, markers).
type StoredRates = (Option<f64>, Option<f64>);

/// Frame timing: frame `f` is at `start + f / rate` seconds.
#[derive(Clone, Copy, Debug)]
struct Timing {
    start: f64,
    rate: f64,
    frames: usize,
}

/// A validated document with its buffers.
struct File<'a> {
    format: Format,
    doc: &'a gltf::Document,
    bin: Option<&'a [u8]>,
    /// Size of the file in bytes.
    size: usize,
    /// Decoded `data:` URIs, by buffer index, decoded when first needed.
    decoded: Vec<OnceCell<Vec<u8>>>,
}

impl File<'_> {
    fn parse(&self, reason: String) -> Error {
        Error::parse(self.format, None, reason)
    }

    fn node_name(&self, node: usize) -> String {
        match self.doc.nodes().nth(node).and_then(|n| n.name().map(str::to_owned)) {
            Some(name) => format!("node {node} (`{name}`)"),
            None => format!("node {node}"),
        }
    }

    /// The bytes of a buffer.
    fn buffer(&self, buffer: gltf::Buffer) -> Result<&[u8], Error> {
        let i = buffer.index();
        match buffer.source() {
            gltf::buffer::Source::Bin => {
                self.bin.ok_or_else(|| self.parse(format!("buffer {i} is the GLB's BIN chunk, but the file has none")))
            }
            gltf::buffer::Source::Uri(uri) => {
                if let Some(data) = self.decoded[i].get() {
                    return Ok(data);
                }
                let data = self.data_uri(i, uri)?;
                Ok(self.decoded[i].get_or_init(|| data))
            }
        }
    }

    fn data_uri(&self, i: usize, uri: &str) -> Result<Vec<u8>, Error> {
        let unsupported = |reason: String| Error::Unsupported { format: self.format, reason };
        let Some(rest) = uri.strip_prefix("data:") else {
            return Err(unsupported(format!(
                "buffer {i} is the external file `{uri}`, which cannot be resolved from the file's bytes alone \
                 (convert the file with its buffers beside it to .glb)"
            )));
        };
        let (header, payload) = rest
            .split_once(',')
            .ok_or_else(|| self.parse(format!("buffer {i}: the data: URI has no `,` before its data")))?;
        if !header.ends_with(";base64") {
            return Err(unsupported(format!("buffer {i}: only base64 data: URIs are read, not `data:{header},...`")));
        }
        BASE64
            .decode(payload.trim_end())
            .map_err(|e| self.parse(format!("buffer {i}: the data: URI is not base64: {e}")))
    }

    /// An accessor's elements as f32 (normalized integers mapped to [0, 1] or [-1, 1]),
    /// `dimensions` values per element.
    fn floats(&self, accessor: &gltf::Accessor) -> Result<Vec<f32>, Error> {
        let a = accessor.index();
        let err = |reason: String| self.parse(format!("accessor {a}: {reason}"));
        let dims = accessor.dimensions().multiplicity();
        let ty = accessor.data_type();
        let size = ty.size();
        let elem = size * dims;
        let count = accessor.count();
        // Elements without a buffer view (zeros, perhaps with sparse values) are not backed
        // by bytes of the file: bound them by its size.
        let most = if accessor.view().is_some() { MAX_TRANSFORMS } else { self.size.max(1 << 16) };
        if count.saturating_mul(dims) > most {
            return Err(Error::Limit { format: self.format, reason: format!("accessor {a} has {count} elements") });
        }
        let normalized = accessor.normalized();
        let decode = |b: &[u8]| -> f32 {
            match ty {
                DataType::F32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]),
                DataType::I8 if normalized => (b[0] as i8 as f32 / 127.0).max(-1.0),
                DataType::U8 if normalized => b[0] as f32 / 255.0,
                DataType::I16 if normalized => (i16::from_le_bytes([b[0], b[1]]) as f32 / 32767.0).max(-1.0),
                DataType::U16 if normalized => u16::from_le_bytes([b[0], b[1]]) as f32 / 65535.0,
                DataType::I8 => b[0] as i8 as f32,
                DataType::U8 => b[0] as f32,
                DataType::I16 => i16::from_le_bytes([b[0], b[1]]) as f32,
                DataType::U16 => u16::from_le_bytes([b[0], b[1]]) as f32,
                DataType::U32 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f32,
            }
        };
        // `count` elements of `elem` bytes, `stride` apart, from `offset` in a view.
        let slice = |view: gltf::buffer::View,
                     offset: usize,
                     count: usize,
                     elem: usize,
                     stride: usize|
         -> Result<&[u8], Error> {
            let v = view.index();
            let data = self.buffer(view.buffer())?;
            let view_bytes =
                view.offset().checked_add(view.length()).and_then(|end| data.get(view.offset()..end)).ok_or_else(
                    || err(format!("buffer view {v} runs past the end of its {}-byte buffer", data.len())),
                )?;
            let needed = count.checked_sub(1).map_or(Some(offset), |last| {
                last.checked_mul(stride).and_then(|n| n.checked_add(elem)).and_then(|n| n.checked_add(offset))
            });
            needed
                .and_then(|end| view_bytes.get(offset..end))
                .ok_or_else(|| err(format!("{count} elements run past the end of buffer view {v}")))
        };
        // The bytes are checked before anything is allocated for them.
        let base = match accessor.view() {
            Some(view) => {
                let stride = view.stride().unwrap_or(elem);
                if stride < elem {
                    return Err(err(format!("the stride {stride} is smaller than an element ({elem} bytes)")));
                }
                Some((slice(view, accessor.offset(), count, elem, stride)?, stride))
            }
            None => None,
        };
        let mut out = vec![0.0f32; count * dims];
        if let Some((bytes, stride)) = base {
            for (i, v) in out.chunks_exact_mut(dims).enumerate() {
                let at = i * stride;
                for (c, v) in v.iter_mut().enumerate() {
                    *v = decode(&bytes[at + c * size..]);
                }
            }
        }
        if let Some(sparse) = accessor.sparse() {
            let n = sparse.count();
            let indices = sparse.indices();
            let index_size = indices.index_type().size();
            let index_bytes = slice(indices.view(), indices.offset(), n, index_size, index_size)?;
            let values = sparse.values();
            let value_bytes = slice(values.view(), values.offset(), n, elem, elem)?;
            for k in 0..n {
                let b = &index_bytes[k * index_size..];
                let i = match index_size {
                    1 => b[0] as usize,
                    2 => u16::from_le_bytes([b[0], b[1]]) as usize,
                    _ => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize,
                };
                let target = out
                    .get_mut(i * dims..(i + 1) * dims)
                    .ok_or_else(|| err(format!("sparse index {i} is past its {count} elements")))?;
                for (c, v) in target.iter_mut().enumerate() {
                    *v = decode(&value_bytes[k * elem + c * size..]);
                }
            }
        }
        if out.iter().any(|v| !v.is_finite()) {
            return Err(err("it holds a value that is not finite".into()));
        }
        Ok(out)
    }

    /// The keys of one channel, checked against what its property needs.
    fn curve(&self, anim: usize, c: usize, channel: &gltf::animation::Channel, width: usize) -> Result<Curve, Error> {
        let node = channel.target().node().index();
        let err =
            |reason: String| self.parse(format!("animation {anim} channel {c} ({}): {reason}", self.node_name(node)));
        let sampler = channel.sampler();
        let (input, output) = (sampler.input(), sampler.output());
        if input.dimensions() != Dimensions::Scalar || input.data_type() != DataType::F32 {
            return Err(err(format!("its times (accessor {}) are not float scalars", input.index())));
        }
        if output.dimensions().multiplicity() != width {
            return Err(err(format!("its values (accessor {}) are not {width}-vectors", output.index())));
        }
        let times = self.floats(&input)?;
        if times.is_empty() {
            return Err(err("it has no keyframes".into()));
        }
        if times.windows(2).any(|w| w[1] < w[0]) {
            return Err(err("its keyframe times decrease".into()));
        }
        let interpolation = sampler.interpolation();
        let per_key = if interpolation == Interpolation::CubicSpline { 3 } else { 1 };
        let values = self.floats(&output)?;
        if values.len() != times.len() * per_key * width {
            return Err(err(format!("it has {} values for {} keyframes", values.len() / width, times.len())));
        }
        Ok(Curve { times, values, width, interpolation })
    }

    fn read(
        &self,
        warnings: &mut Warnings,
        up: UpAxis,
        scale: f64,
    ) -> Result<(Skeleton, Motion, Option<MarkerTake>), Error> {
        let doc = self.doc;
        let node_count = doc.nodes().len();
        let (parents, top_down) = self.hierarchy()?;
        let in_scene = self.scene_nodes();
        let names: Vec<Option<&str>> = doc.nodes().map(|n| n.name()).collect();

        let (tracks, stored_rates) = self.tracks(warnings)?;

        let markers_root =
            (0..node_count).find(|&i| names[i] == Some(MARKERS_NODE) && parents[i].is_none() && in_scene[i]);
        let mut top: Vec<usize> = (0..node_count).collect();
        for &i in &top_down {
            if let Some(p) = parents[i] {
                top[i] = top[p];
            }
        }

        // The joints: the first skin's, or the animated nodes.
        let skins: Vec<_> = doc.skins().collect();
        let joint_nodes: Vec<usize> = match skins.first() {
            Some(skin) => {
                if skins.len() > 1 {
                    warnings.push(None, format!("the file has {} skins; read the first", skins.len()));
                }
                let joints: Vec<usize> = skin.joints().map(|n| n.index()).collect();
                let mut seen = HashSet::new();
                if let Some(&twice) = joints.iter().find(|&&j| !seen.insert(j)) {
                    return Err(self.parse(format!("skin {} lists {} twice", skin.index(), self.node_name(twice))));
                }
                joints
            }
            None => (0..node_count)
                .filter(|&i| in_scene[i] && tracks[i].curves().next().is_some() && Some(top[i]) != markers_root)
                .collect(),
        };
        let mut is_joint = vec![false; node_count];
        for &j in &joint_nodes {
            is_joint[j] = true;
        }
        let marker_nodes: Vec<usize> = markers_root.map_or_else(Vec::new, |m| {
            doc.nodes()
                .nth(m)
                .map_or_else(Vec::new, |n| n.children().map(|c| c.index()).filter(|&c| !is_joint[c]).collect())
        });
        if joint_nodes.is_empty() && marker_nodes.is_empty() {
            return Err(Error::Unsupported {
                format: self.format,
                reason: "the file has no skin and no animated nodes: there is no skeleton to read".into(),
            });
        }

        // Each node's nearest joint above it, and how many nodes lead from below that
        // joint down to the node: a joint's chain, whose transforms make its local one.
        let mut joint_above: Vec<Option<usize>> = vec![None; node_count];
        let mut run = vec![1usize; node_count];
        for &i in &top_down {
            if let Some(p) = parents[i] {
                (joint_above[i], run[i]) = if is_joint[p] { (Some(p), 1) } else { (joint_above[p], run[p] + 1) };
            }
        }
        // Long runs of nodes between joints cost memory and time in every frame.
        let total: usize = joint_nodes.iter().chain(&marker_nodes).map(|&j| run[j]).sum();
        let allowed = 8 * (joint_nodes.len() + marker_nodes.len()) + 256;
        if total > allowed {
            return Err(Error::Limit {
                format: self.format,
                reason: format!(
                    "{total} nodes lie on the paths to the joints and markers (at most {allowed} are read)"
                ),
            });
        }
        let chain = |node: usize| {
            let mut nodes = vec![node; run[node]];
            for k in (0..nodes.len() - 1).rev() {
                nodes[k] = parents[nodes[k + 1]].unwrap_or(node);
            }
            nodes
        };
        // Parents first, otherwise in skin order.
        let mut order: Vec<usize> = Vec::with_capacity(joint_nodes.len());
        let mut placed = vec![false; node_count];
        for &j in &joint_nodes {
            let mut pending = vec![];
            let mut i = Some(j);
            while let Some(n) = i.filter(|&n| !placed[n]) {
                pending.push(n);
                i = joint_above[n];
            }
            for &n in pending.iter().rev() {
                placed[n] = true;
                order.push(n);
            }
        }
        let slot: HashMap<usize, usize> = order.iter().enumerate().map(|(k, &n)| (n, k)).collect();
        let joint_parents: Vec<Option<usize>> = order.iter().map(|&n| joint_above[n].map(|p| slot[&p])).collect();
        let joint_chains: Vec<Vec<usize>> = order.iter().map(|&n| chain(n)).collect();
        let marker_chains: Vec<Vec<usize>> = marker_nodes.iter().map(|&n| chain(n)).collect();

        let mut relevant = vec![false; node_count];
        for &i in joint_chains.iter().chain(&marker_chains).flatten() {
            relevant[i] = true;
        }
        let rest = self.rest_transforms(&relevant, warnings)?;
        let convert = |v: DVec3| up.to_z_up(v.as_vec3()) * scale as f32;
        let convert_rot = |q: DQuat| {
            let q = q.as_quat();
            let v = up.to_z_up(Vec3::new(q.x, q.y, q.z));
            Quat::from_xyzw(v.x, v.y, v.z, q.w).normalize()
        };

        // Markers: world positions; invalid where the world scale is 0.
        let markers = if marker_nodes.is_empty() {
            None
        } else {
            let track_nodes: Vec<usize> = marker_chains.iter().flatten().copied().collect();
            let timing = self.timing(&tracks, &track_nodes, stored_rates.1, marker_nodes.len(), warnings, "markers")?;
            let sampled = self.sample(&tracks, &track_nodes, timing, warnings);
            let labels =
                marker_nodes.iter().map(|&m| names[m].map_or_else(|| format!("node{m}"), str::to_owned)).collect();
            let mut take = MarkerTake::new(timing.rate, labels, timing.frames);
            take.source = Conventions { unit: LengthUnit::Metre, up };
            for f in 0..timing.frames {
                for (k, chain) in marker_chains.iter().enumerate() {
                    let world = chain.iter().fold(Sim::IDENTITY, |acc, &i| acc.then(node_at(&rest, &sampled, i, f)));
                    let p = convert(world.t);
                    if world.s.abs() > 1e-9 && p.is_finite() {
                        take.set_position(f, k, p);
                    }
                }
            }
            Some(take)
        };

        // The skeleton, from the rest pose.
        let n = order.len();
        let mut used_names = HashSet::new();
        let mut copies: HashMap<String, usize> = HashMap::new();
        let mut rest_scale = vec![1.0; n];
        let mut joints = Vec::with_capacity(n);
        for (k, &node) in order.iter().enumerate() {
            let local = joint_chains[k].iter().fold(Sim::IDENTITY, |acc, &i| acc.then(rest[i]));
            let parent_scale = joint_parents[k].map_or(1.0, |p| rest_scale[p]);
            rest_scale[k] = parent_scale * local.s;
            let base = names[node].map_or_else(|| format!("node{node}"), str::to_owned);
            let mut name = base.clone();
            let copy = copies.entry(base.clone()).or_default();
            while !used_names.insert(name.clone()) {
                *copy += 1;
                name = format!("{base}.{copy}");
            }
            if name != base {
                warnings.push(
                    None,
                    format!("joint name `{base}` is used twice; renamed {} `{name}`", self.node_name(node)),
                );
            }
            joints.push(Joint {
                name,
                parent: joint_parents[k],
                offset: convert(local.t * parent_scale),
                end_site: None,
            });
        }
        let skeleton = Skeleton { joints };

        // The motion: each joint's chain composed per frame; a parent's world scale scales
        // its children's translations, as it scales their positions in the file.
        let motion = if n == 0 {
            let frame_rate = markers.as_ref().map_or(DEFAULT_RATE, |m| m.frame_rate);
            Motion { frame_rate, joint_count: 0, rotations: Vec::new(), translations: Vec::new() }
        } else {
            let track_nodes: Vec<usize> = joint_chains.iter().flatten().copied().collect();
            let timing = self.timing(&tracks, &track_nodes, stored_rates.0, n, warnings, "skeleton")?;
            let sampled = self.sample(&tracks, &track_nodes, timing, warnings);
            let mut rotations = Vec::with_capacity(timing.frames * n);
            let mut translations = Vec::with_capacity(timing.frames * n);
            let mut world_scale = vec![1.0; n];
            for f in 0..timing.frames {
                for k in 0..n {
                    let local =
                        joint_chains[k].iter().fold(Sim::IDENTITY, |acc, &i| acc.then(node_at(&rest, &sampled, i, f)));
                    let parent_scale = joint_parents[k].map_or(1.0, |p| world_scale[p]);
                    world_scale[k] = parent_scale * local.s;
                    rotations.push(convert_rot(local.r));
                    translations.push(convert(local.t * parent_scale));
                }
            }
            if !translations.iter().all(|t| t.is_finite()) || !rotations.iter().all(|q| q.is_finite()) {
                return Err(self.parse("the joint transforms overflow".into()));
            }
            Motion { frame_rate: timing.rate, joint_count: n, rotations, translations }
        };
        let (skeleton, motion) = fold_end_sites(skeleton, motion);
        Ok((skeleton, motion, markers))
    }

    /// The first animation's channels by node, and the frame rates it stores.
    fn tracks(&self, warnings: &mut Warnings) -> Result<(Vec<Tracks>, StoredRates), Error> {
        let doc = self.doc;
        let node_count = doc.nodes().len();
        let mut tracks: Vec<Tracks> = (0..node_count).map(|_| Tracks::default()).collect();
        let mut stored_rates = (None, None);
        let animations: Vec<_> = doc.animations().collect();
        if let Some(anim) = animations.first() {
            if animations.len() > 1 {
                let names: Vec<String> = animations[1..]
                    .iter()
                    .map(|a| a.name().map_or_else(|| format!("#{}", a.index()), |n| format!("`{n}`")))
                    .collect();
                warnings.push(
                    None,
                    format!(
                        "the file has {} animations; read the first ({}), not {}",
                        animations.len(),
                        anim.name().map_or_else(|| "#0".to_owned(), |n| format!("`{n}`")),
                        names.join(", ")
                    ),
                );
            }
            stored_rates = stored_frame_rates(anim);
            // gltf's validation skips channel targets, and its accessors panic on bad ones.
            for (c, channel) in doc.as_json().animations[anim.index()].channels.iter().enumerate() {
                let node = channel.target.node.value();
                if node >= node_count {
                    return Err(self.parse(format!(
                        "animation {} channel {c} targets node {node}, which does not exist",
                        anim.index()
                    )));
                }
                if channel.target.path == gltf::json::validation::Checked::Invalid {
                    return Err(
                        self.parse(format!("animation {} channel {c} targets an unknown property", anim.index()))
                    );
                }
            }
            for (c, channel) in anim.channels().enumerate() {
                let node = channel.target().node().index();
                let (slot, width) = match channel.target().property() {
                    Property::Translation => (&mut tracks[node].translation, 3),
                    Property::Rotation => (&mut tracks[node].rotation, 4),
                    Property::Scale => (&mut tracks[node].scale, 3),
                    // Morph target weights are not skeletal motion.
                    Property::MorphTargetWeights => continue,
                };
                if slot.is_none() {
                    *slot = Some(self.curve(anim.index(), c, &channel, width)?);
                }
            }
        }
        Ok((tracks, stored_rates))
    }

    /// Each node's parent, and the nodes in an order where parents come first, checking
    /// that the hierarchy is a forest.
    fn hierarchy(&self) -> Result<(Vec<Option<usize>>, Vec<usize>), Error> {
        let count = self.doc.nodes().len();
        let mut parents: Vec<Option<usize>> = vec![None; count];
        for node in self.doc.nodes() {
            for child in node.children() {
                let c = child.index();
                if let Some(other) = parents[c] {
                    return Err(self.parse(format!(
                        "{} is a child of both node {other} and node {}",
                        self.node_name(c),
                        node.index()
                    )));
                }
                parents[c] = Some(node.index());
            }
        }
        // From the roots down; nodes on a cycle have parents but no root above them.
        let mut top_down: Vec<usize> = (0..count).filter(|&i| parents[i].is_none()).collect();
        let mut at = 0;
        while let Some(&i) = top_down.get(at) {
            top_down.extend(self.doc.as_json().nodes[i].children.iter().flatten().map(|c| c.value()));
            at += 1;
        }
        if top_down.len() < count {
            let mut reached = vec![false; count];
            for &i in &top_down {
                reached[i] = true;
            }
            let on_cycle = reached.iter().position(|r| !r).unwrap_or(0);
            return Err(self.parse(format!("the node hierarchy has a cycle through {}", self.node_name(on_cycle))));
        }
        Ok((parents, top_down))
    }

    /// Which nodes the default (or first) scene holds; all of them when there is no scene.
    fn scene_nodes(&self) -> Vec<bool> {
        let count = self.doc.nodes().len();
        let Some(scene) = self.doc.default_scene().or_else(|| self.doc.scenes().next()) else {
            return vec![true; count];
        };
        let mut seen = vec![false; count];
        let mut stack: Vec<gltf::Node> = scene.nodes().collect();
        while let Some(node) = stack.pop() {
            if !std::mem::replace(&mut seen[node.index()], true) {
                stack.extend(node.children());
            }
        }
        seen
    }

    /// The rest transform (TRS, or decomposed matrix) of every `relevant` node; identity
    /// for the others, which nothing reads.
    fn rest_transforms(&self, relevant: &[bool], warnings: &mut Warnings) -> Result<Vec<Sim>, Error> {
        self.doc
            .nodes()
            .map(|node| {
                let i = node.index();
                if !relevant[i] {
                    return Ok(Sim::IDENTITY);
                }
                let (t, r, s) = node.transform().decomposed();
                if !t.iter().chain(&r).chain(&s).all(|v| v.is_finite()) {
                    return Err(self.parse(format!("{} has a transform that is not finite", self.node_name(i))));
                }
                let s = DVec3::from_array(s.map(f64::from));
                let (mean, uniform) = uniform(s);
                if !uniform {
                    warnings
                        .push(None, format!("{} has a non-uniform scale {s}; used its mean {mean}", self.node_name(i)));
                }
                Ok(Sim { r: quat(r.map(f64::from)), s: mean, t: DVec3::from_array(t.map(f64::from)) })
            })
            .collect()
    }

    /// The frames covering the keys of these nodes' channels, at the rate their spacing
    /// shows (`stored`, the rate our writer records, where it agrees).
    fn timing(
        &self,
        tracks: &[Tracks],
        nodes: &[usize],
        stored: Option<f64>,
        per_frame: usize,
        warnings: &mut Warnings,
        what: &str,
    ) -> Result<Timing, Error> {
        let curves: Vec<&Curve> = nodes.iter().flat_map(|&n| tracks[n].curves()).collect();
        let (mut start, mut end) = (f64::INFINITY, f64::NEG_INFINITY);
        for c in &curves {
            start = start.min(c.times[0] as f64);
            end = end.max(c.times[c.times.len() - 1] as f64);
        }
        let Some(spacing) = key_spacing(&curves) else {
            let rate = stored.unwrap_or(DEFAULT_RATE);
            if stored.is_none() {
                let why = if curves.is_empty() { "no animation" } else { "a single keyframe" };
                warnings.push(None, format!("{why} for the {what}: read one frame, at an assumed {rate} fps"));
            }
            return Ok(Timing { start: if start.is_finite() { start } else { 0.0 }, rate, frames: 1 });
        };
        let estimate = 1.0 / spacing;
        let near = |r: f64| (r / estimate - 1.0).abs() < 1e-3;
        let rate = match stored.filter(|&r| near(r)) {
            Some(r) => r,
            None => {
                let rate = COMMON_RATES
                    .into_iter()
                    .filter(|&r| near(r))
                    .min_by(|a, b| (a - estimate).abs().total_cmp(&(b - estimate).abs()))
                    .unwrap_or(estimate);
                warnings.push(
                    None,
                    format!("the file stores no frame rate for the {what}: read {rate} fps from the keyframe spacing"),
                );
                rate
            }
        };
        let frames = ((end - start) * rate).round() + 1.0;
        // Frames cost memory that keys do not, so a few keys far apart must not make a
        // small file ask for billions of them.
        let keys: usize = curves.iter().map(|c| c.times.len()).sum();
        let most = (100 * keys + 10_000).min(MAX_TRANSFORMS / per_frame.max(1));
        if !(frames.is_finite() && frames <= most as f64) {
            return Err(Error::Limit {
                format: self.format,
                reason: format!(
                    "{frames} frames at {rate} fps ({start} s to {end} s) for the {what}, from {keys} keys, are too many"
                ),
            });
        }
        Ok(Timing { start, rate, frames: frames as usize })
    }

    /// The animated properties of `nodes` in every frame.
    fn sample(
        &self,
        tracks: &[Tracks],
        nodes: &[usize],
        timing: Timing,
        warnings: &mut Warnings,
    ) -> HashMap<usize, Sampled> {
        let mut out = HashMap::new();
        for &n in nodes {
            let t = &tracks[n];
            if t.curves().next().is_none() || out.contains_key(&n) {
                continue;
            }
            let vec3 = |v: [f64; 4]| DVec3::new(v[0], v[1], v[2]);
            let mut all_uniform = true;
            let sampled = Sampled {
                translation: t.translation.as_ref().map(|c| sample_curve(c, timing, false).map(vec3).collect()),
                rotation: t.rotation.as_ref().map(|c| sample_curve(c, timing, true).map(quat).collect()),
                scale: t.scale.as_ref().map(|c| {
                    sample_curve(c, timing, false)
                        .map(|v| {
                            let (mean, uniform) = uniform(vec3(v));
                            all_uniform &= uniform;
                            mean
                        })
                        .collect()
                }),
            };
            if !all_uniform {
                warnings.push(None, format!("{} has an animated non-uniform scale; used its mean", self.node_name(n)));
            }
            out.insert(n, sampled);
        }
        out
    }
}

/// Node `i`'s transform in frame `f`.
fn node_at(rest: &[Sim], sampled: &HashMap<usize, Sampled>, i: usize, f: usize) -> Sim {
    let mut sim = rest[i];
    if let Some(s) = sampled.get(&i) {
        if let Some(t) = &s.translation {
            sim.t = t[f];
        }
        if let Some(r) = &s.rotation {
            sim.r = r[f];
        }
        if let Some(v) = &s.scale {
            sim.s = v[f];
        }
    }
    sim
}

/// A scale vector's mean, and whether the vector is uniform (to 0.01%).
fn uniform(s: DVec3) -> (f64, bool) {
    let mean = (s.x + s.y + s.z) / 3.0;
    (mean, (s - DVec3::splat(mean)).abs().max_element() <= 1e-4 * mean.abs().max(1e-9))
}

/// A unit quaternion from glTF's `[x, y, z, w]` (identity where the values have no length).
fn quat(v: [f64; 4]) -> DQuat {
    let q = DQuat::from_xyzw(v[0], v[1], v[2], v[3]);
    let len = q.length();
    if len > 1e-12 { q / len } else { DQuat::IDENTITY }
}

/// The exact rates our writer stores in the animation's extras: (skeleton, markers).
fn stored_frame_rates(anim: &gltf::Animation) -> StoredRates {
    type Extras = HashMap<String, Box<gltf::json::extras::RawValue>>;
    let Some(raw) = anim.extras() else { return (None, None) };
    let Ok(extras) = gltf::json::deserialize::from_str::<Extras>(raw.get()) else { return (None, None) };
    // Parsed from the text by the standard library, which rounds correctly (serde_json's
    // default float parsing may be one ulp off).
    let rate =
        |key: &str| extras.get(key).and_then(|v| v.get().parse::<f64>().ok()).filter(|r| r.is_finite() && *r > 0.0);
    (rate(EXTRA_FRAME_RATE), rate(EXTRA_MARKER_FRAME_RATE))
}

/// The most common spacing of consecutive keyframe times, refined as the mean of the
/// spacings within 0.2% of it; `None` when no curve has two distinct times.
fn key_spacing(curves: &[&Curve]) -> Option<f64> {
    let deltas =
        || curves.iter().flat_map(|c| c.times.windows(2).map(|w| w[1] as f64 - w[0] as f64)).filter(|&d| d > 0.0);
    // Spacings jitter with f32 rounding: count them in 0.05% wide logarithmic bins.
    let mut bins: HashMap<i64, usize> = HashMap::new();
    for d in deltas() {
        *bins.entry((d.ln() * 2000.0).round() as i64).or_default() += 1;
    }
    let (&bin, _) = bins.iter().max_by(|a, b| a.1.cmp(b.1).then(b.0.cmp(a.0)))?;
    let center = (bin as f64 / 2000.0).exp();
    let (sum, count) =
        deltas().filter(|d| (d / center - 1.0).abs() < 2e-3).fold((0.0, 0usize), |(s, n), d| (s + d, n + 1));
    Some(sum / count as f64)
}

/// A curve's value at every frame (`[x, y, z, 0]` for vectors), interpolated as the
/// curve says: a key within a hundredth of a frame of a frame's time is that frame's
/// value, so keys written at f32 frame times read back exactly.
fn sample_curve(c: &Curve, timing: Timing, rotation: bool) -> impl Iterator<Item = [f64; 4]> + '_ {
    let eps = 0.01 / timing.rate;
    let n = c.times.len();
    let cubic = c.interpolation == Interpolation::CubicSpline;
    let w = c.width;
    let value = move |k: usize, part: usize| {
        let at = if cubic { (3 * k + part) * w } else { k * w };
        let mut v = [0.0; 4];
        for (d, s) in v.iter_mut().zip(&c.values[at..at + w]) {
            *d = *s as f64;
        }
        v
    };
    let mut k = 0;
    (0..timing.frames).map(move |f| {
        let t = timing.start + f as f64 / timing.rate;
        while k + 1 < n && c.times[k + 1] as f64 <= t + eps {
            k += 1;
        }
        let tk = c.times[k] as f64;
        if k + 1 == n || t <= tk + eps || c.interpolation == Interpolation::Step {
            return value(k, 1);
        }
        let dt = c.times[k + 1] as f64 - tk;
        let u = ((t - tk) / dt).clamp(0.0, 1.0);
        let (a, b) = (value(k, 1), value(k + 1, 1));
        if cubic {
            let (m0, m1) = (value(k, 2), value(k + 1, 0));
            let (u2, u3) = (u * u, u * u * u);
            let h = [2.0 * u3 - 3.0 * u2 + 1.0, (u3 - 2.0 * u2 + u) * dt, -2.0 * u3 + 3.0 * u2, (u3 - u2) * dt];
            [0, 1, 2, 3].map(|i| h[0] * a[i] + h[1] * m0[i] + h[2] * b[i] + h[3] * m1[i])
        } else if rotation {
            quat(a).slerp(quat(b), u).to_array()
        } else {
            [0, 1, 2, 3].map(|i| a[i] + (b[i] - a[i]) * u)
        }
    })
}

/// Leaf joints named after their parent plus `_end` whose translation never leaves their
/// rest offset (how this writer, the FBX one and Blender store bone tips) become their
/// parent's end site.
fn fold_end_sites(skeleton: Skeleton, motion: Motion) -> (Skeleton, Motion) {
    let n = skeleton.joints.len();
    let frames = motion.translations.len().checked_div(n).unwrap_or(0);
    let mut has_child = vec![false; n];
    for j in &skeleton.joints {
        if let Some(p) = j.parent {
            has_child[p] = true;
        }
    }
    let is_tip = |k: usize| {
        let j = &skeleton.joints[k];
        let Some(p) = j.parent else { return false };
        !has_child[k]
            && skeleton.joints[p].end_site.is_none()
            && j.name.strip_suffix(super::END_SUFFIX) == Some(skeleton.joints[p].name.as_str())
            && (0..frames).all(|f| (motion.translations[f * n + k] - j.offset).abs().max_element() <= 1e-6)
    };
    let tips: Vec<bool> = (0..n).map(is_tip).collect();
    if !tips.contains(&true) {
        return (skeleton, motion);
    }
    // New index of each kept joint.
    let mut index = vec![usize::MAX; n];
    let mut kept = 0;
    for k in 0..n {
        if !tips[k] {
            index[k] = kept;
            kept += 1;
        }
    }
    let mut joints: Vec<Joint> = Vec::with_capacity(kept);
    for (k, j) in skeleton.joints.iter().enumerate() {
        if !tips[k] {
            joints.push(Joint { parent: j.parent.map(|p| index[p]), ..j.clone() });
        }
    }
    for (k, j) in skeleton.joints.iter().enumerate() {
        if tips[k] {
            let p = index[j.parent.expect("a tip has a parent")];
            joints[p].end_site = Some(j.offset);
        }
    }
    fn keep<T: Copy>(v: &[T], tips: &[bool]) -> Vec<T> {
        v.iter().enumerate().filter(|(i, _)| !tips[i % tips.len()]).map(|(_, x)| *x).collect()
    }
    let motion = Motion {
        frame_rate: motion.frame_rate,
        joint_count: kept,
        rotations: keep(&motion.rotations, &tips),
        translations: keep(&motion.translations, &tips),
    };
    (Skeleton { joints }, motion)
}
