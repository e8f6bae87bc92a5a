# SPDX-License-Identifier: BSD-3-Clause
"""The methods compared: plain baselines, a reference symmetry baseline and filter chains (``.mlx``).

A method receives a :class:`MethodInput` (the scan in the camera frame, viewpoint at the origin)
and returns a :class:`Prediction`. Only the built-in baselines (``input``, ``convex-hull``,
``poisson``, ``bohg-grid``) and ``thesis`` read the per-point labels, as an oracle segmentation;
the real chains get the whole scan, table included, and must find the object themselves.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .cases import CAMERA, REPO, Case

CHAINS = REPO / "samples" / "chains"
PRED_SAMPLES = 16384
POISSON_DEPTH = 8
THESIS_DIAGONAL = 2.5

BOHG_ANGLE_STEP_DEG = 5.0
BOHG_OFFSET_STEP = 0.01
BOHG_SAMPLES = 500
BOHG_TOLERANCE = 0.01
BOHG_CELL_PX = 2

#: the chain step the ``oracle-chain`` methods replace by the scanner's labels
SEPARATE = "separate"
BUILTIN = ("input", "convex-hull", "poisson", "thesis", "bohg-grid")
DEFAULT_METHODS = ("input", "convex-hull", "poisson", "thesis", "bohg-grid", "symfilter")


@dataclass(frozen=True)
class Method:
    """A named method; ``chains`` = (chain for scans without a table, chain for scans with one)."""

    name: str
    kind: str
    chains: tuple[str, str] | None = None


@dataclass(frozen=True, eq=False)
class MethodInput:
    """What a method gets for one case.

    Attributes
    ----------
    points : (n, 3) float — the scan in the camera frame, table points included on table cases
    labels : (n,) int32 — 0 object, -1 table: an oracle, for the built-in baselines only
    viewpoint : (3,) float — the camera, (0, 0, 0)
    case : Case
    table_plane : (4,) float or None — the scanner's table ``[a, b, c, d]`` on table cases (an oracle,
        for ``oracle-chain``; see :func:`~benchmarks.cases.table_plane`)
    """

    points: np.ndarray
    labels: np.ndarray
    viewpoint: np.ndarray
    case: Case
    table_plane: np.ndarray | None = None

    @property
    def object_points(self) -> np.ndarray:
        """(k, 3) float: the object's points by the oracle segmentation."""
        return self.points[self.labels == 0]


@dataclass
class Prediction:
    """A method's output: ``points`` (m, 3) float in the camera frame, and what a chain reported."""

    points: np.ndarray
    mirrors: int | None = None
    synthesized: int | None = None
    stages: list[tuple[str, float]] = field(default_factory=list)


def default_methods() -> tuple[dict[str, Method], list[str]]:
    """The default methods by name, and notes on what stood in for a missing chain file."""
    notes = []
    table_chain = CHAINS / "symfilter-table.mlx"
    if not table_chain.is_file():
        table_chain = CHAINS / "scene.mlx"
        notes.append("`samples/chains/symfilter-table.mlx` does not exist yet: `symfilter` runs "
                     "`samples/chains/scene.mlx` on the table cases")
    methods = {name: Method(name, name) for name in BUILTIN}
    methods["thesis"] = Method("thesis", "thesis", (str(CHAINS / "thesis.mlx"),) * 2)
    methods["symfilter"] = Method("symfilter", "chain", (str(CHAINS / "symfilter.mlx"), str(table_chain)))
    return methods, notes


def chain_method(spec: str) -> Method:
    """``NAME=path.mlx`` (one chain for every case) or ``NAME=alone.mlx,table.mlx``.

    Raises
    ------
    ValueError
        For a malformed spec, a built-in name, or a chain that does not parse.
    """
    from symfilter.plugin.mlx import read_mlx

    name, sep, paths = spec.partition("=")
    files = [p for p in paths.split(",") if p]
    if not sep or not name or len(files) not in (1, 2) or len(paths.split(",")) != len(files):
        raise ValueError(f"--chain wants NAME=path.mlx or NAME=alone.mlx,table.mlx: {spec!r}")
    if name in DEFAULT_METHODS:
        raise ValueError(f"--chain {name}: that name is a default method")
    resolved = tuple(str(Path(f).resolve()) for f in files)
    for path in resolved:
        read_mlx(path)
    return Method(name, "chain", (resolved[0], resolved[-1]))


def oracle_chain_method(spec: str) -> Method:
    """``NAME=table.mlx`` or ``NAME=alone.mlx,table.mlx`` as :func:`chain_method`, but on table cases the
    table chain's steps after its ``separate`` (its first step) run on the scanner's object points, with
    the scanner's table plane as the support: what the completion gives when the separation is perfect.

    Raises
    ------
    ValueError
        As :func:`chain_method`, and when the table chain does not start with ``separate``.
    """
    from symfilter.plugin.mlx import read_mlx

    method = chain_method(spec)
    names = [step.name for step in read_mlx(method.chains[1]).steps]
    if SEPARATE not in names:
        raise ValueError(f"--oracle-chain {method.name}: {method.chains[1]} has no {SEPARATE} step to stand in for")
    if names[0] != SEPARATE:
        raise ValueError(f"--oracle-chain {method.name}: {method.chains[1]} has steps before {SEPARATE}, which "
                         "the scanner's labels cannot stand in for")
    return Method(method.name, "oracle-chain", method.chains)


def run_method(method: Method, data: MethodInput) -> Prediction:
    """Run one method on one case."""
    return KINDS[method.kind](method, data)


def method_input(method: Method, data: MethodInput) -> Prediction:
    return Prediction(data.object_points)


def method_convex_hull(method: Method, data: MethodInput) -> Prediction:
    from scipy.spatial import ConvexHull

    points = data.object_points
    hull = ConvexHull(points)
    lookup = np.full(len(points), -1, dtype=np.int64)
    lookup[hull.vertices] = np.arange(len(hull.vertices))
    return Prediction(surface_points(points[hull.vertices], lookup[hull.simplices], data.case.seed))


def method_poisson(method: Method, data: MethodInput) -> Prediction:
    import pymeshlab

    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=np.asarray(data.object_points, dtype=np.float64)))
    ms.compute_normal_for_point_clouds(k=10, flipflag=True, viewpos=np.asarray(data.viewpoint, dtype=np.float64))
    # threads=1: the filter's default (2) busy-waits; two such workers on 2 cores ran 20-50x slower
    ms.generate_surface_reconstruction_screened_poisson(depth=POISSON_DEPTH, preclean=True, threads=1)
    mesh = ms.current_mesh()
    return Prediction(surface_points(np.array(mesh.vertex_matrix()), np.array(mesh.face_matrix()), data.case.seed))


def method_chain(method: Method, data: MethodInput) -> Prediction:
    chain = method.chains[1 if data.case.table else 0]
    return _chain(chain, data.points, data.case)


def method_oracle_chain(method: Method, data: MethodInput) -> Prediction:
    """The alone chain on cases without a table; on table cases the table chain's steps after ``separate``
    on the object's points, with the scanner's table plane as ``meta["support_plane"]``."""
    if not data.case.table:
        return _chain(method.chains[0], data.points, data.case)
    if data.table_plane is None:
        raise ValueError("oracle-chain needs the scanner's table plane (MethodInput.table_plane)")
    return _chain(method.chains[1], data.object_points, data.case, after=SEPARATE,
                  meta={"support_plane": np.asarray(data.table_plane, dtype=np.float64).tolist()})


def method_thesis(method: Method, data: MethodInput) -> Prediction:
    """The thesis chain at its own scale: the object's points scaled about the camera to a 2.5 diagonal.

    Scaling about the origin keeps the camera where it is and every projection unchanged, so
    the chain's absolute lengths (voxel 0.1, RANSAC 0.015) mean what they meant in the thesis.
    """
    points = data.object_points
    diagonal = float(np.linalg.norm(np.ptp(points, axis=0))) if len(points) else 0.0
    if not diagonal > 0:
        raise ValueError(f"cannot scale {len(points)} object points with bbox diagonal {diagonal}")
    scale = THESIS_DIAGONAL / diagonal
    return _chain(method.chains[0], points * scale, data.case, unscale=1.0 / scale)


def method_bohg_grid(method: Method, data: MethodInput) -> Prediction:
    table = data.points[data.labels == -1]
    up = support_normal(table) if len(table) >= 3 else np.array([0.0, -1.0, 0.0])
    points, kept = bohg_grid(data.object_points, data.points, up, seed=data.case.seed)
    return Prediction(points, mirrors=int(kept > 0), synthesized=kept)


KINDS: dict[str, Callable[[Method, MethodInput], Prediction]] = {
    "input": method_input, "convex-hull": method_convex_hull, "poisson": method_poisson, "thesis": method_thesis,
    "bohg-grid": method_bohg_grid, "chain": method_chain, "oracle-chain": method_oracle_chain}


# --- chains ------------------------------------------------------------------------------------
_ENGINES: dict[tuple[str, str | None], Any] = {}


def kinect_intrinsic() -> np.ndarray:
    """(3, 3) float pinhole matrix of the benchmark's camera."""
    f, w, h = CAMERA["focal_px"], CAMERA["width"], CAMERA["height"]
    return np.array([[f, 0.0, w / 2], [0.0, f, h / 2], [0.0, 0.0, 1.0]])


def _chain(path: str, points: np.ndarray, case: Case, unscale: float = 1.0, after: str | None = None,
           meta: dict | None = None) -> Prediction:
    """Run the chain at ``path`` on ``points`` (only its steps after the first ``after`` step when given),
    with the camera's ``meta`` and any given."""
    from dataclasses import replace

    from symfilter.plugin.cloud import Cloud
    from symfilter.plugin.engine import Engine
    from symfilter.plugin.mlx import read_mlx

    key = (path, after)
    if key not in _ENGINES:
        chain = read_mlx(path)
        if after is not None:
            first = [step.name for step in chain.steps].index(after)
            chain = replace(chain, steps=chain.steps[first + 1:])
        _ENGINES[key] = Engine(chain)
    meta = {"camera": {"extrinsic": np.eye(4).tolist(), "intrinsic": kinect_intrinsic().tolist()}, **(meta or {})}
    run = _ENGINES[key].run(Cloud(points, name=case.object, viewpoint=np.zeros(3), meta=meta))
    result, entries = run.result(), run.reports
    keep = result.attrs["object"] >= 0 if "object" in result.attrs else np.ones(len(result), dtype=bool)
    faces = None
    if result.faces is not None and len(result.faces):
        lookup = np.cumsum(keep) - 1
        faces = lookup[result.faces[keep[result.faces].all(axis=1)]]
    kept = result.points[keep] * unscale
    synthesized = int(result.attrs["synthesized"][keep].sum()) if "synthesized" in result.attrs else None
    mirrors = sum(len(x["accepted"]) for e in entries for x in e["explain"] if isinstance(x.get("accepted"), list))
    stages = [(f"{e['index']}. {e['filter']}", float(e["seconds"])) for e in entries]
    return Prediction(surface_points(kept, faces, case.seed), mirrors, synthesized, stages)


def surface_points(points: np.ndarray, faces: np.ndarray | None, seed: int) -> np.ndarray:
    """(m, 3) float: a result's surface sampled where it has faces, plus the vertices no face uses."""
    from symfilter.measure import sample_surface

    if faces is None or len(faces) == 0:
        return points
    used = np.zeros(len(points), dtype=bool)
    used[np.asarray(faces).ravel()] = True
    return np.vstack([sample_surface(points, faces, n=PRED_SAMPLES, seed=seed), points[~used]])


# --- Bohg et al. 2011 --------------------------------------------------------------------------
def support_normal(points: np.ndarray) -> np.ndarray:
    """(3,) unit normal of the least-squares plane through ``points`` (k, 3), facing the origin."""
    centroid = points.mean(axis=0)
    normal = np.linalg.svd(points - centroid, full_matrices=False)[2][-1]
    return normal if normal @ centroid < 0 else -normal


class DepthImage:
    """The observed scan as a depth image of the benchmark camera, ``cell`` pixels per cell.

    Parameters
    ----------
    scan : (s, 3) float
        Observed points in the camera frame.
    cell : int
        Cell side in camera pixels (1: the full 640x480 image).
    """

    def __init__(self, scan: np.ndarray, cell: int = 1):
        self.focal = CAMERA["focal_px"] / cell
        self.width, self.height = CAMERA["width"] // cell, CAMERA["height"] // cell
        index, inside = self.index(scan[:, 0], scan[:, 1], scan[:, 2])
        self.depth = np.full(self.width * self.height, np.inf)
        np.minimum.at(self.depth, index[inside], scan[inside, 2])

    def index(self, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Flat cell index and whether the point is in the image, for camera-frame coordinates of any shape."""
        front = z > 1e-9
        scale = self.focal / np.where(front, z, 1.0)
        u = np.floor(x * scale + self.width / 2)
        v = np.floor(y * scale + self.height / 2)
        inside = front & (u >= 0) & (u < self.width) & (v >= 0) & (v < self.height)
        return np.where(inside, v * self.width + u, 0).astype(np.int64), inside

    def classify(self, x: np.ndarray, y: np.ndarray, z: np.ndarray,
                 tolerance: float) -> tuple[np.ndarray, np.ndarray]:
        """Violations and support (bool, the shape of ``x``) of camera-frame points against what was seen.

        A point in the image is a violation when its cell saw nothing (off the silhouette) or saw
        a surface more than ``tolerance`` behind it (the point would have hidden it); it is
        support within ``tolerance`` of the observed depth. Points behind the observed surface
        or outside the image are neither.
        """
        index, inside = self.index(x, y, z)
        observed = self.depth[index]
        seen = np.isfinite(observed)
        violation = inside & (~seen | (z < observed - tolerance))
        support = inside & seen & (np.abs(z - observed) <= tolerance)
        return violation, support


def bohg_grid(points: np.ndarray, scan: np.ndarray, up: np.ndarray, *, seed: int = 0,
              angle_step_deg: float = BOHG_ANGLE_STEP_DEG, offset_step: float = BOHG_OFFSET_STEP,
              samples: int = BOHG_SAMPLES, tolerance: float = BOHG_TOLERANCE,
              cell: int = BOHG_CELL_PX) -> tuple[np.ndarray, int]:
    """Complete an object by the best mirror plane perpendicular to its support (grid search).

    Parameters
    ----------
    points : (n, 3) float
        The object's points in the camera frame.
    scan : (s, 3) float
        Everything the camera saw (object and table), camera frame.
    up : (3,) float
        The support plane's unit normal; candidate planes contain it.
    seed : int
        Seed of the subsample scored per candidate.
    angle_step_deg, offset_step, samples, tolerance, cell
        Normal directions every ``angle_step_deg`` over [0, 180); offsets every ``offset_step``
        bbox diagonals across the object's extent along each normal; ``samples`` points
        mirrored per candidate; depth tolerance in bbox diagonals; depth-image cell in pixels.

    Returns
    -------
    (m, 3) float, int
        The object's points followed by their mirror images that violate nothing, and how many
        mirror images were kept.

    Notes
    -----
    Bohg, Johnson-Roberson, León, Felip, Gratal, Bergström, Kragic, Morales, "Mind the Gap --
    Robotic Grasping under Incomplete Observation", ICRA 2011, section III: the plane is searched
    perpendicular to the table, and each candidate is scored by the visibility of its mirrored
    points. Here a mirrored point is a violation when the camera saw empty space (off the
    silhouette) or a surface behind it; the plane with the fewest violations wins, the most
    points on the observed surface breaking ties.
    """
    points = np.asarray(points, dtype=np.float64)
    if len(points) < 3:
        raise ValueError(f"need at least 3 object points: {len(points)}")
    diagonal = float(np.linalg.norm(np.ptp(points, axis=0)))
    if not diagonal > 0:
        raise ValueError("object points have no extent")
    up = np.asarray(up, dtype=np.float64) / np.linalg.norm(up)
    helper = np.eye(3)[np.argmin(np.abs(up))]
    e1 = np.cross(up, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(up, e1)
    image = DepthImage(np.asarray(scan, dtype=np.float64), cell)
    rng = np.random.default_rng(seed)
    subset = points[np.sort(rng.choice(len(points), size=min(samples, len(points)), replace=False))]
    step, tol = offset_step * diagonal, tolerance * diagonal

    best_key, best_plane = (np.inf, np.inf), None
    for angle in np.radians(np.arange(0.0, 180.0, angle_step_deg)):
        normal = np.cos(angle) * e1 + np.sin(angle) * e2
        along = points @ normal
        offsets = np.arange(along.min(), along.max() + step / 2, step)
        through_origin = subset - (2 * (subset @ normal))[:, None] * normal
        x, y, z = (through_origin[None, :, i] + 2 * normal[i] * offsets[:, None] for i in range(3))
        violation, support = image.classify(x, y, z, tol)
        violations, supports = violation.sum(axis=1), support.sum(axis=1)
        pick = np.lexsort((-supports, violations))[0]
        key = (int(violations[pick]), -int(supports[pick]))
        if key < best_key:
            best_key, best_plane = key, (normal, float(offsets[pick]))
    normal, offset = best_plane
    mirrored = points - (2 * (points @ normal - offset))[:, None] * normal
    violation, _ = image.classify(*mirrored.T, tol)
    kept = mirrored[~violation]
    return np.vstack([points, kept]), len(kept)
