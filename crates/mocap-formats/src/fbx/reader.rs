//! The FBX reader: ufbx loads and evaluates the scene; this module picks the skeleton and
//! marker nulls out of it and samples them into a [`Motion`] and a [`MarkerTake`].

use crate::{Error, Format, ReadOptions, SkeletalFile, Warnings};
use mocap_core::{Conventions, Joint, LengthUnit, MarkerTake, Motion, Quat, Skeleton, UpAxis, Vec3};
use std::collections::HashSet;

const FORMAT: Format = Format::Fbx;

/// The most node evaluations (frames × nodes in the scene) a read may cost, about 40 s
/// of ufbx time: an hour at 120 Hz of a 70-node scene fits, and a tiny file whose 8-byte
/// time span asks for billions of frames is refused instead of running for hours.
const MAX_EVALUATIONS: usize = 1 << 25;

/// A rigid transform in f64: rotation `[w, x, y, z]` and translation.
#[derive(Clone, Copy, Debug)]
struct Rigid {
    rotation: ufbx::Quat,
    translation: ufbx::Vec3,
}

pub(crate) fn read(bytes: &[u8], options: &ReadOptions) -> Result<SkeletalFile, Error> {
    let scene = load(bytes)?;
    let mut warnings = Warnings::default();
    let settings = &scene.settings;
    let source = Conventions {
        unit: options.unit.unwrap_or_else(|| file_unit(settings.unit_meters, &mut warnings)),
        up: options.up.unwrap_or_else(|| file_up(settings.axes.up, &mut warnings)),
    };
    let space = Space {
        scale: options.unit.map_or(settings.unit_meters, |u| u.metres()),
        axes: match options.up {
            Some(up) => {
                [up.to_z_up(Vec3::X), up.to_z_up(Vec3::Y), up.to_z_up(Vec3::Z)].map(|c| c.to_array().map(f64::from))
            }
            None => axes_matrix(&settings.axes, &mut warnings),
        },
    };

    let nodes: Vec<&ufbx::Node> = scene.nodes.iter().map(|n| &**n).collect();
    let picked = pick_skeleton(&nodes, &mut warnings);
    let markers = find_markers(&scene, &nodes, &picked);
    if picked.joints.is_empty() && markers.is_empty() {
        return Err(Error::Unsupported { format: FORMAT, reason: "no skeleton (bones) in this FBX".into() });
    }

    let rate = settings.frames_per_second;
    if !(rate.is_finite() && rate > 0.0) {
        return Err(Error::parse(FORMAT, None, format!("the frame rate {rate} is not positive")));
    }
    let stack = scene.anim_stacks.first();
    if scene.anim_stacks.len() > 1 {
        let names: Vec<&str> = scene.anim_stacks.iter().map(|s| &*s.element.name).collect();
        warnings.push(None, format!("read the first of {} animation stacks: {names:?}", names.len()));
    }
    let (begin, frames) = match stack {
        Some(s) => {
            let (mut begin, mut end) = (s.time_begin, s.time_end);
            // A stack without a time span (some exporters leave it 0..0) spans its keys.
            if end <= begin
                && let Some((first, last)) = key_span(s)
                && last > first
            {
                warnings
                    .push(None, format!("the animation stack has no time span: read its keys' {first} to {last} s"));
                (begin, end) = (first, last);
            }
            frame_span(begin, end, rate)?
        }
        None => {
            warnings.push(None, "the file has no animation stack: read the rest pose as one frame");
            (0.0, 1)
        }
    };
    let evaluations = frames.saturating_mul(scene.nodes.len().max(1));
    if evaluations > MAX_EVALUATIONS {
        return Err(Error::Limit {
            format: FORMAT,
            reason: format!("{frames} frames of {} nodes exceed {MAX_EVALUATIONS} node evaluations", scene.nodes.len()),
        });
    }

    // Rest pose: the static transforms ufbx computed at load.
    let rest: Vec<Rigid> = picked.joints.iter().map(|&i| space.apply(world(nodes[i]))).collect();
    let joints = build_joints(&picked, &nodes, &rest, &space);
    let n = joints.len();
    let mut rotations = Vec::with_capacity(frames * n);
    let mut translations = Vec::with_capacity(frames * n);
    let mut take = (!markers.is_empty()).then(|| {
        let labels = markers.iter().map(|&i| nodes[i].element.name.to_string()).collect();
        let mut take = MarkerTake::new(rate, labels, frames);
        take.source = source;
        take
    });
    // Markers with an animated visibility have gaps where it is off.
    let gaps: Vec<bool> = markers.iter().map(|&i| stack.is_some_and(|s| animated(s, nodes[i], "Visibility"))).collect();
    let mut pose = Vec::with_capacity(n);
    for f in 0..frames {
        let t = begin + f as f64 / rate;
        let evaluated;
        let frame_nodes: &ufbx::RefList<ufbx::Node> = match stack {
            Some(stack) => {
                evaluated = ufbx::evaluate_scene(&scene, &stack.anim, t, ufbx::EvaluateOpts::default())
                    .map_err(|e| ufbx_error(&e))?;
                &evaluated.nodes
            }
            None => &scene.nodes,
        };
        pose.clear();
        pose.extend(picked.joints.iter().map(|&i| space.apply(world(&frame_nodes[i]))));
        for (j, w) in pose.iter().enumerate() {
            let local = match picked.parent[j] {
                Some(p) => relative(&pose[p], w),
                None => *w,
            };
            // q and -q are the same rotation: keep each joint on one side so the
            // quaternions of successive frames stay close, for whoever interpolates them.
            let mut q = to_quat(local.rotation);
            if f > 0 && q.dot(rotations[(f - 1) * n + j]) < 0.0 {
                q = -q;
            }
            rotations.push(q);
            translations.push(to_vec3(local.translation));
        }
        if let (Some(take), Some(stack)) = (take.as_mut(), stack) {
            for (m, &i) in markers.iter().enumerate() {
                let seen = !gaps[m]
                    || ufbx::evaluate_prop(&stack.anim, &nodes[i].element, "Visibility", t).value_vec4.x >= 0.5;
                if seen {
                    take.set_position(f, m, to_vec3(space.apply(world(&frame_nodes[i])).translation));
                }
            }
        }
    }
    // ufbx reports some problems once per element: say each once, with a count.
    let mut said: Vec<(&str, usize)> = Vec::new();
    for w in scene.metadata.warnings.iter() {
        match said.iter_mut().find(|s| s.0 == &*w.description) {
            Some(s) => s.1 += w.count,
            None => said.push((&w.description, w.count)),
        }
    }
    for (what, count) in said {
        warnings.push(None, if count > 1 { format!("ufbx: {what} ({count} times)") } else { format!("ufbx: {what}") });
    }

    Ok(SkeletalFile {
        skeleton: Skeleton { joints },
        motion: Motion { frame_rate: rate, joint_count: n, rotations, translations },
        source,
        markers: take,
        warnings,
    })
}

/// Loads the file as it is: ufbx converts no units or axes, [`Space`] does (ufbx's
/// conversion turns the root only, which would leave every local axis in file axes).
fn load(bytes: &[u8]) -> Result<ufbx::SceneRoot, Error> {
    // A corrupt array header can ask ufbx for gigabytes (found by fuzzing); no real file
    // needs more than a few hundred times its size, even with compressed arrays.
    let limit = (bytes.len().saturating_mul(256)).clamp(64 << 20, 4 << 30);
    let allocator = || ufbx::AllocatorOpts { memory_limit: limit, ..Default::default() };
    let opts = ufbx::LoadOpts {
        temp_allocator: allocator(),
        result_allocator: allocator(),
        // Only transforms and animation are read: skip vertex data and embedded media.
        ignore_geometry: true,
        ignore_embedded: true,
        // FBX only: ufbx would otherwise also parse OBJ text.
        file_format: ufbx::FileFormat::Fbx,
        no_format_from_content: true,
        no_format_from_extension: true,
        ..Default::default()
    };
    ufbx::load_memory(bytes, opts).map_err(|e| ufbx_error(&e))
}

fn ufbx_error(e: &ufbx::Error) -> Error {
    Error::parse(FORMAT, None, format!("{} ({:?})", &*e.description, e.type_))
}

/// The unit a file's `UnitScaleFactor` names, or centimetres (FBX's default) with a warning.
fn file_unit(unit_meters: f64, warnings: &mut Warnings) -> LengthUnit {
    let units =
        [LengthUnit::Millimetre, LengthUnit::Centimetre, LengthUnit::Metre, LengthUnit::Inch, LengthUnit::Acclaim];
    match units.into_iter().find(|u| (u.metres() - unit_meters).abs() <= 1e-6 * u.metres()) {
        Some(u) => u,
        None => {
            warnings.push(
                None,
                format!("the file's unit is {unit_meters} m, not mm, cm, m, in or acclaim: reported as cm"),
            );
            LengthUnit::Centimetre
        }
    }
}

fn file_up(up: ufbx::CoordinateAxis, warnings: &mut Warnings) -> UpAxis {
    use ufbx::CoordinateAxis as A;
    match up {
        A::PositiveX => UpAxis::X,
        A::PositiveY => UpAxis::Y,
        A::PositiveZ => UpAxis::Z,
        other => {
            warnings.push(None, format!("the file's up axis is {other:?}: reported as Y"));
            UpAxis::Y
        }
    }
}

/// The matrix taking a file's axes to ours: column i is where file axis i points here.
/// ufbx reports `right`, `up` and `front`, which are our +X, +Z and -Y. A left-handed
/// file gives a mirror (determinant -1); conjugating rotations by it still gives
/// rotations, those of the mirrored motion, so such files read mirrored but whole.
fn axes_matrix(axes: &ufbx::CoordinateAxes, warnings: &mut Warnings) -> [[f64; 3]; 3] {
    use ufbx::CoordinateAxis as A;
    let split = |a: A| match a {
        A::PositiveX => Some((0, 1.0)),
        A::NegativeX => Some((0, -1.0)),
        A::PositiveY => Some((1, 1.0)),
        A::NegativeY => Some((1, -1.0)),
        A::PositiveZ => Some((2, 1.0)),
        A::NegativeZ => Some((2, -1.0)),
        A::Unknown => None,
    };
    let mut m = [[0.0; 3]; 3];
    let mut seen = [false; 3];
    for (axis, ours) in [(axes.right, [1.0, 0.0, 0.0]), (axes.up, [0.0, 0.0, 1.0]), (axes.front, [0.0, -1.0, 0.0])] {
        match split(axis) {
            Some((i, sign)) if !seen[i] => {
                seen[i] = true;
                m[i] = ours.map(|c: f64| c * sign);
            }
            _ => {
                warnings.push(None, format!("the file's axes {axes:?} are not a coordinate frame: read as Y up"));
                return [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]];
            }
        }
    }
    m
}

/// The change from the file's unit and axes to ours.
struct Space {
    /// Metres per file unit.
    scale: f64,
    /// Columns: where the file's X, Y and Z axes point in ours.
    axes: [[f64; 3]; 3],
}

impl Space {
    /// A world transform (rotation matrix, translation) in file space, in ours: the
    /// change of basis A turns positions (p -> A·p) and conjugates rotations
    /// (R -> A·R·Aᵀ), as the BVH reader does, so local rotations turn about the same bone
    /// axes they did in the file.
    fn apply(&self, (r, t): ([[f64; 3]; 3], [f64; 3])) -> Rigid {
        let a = |v: [f64; 3]| [0, 1, 2].map(|i| (0..3).map(|k| self.axes[k][i] * v[k]).sum::<f64>());
        // Columns of A·R·Aᵀ: A·R·Aᵀ·e_j = A·R·(row j of A, as a vector).
        let cols = [0, 1, 2].map(|j| {
            let aj = [self.axes[0][j], self.axes[1][j], self.axes[2][j]];
            let rc = [0, 1, 2].map(|i| (0..3).map(|k| r[k][i] * aj[k]).sum::<f64>());
            a(rc)
        });
        let m = ufbx::Matrix {
            m00: cols[0][0],
            m10: cols[0][1],
            m20: cols[0][2],
            m01: cols[1][0],
            m11: cols[1][1],
            m21: cols[1][2],
            m02: cols[2][0],
            m12: cols[2][1],
            m22: cols[2][2],
            ..Default::default()
        };
        let p = a(t).map(|c| c * self.scale);
        Rigid {
            rotation: ufbx::quat_normalize(ufbx::matrix_to_transform(&m).rotation),
            translation: ufbx::Vec3 { x: p[0], y: p[1], z: p[2] },
        }
    }
}

/// A node's world rotation (columns) and position in file space. Scale and shear are
/// dropped, by Gram-Schmidt on the X and Y columns: exact for rotation times uniform
/// scale (what skeletons have), a reasonable frame otherwise.
fn world(node: &ufbx::Node) -> ([[f64; 3]; 3], [f64; 3]) {
    let m = &node.node_to_world;
    let t = [m.m03, m.m13, m.m23];
    let norm = |v: [f64; 3]| {
        let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        if l > 0.0 && l.is_finite() { Some(v.map(|c| c / l)) } else { None }
    };
    let identity = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let (Some(x), Some(y0)) = (norm([m.m00, m.m10, m.m20]), norm([m.m01, m.m11, m.m21])) else {
        return (identity, t);
    };
    let d = x[0] * y0[0] + x[1] * y0[1] + x[2] * y0[2];
    let Some(y) = norm([y0[0] - d * x[0], y0[1] - d * x[1], y0[2] - d * x[2]]) else {
        return (identity, t);
    };
    let z = [x[1] * y[2] - x[2] * y[1], x[2] * y[0] - x[0] * y[2], x[0] * y[1] - x[1] * y[0]];
    ([x, y, z], t)
}

/// `child` in `parent`'s frame.
fn relative(parent: &Rigid, child: &Rigid) -> Rigid {
    let inv = ufbx::Quat { x: -parent.rotation.x, y: -parent.rotation.y, z: -parent.rotation.z, w: parent.rotation.w };
    let d = ufbx::Vec3 {
        x: child.translation.x - parent.translation.x,
        y: child.translation.y - parent.translation.y,
        z: child.translation.z - parent.translation.z,
    };
    Rigid { rotation: ufbx::quat_mul(inv, child.rotation), translation: ufbx::quat_rotate_vec3(inv, d) }
}

fn to_quat(q: ufbx::Quat) -> Quat {
    Quat::from_xyzw(q.x as f32, q.y as f32, q.z as f32, q.w as f32).normalize()
}

fn to_vec3(v: ufbx::Vec3) -> Vec3 {
    Vec3::new(v.x as f32, v.y as f32, v.z as f32)
}

/// The first frame's time and the number of frames covering `[begin, end]` at `rate`.
fn frame_span(begin: f64, end: f64, rate: f64) -> Result<(f64, usize), Error> {
    if !(begin.is_finite() && end.is_finite()) {
        return Err(Error::parse(FORMAT, None, format!("the animation spans {begin} to {end} s")));
    }
    let span = ((end - begin).max(0.0) * rate).round();
    if span >= MAX_EVALUATIONS as f64 {
        return Err(Error::Limit {
            format: FORMAT,
            reason: format!("the animation spans {} s, over {MAX_EVALUATIONS} frames", end - begin),
        });
    }
    Ok((begin, span as usize + 1))
}

/// The first and last key time of every curve in the stack, if it has keys.
fn key_span(stack: &ufbx::AnimStack) -> Option<(f64, f64)> {
    let curves = stack.layers.iter().flat_map(|l| l.anim_values.iter()).flat_map(|v| v.curves.iter().flatten());
    curves.filter(|c| !c.keyframes.is_empty()).fold(None, |span, c| {
        let (a, b) = span.unwrap_or((c.min_time, c.max_time));
        Some((a.min(c.min_time), b.max(c.max_time)))
    })
}

/// The joints chosen: node indices parents first, each joint's parent (as a joint index),
/// and the leaf bones that become end sites (`(joint, node)`).
#[derive(Default)]
struct Picked {
    joints: Vec<usize>,
    parent: Vec<Option<usize>>,
    tips: Vec<(usize, usize)>,
}

fn is_bone(node: &ufbx::Node) -> bool {
    node.bone.is_some()
}

/// The largest group of bone hierarchies sharing a parent node, in depth-first order.
fn pick_skeleton(nodes: &[&ufbx::Node], warnings: &mut Warnings) -> Picked {
    let parent_of = |n: &ufbx::Node| n.parent.as_ref().map(|p| p.element.typed_id as usize);
    // Hierarchy roots grouped by their parent node, in file order.
    let mut groups: Vec<(Option<usize>, Vec<usize>)> = Vec::new();
    for (i, n) in nodes.iter().enumerate() {
        if is_bone(n) && !parent_of(n).is_some_and(|p| is_bone(nodes[p])) {
            let key = parent_of(n);
            match groups.iter_mut().find(|g| g.0 == key) {
                Some(g) => g.1.push(i),
                None => groups.push((key, vec![i])),
            }
        }
    }
    let bone_children =
        |i: usize| nodes[i].children.iter().map(|c| c.element.typed_id as usize).filter(|&c| is_bone(nodes[c]));
    let mut best = Picked::default();
    let mut total = 0;
    for (_, roots) in &groups {
        let mut picked = Picked::default();
        let mut stack: Vec<(usize, Option<usize>)> = roots.iter().rev().map(|&r| (r, None)).collect();
        while let Some((i, parent)) = stack.pop() {
            let node = nodes[i];
            if let Some(p) = parent
                && node.children.is_empty()
                && super::is_end_site_of(&node.element.name, &nodes[picked.joints[p]].element.name)
            {
                picked.tips.push((p, i));
                continue;
            }
            let j = picked.joints.len();
            picked.joints.push(i);
            picked.parent.push(parent);
            let children: Vec<usize> = bone_children(i).collect();
            stack.extend(children.into_iter().rev().map(|c| (c, Some(j))));
        }
        total += picked.joints.len();
        if picked.joints.len() > best.joints.len() {
            best = picked;
        }
    }
    if total > best.joints.len() {
        warnings.push(
            None,
            format!(
                "read the largest skeleton ({} bones); {} bones in other hierarchies were left out",
                best.joints.len(),
                total - best.joints.len()
            ),
        );
    }
    best
}

fn build_joints(picked: &Picked, nodes: &[&ufbx::Node], rest: &[Rigid], space: &Space) -> Vec<Joint> {
    let mut used = HashSet::new();
    let mut joints: Vec<Joint> = picked
        .joints
        .iter()
        .zip(&picked.parent)
        .enumerate()
        .map(|(j, (&i, &parent))| {
            let offset = match parent {
                Some(p) => relative(&rest[p], &rest[j]).translation,
                None => rest[j].translation,
            };
            Joint { name: unique(&nodes[i].element.name, &mut used), parent, offset: to_vec3(offset), end_site: None }
        })
        .collect();
    for &(j, i) in &picked.tips {
        // Tips are static leaves: their rest position is where they always are.
        let tip = space.apply(world(nodes[i]));
        joints[j].end_site = Some(to_vec3(relative(&rest[j], &tip).translation));
    }
    joints
}

/// `name`, or `name_2`, `name_3`... if taken.
fn unique(name: &str, used: &mut HashSet<String>) -> String {
    let mut candidate = name.to_string();
    let mut k = 1;
    while !used.insert(candidate.clone()) {
        k += 1;
        candidate = format!("{name}_{k}");
    }
    candidate
}

/// Marker nulls: childless nodes without a bone, mesh, camera or light, outside the
/// skeleton, whose translation is animated in the first stack.
fn find_markers(scene: &ufbx::Scene, nodes: &[&ufbx::Node], picked: &Picked) -> Vec<usize> {
    let Some(stack) = scene.anim_stacks.first() else {
        return Vec::new();
    };
    let taken: HashSet<usize> = picked.joints.iter().copied().chain(picked.tips.iter().map(|t| t.1)).collect();
    (0..nodes.len())
        .filter(|&i| {
            let n = nodes[i];
            !n.is_root
                && !taken.contains(&i)
                && n.children.is_empty()
                && matches!(n.attrib_type, ufbx::ElementType::Empty | ufbx::ElementType::Unknown)
                && animated(stack, n, "Lcl Translation")
        })
        .collect()
}

/// Whether a layer of the stack animates a property of the node.
fn animated(stack: &ufbx::AnimStack, node: &ufbx::Node, property: &str) -> bool {
    stack.layers.iter().any(|l| ufbx::find_anim_prop(l, &node.element, property).is_some())
}
