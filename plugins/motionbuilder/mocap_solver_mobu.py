"""MotionBuilder script: a "MoCap" menu with Import Markers (C3D/TRC as keyed markers under
a null), Solve Selected Markers (the selected markers, or their null, solved by the
toolkit's shipped model into a keyed FBModelSkeleton hierarchy) and Solve onto Selected
Character (the same solve carried onto the selected character's own skeleton).

Install (see plugins/README.md): put this file, ``mocap_native.py``, ``mocap_keys.py`` and
``libmocap_capi.so`` in one folder and add this file to MotionBuilder's
``bin/config/PythonStartup`` folder (or run it from the Python Editor). MotionBuilder works
in centimetres, Y up. All conversion logic is in ``mocap_keys`` (tested in CI without
MotionBuilder); the functions here only make pyfbsdk calls.
"""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import pyfbsdk as fb  # noqa: E402

import mocap_keys  # noqa: E402
import mocap_native  # noqa: E402

MENU = "MoCap"
UNIT_SCALE = 100.0  # MotionBuilder's unit is the centimetre
Y_UP = True


def _fps():
    return fb.FBPlayerControl().GetTransportFpsValue()


def _key(prop, times, values_xyz):
    prop.SetAnimated(True)
    node = prop.GetAnimationNode()
    for c in range(3):
        curve = node.Nodes[c].FCurve
        curve.EditBegin(len(times))
        for t, v in zip(times, values_xyz[c]):
            curve.KeyAdd(fb.FBTime(0, 0, 0, int(round(t))), v)
        curve.EditEnd()


def import_markers(path=None):
    if path is None:
        popup = fb.FBFilePopup()
        popup.Filter = "*.c3d;*.trc"
        if not popup.Execute():
            return None
        path = popup.FullFilename
    take = mocap_native.Library().load_take(path)
    xyz, valid = take.positions()
    labels, frames, rate = take.labels, take.frame_count, take.frame_rate
    times = mocap_keys.frame_times(frames, rate, _fps(), take.first_frame)
    flat = list(xyz.reshape(-1)) if hasattr(xyz, "reshape") else list(xyz)
    group = fb.FBModelNull(os.path.splitext(os.path.basename(path))[0])
    group.Show = True
    for m, label in enumerate(labels):
        marker = fb.FBModelMarker(label)
        marker.Parent = group
        marker.Show = True
        keyed = [f for f in range(frames) if flat[(f * len(labels) + m) * 3] == flat[(f * len(labels) + m) * 3]]
        points = []
        for f in keyed:
            i = (f * len(labels) + m) * 3
            p = mocap_keys.z_up_to_y_up(flat[i:i + 3])
            points.append([a * UNIT_SCALE for a in p])
        if keyed:
            _key(marker.Translation, [times[f] for f in keyed], [[p[c] for p in points] for c in range(3)])
    return group


def _selected_markers():
    selected = fb.FBModelList()
    fb.FBGetSelectedModels(selected)
    out = []
    for model in selected:
        if not isinstance(model, fb.FBModelSkeleton):
            out.extend(list(model.Children) if len(model.Children) else [model])
    return out


def _solve_markers(markers, model_path):
    """The solve of keyed markers and the scene frames it covers, or None."""
    samples, frames = {}, set()
    for model in markers:
        node = model.Translation.GetAnimationNode()
        if node is None:
            continue
        columns = [{k.Time.GetFrame(): k.Value for k in node.Nodes[c].FCurve.Keys} for c in range(3)]
        shared = set(columns[0]) & set(columns[1]) & set(columns[2])
        samples[model.Name] = {t: (columns[0][t], columns[1][t], columns[2][t]) for t in shared}
        frames |= shared
    frame_numbers = sorted(frames)
    if len(frame_numbers) < 2:
        fb.FBMessageBox("MoCap", "The selected markers have no keys", "OK")
        return None
    rate = _fps() / (frame_numbers[1] - frame_numbers[0])
    labels, xyz, valid = mocap_keys.markers_from_samples(samples, frame_numbers, UNIT_SCALE, Y_UP)
    lib = mocap_native.Library()
    try:
        return lib.solver(model_path).solve(lib.take_from_arrays(xyz, labels, rate, valid)), frame_numbers
    except mocap_native.MocapError as e:
        fb.FBMessageBox("MoCap", str(e), "OK")
        return None


def _key_tracks(models, tracks):
    grouped = {}
    for joint, channel, times, values in tracks:
        grouped.setdefault((joint, channel[:-1]), [times, [None, None, None]])[1]["XYZ".index(channel[-1])] = values
    for (joint, kind), (times, xyz_values) in grouped.items():
        prop = models[joint].Translation if kind == "translate" else models[joint].Rotation
        _key(prop, times, xyz_values)


def solve_selected(model_path=None):
    markers = _selected_markers()
    if not markers:
        fb.FBMessageBox("MoCap", "Select markers (or their parent null)", "OK")
        return None
    solved = _solve_markers(markers, model_path)
    if solved is None:
        return None
    result, frame_numbers = solved
    names, parents, rest = result.joint_names, result.parents, result.rest_positions()
    created = {}
    for name, parent, offset in mocap_keys.plan_skeleton(names, parents, rest, UNIT_SCALE, Y_UP):
        joint = fb.FBModelSkeleton(name)
        if parent is not None:
            joint.Parent = created[parent]
        joint.Translation = fb.FBVector3d(*offset)
        joint.Show = True
        created[name] = joint
    tracks = mocap_keys.plan_keys(names, parents, result.local_rotations(), result.local_translations(), rest,
                                  result.frame_count, frame_numbers, UNIT_SCALE, Y_UP)
    _key_tracks(created, tracks)
    return created


# FBModelRotationOrder: kFBEulerXYZ, XZY, YZX, YXZ, ZXY, ZYX ("xyz": X applied first).
ROTATION_ORDERS = ("xyz", "xzy", "yzx", "yxz", "zxy", "zyx")


def solve_onto_selected(model_path=None, joint_map=None):
    """Solves the selected markers onto the selected character's root FBModelSkeleton and
    its skeleton children, read at the current frame as its rest pose (Lcl Translation,
    PreRotation as the joint orient when RotationActive, Lcl Rotation, RotationOrder; the
    root's parent taken as the world), and keys Lcl Rotation = PreRotation^-1 * L, Lcl
    Translation on the root and the pelvis. Untested without MotionBuilder: the conversions
    it feeds (mocap_keys.character_rest, plan_retarget_keys) are tested in CI."""
    markers = _selected_markers()
    selected = fb.FBModelList()
    fb.FBGetSelectedModels(selected)
    roots = [m for m in selected if isinstance(m, fb.FBModelSkeleton)]
    if not markers or not roots:
        fb.FBMessageBox("MoCap", "Select markers (or their parent null) and the character's root joint", "OK")
        return None
    models, parents = [roots[0]], [-1]
    for j, model in enumerate(models):  # parents first
        for child in model.Children:
            if isinstance(child, fb.FBModelSkeleton):
                models.append(child)
                parents.append(j)
    solved = _solve_markers(markers, model_path)
    if solved is None:
        return None
    result, frame_numbers = solved
    orients = [tuple(m.PreRotation) if m.RotationActive else (0.0, 0.0, 0.0) for m in models]
    orders = [ROTATION_ORDERS[min(int(m.RotationOrder), 5)] for m in models]
    rest_t, rest_r = mocap_keys.character_rest([tuple(m.Translation) for m in models], orients,
                                               [tuple(m.Rotation) for m in models], orders,
                                               [p < 0 for p in parents], UNIT_SCALE, Y_UP)
    names = [m.Name for m in models]
    try:
        onto = result.retarget(names, parents, rest_t, rest_r, joint_map=joint_map)
    except mocap_native.MocapError as e:
        fb.FBMessageBox("MoCap", str(e), "OK")
        return None
    tracks = mocap_keys.plan_retarget_keys(names, parents, onto.local_rotations(), onto.local_translations(), rest_t,
                                           orients, orders, onto.frame_count, frame_numbers, UNIT_SCALE, Y_UP)
    _key_tracks(dict(zip(names, models)), tracks)
    return models


def _on_menu(control, event):
    if event.Name == "Import Markers...":
        import_markers()
    elif event.Name == "Solve Selected Markers":
        solve_selected()
    elif event.Name == "Solve onto Selected Character":
        solve_onto_selected()


def install_menu():
    manager = fb.FBMenuManager()
    if manager.GetMenu(MENU) is None:
        manager.InsertLast(None, MENU)
    menu = manager.GetMenu(MENU)
    menu.InsertLast("Import Markers...", 0)
    menu.InsertLast("Solve Selected Markers", 1)
    menu.InsertLast("Solve onto Selected Character", 2)
    menu.OnMenuActivate.Add(_on_menu)


if __name__ in ("__main__", "__builtin__", "builtins"):
    install_menu()
