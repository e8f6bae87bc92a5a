#!/usr/bin/env bash
# Build (and install) symfilter's MeshLab filter plugin, for MeshLab 2025.07 (pymeshlab) and
# Debian's MeshLab 2020.09 (GUI, meshlabserver), from plugin/hosts/meshlab/.
#
#   bash tools/meshlab-plugin.sh [install] [--api 2025|2020|all]
#
# Without `install` it only builds, into build/meshlab/b<API>/libfilter_symfilter.so (cached: a
# rebuild recompiles only what changed, and regenerates the filter table from `symfilter filters
# --json` every time). With `install` it also copies the 2020.09 build into MeshLab's plugin folder
# (/usr/lib/x86_64-linux-gnu/meshlab/plugins, root needed) and the 2025.07 build to
# ${XDG_DATA_HOME:-~/.local/share}/symfilter/meshlab/, where symfilter.plugin.hosts.bridge.
# load_meshlab_plugin() finds it. Build dependencies come from Debian (apt-get); the header
# subsets from $MESHLAB_VENDOR (default: ../shared/vendor), else from `apt-get source meshlab`
# (2020.09) and the MeshLab-2025.07 tag on GitHub (2025.07). The plugin runs
# `$SYMFILTER_PYTHON -m symfilter.plugin.hosts.bridge`; the Python fixed at build time is
# $SYMFILTER_PYTHON, default .venv/bin/python.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
INSTALL=0; API=all
while [ $# -gt 0 ]; do
  case "$1" in
    install) INSTALL=1 ;;
    build) ;;
    --api) API="$2"; shift ;;
    *) echo "usage: $0 [build|install] [--api 2025|2020|all]" >&2; exit 2 ;;
  esac
  shift
done
case "$API" in all) APIS="2025 2020" ;; 2025|2020) APIS="$API" ;; *) echo "--api must be 2025, 2020 or all" >&2; exit 2 ;; esac
SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
PY="${SYMFILTER_PYTHON:-$ROOT/.venv/bin/python}"
PY="$(cd "$(dirname "$PY")" && pwd)/$(basename "$PY")"  # absolute, symlink kept (a venv)
OUT="$ROOT/build/meshlab"
VENDOR="${MESHLAB_VENDOR:-$ROOT/../shared/vendor}"
[ -d "$VENDOR" ] || VENDOR=/work/shared/vendor
mkdir -p "$OUT"

# --- build dependencies from Debian ----------------------------------------------------------
need="cmake g++ qtbase5-dev libqt5opengl5-dev libglew-dev libeigen3-dev"
case " $APIS " in *" 2020 "*) need="$need meshlab xvfb xauth" ;; esac
missing=""
for package in $need; do dpkg -s "$package" >/dev/null 2>&1 || missing="$missing $package"; done
if [ -n "$missing" ]; then
  echo "meshlab-plugin: installing$missing from Debian" >&2
  # shellcheck disable=SC2086
  $SUDO apt-get install -y -qq --no-install-recommends $missing >/dev/null 2>&1 || \
    { $SUDO apt-get update -qq >/dev/null && $SUDO apt-get install -y -qq --no-install-recommends $missing >/dev/null; }
fi

# --- headers ---------------------------------------------------------------------------------
headers() {  # $1 = 2025|2020 -> prints the folder holding ML_VERSION, src/common, vcglib
  local api=$1 tar dir
  if [ "$api" = 2025 ]; then tar="$VENDOR/meshlab-2025.07-headers.tar.xz"; dir="$OUT/h-2025.07"
  else tar="$VENDOR/meshlab-2020.09+dfsg1-2-headers.tar.xz"; dir="$OUT/h-2020.09+dfsg1-2"; fi
  if [ ! -f "$dir/ML_VERSION" ]; then
    rm -rf "$dir"; mkdir -p "$dir"
    if [ -f "$tar" ]; then
      tar -xJf "$tar" -C "$dir"
    elif [ "$api" = 2025 ]; then
      git clone -q --depth 1 --branch MeshLab-2025.07 --recurse-submodules --shallow-submodules \
        https://github.com/cnr-isti-vclab/meshlab "$dir.git" >&2
      cp -r "$dir.git/ML_VERSION" "$dir.git/src" "$dir/"
    else
      (cd "$OUT" && apt-get source -qq meshlab=2020.09+dfsg1-2 >&2)
      cp -r "$OUT"/meshlab-2020.09*/ML_VERSION "$OUT"/meshlab-2020.09*/src "$dir/"
      cp -r "$OUT"/meshlab-2020.09*/vcglib "$dir/" 2>/dev/null || cp -r "$dir/src/vcglib" "$dir/vcglib"
    fi
  fi
  echo "$dir"
}

common_lib() {  # $1 = API -> the libmeshlab-common.so the plugin runs with
  if [ "$1" = 2025 ]; then
    echo "$("$PY" -c 'import os, pymeshlab; print(os.path.dirname(pymeshlab.__file__))')/lib/libmeshlab-common.so"
  else
    echo /usr/lib/x86_64-linux-gnu/meshlab/libmeshlab-common.so
  fi
}

"$PY" -c 'from symfilter.cli import main; main()' filters --json --no-meshlab > "$OUT/catalogue.json.new"
cmp -s "$OUT/catalogue.json.new" "$OUT/catalogue.json" || mv "$OUT/catalogue.json.new" "$OUT/catalogue.json"
rm -f "$OUT/catalogue.json.new"

for api in $APIS; do
  src=$(headers "$api")
  build="$OUT/b$api"
  cmake -S "$ROOT/plugin/hosts/meshlab" -B "$build" -DCMAKE_BUILD_TYPE=Release -DMESHLAB_API="$api" \
    -DMESHLAB_SOURCE="$src" -DMESHLAB_COMMON_LIB="$(common_lib "$api")" \
    -DSYMFILTER_CATALOGUE="$OUT/catalogue.json" -DSYMFILTER_PYTHON="$PY" > "$build.cmake.log" 2>&1 || \
    { cat "$build.cmake.log" >&2; exit 1; }
  cmake --build "$build" -j "$(nproc)" > "$build.make.log" 2>&1 || { grep -E "error|Error" -A3 "$build.make.log" >&2; exit 1; }
  echo "meshlab-plugin: built $build/libfilter_symfilter.so (MeshLab $api)" >&2
done

if [ "$INSTALL" = 1 ]; then
  # -C: an unchanged build is not copied again, under a MeshLab that is starting up and scanning its plugins
  for api in $APIS; do
    if [ "$api" = 2020 ]; then
      $SUDO install -C -m 644 "$OUT/b2020/libfilter_symfilter.so" /usr/lib/x86_64-linux-gnu/meshlab/plugins/
      echo "meshlab-plugin: installed into /usr/lib/x86_64-linux-gnu/meshlab/plugins/ (MeshLab 2020.09)" >&2
    else
      target="${XDG_DATA_HOME:-$HOME/.local/share}/symfilter/meshlab"
      mkdir -p "$target"
      install -C -m 644 "$OUT/b2025/libfilter_symfilter.so" "$target/"
      echo "meshlab-plugin: installed into $target/ (pymeshlab: symfilter.plugin.hosts.bridge.load_meshlab_plugin())" >&2
    fi
  done
fi
