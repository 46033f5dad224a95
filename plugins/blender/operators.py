"""Operators: Import Markers, Solve Selected, Solve onto Armature, Export. They turn
properties into keyword arguments, call the native library (``native.py``, ctypes over
libmocap_capi) and build the scene with ``scene.py``. Errors go to ``self.report``."""

import json
import os
import time

import bpy
import numpy as np
from bpy.props import BoolProperty, EnumProperty, PointerProperty, StringProperty
from bpy_extras.io_utils import ExportHelper, ImportHelper

from . import native, scene

KEYFRAMES_HELP = ("Key every marker at every frame (editable, but seconds per minute of capture) "
                  "instead of playing the take through geometry nodes")

UNIT_ITEMS = (
    ("AUTO", "As the File Says", "The unit the file declares"),
    ("MM", "Millimetres", ""),
    ("CM", "Centimetres", ""),
    ("M", "Metres", ""),
    ("IN", "Inches", ""),
)

# Solved results by armature object name, for Export (a re-solve from the armature's
# marker cloud is the fallback, e.g. after reopening the .blend file).
_RESULTS = {}
_SOLVERS = {}


def library():
    return native.Library()


def solver(model_path):
    key = bpy.path.abspath(model_path) if model_path else ""
    if key not in _SOLVERS:
        _SOLVERS[key] = library().solver(key or None)
    return _SOLVERS[key]


def blender_units_per_metre(context):
    s = context.scene.unit_settings.scale_length
    return 1.0 / s if s > 0 else 1.0


class _Progress:
    def __init__(self, context, steps):
        self.wm = context.window_manager
        try:
            self.wm.progress_begin(0, steps)
        except Exception:  # no window (background)
            self.wm = None

    def update(self, step):
        if self.wm is not None:
            self.wm.progress_update(step)

    def end(self):
        if self.wm is not None:
            self.wm.progress_end()


def import_markers(context, filepath, units="AUTO", update_scene_fps=True, keyframes=False, report=print):
    """Reads a C3D/TRC file through the library and builds its marker cloud (played by
    geometry nodes, or keyed with ``keyframes``); returns the cloud's parent empty (selected
    and active)."""
    t0 = time.perf_counter()
    take = library().load_take(filepath, unit=units)
    xyz, valid = take.positions()
    rate, first = take.frame_rate, take.first_frame
    sc = context.scene
    if update_scene_fps:
        fps = max(1, int(round(rate)))
        sc.render.fps = fps
        sc.render.fps_base = fps / rate
    scene_fps = sc.render.fps / sc.render.fps_base
    frames = take.frame_count
    name = os.path.splitext(os.path.basename(filepath))[0]
    parent = scene.build_marker_cloud(
        context, name, take.labels, xyz, valid, rate, float(first), scene_fps,
        scale=blender_units_per_metre(context), source=filepath, keyframes=keyframes,
    )
    if update_scene_fps and frames:
        sc.frame_start = int(first)
        sc.frame_end = int(round(first + (frames - 1) * scene_fps / rate))
    for o in context.view_layer.objects.selected:
        o.select_set(False)
    parent.select_set(True)
    context.view_layer.objects.active = parent
    report({"INFO"}, "Imported %d markers x %d frames at %g Hz in %.2f s"
           % (take.marker_count, frames, rate, time.perf_counter() - t0))
    return parent


# Custom properties of a solved armature: its runs of frames over 30 mm mean residual, and
# the suit it was solved as.
PROP_FLAGGED = "mocap_flagged_frames"
PROP_SUIT = "mocap_suit"

MAP_HELP = ('A JSON file naming the bones the names do not tell: {"bone name": "body24 part"}, '
            'e.g. {"leg_joint_L_1": "left_hip"}')
SUIT_HELP = ("The suit the markers wear: a shipped suit (cmu41, plug-in-gait, production53, paper56, "
             "optitrack-baseline, motion-analysis, qualisys-anatomical) or a suit JSON file; "
             "empty: chosen by the marker names")


def _solve(context, markers, model_path, suit):
    """The take arrays of marker empties (``scene.take_arrays``) and their solve."""
    data = scene.take_arrays(markers, context.scene.render.fps / context.scene.render.fps_base)
    take = library().take_from_arrays(data["xyz"], data["labels"], data["rate"], data["valid"])
    result = solver(model_path).solve(take, bpy.path.abspath(suit) if suit.endswith(".json") else suit or None)
    return data, result


def solve_markers(context, markers, model_path="", clean_markers=False, report=print, suit=""):
    """Solves marker empties (a cloud's, or any with location keys) into a new armature with
    an action over the same frames; returns the armature object."""
    progress = _Progress(context, 4)
    try:
        data, result = _solve(context, markers, model_path, suit)
        for w in result.warnings:
            report({"WARNING"}, w)
        progress.update(2)
        names, parents = result.joint_names, result.parents
        rest = result.rest_positions()
        offsets = np.array([rest[j] - rest[p] if p >= 0 else rest[j] for j, p in enumerate(parents)])
        scale = data["scale"]
        base = data["cloud"].name if data["cloud"] is not None else "Markers"
        obj, rest_q = scene.build_armature(context, base + "_solved", names, parents, rest, scale)
        frames = result.frame_count
        times = (data["start"] + np.arange(frames, dtype=np.float64) * data["step"]).astype(np.float32)
        scene.key_armature(
            obj, names, parents, rest_q, offsets, result.local_rotations(), result.local_translations(),
            times, scale=scale, name=obj.name + "Action",
        )
        progress.update(3)
        if data["cloud"] is not None:
            obj[scene.PROP_CLOUD + "_name"] = data["cloud"].name
        obj[PROP_SUIT] = result.suit_summary
        # Where the solve did not explain its markers, in scene frames, for the panel.
        obj[PROP_FLAGGED] = ", ".join(
            "%g" % (data["start"] + a * data["step"]) if a == b
            else "%g-%g" % (data["start"] + a * data["step"], data["start"] + b * data["step"])
            for a, b in result.flagged_frames
        )
        if clean_markers:
            clean = result.clean_markers()
            scene.build_marker_cloud(
                context, base + "_clean", result.marker_labels, clean, ~np.isnan(clean).any(axis=2),
                data["rate"], data["start"], data["step"] * data["rate"], scale=scale,
            )
        _RESULTS[obj.name] = result
        for o in context.view_layer.objects.selected:
            o.select_set(False)
        obj.select_set(True)
        context.view_layer.objects.active = obj
        return obj, result
    finally:
        progress.end()


def solve_onto_armature(context, markers, armature, model_path="", suit="", map_path="", pin_feet=True,
                        report=print):
    """Solves marker empties and carries the motion onto ``armature`` (a character of its
    own: Mixamo, Unreal, Rigify... bones found by name, see ``mocap solve --onto``), keyed
    as a new action on its pose bones over the take's frames. Returns (keyed bone names,
    the retargeted result)."""
    data, result = _solve(context, markers, model_path, suit)
    joint_map = None
    if map_path:
        with open(bpy.path.abspath(map_path)) as f:
            joint_map = json.load(f)
    names, parents, rest_t, rest_r, metres = scene.armature_joints(armature, 1.0 / data["scale"])
    onto = result.retarget(names, parents, rest_t, rest_r, joint_map=joint_map, pin_feet=pin_feet)
    # The solve's warnings, and which bones keep their rest pose.
    for w in onto.warnings:
        report({"WARNING"}, w)
    times = (data["start"] + np.arange(onto.frame_count, dtype=np.float64) * data["step"]).astype(np.float32)
    keyed, travelled = scene.key_retargeted(armature, names, rest_t, rest_r, onto.local_rotations(),
                                            onto.local_translations(), times, metres, name=armature.name + "Action")
    stuck = [n for n in travelled if armature.data.bones[n].use_connect]
    if stuck:
        report({"WARNING"}, "Connected bones cannot travel (Blender ignores their location): %s" % ", ".join(stuck))
    armature[PROP_SUIT] = result.suit_summary
    _RESULTS[armature.name] = onto
    return keyed, onto


def target_armature(context, name=""):
    """The armature named ``name``, else the active object when it is an armature."""
    obj = bpy.data.objects.get(name) if name else context.active_object
    return obj if obj is not None and obj.type == "ARMATURE" else None


class MOCAP_OT_import_markers(bpy.types.Operator, ImportHelper):
    """Import a C3D or TRC marker take as animated empties under one parent"""

    bl_idname = "mocap.import_markers"
    bl_label = "Import Markers"
    bl_options = {"REGISTER", "UNDO"}

    filter_glob: StringProperty(default="*.c3d;*.trc", options={"HIDDEN"})
    units: EnumProperty(name="Units", items=UNIT_ITEMS, default="AUTO")
    update_scene_fps: BoolProperty(name="Set Scene Frame Rate", default=True,
                                   description="Set the scene's frame rate and range to the take's")
    keyframes: BoolProperty(name="Keyframes", default=False, description=KEYFRAMES_HELP)

    def execute(self, context):
        try:
            import_markers(context, self.filepath, units=self.units, update_scene_fps=self.update_scene_fps,
                           keyframes=self.keyframes, report=self.report)
        except (native.MocapError, OSError, ValueError) as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        return {"FINISHED"}


class MOCAP_OT_solve_selected(bpy.types.Operator):
    """Solve the selected marker cloud (or marker empties) onto a new armature"""

    bl_idname = "mocap.solve_selected"
    bl_label = "Solve Selected"
    bl_options = {"REGISTER", "UNDO"}

    model_path: StringProperty(name="Model", subtype="DIR_PATH", default="",
                               description="A trained model folder; empty: the shipped model")
    clean_markers: BoolProperty(name="Clean Markers", default=False,
                                description="Also create empties for the solved (clean) markers")
    suit: StringProperty(name="Suit", default="", description=SUIT_HELP)

    def execute(self, context):
        markers = scene.cloud_markers(context.selected_objects)
        if not markers:
            self.report({"ERROR"}, "Select a marker cloud (or marker empties) imported with Import Markers")
            return {"CANCELLED"}
        t0 = time.perf_counter()
        try:
            obj, result = solve_markers(context, markers, self.model_path, self.clean_markers, report=self.report,
                                        suit=self.suit)
        except (native.MocapError, OSError, ValueError) as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        self.report({"INFO"}, "Solved %d frames with %s into %s in %.2f s"
                    % (result.frame_count, solver(self.model_path).name, obj.name, time.perf_counter() - t0))
        return {"FINISHED"}


class MOCAP_OT_solve_onto_armature(bpy.types.Operator):
    """Solve the selected marker cloud onto a character armature (the active one, or Armature)"""

    bl_idname = "mocap.solve_onto_armature"
    bl_label = "Solve onto Armature"
    bl_options = {"REGISTER", "UNDO"}

    armature: StringProperty(name="Armature", default="",
                             description="The character's armature object; empty: the active object")
    model_path: StringProperty(name="Model", subtype="DIR_PATH", default="",
                               description="A trained model folder; empty: the shipped model")
    suit: StringProperty(name="Suit", default="", description=SUIT_HELP)
    map_path: StringProperty(name="Bone Map", subtype="FILE_PATH", default="", description=MAP_HELP)
    pin_feet: BoolProperty(name="Pin Feet", default=True, description="Keep standing feet in place (leg IK)")

    def execute(self, context):
        armature = target_armature(context, self.armature)
        markers = scene.cloud_markers(context.selected_objects)
        if armature is None or not markers:
            self.report({"ERROR"}, "Select a marker cloud and make the character's armature active "
                                   "(or choose it as Armature)")
            return {"CANCELLED"}
        t0 = time.perf_counter()
        try:
            keyed, onto = solve_onto_armature(context, markers, armature, self.model_path, self.suit, self.map_path,
                                              self.pin_feet, report=self.report)
        except (native.MocapError, OSError, ValueError) as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        self.report({"INFO"}, "Solved %d frames onto %s: %d of its %d bones keyed in %.2f s"
                    % (onto.frame_count, armature.name, len(keyed), len(armature.data.bones), time.perf_counter() - t0))
        return {"FINISHED"}


class MOCAP_OT_export(bpy.types.Operator, ExportHelper):
    """Export the active solved armature (BVH, FBX, GLB, glTF) or its clean markers (C3D, TRC)"""

    bl_idname = "mocap.export"
    bl_label = "Export"

    filename_ext = ".bvh"
    filter_glob: StringProperty(default="*.bvh;*.fbx;*.glb;*.gltf;*.c3d;*.trc", options={"HIDDEN"})
    check_extension = False

    def execute(self, context):
        obj = context.active_object
        if obj is None or obj.type != "ARMATURE":
            self.report({"ERROR"}, "Select an armature made by Solve Selected")
            return {"CANCELLED"}
        try:
            result = _RESULTS.get(obj.name)
            if result is None:
                cloud = bpy.data.objects.get(obj.get(scene.PROP_CLOUD + "_name", ""))
                if cloud is None:
                    self.report({"ERROR"}, "%s was not solved in this session and its marker cloud is gone" % obj.name)
                    return {"CANCELLED"}
                data = scene.take_arrays(scene.cloud_markers([cloud]),
                                         context.scene.render.fps / context.scene.render.fps_base)
                take = library().take_from_arrays(data["xyz"], data["labels"], data["rate"], data["valid"])
                result = solver("").solve(take)
            result.save(bpy.path.abspath(self.filepath))
        except (native.MocapError, OSError, ValueError) as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        self.report({"INFO"}, "Exported %s" % self.filepath)
        return {"FINISHED"}


class MocapSettings(bpy.types.PropertyGroup):
    units: EnumProperty(name="Units", items=UNIT_ITEMS, default="AUTO",
                        description="The length unit of imported files")
    update_scene_fps: BoolProperty(name="Set Scene Frame Rate", default=True)
    keyframes: BoolProperty(name="Keyframes", default=False, description=KEYFRAMES_HELP)
    model_path: StringProperty(name="Model", subtype="DIR_PATH", default="",
                               description="A trained model folder; empty: the shipped model")
    clean_markers: BoolProperty(name="Clean Markers", default=False)
    suit: StringProperty(name="Suit", default="", description=SUIT_HELP)
    target: PointerProperty(name="Armature", type=bpy.types.Object, poll=lambda _, o: o.type == "ARMATURE",
                            description="The character to solve onto; empty: the active armature")
    map_path: StringProperty(name="Bone Map", subtype="FILE_PATH", default="", description=MAP_HELP)
    pin_feet: BoolProperty(name="Pin Feet", default=True, description="Keep standing feet in place (leg IK)")


classes = (MocapSettings, MOCAP_OT_import_markers, MOCAP_OT_solve_selected, MOCAP_OT_solve_onto_armature,
           MOCAP_OT_export)


def menu_import(self, context):
    self.layout.operator(MOCAP_OT_import_markers.bl_idname, text="Mocap Markers (.c3d, .trc)")


def register():
    for cls in classes:
        bpy.utils.register_class(cls)
    bpy.types.Scene.mocap_settings = bpy.props.PointerProperty(type=MocapSettings)
    bpy.types.TOPBAR_MT_file_import.append(menu_import)


def unregister():
    bpy.types.TOPBAR_MT_file_import.remove(menu_import)
    del bpy.types.Scene.mocap_settings
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
    _RESULTS.clear()
    _SOLVERS.clear()
