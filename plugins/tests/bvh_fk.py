"""A small, independent BVH reader with forward kinematics, to check the plugins against the
CLI's `mocap solve` output without going through the library's own BVH reader.

Position channels give the joint's whole local translation (as `mocap` writes them);
rotation channels compose in the order listed (ZXY: R = Rz Rx Ry). World positions come out
in the file's axes and units, and ``to_z_up_metres`` turns Y-up centimetres (what `mocap`
writes by default) into the library's Z-up metres.
"""

import numpy as np


def _axis_rot(axis, deg):
    a = np.radians(deg)
    c, s = np.cos(a), np.sin(a)
    m = np.zeros(a.shape + (3, 3))
    i = "XYZ".index(axis)
    j, k = [(1, 2), (2, 0), (0, 1)][i]
    m[..., i, i] = 1
    m[..., j, j] = c
    m[..., k, k] = c
    m[..., j, k] = -s
    m[..., k, j] = s
    return m


class Bvh:
    def __init__(self, path):
        tokens = open(path).read().split()
        self.names, self.parents, self.offsets, self.channels = [], [], [], []
        pos = 0
        stack = []
        assert tokens[pos] == "HIERARCHY"
        pos += 1
        while tokens[pos] != "MOTION":
            t = tokens[pos]
            if t in ("ROOT", "JOINT"):
                self.names.append(tokens[pos + 1])
                self.parents.append(stack[-1] if stack else -1)
                pos += 2
            elif t == "End":
                # End Site { OFFSET x y z }
                depth = 0
                pos += 2
                while True:
                    if tokens[pos] == "{":
                        depth += 1
                    elif tokens[pos] == "}":
                        depth -= 1
                        if depth == 0:
                            pos += 1
                            break
                    pos += 1
            elif t == "{":
                stack.append(len(self.names) - 1)
                pos += 1
            elif t == "}":
                stack.pop()
                pos += 1
            elif t == "OFFSET":
                self.offsets.append([float(v) for v in tokens[pos + 1 : pos + 4]])
                pos += 4
            elif t == "CHANNELS":
                n = int(tokens[pos + 1])
                self.channels.append(tokens[pos + 2 : pos + 2 + n])
                pos += 2 + n
            else:
                raise ValueError("unexpected token %r" % t)
        assert tokens[pos + 1] == "Frames:"
        self.frames = int(tokens[pos + 2])
        assert tokens[pos + 3] == "Frame" and tokens[pos + 4] == "Time:"
        self.frame_time = float(tokens[pos + 5])
        values = np.array(tokens[pos + 6 :], dtype=np.float64)
        width = sum(len(c) for c in self.channels)
        assert values.size == width * self.frames, (values.size, width, self.frames)
        self.values = values.reshape(self.frames, width)
        self.offsets = np.array(self.offsets)

    def world_positions(self):
        """(frames, joints, 3) in file units and axes."""
        f, n = self.frames, len(self.names)
        rot = np.zeros((f, n, 3, 3))
        pos = np.zeros((f, n, 3))
        col = 0
        for j in range(n):
            local_r = np.broadcast_to(np.eye(3), (f, 3, 3)).copy()
            local_t = np.broadcast_to(self.offsets[j], (f, 3)).copy()
            for ch in self.channels[j]:
                v = self.values[:, col]
                col += 1
                if ch.endswith("position"):
                    local_t[:, "XYZ".index(ch[0])] = v
                else:
                    local_r = local_r @ _axis_rot(ch[0], v)
            p = self.parents[j]
            if p < 0:
                rot[:, j], pos[:, j] = local_r, local_t
            else:
                rot[:, j] = rot[:, p] @ local_r
                pos[:, j] = pos[:, p] + np.einsum("fij,fj->fi", rot[:, p], local_t)
        return pos


def to_z_up_metres(p, unit=0.01):
    """Y-up file coordinates (x, y, z) to Z-up (x, -z, y), scaled to metres."""
    p = np.asarray(p)
    return np.stack([p[..., 0], -p[..., 2], p[..., 1]], axis=-1) * unit
