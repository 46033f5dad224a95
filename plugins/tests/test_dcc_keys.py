"""The Maya and MotionBuilder plugins' array-to-keyframe logic (plugins/common/mocap_keys.py)
as plain Python: Euler conversion, continuity, axes and units, and, on a real solve, that
the planned joint keys rebuild the solved joints' world positions under the DCCs' rules
(Y up, centimetres, XYZ Euler degrees, translations relative to the parent)."""

import math
import random

import pytest

import mocap_keys as mk


def _matmul(a, b):
    return tuple(tuple(sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3)) for i in range(3))


def _apply(m, v):
    return tuple(sum(m[i][k] * v[k] for k in range(3)) for i in range(3))


def _random_quat(rng):
    q = [rng.gauss(0, 1) for _ in range(4)]
    n = math.sqrt(sum(a * a for a in q))
    return tuple(a / n for a in q)


def test_euler_round_trip_including_gimbal_lock():
    rng = random.Random(7)
    quats = [_random_quat(rng) for _ in range(500)]
    s = math.sqrt(0.5)
    quats += [(0, s, 0, s), (0, -s, 0, s), (0.5, 0.5, 0.5, 0.5), (0, 0, 0, 1), (1, 0, 0, 0)]
    for q in quats:
        m = mk.quat_to_matrix(q)
        e = mk.matrix_to_euler_xyz(m)
        back = mk.euler_xyz_to_matrix(*e)
        assert max(abs(a - b) for r1, r2 in zip(m, back) for a, b in zip(r1, r2)) < 1e-9, q


def test_eulers_are_continuous_across_180_degrees():
    # A spin about X from 0 to 720 degrees: keys must keep increasing, never jump by 360.
    quats = [(math.sin(math.radians(a) / 2), 0.0, 0.0, math.cos(math.radians(a) / 2)) for a in range(0, 721, 5)]
    eulers = mk.continuous_eulers_degrees(quats)
    steps = [b[0] - a[0] for a, b in zip(eulers, eulers[1:])]
    assert all(abs(s - 5) < 1e-6 for s in steps), steps[:5]
    # And a quaternion sign flip (same rotation) changes nothing.
    flipped = [tuple(-a for a in q) if i % 2 else q for i, q in enumerate(quats)]
    again = mk.continuous_eulers_degrees(flipped)
    assert [a for e in again for a in e] == pytest.approx([a for e in eulers for a in e])


def test_axes_round_trip_and_handedness():
    v = (0.1, 0.2, 0.3)
    assert mk.y_up_to_z_up(mk.z_up_to_y_up(v)) == pytest.approx(v)
    assert mk.z_up_to_y_up((0, 0, 1)) == (0, 1, -0)  # up stays up
    # Rotating then converting equals converting then rotating with the converted quaternion.
    rng = random.Random(3)
    for _ in range(50):
        q = _random_quat(rng)
        p = (rng.random(), rng.random(), rng.random())
        a = mk.z_up_to_y_up(_apply(mk.quat_to_matrix(q), p))
        b = _apply(mk.quat_to_matrix(mk.quat_z_up_to_y_up(q)), mk.z_up_to_y_up(p))
        assert a == pytest.approx(b, abs=1e-12)


def test_markers_from_samples_marks_gaps():
    samples = {"A": {1.0: (100.0, 200.0, 300.0), 2.0: (0.0, 100.0, 0.0)}, "B": {2.0: (1.0, 2.0, 3.0)}}
    labels, xyz, valid = mk.markers_from_samples(samples, [1.0, 2.0], unit_scale=100.0, y_up=True)
    assert labels == ["A", "B"]
    assert valid == [1, 0, 1, 1]
    assert xyz[0:3] == pytest.approx([1.0, -3.0, 2.0])  # Y-up cm to Z-up m
    assert all(math.isnan(a) for a in xyz[3:6])
    assert xyz[6:9] == pytest.approx([0.0, 0.0, 1.0])


def test_frame_times():
    assert mk.frame_times(3, 120.0, 30.0, 1) == [1, 1.25, 1.5]


@pytest.fixture(scope="module")
def solved(lib, take_path):
    return lib.solver().solve(lib.load_take(take_path))


@pytest.mark.parametrize("y_up,unit_scale", [(True, 100.0), (False, 1.0)])
def test_planned_keys_rebuild_the_solved_joints(solved, y_up, unit_scale):
    """Forward kinematics under Maya/MotionBuilder rules (jointOrient 0, translate then
    rotate XYZ) of what plan_skeleton and plan_keys produce equals the library's world
    positions converted to the scene's axes and units."""
    frames = 120  # plain Python: a second of the take is plenty
    names, parents = solved.joint_names, solved.parents
    rest = solved.rest_positions()
    rot, tra = solved.local_rotations()[:frames], solved.local_translations()[:frames]
    world = solved.world_positions()[:frames]
    times = mk.frame_times(frames, solved.frame_rate, 30.0, 1)
    skeleton = mk.plan_skeleton(names, parents, rest, unit_scale, y_up)
    tracks = mk.plan_keys(names, parents, rot, tra, rest, frames, times, unit_scale, y_up)
    assert [s[0] for s in skeleton] == names
    assert all(t[2] == times for t in tracks)
    channels = {(j, c): v for j, c, _, v in tracks}
    root = names[parents.index(-1)]
    assert (root, "translateX") in channels
    assert sum(1 for j, c in channels if c.startswith("translate")) == 3, "only the root's translation moves"
    worst = 0.0
    for f in range(frames):
        wr, wp = {}, {}
        for name, parent, offset in skeleton:
            t = tuple(channels.get((name, "translate" + a), [offset[i]] * frames)[f] for i, a in enumerate("XYZ"))
            e = [math.radians(channels[(name, "rotate" + a)][f]) for a in "XYZ"]
            r = mk.euler_xyz_to_matrix(*e)
            if parent is None:
                wr[name], wp[name] = r, t
            else:
                wr[name] = _matmul(wr[parent], r)
                wp[name] = tuple(a + b for a, b in zip(wp[parent], _apply(wr[parent], t)))
        for j, name in enumerate(names):
            expected = tuple(float(a) for a in world[f, j])
            expected = mk.z_up_to_y_up(expected) if y_up else expected
            expected = tuple(a * unit_scale for a in expected)
            worst = max(worst, max(abs(a - b) for a, b in zip(wp[name], expected)))
    print("DCC key plan FK vs library world positions: max |diff| %.3g scene units" % worst)
    assert worst < 1e-4 * unit_scale  # 0.1 mm


ORDERS = ("xyz", "yzx", "zxy", "xzy", "yxz", "zyx")


def _close(a, b):
    return max(abs(x - y) for r1, r2 in zip(a, b) for x, y in zip(r1, r2))


def test_euler_orders_round_trip_including_gimbal_lock():
    rng = random.Random(11)
    for order in ORDERS:
        middle = "xyz".index(order[1])
        cases = [[rng.uniform(-3, 3) for _ in range(3)] for _ in range(300)]
        for lock in (math.pi / 2, -math.pi / 2):
            e = [0.3, -0.7, 1.1]
            e[middle] = lock
            cases.append(e)
        for e in cases:
            m = mk.euler_to_matrix(e, order)
            assert _close(mk.euler_to_matrix(mk.matrix_to_euler(m, order), order), m) < 1e-6, (order, e)
            assert _close(mk.quat_to_matrix(mk.matrix_to_quat(m)), m) < 1e-9
    # "xyz" is the order the Solve Selected keys already use.
    assert _close(mk.euler_to_matrix((0.1, 0.2, 0.3), "xyz"), mk.euler_xyz_to_matrix(0.1, 0.2, 0.3)) < 1e-12


def test_eulers_are_continuous_in_any_rotate_order():
    quats = [(0.0, math.sin(math.radians(a) / 2), 0.0, math.cos(math.radians(a) / 2)) for a in range(0, 721, 5)]
    for order in ORDERS:
        eulers = mk.continuous_eulers_degrees(quats, order)
        steps = [b[1] - a[1] for a, b in zip(eulers, eulers[1:])]
        assert all(abs(s - 5) < 1e-6 for s in steps), (order, steps[:5])


def test_retarget_keys_undo_the_joint_orient():
    """Known rotations: a child whose joint orient is 90 degrees about Z turned 30 degrees
    about its X; a Y-up root turned 45 degrees about Y; a joint left at its rest rotate."""
    rest_t, rest_r = mk.character_rest(
        [(0, 100, 0), (0, 10, 0), (0, 10, 0)], [(0, 0, 0), (0, 0, 90), (15, 0, 0)], [(0, 0, 0), (0, 0, 0), (10, 20, 30)],
        ["xyz", "yzx", "zxy"], [True, False, False])
    assert rest_t[0] == pytest.approx((0, 0, 1.0))  # Y-up cm to the library's Z-up metres
    assert rest_t[1] == pytest.approx((0, 0.1, 0))  # children: in the parent's frame, as given
    root = mk.quat_mul(rest_r[0], mk.euler_quat((0, 45, 0)))
    child = mk.quat_mul(mk.euler_quat((0, 0, 90)), mk.euler_quat((30, 0, 0)))
    rotations = [root, child, rest_r[2]]
    translations = [(0.1, 0.2, 0.9), rest_t[1], rest_t[2]]
    tracks = mk.plan_retarget_keys(["root", "child", "still"], [-1, 0, 1], rotations, translations, rest_t,
                                   [(0, 0, 0), (0, 0, 90), (15, 0, 0)], ["xyz", "yzx", "zxy"], 1, [1.0])
    keys = {(j, c): v[0] for j, c, _, v in tracks}
    assert [keys[("root", "rotate" + a)] for a in "XYZ"] == pytest.approx([0, 45, 0], abs=1e-9)
    assert [keys[("child", "rotate" + a)] for a in "XYZ"] == pytest.approx([30, 0, 0], abs=1e-9)
    assert [keys[("still", "rotate" + a)] for a in "XYZ"] == pytest.approx([10, 20, 30], abs=1e-9)
    assert [keys[("root", "translate" + a)] for a in "XYZ"] == pytest.approx([10, 90, -20])  # back to Y-up cm
    assert ("child", "translateX") not in keys and ("still", "translateX") not in keys


# A small Mixamo-named character in a Y-up centimetre scene: name, parent, world position.
_MAYA_CHARACTER = [("mixamorig:Hips", None, (0, 100, 0)), ("mixamorig:Spine", "mixamorig:Hips", (0, 120, 0)),
                   ("mixamorig:Spine2", "mixamorig:Spine", (0, 138, 0)), ("mixamorig:Neck", "mixamorig:Spine2", (0, 150, 0)),
                   ("mixamorig:Head", "mixamorig:Neck", (0, 160, 0))]
for _side, _x in (("Left", 1), ("Right", -1)):
    _MAYA_CHARACTER += [
        ("mixamorig:%sArm" % _side, "mixamorig:Spine2", (18 * _x, 145, 0)),
        ("mixamorig:%sForeArm" % _side, "mixamorig:%sArm" % _side, (45 * _x, 145, 0)),
        ("mixamorig:%sHand" % _side, "mixamorig:%sForeArm" % _side, (70 * _x, 145, 0)),
        ("mixamorig:%sUpLeg" % _side, "mixamorig:Hips", (10 * _x, 95, 0)),
        ("mixamorig:%sLeg" % _side, "mixamorig:%sUpLeg" % _side, (10 * _x, 52, 0)),
        ("mixamorig:%sFoot" % _side, "mixamorig:%sLeg" % _side, (10 * _x, 10, 0)),
        ("mixamorig:%sToeBase" % _side, "mixamorig:%sFoot" % _side, (10 * _x, 2, 12))]


def test_retargeted_keys_rebuild_the_library_joints(solved):
    """A Maya character with joint orients and rotate orders of all kinds: its rest read as
    character_rest does, the solve retargeted onto it, the planned keys played under Maya's
    rules (translate, then jointOrient, then rotate in the rotate order) land on the
    library's joints, in Y-up centimetres."""
    rng = random.Random(5)
    names = [n for n, _, _ in _MAYA_CHARACTER]
    parents = [names.index(p) if p else -1 for _, p, _ in _MAYA_CHARACTER]
    orients = [tuple(rng.uniform(-90, 90) for _ in range(3)) for _ in names]
    rotates = [tuple(rng.uniform(-20, 20) for _ in range(3)) for _ in names]
    orders = [ORDERS[j % 6] for j in range(len(names))]
    world_r, translates = [], []
    for j, (_, _, pos) in enumerate(_MAYA_CHARACTER):
        local = _matmul(mk.euler_to_matrix([math.radians(a) for a in orients[j]], "xyz"),
                        mk.euler_to_matrix([math.radians(a) for a in rotates[j]], orders[j]))
        p = parents[j]
        if p < 0:
            world_r.append(local)
            translates.append(pos)
        else:
            world_r.append(_matmul(world_r[p], local))
            d = [a - b for a, b in zip(pos, _MAYA_CHARACTER[p][2])]
            translates.append(_apply(tuple(zip(*world_r[p])), d))  # into the parent's frame
    rest_t, rest_r = mk.character_rest(translates, orients, rotates, orders, [p < 0 for p in parents])
    onto = solved.retarget(names, parents, rest_t, rest_r)
    frames = 60
    tracks = mk.plan_retarget_keys(names, parents, onto.local_rotations()[:frames], onto.local_translations()[:frames],
                                   rest_t, orients, orders, frames, list(range(frames)))
    channels = {(j, c): v for j, c, _, v in tracks}
    world = onto.world_positions()[:frames]
    worst = 0.0
    for f in range(frames):
        wr, wp = [None] * len(names), [None] * len(names)
        for j, name in enumerate(names):
            t = tuple(channels.get((name, "translate" + a), [translates[j][i]] * frames)[f] for i, a in enumerate("XYZ"))
            r = _matmul(mk.euler_to_matrix([math.radians(a) for a in orients[j]], "xyz"),
                        mk.euler_to_matrix([math.radians(channels[(name, "rotate" + a)][f]) for a in "XYZ"], orders[j]))
            p = parents[j]
            if p < 0:
                wr[j], wp[j] = r, t
            else:
                wr[j] = _matmul(wr[p], r)
                wp[j] = tuple(a + b for a, b in zip(wp[p], _apply(wr[p], t)))
            expected = tuple(a * 100.0 for a in mk.z_up_to_y_up(tuple(float(a) for a in world[f, j])))
            worst = max(worst, max(abs(a - b) for a, b in zip(wp[j], expected)))
    print("retargeted DCC keys (joint orients, 6 rotate orders) vs library joints: max |diff| %.3g cm" % worst)
    assert worst < 0.01  # 0.1 mm
