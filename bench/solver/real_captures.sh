#!/usr/bin/env bash
# Solves every full-body CMU and HDM05 C3D of ../shared/testdata with both solvers, with a
# picture of each solve; the HDM05 take is scored against its own Vicon solve (ASF/AMC,
# mapped onto body24, one rigid alignment). Usage: bench/solver/real_captures.sh [OUTDIR]
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/../.."
out=${1:-bench/out/real}
mkdir -p "$out"
mocap=target/release/mocap
data=../shared/testdata
for take in cmu_85_02 cmu_dribble_shoot_basketball_nimble hdm05_HDM_dg_06-03_03_120; do
    for solver in mocap-solver holden; do
        truth=()
        if [[ $take == hdm05_* ]]; then
            truth=(--truth "$data/asf_amc/$take.amc" --truth-skeleton "$data/asf_amc/hdm05_HDM_dg.asf")
        fi
        echo "== $take, $solver"
        "$mocap" -q solve "$data/c3d/$take.c3d" "$out/$take.$solver.bvh" --solver "$solver" \
            --picture "$out/$take.$solver.png" --report "$out/$take.$solver.json" "${truth[@]}"
    done
done
