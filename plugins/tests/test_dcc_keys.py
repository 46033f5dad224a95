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
