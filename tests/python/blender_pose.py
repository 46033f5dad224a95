"""Imports a BVH, FBX or glTF/GLB file with Blender's own importer and dumps the
evaluated world position of every joint at the requested frames, as JSON.

    python blender_pose.py --format {bvh,fbx,glb} IN OUT.json --frames 0,10,20 [--fps 120] [--scale 0.01]

Used by crates/mocap-formats/tests/blender.rs to check our writers (and our forward
kinematics) against an independent reader. Needs `bpy` (Blender as a Python module,
4.5 LTS); runs headless.

Output:
    {"blender": "4.5.15", "format": "bvh", "kind": "armature",
     "bones": [names in Blender's order], "fps": scene fps (render.fps / fps_base),
     "frame_range": [first, last] of the imported action,
     "key_count": distinct key times over all curves of the action,
     "key_times": {"i": the i-th key time, in Blender frames},
     "frame_map": {"i": the Blender frame sampled for our frame i},
     "frames": {"i": {"bone": [x, y, z]}},
     "rest": {"bone": {"head": [x, y, z], "length": metres, "children": n}} (armatures)}

Our frame i is sampled where Blender put its i-th key (key_times[i]; frame_range[0] + i
when there are fewer keys): importers convert seconds to frames with their own arithmetic
(not always at whole frames, see blender.rs), and sampling at the key keeps the pose
check apart from that timing check. Positions are in Blender's
world space (metres, Z up: the same as mocap-core's). A pose bone's head is its joint,
so heads are what we compare (tails depend on importer bone-orientation heuristics).
When the importer makes no armature (glTF nodes that no skin uses become empties), the
animated objects' world translations are reported instead, with kind "objects".
"""

import argparse
import json
import os
import sys
import tempfile


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--format", required=True, choices=["bvh", "fbx", "glb", "gltf"])
    ap.add_argument("input")
    ap.add_argument("output")
    ap.add_argument("--frames", default="0", help="comma-separated frame indices, from 0")
    ap.add_argument(
        "--fps",
        type=float,
        help="scene frame rate to set before importing (glTF stores times, not a rate: "
        "its importer turns seconds into frames at the scene's rate)",
    )
    ap.add_argument(
        "--scale",
        type=float,
        default=0.01,
        help="BVH only: metres per file unit (our BVH writer stores centimetres)",
    )
    args = ap.parse_args()
    frames = [int(f) for f in args.frames.split(",") if f.strip()]

    # Blender writes its config and caches under these: keep them out of $HOME.
    # They must be set before bpy is imported.
    scratch = None
    for var in ("BLENDER_USER_RESOURCES", "XDG_CACHE_HOME"):
        if not os.environ.get(var):
            scratch = scratch or tempfile.mkdtemp(prefix="blender_pose_")
            os.environ[var] = os.path.join(scratch, var.lower())

    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    if args.fps:
        set_fps(scene, args.fps)

    path = os.path.abspath(args.input)
    if args.format == "bvh":
        # Our BVH writer stores centimetres, Y up, -Z forward (so file (x, y, z) is
        # (x, -z, y) in Z up), which is how our reader reads any BVH: these options
        # make Blender read it the same way.
        result = bpy.ops.import_anim.bvh(
            filepath=path,
            global_scale=args.scale,
            rotate_mode="NATIVE",
            axis_forward="-Z",
            axis_up="Y",
            update_scene_fps=True,
            update_scene_duration=True,
        )
    elif args.format == "fbx":
        # FBX declares its own unit and axes; keep bone orientations and leaf bones as
        # stored so every joint is a bone with its head at the joint.
        result = bpy.ops.import_scene.fbx(
            filepath=path, automatic_bone_orientation=False, ignore_leaf_bones=False
        )
    else:
        result = bpy.ops.import_scene.gltf(filepath=path, bone_heuristic="TEMPERANCE")
    if "FINISHED" not in result:
        sys.exit(f"blender_pose: the {args.format} importer returned {result}")

    arms = [o for o in scene.objects if o.type == "ARMATURE"]
    if arms:
        # Several armatures only if the file has several roots: take the biggest.
        arm = max(arms, key=lambda o: len(o.data.bones))
        action = arm.animation_data.action if arm.animation_data else None
        actions = [action] if action else []
        names = [b.name for b in arm.pose.bones]
        kind = "armature"
    else:
        animated = [o for o in scene.objects if o.animation_data and o.animation_data.action]
        actions = list({o.animation_data.action.name: o.animation_data.action for o in animated}.values())
        names = [o.name for o in scene.objects]
        kind = "objects"
    if not actions:
        sys.exit(f"blender_pose: no animation imported from {path}")

    first = min(a.frame_range[0] for a in actions)
    last = max(a.frame_range[1] for a in actions)
    keys = sorted({round(k.co[0], 6) for a in actions for fc in fcurves(a) for k in fc.keyframe_points})

    out = {
        "blender": bpy.app.version_string,
        "format": args.format,
        "kind": kind,
        "armatures": [o.name for o in arms],
        "actions": [a.name for a in actions],
        "bones": names,
        "fps": scene.render.fps / scene.render.fps_base,
        "fps_int": scene.render.fps,
        "fps_base": scene.render.fps_base,
        "frame_range": [first, last],
        "key_count": len(keys),
        "key_times": {},
        "frame_map": {},
        "frames": {},
        "rest": {},
    }
    if kind == "armature":
        # The rest pose as the importer built it: where each bone starts and how long it
        # is (leaf bones' lengths come from end sites where the file has them).
        scale = arm.matrix_world.to_scale()[0]
        for b in arm.data.bones:
            out["rest"][b.name] = {
                "head": list(arm.matrix_world @ b.head_local),
                "length": b.length * scale,
                "children": len(b.children),
            }
    for i in frames:
        f = keys[i] if i < len(keys) else first + i
        out["frame_map"][str(i)] = f
        if i < len(keys):
            out["key_times"][str(i)] = keys[i]
        whole = int(f // 1)
        scene.frame_set(whole, subframe=f - whole)
        deps = bpy.context.evaluated_depsgraph_get()
        pose = {}
        if kind == "armature":
            ev = arm.evaluated_get(deps)
            for pb in ev.pose.bones:
                pose[pb.name] = list(ev.matrix_world @ pb.head)
        else:
            for o in scene.objects:
                pose[o.name] = list(o.evaluated_get(deps).matrix_world.translation)
        out["frames"][str(i)] = pose

    with open(args.output, "w") as f:
        json.dump(out, f)


def set_fps(scene, fps):
    # As Blender's BVH importer stores a rate: an integer and a divisor.
    scene.render.fps = max(1, int(round(fps)))
    scene.render.fps_base = scene.render.fps / fps


def fcurves(action):
    # Blender 5.0 removed Action.fcurves; 4.4+ keeps curves in slot channelbags.
    try:
        from bpy_extras import anim_utils

        bags = [anim_utils.action_get_channelbag_for_slot(action, s) for s in action.slots]
        return [fc for bag in bags if bag for fc in bag.fcurves]
    except (ImportError, AttributeError):
        return list(action.fcurves)


if __name__ == "__main__":
    main()
