"""Maya plug-in: a "MoCap" menu with Import Markers (C3D/TRC as keyed locators under a group),
Solve Selected Markers (the selected locators, or their group, solved by the toolkit's
shipped model into a keyed joint hierarchy) and Solve onto Selected Character (the same solve
carried onto the selected character's own joints, ``mocap solve --onto``).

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
        if cmds.nodeType(node) == "joint":
            continue
        children = cmds.listRelatives(node, children=True, type="transform") or []
        out.extend(children if children else [node])
    return out


def _solve_markers(markers, model_path, unit_scale, y_up, fps):
    """The solve of keyed marker locators and the scene frames it covers, or None."""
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
    return lib.solver(model_path).solve(lib.take_from_arrays(xyz, labels, rate, valid)), frame_numbers


def solve_selected(model_path=None):
    markers = _selected_markers()
    if not markers:
        cmds.warning("MoCap: select marker locators (or their group)")
        return None
    unit_scale, y_up, fps = _scene()
    solved = _solve_markers(markers, model_path, unit_scale, y_up, fps)
    if solved is None:
        return None
    result, frame_numbers = solved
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


ROTATE_ORDERS = ("xyz", "yzx", "zxy", "xzy", "yxz", "zyx")  # Maya's rotateOrder enum


def solve_onto_selected(model_path=None, joint_map=None):
    """Solves the selected markers onto the selected character's root joint and its joint
    hierarchy, read at the current frame as its rest pose (translate, jointOrient, rotate,
    rotateOrder; rotateAxis is taken as zero and the root's parent as the world), and keys
    rotate = jointOrient^-1 * L on every joint, translate on the root and the pelvis.
    Untested without Maya: the conversions it feeds (mocap_keys.character_rest,
    plan_retarget_keys) are tested in CI; these calls are not."""
    markers = _selected_markers()
    roots = cmds.ls(selection=True, type="joint", long=True) or []
    if not markers or not roots:
        cmds.warning("MoCap: select marker locators (or their group) and the character's root joint")
        return None
    joints, parents = [roots[0]], [-1]
    for j in joints:  # parents first
        for child in cmds.listRelatives(j, children=True, type="joint", fullPath=True) or []:
            joints.append(child)
            parents.append(joints.index(j))
    unit_scale, y_up, fps = _scene()
    solved = _solve_markers(markers, model_path, unit_scale, y_up, fps)
    if solved is None:
        return None
    result, frame_numbers = solved
    orients = [cmds.getAttr(j + ".jointOrient")[0] for j in joints]
    orders = [ROTATE_ORDERS[cmds.getAttr(j + ".rotateOrder")] for j in joints]
    rest_t, rest_r = mocap_keys.character_rest([cmds.getAttr(j + ".translate")[0] for j in joints], orients,
                                               [cmds.getAttr(j + ".rotate")[0] for j in joints], orders,
                                               [p < 0 for p in parents], unit_scale, y_up)
    names = [j.split("|")[-1] for j in joints]
    try:
        onto = result.retarget(names, parents, rest_t, rest_r, joint_map=joint_map)
    except mocap_native.MocapError as e:
        cmds.warning("MoCap: " + str(e))
        return None
    for w in onto.warnings:
        cmds.warning("MoCap: " + w)
    tracks = mocap_keys.plan_retarget_keys(names, parents, onto.local_rotations(), onto.local_translations(), rest_t,
                                           orients, orders, onto.frame_count, frame_numbers, unit_scale, y_up)
    for joint, channel, times, values in tracks:
        node = joints[names.index(joint)]
        cmds.cutKey(node, attribute=channel, clear=True)  # a plug takes one anim curve
        angular = channel.startswith("rotate")
        _key(node, channel, times, [om.MAngle(v, om.MAngle.kDegrees).asRadians() for v in values]
             if angular else values, angular)
    return joints


def _menu():
    if cmds.menu(MENU, exists=True):
        cmds.deleteUI(MENU)
    cmds.menu(MENU, label="MoCap", parent="MayaWindow", tearOff=True)
    cmds.menuItem(label="Import Markers...", command=lambda *_: import_markers())
    cmds.menuItem(label="Solve Selected Markers", command=lambda *_: solve_selected())
    cmds.menuItem(label="Solve onto Selected Character", command=lambda *_: solve_onto_selected())


def initializePlugin(plugin):
    om.MFnPlugin(plugin, "mocap toolkit", "0.1.0")
    _menu()


def uninitializePlugin(plugin):
    if cmds.menu(MENU, exists=True):
        cmds.deleteUI(MENU)
