"""Array-to-keyframe logic shared by the Maya and MotionBuilder plugins, in plain Python (no
numpy, no DCC): what the thin DCC layers key is planned here and tested in CI.

Both DCCs default to Y up and centimetres, and both key joints with Euler angles in degrees
in XYZ order (the matrix R = Rz * Ry * Rx, X applied first), translations relative to the
parent. The library gives Z up, metres, local quaternions x y z w: ``plan_skeleton`` and
``plan_keys`` convert.
"""

import math

AXES = ("X", "Y", "Z")


# --- axes and units ----------------------------------------------------------------------
def z_up_to_y_up(v):
    """A Z-up vector (x, y, z) in Y-up axes: (x, z, -y) (the inverse of the library's
    ``UpAxis::Y.to_z_up``)."""
    x, y, z = v
    return (x, z, -y)


def y_up_to_z_up(v):
    x, y, z = v
    return (x, -z, y)


def quat_z_up_to_y_up(q):
    """A rotation (x, y, z, w) given in Z-up axes, expressed in Y-up axes: the vector part
    turns like a vector, the scalar stays."""
    x, y, z, w = q
    vx, vy, vz = z_up_to_y_up((x, y, z))
    return (vx, vy, vz, w)


# --- rotations ---------------------------------------------------------------------------
def quat_to_matrix(q):
    x, y, z, w = q
    return (
        (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
    )


def euler_xyz_to_matrix(rx, ry, rz):
    """R = Rz(rz) * Ry(ry) * Rx(rx), radians."""
    cx, sx = math.cos(rx), math.sin(rx)
    cy, sy = math.cos(ry), math.sin(ry)
    cz, sz = math.cos(rz), math.sin(rz)
    return (
        (cz * cy, cz * sy * sx - sz * cx, cz * sy * cx + sz * sx),
        (sz * cy, sz * sy * sx + cz * cx, sz * sy * cx - cz * sx),
        (-sy, cy * sx, cy * cx),
    )


def matrix_to_euler_xyz(m):
    """Angles (rx, ry, rz) in radians with R = Rz * Ry * Rx; ry in [-pi/2, pi/2]."""
    sy = max(-1.0, min(1.0, -m[2][0]))
    ry = math.asin(sy)
    if abs(sy) < 0.9999995:
        rx = math.atan2(m[2][1], m[2][2])
        rz = math.atan2(m[1][0], m[0][0])
    else:  # gimbal lock: rx and rz share one axis; put it all in rx
        rz = 0.0
        rx = math.atan2(-m[1][2], m[1][1]) if sy > 0 else math.atan2(-m[1][2], m[1][1])
    return rx, ry, rz


def _wrap_near(a, ref):
    return a + 2 * math.pi * round((ref - a) / (2 * math.pi))


def nearest_euler(e, prev):
    """Of the XYZ Euler triples equal to ``e`` as rotations (plus multiples of 360 degrees
    and the flipped solution (rx + pi, pi - ry, rz + pi)), the closest to ``prev``: keys that
    do not jump by 360 degrees between frames."""
    rx, ry, rz = e
    best = None
    for cand in ((rx, ry, rz), (rx + math.pi, math.pi - ry, rz + math.pi)):
        c = tuple(_wrap_near(a, p) for a, p in zip(cand, prev))
        d = sum((a - p) ** 2 for a, p in zip(c, prev))
        if best is None or d < best[0]:
            best = (d, c)
    return best[1]


def continuous_eulers_degrees(quats):
    """XYZ Euler angles in degrees for a sequence of quaternions (x y z w), continuous."""
    out, prev = [], None
    for q in quats:
        e = matrix_to_euler_xyz(quat_to_matrix(q))
        if prev is not None:
            e = nearest_euler(e, prev)
        prev = e
        out.append(tuple(math.degrees(a) for a in e))
    return out


# --- plans -------------------------------------------------------------------------------
def frame_times(frames, rate, scene_fps, start):
    """The scene frame of each take frame."""
    return [start + i * scene_fps / rate for i in range(frames)]


def plan_skeleton(names, parents, rest, unit_scale=100.0, y_up=True):
    """Joints to create: (name, parent name or None, local translation in scene units and
    axes). ``rest`` holds each joint's rest-pose world position (joints x 3, flat or nested,
    metres, Z up); joint orientations are zero (the library's rest frames are the world's)."""
    rest = _rows(rest, 3)
    out = []
    for j, name in enumerate(names):
        p = parents[j]
        v = rest[j] if p < 0 else tuple(a - b for a, b in zip(rest[j], rest[p]))
        if y_up:
            v = z_up_to_y_up(v)
        out.append((name, names[p] if p >= 0 else None, tuple(a * unit_scale for a in v)))
    return out


def plan_keys(names, parents, rotations, translations, rest, frames, times, unit_scale=100.0, y_up=True):
    """Key tracks: a list of (joint, channel, times, values), channel one of translateX/Y/Z
    (scene units; the root, and joints whose translation moves) and rotateX/Y/Z (degrees).
    ``rotations``: frames x joints x 4 (x y z w), ``translations``: frames x joints x 3,
    both local, flat or nested, as the library gives them."""
    n = len(names)
    rot = _rows(rotations, 4)
    tra = _rows(translations, 3)
    skeleton = plan_skeleton(names, parents, rest, unit_scale, y_up)
    tracks = []
    for j, name in enumerate(names):
        quats = [rot[f * n + j] for f in range(frames)]
        if y_up:
            quats = [quat_z_up_to_y_up(q) for q in quats]
        eulers = continuous_eulers_degrees(quats)
        local = []
        for f in range(frames):
            v = tra[f * n + j]
            v = z_up_to_y_up(v) if y_up else tuple(v)
            local.append(tuple(a * unit_scale for a in v))
        offset = skeleton[j][2]
        moves = any(abs(a - b) > 1e-4 * unit_scale for v in local for a, b in zip(v, offset))
        if parents[j] < 0 or moves:
            for c, axis in enumerate(AXES):
                tracks.append((name, "translate" + axis, list(times), [v[c] for v in local]))
        for c, axis in enumerate(AXES):
            tracks.append((name, "rotate" + axis, list(times), [e[c] for e in eulers]))
    return tracks


def markers_from_samples(samples, frame_numbers, unit_scale=100.0, y_up=True):
    """Take arrays from per-marker key samples read in a DCC: ``samples`` maps a label to
    {scene frame: (x, y, z) in scene units and axes}; frames without a sample are gaps.
    Returns (labels, xyz flat frames x markers x 3 in metres Z up, valid flat)."""
    labels = list(samples)
    xyz, valid = [], []
    for frame in frame_numbers:
        for label in labels:
            p = samples[label].get(frame)
            if p is None:
                xyz.extend((float("nan"),) * 3)
                valid.append(0)
                continue
            v = tuple(a / unit_scale for a in p)
            xyz.extend(y_up_to_z_up(v) if y_up else v)
            valid.append(1)
    return labels, xyz, valid


def _rows(values, width):
    """Rows of ``width`` from a flat sequence, nested lists or a numpy array."""
    if hasattr(values, "reshape"):
        return [tuple(float(a) for a in r) for r in values.reshape(-1, width)]
    flat = []
    for v in values:
        if isinstance(v, (list, tuple)) or hasattr(v, "__len__"):
            flat.extend(_flatten(v))
        else:
            flat.append(v)
    return [tuple(flat[i : i + width]) for i in range(0, len(flat), width)]


def _flatten(v):
    for a in v:
        if isinstance(a, (list, tuple)) or hasattr(a, "__len__"):
            yield from _flatten(a)
        else:
            yield a
