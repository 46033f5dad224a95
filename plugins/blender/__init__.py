"""Mocap Solver: import optical marker takes (C3D/TRC) as animated empties, solve the
selected markers onto an armature with the toolkit's shipped model, export BVH/FBX/GLB/C3D.

Everything the add-on computes goes through the bundled native library (libmocap_capi.so,
the C ABI of crates/mocap-capi) by ctypes: ``native.py``. This file only registers.
"""

from . import operators, panels

_modules = (operators, panels)


def register():
    for module in _modules:
        module.register()


def unregister():
    for module in reversed(_modules):
        module.unregister()
