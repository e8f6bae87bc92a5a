# SPDX-License-Identifier: BSD-3-Clause
"""Scans and chains for the batch tests, local (`--jobs`) and on dask (``tests/`` is on the path)."""

from pathlib import Path

import numpy as np

from symfilter.plugin import Cloud
from symfilter.plugin.io import save_ply

HULL = '<FilterScript><filter name="Convex Hull"/></FilterScript>'
# pymeshlab's normals with a wide neighbourhood: about a second on SLOW_POINTS points
SLOW = ('<FilterScript><filter name="Compute normals for point sets"><Param type="RichInt" value="100" name="K"/>'
        '<Param type="RichInt" value="10" name="smoothIter"/></filter></FilterScript>')
SLOW_POINTS = 12000


def blob(path: Path, rng: np.random.Generator, n: int = 40) -> Path:
    save_ply(Cloud(rng.normal(size=(n, 3))), path)
    return path


def coincident(path: Path, rng: np.random.Generator) -> Path:
    """4-11 copies of one point: MeshLab's Convex Hull crashes natively (SIGSEGV) on them.

    Exactly collinear points crash it too, but only in a fresh process (it reads freed memory);
    coincident ones crash it every time, also after other hulls in the same worker.
    """
    save_ply(Cloud(np.tile(rng.normal(size=(1, 3)), (int(rng.integers(4, 12)), 1))), path)
    return path


def crashing_scans(folder: Path, count: int, crashes: int, rng: np.random.Generator) -> tuple[Path, set[int]]:
    """``folder/scans`` with ``count`` small scans named scanNNN.ply, and the numbers of the
    ``crashes`` of them (drawn from ``rng``) that the Convex Hull crashes on."""
    scans = folder / "scans"
    scans.mkdir()
    crashing = set(rng.choice(count, crashes, replace=False).tolist())
    for i in range(count):
        (coincident if i in crashing else blob)(scans / f"scan{i:03d}.ply", rng)
    return scans, crashing
