# SPDX-License-Identifier: BSD-3-Clause
"""The MeshLab plugin, built once per session by tools/meshlab-plugin.sh (cached in build/meshlab/)."""

from __future__ import annotations

import fcntl
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from symfilter.plugin.cloud import Document
from symfilter.plugin.io import load_scan
from symfilter.plugin.mlx import read_mlx
from symfilter.plugin.script import run_chain

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "tools" / "meshlab-plugin.sh"


def _build(*args: str) -> None:
    env = {**os.environ, "SYMFILTER_PYTHON": sys.executable}
    lock = ROOT / "build" / "meshlab" / "tests.lock"
    lock.parent.mkdir(parents=True, exist_ok=True)
    # each pytest-xdist worker sets up these session fixtures: one build at a time, so that a second
    # one finds the first's build up to date instead of writing the same files under it
    with lock.open("w") as held:
        fcntl.flock(held, fcntl.LOCK_EX)
        done = subprocess.run(["bash", str(SCRIPT), *args], cwd=ROOT, env=env, capture_output=True, text=True)
    assert done.returncode == 0, f"tools/meshlab-plugin.sh {' '.join(args)} failed:\n{done.stderr[-3000:]}"


def meshlabserver(*args: str, cwd) -> subprocess.CompletedProcess:
    """Debian's meshlabserver under a virtual X server. ``xvfb-run -n N -a`` looks for a free display
    from N on (after ``-a``, ``-n`` would pin N): pytest-xdist workers look from their own N (gw0 99,
    gw1 119, ...), so that two starting at the same moment do not both try the same one."""
    worker = int(os.environ.get("PYTEST_XDIST_WORKER", "gw0").removeprefix("gw") or 0)
    return subprocess.run(["xvfb-run", "-n", str(99 + 20 * worker), "-a", "meshlabserver", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=600)


@pytest.fixture(scope="session")
def plugin_2025() -> Path:
    """The pymeshlab build (MeshLab 2025.07 interface)."""
    _build("build", "--api", "2025")
    return ROOT / "build" / "meshlab" / "b2025" / "libfilter_symfilter.so"


@pytest.fixture(scope="session")
def plugin_2020() -> Path:
    """The Debian MeshLab 2020.09 build, installed where meshlabserver looks (root or sudo)."""
    _build("install", "--api", "2020")
    return Path("/usr/lib/x86_64-linux-gnu/meshlab/plugins/libfilter_symfilter.so")


def in_pymeshlab(plugin: Path, code: str) -> dict:
    """Run ``code`` in a fresh Python with the plugin loaded into ``ms`` (a MeshSet); it sets
    ``out`` (a dict), returned as JSON with what it printed under ``"__output__"``. A subprocess: loading the plugin changes pymeshlab's
    filter list for the rest of the process, which other tests read."""
    prelude = ("import json, sys, numpy as np, pymeshlab\n"
               "from symfilter.plugin.hosts.bridge import load_meshlab_plugin\n"
               f"ms = load_meshlab_plugin(None, {str(plugin)!r})\nout = {{}}\n"
               "def _synthesized(m):\n"
               "    try:\n"
               "        return m.vertex_custom_scalar_attribute_array('synthesized').tolist()\n"
               "    except Exception:  # pymeshlab raises a generic error for a missing attribute\n"
               "        return None\n")
    epilogue = "\nprint('@@' + json.dumps(out))\n"
    done = subprocess.run([sys.executable, "-c", prelude + code + epilogue], cwd=ROOT, capture_output=True,
                          text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-3000:]
    line = next(line for line in reversed(done.stdout.splitlines()) if line.startswith("@@"))
    return {**json.loads(line[2:]), "__output__": done.stdout + done.stderr}


def layers_code() -> str:
    """Code that puts every layer after the first into out['layers']: label, points, whether it is
    current, the ``synthesized`` attribute and the vertex quality."""
    return ("out['layers'] = [{'label': ms.mesh(i).label(), 'points': ms.mesh(i).vertex_matrix().tolist(),"
            " 'current': i == ms.current_mesh_id(), 'synthesized': _synthesized(ms.mesh(i)),"
            " 'quality': ms.mesh(i).vertex_scalar_array().tolist() if ms.mesh(i).has_vertex_scalar() else None}"
            " for i in range(1, ms.mesh_number())]\n")


def engine(scan: Path, steps) -> Document:
    """What `symfilter run` computes for ``scan`` (the same engine, in this process)."""
    doc, _ = run_chain(Document([load_scan(scan)]), list(steps))
    return doc


def chain_steps(path: Path):
    return read_mlx(path).steps


def assert_same_points(actual, expected, rel: float) -> None:
    actual, expected = np.asarray(actual, dtype=np.float64).reshape(-1, 3), np.asarray(expected).reshape(-1, 3)
    assert actual.shape == expected.shape
    scale = float(np.linalg.norm(expected.max(axis=0) - expected.min(axis=0))) if len(expected) else 1.0
    assert np.abs(actual - expected).max(initial=0.0) <= rel * scale
