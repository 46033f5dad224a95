#!/usr/bin/env python3
"""Dump what a reference C3D reader reads from a file, for crosscheck.rs.

    python dump_c3d.py --reader {ezc3d,pyc3d} IN.c3d OUT_PREFIX

writes OUT_PREFIX.json:

    {"ok": bool, "error": str|null, "reader": ..., "version": ...,
     "points": n, "frames": f, "analog_channels": c, "analog_samples": s,
     "labels": [...], "analog_labels": [...], "point_scale": float|null,
     "warnings": [...]}

and OUT_PREFIX.bin, little-endian float64: first the points, shaped
[frames][points][5] = x, y, z, residual, valid (1.0 / 0.0), in the file's units
and axes as the reader reports them; then the analog values, shaped
[channels][samples], scaled the way the reader scales them. When the reader
raises, ok is false, error holds its message and the .bin is empty.

Quirks of the two readers, from their sources (ezc3d on GitHub: src/Point.cpp,
src/Channel.cpp, src/AnalogsInfo.cpp; py-c3d 0.6.0 as installed: c3d/c3d.py
Reader.read_frames, Manager.get_analog_transform*) and from dumps of
../shared/testdata/c3d compared with the raw bytes:

ezc3d (the Python package ships only the compiled library; behaviour below is
measured where noted)
  * MIPS (SGI) files are refused ("MIPS processor type not supported yet").
  * Invalid points come back as NaN with a negative residual. A float file may
    also hold NaN coordinates with a non-negative residual; ezc3d keeps those
    as NaN with that residual. We report them as invalid (like py-c3d's
    check_nan does), since no position is there to compare.
  * Residuals are NOT decoded the standard way. Standard: the fourth word is
    camera_mask << 8 | residual_byte (for float files, the float's integer
    value), residual = residual_byte * |POINT:SCALE|, a negative word marks the
    point invalid. ezc3d 1.7.2 swaps the two bytes: its camera mask is the low
    (residual) byte and its "residual" is the high (camera) byte, signed, times
    |POINT:SCALE|, for int16 and float files alike. Measured against the raw
    bytes: Eb015pi/Eb015pr word 0x3E15 (camera 0x3E, residual 21) gives ezc3d
    residual 62 * 0.0833 = 5.17 where py-c3d gives 21 * 0.0833 = 1.75;
    ezc3d_Qualisys 18.0 (residual 18, no camera bits) gives ezc3d 0.0. (The
    older sources on GitHub read the float case as two raw 16-bit words; 1.7.2
    does not.) Validity (sign of the high byte) is still right, so
    crosscheck.rs compares ezc3d's "residual" with our camera mask instead.
  * Analog: real = (raw - |OFFSET|) * SCALE * GEN_SCALE: ezc3d takes the
    ABSOLUTE value of ANALOG:OFFSET (measured: btk_Analysis and
    c3dorg_s07_16bitanalog store OFFSET -32768 and ezc3d gives raw - 32768
    where py-c3d gives raw + 32768; for those files, whose raw values sit around
    +32768, ezc3d's result is the plausible one). From the source: int16
    analog is read as signed whatever ANALOG:FORMAT says, SCALE2/OFFSET2/
    LABELS2... continuation parameters are merged, and whether analog is float
    is decided by the header's scale factor (points use POINT:SCALE).
  * Refuses files whose ANALOG:OFFSET is not an INT parameter (c3dorg_s13_Dance).
  * Without ANALOG:RATE it reads no analog data even when the header and
    ANALOG:USED declare some, and then misreads the frames (c3dorg_s28_type1).

py-c3d
  * read_frames(analog_transform=...) ignores its argument: it ALWAYS applies
    real = (raw - OFFSET) * SCALE * GEN_SCALE (get_analog_transform), so this
    script does not scale again. OFFSET is read with int16_array (uint16 when
    ANALOG:FORMAT is UNSIGNED) whatever the parameter's stored type, and only
    the first ANALOG:USED values of SCALE/OFFSET are used (no SCALE2...).
  * Samples per frame is int(ANALOG:RATE / POINT:RATE) (truncated).
  * Residual = (int(word) & 0xff) * |POINT:SCALE| (standard); the camera byte is
    masked with 0x7f00 (camera 8 dropped). A negative fourth word marks the
    point invalid (residual -1); with check_nan (default) NaN coordinates are
    zeroed and marked invalid too. The float fourth word is cast to int32
    first, so a positive float beyond 2**31 becomes INT_MIN and the point
    invalid (c3dorg_s30_admarche2 stores 1.7e38 there).
  * Frame range: first frame from TRIAL:ACTUAL_START_FIELD (words[0] +
    words[1] * 65535, sic) else the header; last frame from
    TRIAL:ACTUAL_END_FIELD, POINT:LONG_FRAMES or POINT:FRAMES when >= the
    header's last frame, else the header. Reading stops silently (a warning) at
    end of file, so "frames" is the number of frames actually yielded.
  * Parameters are read only up to the block count the parameter section's
    header declares; groups past it are missing (c3dorg_s13_Dance: no ANALOG
    group, so no GEN_SCALE/SCALE/OFFSET/LABELS).
  * Reader() asserts header/parameter consistency (point count, scale, rate,
    analog counts) and refuses files that disagree.
  * point_labels / analog_labels only give POINT:LABELS / ANALOG:LABELS; this
    script appends LABELS2, LABELS3... itself so label lists are comparable.
"""

import argparse
import resource
import json
import math
import sys
import traceback
import warnings

import numpy as np


def _labels_ezc3d(params, group):
    out = []
    g = params[group] if group in params else None
    if g is None:
        return out
    name = "LABELS"
    i = 2
    while name in g:
        out.extend(str(s).strip() for s in g[name]["value"])
        name = "LABELS%d" % i
        i += 1
    return out


def read_ezc3d(path):
    import ezc3d

    c = ezc3d.c3d(path)
    params = c["parameters"]
    pts = np.asarray(c["data"]["points"], dtype=np.float64)  # (4, n, f), 4th row = 1
    res = np.asarray(c["data"]["meta_points"]["residuals"], dtype=np.float64)  # (1, n, f)
    ana = np.asarray(c["data"]["analogs"], dtype=np.float64)  # (1, channels, samples)
    n = pts.shape[1] if pts.ndim == 3 else 0
    f = pts.shape[2] if pts.ndim == 3 else 0
    if n == 0:
        # No points: ezc3d still knows the frame count from the header.
        h = c["header"]["points"]
        f = max(0, int(h["last_frame"]) - int(h["first_frame"]) + 1)
    out = np.zeros((f, n, 5), dtype=np.float64)
    if n and f:
        xyz = pts[:3].transpose(2, 1, 0)  # (f, n, 3)
        r = res[0].T if res.size else np.zeros((f, n))
        valid = (r >= 0) & np.all(np.isfinite(xyz), axis=2)
        out[:, :, :3] = xyz
        out[:, :, 3] = r
        out[:, :, 4] = valid
    if ana.ndim == 3 and ana.shape[1] and ana.shape[2]:
        analog = ana[0]
    else:
        analog = np.zeros((0, 0))
    scale = None
    if "POINT" in params and "SCALE" in params["POINT"]:
        v = np.asarray(params["POINT"]["SCALE"]["value"]).ravel()
        scale = float(v[0]) if v.size else None
    return {
        "points": int(n),
        "frames": int(f),
        "labels": _labels_ezc3d(params, "POINT"),
        "analog_labels": _labels_ezc3d(params, "ANALOG"),
        "point_scale": scale,
        "version": ezc3d.__version__,
    }, out, analog


def _labels_pyc3d(reader, group):
    out = []
    name = "LABELS"
    i = 2
    while True:
        p = reader.get("%s:%s" % (group, name))
        if p is None:
            break
        arr = p.string_array
        out.extend(str(s).strip() for s in np.asarray(arr).ravel())
        name = "LABELS%d" % i
        i += 1
    return out


def read_pyc3d(path):
    import c3d

    with open(path, "rb") as handle:
        reader = c3d.Reader(handle)
        n = int(reader.point_used)
        frames = []
        analog_frames = []
        for _frame_no, points, analog in reader.read_frames():
            frames.append(np.asarray(points, dtype=np.float64))
            if np.size(analog):
                analog_frames.append(np.asarray(analog, dtype=np.float64))
        f = len(frames)
        out = np.zeros((f, n, 5), dtype=np.float64)
        if f and n:
            p = np.stack(frames)  # (f, n, 5): x, y, z, residual (-1 invalid), cameras
            out[:, :, :4] = p[:, :, :4]
            out[:, :, 4] = p[:, :, 3] >= 0
        if analog_frames:
            analog = np.concatenate(analog_frames, axis=1)  # (channels, samples)
        else:
            analog = np.zeros((0, 0))
        meta = {
            "points": n,
            "frames": f,
            "labels": _labels_pyc3d(reader, "POINT"),
            "analog_labels": _labels_pyc3d(reader, "ANALOG"),
            "point_scale": float(reader.point_scale),
            "version": getattr(c3d, "__version__", "0.6.0"),
        }
    return meta, out, analog


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reader", choices=["ezc3d", "pyc3d"], required=True)
    ap.add_argument("input")
    ap.add_argument("out_prefix")
    ap.add_argument(
        "--memory-limit-mb",
        type=int,
        default=0,
        help="cap this process's address space (RLIMIT_AS); a reader that runs out raises "
        "MemoryError (reported as its refusal) or is killed (crosscheck.rs reports that)",
    )
    args = ap.parse_args(argv)
    if args.memory_limit_mb > 0:
        limit = args.memory_limit_mb << 20
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))

    result = {
        "ok": False,
        "error": None,
        "reader": args.reader,
        "points": 0,
        "frames": 0,
        "analog_channels": 0,
        "analog_samples": 0,
        "labels": [],
        "analog_labels": [],
        "point_scale": None,
        "warnings": [],
    }
    blob = b""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            fn = read_ezc3d if args.reader == "ezc3d" else read_pyc3d
            meta, points, analog = fn(args.input)
            result.update(meta)
            result["ok"] = True
            result["analog_channels"] = int(analog.shape[0])
            result["analog_samples"] = int(analog.shape[1])
            blob = (
                np.ascontiguousarray(points, dtype="<f8").tobytes()
                + np.ascontiguousarray(analog, dtype="<f8").tobytes()
            )
        except Exception as e:  # noqa: BLE001 - any refusal is a result here
            result["ok"] = False
            result["error"] = "%s: %s" % (type(e).__name__, e) or type(e).__name__
            result["traceback"] = traceback.format_exc(limit=3)
        result["warnings"] = [" ".join(str(w.message).split()) for w in caught]
    if isinstance(result.get("point_scale"), float) and not math.isfinite(result["point_scale"]):
        result["point_scale"] = None
    with open(args.out_prefix + ".bin", "wb") as f:
        f.write(blob)
    with open(args.out_prefix + ".json", "w", encoding="utf-8") as f:
        json.dump(result, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
