#!/usr/bin/env python3
"""Time ezc3d reading (and optionally writing) one C3D file.

    python ezc3d_read.py FILE [--write OUT] [--repeat N]

Prints the best of N wall-clock times in seconds and the throughput in MB/s
(file size / time; 1 MB = 1e6 bytes). Run it with the venv of tests/python.
"""

import argparse
import os
import sys
import time

import ezc3d


def best(fn, repeat, setup=lambda: None):
    times = []
    for _ in range(repeat):
        arg = setup()
        t0 = time.perf_counter()
        fn(arg)
        times.append(time.perf_counter() - t0)
    return min(times)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("file")
    ap.add_argument("--write", metavar="OUT", help="also time writing the read file to OUT")
    ap.add_argument("--repeat", type=int, default=3, help="runs per measurement (best is kept)")
    args = ap.parse_args()

    size = os.path.getsize(args.file)
    t = best(lambda _: ezc3d.c3d(args.file), args.repeat)
    print("read  %s: %.4f s, %.1f MB/s (%d bytes, ezc3d %s)" % (args.file, t, size / t / 1e6, size, ezc3d.__version__))
    if args.write:
        # Quirk: c3d.write() extends POINT/ANALOG:LABELS in place with LABELS2...,
        # so every timed write gets a freshly read object (read outside the timing).
        try:
            t = best(lambda c: c.write(args.write), args.repeat, setup=lambda: ezc3d.c3d(args.file))
        except ValueError as e:  # ezc3d's writer refuses some files it reads
            print("write refused by ezc3d: %s" % " ".join(str(e).split()))
            return 2
        out = args.write if args.write.endswith(".c3d") else args.write + ".c3d"  # ezc3d appends .c3d
        wsize = os.path.getsize(out)
        print("write %s: %.4f s, %.1f MB/s (%d bytes)" % (out, t, wsize / t / 1e6, wsize))


if __name__ == "__main__":
    sys.exit(main())
