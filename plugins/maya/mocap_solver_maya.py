"""Maya plug-in: a "MoCap" menu with Import Markers (C3D/TRC as keyed locators under a group)
and Solve Selected Markers (the selected locators, or their group, solved by the toolkit's
shipped model into a keyed joint hierarchy).

Install (see plugins/README.md): put this file, ``mocap_native.py``, ``mocap_keys.py`` and
``libmocap_capi.so`` in one folder on MAYA_PLUG_IN_PATH and PYTHONPATH, then load it in the
Plug-in Manager. All conversion logic is in ``mocap_keys`` (tested in CI without Maya); the
functions here only make Maya calls. Keys are written in bulk with MFnAnimCurve.addKeys.
"""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import maya.api.OpenMaya as om  # noqa: E402
import maya.api.OpenMayaAnim as oma  # noqa: E402
import maya.cmds as cmds  # noqa: E402

import mocap_keys  # noqa: E402
import mocap_native  # noqa: E402

MENU = "mocapSolverMenu"
UNIT_SCALE = {"mm": 1000.0, "cm": 100.0, "m": 1.0, "in": 100.0 / 2.54, "ft": 100.0 / 30.48, "yd": 100.0 / 91.44}


def maya_useNewAPI():
    """Tells Maya this plug-in uses the Python API 2.0."""


def _scene():
    unit_scale = UNIT_SCALE[cmds.currentUnit(query=True, linear=True)]
    y_up = cmds.upAxis(query=True, axis=True) == "y"
    fps = om.MTime(1.0, om.MTime.kSeconds).asUnits(om.MTime.uiUnit())
    return unit_scale, y_up, fps


def _key(node, attribute, times, values, angular=False):
    plug = om.MSelectionList().add("%s.%s" % (node, attribute)).getPlug(0)
    curve = oma.MFnAnimCurve()
    curve.create(plug, oma.MFnAnimCurve.kAnimCurveTA if angular else oma.MFnAnimCurve.kAnimCurveTL)
    unit = om.MTime.uiUnit()
    curve.addKeys([om.MTime(t, unit) for t in times], values,
                  oma.MFnAnimCurve.kTangentLinear, oma.MFnAnimCurve.kTangentLinear)


def import_markers(path=None):
    if path is None:
        picked = cmds.fileDialog2(fileFilter="Markers (*.c3d *.trc)", fileMode=1)
        if not picked:
            return None
        path = picked[0]
    unit_scale, y_up, fps = _scene()
    take = mocap_native.Library().load_take(path)
    xyz, valid = take.positions()
    labels, frames, rate = take.labels, take.frame_count, take.frame_rate
    times = mocap_keys.frame_times(frames, rate, fps, take.first_frame)
    group = cmds.group(empty=True, name=os.path.splitext(os.path.basename(path))[0])
    flat = list(xyz.reshape(-1)) if hasattr(xyz, "reshape") else list(xyz)
    for m, label in enumerate(labels):
        loc = cmds.spaceLocator(name=label.replace(":", "_"))[0]
        cmds.parent(loc, group)
        keyed = [f for f in range(frames) if flat[(f * len(labels) + m) * 3] == flat[(f * len(labels) + m) * 3]]
        if not keyed:
            continue
        points = []
        for f in keyed:
            p = flat[(f * len(labels) + m) * 3:(f * len(labels) + m) * 3 + 3]
            p = mocap_keys.z_up_to_y_up(p) if y_up else p
            points.append([a * unit_scale for a in p])
        for c, axis in enumerate(mocap_keys.AXES):
            _key(loc, "translate" + axis, [times[f] for f in keyed], [p[c] for p in points])
    cmds.select(group)
    return group


def _selected_markers():
    out = []
    for node in cmds.ls(selection=True, transforms=True) or []:
        children = cmds.listRelatives(node, children=True, type="transform") or []
        out.extend(children if children else [node])
    return out


def solve_selected(model_path=None):
    markers = _selected_markers()
    if not markers:
        cmds.warning("MoCap: select marker locators (or their group)")
        return None
    unit_scale, y_up, fps = _scene()
    samples, frames = {}, set()
    for node in markers:
        columns = []
        for axis in mocap_keys.AXES:
            t = cmds.keyframe(node, attribute="translate" + axis, query=True, timeChange=True) or []
            v = cmds.keyframe(node, attribute="translate" + axis, query=True, valueChange=True) or []
            columns.append(dict(zip(t, v)))
        shared = set(columns[0]) & set(columns[1]) & set(columns[2])
        samples[node.split("|")[-1]] = {t: (columns[0][t], columns[1][t], columns[2][t]) for t in shared}
        frames |= shared
    frame_numbers = sorted(frames)
    if len(frame_numbers) < 2:
        cmds.warning("MoCap: the selected markers have no keys")
        return None
    rate = fps / (frame_numbers[1] - frame_numbers[0])
    labels, xyz, valid = mocap_keys.markers_from_samples(samples, frame_numbers, unit_scale, y_up)
    lib = mocap_native.Library()
    result = lib.solver(model_path).solve(lib.take_from_arrays(xyz, labels, rate, valid))
    for w in result.warnings:
        cmds.warning("MoCap: " + w)
    names, parents, rest = result.joint_names, result.parents, result.rest_positions()
    cmds.select(clear=True)
    created = {}
    for name, parent, offset in mocap_keys.plan_skeleton(names, parents, rest, unit_scale, y_up):
        if parent is not None:
            cmds.select(created[parent])
        else:
            cmds.select(clear=True)
        created[name] = cmds.joint(name=name, position=offset, relative=True)
    tracks = mocap_keys.plan_keys(names, parents, result.local_rotations(), result.local_translations(), rest,
                                  result.frame_count, frame_numbers, unit_scale, y_up)
    for joint, channel, times, values in tracks:
        angular = channel.startswith("rotate")
        _key(created[joint], channel, times, [om.MAngle(v, om.MAngle.kDegrees).asRadians() for v in values]
             if angular else values, angular)
    cmds.select(created[names[parents.index(-1)]])
    return created


def _menu():
    if cmds.menu(MENU, exists=True):
        cmds.deleteUI(MENU)
    cmds.menu(MENU, label="MoCap", parent="MayaWindow", tearOff=True)
    cmds.menuItem(label="Import Markers...", command=lambda *_: import_markers())
    cmds.menuItem(label="Solve Selected Markers", command=lambda *_: solve_selected())


def initializePlugin(plugin):
    om.MFnPlugin(plugin, "mocap toolkit", "0.1.0")
    _menu()


def uninitializePlugin(plugin):
    if cmds.menu(MENU, exists=True):
        cmds.deleteUI(MENU)
