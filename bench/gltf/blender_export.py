#!/usr/bin/env python3
"""Time Blender's own glTF exporter on a BVH take: the import is not timed, the GLB
export of the armature and its action is.

    python blender_export.py IN.bvh OUT.glb
"""
import os
import sys
import tempfile
import time

os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp())
os.environ.setdefault("XDG_CACHE_HOME", tempfile.mkdtemp())
import bpy  # noqa: E402

src, out = sys.argv[1], sys.argv[2]
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.import_anim.bvh(filepath=src, global_scale=0.01, update_scene_fps=True, update_scene_duration=True)
start = time.perf_counter()
bpy.ops.export_scene.gltf(filepath=out, export_format="GLB", export_animations=True)
elapsed = time.perf_counter() - start
print(f"blender glTF export: {elapsed:.3f} s ({os.path.getsize(out)} bytes)")
