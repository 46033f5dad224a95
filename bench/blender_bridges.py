"""Benchmark (not a test): a long 41-marker C3D into Blender through the mocap_solver
extension (Import Markers, then Solve Selected into an armature action), against Blender's
best existing route, the io_anim_c3d add-on (markers only).

    .venv/bin/python bench/blender_bridges.py --frames 100000 --zip dist/mocap_solver.zip \
        --io-anim-c3d /path/to/parent/of/io_anim_c3d [--c3d-timeout 900]

The long take is ../shared/testdata/c3d/cmu_85_02.c3d (CMU 41-marker set, 810 frames at
120 Hz) played forwards and backwards until it has --frames frames, written as a float C3D by
the library (mocap_take_save). io_anim_c3d runs in a child process with a time limit.
Prints one JSON line of timings.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, os.path.join(ROOT, "plugins", "common"))


def make_take(lib, src, frames, out):
    import numpy as np

    take = lib.load_take(src)
    xyz, _ = take.positions()
    n = xyz.shape[0]
    cycle = np.concatenate([np.arange(n), np.arange(n - 2, 0, -1)])  # ping-pong: no jumps
    idx = cycle[np.arange(frames) % len(cycle)]
    lib.take_from_arrays(xyz[idx], take.labels, take.frame_rate).save(out)
    return out


def run_io_anim_c3d(path, addons, timeout):
    code = r"""
import os, sys, time
sys.path.insert(0, %r)
import bpy
bpy.ops.wm.read_factory_settings(use_empty=True)
import io_anim_c3d
io_anim_c3d.register()
t0, c0 = time.perf_counter(), time.process_time()
bpy.ops.import_anim.c3d(filepath=%r)
print("IO_ANIM_C3D_SECONDS", time.perf_counter() - t0, time.process_time() - c0, flush=True)
# Blender's teardown after a large import takes minutes headless (the leak checker frees
# every block): the timing is printed, so leave at once.
os._exit(0)
""" % (addons, path)
    t0 = time.perf_counter()
    try:
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return {"io_anim_c3d_import_s": None, "io_anim_c3d_timeout_s": timeout}
    for line in out.stdout.splitlines():
        if line.startswith("IO_ANIM_C3D_SECONDS"):
            wall, cpu = line.split()[1:3]
            return {"io_anim_c3d_import_s": round(float(wall), 2), "io_anim_c3d_import_cpu_s": round(float(cpu), 2)}
    return {"io_anim_c3d_error": (out.stderr or out.stdout)[-2000:]}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=100000)
    ap.add_argument("--zip", required=True)
    ap.add_argument("--io-anim-c3d", help="folder holding the io_anim_c3d package")
    ap.add_argument("--c3d-timeout", type=int, default=900)
    ap.add_argument("--testdata", default=os.path.join(ROOT, "..", "shared", "testdata"))
    args = ap.parse_args()

    work = tempfile.mkdtemp(prefix="bench-bridges-")
    os.environ["BLENDER_USER_RESOURCES"] = os.path.join(work, "user")
    os.environ["XDG_CACHE_HOME"] = os.path.join(work, "cache")
    import mocap_native

    lib = mocap_native.Library(os.environ.get("MOCAP_LIBRARY") or os.path.join(ROOT, "target", "native",
                                                                               "libmocap_capi.so"))
    long_take = make_take(lib, os.path.join(args.testdata, "c3d", "cmu_85_02.c3d"), args.frames,
                          os.path.join(work, "cmu41_%d.c3d" % args.frames))
    report = {"frames": args.frames, "markers": 41, "file_mb": round(os.path.getsize(long_take) / 1e6, 1)}

    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.extensions.package_install_files(filepath=args.zip, repo="user_default", enable_on_install=True)
    assert hasattr(bpy.types, "MOCAP_OT_import_markers")
    # Wall and CPU seconds (this process, all threads): the machine is shared, so the CPU
    # time is the number that does not depend on the load.
    t0, c0 = time.perf_counter(), time.process_time()
    assert bpy.ops.mocap.import_markers(filepath=long_take) == {"FINISHED"}
    report["mocap_import_s"] = round(time.perf_counter() - t0, 2)
    report["mocap_import_cpu_s"] = round(time.process_time() - c0, 2)
    t1, c1 = time.perf_counter(), time.process_time()
    assert bpy.ops.mocap.solve_selected() == {"FINISHED"}
    report["mocap_solve_and_keys_s"] = round(time.perf_counter() - t1, 2)
    report["mocap_solve_and_keys_cpu_s"] = round(time.process_time() - c1, 2)
    report["mocap_total_s"] = round(time.perf_counter() - t0, 2)
    report["load_average_1min"] = os.getloadavg()[0]
    arm = bpy.context.view_layer.objects.active
    report["armature_frame_range"] = list(arm.animation_data.action.frame_range)
    # The solve alone (library call, no Blender), for the split.
    take = lib.load_take(long_take)
    t2, c2 = time.perf_counter(), time.process_time()
    lib.solver().solve(take)
    report["library_solve_only_s"] = round(time.perf_counter() - t2, 2)
    report["library_solve_only_cpu_s"] = round(time.process_time() - c2, 2)
    if args.io_anim_c3d:
        report.update(run_io_anim_c3d(long_take, args.io_anim_c3d, args.c3d_timeout))
    print(json.dumps(report))


if __name__ == "__main__":
    main()
