#!/usr/bin/env bash
# Trains the same small runs from the same seed on the CPU and on burn's wgpu backend over
# Mesa's software Vulkan device (lavapipe), then prints one table: each stage's final loss
# (the mean over its last logging interval) on both, their relative difference and the seconds
# each took. Steps are fixed (`--steps`, no time budget), so both runs take the same steps
# with the same minibatches from the same initial weights; only float summation order
# differs. Installs nothing: without lavapipe it says what to apt-get.
#
# Usage: bench/gpu/lavapipe.sh [OUTDIR] [HOLDEN_STEPS] [SOLVER_STEPS]
# (defaults bench/out/gpu, 200 steps for each Holden stage, 50 for each MoCap-Solver stage:
# lavapipe takes about a second a step)
# (needs a wgpu build: cargo build --release -p mocap-cli --features wgpu; MOCAP_BIN=another
# build; the motions from ../shared/motions/cmu_daz, or MOCAP_SHARED)
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/../.."
out=${1:-bench/out/gpu}
holden_steps=${2:-200}
solver_steps=${3:-50}
mocap=${MOCAP_BIN:-target/release/mocap}
motions=${MOCAP_SHARED:-../shared}/motions/cmu_daz
icd=$(ls /usr/share/vulkan/icd.d/lvp_icd.*.json 2>/dev/null | head -1 || true)
if [[ -z $icd ]]; then
    echo "no lavapipe (Mesa's software Vulkan): apt-get install mesa-vulkan-drivers" >&2
    exit 1
fi
# Only lavapipe, on Vulkan: a real GPU or another API would measure something else.
# (XDG_RUNTIME_DIR only quiets the Vulkan loader's complaint where no session sets it.)
export VK_ICD_FILENAMES=$icd WGPU_BACKEND=vulkan XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-/tmp}
mkdir -p "$out/motions"
cp "$motions/09_01.bvh.gz" "$motions/02_01.bvh.gz" "$out/motions/"
"$mocap" -q synth --motions "$out/motions" --out "$out/data" --subjects 6 --seed 0 \
    --split 0.5,0.0,0.5 --max-frames 150 --force
train() { # NAME DEVICE STEPS [mocap train options]
    local name=$1 device=$2 steps=$3
    shift 3
    local start=$SECONDS
    "$mocap" train --data "$out/data" --out "$out/$name-$device" --force --seed 0 \
        --device "$device" --reliability-steps "$steps" --steps "$steps" "$@" 2> "$out/$name-$device.log"
    echo $((SECONDS - start)) > "$out/$name-$device.seconds"
}
for device in cpu wgpu; do
    train mocap-solver "$device" "$solver_steps" --checkpoints "$out/mocap-solver-$device.checkpoints"
    rm -rf "$out/mocap-solver-$device.checkpoints"
    train holden "$device" "$holden_steps" --solver holden --hidden 256 --blocks 2 --stride 2
done
python3 - "$out" <<'PY'
import json, os, sys
out = sys.argv[1]
def stages(name, device):
    t = json.load(open(os.path.join(out, f"{name}-{device}", "model.json")))["training"]
    if name == "holden":
        r = t["report"]
        runs = [("F_MR", r["reliability"]), ("network", r["network"])]
    else:
        runs = [("F_MR", t["reliability"])] + [(s["stage"], s["run"]) for s in t["stages"]]
    return [(f"{name} {stage}", run["losses"][-1][1], run["seconds"], run["steps"]) for stage, run in runs]
print("| stage | steps | CPU loss | wgpu-lavapipe loss | relative difference | CPU s | wgpu-lavapipe s |")
print("|---|---:|---:|---:|---:|---:|---:|")
for name in ["mocap-solver", "holden"]:
    for (stage, cpu, cs, n), (_, gpu, gs, _) in zip(stages(name, "cpu"), stages(name, "wgpu")):
        print(f"| {stage} | {n} | {cpu:.6f} | {gpu:.6f} | {abs(gpu - cpu) / abs(cpu):.2e} | {cs:.1f} | {gs:.1f} |")
for name in ["mocap-solver", "holden"]:
    wall = {d: open(os.path.join(out, f"{name}-{d}.seconds")).read().strip() for d in ["cpu", "wgpu"]}
    print(f"\n{name}: whole `mocap train` {wall['cpu']} s on the CPU, {wall['wgpu']} s on wgpu-lavapipe")
PY
