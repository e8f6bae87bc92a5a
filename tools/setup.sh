#!/usr/bin/env bash
# Set up symfilter on a fresh Debian machine: system library open3d needs, a virtualenv in .venv
# with the exact versions CI uses (requirements-lock.txt: also the extras bench and dask, so CI runs the
# Dask tests against a real scheduler), and symfilter itself (editable).
set -euo pipefail
cd "$(dirname "$0")/.."
# --tests: also what only the tests need (Debian's Chromium: the HTML report is opened in a real browser;
# a C++ tool chain, Qt 5 headers and MeshLab for the MeshLab plugin)
WANT_TESTS=0; [ "${1:-}" = "--tests" ] && WANT_TESTS=1
SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
MISSING=""
ldconfig -p 2>/dev/null | grep -q "libusb-1.0.so.0" || MISSING="libusb-1.0-0"  # open3d 0.20 needs it
if [ "$WANT_TESTS" = 1 ] && ! command -v chromium >/dev/null 2>&1; then MISSING="$MISSING chromium"; fi
# --tests: tests/meshlab_plugin builds the MeshLab plugin (tools/meshlab-plugin.sh) and runs Debian's
# MeshLab 2020.09 (meshlabserver under Xvfb)
if [ "$WANT_TESTS" = 1 ]; then
  for package in cmake g++ qtbase5-dev libqt5opengl5-dev libglew-dev libeigen3-dev meshlab xvfb xauth; do
    dpkg -s "$package" >/dev/null 2>&1 || MISSING="$MISSING $package"
  done
fi
if [ -n "$MISSING" ]; then
  echo "setup: installing$( [ -n "$MISSING" ] && echo " $MISSING") from Debian" >&2
  # shellcheck disable=SC2086
  APT="$SUDO env DEBIAN_FRONTEND=noninteractive apt-get"  # no debconf questions on a fresh machine
  $APT install -y -qq $MISSING >/dev/null 2>&1 || { $APT update -qq >/dev/null && $APT install -y -qq $MISSING >/dev/null; }
fi
PYTHON="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
  "$PYTHON" -m venv .venv
fi
if ! cmp -s requirements-lock.txt .venv/.lock-installed 2>/dev/null; then
  .venv/bin/python -m pip install -q --disable-pip-version-check -r requirements-lock.txt
  cp requirements-lock.txt .venv/.lock-installed
fi
.venv/bin/python -m pip install -q --disable-pip-version-check --no-deps -e .
echo "setup: ok ($(.venv/bin/symfilter --version))" >&2
