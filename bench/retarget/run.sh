#!/usr/bin/env bash
# Issue #22's benchmark: the bundled sample solved, then carried onto each test character
# (the rigs of mocap_retarget::rigs: body24 in a T-pose, Mixamo-named in T- and A-pose, an
# Unreal-named one in an A-pose facing the other way, Rigify's metarig) and onto the real
# characters of ../shared/testdata. Per character: bone-direction error against the source,
# the feet's slide while the source's stand (pinned, and without pinning), the largest bone
# length change, and the output imported by Blender's own FBX and glTF importers against
# our forward kinematics of it. Then the retarget's speed alone on an hour at 60 Hz.
#
# Usage: bench/retarget/run.sh [OUTDIR]   (needs .venv with bpy for the Blender columns)
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/../.."
out=${1:-bench/out/retarget}
mkdir -p "$out"
cargo build --release -q -p mocap-cli --bin mocap
cargo build --release -q -p mocap-retarget --example retarget_bench
mocap=target/release/mocap
bench=target/release/examples/retarget_bench
py=${MOCAP_TEST_PYTHON:-.venv/bin/python}
shared=${MOCAP_SHARED:-../shared}/testdata
frames=0,100,200,300,400,500,599

"$mocap" -q solve formats-testdata/solve/synthetic_cmu41_martial_raw.c3d "$out/sample.bvh"
mkdir -p "$out/rigs"
"$bench" rigs "$out/rigs"
targets=("$out"/rigs/{body24_t,mixamo_t,mixamo_a,unreal_a,rigify_metarig}.glb)
for real in fbx/threejs_mixamo_Flair.fbx fbx/lafan1resolved_Geno.fbx bvh/cmu_131_03_cmuconvert-max.bvh; do
    [ -f "$shared/$real" ] && targets+=("$shared/$real")
done
names=()
for target in "${targets[@]}"; do
    name=$(basename "${target%.*}")
    names+=("$name")
    "$mocap" retarget "$out/sample.bvh" "$out/$name.fbx" --onto "$target" --picture "$out/$name.png" > "$out/$name.txt" 2> "$out/$name.err"
    "$mocap" -q retarget "$out/sample.bvh" "$out/$name.glb" --onto "$target" > /dev/null
    "$mocap" retarget "$out/sample.bvh" "$out/${name}_loose.bvh" --onto "$target" --no-foot-pinning > "$out/${name}_loose.txt" 2>&1
    "$bench" fk "$out/$name.fbx" "$frames" "$out/$name.fk.json"
    for format in fbx glb; do
        rm -f "$out/$name.blender_$format.json"
        if "$py" -c "import bpy" 2> /dev/null; then
            timeout 300 "$py" tests/python/blender_pose.py --format "$format" --fps 60 --frames "$frames" \
                "$out/$name.$format" "$out/$name.blender_$format.json" > /dev/null 2>&1 || true
        fi
    done
done
python3 - "$out" "${names[@]}" <<'PYEOF'
import json, math, os, re, sys
out, names = sys.argv[1], sys.argv[2:]
num = r"([0-9.]+)"
print("| character | joints followed | bone direction error, mean (max) | source's feet slide | character's, pinned | without pinning | largest bone length change | Blender FBX import vs our FK | Blender glTF import |")
print("|---|---|---|---|---|---|---|---|---|")
for name in names:
    text = open(os.path.join(out, name + ".txt")).read()
    loose = open(os.path.join(out, name + "_loose.txt")).read()
    q = re.search(rf"by {num} degrees on average \(at most {num}\); feet slide {num} cm/s while standing \(the source's {num}\); bone lengths kept within {num} mm", text)
    ql = re.search(rf"feet slide {num} cm/s", loose)
    table = [l for l in text.splitlines() if l and not l.startswith(("target joint", "root travel", "bone directions")) and "keep their rest pose" not in l]
    rest = re.search(r"^(\d+) joints keep their rest pose", text, re.M)
    kept = int(rest.group(1)) if rest else 0
    ours = json.load(open(os.path.join(out, name + ".fk.json")))
    cols = []
    for fmt in ("fbx", "glb"):
        path = os.path.join(out, f"{name}.blender_{fmt}.json")
        if not os.path.exists(path):
            cols.append("not run")
            continue
        b = json.load(open(path))
        worst, n = 0.0, 0
        for frame, joints in ours.items():
            for joint, p in joints.items():
                q2 = b["frames"].get(frame, {}).get(joint)
                if q2 is None:
                    continue
                worst = max(worst, math.dist(p, q2))
                n += 1
        cols.append(f"{1e3 * worst:.3f} mm ({n} joint-frames)")
    print(f"| {name} | {len(table)} of {len(table) + kept} | {float(q.group(1)):.2f} ({float(q.group(2)):.1f}) deg | {float(q.group(4)):.2f} cm/s | {float(q.group(3)):.2f} cm/s | {float(ql.group(1)):.2f} cm/s | {float(q.group(5)):.3f} mm | {cols[0]} | {cols[1]} |")
PYEOF
echo
"$bench" speed "$out/sample.bvh" "$out/rigs/mixamo_t.glb" 216000
