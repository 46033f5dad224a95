#!/usr/bin/env python3
"""Write a synthetic 24-joint, 10,000-frame BVH (body24's hierarchy, smooth sinusoidal
rotations) for the GLB export benchmark.

    python make_take.py OUT.bvh [FRAMES]
"""
import math
import sys

# body24: (name, parent, offset in cm, Y up)
JOINTS = [
    ("pelvis", None, (0, 95, 0)), ("left_hip", "pelvis", (9, -5, 0)), ("right_hip", "pelvis", (-9, -5, 0)),
    ("spine1", "pelvis", (0, 10, 0)), ("left_knee", "left_hip", (0, -42, 0)), ("right_knee", "right_hip", (0, -42, 0)),
    ("spine2", "spine1", (0, 12, 0)), ("left_ankle", "left_knee", (0, -41, 0)), ("right_ankle", "right_knee", (0, -41, 0)),
    ("spine3", "spine2", (0, 12, 0)), ("left_foot", "left_ankle", (0, -6, 12)), ("right_foot", "right_ankle", (0, -6, 12)),
    ("neck", "spine3", (0, 18, 0)), ("left_collar", "spine3", (7, 14, 0)), ("right_collar", "spine3", (-7, 14, 0)),
    ("head", "neck", (0, 10, 0)), ("left_shoulder", "left_collar", (11, 0, 0)), ("right_shoulder", "right_collar", (-11, 0, 0)),
    ("left_elbow", "left_shoulder", (28, 0, 0)), ("right_elbow", "right_shoulder", (-28, 0, 0)),
    ("left_wrist", "left_elbow", (25, 0, 0)), ("right_wrist", "right_elbow", (-25, 0, 0)),
    ("left_hand", "left_wrist", (8, 0, 0)), ("right_hand", "right_wrist", (-8, 0, 0)),
]


def main():
    out, frames = sys.argv[1], int(sys.argv[2]) if len(sys.argv) > 2 else 10_000
    children = {name: [j for j in JOINTS if j[1] == name] for name, _, _ in JOINTS}
    lines = ["HIERARCHY"]

    def emit(joint, depth):
        name, parent, off = joint
        pad = "  " * depth
        lines.append(f"{pad}{'ROOT' if parent is None else 'JOINT'} {name}")
        lines.append(pad + "{")
        lines.append(f"{pad}  OFFSET {off[0]} {off[1]} {off[2]}")
        chans = "6 Xposition Yposition Zposition" if parent is None else "3"
        lines.append(f"{pad}  CHANNELS {chans} Zrotation Xrotation Yrotation")
        for c in children[name]:
            emit(c, depth + 1)
        if not children[name]:
            lines.append(f"{pad}  End Site")
            lines.append(pad + "  {")
            lines.append(f"{pad}    OFFSET 0 5 0")
            lines.append(pad + "  }")
        lines.append(pad + "}")

    emit(JOINTS[0], 0)
    lines += ["MOTION", f"Frames: {frames}", "Frame Time: 0.008333"]
    for f in range(frames):
        t = f / 120.0
        row = [50 * math.sin(0.3 * t), 95 + 3 * math.sin(4 * t), 40 * math.cos(0.3 * t)]
        for j in range(len(JOINTS)):
            row += [20 * math.sin(t * (1 + j * 0.1) + j), 15 * math.sin(t * 1.3 + 2 * j), 10 * math.cos(t + j)]
        lines.append(" ".join(f"{v:.4f}" for v in row))
    with open(out, "w") as fh:
        fh.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
