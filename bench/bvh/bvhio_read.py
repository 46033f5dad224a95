#!/usr/bin/env python3
"""Parse a BVH (plain or .gz) with bvhio: the whole-process counterpart of `mocap info FILE`.

    python bvhio_read.py FILE
"""
import gzip
import os
import sys
import tempfile

import bvhio

path = sys.argv[1]
if path.endswith(".gz"):
    # bvhio reads paths only: unpack to a temporary file first (not timed separately).
    with gzip.open(path, "rb") as src, tempfile.NamedTemporaryFile(suffix=".bvh", delete=False) as dst:
        dst.write(src.read())
    path = dst.name
bvh = bvhio.readAsBvh(path)
print(len(bvh.Root.layout()), "joints", bvh.FrameCount, "frames")
if path != sys.argv[1]:
    os.unlink(path)
