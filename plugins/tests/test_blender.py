"""The Blender extension under real Blender (bpy from PyPI, headless): packaged by
plugins/blender/package.sh, installed the way "Install from Disk" does, then Import Markers
on a real C3D, Solve Selected and Export, checked against the CLI's `mocap solve` output.

Blender writes preferences and caches under BLENDER_USER_RESOURCES and XDG_CACHE_HOME, set
to folders of the run by conftest.py before bpy is imported.
"""

import importlib
import os
import subprocess
import time

import numpy as np
import pytest

from conftest import ROOT

TIMES = {}


@pytest.fixture(scope="module")
def bpy_module(native_dir, tmp_path_factory):
    if os.environ.get("MOCAP_REQUIRE_BLENDER") != "1":
        pytest.importorskip("bpy")
    import bpy  # BLENDER_USER_RESOURCES and XDG_CACHE_HOME: set by conftest.py

    return bpy


@pytest.fixture(scope="module")
def extension(bpy_module, native_dir, tmp_path_factory):
    bpy = bpy_module
    out = tmp_path_factory.mktemp("package")
    subprocess.run(["bash", os.path.join(ROOT, "plugins", "blender", "package.sh"), str(out)], check=True,
                   env=dict(os.environ, MOCAP_NATIVE_DIR=native_dir))
    zip_path = str(out / "mocap_solver.zip")
    size = os.path.getsize(zip_path)
    assert size > 1_000_000, "the zip bundles the native library"
    # #24: the Blender zip at most 100 MB (it carries every shipped model).
    assert size <= 100_000_000, f"the zip is {size / 1e6:.1f} MB"
    bpy.ops.wm.read_factory_settings(use_empty=True)
    t0 = time.perf_counter()
    bpy.ops.extensions.package_install_files(filepath=zip_path, repo="user_default", enable_on_install=True)
    TIMES["install"] = time.perf_counter() - t0
    # The operator reports FINISHED even when it installed nothing: check what it made.
    assert hasattr(bpy.types, "MOCAP_OT_import_markers"), "the extension did not install"
    assert "import_markers" in dir(bpy.ops.mocap)
    assert "MOCAP_PT_main" in dir(bpy.types)
    assert bpy.types.MOCAP_PT_main.bl_category == "MoCap"
    installed = bpy.utils.user_resource("EXTENSIONS", path="user_default/mocap_solver")
    assert os.path.exists(os.path.join(installed, "libmocap_capi.so"))
    assert os.path.exists(os.path.join(installed, "native.py"))
    return installed


def cloud_markers(cloud):
    """The marker empties of a cloud, in the take's order."""
    return sorted((o for o in cloud.children_recursive if "mocap_label" in o), key=lambda o: o["mocap_index"])


def test_import_solve_export_against_the_cli(bpy_module, extension, take_path, cli, cli_world, lib, tmp_path):
    bpy = bpy_module
    ctx = bpy.context
    take = lib.load_take(take_path)
    frames, first = take.frame_count, take.first_frame

    t0 = time.perf_counter()
    assert bpy.ops.mocap.import_markers(filepath=take_path) == {"FINISHED"}
    TIMES["import"] = time.perf_counter() - t0
    cloud = ctx.view_layer.objects.active
    assert cloud is not None and cloud.name == "cmu_85_02" and cloud.select_get()
    markers = cloud_markers(cloud)
    assert [m["mocap_label"] for m in markers] == take.labels
    assert ctx.scene.render.fps / ctx.scene.render.fps_base == pytest.approx(take.frame_rate)
    assert (ctx.scene.frame_start, ctx.scene.frame_end) == (first, first + frames - 1)
    # The markers play the file's positions on every measured frame, with no keys.
    xyz, valid = take.positions()
    assert all(m.animation_data is None for m in markers)
    for f in (0, frames // 2, frames - 1):
        ctx.scene.frame_set(first + f)
        for m in (0, 5, len(markers) - 1):
            if valid[f, m]:
                assert tuple(markers[m].matrix_world.translation) == pytest.approx(tuple(xyz[f, m]), abs=1e-5)

    t0 = time.perf_counter()
    assert bpy.ops.mocap.solve_selected() == {"FINISHED"}
    TIMES["solve+keys"] = time.perf_counter() - t0
    arm = ctx.view_layer.objects.active
    assert arm.type == "ARMATURE"
    names = [b.name for b in arm.data.bones]
    assert sorted(names) == sorted(cli_world["names"])
    assert len(names) == 24, "body24 bones"
    for b in arm.data.bones:
        parent = cli_world["parents"][cli_world["names"].index(b.name)]
        assert (b.parent is None) == (parent < 0)
        if b.parent is not None:
            assert b.parent.name == cli_world["names"][parent]
    action = arm.animation_data.action
    assert tuple(action.frame_range) == (first, first + frames - 1)

    # Evaluated bone heads against the CLI's joints, every frame, within 0.1 mm.
    order = [cli_world["names"].index(n) for n in names]
    theirs = cli_world["world"][:, order]
    worst = 0.0
    t0 = time.perf_counter()
    for f in range(frames):
        ctx.scene.frame_set(first + f)
        mw = np.array(arm.matrix_world)
        heads = np.array([list(pb.head) for pb in (arm.pose.bones[n] for n in names)])
        heads = heads @ mw[:3, :3].T + mw[:3, 3]
        worst = max(worst, float(np.abs(heads - theirs[f]).max()))
    TIMES["evaluate %d frames" % frames] = time.perf_counter() - t0
    print("Blender bone heads vs CLI BVH: max |diff| %.3g m over %d frames; times %s" % (worst, frames, TIMES))
    assert worst < 1e-4

    # Export through the library: the same BVH bytes as the CLI's.
    out = str(tmp_path / "blender.bvh")
    assert bpy.ops.mocap.export(filepath=out) == {"FINISHED"}
    assert open(out, "rb").read() == open(cli["bvh"], "rb").read()
    assert bpy.ops.mocap.export(filepath=str(tmp_path / "blender.glb")) == {"FINISHED"}
    assert os.path.getsize(tmp_path / "blender.glb") > 10_000


def test_clean_markers_and_selected_empties(bpy_module, extension, take_path, lib):
    bpy = bpy_module
    ctx = bpy.context
    cloud = bpy.data.objects["cmu_85_02"]
    # Selecting the marker empties themselves (not their parent) solves the same take.
    for o in ctx.view_layer.objects.selected:
        o.select_set(False)
    for child in cloud_markers(cloud):
        child.select_set(True)
    assert bpy.ops.mocap.solve_selected(clean_markers=True) == {"FINISHED"}
    arm = ctx.view_layer.objects.active
    assert arm.type == "ARMATURE" and arm.name.startswith("cmu_85_02_solved")
    clean = bpy.data.objects["cmu_85_02_clean"]
    assert len(cloud_markers(clean)) == lib.load_take(take_path).marker_count
    # The panel's suit line: chosen by the marker names, or the one given.
    assert arm["mocap_suit"].startswith("suit cmu41 (chosen by the labels): 41 of its 41 markers")
    for o in ctx.view_layer.objects.selected:
        o.select_set(False)
    cloud.select_set(True)
    assert bpy.ops.mocap.solve_selected(suit="plug-in-gait") == {"FINISHED"}
    forced = ctx.view_layer.objects.active
    assert forced["mocap_suit"].startswith("suit plug-in-gait (as asked)")


def test_keyframed_markers_solve_like_played_ones(bpy_module, extension, take_path, lib):
    bpy = bpy_module
    ctx = bpy.context
    take = lib.load_take(take_path)
    frames, first = take.frame_count, take.first_frame
    played = bpy.data.objects["cmu_85_02"]
    assert bpy.ops.mocap.import_markers(filepath=take_path, keyframes=True) == {"FINISHED"}
    keyed = ctx.view_layer.objects.active
    assert keyed is not played
    markers = cloud_markers(keyed)
    # Keys are the file's positions on every measured frame.
    xyz, valid = take.positions()
    m = 5
    addon_scene = importlib.import_module("bl_ext.user_default.mocap_solver.scene")
    fcurves = {fc.array_index: fc for fc in addon_scene.object_fcurves(markers[m]) if fc.data_path == "location"}
    assert len(fcurves[0].keyframe_points) == frames
    for f in (0, frames // 2, frames - 1):
        if valid[f, m]:
            for c in range(3):
                assert fcurves[c].evaluate(first + f) == pytest.approx(float(xyz[f, m, c]), abs=1e-6)
    # Both clouds give the solver the same take.
    fps = ctx.scene.render.fps / ctx.scene.render.fps_base
    a = addon_scene.take_arrays(addon_scene.cloud_markers([played]), fps)
    b = addon_scene.take_arrays(addon_scene.cloud_markers([keyed]), fps)
    assert a["labels"] == b["labels"] and (a["rate"], a["start"], a["step"]) == (b["rate"], b["start"], b["step"])
    assert np.array_equal(a["valid"], b["valid"])
    assert np.array_equal(np.nan_to_num(a["xyz"]), np.nan_to_num(b["xyz"]))


def test_errors_are_reported(bpy_module, extension, tmp_path):
    bpy = bpy_module
    for o in bpy.context.view_layer.objects.selected:
        o.select_set(False)
    with pytest.raises(RuntimeError, match="Select a marker cloud"):
        bpy.ops.mocap.solve_selected()
    with pytest.raises(RuntimeError, match="missing.c3d"):
        bpy.ops.mocap.import_markers(filepath=str(tmp_path / "missing.c3d"))
    # A cloud without the model's markers: the library's message reaches the report.
    trc = tmp_path / "foreign.trc"
    rows = ["PathFileType\t4\t(X/Y/Z)\tforeign.trc",
            "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames",
            "100\t100\t3\t2\tmm\t100\t1\t3",
            "Frame#\tTime\tA\t\t\tB",
            "\t\tX1\tY1\tZ1\tX2\tY2\tZ2"]
    rows += ["%d\t%g\t1\t2\t3\t4\t5\t6" % (i + 1, i / 100) for i in range(3)]
    trc.write_text("\n".join(rows) + "\n")
    assert bpy.ops.mocap.import_markers(filepath=str(trc)) == {"FINISHED"}
    with pytest.raises(RuntimeError, match="INCOMPATIBLE"):
        bpy.ops.mocap.solve_selected()
