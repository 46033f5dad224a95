#!/usr/bin/env bash
# The plugin tests, over the native build of plugins/build-native.sh (target/native):
#  1. the C test (crates/mocap-capi/tests/c/test_capi.c) compiled with the system cc against
#     the shared and the static library: a real C3D solved and checked against `mocap solve`
#     of the same build, bad calls, several threads;
#  2. the same C test under valgrind (bounded by MOCAP_VALGRIND_TIMEOUT, default 900 s);
#  3. pytest plugins/tests: ctypes, the Blender extension under real Blender (bpy), the Maya
#     and MotionBuilder array-to-keyframe logic.
# Tests needing ../shared/testdata print "SKIPPED:" when it is absent.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
ROOT=$PWD
NATIVE=${MOCAP_NATIVE_DIR:-$ROOT/target/native}
TESTDATA=${MOCAP_TESTDATA:-$ROOT/../shared/testdata}
PY=${MOCAP_TEST_PYTHON:-$ROOT/.venv/bin/python}
stamp() { echo "--- [$(date -u '+%H:%M:%S')] $*"; }
failed=()

WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT
TAKE=$TESTDATA/c3d/cmu_85_02.c3d

stamp "C test: cc against libmocap_capi.so and libmocap_capi.a"
cc -std=c11 -Wall -Wextra -Werror -O1 -g -I"$NATIVE" crates/mocap-capi/tests/c/test_capi.c \
    -L"$NATIVE" -lmocap_capi -Wl,-rpath,"$NATIVE" -lpthread -lm -o "$WORK/test_capi"
cc -std=c11 -Wall -Wextra -Werror -O1 -g -I"$NATIVE" crates/mocap-capi/tests/c/test_capi.c \
    "$NATIVE/libmocap_capi.a" -lpthread -ldl -lm -o "$WORK/test_capi_static"
if [ ! -f "$TAKE" ]; then
    echo "SKIPPED: C test needs $TAKE (../shared/testdata is not here)"
else
    "$NATIVE/mocap" solve "$TAKE" "$WORK/cli.bvh" --markers-out "$WORK/cli_clean.c3d"
    mkdir -p "$WORK/out"
    "$WORK/test_capi" "$TAKE" "$WORK/cli.bvh" "$WORK/cli_clean.c3d" "$WORK/out" 4 || failed+=("C test (shared)")
    "$WORK/test_capi_static" "$TAKE" "$WORK/cli.bvh" "$WORK/cli_clean.c3d" "$WORK/out" 2 || failed+=("C test (static)")
    if command -v valgrind > /dev/null; then
        # Under valgrind (20-50x slower) the same test runs on the take's first
        # MOCAP_VALGRIND_FRAMES frames (written by the library), against the CLI's solve of
        # that shorter file.
        stamp "C test under valgrind (memcheck), first ${MOCAP_VALGRIND_FRAMES:-120} frames"
        "$PY" - "$NATIVE/libmocap_capi.so" "$TAKE" "$WORK/short.c3d" "${MOCAP_VALGRIND_FRAMES:-120}" <<'PYEOF'
import sys
sys.path.insert(0, "plugins/common")
import mocap_native
lib = mocap_native.Library(sys.argv[1])
take = lib.load_take(sys.argv[2])
xyz, valid = take.positions()
n = int(sys.argv[4])
lib.take_from_arrays(xyz[:n], take.labels, take.frame_rate, valid[:n]).save(sys.argv[3])
PYEOF
        "$NATIVE/mocap" solve "$WORK/short.c3d" "$WORK/short.bvh" --markers-out "$WORK/short_clean.c3d"
        t0=$(date +%s)
        if timeout "${MOCAP_VALGRIND_TIMEOUT:-900}" valgrind --quiet --error-exitcode=99 --leak-check=full \
            --errors-for-leak-kinds=definite --show-leak-kinds=definite \
            "$WORK/test_capi" "$WORK/short.c3d" "$WORK/short.bvh" "$WORK/short_clean.c3d" "$WORK/out" 1; then
            echo "valgrind: clean in $(( $(date +%s) - t0 )) s"
        else
            failed+=("C test under valgrind (rc $?)")
        fi
    else
        echo "SKIPPED: valgrind is not installed"
    fi
fi

stamp "pytest plugins/tests (ctypes, Blender, Maya/MotionBuilder logic)"
MOCAP_NATIVE_DIR=$NATIVE MOCAP_TESTDATA=$TESTDATA "$PY" -m pytest -q -rs plugins/tests || failed+=("pytest plugins/tests")

if [ "${#failed[@]}" -gt 0 ]; then
    echo "FAILED: ${failed[*]}" >&2
    exit 1
fi
stamp "plugin tests passed"
