"""ctypes bindings for the mocap C ABI (crates/mocap-capi, include/mocap.h).

Shared by the Blender, Maya and MotionBuilder plugins: the only code of theirs that talks to
the native library. Plain Python (3.7+); numpy is used when it is importable (Blender ships
it) and the array getters then return shaped float32 arrays; without numpy they return flat
``array.array('f')`` objects in the same frame-major order.

Conventions are the library's: metres, Z up, quaternions x y z w, frame-major arrays.

    lib = Library()                      # libmocap_capi.so next to this file, or $MOCAP_LIBRARY
    take = lib.load_take("take.c3d")
    result = lib.solver().solve(take)
    result.world_positions()             # (frames, joints, 3)
    result.save("take.bvh")
"""

import array
import ctypes
import json
import os
import sys
import threading

try:  # numpy is optional (Blender has it; Maya 2022+ usually; MotionBuilder may not)
    import numpy as np
except ImportError:  # pragma: no cover - exercised where numpy is missing
    np = None

STATUS_NAMES = {
    0: "OK",
    1: "NULL_POINTER",
    2: "INVALID_ARGUMENT",
    3: "IO",
    4: "FORMAT",
    5: "MODEL",
    6: "INCOMPATIBLE",
    7: "PANIC",
}
UNITS = {"AUTO": 0, "MM": 1, "CM": 2, "M": 3, "IN": 4}


class MocapError(RuntimeError):
    """A failed library call: ``status`` is the MocapStatus code, ``name`` its name."""

    def __init__(self, status, message):
        self.status = status
        self.name = STATUS_NAMES.get(status, str(status))
        self.message = message
        super().__init__("%s (%s)" % (message, self.name))


def library_file_name():
    if sys.platform == "darwin":
        return "libmocap_capi.dylib"
    if sys.platform == "win32":
        return "mocap_capi.dll"
    return "libmocap_capi.so"


def default_library_path():
    """$MOCAP_LIBRARY, else the library next to this file."""
    env = os.environ.get("MOCAP_LIBRARY")
    if env:
        return env
    return os.path.join(os.path.dirname(os.path.abspath(__file__)), library_file_name())


_c_size = ctypes.c_size_t
_c_str = ctypes.c_char_p
_c_float_p = ctypes.POINTER(ctypes.c_float)
_c_u8_p = ctypes.POINTER(ctypes.c_uint8)
_c_void_pp = ctypes.POINTER(ctypes.c_void_p)

# name: (restype, argtypes)
_SIGNATURES = {
    "mocap_version": (_c_str, []),
    "mocap_last_error": (_c_str, []),
    "mocap_take_load": (ctypes.c_int, [_c_str, _c_void_pp]),
    "mocap_take_load_with_unit": (ctypes.c_int, [_c_str, ctypes.c_int, _c_void_pp]),
    "mocap_take_from_arrays": (
        ctypes.c_int,
        [_c_size, _c_size, _c_float_p, _c_u8_p, ctypes.POINTER(_c_str), ctypes.c_double, _c_void_pp],
    ),
    "mocap_take_frame_count": (_c_size, [ctypes.c_void_p]),
    "mocap_take_marker_count": (_c_size, [ctypes.c_void_p]),
    "mocap_take_frame_rate": (ctypes.c_double, [ctypes.c_void_p]),
    "mocap_take_first_frame": (ctypes.c_uint32, [ctypes.c_void_p]),
    "mocap_take_marker_label": (_c_str, [ctypes.c_void_p, _c_size]),
    "mocap_take_positions": (ctypes.c_int, [ctypes.c_void_p, _c_float_p, _c_u8_p]),
    "mocap_take_save": (ctypes.c_int, [ctypes.c_void_p, _c_str]),
    "mocap_take_free": (None, [ctypes.c_void_p]),
    "mocap_solver_new": (ctypes.c_int, [_c_str, _c_void_pp]),
    "mocap_solver_name": (_c_str, [ctypes.c_void_p]),
    "mocap_solver_free": (None, [ctypes.c_void_p]),
    "mocap_solve": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_void_p, _c_void_pp]),
    "mocap_solve_as": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_void_p, _c_str, _c_void_pp]),
    "mocap_result_suit": (_c_str, [ctypes.c_void_p, ctypes.c_int]),
    "mocap_result_load": (ctypes.c_int, [_c_str, _c_void_pp]),
    "mocap_result_joint_count": (_c_size, [ctypes.c_void_p]),
    "mocap_result_joint_name": (_c_str, [ctypes.c_void_p, _c_size]),
    "mocap_result_joint_parent": (ctypes.c_int32, [ctypes.c_void_p, _c_size]),
    "mocap_result_frame_count": (_c_size, [ctypes.c_void_p]),
    "mocap_result_frame_rate": (ctypes.c_double, [ctypes.c_void_p]),
    "mocap_result_marker_count": (_c_size, [ctypes.c_void_p]),
    "mocap_result_marker_label": (_c_str, [ctypes.c_void_p, _c_size]),
    "mocap_result_warning_count": (_c_size, [ctypes.c_void_p]),
    "mocap_result_warning": (_c_str, [ctypes.c_void_p, _c_size]),
    "mocap_result_rest_positions": (ctypes.c_int, [ctypes.c_void_p, _c_float_p]),
    "mocap_result_world_positions": (ctypes.c_int, [ctypes.c_void_p, _c_float_p]),
    "mocap_result_local_rotations": (ctypes.c_int, [ctypes.c_void_p, _c_float_p]),
    "mocap_result_local_translations": (ctypes.c_int, [ctypes.c_void_p, _c_float_p]),
    "mocap_result_root_translations": (ctypes.c_int, [ctypes.c_void_p, _c_float_p]),
    "mocap_result_clean_markers": (ctypes.c_int, [ctypes.c_void_p, _c_float_p]),
    "mocap_result_frame_residuals": (ctypes.c_int, [ctypes.c_void_p, _c_float_p]),
    "mocap_result_flagged_count": (_c_size, [ctypes.c_void_p]),
    "mocap_result_flagged": (ctypes.c_int, [ctypes.c_void_p, _c_size, ctypes.POINTER(_c_size), ctypes.POINTER(_c_size)]),
    "mocap_result_save": (ctypes.c_int, [ctypes.c_void_p, _c_str]),
    "mocap_result_retarget": (
        ctypes.c_int,
        [ctypes.c_void_p, _c_size, ctypes.POINTER(_c_str), ctypes.POINTER(ctypes.c_int32), _c_float_p, _c_float_p,
         _c_str, ctypes.c_int32, _c_void_pp],
    ),
    "mocap_result_free": (None, [ctypes.c_void_p]),
}


def _encode(text):
    if isinstance(text, bytes):
        return text
    return os.fspath(text).encode("utf-8")


def _decode(raw):
    return None if raw is None else raw.decode("utf-8", "replace")


class Library:
    """The loaded native library (one per path and process)."""

    _cache = {}
    _lock = threading.Lock()

    def __new__(cls, path=None):
        path = os.path.abspath(path or default_library_path())
        with cls._lock:
            lib = cls._cache.get(path)
            if lib is None:
                lib = super().__new__(cls)
                lib._init(path)
                cls._cache[path] = lib
        return lib

    def _init(self, path):
        self.path = path
        self.dll = ctypes.CDLL(path)
        for name, (restype, argtypes) in _SIGNATURES.items():
            fn = getattr(self.dll, name)
            fn.restype = restype
            fn.argtypes = argtypes

    # --- plumbing -------------------------------------------------------------------
    def check(self, status):
        if status != 0:
            raise MocapError(status, _decode(self.dll.mocap_last_error()) or "unknown error")

    def last_error(self):
        return _decode(self.dll.mocap_last_error())

    def version(self):
        return _decode(self.dll.mocap_version())

    # --- constructors -----------------------------------------------------------------
    def load_take(self, path, unit="AUTO"):
        """A take from a C3D or TRC file; ``unit`` overrides the file's (AUTO, MM, CM, M, IN)."""
        handle = ctypes.c_void_p()
        self.check(self.dll.mocap_take_load_with_unit(_encode(path), UNITS[unit], ctypes.byref(handle)))
        return Take(self, handle)

    def take_from_arrays(self, xyz, labels, frame_rate, valid=None):
        """A take from positions (frames x markers x 3 floats, metres, Z up; NaN marks a gap
        when ``valid`` is None) and per-marker labels."""
        labels = [_encode(label) for label in labels]
        markers = len(labels)
        xyz_buf, n, keep_xyz = _float_buffer(xyz)
        if markers == 0 or n % (3 * markers):
            raise ValueError("xyz holds %d floats: not frames x %d markers x 3" % (n, markers))
        frames = n // (3 * markers)
        valid_buf = None
        if valid is not None:
            valid_buf, keep_valid = _u8_buffer(valid, frames * markers)
        label_array = (_c_str * markers)(*labels)
        handle = ctypes.c_void_p()
        self.check(
            self.dll.mocap_take_from_arrays(
                frames, markers, xyz_buf, valid_buf, label_array, float(frame_rate), ctypes.byref(handle)
            )
        )
        return Take(self, handle)

    def solver(self, model_path=None):
        """The shipped model (None or "") or a model folder."""
        handle = ctypes.c_void_p()
        path = _encode(model_path) if model_path else None
        self.check(self.dll.mocap_solver_new(path, ctypes.byref(handle)))
        return Solver(self, handle)

    def load_result(self, path):
        """An animation file (BVH, FBX, glTF) read as a result."""
        handle = ctypes.c_void_p()
        self.check(self.dll.mocap_result_load(_encode(path), ctypes.byref(handle)))
        return Result(self, handle)


def _float_buffer(values):
    """A ctypes float pointer over ``values`` (numpy array or flat/nested sequence) and its length."""
    if np is not None:
        arr = np.ascontiguousarray(values, dtype=np.float32).reshape(-1)
        return arr.ctypes.data_as(_c_float_p), arr.size, arr
    flat = array.array("f", _flatten(values))
    buf = (ctypes.c_float * len(flat)).from_buffer(flat)
    return ctypes.cast(buf, _c_float_p), len(flat), (flat, buf)


def _u8_buffer(values, n):
    if np is not None:
        arr = np.ascontiguousarray(values, dtype=np.uint8).reshape(-1)
        if arr.size != n:
            raise ValueError("valid holds %d entries, expected %d" % (arr.size, n))
        return arr.ctypes.data_as(_c_u8_p), arr
    flat = array.array("B", [1 if v else 0 for v in _flatten(values)])
    if len(flat) != n:
        raise ValueError("valid holds %d entries, expected %d" % (len(flat), n))
    buf = (ctypes.c_uint8 * n).from_buffer(flat)
    return ctypes.cast(buf, _c_u8_p), (flat, buf)


def _flatten(values):
    for v in values:
        if isinstance(v, (list, tuple)) or hasattr(v, "__len__") and not isinstance(v, (str, bytes)):
            yield from _flatten(v)
        else:
            yield v


class _Handle:
    _free = None

    def __init__(self, lib, handle):
        self.lib = lib
        self._h = handle

    @property
    def handle(self):
        if not self._h:
            raise ValueError("%s is closed" % type(self).__name__)
        return self._h

    def close(self):
        if self._h:
            getattr(self.lib.dll, self._free)(self._h)
            self._h = None

    def __del__(self):
        try:
            self.close()
        except Exception:  # pragma: no cover - interpreter shutdown
            pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _floats(self, n, fill, shape):
        out = (ctypes.c_float * max(n, 1))()
        self.lib.check(fill(self.handle, out))
        if np is not None:
            return np.frombuffer(out, dtype=np.float32, count=n).reshape(shape).copy()
        return array.array("f", memoryview(out).cast("B").cast("f")[:n])


class Take(_Handle):
    """A marker take (owned; freed by close() or garbage collection)."""

    _free = "mocap_take_free"

    @property
    def frame_count(self):
        return self.lib.dll.mocap_take_frame_count(self.handle)

    @property
    def marker_count(self):
        return self.lib.dll.mocap_take_marker_count(self.handle)

    @property
    def frame_rate(self):
        return self.lib.dll.mocap_take_frame_rate(self.handle)

    @property
    def first_frame(self):
        return self.lib.dll.mocap_take_first_frame(self.handle)

    @property
    def labels(self):
        dll = self.lib.dll
        return [_decode(dll.mocap_take_marker_label(self.handle, i)) for i in range(self.marker_count)]

    def positions(self):
        """(xyz, valid): frames x markers x 3 float32 (NaN in gaps) and frames x markers bool."""
        f, m = self.frame_count, self.marker_count
        n = f * m
        xyz = (ctypes.c_float * max(3 * n, 1))()
        valid = (ctypes.c_uint8 * max(n, 1))()
        self.lib.check(
            self.lib.dll.mocap_take_positions(self.handle, ctypes.cast(xyz, _c_float_p), ctypes.cast(valid, _c_u8_p))
        )
        if np is not None:
            return (
                np.frombuffer(xyz, dtype=np.float32, count=3 * n).reshape(f, m, 3).copy(),
                np.frombuffer(valid, dtype=np.uint8, count=n).reshape(f, m).astype(bool),
            )
        return array.array("f", memoryview(xyz).cast("B").cast("f")[: 3 * n]), [bool(v) for v in valid[:n]]


    def save(self, path):
        """Writes the take as C3D or TRC (by extension)."""
        self.lib.check(self.lib.dll.mocap_take_save(self.handle, _encode(path)))


class Solver(_Handle):
    """A loaded model; solve() may be called from several threads at once."""

    _free = "mocap_solver_free"

    @property
    def name(self):
        return _decode(self.lib.dll.mocap_solver_name(self.handle))

    def solve(self, take, suit=None):
        """Solves ``take`` as ``mocap solve`` does; the GIL is released meanwhile. ``suit``:
        a shipped suit's name or a suit JSON path (``--markerset``); None: chosen by the labels."""
        handle = ctypes.c_void_p()
        name = suit.encode("utf-8") if suit else None
        self.lib.check(self.lib.dll.mocap_solve_as(self.handle, take.handle, name, ctypes.byref(handle)))
        return Result(self.lib, handle)


class Result(_Handle):
    """A skeleton animation with clean markers."""

    _free = "mocap_result_free"

    @property
    def joint_count(self):
        return self.lib.dll.mocap_result_joint_count(self.handle)

    @property
    def frame_count(self):
        return self.lib.dll.mocap_result_frame_count(self.handle)

    @property
    def frame_rate(self):
        return self.lib.dll.mocap_result_frame_rate(self.handle)

    @property
    def marker_count(self):
        return self.lib.dll.mocap_result_marker_count(self.handle)

    @property
    def joint_names(self):
        dll = self.lib.dll
        return [_decode(dll.mocap_result_joint_name(self.handle, j)) for j in range(self.joint_count)]

    @property
    def parents(self):
        dll = self.lib.dll
        return [dll.mocap_result_joint_parent(self.handle, j) for j in range(self.joint_count)]

    @property
    def marker_labels(self):
        dll = self.lib.dll
        return [_decode(dll.mocap_result_marker_label(self.handle, i)) for i in range(self.marker_count)]

    @property
    def suit(self):
        """The suit solved (``cmu41``, ``plug-in-gait``...); None for a loaded result."""
        return _decode(self.lib.dll.mocap_result_suit(self.handle, 0))

    @property
    def suit_summary(self):
        """One sentence on the suit: chosen or given, markers matched, model inputs filled."""
        return _decode(self.lib.dll.mocap_result_suit(self.handle, 1))

    @property
    def warnings(self):
        dll = self.lib.dll
        return [_decode(dll.mocap_result_warning(self.handle, i)) for i in range(dll.mocap_result_warning_count(self.handle))]

    def rest_positions(self):
        j = self.joint_count
        return self._floats(j * 3, self.lib.dll.mocap_result_rest_positions, (j, 3))

    def world_positions(self):
        f, j = self.frame_count, self.joint_count
        return self._floats(f * j * 3, self.lib.dll.mocap_result_world_positions, (f, j, 3))

    def local_rotations(self):
        f, j = self.frame_count, self.joint_count
        return self._floats(f * j * 4, self.lib.dll.mocap_result_local_rotations, (f, j, 4))

    def local_translations(self):
        f, j = self.frame_count, self.joint_count
        return self._floats(f * j * 3, self.lib.dll.mocap_result_local_translations, (f, j, 3))

    def root_translations(self):
        f = self.frame_count
        return self._floats(f * 3, self.lib.dll.mocap_result_root_translations, (f, 3))

    def clean_markers(self):
        f, m = self.frame_count, self.marker_count
        return self._floats(f * m * 3, self.lib.dll.mocap_result_clean_markers, (f, m, 3))

    def frame_residuals(self):
        """Each frame's mean distance of the solved markers from the captured ones, metres
        (NaN where none was captured)."""
        f = self.frame_count
        return self._floats(f, self.lib.dll.mocap_result_frame_residuals, (f,))

    @property
    def flagged_frames(self):
        """Runs of frames (first, last; from 0) whose mean residual is over 30 mm."""
        dll, runs = self.lib.dll, []
        for i in range(dll.mocap_result_flagged_count(self.handle)):
            first, last = _c_size(), _c_size()
            self.lib.check(dll.mocap_result_flagged(self.handle, i, ctypes.byref(first), ctypes.byref(last)))
            runs.append((first.value, last.value))
        return runs

    def save(self, path):
        """Writes BVH/FBX/GLB/glTF (animation) or C3D/TRC (clean markers) by extension."""
        self.lib.check(self.lib.dll.mocap_result_save(self.handle, _encode(path)))

    def retarget(self, names, parents, rest_translations, rest_rotations, joint_map=None, pin_feet=True):
        """This animation carried onto a character as a DCC holds it (``mocap solve --onto``):
        joint ``names``, ``parents`` (-1 for a root, parents first), each joint's rest
        translation in its parent's rest frame (J x 3, metres, Z up) and rest rotation
        relative to its parent (J x 4, x y z w). ``joint_map``: {joint name: body24 part}
        for joints the names do not tell. Returns a new result on the character, joints in
        the order given: its local_rotations() are full local rotations in the character's
        frames (rest included), its warnings name the joints that keep their rest pose."""
        count = len(names)
        t_buf, nt, keep_t = _float_buffer(rest_translations)
        r_buf, nr, keep_r = _float_buffer(rest_rotations)
        if nt != 3 * count or nr != 4 * count:
            raise ValueError("%d joints need %d rest translation and %d rotation floats, not %d and %d"
                             % (count, 3 * count, 4 * count, nt, nr))
        name_array = (_c_str * count)(*[_encode(n) for n in names])
        parent_array = (ctypes.c_int32 * count)(*[int(p) for p in parents])
        text = json.dumps(dict(joint_map)).encode("utf-8") if joint_map else None
        handle = ctypes.c_void_p()
        self.lib.check(
            self.lib.dll.mocap_result_retarget(
                self.handle, count, name_array, parent_array, t_buf, r_buf, text, 1 if pin_feet else 0,
                ctypes.byref(handle),
            )
        )
        return Result(self.lib, handle)
