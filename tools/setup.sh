#!/usr/bin/env bash
# Set up symfilter on a fresh Debian machine: system library open3d needs, a virtualenv in .venv
# with the exact versions CI uses (requirements-lock.txt), and symfilter itself (editable).
set -euo pipefail
cd "$(dirname "$0")/.."
if ! ldconfig -p 2>/dev/null | grep -q "libusb-1.0.so.0"; then
  echo "setup: installing libusb-1.0-0 (open3d 0.20 needs it)" >&2
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq >/dev/null && $SUDO apt-get install -y -qq libusb-1.0-0 >/dev/null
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
