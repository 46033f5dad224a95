#!/usr/bin/env bash
# Builds the fuzz targets and runs each for N seconds (default 30), seeded with the
# test files of ../shared/testdata/<target>/ when that folder exists.
# Exits nonzero if any target crashes, hangs or runs out of memory; the input that did
# it is left in fuzz/artifacts/<target>/.
#
#   fuzz/run-short.sh [SECONDS]
set -euo pipefail

seconds="${1:-30}"
cd "$(dirname "$0")"
testdata=../../shared/testdata

command -v cargo-fuzz >/dev/null || cargo install cargo-fuzz --locked
# cargo-fuzz needs nightly flags; this lets the stable toolchain accept them.
export RUSTC_BOOTSTRAP=1
cargo fuzz build

failed=()
for target in c3d trc bvh amc gltf fbx; do
    mkdir -p "corpus/$target"
    seeds="$testdata/$target"
    [ "$target" = amc ] && seeds="$testdata/asf_amc"
    if [ -d "$seeds" ]; then
        cp "$seeds"/* "corpus/$target/"
        chmod -R u+w "corpus/$target"
    fi
    echo "== fuzzing $target for ${seconds}s"
    # -timeout: one input taking 10 s is a hang. -max_len: larger seeds are cut to their
    # first 64 KiB (headers and C3D parameter sections), which mutate far faster whole.
    if ! cargo fuzz run "$target" "corpus/$target" -- \
        -max_total_time="$seconds" -timeout=10 -max_len=65536 -print_final_stats=1; then
        failed+=("$target")
    fi
done

if [ "${#failed[@]}" -gt 0 ]; then
    echo "fuzzing found crashes in: ${failed[*]} (inputs in fuzz/artifacts/)" >&2
    exit 1
fi
echo "fuzzing found no crash"
