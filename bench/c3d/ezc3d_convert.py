#!/usr/bin/env python3
"""Read a C3D with ezc3d and, given OUT, write it back: the whole-process counterpart of
`mocap info FILE` (read) and `mocap convert FILE OUT` (read + write).

    python ezc3d_convert.py FILE [OUT]
"""
import sys

import ezc3d

c3d = ezc3d.c3d(sys.argv[1])
if len(sys.argv) > 2:
    c3d.write(sys.argv[2])
