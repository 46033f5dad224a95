#!/usr/bin/env bash
# Solves every full-body real capture of ../shared/testdata as a new user would (no options:
# the suit chosen by the labels, axes and units from the file or the body), with a picture
# and a --report of each, then prints one table: suit chosen, markers matched, median and
# worst-marker residual, share of frames over 30 mm (and the same leaving out the markers a
# frame has over 100 mm from their solved places: mislabels, ghosts or a limb the solve
# missed), and the JPE against the take's own
# Vicon solve where ../shared has one (CMU 135_02, HDM05: ASF/AMC mapped onto body24, one
# rigid alignment), with how far the markers wander in the solve's segments and the
# truth's (a truth that does not hold its own markers bounds how closely any solve agrees).
#
# Usage: bench/solver/real_captures.sh [OUTDIR] [-- extra mocap solve options]
# (needs target/release/mocap: cargo build --release -p mocap-cli; MOCAP_BIN=another build
# to compare, e.g. an older commit's)
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/../.."
out=${1:-bench/out/real}
shift || true
[[ ${1:-} == -- ]] && shift
mkdir -p "$out"
mocap=${MOCAP_BIN:-target/release/mocap}
data=${MOCAP_SHARED:-../shared}/testdata
takes=(
    cmu_85_02 cmu_135_02 cmu_dribble_shoot_basketball_nimble hdm05_HDM_dg_06-03_03_120
    ktk_kinematics_tennis_serve_nan nimble_nick_freeform_001
    c3dorg_s00_MotionAnalysis_Walk1 c3dorg_s11_evart ezc3d_Qualisys
)
for take in "${takes[@]}"; do
    truth=()
    case $take in
        hdm05_*) truth=(--truth "$data/asf_amc/$take.amc" --truth-skeleton "$data/asf_amc/hdm05_HDM_dg.asf") ;;
        cmu_135_02) truth=(--truth "$data/asf_amc/cmu_135_02.amc" --truth-skeleton "$data/asf_amc/cmu_135.asf") ;;
    esac
    rm -f "$out/$take.json" "$out/$take.jpe"
    echo "== $take" >&2
    # A take that cannot be solved is a row of the table, not the end of the bench.
    if "$mocap" -q solve "$data/c3d/$take.c3d" "$out/$take.bvh" --picture "$out/$take.png" \
        --report "$out/$take.json" "${truth[@]}" "$@" > "$out/$take.jpe" 2> "$out/$take.err"; then :; fi
done
python3 - "$out" "${takes[@]}" <<'EOF'
import json, os, re, sys
out, takes = sys.argv[1], sys.argv[2:]
print("| take | suit | matched | inputs filled | median (mm) | worst marker (mm) | frames > 30 mm | the same without markers > 100 mm off | JPE aligned (mm) | markers' wander in the solve / the truth (mm) |")
print("|---|---|---|---|---|---|---|---|---|---|")
for take in takes:
    path = os.path.join(out, take + ".json")
    if not os.path.exists(path):
        err = open(os.path.join(out, take + ".err")).read().strip().splitlines()
        print(f"| {take} | not solved: {err[-1][:160] if err else '?'} | | | | | | | | |")
        continue
    r = json.load(open(path))
    res = r["residual_m"]
    # Reports from before suits (one model suit, cmu41) lack the suit.
    suit = r.get("suit") or {"name": "cmu41", "matched": len(r["markers"]), "markers": 41,
                             "inputs_filled": len(r["markers"]), "model_inputs": 41}
    worst = max(((v, k) for k, v in res["per_marker_median"].items() if v is not None), default=(float("nan"), "-"))
    near = res.get("per_frame_without_far_markers")
    near = "-" if near is None else f"{100 * sum(1 for v in near if v is not None and v > 0.03) / max(len(near), 1):.1f}%"
    stdout = open(os.path.join(out, take + ".jpe")).read()
    jpe = re.search(r"([0-9.]+) mm after one rigid alignment", stdout)
    wander = re.search(r"mean wander \(mm\): solve ([0-9.]+), truth ([0-9.]+)", stdout)
    print(f"| {take} | {suit['name']} | {suit['matched']}/{suit['markers']} | {suit['inputs_filled']}/{suit['model_inputs']} "
          f"| {1e3 * res['median']:.1f} | {worst[1]} {1e3 * worst[0]:.1f} | {100 * res['share_of_frames_over']:.1f}% "
          f"| {near} | {jpe.group(1) if jpe else '-'} | {wander.group(1) + ' / ' + wander.group(2) if wander else '-'} |")
EOF
