#!/usr/bin/env bash
# End-to-end `mocap solve` speed and peak memory of both solvers on long takes (C3D in, FBX
# out, normalisation included): the bundled sample (60 Hz, 41 markers) tiled to MINUTES of
# capture, or SPEED_TAKE's capture (e.g. SPEED_TAKE=../shared/testdata/c3d/
# nimble_nick_freeform_001.c3d: 120 Hz, 53 markers, its suit's own model), at its own rate.
# Usage: [SPEED_TAKE=FILE.c3d] bench/solver/speed.sh [MINUTES...]   (default: 10 60)
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/../.."
mkdir -p bench/out
[ -x target/release/examples/long_take ] || cargo build --release --example long_take -p mocap-formats
minutes=("$@")
[ ${#minutes[@]} -gt 0 ] || minutes=(10 60)
if [ -n "${SPEED_TAKE:-}" ]; then
    source=$SPEED_TAKE name=$(basename "$SPEED_TAKE" .c3d)-
else
    source=formats-testdata/solve/synthetic_cmu41_martial_raw.c3d name=long
fi
for m in "${minutes[@]}"; do
    take=bench/out/$name$m.c3d
    [ -f "$take" ] || target/release/examples/long_take "$source" "$take" "$m"
    frames=$(target/release/mocap info "$take" | awk '/^frames/ {print $2}')
    for solver in mocap-solver holden; do
        /usr/bin/time -f "%e %M" -o bench/out/time.txt target/release/mocap -q solve "$take" bench/out/long.fbx --solver "$solver"
        read -r seconds kb < bench/out/time.txt
        echo "$m min ($frames frames), $solver: $seconds s, $(echo "$frames / $seconds" | bc) frames/s, peak $((kb / 1024)) MB"
    done
done
