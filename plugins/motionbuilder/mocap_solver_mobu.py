"""MotionBuilder script: a "MoCap" menu with Import Markers (C3D/TRC as keyed markers under
a null) and Solve Selected Markers (the selected markers, or their null, solved by the
toolkit's shipped model into a keyed FBModelSkeleton hierarchy).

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
        out.extend(list(model.Children) if len(model.Children) else [model])
    return out


def solve_selected(model_path=None):
    markers = _selected_markers()
    if not markers:
        fb.FBMessageBox("MoCap", "Select markers (or their parent null)", "OK")
        return None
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
        result = lib.solver(model_path).solve(lib.take_from_arrays(xyz, labels, rate, valid))
    except mocap_native.MocapError as e:
        fb.FBMessageBox("MoCap", str(e), "OK")
        return None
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
    grouped = {}
    for joint, channel, times, values in tracks:
        grouped.setdefault((joint, channel[:-1]), [times, [None, None, None]])[1]["XYZ".index(channel[-1])] = values
    for (joint, kind), (times, xyz_values) in grouped.items():
        prop = created[joint].Translation if kind == "translate" else created[joint].Rotation
        _key(prop, times, xyz_values)
    return created


def _on_menu(control, event):
    if event.Name == "Import Markers...":
        import_markers()
    elif event.Name == "Solve Selected Markers":
        solve_selected()


def install_menu():
    manager = fb.FBMenuManager()
    if manager.GetMenu(MENU) is None:
        manager.InsertLast(None, MENU)
    menu = manager.GetMenu(MENU)
    menu.InsertLast("Import Markers...", 0)
    menu.InsertLast("Solve Selected Markers", 1)
    menu.OnMenuActivate.Add(_on_menu)


if __name__ in ("__main__", "__builtin__", "builtins"):
    install_menu()
