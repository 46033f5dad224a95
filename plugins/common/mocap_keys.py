"""Array-to-keyframe logic shared by the Maya and MotionBuilder plugins, in plain Python (no
numpy, no DCC): what the thin DCC layers key is planned here and tested in CI.

Both DCCs default to Y up and centimetres, and both key joints with Euler angles in degrees
in XYZ order (the matrix R = Rz * Ry * Rx, X applied first), translations relative to the
parent. The library gives Z up, metres, local quaternions x y z w: ``plan_skeleton`` and
``plan_keys`` convert. For a character of the animator's own (``Result.retarget``),
``character_rest`` reads its joints' rest transforms (joint orients, rotate orders) for the
library and ``plan_retarget_keys`` turns the result back into rotate keys.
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
    return matrix_to_euler(m, "xyz")


def _axes(order):
    """Axis indices of a rotate order (first applied first) and its parity sign."""
    i, j, k = ("xyz".index(a) for a in order.lower())
    return i, j, k, 1.0 if order.lower() in ("xyz", "yzx", "zxy") else -1.0


def euler_to_matrix(angles, order="xyz"):
    """R for Euler angles (rx, ry, rz) in radians applied in ``order`` (Maya's rotateOrder:
    "xyz" is R = Rz * Ry * Rx)."""
    m = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    for axis in order.lower():
        a = angles["xyz".index(axis)]
        c, s = math.cos(a), math.sin(a)
        r = {"x": ((1, 0, 0), (0, c, -s), (0, s, c)), "y": ((c, 0, s), (0, 1, 0), (-s, 0, c)),
             "z": ((c, -s, 0), (s, c, 0), (0, 0, 1))}[axis]
        m = tuple(tuple(sum(r[a][b] * m[b][col] for b in range(3)) for col in range(3)) for a in range(3))
    return m


def matrix_to_euler(m, order="xyz"):
    """Angles (rx, ry, rz) in radians with ``euler_to_matrix(angles, order) == m``; the
    middle axis's angle in [-pi/2, pi/2]."""
    i, j, k, sign = _axes(order)
    # atan2 rather than asin: exact near the poles too.
    cb = math.hypot(m[k][j], m[k][k])
    out = [0.0, 0.0, 0.0]
    out[j] = math.atan2(-sign * m[k][i], cb)
    if cb > 1e-9:
        out[i] = math.atan2(sign * m[k][j], m[k][k])
        out[k] = math.atan2(sign * m[j][i], m[i][i])
    else:  # gimbal lock: the first and last axes coincide; put it all in the first
        out[i] = math.atan2(-sign * m[j][k], m[j][j])
    return tuple(out)


def matrix_to_quat(m):
    """A unit quaternion (x, y, z, w) of a rotation matrix."""
    tr = m[0][0] + m[1][1] + m[2][2]
    if tr > 0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q = ((m[2][1] - m[1][2]) / s, (m[0][2] - m[2][0]) / s, (m[1][0] - m[0][1]) / s, 0.25 * s)
    else:
        a = max(range(3), key=lambda d: m[d][d])
        b, c = (a + 1) % 3, (a + 2) % 3
        s = 2.0 * math.sqrt(1.0 + m[a][a] - m[b][b] - m[c][c])
        v = [0.0, 0.0, 0.0]
        v[a], v[b], v[c] = 0.25 * s, (m[b][a] + m[a][b]) / s, (m[c][a] + m[a][c]) / s
        q = (v[0], v[1], v[2], (m[c][b] - m[b][c]) / s)
    n = math.sqrt(sum(a * a for a in q))
    return tuple(a / n for a in q)


def quat_mul(a, b):
    """The rotation b then a (x y z w)."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz)


def quat_inverse(q):
    return (-q[0], -q[1], -q[2], q[3])


def quat_rotate(q, v):
    return tuple(sum(r * a for r, a in zip(row, v)) for row in quat_to_matrix(q))


def _wrap_near(a, ref):
    return a + 2 * math.pi * round((ref - a) / (2 * math.pi))


def nearest_euler(e, prev, order="xyz"):
    """Of the Euler triples equal to ``e`` as rotations (plus multiples of 360 degrees and
    the flipped solution: pi added to the first and last axes' angles, the middle one's
    pi - angle), the closest to ``prev``: keys that do not jump by 360 degrees between
    frames."""
    middle = "xyz".index(order.lower()[1])
    flipped = tuple(math.pi - a if c == middle else a + math.pi for c, a in enumerate(e))
    best = None
    for cand in (tuple(e), flipped):
        c = tuple(_wrap_near(a, p) for a, p in zip(cand, prev))
        d = sum((a - p) ** 2 for a, p in zip(c, prev))
        if best is None or d < best[0]:
            best = (d, c)
    return best[1]


def continuous_eulers_degrees(quats, order="xyz"):
    """Euler angles (rx, ry, rz) in degrees, applied in ``order``, for a sequence of
    quaternions (x y z w), continuous."""
    out, prev = [], None
    for q in quats:
        e = matrix_to_euler(quat_to_matrix(q), order)
        if prev is not None:
            e = nearest_euler(e, prev, order)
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


# A Y-up scene's world from the library's Z-up one: -90 degrees about X, (x, y, z) -> (x, z, -y).
Z_UP_TO_Y_UP = (-math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5))


def character_rest(translates, orients, rotates, rotate_orders, roots, unit_scale=100.0, y_up=True):
    """A DCC character's rest transforms as ``Result.retarget`` takes them: per joint its
    translate (scene units, in the parent's frame), joint orient and rotate (Euler degrees,
    rx ry rz; Maya's jointOrient is applied in xyz order, its rotate in the joint's rotate
    order; MotionBuilder's PreRotation and Lcl Rotation likewise), and whether it is a
    root. Returns (translations metres J x 3, rotations J x 4 x y z w): the rest rotation
    is orient * rotate; a root's is turned into the library's Z-up world (children's local
    frames need no turning)."""
    up = quat_inverse(Z_UP_TO_Y_UP) if y_up else (0.0, 0.0, 0.0, 1.0)
    out_t, out_r = [], []
    for t, jo, r, order, root in zip(translates, orients, rotates, rotate_orders, roots):
        q = quat_mul(euler_quat(jo, "xyz"), euler_quat(r, order))
        t = tuple(a / unit_scale for a in t)
        if root:
            q, t = quat_mul(up, q), quat_rotate(up, t)
        out_t.append(t)
        out_r.append(q)
    return out_t, out_r


def euler_quat(degrees, order="xyz"):
    return matrix_to_quat(euler_to_matrix([math.radians(a) for a in degrees], order))


def plan_retarget_keys(names, parents, rotations, translations, rest_translations, orients, rotate_orders, frames,
                       times, unit_scale=100.0, y_up=True):
    """Key tracks (as ``plan_keys``) for a motion retargeted onto a DCC character: the
    library's full local rotation L of each joint becomes rotate = orient^-1 * L in the
    joint's rotate order (degrees); translate is keyed on roots and on joints that travel
    (the pelvis). ``rest_translations``: what ``character_rest`` gave (metres)."""
    n = len(names)
    rot = _rows(rotations, 4)
    tra = _rows(translations, 3)
    rest = _rows(rest_translations, 3)
    up = Z_UP_TO_Y_UP if y_up else (0.0, 0.0, 0.0, 1.0)
    tracks = []
    for j, name in enumerate(names):
        root = parents[j] < 0
        jo_inv = quat_inverse(euler_quat(orients[j], "xyz"))
        quats = []
        for f in range(frames):
            q = rot[f * n + j]
            quats.append(quat_mul(jo_inv, quat_mul(up, q) if root else q))
        eulers = continuous_eulers_degrees(quats, rotate_orders[j])
        local = [tra[f * n + j] for f in range(frames)]
        if root or any(abs(a - b) > 1e-6 for v in local for a, b in zip(v, rest[j])):
            local = [quat_rotate(up, v) if root else v for v in local]
            for c, axis in enumerate(AXES):
                tracks.append((name, "translate" + axis, list(times), [v[c] * unit_scale for v in local]))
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
