"""An OpenCue job that solves a studio's archive with `mocap solve`: one layer whose frames
are shards (frame I runs `mocap solve TAKES --out-dir OUT --shard I/N`), so OpenCue's own
frame scheduling, retries and per-frame logs apply, and a retried frame skips what it
already wrote (`--skip-existing`; outputs are written atomically).

    pip install opencue-pyoutline packaging      # PyOutline, PyCue (OpenCue's own tools)
    python farm/opencue/solve_outline.py /archive/takes /archive/solved --shards 64 --print
    CUEBOT_HOSTS=cuebot.studio python farm/opencue/solve_outline.py /archive/takes /archive/solved --shards 64

--print writes the job specification (XML) PyOutline serialises, without a Cuebot; without
it the job is launched on the Cuebot of $CUEBOT_HOSTS (paused with --pause). Arguments after
`--` go to `mocap solve` (e.g. `-- --format glb --onto hero.fbx`).
"""

import argparse
import sys

from outline import Outline, cuerun
from outline.modules.shell import Shell


def solve_outline(takes, out, shards, mocap="mocap", threads=2, show="mocap", shot="archive", extra=()):
    """The outline: one Shell layer of `shards` frames, frame I solving shard I of N."""
    job = Outline("mocap-solve", show=show, shot=shot)
    command = [
        mocap, "solve", takes, "--out-dir", out,
        "--shard", "#IFRAME#/%d" % shards,
        "--jobs", str(threads),
        "--skip-existing",
        "--report", "%s/report-#IFRAME#-of-%d.json" % (out, shards),
    ] + list(extra)
    job.add_layer(Shell("solve", command=command, range="1-%d" % shards, threads=threads))
    return job


def main(argv):
    args, extra = (argv[:argv.index("--")], argv[argv.index("--") + 1:]) if "--" in argv else (argv, [])
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("takes", help="a folder of takes (.c3d, .trc), searched recursively")
    ap.add_argument("out", help="the folder to write the solves to")
    ap.add_argument("--shards", type=int, default=16, help="frames of the layer: shards of the archive")
    ap.add_argument("--threads", type=int, default=2, help="cores per frame (mocap solve --jobs)")
    ap.add_argument("--mocap", default="mocap", help="the mocap binary on the render nodes")
    ap.add_argument("--show", default="mocap")
    ap.add_argument("--shot", default="archive")
    ap.add_argument("--print", action="store_true", help="print the job specification instead of launching")
    ap.add_argument("--pause", action="store_true", help="launch the job paused")
    a = ap.parse_args(args)
    if a.shards < 1:
        ap.error("--shards must be at least 1")
    job = solve_outline(a.takes, a.out, a.shards, a.mocap, a.threads, a.show, a.shot, extra)
    launcher = cuerun.OutlineLauncher(job)
    launcher.set_flag("pause", a.pause)
    if a.print:
        sys.stdout.write(launcher.serialize(use_pycuerun=False))
        return 0
    launcher.launch(use_pycuerun=False)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
