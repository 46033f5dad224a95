#!/usr/bin/env bash
# End-to-end `mocap solve` speed and peak memory of both solvers on long takes (C3D in, FBX
# out, normalisation included): the bundled sample tiled to MINUTES of capture.
# Usage: bench/solver/speed.sh [MINUTES...]   (default: 10 60)
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/../.."
mkdir -p bench/out
[ -x target/release/examples/long_take ] || cargo build --release --example long_take -p mocap-formats
minutes=("$@")
[ ${#minutes[@]} -gt 0 ] || minutes=(10 60)
for m in "${minutes[@]}"; do
    take=bench/out/long$m.c3d
    [ -f "$take" ] || target/release/examples/long_take formats-testdata/solve/synthetic_cmu41_martial_raw.c3d "$take" "$m"
    frames=$((m * 60 * 60))
    for solver in mocap-solver holden; do
        /usr/bin/time -f "%e %M" -o bench/out/time.txt target/release/mocap -q solve "$take" bench/out/long.fbx --solver "$solver"
        read -r seconds kb < bench/out/time.txt
        echo "$m min ($frames frames), $solver: $seconds s, $(echo "$frames / $seconds" | bc) frames/s, peak $((kb / 1024)) MB"
    done
done
