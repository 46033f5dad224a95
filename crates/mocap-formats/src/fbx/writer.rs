//! The binary FBX 7.4 scene writer: skeleton as LimbNode models with a bind pose, motion
//! as one animation stack of linear Euler and translation curves, markers as animated nulls.

use super::nodes::{self, Node, Prop};
use crate::{Error, Format, Scene, WriteOptions};
use mocap_core::{LengthUnit, MarkerTake, Motion, Quat, Skeleton, UpAxis, Vec3};
use std::io::{Seek, Write};
use std::sync::Arc;

/// FBX time units ("ktime") per second in files before 7.7.
const KTIME_PER_SECOND: f64 = 46_186_158_000.0;

/// The FBX version written.
const VERSION: u32 = 7400;

/// The animation stack (take) name.
const TAKE: &str = "take";

/// Name of the null that groups the marker nulls.
const MARKERS_GROUP: &str = "Markers";

/// Key flags of a linear key as Blender writes them: interpolation linear (bit 2) plus
/// tangent-mode bits that only matter for cubic keys.
const LINEAR_KEY_FLAGS: i32 = 1 << 2 | 1 << 8 | 1 << 13 | 1 << 14;

/// Key attribute data Blender writes with [`LINEAR_KEY_FLAGS`] (weights and velocities
/// packed as floats, 9.42e-30 as a float; unused by linear keys).
const KEY_ATTR_DATA: [f32; 4] = [0.0, 0.0, f32::from_bits(0x0F3F_0F3F), 0.0];

/// FBX `TimeMode` values of the standard rates (FbxTime::EMode); anything else is written
/// as custom (14) with `CustomFrameRate`.
const TIME_MODES: [(f64, i32); 11] = [
    (120.0, 1),
    (100.0, 2),
    (60.0, 3),
    (50.0, 4),
    (48.0, 5),
    (30.0, 6),
    (25.0, 10),
    (24.0, 11),
    (1000.0, 12),
    (96.0, 15),
    (72.0, 16),
];
const TIME_MODE_CUSTOM: i32 = 14;

/// Writes a scene as binary FBX 7.4; see the module documentation for what goes where.
pub(crate) fn write(scene: &Scene, out: &mut (impl Write + Seek), options: &WriteOptions) -> Result<(), Error> {
    let unsupported = |reason: String| Error::Unsupported { format: Format::Fbx, reason };
    // An empty skeleton is no skeleton: what the reader gives for a file of markers only.
    let scene = Scene { skeleton: scene.skeleton.filter(|(s, m)| !(s.is_empty() && m.joint_count == 0)), ..*scene };
    if scene.skeleton.is_none() && scene.markers.is_none() {
        return Err(unsupported("the scene has neither a skeleton nor markers".into()));
    }
    if let Some((skeleton, motion)) = scene.skeleton {
        if skeleton.is_empty() {
            return Err(unsupported("the skeleton has no joints".into()));
        }
        motion.check(skeleton).map_err(|e| unsupported(e.0))?;
    }
    if let Some(take) = scene.markers {
        take.check().map_err(unsupported)?;
    }
    let space = Space::new(options.unit.unwrap_or(LengthUnit::Centimetre), options.up.unwrap_or(UpAxis::Y));
    // One rate for the file: the motion's, else the markers'. Key times are each
    // channel's own, so markers at another rate still keep their timing.
    let rate = scene.skeleton.map_or_else(|| scene.markers.map_or(0.0, |t| t.frame_rate), |(_, m)| m.frame_rate);

    let mut doc = Document { next_id: 1000, ..Default::default() };
    let stack = doc.id();
    let layer = doc.id();
    doc.connect(layer, stack, None);
    let mut duration = 0.0f64;
    if let Some((skeleton, motion)) = scene.skeleton {
        duration = duration.max(last_frame_time(motion.frame_count(), motion.frame_rate));
        doc.skeleton(skeleton, motion, space, layer);
    }
    if let Some(take) = scene.markers {
        duration = duration.max(last_frame_time(take.frames, take.frame_rate));
        doc.markers(take, space, layer);
    }
    let stop = ktime(duration);
    let definitions = definitions(&doc, scene.skeleton.is_some());

    let mut objects = std::mem::take(&mut doc.attributes);
    objects.append(&mut doc.models);
    objects.extend(doc.pose.take());
    objects.push(
        Node::new("AnimationStack", vec![Prop::I64(stack), name_class(TAKE, "AnimStack"), "".into()]).with(properties(
            ["LocalStart", "LocalStop", "ReferenceStart", "ReferenceStop"]
                .into_iter()
                .zip([0, stop, 0, stop])
                .map(|(n, t)| p(n, "KTime", "Time", "", vec![Prop::I64(t)])),
        )),
    );
    objects.push(Node::new("AnimationLayer", vec![Prop::I64(layer), name_class("BaseLayer", "AnimLayer"), "".into()]));
    objects.append(&mut doc.curve_nodes);
    objects.append(&mut doc.curves);

    let top = vec![
        header_extension(),
        Node::value("FileId", Prop::Raw(nodes::FILE_ID.to_vec())),
        Node::value("CreationTime", nodes::CREATION_TIME),
        Node::value("Creator", creator().as_str()),
        global_settings(&space, rate, stop),
        documents(doc.id()),
        Node::new("References", vec![]),
        definitions,
        Node::new("Objects", vec![]).with_all(objects),
        Node::new("Connections", vec![]).with_all(doc.connections),
        Node::new("Takes", vec![]).with(Node::value("Current", TAKE)).with(
            Node::value("Take", TAKE)
                .with(Node::value("FileName", format!("{TAKE}.tak").as_str()))
                .with(Node::new("LocalTime", vec![Prop::I64(0), Prop::I64(stop)]))
                .with(Node::new("ReferenceTime", vec![Prop::I64(0), Prop::I64(stop)])),
        ),
    ];
    nodes::write_file(&top, VERSION, out)
}

fn last_frame_time(frames: usize, rate: f64) -> f64 {
    frames.saturating_sub(1) as f64 / rate
}

fn ktime(seconds: f64) -> i64 {
    (seconds * KTIME_PER_SECOND).round() as i64
}

/// The file's unit and axes, and the conversion from ours into them.
#[derive(Clone, Copy)]
struct Space {
    unit: LengthUnit,
    up: UpAxis,
}

impl Space {
    fn new(unit: LengthUnit, up: UpAxis) -> Space {
        Space { unit, up }
    }

    /// A point or offset in file axes and units.
    fn point(&self, v: Vec3) -> [f64; 3] {
        let p = self.up.from_z_up(v);
        let s = 1.0 / self.unit.metres();
        [p.x as f64 * s, p.y as f64 * s, p.z as f64 * s]
    }

    /// A rotation in file axes, as an f64 unit quaternion `[w, x, y, z]`. The axis change
    /// is a proper rotation R, so the file rotation R·q·R⁻¹ is q with its vector part
    /// turned by R (the same change of basis as the BVH writer).
    fn rotation(&self, q: Quat) -> [f64; 4] {
        let v = self.up.from_z_up(Vec3::new(q.x, q.y, q.z));
        let q = [q.w as f64, v.x as f64, v.y as f64, v.z as f64];
        let n = q.iter().map(|c| c * c).sum::<f64>().sqrt();
        // A zero or non-finite quaternion is no rotation: write the rest orientation.
        if n > 0.0 && n.is_finite() { q.map(|c| c / n) } else { [1.0, 0.0, 0.0, 0.0] }
    }

    /// `(axis, sign)` in the file of one of our axes (as ufbx and the FBX SDK define
    /// `UpAxis`/`FrontAxis`/`CoordAxis`: indices 0..3 with a ±1 sign).
    fn axis(&self, ours: Vec3) -> (i32, i32) {
        let f = self.up.from_z_up(ours);
        let i = f.abs().max_position();
        (i as i32, if f[i] > 0.0 { 1 } else { -1 })
    }
}

/// Euler angles `[x, y, z]` in radians of the FBX `eEulerXYZ` order, R = Rz(z)·Ry(y)·Rx(x)
/// (X applied first), with y in [-π/2, π/2].
///
/// z comes from the first column `(cos z cos y, sin z cos y, -sin y)`; then
/// Rz(-z)·R = Ry(y)·Rx(x), whose second row `[0, cos x, -sin x]` gives x and whose first
/// column `[cos y, 0, -sin y]` gives y. Both are unit-length pairs, so the angles rebuild R
/// to rounding even at gimbal lock (y = ±π/2), where z is arbitrary and x absorbs the rest.
fn euler_xyz(q: [f64; 4]) -> [f64; 3] {
    let m = matrix(q);
    let z = m[1][0].atan2(m[0][0]);
    let (s, c) = z.sin_cos();
    let n00 = c * m[0][0] + s * m[1][0];
    let n11 = -s * m[0][1] + c * m[1][1];
    let n12 = -s * m[0][2] + c * m[1][2];
    [(-n12).atan2(n11), (-m[2][0]).atan2(n00), z]
}

/// The rotation matrix of a unit quaternion `[w, x, y, z]`, row-major.
fn matrix(q: [f64; 4]) -> [[f64; 3]; 3] {
    let [w, x, y, z] = q;
    [
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
        [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
        [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
    ]
}

/// Of the two XYZ Euler triples of a rotation, `a` and `(x + 180, 180 - y, z + 180)`, each
/// shifted by whole turns, the one closest to `prev` (all in degrees), so that curves
/// interpolated between frames never swing through a spurious full turn.
fn unwrap_euler(a: [f64; 3], prev: [f64; 3]) -> [f64; 3] {
    let near = |v: f64, p: f64| v + 360.0 * ((p - v) / 360.0).round();
    let pick = |c: [f64; 3]| {
        let c = [near(c[0], prev[0]), near(c[1], prev[1]), near(c[2], prev[2])];
        let d: f64 = (0..3).map(|i| (c[i] - prev[i]).abs()).sum();
        (c, d)
    };
    let (c1, d1) = pick(a);
    let (c2, d2) = pick([a[0] + 180.0, 180.0 - a[1], a[2] + 180.0]);
    if d2 < d1 { c2 } else { c1 }
}

/// Objects and connections gathered for the file; curves borrow the scene (`'a`) and are
/// made as they are written.
#[derive(Default)]
struct Document<'a> {
    next_id: i64,
    attributes: Vec<Node<'a>>,
    models: Vec<Node<'a>>,
    pose: Option<Node<'a>>,
    curve_nodes: Vec<Node<'a>>,
    curves: Vec<Node<'a>>,
    connections: Vec<Node<'a>>,
}

/// One curve's values, frame by frame, made when the file is written.
type Curve<'a> = Box<dyn Fn() -> Vec<f32> + Send + Sync + 'a>;

/// Every curve's key times: frame `f` at `f / rate` seconds, shared by the curves of a
/// channel group (see [`Prop::Shared`]).
fn key_times(frames: usize, rate: f64) -> Arc<Prop<'static>> {
    Arc::new(Prop::I64s((0..frames).map(|f| ktime(f as f64 / rate)).collect()))
}

/// An animated property of a model: its curve node name, the property it drives and its
/// channels.
struct Channel {
    node_name: &'static str,
    property: &'static str,
    items: &'static [&'static str],
}

const TRANSLATION: Channel = Channel { node_name: "T", property: "Lcl Translation", items: &["d|X", "d|Y", "d|Z"] };
const ROTATION: Channel = Channel { node_name: "R", property: "Lcl Rotation", items: &["d|X", "d|Y", "d|Z"] };
const VISIBILITY: Channel = Channel { node_name: "Visibility", property: "Visibility", items: &["d|Visibility"] };

impl<'a> Document<'a> {
    fn id(&mut self) -> i64 {
        self.next_id += 1;
        self.next_id
    }

    /// `child` to `parent` (object to object), or to one of the parent's properties.
    fn connect(&mut self, child: i64, parent: i64, property: Option<&str>) {
        let mut props = vec![if property.is_some() { "OP" } else { "OO" }.into(), Prop::I64(child), Prop::I64(parent)];
        props.extend(property.map(Prop::from));
        self.connections.push(Node::new("C", props));
    }

    /// A model with its node attribute; returns the model's id.
    fn model(&mut self, name: &str, kind: &str, parent: i64, translation: [f64; 3], animated: [bool; 3]) -> i64 {
        let (model, attribute) = (self.id(), self.id());
        let flags = |a: bool| if a { "A+" } else { "A" };
        let mut props = vec![
            p("RotationOrder", "enum", "", "", vec![Prop::I32(0)]),
            p("InheritType", "enum", "", "", vec![Prop::I32(1)]),
            p("DefaultAttributeIndex", "int", "Integer", "", vec![Prop::I32(0)]),
            p("Lcl Translation", "Lcl Translation", "", flags(animated[0]), translation.map(Prop::F64).to_vec()),
            p("Lcl Rotation", "Lcl Rotation", "", flags(animated[1]), vec![Prop::F64(0.0); 3]),
            p("Lcl Scaling", "Lcl Scaling", "", "A", vec![Prop::F64(1.0); 3]),
        ];
        if animated[2] {
            props.push(p("Visibility", "Visibility", "", "A+", vec![Prop::F64(1.0)]));
        }
        self.models.push(
            Node::new("Model", vec![Prop::I64(model), name_class(name, "Model"), kind.into()])
                .with(Node::value("Version", 232i32))
                .with(properties(props))
                .with(Node::value("MultiLayer", 0i32))
                .with(Node::value("MultiTake", 0i32))
                .with(Node::new("Shading", vec![Prop::Bool(true)]))
                .with(Node::value("Culling", "CullingOff")),
        );
        let (attr_class, flags) = if kind == "LimbNode" { ("LimbNode", "Skeleton") } else { ("Null", "Null") };
        self.attributes.push(
            Node::new(
                "NodeAttribute",
                vec![Prop::I64(attribute), name_class(name, "NodeAttribute"), attr_class.into()],
            )
            .with(Node::value("TypeFlags", flags)),
        );
        self.connect(attribute, model, None);
        self.connect(model, parent, None);
        model
    }

    /// One curve node driving `channel` of `model` over `frames` keys at `times`, with a
    /// linear curve per item: `values[item]`, starting at `defaults[item]`.
    #[allow(clippy::too_many_arguments)]
    fn animate(
        &mut self,
        layer: i64,
        model: i64,
        channel: &Channel,
        times: &Arc<Prop<'static>>,
        frames: usize,
        defaults: &[f64],
        values: Vec<Curve<'a>>,
    ) {
        let node = self.id();
        self.curve_nodes.push(
            Node::new(
                "AnimationCurveNode",
                vec![Prop::I64(node), name_class(channel.node_name, "AnimCurveNode"), "".into()],
            )
            .with(properties(
                channel.items.iter().zip(defaults).map(|(item, &d)| p(item, "Number", "", "A", vec![Prop::F64(d)])),
            )),
        );
        self.connect(node, layer, None);
        self.connect(node, model, Some(channel.property));
        for ((item, values), &default) in channel.items.iter().zip(values).zip(defaults) {
            let curve = self.id();
            self.curves.push(
                Node::new("AnimationCurve", vec![Prop::I64(curve), name_class("", "AnimCurve"), "".into()])
                    .with(Node::value("Default", default))
                    .with(Node::value("KeyVer", 4008i32))
                    .with(Node::value("KeyTime", Prop::Shared(Arc::clone(times))))
                    .with(Node::value("KeyValueFloat", Prop::Lazy(Arc::new(move || Prop::F32s(values())))))
                    .with(Node::value("KeyAttrFlags", Prop::I32s(vec![LINEAR_KEY_FLAGS])))
                    .with(Node::value("KeyAttrDataFloat", Prop::F32s(KEY_ATTR_DATA.to_vec())))
                    .with(Node::value("KeyAttrRefCount", Prop::I32s(vec![frames as i32]))),
            );
            self.connect(curve, node, Some(item));
        }
    }

    fn skeleton(&mut self, skeleton: &Skeleton, motion: &'a Motion, space: Space, layer: i64) {
        let n = skeleton.len();
        let frames = motion.frame_count();
        let times = key_times(frames, motion.frame_rate);
        let rest = skeleton.rest_positions();
        let mut ids = Vec::with_capacity(n);
        let mut pose_nodes = Vec::with_capacity(n);
        // Rest orientations are identity, so a bind matrix is a translation to the rest
        // position (column-major, translation in the last column).
        let bind = |id: i64, at: Vec3| {
            let [x, y, z] = space.point(at);
            Node::new("PoseNode", vec![]).with(Node::value("Node", id)).with(Node::value(
                "Matrix",
                Prop::F64s(vec![1., 0., 0., 0., 0., 1., 0., 0., 0., 0., 1., 0., x, y, z, 1.]),
            ))
        };
        for (j, joint) in skeleton.joints.iter().enumerate() {
            // Translation curves only where needed: the root, and joints whose translation
            // leaves the rest offset (as the BVH writer decides position channels).
            let moves = joint.parent.is_none()
                || (0..frames).any(|f| (motion.translations[f * n + j] - joint.offset).abs().max_element() > 1e-6);
            let parent = joint.parent.map_or(0, |p| ids[p]);
            let name = clean_name(&joint.name, "joint", j);
            let id = self.model(
                &name,
                "LimbNode",
                parent,
                space.point(joint.offset),
                [moves && frames > 0, frames > 0, false],
            );
            ids.push(id);
            pose_nodes.push(bind(id, rest[j]));
            let tip = super::end_site_name(&name);
            // A tip is a leaf bone, unless a joint already has that name.
            if let Some(end) = joint.end_site
                && skeleton.index(&tip).is_none()
            {
                let tip_id = self.model(&tip, "LimbNode", id, space.point(end), [false; 3]);
                pose_nodes.push(bind(tip_id, rest[j] + end));
            }
            if frames == 0 {
                continue;
            }
            if moves {
                let translation = move |axis: usize| -> Curve<'a> {
                    Box::new(move || {
                        (0..frames).map(|f| space.point(motion.translations[f * n + j])[axis] as f32).collect()
                    })
                };
                let first = space.point(motion.translations[j]).map(|v| f64::from(v as f32));
                self.animate(layer, id, &TRANSLATION, &times, frames, &first, (0..3).map(translation).collect());
            }
            // Each frame's angles are unwrapped against the previous frame's, so an axis's
            // curve runs through all three.
            let angles = move |f: usize| euler_xyz(space.rotation(motion.rotations[f * n + j])).map(f64::to_degrees);
            let rotation = move |axis: usize| -> Curve<'a> {
                Box::new(move || {
                    let mut prev: Option<[f64; 3]> = None;
                    (0..frames)
                        .map(|f| {
                            let a = prev.map_or(angles(f), |p| unwrap_euler(angles(f), p));
                            prev = Some(a);
                            a[axis] as f32
                        })
                        .collect()
                })
            };
            let first = angles(0).map(|v| f64::from(v as f32));
            self.animate(layer, id, &ROTATION, &times, frames, &first, (0..3).map(rotation).collect());
        }
        self.pose = Some(
            Node::new("Pose", vec![Prop::I64(self.id()), name_class("BindPose", "Pose"), "BindPose".into()])
                .with(Node::value("Type", "BindPose"))
                .with(Node::value("Version", 100i32))
                .with(Node::value("NbPoseNodes", pose_nodes.len() as i32))
                .with_all(pose_nodes),
        );
    }

    fn markers(&mut self, take: &'a MarkerTake, space: Space, layer: i64) {
        let group = self.model(MARKERS_GROUP, "Null", 0, [0.0; 3], [false; 3]);
        let count = take.labels.len();
        let frames = take.frames;
        let times = key_times(frames, take.frame_rate);
        for (m, label) in take.labels.iter().enumerate() {
            let valid = move |f: usize| take.valid[f * count + m];
            // Unmeasured frames hold the last measured position (the first one before any
            // was measured), so the curve stays where the marker was last seen; a
            // visibility curve says which frames were measured.
            let first = (0..frames).find(|&f| valid(f));
            let start = first.map_or(Vec3::ZERO, |f| take.positions[f * count + m]);
            let position = move |axis: usize| -> Curve<'a> {
                Box::new(move || {
                    let mut held = start;
                    (0..frames)
                        .map(|f| {
                            if valid(f) {
                                held = take.positions[f * count + m];
                            }
                            space.point(held)[axis] as f32
                        })
                        .collect()
                })
            };
            let occluded = (0..frames).any(|f| !valid(f));
            let name = clean_name(label, "marker", m);
            let start = space.point(start).map(|v| f64::from(v as f32));
            let id = self.model(&name, "Null", group, start, [frames > 0, false, occluded && frames > 0]);
            if frames == 0 {
                continue;
            }
            self.animate(layer, id, &TRANSLATION, &times, frames, &start, (0..3).map(position).collect());
            if occluded {
                let visible: Curve<'a> =
                    Box::new(move || (0..frames).map(|f| if valid(f) { 1.0 } else { 0.0 }).collect());
                let first = if valid(0) { 1.0 } else { 0.0 };
                self.animate(layer, id, &VISIBILITY, &times, frames, &[first], vec![visible]);
            }
        }
    }
}

/// A name FBX can hold: no NUL or 0x01 (they form the name/class separator), not empty.
fn clean_name(name: &str, kind: &str, index: usize) -> String {
    if name.is_empty() {
        return format!("{kind}{index}");
    }
    name.replace(['\0', '\x01'], "_")
}

/// `name` + `\0\x01` + `class`: how binary FBX spells an object's name.
fn name_class(name: &str, class: &str) -> Prop<'static> {
    let mut s = name.as_bytes().to_vec();
    s.extend_from_slice(b"\x00\x01");
    s.extend_from_slice(class.as_bytes());
    Prop::Str(s)
}

/// A `P` record of a `Properties70` block.
fn p(name: &str, kind: &str, label: &str, flags: &str, values: Vec<Prop<'static>>) -> Node<'static> {
    let mut props = vec![name.into(), kind.into(), label.into(), flags.into()];
    props.extend(values);
    Node::new("P", props)
}

fn properties<'a>(props: impl IntoIterator<Item = Node<'a>>) -> Node<'a> {
    Node::new("Properties70", vec![]).with_all(props)
}

fn creator() -> String {
    format!("mocap-formats {}", env!("CARGO_PKG_VERSION"))
}

fn header_extension() -> Node<'static> {
    let stamp = [
        ("Version", 1000),
        ("Year", 1970),
        ("Month", 1),
        ("Day", 1),
        ("Hour", 10),
        ("Minute", 0),
        ("Second", 0),
        ("Millisecond", 0),
    ];
    let app = |prefix: &str| {
        let mut v = vec![
            p(prefix, "Compound", "", "", vec![]),
            p(&format!("{prefix}|ApplicationVendor"), "KString", "", "", vec!["mocap".into()]),
            p(&format!("{prefix}|ApplicationName"), "KString", "", "", vec!["mocap-formats".into()]),
            p(&format!("{prefix}|ApplicationVersion"), "KString", "", "", vec![env!("CARGO_PKG_VERSION").into()]),
            p(&format!("{prefix}|DateTime_GMT"), "DateTime", "", "", vec!["01/01/1970 10:00:00.000".into()]),
        ];
        if prefix == "Original" {
            v.push(p("Original|FileName", "KString", "", "", vec!["".into()]));
        }
        v
    };
    let meta = ["Title", "Subject", "Author", "Keywords", "Revision", "Comment"].map(|k| Node::value(k, ""));
    let mut info_props = vec![
        p("DocumentUrl", "KString", "Url", "", vec!["".into()]),
        p("SrcDocumentUrl", "KString", "Url", "", vec!["".into()]),
    ];
    info_props.extend(app("Original"));
    info_props.extend(app("LastSaved"));
    Node::new("FBXHeaderExtension", vec![])
        .with(Node::value("FBXHeaderVersion", 1003i32))
        .with(Node::value("FBXVersion", VERSION as i32))
        .with(Node::value("EncryptionType", 0i32))
        .with(Node::new("CreationTimeStamp", vec![]).with_all(stamp.map(|(k, v)| Node::value(k, v))))
        .with(Node::value("Creator", creator().as_str()))
        .with(
            Node::new("SceneInfo", vec![name_class("GlobalInfo", "SceneInfo"), "UserData".into()])
                .with(Node::value("Type", "UserData"))
                .with(Node::value("Version", 100i32))
                .with(Node::new("MetaData", vec![]).with(Node::value("Version", 100i32)).with_all(meta))
                .with(properties(info_props)),
        )
}

fn global_settings(space: &Space, rate: f64, stop: i64) -> Node<'static> {
    // Our right, up and front (X, Z, -Y) as the file names them.
    let (coord, coord_sign) = space.axis(Vec3::X);
    let (up, up_sign) = space.axis(Vec3::Z);
    let (front, front_sign) = space.axis(Vec3::NEG_Y);
    let unit_cm = space.unit.metres() * 100.0;
    let mode = TIME_MODES.iter().find(|(r, _)| *r == rate).map_or(TIME_MODE_CUSTOM, |&(_, m)| m);
    let int = |name: &str, v: i32| p(name, "int", "Integer", "", vec![Prop::I32(v)]);
    Node::new("GlobalSettings", vec![]).with(Node::value("Version", 1000i32)).with(properties([
        int("UpAxis", up),
        int("UpAxisSign", up_sign),
        int("FrontAxis", front),
        int("FrontAxisSign", front_sign),
        int("CoordAxis", coord),
        int("CoordAxisSign", coord_sign),
        int("OriginalUpAxis", up),
        int("OriginalUpAxisSign", up_sign),
        p("UnitScaleFactor", "double", "Number", "", vec![Prop::F64(unit_cm)]),
        p("OriginalUnitScaleFactor", "double", "Number", "", vec![Prop::F64(unit_cm)]),
        p("AmbientColor", "ColorRGB", "Color", "", vec![Prop::F64(0.0); 3]),
        p("DefaultCamera", "KString", "", "", vec!["Producer Perspective".into()]),
        p("TimeMode", "enum", "", "", vec![Prop::I32(mode)]),
        p("TimeSpanStart", "KTime", "Time", "", vec![Prop::I64(0)]),
        p("TimeSpanStop", "KTime", "Time", "", vec![Prop::I64(stop)]),
        p("CustomFrameRate", "double", "Number", "", vec![Prop::F64(rate)]),
    ]))
}

fn documents(id: i64) -> Node<'static> {
    Node::new("Documents", vec![]).with(Node::value("Count", 1i32)).with(
        Node::new("Document", vec![Prop::I64(id), "Scene".into(), "Scene".into()])
            .with(properties([
                p("SourceObject", "object", "", "", vec![]),
                p("ActiveAnimStackName", "KString", "", "", vec![TAKE.into()]),
            ]))
            .with(Node::value("RootNode", 0i64)),
    )
}

/// An object type's property template: the class it describes and its default properties.
type Template = (&'static str, Vec<Node<'static>>);

fn definitions(doc: &Document, skeletal: bool) -> Node<'static> {
    let v3 = |x: f64, y: f64, z: f64| vec![Prop::F64(x), Prop::F64(y), Prop::F64(z)];
    let model = [
        p("RotationOrder", "enum", "", "", vec![Prop::I32(0)]),
        p("InheritType", "enum", "", "", vec![Prop::I32(0)]),
        p("PreRotation", "Vector3D", "Vector", "", v3(0.0, 0.0, 0.0)),
        p("PostRotation", "Vector3D", "Vector", "", v3(0.0, 0.0, 0.0)),
        p("RotationOffset", "Vector3D", "Vector", "", v3(0.0, 0.0, 0.0)),
        p("RotationPivot", "Vector3D", "Vector", "", v3(0.0, 0.0, 0.0)),
        p("ScalingOffset", "Vector3D", "Vector", "", v3(0.0, 0.0, 0.0)),
        p("ScalingPivot", "Vector3D", "Vector", "", v3(0.0, 0.0, 0.0)),
        p("DefaultAttributeIndex", "int", "Integer", "", vec![Prop::I32(-1)]),
        p("Lcl Translation", "Lcl Translation", "", "A", v3(0.0, 0.0, 0.0)),
        p("Lcl Rotation", "Lcl Rotation", "", "A", v3(0.0, 0.0, 0.0)),
        p("Lcl Scaling", "Lcl Scaling", "", "A", v3(1.0, 1.0, 1.0)),
        p("Visibility", "Visibility", "", "A", vec![Prop::F64(1.0)]),
        p("Visibility Inheritance", "Visibility Inheritance", "", "", vec![Prop::I32(1)]),
    ];
    let attribute = if skeletal {
        (
            "FbxSkeleton",
            vec![
                p("Color", "ColorRGB", "Color", "", v3(0.8, 0.8, 0.8)),
                p("Size", "double", "Number", "", vec![Prop::F64(33.333)]),
                p("LimbLength", "double", "Number", "H", vec![Prop::F64(1.0)]),
            ],
        )
    } else {
        (
            "FbxNull",
            vec![
                p("Color", "ColorRGB", "Color", "", v3(0.8, 0.8, 0.8)),
                p("Size", "double", "Number", "", vec![Prop::F64(100.0)]),
                p("Look", "enum", "", "", vec![Prop::I32(1)]),
            ],
        )
    };
    let stack = ["LocalStart", "LocalStop", "ReferenceStart", "ReferenceStop"]
        .map(|n| p(n, "KTime", "Time", "", vec![Prop::I64(0)]));
    let mut stack = stack.to_vec();
    stack.insert(0, p("Description", "KString", "", "", vec!["".into()]));
    let layer = vec![
        p("Weight", "Number", "", "A", vec![Prop::F64(100.0)]),
        p("Mute", "bool", "", "", vec![Prop::I32(0)]),
        p("Solo", "bool", "", "", vec![Prop::I32(0)]),
        p("Lock", "bool", "", "", vec![Prop::I32(0)]),
        p("Color", "ColorRGB", "Color", "", v3(0.8, 0.8, 0.8)),
        p("BlendMode", "enum", "", "", vec![Prop::I32(0)]),
        p("RotationAccumulationMode", "enum", "", "", vec![Prop::I32(0)]),
        p("ScaleAccumulationMode", "enum", "", "", vec![Prop::I32(0)]),
        p("BlendModeBypass", "ULongLong", "", "", vec![Prop::I64(0)]),
    ];
    let types: Vec<(&str, usize, Option<Template>)> = vec![
        ("GlobalSettings", 1, None),
        ("Model", doc.models.len(), Some(("FbxNode", model.to_vec()))),
        ("NodeAttribute", doc.attributes.len(), Some(attribute)),
        ("Pose", usize::from(doc.pose.is_some()), None),
        ("AnimationStack", 1, Some(("FbxAnimStack", stack))),
        ("AnimationLayer", 1, Some(("FbxAnimLayer", layer))),
        (
            "AnimationCurveNode",
            doc.curve_nodes.len(),
            Some(("FbxAnimCurveNode", vec![p("d", "Compound", "", "", vec![])])),
        ),
        ("AnimationCurve", doc.curves.len(), None),
    ];
    let types: Vec<_> = types.into_iter().filter(|t| t.1 > 0).collect();
    let total: usize = types.iter().map(|t| t.1).sum();
    Node::new("Definitions", vec![])
        .with(Node::value("Version", 100i32))
        .with(Node::value("Count", total as i32))
        .with_all(types.into_iter().map(|(name, count, template)| {
            let node = Node::value("ObjectType", name).with(Node::value("Count", count as i32));
            match template {
                Some((class, props)) => node.with(Node::value("PropertyTemplate", class).with(properties(props))),
                None => node,
            }
        }))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rx(a: f64) -> [f64; 4] {
        [(a / 2.0).cos(), (a / 2.0).sin(), 0.0, 0.0]
    }
    fn ry(a: f64) -> [f64; 4] {
        [(a / 2.0).cos(), 0.0, (a / 2.0).sin(), 0.0]
    }
    fn rz(a: f64) -> [f64; 4] {
        [(a / 2.0).cos(), 0.0, 0.0, (a / 2.0).sin()]
    }
    fn mul(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
        let [aw, ax, ay, az] = a;
        let [bw, bx, by, bz] = b;
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ]
    }
    fn xyz(a: [f64; 3]) -> [f64; 4] {
        mul(rz(a[2]), mul(ry(a[1]), rx(a[0])))
    }
    fn angle(a: [f64; 4], b: [f64; 4]) -> f64 {
        2.0 * a.iter().zip(&b).map(|(x, y)| x * y).sum::<f64>().abs().min(1.0).acos()
    }

    #[test]
    fn xyz_decomposition_rebuilds_rotations_even_at_gimbal_lock() {
        let mut seed = 1u64;
        let mut rnd = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 2.0 * std::f64::consts::PI
        };
        for i in 0..5000 {
            let mut a = [rnd(), rnd() / 2.0, rnd()];
            if i % 10 == 0 {
                a[1] = std::f64::consts::FRAC_PI_2 * if i % 20 == 0 { 1.0 } else { -1.0 };
            }
            let q = xyz(a);
            let back = euler_xyz(q);
            assert!(angle(xyz(back), q) < 1e-7, "{a:?} -> {back:?}");
            // The other solution of the pair is the same rotation.
            let alt = [back[0] + std::f64::consts::PI, std::f64::consts::PI - back[1], back[2] + std::f64::consts::PI];
            assert!(angle(xyz(alt), q) < 1e-7);
        }
    }

    #[test]
    fn euler_curves_stay_continuous_through_half_turns() {
        // A joint spinning about Z: raw decomposition jumps from +180 to -180.
        let mut prev: Option<[f64; 3]> = None;
        for f in 0..100 {
            let q = rz((f as f64 * 10.0).to_radians());
            let a = euler_xyz(q).map(f64::to_degrees);
            let a = prev.map_or(a, |p| unwrap_euler(a, p));
            if let Some(p) = prev {
                assert!((a[2] - p[2] - 10.0).abs() < 1e-6, "{p:?} -> {a:?}");
                assert!(a[0].abs() < 1e-6 && a[1].abs() < 1e-6);
            }
            prev = Some(a);
        }
        assert!((prev.unwrap()[2] - 990.0).abs() < 1e-6);
    }

    #[test]
    fn axes_are_declared_as_the_conversion_maps_them() {
        let y = Space::new(LengthUnit::Centimetre, UpAxis::Y);
        assert_eq!((y.axis(Vec3::X), y.axis(Vec3::Z), y.axis(Vec3::NEG_Y)), ((0, 1), (1, 1), (2, 1)));
        let z = Space::new(LengthUnit::Metre, UpAxis::Z);
        assert_eq!((z.axis(Vec3::X), z.axis(Vec3::Z), z.axis(Vec3::NEG_Y)), ((0, 1), (2, 1), (1, -1)));
        assert_eq!(y.point(Vec3::new(0.01, 0.02, 0.03)).map(|v| (v * 1e6).round() / 1e6), [1.0, 3.0, -2.0]);
    }
}
