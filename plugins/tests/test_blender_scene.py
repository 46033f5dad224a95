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


def test_played_cloud_interpolates_and_survives_save_and_reload(tmp_path):
    if os.environ.get("MOCAP_REQUIRE_BLENDER") != "1":
        pytest.importorskip("bpy")
    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    frames, markers, rng = 50, 4, np.random.default_rng(3)
    xyz = rng.normal(size=(frames, markers, 3)).astype(np.float32)
    valid = rng.random((frames, markers)) > 0.2
    valid[:, 3] = False  # never measured: stays at the origin
    # A 120 Hz take in a 30 fps scene from frame 5, centimetre units: four take frames per
    # scene frame, a scene frame between keys halfway.
    rate, fps, start, scale = 120.0, 30.0, 5.0, 100.0
    name = scene.build_marker_cloud(bpy.context, "take", list("abcd"), xyz, valid, rate, start, fps, scale=scale).name
    filled = scene.fill_gaps(xyz, valid) * scale
    path = str(tmp_path / "played.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.wm.open_mainfile(filepath=path)
    cloud = bpy.data.objects[name]
    played = sorted((o for o in cloud.children_recursive if scene.PROP_LABEL in o), key=lambda o: o[scene.PROP_INDEX])
    assert [o[scene.PROP_LABEL] for o in played] == list("abcd")
    assert all(o.animation_data is None for o in played)
    for scene_frame in (5.0, 6.0, 10.0, 17.0):
        k = (scene_frame - start) * rate / fps  # the take frame: whole here
        bpy.context.scene.frame_set(int(scene_frame))
        for m, o in enumerate(played):
            assert tuple(o.matrix_world.translation) == pytest.approx(tuple(filled[int(k), m]), abs=1e-4)
    # Half a scene frame is two take frames on: between frames 5 and 6 the markers sit at
    # take frame 2, and a subframe a quarter of the way between take frames interpolates.
    bpy.context.scene.frame_set(5, subframe=0.5)
    assert tuple(played[0].matrix_world.translation) == pytest.approx(tuple(filled[2, 0]), abs=1e-4)
    bpy.context.scene.frame_set(5, subframe=0.0625)
    expected = 0.75 * filled[0, 0] + 0.25 * filled[1, 0]
    assert tuple(played[0].matrix_world.translation) == pytest.approx(tuple(expected), abs=1e-4)
    # Beyond the take the markers hold its last frame; the solver reads the take back.
    bpy.context.scene.frame_set(100)
    assert tuple(played[1].matrix_world.translation) == pytest.approx(tuple(filled[-1, 1]), abs=1e-4)
    data = scene.take_arrays(scene.cloud_markers([cloud]), fps)
    assert (data["rate"], data["start"], data["step"], data["scale"]) == (rate, start, fps / rate, scale)
    assert np.array_equal(data["valid"], valid)
    assert np.allclose(data["xyz"][valid], xyz[valid], atol=1e-6)
