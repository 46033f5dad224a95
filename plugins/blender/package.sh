#!/usr/bin/env bash
# Builds OUTDIR/mocap_solver.zip, the Blender 4.2+ extension for the platform this runs on,
# installable with Edit > Preferences > Get Extensions > Install from Disk. It bundles the
# native library (from plugins/build-native.sh, or $MOCAP_NATIVE_DIR) and the ctypes binding;
# nothing is downloaded at install or run time.
#   plugins/blender/package.sh OUTDIR
# Validated and built with Blender's own extension tool (bl_pkg's blender_ext.py, from the
# bpy module in .venv, or $BLENDER_EXT_PY).
set -euo pipefail
HERE=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
ROOT=$(cd "$HERE/../.." && pwd)
OUT=${1:?usage: package.sh OUTDIR}
mkdir -p "$OUT"
OUT=$(cd "$OUT" && pwd)
NATIVE=${MOCAP_NATIVE_DIR:-$ROOT/target/native}

case "$(uname -s)-$(uname -m)" in
    Linux-x86_64) platform=linux-x64; lib=libmocap_capi.so ;;
    Linux-aarch64) platform=linux-arm64; lib=libmocap_capi.so ;;
    Darwin-arm64) platform=macos-arm64; lib=libmocap_capi.dylib ;;
    Darwin-x86_64) platform=macos-x64; lib=libmocap_capi.dylib ;;
    *) platform=windows-x64; lib=mocap_capi.dll ;;
esac
if [ ! -f "$NATIVE/$lib" ]; then
    echo "package.sh: no $NATIVE/$lib: run plugins/build-native.sh first" >&2
    exit 1
fi

STAGE=$(mktemp -d)
trap 'rm -rf "$STAGE"' EXIT
SRC=$STAGE/mocap_solver
mkdir -p "$SRC"
cp "$HERE"/{__init__.py,operators.py,panels.py,scene.py} "$SRC/"
cp "$ROOT/plugins/common/mocap_native.py" "$SRC/native.py"
cp "$NATIVE/$lib" "$SRC/$lib"
sed "s/^platforms = .*/platforms = [\"$platform\"]/" "$HERE/blender_manifest.toml" > "$SRC/blender_manifest.toml"

PY=${MOCAP_TEST_PYTHON:-$ROOT/.venv/bin/python}
EXT=${BLENDER_EXT_PY:-$("$PY" - <<'PYEOF'
import importlib.util, os, glob
spec = importlib.util.find_spec("bpy")
if spec and spec.submodule_search_locations:
    hits = glob.glob(os.path.join(spec.submodule_search_locations[0], "*", "scripts", "addons_core", "bl_pkg", "cli", "blender_ext.py"))
    print(hits[0] if hits else "")
PYEOF
)}
if [ -z "$EXT" ]; then
    echo "package.sh: Blender's blender_ext.py not found (pip install bpy into .venv or set BLENDER_EXT_PY)" >&2
    exit 1
fi
rm -f "$OUT/mocap_solver.zip"
"$PY" "$EXT" validate "$SRC"
"$PY" "$EXT" build --source-dir "$SRC" --output-filepath "$OUT/mocap_solver.zip"
echo "$OUT/mocap_solver.zip ($platform)"
