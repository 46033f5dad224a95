"""Solve onto Armature under real Blender (bpy): the bundled sample take (no ../shared
needed) solved onto characters built here, a Rigify metarig, a Mixamo-named T-pose rig in
centimetres under a turned and scaled object, an Unreal-named A-pose rig with rolled bones in
a centimetre scene, checked against the library's retargeted joints."""

import importlib
import math
import os
import time

import numpy as np
import pytest

from conftest import ROOT
from test_blender import bpy_module, extension  # noqa: F401 (fixtures)

SAMPLE = os.path.join(ROOT, "formats-testdata", "solve", "synthetic_cmu41_martial_raw.c3d")
TIMES = {}


def _mixamo():
    """Name, parent, head (metres, Z up, facing -Y) of a Mixamo-named T-pose character."""
    m = "mixamorig:"
    out = [(m + "Hips", None, (0, 0, 1.0)), (m + "Spine", m + "Hips", (0, 0.01, 1.1)),
           (m + "Spine1", m + "Spine", (0, 0.01, 1.22)), (m + "Spine2", m + "Spine1", (0, 0, 1.34)),
           (m + "Neck", m + "Spine2", (0, -0.01, 1.5)), (m + "Head", m + "Neck", (0, -0.01, 1.6)),
           (m + "HeadTop_End", m + "Head", (0, -0.01, 1.78))]
    for side, x in (("Left", 1), ("Right", -1)):
        s = m + side
        out += [(s + "Shoulder", m + "Spine2", (0.04 * x, 0, 1.44)), (s + "Arm", s + "Shoulder", (0.17 * x, 0, 1.44)),
                (s + "ForeArm", s + "Arm", (0.45 * x, 0, 1.44)), (s + "Hand", s + "ForeArm", (0.71 * x, 0, 1.44)),
                (s + "HandThumb1", s + "Hand", (0.74 * x, -0.03, 1.43)),
                (s + "UpLeg", m + "Hips", (0.09 * x, 0, 0.94)), (s + "Leg", s + "UpLeg", (0.09 * x, -0.005, 0.52)),
                (s + "Foot", s + "Leg", (0.09 * x, 0, 0.09)), (s + "ToeBase", s + "Foot", (0.09 * x, -0.13, 0.02))]
    return out


def _unreal():
    """An Unreal-named character in an A-pose (arms 45 degrees down), floor-level root, a
    twist bone and an IK bone that follow nothing."""
    out = [("root", None, (0, 0, 0)), ("pelvis", "root", (0, 0, 0.95)), ("spine_01", "pelvis", (0, 0, 1.03)),
           ("spine_02", "spine_01", (0, 0.01, 1.14)), ("spine_03", "spine_02", (0, 0, 1.26)),
           ("neck_01", "spine_03", (0, -0.01, 1.47)), ("head", "neck_01", (0, -0.01, 1.57)),
           ("ik_foot_root", "root", (0, 0.2, 0))]
    d = math.sqrt(0.5)
    for side, x in (("l", 1), ("r", -1)):
        shoulder = np.array([0.16 * x, 0, 1.41])
        down = np.array([d * x, 0, -d])
        out += [("clavicle_" + side, "spine_03", (0.03 * x, 0, 1.41)),
                ("upperarm_" + side, "clavicle_" + side, tuple(shoulder)),
                ("upperarm_twist_01_" + side, "upperarm_" + side, tuple(shoulder + 0.14 * down)),
                ("lowerarm_" + side, "upperarm_" + side, tuple(shoulder + 0.28 * down)),
                ("hand_" + side, "lowerarm_" + side, tuple(shoulder + 0.54 * down)),
                ("thigh_" + side, "pelvis", (0.09 * x, 0, 0.91)), ("calf_" + side, "thigh_" + side, (0.09 * x, 0, 0.5)),
                ("foot_" + side, "calf_" + side, (0.09 * x, 0.01, 0.08)),
                ("ball_" + side, "foot_" + side, (0.09 * x, -0.12, 0.01))]
    return out


def build_rig(bpy, name, joints, units_per_metre, rolls=True):
    """An armature with bones at ``joints``' heads (scaled to Blender units), each pointing at
    its first child (leaves continue their parent), connected where the child sits at the
    tail, and rolled when ``rolls``."""
    ctx = bpy.context
    arm = bpy.data.armatures.new(name)
    obj = bpy.data.objects.new(name, arm)
    ctx.scene.collection.objects.link(obj)
    ctx.view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode="EDIT")
    heads = {n: np.array(h, float) * units_per_metre for n, _, h in joints}
    parent_of = {n: p for n, p, _ in joints}
    first_child = {}
    for n, p, _ in joints:
        first_child.setdefault(p, n)
    bones = {}
    for k, (n, p, _) in enumerate(joints):
        eb = arm.edit_bones.new(n)
        eb.head = tuple(heads[n])
        if n in first_child and np.linalg.norm(heads[first_child[n]] - heads[n]) > 1e-6:
            eb.tail = tuple(heads[first_child[n]])
        elif p is not None and np.linalg.norm(heads[n] - heads[p]) > 1e-6:
            eb.tail = tuple(heads[n] + 0.5 * (heads[n] - heads[p]))
        else:
            eb.tail = tuple(heads[n] + np.array([0, 0.1, 0.0]) * units_per_metre)
        eb.roll = 0.4 + 0.37 * k if rolls else 0.0
        bones[n] = eb
    for n, p, _ in joints:
        if p is not None:
            bones[n].parent = bones[p]
            bones[n].use_connect = first_child.get(p) == n and parent_of[p] is not None
    bpy.ops.object.mode_set(mode="OBJECT")
    return obj


def solve_onto(bpy, cloud, arm, **kwargs):
    ctx = bpy.context
    for o in ctx.view_layer.objects.selected:
        o.select_set(False)
    cloud.select_set(True)
    ctx.view_layer.objects.active = arm
    t0 = time.perf_counter()
    assert bpy.ops.mocap.solve_onto_armature(**kwargs) == {"FINISHED"}
    TIMES["solve onto " + arm.name] = time.perf_counter() - t0
    return importlib.import_module("bl_ext.user_default.mocap_solver.operators")._RESULTS[arm.name]


def check_rig(bpy, lib, arm, onto, frames):
    """Every bone's evaluated head against the library's joint, in metres, on ``frames``
    (take frames); bone lengths as at rest; the action's range. Returns the worst distance."""
    ctx = bpy.context
    metres = ctx.scene.unit_settings.scale_length
    names = onto.joint_names
    assert sorted(names) == sorted(b.name for b in arm.data.bones)
    world = onto.world_positions()
    take = lib.load_take(SAMPLE)
    first = take.first_frame
    assert tuple(arm.animation_data.action.frame_range) == (first, first + take.frame_count - 1)
    rest_length = np.array([arm.data.bones[n].length for n in names])
    worst = 0.0
    for f in frames:
        ctx.scene.frame_set(first + f)
        mw = np.array(arm.matrix_world)
        pose = [arm.pose.bones[n] for n in names]
        heads = np.array([list(pb.head) for pb in pose])
        worst = max(worst, float(np.abs((heads @ mw[:3, :3].T + mw[:3, 3]) * metres - world[f]).max()))
        lengths = np.array([(pb.tail - pb.head).length for pb in pose])
        # Blender's pose matrices are float32: their rounding grows with the distance from
        # the armature's origin (170 cm away in a cm rig), not with a bone's length.
        extent = max(rest_length.max(), float(np.abs(heads).max()))
        assert np.abs(lengths - rest_length).max() < 1e-5 * extent
    # The keyed bones turn away from their rest pose somewhere in the take.
    keyed = [n for n in names if arm.pose.bones[n].rotation_mode == "QUATERNION"
             and any(fc.data_path == arm.pose.bones[n].path_from_id("rotation_quaternion")
                     for fc in _fcurves(arm))]
    assert len(keyed) >= 14, keyed
    return worst


def _fcurves(arm):
    return importlib.import_module("bl_ext.user_default.mocap_solver.scene").object_fcurves(arm)


@pytest.fixture(scope="module")
def sample_cloud(bpy_module, extension):  # noqa: F811 (fixture)
    bpy = bpy_module
    assert bpy.ops.mocap.import_markers(filepath=SAMPLE) == {"FINISHED"}
    return bpy.context.view_layer.objects.active


FRAMES = (0, 150, 299, 450, 599)


def test_rest_frames_rebuild_the_bone_heads(bpy_module, extension):  # noqa: F811 (fixture)
    bpy = bpy_module
    scene = importlib.import_module("bl_ext.user_default.mocap_solver.scene")
    arm = build_rig(bpy, "framed", _mixamo(), 100.0)
    arm.scale = (0.01, 0.01, 0.01)
    arm.rotation_euler = (0.2, -0.1, math.pi / 2)
    arm.location = (1.5, -0.5, 0.2)
    bpy.context.view_layer.update()
    names, parents, rest_t, rest_r, metres = scene.armature_joints(arm, 1.0)
    assert metres == pytest.approx(0.01)
    assert names[0] == "mixamorig:Hips" and all(p < j for j, p in enumerate(parents))
    # Forward kinematics of what the library gets is where Blender shows the bones' heads.
    mw = np.array(arm.matrix_world)
    wq, wp = [None] * len(names), [None] * len(names)
    for j, p in enumerate(parents):
        q = rest_r[j][[3, 0, 1, 2]]
        wq[j] = q if p < 0 else scene.quat_mul(wq[p], q)
        wp[j] = rest_t[j] if p < 0 else wp[p] + scene.rotate(wq[p], rest_t[j])
        head = mw[:3, :3] @ np.array(arm.data.bones[names[j]].head_local) + mw[:3, 3]
        assert np.abs(wp[j] - head).max() < 1e-5, names[j]  # Blender's float32 matrices
    bpy.data.objects.remove(arm)


def test_solve_onto_a_rigify_metarig(bpy_module, extension, sample_cloud, lib):  # noqa: F811 (fixture)
    import addon_utils

    bpy = bpy_module
    addon_utils.enable("rigify", default_set=True)
    assert bpy.ops.object.armature_human_metarig_add() == {"FINISHED"}
    arm = bpy.context.view_layer.objects.active
    arm.location = (0.0, 1.0, 0.0)
    onto = solve_onto(bpy, sample_cloud, arm)
    worst = check_rig(bpy, lib, arm, onto, FRAMES)
    print("Rigify metarig (%d bones): bone heads vs library joints max %.3g mm" % (len(arm.data.bones), worst * 1e3))
    assert worst < 1e-4
    # The face bones follow nothing.
    assert any("keep their rest pose" in w and "nose" in w for w in onto.warnings)


def test_solve_onto_a_mixamo_rig_in_centimetres_under_a_turned_object(bpy_module, extension, sample_cloud, lib):  # noqa: F811,E501
    bpy = bpy_module
    arm = build_rig(bpy, "mixamo", _mixamo(), 100.0)
    arm.scale = (0.01, 0.01, 0.01)  # as an FBX from Mixamo imports
    arm.rotation_euler = (0.0, 0.0, math.pi / 2)
    arm.location = (1.5, -0.5, 0.0)
    onto = solve_onto(bpy, sample_cloud, arm)
    worst = check_rig(bpy, lib, arm, onto, FRAMES)
    print("Mixamo T-pose (cm, object scale 0.01, turned): bone heads vs library joints max %.3g mm" % (worst * 1e3))
    assert worst < 1e-4


def test_solve_onto_an_unreal_rig_in_a_centimetre_scene(bpy_module, extension, lib):  # noqa: F811 (fixture)
    bpy = bpy_module
    ctx = bpy.context
    ctx.scene.unit_settings.scale_length = 0.01
    try:
        assert bpy.ops.mocap.import_markers(filepath=SAMPLE) == {"FINISHED"}
        cloud = ctx.view_layer.objects.active
        arm = build_rig(bpy, "unreal", _unreal(), 100.0)
        onto = solve_onto(bpy, cloud, arm, pin_feet=False)
        worst = check_rig(bpy, lib, arm, onto, FRAMES)
        print("Unreal A-pose (cm scene, rolled bones): bone heads vs library joints max %.3g mm; times %s"
              % (worst * 1e3, TIMES))
        assert worst < 1e-4
        # Reports name the bones that keep their rest pose.
        operators = importlib.import_module("bl_ext.user_default.mocap_solver.operators")
        scene = importlib.import_module("bl_ext.user_default.mocap_solver.scene")
        reports = []
        keyed, _ = operators.solve_onto_armature(ctx, scene.cloud_markers([cloud]), arm,
                                                 report=lambda kind, text: reports.append((kind, text)))
        unmapped = [t for k, t in reports if "keep their rest pose" in t]
        assert unmapped and all(n in unmapped[0] for n in ("upperarm_twist_01_l", "ik_foot_root"))
        assert "upperarm_twist_01_l" not in keyed and "thigh_l" in keyed and "pelvis" in keyed
    finally:
        ctx.scene.unit_settings.scale_length = 1.0


def test_solve_onto_armature_errors(bpy_module, extension, sample_cloud):  # noqa: F811 (fixture)
    bpy = bpy_module
    ctx = bpy.context
    for o in ctx.view_layer.objects.selected:
        o.select_set(False)
    ctx.view_layer.objects.active = None
    with pytest.raises(RuntimeError, match="Select a marker cloud"):
        bpy.ops.mocap.solve_onto_armature()
    legless = build_rig(bpy, "legless", [j for j in _mixamo() if not any(k in j[0] for k in ("Leg", "Foot", "Toe"))],
                        1.0)
    sample_cloud.select_set(True)
    with pytest.raises(RuntimeError, match="INCOMPATIBLE") as e:
        bpy.ops.mocap.solve_onto_armature(armature=legless.name)
    assert "map" in str(e.value) and "mixamorig:Hips" in str(e.value)
