#!/usr/bin/env bash
# Builds what the DCC plugins ship against the VFX Reference Platform baseline (glibc 2.28,
# Rocky/Alma 8; Blender's Linux builds target it too) and checks it:
#   target/native/libmocap_capi.so   the C ABI (cdylib) the plugins load
#   target/native/libmocap_capi.a    the same as a static library
#   target/native/mocap              the CLI of the same build (the tests compare with it)
#   target/native/mocap.h            the committed header
# cargo-zigbuild and zig come from PyPI (cargo-zigbuild, ziglang) into .venv. Fails when a
# shipped file needs a GLIBC_ symbol version above 2.28.
# Bounded: MOCAP_NATIVE_TIMEOUT seconds for the build (default 3000: a cold release build of
# the workspace takes 6-10 min on 2 cores, more when the machine is shared).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
ROOT=$PWD
OUT=${1:-$ROOT/target/native}
GLIBC_MAX=2.28
TARGET=x86_64-unknown-linux-gnu
stamp() { echo "--- [$(date -u '+%H:%M:%S')] $*"; }

if [ "$(uname -s)-$(uname -m)" != "Linux-x86_64" ]; then
    echo "SKIPPED: build-native.sh builds the linux-x64 library (this is $(uname -s)-$(uname -m))"
    exit 0
fi

[ -x .venv/bin/python ] || python3 -m venv .venv
if ! .venv/bin/python -c 'import ziglang' 2>/dev/null || [ ! -x .venv/bin/cargo-zigbuild ]; then
    stamp "pip install cargo-zigbuild ziglang (.venv)"
    .venv/bin/python -m pip install --quiet --disable-pip-version-check -r plugins/requirements-build.txt
fi
# cargo-zigbuild finds zig as `python3 -m ziglang` with the venv first on PATH.
export PATH="$ROOT/.venv/bin:$PATH"

stamp "cargo zigbuild --release --target $TARGET.$GLIBC_MAX -p mocap-capi -p mocap-cli"
# No line tables: the shipped files are stripped of them below anyway, and generating them
# is build time CI pays for nothing.
CARGO_PROFILE_RELEASE_DEBUG=false timeout "${MOCAP_NATIVE_TIMEOUT:-3000}" \
    cargo zigbuild --release --target "$TARGET.$GLIBC_MAX" -p mocap-capi -p mocap-cli

TARGET_DIR=${CARGO_TARGET_DIR:-$ROOT/target}
BUILT=$TARGET_DIR/$TARGET/release
mkdir -p "$OUT"
# Shipped without debug info (the release profile keeps line tables: 190 MB -> 25 MB).
objcopy --strip-debug "$BUILT/libmocap_capi.so" "$OUT/libmocap_capi.so"
objcopy --strip-debug "$BUILT/mocap" "$OUT/mocap"
cp "$BUILT/libmocap_capi.a" "$OUT/"
cp crates/mocap-capi/include/mocap.h "$OUT/"

stamp "symbol versions (objdump -T): nothing above GLIBC_$GLIBC_MAX"
status=0
for f in "$OUT/libmocap_capi.so" "$OUT/mocap"; do
    versions=$(objdump -T "$f" | grep -o 'GLIBC_[0-9][0-9.]*' | sort -u -V)
    newest=$(printf '%s\n' "$versions" | tail -1)
    echo "$(basename "$f"): $(printf '%s' "$versions" | tr '\n' ' ')"
    if [ -n "$newest" ] && [ "$(printf '%s\n%s\n' "${newest#GLIBC_}" "$GLIBC_MAX" | sort -V | tail -1)" != "$GLIBC_MAX" ]; then
        echo "FAIL: $f needs $newest (> GLIBC_$GLIBC_MAX)" >&2
        status=1
    fi
done
# The C ABI must be exported, and only it (no Rust symbols leak into the dynamic table).
exported=$(objdump -T "$OUT/libmocap_capi.so" | awk '$4 == ".text" {print $7}' | sort)
count=$(printf '%s\n' "$exported" | grep -c '^mocap_' || true)
others=$(printf '%s\n' "$exported" | grep -v '^mocap_' | grep -v '^$' | head -5 || true)
echo "exported: $count mocap_* functions"
if [ "$count" -lt 20 ]; then echo "FAIL: only $count mocap_* symbols exported" >&2; status=1; fi
if [ -n "$others" ]; then echo "FAIL: other exported symbols: $others" >&2; status=1; fi
exit $status
