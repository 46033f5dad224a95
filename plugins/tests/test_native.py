"""The C ABI through Python ctypes (plugins/common/mocap_native.py, what every plugin uses),
checked against the CLI's `mocap solve` of the same file by the same build."""

import ctypes
import os
import threading

import numpy as np
import pytest

import mocap_native


@pytest.fixture(scope="module")
def solved(lib, take_path):
    take = lib.load_take(take_path)
    solver = lib.solver()
    return take, solver, solver.solve(take)


def test_solve_matches_the_cli(solved, cli_world):
    take, solver, result = solved
    assert solver.name in ("holden", "mocap-solver")
    assert result.frame_count == take.frame_count == 810
    assert result.frame_rate == take.frame_rate == 120.0
    names = result.joint_names
    assert sorted(names) == sorted(cli_world["names"])
    ours = result.world_positions()
    theirs = cli_world["world"][:, [cli_world["names"].index(n) for n in names]]
    assert ours.shape == theirs.shape == (810, len(names), 3)
    diff = np.abs(ours - theirs).max()
    print("ctypes world positions vs CLI BVH (independent FK): max |diff| %.3g m" % diff)
    assert diff < 1e-5
    # Parents agree with the BVH's hierarchy, by name.
    for j, p in enumerate(result.parents):
        q = cli_world["parents"][cli_world["names"].index(names[j])]
        assert (p < 0 and q < 0) or names[p] == cli_world["names"][q]


def test_local_transforms_rebuild_the_world_positions(solved):
    _, _, result = solved
    rot, loc, world = result.local_rotations(), result.local_translations(), result.world_positions()
    parents = result.parents
    assert np.allclose(np.linalg.norm(rot, axis=-1), 1, atol=1e-5)

    def matrices(q):
        x, y, z, w = np.moveaxis(q.astype(np.float64), -1, 0)
        return np.stack([
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ], -2)

    r = matrices(rot)
    wr = np.zeros_like(r)
    wp = np.zeros(world.shape)
    for j, p in enumerate(parents):
        if p < 0:
            wr[:, j], wp[:, j] = r[:, j], loc[:, j]
        else:
            wr[:, j] = wr[:, p] @ r[:, j]
            wp[:, j] = wp[:, p] + np.einsum("fij,fj->fi", wr[:, p], loc[:, j])
    assert np.abs(wp - world).max() < 1e-5
    root = parents.index(-1)
    assert np.array_equal(result.root_translations(), world[:, root])
    rest = result.rest_positions()
    assert rest.shape == (len(parents), 3) and np.isfinite(rest).all()


def test_clean_markers_match_the_cli(solved, cli):
    ezc3d = pytest.importorskip("ezc3d")
    take, _, result = solved
    assert result.marker_labels == take.labels
    ours = result.clean_markers()
    c3d = ezc3d.c3d(cli["clean"])
    unit = c3d["parameters"]["POINT"]["UNITS"]["value"][0].strip()
    scale = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}[unit]
    labels = c3d["parameters"]["POINT"]["LABELS"]["value"]
    theirs = np.transpose(c3d["data"]["points"][:3], (2, 1, 0)) * scale  # (frames, markers, 3)
    assert [l.strip() for l in labels] == take.labels
    assert theirs.shape == ours.shape
    both = ~np.isnan(ours) & ~np.isnan(theirs)
    assert both.sum() > 0.9 * ours.size
    diff = np.abs(ours[both] - theirs[both]).max()
    print("ctypes clean markers vs CLI C3D (read by ezc3d): max |diff| %.3g m" % diff)
    assert diff < 1e-5


def test_residuals_and_flagged_frames_match_the_cli_report(solved, cli):
    _, _, result = solved
    report = cli["report"]["residual_m"]
    ours = result.frame_residuals()
    theirs = np.array([np.nan if r is None else r for r in report["per_frame"]], dtype=np.float32)
    assert ours.shape == theirs.shape == (result.frame_count,)
    assert np.array_equal(np.isnan(ours), np.isnan(theirs))
    assert np.nanmax(np.abs(ours - theirs)) < 1e-6
    assert result.flagged_frames == [(r["first"], r["last"]) for r in report["frames_over"]]
    # Every flagged run is over 30 mm and no unflagged frame is.
    flagged = np.zeros(result.frame_count, bool)
    for a, b in result.flagged_frames:
        flagged[a:b + 1] = True
    assert np.all(ours[flagged] > 0.03) and not np.any(ours[~flagged] > 0.03)
    if result.flagged_frames:
        assert any("over 30 mm" in w for w in result.warnings)


def test_the_suit_is_chosen_as_the_cli_chooses_it_and_can_be_forced(solved, cli):
    take, solver, result = solved
    assert result.suit == cli["report"]["suit"]["name"] == "cmu41"
    assert result.suit_summary.startswith("suit cmu41 (chosen by the labels): 41 of its 41 markers")
    # Forced to another suit, the solve names it and says so; an unknown one is an error.
    forced = solver.solve(take, "plug-in-gait")
    assert forced.suit == "plug-in-gait" and "(as asked)" in forced.suit_summary
    with pytest.raises(mocap_native.MocapError, match="neither a shipped suit"):
        solver.solve(take, "no-such-suit")


def test_take_accessors_and_arrays_round_trip(lib, solved):
    take, solver, result = solved
    xyz, valid = take.positions()
    assert xyz.shape == (take.frame_count, take.marker_count, 3)
    assert np.isnan(xyz[~valid]).all() and np.isfinite(xyz[valid]).all()
    assert 0 < valid.mean() <= 1
    # From arrays (gaps as NaN, no validity array) it solves exactly like the file.
    again = solver.solve(lib.take_from_arrays(xyz, take.labels, take.frame_rate))
    assert np.array_equal(again.world_positions(), result.world_positions())


def test_save_writes_what_the_cli_writes(solved, cli, tmp_path):
    _, _, result = solved
    out = tmp_path / "ctypes.bvh"
    result.save(str(out))
    assert out.read_bytes() == open(cli["bvh"], "rb").read()
    for ext in ("glb", "fbx", "c3d", "trc"):
        result.save(str(tmp_path / ("ctypes." + ext)))
        assert (tmp_path / ("ctypes." + ext)).stat().st_size > 1000


def test_one_solver_from_several_threads(solved):
    take, solver, result = solved
    expected = result.world_positions()
    out = [None] * 3

    def work(i):
        out[i] = solver.solve(take).world_positions()

    threads = [threading.Thread(target=work, args=(i,)) for i in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for w in out:
        assert np.array_equal(w, expected)


def test_bad_calls_raise_with_status_and_message(lib, solved, tmp_path):
    take, solver, _ = solved
    missing = str(tmp_path / "missing.c3d")
    with pytest.raises(mocap_native.MocapError) as e:
        lib.load_take(missing)
    assert e.value.name == "IO" and "missing.c3d" in e.value.message
    foreign = lib.take_from_arrays(np.zeros((10, 3, 3)), ["A", "B", "C"], 100.0)
    with pytest.raises(mocap_native.MocapError) as e:
        solver.solve(foreign)
    assert e.value.name == "INCOMPATIBLE" and e.value.message
    with pytest.raises(mocap_native.MocapError) as e:
        lib.take_from_arrays(np.zeros((10, 3, 3)), ["A", "B", "C"], 0.0)
    assert e.value.name == "INVALID_ARGUMENT"
    with pytest.raises(mocap_native.MocapError) as e:
        lib.solver(str(tmp_path / "no-model"))
    assert e.value.message
    # NULL handles straight through ctypes: a status, a message, no crash.
    out = ctypes.c_void_p(1)
    assert lib.dll.mocap_solve(None, take.handle, ctypes.byref(out)) == 1
    assert out.value is None
    assert "solver" in lib.last_error()
    assert lib.dll.mocap_result_joint_parent(None, 0) == -2
    assert lib.dll.mocap_take_frame_count(None) == 0
    assert lib.dll.mocap_result_world_positions(None, None) == 1
    with pytest.raises(mocap_native.MocapError) as e:
        _, _, result = solved
        result.save(str(tmp_path / "x.unknown"))
    assert e.value.name == "INVALID_ARGUMENT"


def test_without_numpy_the_getters_return_flat_arrays(solved, monkeypatch):
    _, _, result = solved
    expected = result.world_positions().reshape(-1)
    monkeypatch.setattr(mocap_native, "np", None)
    flat = result.world_positions()
    assert len(flat) == expected.size
    assert list(flat[:30]) == [float(v) for v in expected[:30]]


def _quat(axis, degrees):
    """x y z w about ``axis``."""
    a = np.asarray(axis, float) / np.linalg.norm(axis) * np.sin(np.radians(degrees) / 2)
    return np.array([a[0], a[1], a[2], np.cos(np.radians(degrees) / 2)])


def _qmul(a, b):
    (ax, ay, az, aw), (bx, by, bz, bw) = a, b
    return np.array([aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz])


def _qrot(q, v):
    u, w = np.asarray(q[:3]), q[3]
    t = 2 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def _conj(q):
    return np.array([-q[0], -q[1], -q[2], q[3]])


# A small Mixamo-named character in a T-pose (Z up, facing -Y, metres): name, parent,
# world rest position. `prop` follows nothing.
MIXAMO = [("mixamorig:Hips", None, (0, 0, 1.0)), ("mixamorig:Spine", "mixamorig:Hips", (0, 0, 1.15)),
          ("mixamorig:Spine2", "mixamorig:Spine", (0, 0, 1.35)), ("mixamorig:Neck", "mixamorig:Spine2", (0, 0, 1.5)),
          ("mixamorig:Head", "mixamorig:Neck", (0, 0, 1.6))]
for _side, _x in (("Left", 1), ("Right", -1)):
    MIXAMO += [("mixamorig:%sArm" % _side, "mixamorig:Spine2", (0.18 * _x, 0, 1.45)),
               ("mixamorig:%sForeArm" % _side, "mixamorig:%sArm" % _side, (0.45 * _x, 0, 1.45)),
               ("mixamorig:%sHand" % _side, "mixamorig:%sForeArm" % _side, (0.7 * _x, 0, 1.45)),
               ("mixamorig:%sUpLeg" % _side, "mixamorig:Hips", (0.1 * _x, 0, 0.95)),
               ("mixamorig:%sLeg" % _side, "mixamorig:%sUpLeg" % _side, (0.1 * _x, 0, 0.52)),
               ("mixamorig:%sFoot" % _side, "mixamorig:%sLeg" % _side, (0.1 * _x, 0, 0.1)),
               ("mixamorig:%sToeBase" % _side, "mixamorig:%sFoot" % _side, (0.1 * _x, -0.12, 0.02))]
MIXAMO.append(("prop", "mixamorig:RightHand", (-0.8, 0, 1.45)))


def _framed(joints, seed=5):
    """Names, parents and DCC-style rest transforms of ``joints`` with a random rest
    orientation on every joint: translations in the parent's rest frame, rotations relative
    to the parent (x y z w)."""
    rng = np.random.default_rng(seed)
    names = [n for n, _, _ in joints]
    parents = [names.index(p) if p else -1 for _, p, _ in joints]
    world_q = [_quat(rng.normal(size=3), rng.uniform(20, 160)) for _ in joints]
    pos = [np.array(p, float) for _, _, p in joints]
    t, r = [], []
    for j, p in enumerate(parents):
        if p < 0:
            t.append(pos[j])
            r.append(world_q[j])
        else:
            t.append(_qrot(_conj(world_q[p]), pos[j] - pos[p]))
            r.append(_qmul(_conj(world_q[p]), world_q[j]))
    return names, parents, np.array(t), np.array(r)


def test_retarget_onto_a_framed_mixamo_character(solved):
    _, _, result = solved
    names, parents, t, r = _framed(MIXAMO)
    out = result.retarget(names, parents, t, r)
    assert out.joint_names == names and out.parents == parents
    assert out.frame_count == result.frame_count and out.frame_rate == result.frame_rate
    rot, loc, world = out.local_rotations(), out.local_translations(), out.world_positions()
    assert rot.shape == (result.frame_count, len(names), 4)
    assert np.allclose(np.linalg.norm(rot, axis=-1), 1, atol=1e-5)
    # `prop` follows nothing: its rest rotation, every frame, and a warning names it.
    prop = names.index("prop")
    same = np.minimum(np.abs(rot[:, prop] - r[prop]).max(-1), np.abs(rot[:, prop] + r[prop]).max(-1))
    assert same.max() < 1e-6
    assert any("keep their rest pose" in w and "prop" in w for w in out.warnings)
    # Translations are the rest ones but the pelvis's (the root here); world positions are
    # their forward kinematics.
    assert np.allclose(loc[:, 1:], t[None, 1:], atol=1e-6)
    wq, wp = [None] * len(names), [None] * len(names)
    for f in (0, result.frame_count // 2):
        for j, p in enumerate(parents):
            wq[j] = rot[f, j] if p < 0 else _qmul(wq[p], rot[f, j])
            wp[j] = loc[f, j] if p < 0 else wp[p] + _qrot(wq[p], loc[f, j])
        assert np.abs(np.array(wp) - world[f]).max() < 1e-5
    # The mapped joints move; bone lengths stay the character's.
    moved = np.linalg.norm(world - world[:1], axis=-1).max(axis=0)
    assert (moved[:prop] > 0.05).all(), dict(zip(names, moved))
    lengths = np.linalg.norm(world[:, 1:] - world[:, parents[1:]], axis=-1)
    assert np.abs(lengths - np.linalg.norm(t[1:], axis=-1)).max() < 1e-5
    # The same character without rest orientations gets the same world motion (within
    # float32 rounding of the rest frames, which the foot IK carries further).
    flat_t = np.array([p if parents[j] < 0 else np.subtract(p, MIXAMO[parents[j]][2])
                       for j, (_, _, p) in enumerate(MIXAMO)])
    flat = result.retarget(names, parents, flat_t, np.tile([0, 0, 0, 1.0], (len(names), 1)))
    diff = np.abs(flat.world_positions() - world).max()
    print("retarget onto the Mixamo character, framed vs world-aligned rest: max |diff| %.3g m" % diff)
    assert diff < 1e-3


def test_retarget_fails_on_a_character_without_legs(solved):
    _, _, result = solved
    legless = [j for j in MIXAMO if "Leg" not in j[0] and "Foot" not in j[0] and "Toe" not in j[0]]
    names, parents, t, r = _framed(legless)
    with pytest.raises(mocap_native.MocapError) as e:
        result.retarget(names, parents, t, r)
    assert e.value.name == "INCOMPATIBLE"
    assert "map" in e.value.message and "mixamorig:Hips" in e.value.message
    # A joint map that names the parts is accepted (as JSON); arrays of the wrong size are not.
    with pytest.raises(ValueError):
        result.retarget(names, parents, t[:-1], r)
    legs = {"l_thigh": "left_hip", "l_knee": "left_knee", "l_ankle": "left_ankle",
            "r_thigh": "right_hip", "r_knee": "right_knee", "r_ankle": "right_ankle"}
    mapped = legless + [("l_thigh", "mixamorig:Hips", (0.1, 0, 0.95)), ("l_knee", "l_thigh", (0.1, 0, 0.52)),
                        ("l_ankle", "l_knee", (0.1, 0, 0.1)), ("r_thigh", "mixamorig:Hips", (-0.1, 0, 0.95)),
                        ("r_knee", "r_thigh", (-0.1, 0, 0.52)), ("r_ankle", "r_knee", (-0.1, 0, 0.1))]
    names, parents, t, r = _framed(mapped)
    out = result.retarget(names, parents, t, r, joint_map=legs, pin_feet=False)
    assert out.joint_names == names
