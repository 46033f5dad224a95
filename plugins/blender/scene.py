"""Scene building from arrays: marker clouds, armatures and their actions, keyed in bulk
(``keyframe_points.add`` + ``foreach_set``, never frame by frame) for Blender 4.2 to 4.5.

A marker cloud plays its take without keys: every frame's positions are the vertices of one
mesh (the cloud's *samples*, set in one ``foreach_set``), a geometry-nodes modifier moves a
mesh of one vertex per marker (the *player*) to the positions of the scene frame, and each
marker empty is parented to its vertex. Blender spends about 40 ms per 100,000-key F-Curve,
so keying 41 markers x 3 axes costs seconds where the samples take milliseconds. Keyframed
empties remain an option (``keyframes=True``) for editing, and the fallback for takes too
long for the player's 32-bit float index arithmetic.

The array maths (gap filling, frame numbers, bone-space rotations) is plain numpy and is
kept apart from the few ``bpy`` calls, so it can be checked without Blender.
"""

import numpy as np

try:
    import bpy
except ImportError:  # the numpy half is importable without Blender
    bpy = None

# Custom properties that tie scene objects to the take they came from.
PROP_CLOUD = "mocap_cloud"  # on a cloud's parent empty: 1
PROP_RATE = "mocap_frame_rate"  # take frames per second
PROP_START = "mocap_frame_start"  # scene frame of the take's frame 0
PROP_STEP = "mocap_frame_step"  # scene frames per take frame
PROP_FRAMES = "mocap_frames"  # number of take frames
PROP_SCALE = "mocap_scale"  # Blender units per metre used when keying
PROP_SOURCE = "mocap_source"  # file the take was read from
PROP_LABEL = "mocap_label"  # on a marker empty: its label in the take
PROP_GAPS = "mocap_gaps"  # on a marker empty: [frames, start, end, start, end...]: where it was not measured
PROP_INDEX = "mocap_index"  # on a marker empty: its column in the take
PROP_SAMPLES = "mocap_samples"  # on a cloud's player mesh: the object whose vertices are its samples

PLAYER_GROUP = "mocap_marker_player"
# The player finds a sample at index frame * markers + marker in float arithmetic, exact up
# to 2**24: longer takes are keyed instead.
PLAYER_CELLS = 1 << 24


# --- plain numpy ------------------------------------------------------------------------
def fill_gaps(xyz, valid):
    """Positions with every gap holding the last measured position (the first one before
    any); markers never measured stay at the origin. xyz: (F, M, 3); valid: (F, M) bool."""
    xyz = np.asarray(xyz, dtype=np.float32)
    frames = xyz.shape[0]
    if frames == 0:
        return xyz.copy()
    idx = np.where(valid, np.arange(frames)[:, None], -1)
    last = np.maximum.accumulate(idx, axis=0)
    first = np.argmax(valid, axis=0)
    last = np.where(last < 0, first[None, :], last)
    # One gather of whole points (a per-coordinate take_along_axis first repeated the index
    # array three times: a fifth of a 100,000-frame import).
    filled = xyz[last, np.arange(xyz.shape[1])[None, :]]
    never = ~valid.any(axis=0)
    filled[:, never, :] = 0.0
    return filled


def gap_runs(valid_column):
    """[start, end) pairs of the frames where one marker was not measured, flattened."""
    v = np.asarray(valid_column, dtype=bool)
    padded = np.concatenate(([True], v, [True]))
    change = np.flatnonzero(padded[1:] != padded[:-1])
    return [int(c) for c in change]


def valid_from_runs(runs, frames):
    valid = np.ones(frames, dtype=bool)
    for start, end in zip(runs[0::2], runs[1::2]):
        valid[start:end] = False
    return valid


def frame_numbers(frames, rate, scene_fps, start):
    """Scene frame of each take frame: ``start + i * scene_fps / rate``."""
    return (start + np.arange(frames, dtype=np.float64) * (scene_fps / rate)).astype(np.float32)


def quat_mul(a, b):
    """Hamilton products of (..., 4) arrays in w x y z order."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def continuous(q):
    """Quaternions (F, ..., 4) with signs flipped so each is in the hemisphere of the
    previous frame's (interpolation between keys then takes the short way)."""
    q = np.array(q, dtype=np.float64, copy=True)
    if len(q) < 2:
        return q
    dots = np.sum(q[1:] * q[:-1], axis=-1)
    flips = np.cumsum(dots < 0, axis=0) % 2 == 1
    q[1:][flips] *= -1
    return q


def bone_space_rotations(local_xyzw, rest_wxyz):
    """Pose-bone rotations (F, J, 4 in w x y z) for joint rotations relative to the parent
    (F, J, 4 in x y z w), given each bone's rest orientation in armature space (J, 4 w x y z).

    For bones whose rest frame is R_b, pose = R_b^-1 * q_local * R_b: the conjugate of the
    joint rotation into the bone's own axes (the rest offsets of parent and child cancel).
    """
    q = np.asarray(local_xyzw, dtype=np.float64)[..., [3, 0, 1, 2]]
    rb = np.asarray(rest_wxyz, dtype=np.float64)
    rb_inv = rb * np.array([1.0, -1.0, -1.0, -1.0])
    return continuous(quat_mul(quat_mul(rb_inv[None], q), rb[None]))


def bone_space_locations(local_t, offsets, rest_wxyz, scale):
    """Pose-bone locations (F, J, 3): R_b^-1 (t - offset), in Blender units."""
    d = (np.asarray(local_t, dtype=np.float64) - np.asarray(offsets, dtype=np.float64)[None]) * scale
    rb = np.asarray(rest_wxyz, dtype=np.float64)
    rb_inv = rb * np.array([1.0, -1.0, -1.0, -1.0])
    return rotate(rb_inv[None], d)


def retarget_basis(rotations, translations, rest_t, rest_r, metres_per_unit):
    """Pose-bone rotations (F, J, 4 w x y z) and locations (F, J, 3, armature units) for a
    retargeted motion: each joint's full local rotation L and translation t (x y z w, metres,
    as ``Result.retarget`` gives them) against its rest rotation R and translation t0 relative
    to the parent (what :func:`armature_joints` passed). A pose bone's basis applies after its
    rest matrix, so rotation R^-1 L and location R^-1 (t - t0)."""
    q = np.asarray(rotations, dtype=np.float64)[..., [3, 0, 1, 2]]
    r_inv = np.asarray(rest_r, dtype=np.float64)[:, [3, 0, 1, 2]] * np.array([1.0, -1.0, -1.0, -1.0])
    d = np.asarray(translations, dtype=np.float64) - np.asarray(rest_t, dtype=np.float64)[None]
    return continuous(quat_mul(r_inv[None], q)), rotate(r_inv[None], d) / metres_per_unit


def rotate(q_wxyz, v):
    """Rotates vectors v (..., 3) by quaternions (..., 4 w x y z)."""
    w = q_wxyz[..., :1]
    u = q_wxyz[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def bone_tails(rest, parents, length_min=0.02):
    """A tail for every joint's bone, for display only (poses do not depend on it): towards
    the child most aligned with +Z (one child: towards it), leaves continue their parent's
    direction. rest: (J, 3) world rest positions."""
    rest = np.asarray(rest, dtype=np.float64)
    children = [[] for _ in parents]
    for j, p in enumerate(parents):
        if p >= 0:
            children[p].append(j)
    tails = np.empty_like(rest)
    for j in range(len(parents)):
        d = None
        if children[j]:
            dirs = [rest[c] - rest[j] for c in children[j]]
            dirs = [v for v in dirs if np.linalg.norm(v) > 1e-6]
            if dirs:
                d = max(dirs, key=lambda v: v[2] / np.linalg.norm(v)) if len(dirs) > 1 else dirs[0]
        if d is None:
            p = parents[j]
            if p >= 0 and np.linalg.norm(rest[j] - rest[p]) > 1e-6:
                d = (rest[j] - rest[p]) * 0.5
            else:
                d = np.array([0.0, 0.0, 0.1])
        n = np.linalg.norm(d)
        if n < length_min:
            d = d / n * length_min
        tails[j] = rest[j] + d
    return tails


# --- Blender ------------------------------------------------------------------------------
_LINEAR = None


def _linear():
    global _LINEAR
    if _LINEAR is None:
        _LINEAR = bpy.types.Keyframe.bl_rna.properties["interpolation"].enum_items["LINEAR"].value
    return _LINEAR


def has_slots():
    """Blender 4.4+ layered actions with slots."""
    return hasattr(bpy.types, "ActionSlot")


def new_action(obj, name):
    """An action assigned to ``obj`` and a function making its F-Curves:
    ``fcurve(data_path, index, group)``. 4.4+: a layered action with one slot; 4.2/4.3: the
    legacy ``action.fcurves``."""
    act = bpy.data.actions.new(name)
    ad = obj.animation_data_create()
    groups = {}
    if has_slots():
        slot = act.slots.new(id_type="OBJECT", name=obj.name)
        strip = act.layers.new("Layer").strips.new(type="KEYFRAME")
        bag = strip.channelbag(slot, ensure=True)
        ad.action = act
        ad.action_slot = slot

        def fcurve(path, index, group):
            if group not in groups:
                groups[group] = bag.groups.new(group)
            fc = bag.fcurves.new(path, index=index)
            fc.group = groups[group]
            return fc

    else:
        ad.action = act

        def fcurve(path, index, group):
            return act.fcurves.new(path, index=index, action_group=group)

    return act, fcurve


def object_fcurves(obj):
    """The F-Curves animating ``obj`` (its action's slot on 4.4+)."""
    ad = obj.animation_data
    if ad is None or ad.action is None:
        return []
    act = ad.action
    if has_slots() and ad.action_slot is not None:
        for layer in act.layers:
            for strip in layer.strips:
                bag = strip.channelbag(ad.action_slot)
                if bag is not None:
                    return list(bag.fcurves)
        return []
    return list(act.fcurves)


def key_fcurve(fc, frames, values):
    """Keys one F-Curve in bulk, linear interpolation."""
    n = len(frames)
    kp = fc.keyframe_points
    kp.add(n)
    co = np.empty(2 * n, dtype=np.float32)
    co[0::2] = frames
    co[1::2] = values
    kp.foreach_set("co", co)
    kp.foreach_set("interpolation", np.full(n, _linear(), dtype=np.int32))
    fc.update()


def read_fcurve(fc):
    n = len(fc.keyframe_points)
    co = np.empty(2 * n, dtype=np.float32)
    fc.keyframe_points.foreach_get("co", co)
    return co[0::2], co[1::2]


def link(context, obj):
    collection = context.collection or context.scene.collection
    collection.objects.link(obj)
    return obj


def build_marker_cloud(
    context, name, labels, xyz, valid, rate, start, scene_fps, scale=1.0, source="", size=0.015, keyframes=False
):
    """A parent empty with one animated sphere empty per marker (gaps holding the last
    measured position and recorded in ``mocap_gaps``), played by geometry nodes or, with
    ``keyframes``, keyed at every frame (see the module documentation). Returns the parent.
    xyz: (F, M, 3) metres; valid: (F, M) bool."""
    frames = xyz.shape[0]
    parent = link(context, bpy.data.objects.new(name, None))
    parent.empty_display_type = "PLAIN_AXES"
    parent.empty_display_size = 0.1
    step = scene_fps / rate
    parent[PROP_CLOUD] = 1
    parent[PROP_RATE] = float(rate)
    parent[PROP_START] = float(start)
    parent[PROP_STEP] = float(step)
    parent[PROP_FRAMES] = int(frames)
    parent[PROP_SCALE] = float(scale)
    parent[PROP_SOURCE] = str(source)
    filled = fill_gaps(xyz, valid) * np.float32(scale)
    played = not keyframes and 0 < frames * len(labels) <= PLAYER_CELLS
    holder = build_player(context, name, filled, parent, start, step) if played else parent
    times = None if played else frame_numbers(frames, rate, scene_fps, start)
    for m, label in enumerate(labels):
        empty = link(context, bpy.data.objects.new(label, None))
        empty.empty_display_type = "SPHERE"
        empty.empty_display_size = size
        empty.parent = holder
        empty[PROP_LABEL] = label
        empty[PROP_INDEX] = m
        empty[PROP_GAPS] = [frames] + gap_runs(valid[:, m])  # never empty: an ID property needs a type
        if played:
            empty.parent_type = "VERTEX"
            empty.parent_vertices = (m, 0, 0)
        elif frames:
            _, fcurve = new_action(empty, "%s|%s" % (name, label))
            for c in range(3):
                key_fcurve(fcurve("location", c, "Object Transforms"), times, filled[:, m, c])
    return parent


def build_player(context, name, filled, parent, start, step):
    """The samples mesh of a take (F, M, 3 positions in Blender units) and its player, a
    child of ``parent``; returns the player."""
    frames, markers = filled.shape[:2]
    samples = bpy.data.meshes.new(name + "_samples")
    samples.vertices.add(frames * markers)
    # The position attribute takes the whole array a hundred times faster than ``co``.
    samples.attributes["position"].data.foreach_set("vector", np.ascontiguousarray(filled).ravel())
    samples_obj = bpy.data.objects.new(name + "_samples", samples)
    mesh = bpy.data.meshes.new(name + "_player")
    mesh.vertices.add(markers)
    mesh.attributes["position"].data.foreach_set("vector", np.ascontiguousarray(filled[0]).ravel())
    player = link(context, bpy.data.objects.new(name + "_player", mesh))
    player.parent = parent
    player[PROP_SAMPLES] = samples_obj
    mod = player.modifiers.new("Marker Player", "NODES")
    mod.node_group = player_group()
    inputs = {i.name: i.identifier for i in mod.node_group.interface.items_tree
              if i.item_type == "SOCKET" and i.in_out == "INPUT"}
    for key, value in (("Samples", samples_obj), ("Start", float(start)), ("Step", float(step)),
                       ("Frames", float(frames)), ("Markers", float(markers))):
        mod[inputs[key]] = value
    player.update_tag()
    return player


def player_group():
    """The geometry-nodes group that moves a player's vertex ``i`` to sample
    ``k * markers + i`` of its samples, ``k`` the take frame at the scene frame
    (``(frame - start) / step``, held at the ends), interpolated between take frames."""
    tree = bpy.data.node_groups.get(PLAYER_GROUP)
    if tree is not None:
        return tree
    tree = bpy.data.node_groups.new(PLAYER_GROUP, "GeometryNodeTree")
    io = tree.interface
    io.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
    io.new_socket("Samples", in_out="INPUT", socket_type="NodeSocketObject")
    for key in ("Start", "Step", "Frames", "Markers"):
        io.new_socket(key, in_out="INPUT", socket_type="NodeSocketFloat")
    io.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    nodes, links = tree.nodes, tree.links
    group_in, group_out = nodes.new("NodeGroupInput"), nodes.new("NodeGroupOutput")
    arg = group_in.outputs

    def node(kind, operation=None, *values):
        n = nodes.new(kind)
        if operation is not None:
            n.operation = operation
        for k, v in enumerate(values):
            if isinstance(v, (int, float)):
                n.inputs[k].default_value = v
            else:
                links.new(v, n.inputs[k])
        return n.outputs[0]

    def math(operation, *values):
        return node("ShaderNodeMath", operation, *values)

    frame = nodes.new("GeometryNodeInputSceneTime").outputs["Frame"]
    last = math("SUBTRACT", arg["Frames"], 1.0)
    at = math("MINIMUM", math("MAXIMUM", math("DIVIDE", math("SUBTRACT", frame, arg["Start"]), arg["Step"]), 0.0), last)
    before = math("FLOOR", at)
    after = math("MINIMUM", math("ADD", before, 1.0), last)
    info = nodes.new("GeometryNodeObjectInfo")
    links.new(arg["Samples"], info.inputs["Object"])
    index = nodes.new("GeometryNodeInputIndex").outputs[0]
    position = nodes.new("GeometryNodeInputPosition").outputs[0]

    def sample(k):
        n = nodes.new("GeometryNodeSampleIndex")
        n.data_type, n.domain = "FLOAT_VECTOR", "POINT"
        links.new(info.outputs["Geometry"], n.inputs["Geometry"])
        links.new(position, n.inputs["Value"])
        links.new(math("ADD", math("MULTIPLY", k, arg["Markers"]), index), n.inputs["Index"])
        return n.outputs[0]

    p0, p1 = sample(before), sample(after)
    mix = nodes.new("ShaderNodeVectorMath")
    mix.operation = "SCALE"
    links.new(node("ShaderNodeVectorMath", "SUBTRACT", p1, p0), mix.inputs[0])
    links.new(math("SUBTRACT", at, before), mix.inputs["Scale"])
    moved = node("ShaderNodeVectorMath", "ADD", p0, mix.outputs[0])
    set_position = nodes.new("GeometryNodeSetPosition")
    links.new(arg["Geometry"], set_position.inputs["Geometry"])
    links.new(moved, set_position.inputs["Position"])
    links.new(set_position.outputs[0], group_out.inputs[0])
    return tree


def player_of(marker):
    """The player a marker empty follows, or None (a keyed empty)."""
    p = marker.parent
    return p if p is not None and PROP_SAMPLES in p and marker.parent_type == "VERTEX" else None


def cloud_of(marker):
    """The cloud parent of a marker empty, or None."""
    p = marker.parent
    if p is not None and PROP_SAMPLES in p:
        p = p.parent
    return p if p is not None and PROP_CLOUD in p else None


def player_samples(player):
    """A player's samples: (F, M, 3) in Blender units."""
    me = player[PROP_SAMPLES].data
    markers = len(player.data.vertices)
    out = np.empty(len(me.vertices) * 3, dtype=np.float32)
    me.attributes["position"].data.foreach_get("vector", out)
    return out.reshape(-1, markers, 3)


def cloud_markers(objects):
    """The marker empties among ``objects``: a cloud parent stands for all its markers."""
    seen, out = set(), []
    for obj in objects:
        members = [obj]
        if PROP_CLOUD in obj:
            members = sorted((c for c in obj.children_recursive if PROP_LABEL in c),
                             key=lambda c: c.get(PROP_INDEX, 0))
        for m in members:
            animated = m.animation_data is not None or player_of(m) is not None
            if m.type == "EMPTY" and m.name not in seen and animated:
                seen.add(m.name)
                out.append(m)
    return out


def take_arrays(markers, scene_fps):
    """Rebuilds take arrays from marker empties made by :func:`build_marker_cloud` (or any
    empties with location keys at regular frames): a dict of labels, xyz (F, M, 3) metres,
    valid (F, M), rate, start and step (scene frames), scale and the cloud parent (or None).
    The rate, start, step and scale come from the cloud parent, else the scene."""
    cloud = next((cloud_of(m) for m in markers if cloud_of(m) is not None), None)
    rate = float(cloud[PROP_RATE]) if cloud else float(scene_fps)
    step = float(cloud[PROP_STEP]) if cloud else 1.0
    scale = float(cloud[PROP_SCALE]) if cloud else 1.0
    tracks, lo, hi, played = [], None, None, {}
    for m in markers:
        player = player_of(m)
        if player is not None:
            if player.name not in played:
                played[player.name] = player_samples(player)
            values = played[player.name][:, int(m[PROP_INDEX])]
            home = cloud_of(m)
            if home is None:
                raise ValueError("%s follows %s, which is no longer under its marker cloud" % (m.name, player.name))
            t = (float(home[PROP_START]) + np.arange(len(values)) * float(home[PROP_STEP])).astype(np.float32)
            cols = [(t, values[:, c]) for c in range(3)]
        else:
            curves = {fc.array_index: fc for fc in object_fcurves(m) if fc.data_path == "location"}
            if set(curves) != {0, 1, 2}:
                raise ValueError("%s has no location keys" % m.name)
            cols = [read_fcurve(curves[c]) for c in range(3)]
        tracks.append(cols)
        t = cols[0][0]
        if len(t):
            lo = t[0] if lo is None else min(lo, t[0])
            hi = t[-1] if hi is None else max(hi, t[-1])
    if lo is None:
        raise ValueError("the selected markers have no keys")
    start = float(cloud[PROP_START]) if cloud else float(lo)
    frames = int(round((hi - start) / step)) + 1
    xyz = np.full((frames, len(markers), 3), np.nan, dtype=np.float32)
    valid = np.zeros((frames, len(markers)), dtype=bool)
    for k, (m, cols) in enumerate(zip(markers, tracks)):
        for c in range(3):
            t, v = cols[c]
            idx = np.rint((t - start) / step).astype(np.int64)
            ok = (idx >= 0) & (idx < frames)
            xyz[idx[ok], k, c] = v[ok] / scale
        measured = ~np.isnan(xyz[:, k, :]).any(axis=1)
        if PROP_GAPS in m:
            measured &= valid_from_runs(list(m[PROP_GAPS])[1:], frames)
        valid[:, k] = measured
    labels = [str(m.get(PROP_LABEL, m.name)) for m in markers]
    return {"labels": labels, "xyz": xyz, "valid": valid, "rate": rate, "start": start, "step": step,
            "scale": scale, "cloud": cloud}


def build_armature(context, name, joint_names, parents, rest, scale=1.0):
    """An armature object whose bones stand at the joints' rest positions (heads), with
    tails for display. Returns (object, rest rotation of every bone as w x y z)."""
    arm = bpy.data.armatures.new(name)
    obj = link(context, bpy.data.objects.new(name, arm))
    rest = np.asarray(rest, dtype=np.float64) * scale
    tails = bone_tails(rest, parents, length_min=0.02 * scale)
    view_layer = context.view_layer
    for o in view_layer.objects.selected:
        o.select_set(False)
    view_layer.objects.active = obj
    obj.select_set(True)
    bpy.ops.object.mode_set(mode="EDIT")
    bones = []
    for j, bone_name in enumerate(joint_names):
        eb = arm.edit_bones.new(bone_name)
        eb.head = tuple(rest[j])
        eb.tail = tuple(tails[j])
        eb.roll = 0.0
        bones.append(eb)
    for j, p in enumerate(parents):
        if p >= 0:
            bones[j].parent = bones[p]
            bones[j].use_connect = False
    bpy.ops.object.mode_set(mode="OBJECT")
    rest_q = np.array([list(arm.bones[n].matrix_local.to_quaternion()) for n in joint_names], dtype=np.float64)
    return obj, rest_q


def key_armature(obj, joint_names, parents, rest_q, offsets, rotations, translations, times, scale=1.0, name=None):
    """Keys every bone's rotation (quaternion) and, where it moves, its location, in bulk."""
    act, fcurve = new_action(obj, name or obj.name + "Action")
    rot = bone_space_rotations(rotations, rest_q).astype(np.float32)
    loc = bone_space_locations(translations, offsets, rest_q, scale).astype(np.float32)
    moving = np.abs(loc).max(axis=0).max(axis=1) > 1e-7 if len(loc) else np.zeros(len(joint_names), bool)
    for j, bone_name in enumerate(joint_names):
        pb = obj.pose.bones[bone_name]
        pb.rotation_mode = "QUATERNION"
        path_q = pb.path_from_id("rotation_quaternion")
        for c in range(4):
            key_fcurve(fcurve(path_q, c, bone_name), times, rot[:, j, c])
        if parents[j] < 0 or moving[j]:
            path_l = pb.path_from_id("location")
            for c in range(3):
                key_fcurve(fcurve(path_l, c, bone_name), times, loc[:, j, c])
    return act


def armature_joints(obj, metres_per_blender_unit):
    """An armature object's bones as the library's joints (parents first): names, parents,
    rest translations (J, 3, metres) and rest rotations (J, 4, x y z w), each relative to
    the parent bone's rest frame (``matrix_local``: a bone's head is its joint) and, for a
    root, to the world through the object's matrix, so the character moves where the
    markers are. Also returns the metres per armature unit (the object's scale included)."""
    loc, rot, size = obj.matrix_world.decompose()
    if max(size) - min(size) > 1e-6 * max(size):
        raise ValueError("%s has a non-uniform scale %s: apply it first" % (obj.name, tuple(size)))
    metres = size[0] * metres_per_blender_unit
    order, stack = [], [b for b in obj.data.bones if b.parent is None][::-1]
    while stack:
        b = stack.pop()
        order.append(b)
        stack.extend(list(b.children)[::-1])
    index = {b.name: j for j, b in enumerate(order)}
    parents, rest_t, rest_r = [], [], []
    for b in order:
        if b.parent is None:
            parents.append(-1)
            t = (obj.matrix_world @ b.head_local) * metres_per_blender_unit
            q = rot @ b.matrix_local.to_quaternion()
        else:
            parents.append(index[b.parent.name])
            rel = b.parent.matrix_local.inverted() @ b.matrix_local
            t = rel.translation * metres
            q = rel.to_quaternion()
        rest_t.append(tuple(t))
        q.normalize()
        rest_r.append((q.x, q.y, q.z, q.w))
    return [b.name for b in order], parents, np.array(rest_t), np.array(rest_r), metres


def key_retargeted(obj, names, rest_t, rest_r, rotations, translations, times, metres_per_unit, name=None):
    """Keys a retargeted motion on an armature's pose bones in bulk: rotation (quaternion)
    on every bone that leaves its rest pose, location where it travels. Returns the names of
    the bones keyed and of those that travel."""
    rot, loc = retarget_basis(rotations, translations, rest_t, rest_r, metres_per_unit)
    # Bones that follow nothing keep their rest pose: a basis of float32 rounding only.
    turns = (np.linalg.norm(rot[..., 1:], axis=-1) > 1e-5).any(axis=0)
    travels = (np.abs(loc) * metres_per_unit > 1e-6).any(axis=(0, 2))
    rot, loc = rot.astype(np.float32), loc.astype(np.float32)
    act, fcurve = new_action(obj, name or obj.name + "Action")
    keyed, travelled = [], []
    for j, bone_name in enumerate(names):
        if not (turns[j] or travels[j]):
            continue
        pb = obj.pose.bones[bone_name]
        pb.rotation_mode = "QUATERNION"
        path_q = pb.path_from_id("rotation_quaternion")
        for c in range(4):
            key_fcurve(fcurve(path_q, c, bone_name), times, rot[:, j, c])
        if travels[j]:
            path_l = pb.path_from_id("location")
            for c in range(3):
                key_fcurve(fcurve(path_l, c, bone_name), times, loc[:, j, c])
            travelled.append(bone_name)
        keyed.append(bone_name)
    return keyed, travelled
