"""The Blender extension's scene building (plugins/blender/scene.py): its numpy half without
Blender, and armature keying under real Blender on random poses, against forward kinematics
written here."""

import os
import sys

import numpy as np
import pytest

from conftest import ROOT

sys.path.insert(0, os.path.join(ROOT, "plugins", "blender"))
import scene  # noqa: E402


def test_fill_gaps_holds_the_last_measured_position():
    xyz = np.arange(5 * 2 * 3, dtype=np.float32).reshape(5, 2, 3)
    valid = np.array([[0, 1], [1, 1], [0, 0], [1, 0], [0, 0]], bool)
    filled = scene.fill_gaps(xyz, valid)
    assert filled[:, 0, 0].tolist() == [6, 6, 6, 18, 18]  # leading gap: the first measured
    assert filled[:, 1, 0].tolist() == [3, 9, 9, 9, 9]
    never = scene.fill_gaps(xyz, np.zeros((5, 2), bool))
    assert not never.any()


def test_gap_runs_round_trip():
    rng = np.random.default_rng(2)
    for _ in range(50):
        v = rng.random(37) < 0.7
        runs = scene.gap_runs(v)
        assert len(runs) % 2 == 0
        assert np.array_equal(scene.valid_from_runs(runs, len(v)), v)


def test_bone_space_rotation_is_the_conjugate():
    rng = np.random.default_rng(1)
    q = rng.normal(size=(6, 3, 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    rb = rng.normal(size=(3, 4))
    rb /= np.linalg.norm(rb, axis=-1, keepdims=True)
    b = scene.bone_space_rotations(q, rb)
    back = scene.quat_mul(scene.quat_mul(rb[None], b), (rb * [1, -1, -1, -1])[None])
    qw = q[..., [3, 0, 1, 2]]
    same = np.minimum(np.abs(back - qw).max(-1), np.abs(back + qw).max(-1))
    assert same.max() < 1e-12
    # Continuous: neighbouring frames never in opposite hemispheres.
    assert (np.sum(b[1:] * b[:-1], axis=-1) >= 0).all()


def _matrices(q):
    x, y, z, w = np.moveaxis(q, -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def test_keyed_armature_follows_forward_kinematics():
    if os.environ.get("MOCAP_REQUIRE_BLENDER") != "1":
        pytest.importorskip("bpy")
    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    names, parents = ["root", "spine", "arm", "leg", "foot"], [-1, 0, 1, 0, 3]
    rest = np.array([[0, 0, 1.0], [0, 0, 1.5], [0.3, 0, 1.5], [-0.1, 0, 0.9], [-0.1, 0, 0.5]])
    offsets = np.array([rest[j] - rest[p] if p >= 0 else rest[j] for j, p in enumerate(parents)])
    frames, rng = 40, np.random.default_rng(0)
    q = rng.normal(size=(frames, 5, 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    t = np.broadcast_to(offsets, (frames, 5, 3)).copy()
    t[:, 0] += rng.normal(size=(frames, 3)) * 0.1
    t[:, 2] += 0.05  # a joint whose translation is animated too
    scale = 100.0  # a centimetre scene
    obj, rest_q = scene.build_armature(bpy.context, "fk", names, parents, rest, scale)
    times = np.arange(10, 10 + frames, dtype=np.float32)
    scene.key_armature(obj, names, parents, rest_q, offsets, q, t, times, scale=scale)
    r = _matrices(q)
    worst = 0.0
    for f in range(frames):
        wr, wp = {}, {}
        for j, p in enumerate(parents):
            if p < 0:
                wr[j], wp[j] = r[f, j], t[f, j]
            else:
                wr[j], wp[j] = wr[p] @ r[f, j], wp[p] + wr[p] @ t[f, j]
        bpy.context.scene.frame_set(10 + f)
        for j, n in enumerate(names):
            worst = max(worst, float(np.abs(np.array(obj.pose.bones[n].head) / scale - wp[j]).max()))
    assert worst < 1e-6
    assert tuple(obj.animation_data.action.frame_range) == (10, 10 + frames - 1)
