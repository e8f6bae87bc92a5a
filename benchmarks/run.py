# SPDX-License-Identifier: BSD-3-Clause
"""Benchmark: how much of an object do single-view completions recover, against plain baselines?

One command::

    python benchmarks/run.py [--quick] [--chain NAME=path.mlx ...] [--out benchmarks/out] [--jobs 2]

What it does (everything seeded: the same command gives the same tables except seconds/memory):

1. Objects: ``samples/meshes/{box,pyramid,cylinder,house}.ply`` and, when present,
   ``../shared/data/meshes/*`` (YCB in metres, ModelNet airplane and trimesh chair in arbitrary
   units; the chair is y-up and is turned z-up). Every object is rescaled by the scanner's
   ``target_diagonal`` to a bbox diagonal of 2.5, the thesis's scale, so its absolute parameters
   (voxel 0.1, RANSAC 0.015) apply to all of them.
2. Views: full 4 azimuths x 2 elevations, quick 1 view; 320x240 pixels, focal 262.5 px (Kinect field
   of view at half resolution, like ``samples/``), z up, scanner's default distance. Conditions:
   ``clean`` and ``noisy`` (the thesis's tail noise 0.02, i.e. 0.8 % of the diagonal).
3. Ground truth: ``sample_surface(rescaled mesh, 16384)``, ``visible_mask`` from the camera for the
   unseen recall, and the mesh itself (``gt_mesh``) for exact precision distances.
4. Methods, each in its own pool of spawned worker processes: ``input``, ``convex-hull``,
   ``poisson`` (MeshLab screened Poisson through pymeshlab), the chains ``thesis-verbatim``,
   ``thesis``, ``thesis-mesh``, ``symfilter`` (the recommended chain) and every ``--chain NAME=path.mlx``.
5. Writes ``runs.csv``, ``results.md``, ``fscore.png``, ``prisms.csv`` in ``--out``; a full run
   (not ``--quick``) also writes the committed copies ``benchmarks/results.{md,csv}`` and
   ``benchmarks/fscore.png`` (``--no-publish`` to skip, ``--publish`` to force).
6. The thesis's weak spot (time when an object has ~10 planes): regular n-gonal prisms, thesis
   chain, planes / corners / candidates / accepted mirrors and per-stage seconds.

The core (:func:`run_benchmark`) is importable; ``jobs=0`` runs everything in the calling process.
"""

from __future__ import annotations

import argparse
import csv
import datetime as _dt
import io
import os
import platform
import resource
import shutil
import subprocess
import sys
import time
import zlib
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
SHARED_MESHES = REPO.parent / "shared" / "data" / "meshes"

TARGET_DIAGONAL = 2.5
CAMERA = dict(width=320, height=240, focal_px=262.5)
GT_POINTS = 16384
PRED_SAMPLES = 16384
TAIL_NOISE = 0.02
TAUS = (0.01, 0.05, 0.10)
FULL_VIEWS = tuple((az, el) for el in (20.0, 45.0) for az in (35.0, 125.0, 215.0, 305.0))
QUICK_VIEWS = ((35.0, 30.0),)
CONDITIONS = {"clean": dict(noise="none"), "noisy": dict(noise="tail10", tail_noise=TAIL_NOISE)}
PRISM_SIDES = (4, 6, 8, 12, 16, 24)

CLASSES = ("planar", "curved", "complex")
#: object -> class; "planar" = box-like, "curved" = cylindrical / round, "complex" = everything else
OBJECT_CLASS = {
    "box": "planar", "house": "planar", "pyramid": "planar", "003_cracker_box": "planar",
    "cylinder": "curved", "005_tomato_soup_can": "curved", "024_bowl": "curved", "025_mug": "curved",
    "006_mustard_bottle": "curved",
    "022_windex_bottle": "complex", "airplane_0001": "complex", "chair_model": "complex",
}
#: objects whose file is not z-up: rotation applied before scanning
Y_UP = {"chair_model"}
SAMPLE_OBJECTS = ("box", "pyramid", "cylinder", "house")

DEFAULT_CHAINS = {
    "thesis-verbatim": REPO / "samples" / "chains" / "thesis-verbatim.mlx",
    "thesis": REPO / "samples" / "chains" / "thesis.mlx",
    "thesis-mesh": REPO / "samples" / "chains" / "thesis-mesh.mlx",
    "symfilter": REPO / "samples" / "chains" / "symfilter.mlx",
}
BUILTIN_METHODS = ("input", "convex-hull", "poisson")

CSV_FIELDS = ("object", "class", "view", "noise", "method", "fscore", "chamfer_l1_rel", "precision", "recall",
              "unseen_recall", "fscore_5", "fscore_10", "recall_10", "unseen_recall_10", "n_input", "n_pred",
              "mirrors", "n_synthesized", "seconds", "peak_mb", "status")
TIMING_FIELDS = ("seconds", "peak_mb")

PEAK_MEMORY_NOTE = (
    "**Peak MB** is the peak resident set size (`getrusage(RUSAGE_SELF).ru_maxrss`) of the worker process "
    "that ran the method, read right after the method returned (before its evaluation). Each method has its "
    "own pool of spawned workers, so the figure covers one method only, but it is a high-water mark: it "
    "includes the interpreter and the imported libraries (numpy, scipy, open3d, pymeshlab: the baseline "
    "below) and the largest earlier job of the same method in the same worker (and that job's evaluation).")


# ------------------------------------------------------------------------------------------------
# objects, cases
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Obj:
    name: str
    cls: str
    path: str


@dataclass(frozen=True)
class Case:
    id: str
    object: str
    cls: str
    view: str
    azimuth: float
    elevation: float
    noise: str
    path: str  # mesh file
    seed: int


def seed_of(text: str) -> int:
    return zlib.crc32(text.encode()) & 0x7FFFFFFF


def find_objects(names: Sequence[str] | None = None, shared: Path | None = SHARED_MESHES,
                 note: Callable[[str], None] = print) -> list[Obj]:
    """Sample meshes then shared meshes (sorted), optionally restricted to ``names``."""
    objects = [Obj(n, OBJECT_CLASS[n], str(REPO / "samples" / "meshes" / f"{n}.ply")) for n in SAMPLE_OBJECTS]
    if shared is not None:
        if Path(shared).is_dir():
            for path in sorted(Path(shared).iterdir()):
                if path.suffix.lower() in (".ply", ".off", ".obj") and path.stem in OBJECT_CLASS:
                    objects.append(Obj(path.stem, OBJECT_CLASS[path.stem], str(path)))
        else:
            note(f"note: {shared} is absent: benchmarking the {len(objects)} sample meshes only")
    if names is not None:
        objects = [o for o in objects if o.name in set(names)]
    return objects


def load_mesh(obj_name: str, path: str) -> tuple[np.ndarray, np.ndarray]:
    from symfilter.plugin.io import load_scan

    cloud = load_scan(path)
    if cloud.faces is None:
        raise ValueError(f"{path}: no faces")
    vertices = np.asarray(cloud.points, dtype=np.float64)
    if obj_name in Y_UP:  # +90 deg about x: y up -> z up
        vertices = np.column_stack([vertices[:, 0], -vertices[:, 2], vertices[:, 1]])
    return vertices, np.asarray(cloud.faces, dtype=np.int64)


def make_cases(objects: Sequence[Obj], views: Sequence[tuple[float, float]], noises: Sequence[str]) -> list[Case]:
    cases = []
    for obj in objects:
        for az, el in views:
            view = f"az{az:03.0f}_el{el:02.0f}"
            for noise in noises:
                cid = f"{obj.name}__{view}__{noise}"
                cases.append(Case(cid, obj.name, obj.cls, view, az, el, noise, obj.path, seed_of(cid)))
    return cases


def prepare_case(case: Case, cases_dir: str) -> str:
    """Scan one case, sample its ground truth, save everything to ``cases_dir/<id>.npz``."""
    from symfilter.measure import sample_surface, scan_mesh, visible_mask

    vertices, faces = load_mesh(case.object, case.path)
    scan = scan_mesh(vertices, faces, **CAMERA, azimuth_deg=case.azimuth, elevation_deg=case.elevation,
                     target_diagonal=TARGET_DIAGONAL, seed=case.seed, **CONDITIONS[case.noise])
    gt = sample_surface(scan.vertices, scan.faces, n=GT_POINTS, seed=seed_of(case.object))
    visible = visible_mask(gt, scan.vertices, scan.faces, scan.camera_position)
    out = Path(cases_dir) / f"{case.id}.npz"
    np.savez(out, points=scan.points, camera=scan.camera_position, extrinsic=scan.extrinsic,
             intrinsic=scan.intrinsic, gt=gt, visible=visible, vertices=scan.vertices, faces=scan.faces)
    return str(out)


# ------------------------------------------------------------------------------------------------
# methods (run inside the workers)
# ------------------------------------------------------------------------------------------------
_CHAINS: dict[str, Any] = {}
_BASELINE_MB: float | None = None


def _init_worker() -> None:
    """Import everything a method may need, so that the baseline RSS is the same for all methods."""
    global _BASELINE_MB
    import open3d  # noqa: F401
    import pymeshlab  # noqa: F401
    import scipy.spatial  # noqa: F401

    import symfilter.filters  # noqa: F401
    import symfilter.measure  # noqa: F401
    from symfilter.plugin.batch import result_cloud  # noqa: F401
    from symfilter.plugin.mlx import read_mlx  # noqa: F401

    _BASELINE_MB = _rss_mb()


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _scan_cloud(data, name: str):
    from symfilter.plugin.cloud import Cloud

    # a depth camera gives positions only: no normals (the chains recompute them)
    meta = {"camera": {"extrinsic": data["extrinsic"].tolist(), "intrinsic": data["intrinsic"].tolist()}}
    return Cloud(np.asarray(data["points"]), name=name, viewpoint=np.asarray(data["camera"]), meta=meta)


def _sample_result(points: np.ndarray, faces: np.ndarray | None, seed: int) -> np.ndarray:
    """Points of a result: its surface sampled where it has faces, plus the vertices no face uses."""
    from symfilter.measure import sample_surface

    if faces is None or len(faces) == 0:
        return points
    used = np.zeros(len(points), dtype=bool)
    used[np.asarray(faces).ravel()] = True
    return np.vstack([sample_surface(points, faces, n=PRED_SAMPLES, seed=seed), points[~used]])


def method_input(data, case: Case, spec) -> tuple[np.ndarray, dict]:
    return np.asarray(data["points"]), {}


def method_convex_hull(data, case: Case, spec) -> tuple[np.ndarray, dict]:
    from scipy.spatial import ConvexHull

    points = np.asarray(data["points"])
    hull = ConvexHull(points)
    return _sample_result(points[hull.vertices], _reindex(hull.simplices, hull.vertices), case.seed), {}


def _reindex(simplices: np.ndarray, kept: np.ndarray) -> np.ndarray:
    lookup = np.full(int(kept.max()) + 1, -1, dtype=np.int64)
    lookup[kept] = np.arange(len(kept))
    return lookup[simplices]


def method_poisson(data, case: Case, spec) -> tuple[np.ndarray, dict]:
    import pymeshlab

    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=np.asarray(data["points"], dtype=np.float64)))
    ms.compute_normal_for_point_clouds(k=10, flipflag=True, viewpos=np.asarray(data["camera"], dtype=np.float64))
    # threads=1: the filter's default (2) busy-waits; two such workers on 2 cores ran 20-50x slower
    ms.generate_surface_reconstruction_screened_poisson(depth=8, preclean=True, threads=1)
    mesh = ms.current_mesh()
    return _sample_result(np.array(mesh.vertex_matrix()), np.array(mesh.face_matrix()), case.seed), {}


def method_chain(data, case: Case, spec) -> tuple[np.ndarray, dict]:
    from symfilter.plugin.batch import result_cloud
    from symfilter.plugin.cloud import Document
    from symfilter.plugin.mlx import read_mlx
    from symfilter.plugin.script import run_chain

    path = spec[2]
    if path not in _CHAINS:
        _CHAINS[path] = read_mlx(path)
    doc, entries = run_chain(Document([_scan_cloud(data, case.object)]), list(_CHAINS[path].steps))
    result = result_cloud(doc)
    info = {"stages": [(e["filter"], float(e["seconds"])) for e in entries],
            "synthesized": int(result.attrs["synthesized"].sum()),
            "mirrors": sum(len(x.get("accepted", [])) for e in entries if e["filter"] == "mirror-complete"
                           for x in e["explain"])}
    return _sample_result(result.points, result.faces, case.seed), info


METHOD_KINDS = {"input": method_input, "convex-hull": method_convex_hull, "poisson": method_poisson,
                "chain": method_chain}


def evaluate_all(pred: np.ndarray, data) -> dict[str, Any]:
    from symfilter.measure import evaluate

    gt, visible = np.asarray(data["gt"]), np.asarray(data["visible"])
    mesh = (np.asarray(data["vertices"]), np.asarray(data["faces"]))
    out: dict[str, Any] = {}
    for tau in TAUS:
        r = evaluate(pred, gt, tau=tau, gt_visible_mask=visible, gt_mesh=mesh)
        if tau == 0.01:
            out.update(fscore=r["fscore"], chamfer_l1_rel=r["chamfer_l1_rel"], precision=r["precision"],
                       recall=r["recall"], unseen_recall=r["unseen_recall"])
        elif tau == 0.05:
            out["fscore_5"] = r["fscore"]
        else:
            out.update(fscore_10=r["fscore"], recall_10=r["recall"], unseen_recall_10=r["unseen_recall"])
    return out


def run_job(spec: tuple[str, str, str | None], case: Case, case_file: str) -> dict[str, Any]:
    """Run one method on one case and evaluate it; returns a CSV row (plus stages, baseline)."""
    name, kind, _ = spec
    data = dict(np.load(case_file))
    status = "ok"
    start = time.perf_counter()
    try:
        pred, info = METHOD_KINDS[kind](data, case, spec)
    except Exception as error:  # a failing method is a result, not a crash: empty prediction
        pred, info = np.empty((0, 3)), {}
        status = f"error: {type(error).__name__}: {' '.join(str(error).split())[:200]}"
    seconds = time.perf_counter() - start
    peak = _rss_mb()
    row = {"object": case.object, "class": case.cls, "view": case.view, "noise": case.noise, "method": name,
           **evaluate_all(pred, data), "n_input": len(data["points"]), "n_pred": len(pred),
           "mirrors": info.get("mirrors"), "n_synthesized": info.get("synthesized"),
           "seconds": seconds, "peak_mb": peak, "status": status}
    return {"row": row, "stages": info.get("stages", []), "baseline_mb": _BASELINE_MB, "pid": os.getpid()}


# ------------------------------------------------------------------------------------------------
# the prism study (time vs planes)
# ------------------------------------------------------------------------------------------------
def prism(sides: int, radius: float = 0.75, height: float = 1.5) -> tuple[np.ndarray, np.ndarray]:
    """A closed regular ``sides``-gonal prism on z = 0 (outward triangles; n = 4 is axis-aligned)."""
    angle = 2 * np.pi * (np.arange(sides) + 0.5) / sides
    ring = radius * np.column_stack([np.cos(angle), np.sin(angle)])
    k = sides
    vertices = np.vstack([np.column_stack([ring, np.zeros(k)]), np.column_stack([ring, np.full(k, height)]),
                          [[0.0, 0.0, 0.0], [0.0, 0.0, height]]])
    i = np.arange(k)
    j = (i + 1) % k
    bottom, top = 2 * k, 2 * k + 1
    faces = np.vstack([np.column_stack([np.full(k, bottom), j, i]), np.column_stack([np.full(k, top), k + i, k + j]),
                       np.column_stack([i, j, k + j]), np.column_stack([i, k + j, k + i])])
    return vertices, faces


def run_prism(sides: int, chain_path: str) -> dict[str, Any]:
    from symfilter.measure import evaluate, sample_surface, scan_mesh, visible_mask
    from symfilter.plugin.batch import result_cloud
    from symfilter.plugin.cloud import Cloud, Document
    from symfilter.plugin.mlx import read_mlx
    from symfilter.plugin.script import run_chain

    vertices, faces = prism(sides)
    scan = scan_mesh(vertices, faces, **CAMERA, azimuth_deg=35.0, elevation_deg=30.0,
                     target_diagonal=TARGET_DIAGONAL)
    chain = read_mlx(chain_path)
    cloud = Cloud(scan.points, name=f"prism{sides}", viewpoint=scan.camera_position)
    start = time.perf_counter()
    doc, entries = run_chain(Document([cloud]), list(chain.steps))
    seconds = time.perf_counter() - start
    explain = {e["filter"]: (e["explain"][0] if e["explain"] else {}) for e in entries}
    gt = sample_surface(scan.vertices, scan.faces, n=GT_POINTS, seed=seed_of(f"prism{sides}"))
    visible = visible_mask(gt, scan.vertices, scan.faces, scan.camera_position)
    result = result_cloud(doc)
    ev = evaluate(result.points, gt, tau=0.10, gt_visible_mask=visible, gt_mesh=(scan.vertices, scan.faces))
    mirror = explain.get("mirror-complete", {})
    return {
        "sides": sides, "n_input": len(scan.points),
        "planes": len(explain.get("split-planes", {}).get("planes", [])),
        "corners": explain.get("make-corners", {}).get("corners", 0),
        "merged_corners": mirror.get("merged_corners", 0),
        "candidates": len(mirror.get("candidates", [])), "accepted": len(mirror.get("accepted", [])),
        "fscore_10": ev["fscore"], "unseen_recall_10": ev["unseen_recall"],
        "stages": {e["filter"]: float(e["seconds"]) for e in entries}, "seconds": seconds,
    }


# ------------------------------------------------------------------------------------------------
# orchestration
# ------------------------------------------------------------------------------------------------
@dataclass
class Config:
    objects: Sequence[str] | None = None  # None: all
    views: Sequence[tuple[float, float]] = FULL_VIEWS
    noises: Sequence[str] = ("clean", "noisy")
    methods: Sequence[str] | None = None  # None: all (builtin + chains)
    chains: dict[str, str] = field(default_factory=lambda: {k: str(v) for k, v in DEFAULT_CHAINS.items()})
    prism_sides: Sequence[int] = PRISM_SIDES
    jobs: int = 2  # 0: everything in this process
    out: Path = HERE / "out"
    shared: Path | None = SHARED_MESHES


def _pool(jobs: int) -> ProcessPoolExecutor:
    return ProcessPoolExecutor(max_workers=jobs, mp_context=get_context("spawn"), initializer=_init_worker)


def _map(jobs: int, fn, argses: list[tuple], on_done: Callable[[int, Any], None]) -> list[Any]:
    """fn(*args) for every args, in order; ``jobs`` spawned workers (0: here). ``on_done(i, result)``."""
    results: list[Any] = [None] * len(argses)
    if jobs <= 0:
        for i, args in enumerate(argses):
            results[i] = fn(*args)
            on_done(i, results[i])
        return results
    with _pool(jobs) as pool:
        futures = {pool.submit(fn, *args): i for i, args in enumerate(argses)}
        for future in as_completed(futures):
            i = futures[future]
            results[i] = future.result()
            on_done(i, results[i])
    return results


def method_specs(config: Config) -> list[tuple[str, str, str | None]]:
    specs = [(m, m, None) for m in BUILTIN_METHODS] + [(n, "chain", str(p)) for n, p in config.chains.items()]
    if config.methods is not None:
        specs = [s for s in specs if s[0] in set(config.methods)]
    return specs


def run_benchmark(config: Config, log: Callable[[str], None] = print) -> dict[str, Any]:
    """Run every method on every case, and the prism study; returns rows, stages and metadata."""
    if config.jobs > 0:  # single-threaded workers: fair per-method timings, no oversubscription
        for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
            os.environ.setdefault(var, "1")
    if config.jobs <= 0:
        _init_worker()
    t0 = time.perf_counter()
    objects = find_objects(config.objects, config.shared, note=log)
    cases = make_cases(objects, config.views, config.noises)
    specs = method_specs(config)
    cases_dir = Path(config.out) / "cases"
    cases_dir.mkdir(parents=True, exist_ok=True)
    log(f"{len(objects)} objects x {len(config.views)} views x {len(config.noises)} conditions = {len(cases)} cases; "
        f"methods: {', '.join(s[0] for s in specs)}; jobs {config.jobs}")

    start = time.perf_counter()
    files = _map(config.jobs, prepare_case, [(c, str(cases_dir)) for c in cases],
                 lambda i, r: log(f"  scan {i + 1}/{len(cases)} {cases[i].id}") if (i + 1) % 16 == 0 or
                 i + 1 == len(cases) else None)
    log(f"scanned {len(cases)} cases in {time.perf_counter() - start:.1f} s")

    rows: list[dict[str, Any]] = []
    stages: dict[str, list[list[tuple[str, float]]]] = {}
    baselines: dict[str, float] = {}
    method_wall: dict[str, float] = {}
    for spec in specs:
        start = time.perf_counter()
        done = [0]

        def report(i: int, result: dict, spec=spec, done=done) -> None:
            done[0] += 1
            r = result["row"]
            if done[0] % 8 == 0 or done[0] == len(cases) or r["status"] != "ok":
                log(f"  {spec[0]:16s} {done[0]:3d}/{len(cases)} {cases[i].id}: F@1% {r['fscore']:.3f} "
                    f"F@10% {r['fscore_10']:.3f} {r['seconds']:.2f} s {r['status'] if r['status'] != 'ok' else ''}")

        results = _map(config.jobs, run_job, [(spec, c, f) for c, f in zip(cases, files)], report)
        method_wall[spec[0]] = time.perf_counter() - start
        rows += [r["row"] for r in results]
        stages[spec[0]] = [r["stages"] for r in results]
        baselines[spec[0]] = float(np.median([r["baseline_mb"] for r in results if r["baseline_mb"] is not None]
                                             or [np.nan]))
        log(f"{spec[0]}: {len(results)} runs in {method_wall[spec[0]]:.1f} s wall")

    prisms = []
    thesis_path = config.chains.get("thesis")
    if config.prism_sides and thesis_path:
        start = time.perf_counter()
        sides = list(config.prism_sides)
        prisms = _map(min(config.jobs, 1), run_prism, [(n, thesis_path) for n in sides],
                      lambda i, r: log(f"  prism n={r['sides']:2d}: {r['planes']} planes, {r['candidates']} "
                                       f"candidates, {r['accepted']} accepted, {r['seconds']:.2f} s"))
        log(f"prisms: {len(prisms)} in {time.perf_counter() - start:.1f} s")
    return {"rows": rows, "stages": stages, "baselines": baselines, "method_wall": method_wall, "prisms": prisms,
            "cases": cases, "objects": objects, "seconds": time.perf_counter() - t0}


# ------------------------------------------------------------------------------------------------
# reporting
# ------------------------------------------------------------------------------------------------
def _fmt(value: Any, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and np.isnan(value)):
        return "-"
    if isinstance(value, float):
        if np.isinf(value):
            return "inf"
        return f"{value:.{digits}f}"
    return str(value)


DIGITS = {"chamfer_l1_rel": 4, "peak_mb": 0, "seconds": 3}


def _cell(rows: list[dict], key: str, how: str) -> str:
    return _fmt(_stat(rows, key, how), DIGITS.get(key, 3))


def _stat(rows: list[dict], key: str, how: str) -> float:
    values = np.array([r[key] for r in rows if r[key] is not None and r[key] != ""], dtype=float)
    if not len(values):
        return float("nan")
    return float(np.median(values) if how == "median" else np.mean(values))


def _table(header: Sequence[str], body: list[Sequence[Any]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(_fmt(c) if not isinstance(c, str) else c for c in row) + " |" for row in body]
    return "\n".join(lines)


OVERALL_KEYS = (("fscore", "F@1%"), ("chamfer_l1_rel", "CD-L1"), ("precision", "P@1%"), ("recall", "R@1%"),
                ("unseen_recall", "unseen R@1%"), ("fscore_5", "F@5%"), ("fscore_10", "F@10%"),
                ("unseen_recall_10", "unseen R@10%"), ("seconds", "seconds"), ("peak_mb", "peak MB"))
CLASS_KEYS = (("fscore", "F@1%"), ("chamfer_l1_rel", "CD-L1"), ("fscore_5", "F@5%"), ("fscore_10", "F@10%"),
              ("unseen_recall_10", "unseen R@10%"))


def summary_tables(rows: list[dict], methods: Sequence[str]) -> dict[str, str]:
    by = lambda **kw: [r for r in rows if all(r[k] == v for k, v in kw.items())]  # noqa: E731
    tables = {}
    for how in ("median", "mean"):
        body = []
        for m in methods:
            sel = by(method=m)
            fails = sum(r["status"] != "ok" for r in sel)
            body.append([m, str(len(sel)), str(fails)] + [_cell(sel, k, how) for k, _ in OVERALL_KEYS])
        tables[how] = _table(["method", "runs", "failed"] + [label for _, label in OVERALL_KEYS], body)
    body = []
    for m in methods:
        for c in CLASSES:
            sel = by(method=m, **{"class": c})
            if sel:
                mirrored = [r for r in sel if r.get("mirrors") is not None]
                with_mirrors = f"{sum(r['mirrors'] > 0 for r in mirrored)}" if mirrored else "-"
                body.append([m, c, str(len(sel)), with_mirrors] + [_cell(sel, k, "median") for k, _ in CLASS_KEYS]
                            + [_cell(sel, "fscore", "mean"), _cell(sel, "fscore_10", "mean")])
    tables["class"] = _table(["method", "class", "runs", "runs with a mirror"]
                             + [f"median {label}" for _, label in CLASS_KEYS] + ["mean F@1%", "mean F@10%"], body)
    body = []
    for m in methods:
        for noise in ("clean", "noisy"):
            sel = by(method=m, noise=noise)
            if sel:
                body.append([m, noise, str(len(sel))] + [_cell(sel, k, "median") for k, _ in CLASS_KEYS])
    tables["noise"] = _table(["method", "noise", "runs"] + [f"median {label}" for _, label in CLASS_KEYS], body)
    return tables


def head_to_head(rows: list[dict], method: str, reference: str = "input") -> str:
    """Per class: in how many cases ``method`` beats ``reference``, and the median paired difference."""
    index = {(r["object"], r["view"], r["noise"]): r for r in rows if r["method"] == reference}
    body = []
    for c in (*CLASSES, "all"):
        pairs = [(r, index[(r["object"], r["view"], r["noise"])]) for r in rows
                 if r["method"] == method and (c == "all" or r["class"] == c)
                 and (r["object"], r["view"], r["noise"]) in index]
        if not pairs:
            continue
        line = [c, str(len(pairs))]
        for key, better in (("fscore", 1), ("fscore_10", 1), ("unseen_recall_10", 1), ("chamfer_l1_rel", -1)):
            diff = np.array([(a[key] - b[key]) * better for a, b in pairs], dtype=float)
            line += [f"{int((diff > 0).sum())}/{len(diff)}", _fmt(float(np.median(diff)), DIGITS.get(key, 3))]
        body.append(line)
    return _table(["class", "cases", "F@1% wins", "median ΔF@1%", "F@10% wins", "median ΔF@10%",
                   "unseen R@10% wins", "median Δunseen R@10%", "CD-L1 wins", "median ΔCD-L1"], body)


def stage_table(stage_runs: list[list[tuple[str, float]]]) -> str:
    names: list[str] = []
    for run in stage_runs:
        for name, _ in run:
            if name not in names:
                names.append(name)
    body = []
    for name in names:
        values = np.array([s for run in stage_runs for n, s in run if n == name])
        body.append([name, str(len(values)), float(np.median(values)), float(np.mean(values)), float(values.max())])
    totals = np.array([sum(s for _, s in run) for run in stage_runs if run])
    if len(totals):
        body.append(["**total**", str(len(totals)), float(np.median(totals)), float(np.mean(totals)),
                     float(totals.max())])
    return _table(["stage", "runs", "median s", "mean s", "max s"], body)


def prism_table(prisms: list[dict]) -> str:
    if not prisms:
        return "(not run)"
    names = list(prisms[0]["stages"])
    body = [[str(p["sides"]), str(p["n_input"]), str(p["planes"]), str(p["corners"]), str(p["merged_corners"]),
             str(p["candidates"]), str(p["accepted"])] + [p["stages"].get(n, float("nan")) for n in names]
            + [p["seconds"], p["fscore_10"], p["unseen_recall_10"]] for p in prisms]
    return _table(["sides n", "scan points", "planes", "corners", "merged corners", "candidates", "accepted"]
                  + [f"{n} s" for n in names] + ["total s", "F@10%", "unseen R@10%"], body)


def machine_info() -> dict[str, str]:
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPO, capture_output=True, text=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=REPO,
                               capture_output=True, text=True).stdout.strip()
        commit += " (with uncommitted changes)" if dirty else ""
    except OSError:
        commit = "unknown"
    return {"date": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"), "machine": platform.machine(),
            "cpu": cpu, "cores": str(os.cpu_count()), "python": platform.python_version(), "commit": commit or "unknown"}


def write_csv(rows: list[dict], path: Path, timings: bool = True) -> None:
    fields = [f for f in CSV_FIELDS if timings or f not in TIMING_FIELDS]
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=fields, extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    for row in sorted(rows, key=lambda r: (r["method"], r["object"], r["view"], r["noise"])):
        writer.writerow({k: (f"{row[k]:.6g}" if isinstance(row[k], float) else ("" if row[k] is None else row[k]))
                         for k in fields})
    path.write_text(buffer.getvalue())


def write_prisms_csv(prisms: list[dict], path: Path) -> None:
    if not prisms:
        return
    names = list(prisms[0]["stages"])
    lines = [",".join(["sides", "n_input", "planes", "corners", "merged_corners", "candidates", "accepted",
                       *[f"{n}_s" for n in names], "seconds", "fscore_10", "unseen_recall_10"])]
    for p in prisms:
        lines.append(",".join(str(v) if not isinstance(v, float) else f"{v:.6g}" for v in
                              [p["sides"], p["n_input"], p["planes"], p["corners"], p["merged_corners"],
                               p["candidates"], p["accepted"], *[p["stages"].get(n, "") for n in names],
                               p["seconds"], p["fscore_10"], p["unseen_recall_10"]]))
    path.write_text("\n".join(lines) + "\n")


def plot(rows: list[dict], methods: Sequence[str], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4), sharey=True)
    for ax, key, title in ((axes[0], "fscore", "F-score @ 1 % of diagonal"),
                           (axes[1], "fscore_10", "F-score @ 10 % of diagonal")):
        data = [[r[key] for r in rows if r["method"] == m] for m in methods]
        ax.boxplot(data, showmeans=True, meanprops=dict(marker="^", markerfacecolor="k", markeredgecolor="k",
                                                       markersize=4), flierprops=dict(markersize=2))
        ax.set_xticks(range(1, len(methods) + 1), methods, rotation=30, ha="right", fontsize=8)
        ax.set_title(title, fontsize=9)
        ax.grid(axis="y", alpha=0.3)
        ax.set_ylim(0, 1)
    axes[0].set_ylabel("F-score per run (box: quartiles, ^ mean)", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def markdown(result: dict, config: Config, command: str, info: dict[str, str], quick: bool) -> str:
    rows = result["rows"]
    methods = list(dict.fromkeys(r["method"] for r in rows))
    tables = summary_tables(rows, methods)
    objects = result["objects"]
    mapping = "; ".join(f"**{c}**: " + ", ".join(o.name for o in objects if o.cls == c) for c in CLASSES)
    baseline = ", ".join(f"{m} {_fmt(v, 0)}" for m, v in result["baselines"].items())
    walls = ", ".join(f"{m} {v:.0f} s" for m, v in result["method_wall"].items())
    parts = [
        f"# symfilter completion benchmark{' (quick)' if quick else ''}",
        "",
        f"* date: {info['date']}; machine: {info['machine']}, {info['cpu']}, {info['cores']} cores; "
        f"Python {info['python']}",
        f"* command: `{command}`",
        f"* git commit: {info['commit']}",
        f"* total wall time: {result['seconds']:.0f} s (per method: {walls}); {config.jobs} worker(s) per method, "
        "each single-threaded (OMP_NUM_THREADS=1)",
        "",
        "## Setup",
        "",
        f"* {len(objects)} objects, each rescaled to a bbox diagonal of {TARGET_DIAGONAL} (the thesis's scale, so "
        "voxel 0.1 and RANSAC 0.015 apply); classes: " + mapping + ". (planar = box-like, curved = "
        "cylindrical/round, complex = other.) The chair is y-up in its file and is turned z-up.",
        f"* views: {len(config.views)} per object (azimuth, elevation in degrees: "
        + ", ".join(f"({a:g}, {e:g})" for a, e in config.views) + f"), {CAMERA['width']}x{CAMERA['height']} px, "
        f"focal {CAMERA['focal_px']} px (Kinect field of view at half resolution), z up, the scanner's default "
        "distance (bounding sphere fills the view with 10 % margin, 3.3 units).",
        f"* conditions: {', '.join(config.noises)}. noisy = the thesis's tail noise {TAIL_NOISE} (per-axis "
        "Gaussian reaching 0.02 with 10 % chance, 0.8 % of the diagonal): it is the noise the thesis's parameters "
        "were tuned for, whereas the Kinect model reads units as metres and would be meaningless on objects "
        "rescaled to 2.5 units.",
        f"* scans carry positions and the viewpoint only (no normals, like a depth camera); ground truth: "
        f"{GT_POINTS} surface samples (seeded), `visible_mask` from the camera for *unseen* recall, and the mesh "
        "for exact point-to-surface precision. Results with faces (convex hull, Poisson, thesis-mesh) are sampled "
        f"with {PRED_SAMPLES} points.",
        "* methods: `input` = the scan alone; `convex-hull` = scipy ConvexHull of the scan; `poisson` = pymeshlab "
        "`compute_normal_for_point_clouds(k=10, flipflag=True, viewpos=camera)` + "
        "`generate_surface_reconstruction_screened_poisson(depth=8, preclean=True, threads=1)` (same mesh as "
        "the default threads=2, whose busy-waiting pool made two parallel workers 20-50x slower); chains: "
        + ", ".join(f"`{n}` = `{Path(p).relative_to(REPO) if Path(p).is_relative_to(REPO) else p}`"
                    for n, p in config.chains.items() if n in methods) + ".",
        "* metrics (`symfilter.measure.evaluate`): F@τ, precision P, recall R and unseen recall at τ = 1 % of the "
        "diagonal (0.025 units) and, because the thesis chains return a cloud re-voxelized at 0.2 units (8 % of "
        "the diagonal) so that at 1 % they are measured mostly on their sampling density, also at 5 % and 10 %. "
        "CD-L1 = (mean pred→GT + mean GT→pred) / 2 in diagonal units (lower is better).",
        f"* {PEAK_MEMORY_NOTE} Baseline after imports (median per method, MB): {baseline}.",
        "",
        "## Overall, median per method",
        "",
        tables["median"],
        "",
        "## Overall, mean per method",
        "",
        tables["mean"],
        "",
        "## Per method and class (medians, plus means of F)",
        "",
        tables["class"],
        "",
        "## Per method and condition (medians)",
        "",
        tables["noise"],
        "",
    ]
    if "thesis" in methods and "input" in methods:
        parts += ["## thesis vs input, paired by case", "",
                  "Wins = cases where `thesis` is better than `input` (higher F / unseen recall, lower CD); Δ = "
                  "thesis − input (for CD: input − thesis, so positive is better for thesis).", "",
                  head_to_head(rows, "thesis"), ""]
    if "thesis" in result["stages"]:
        parts += ["## Per-stage seconds of the thesis chain (all cases)", "", stage_table(result["stages"]["thesis"]),
                  ""]
    if result["prisms"]:
        parts += ["## Time vs planes: regular n-gonal prisms, thesis chain", "",
                  f"Closed prisms (circumradius 0.75, height 1.5, rescaled to diagonal {TARGET_DIAGONAL}), one clean "
                  "view at azimuth 35°, elevation 30°, run in one worker. planes = found by split-planes (max 20); "
                  "corners = made by make-corners; candidates = symmetry planes proposed and scored by "
                  "mirror-complete; accepted = mirrors kept.", "", prism_table(result["prisms"]), ""]
    parts += ["## Files", "", "`results.csv`: one row per run (object, class, view, noise, method, F@1%, CD-L1, "
              "P, R, unseen R at 1 %, F@5%, F@10%, R and unseen R at 10 %, points in/out, accepted mirrors and "
              "synthesized points for chains, seconds, peak MB, status). "
              "`fscore.png`: F-score per method.", ""]
    return "\n".join(parts)


def write_outputs(result: dict, config: Config, command: str, quick: bool, publish: bool,
                  log: Callable[[str], None] = print) -> Path:
    out = Path(config.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = result["rows"]
    methods = list(dict.fromkeys(r["method"] for r in rows))
    info = machine_info()
    write_csv(rows, out / "runs.csv")
    write_prisms_csv(result["prisms"], out / "prisms.csv")
    (out / "results.md").write_text(markdown(result, config, command, info, quick))
    plot(rows, methods, out / "fscore.png")
    log(f"wrote {out / 'results.md'}, {out / 'runs.csv'}, {out / 'prisms.csv'}, {out / 'fscore.png'}")
    if publish:
        shutil.copyfile(out / "results.md", HERE / "results.md")
        shutil.copyfile(out / "runs.csv", HERE / "results.csv")
        shutil.copyfile(out / "fscore.png", HERE / "fscore.png")
        log(f"published {HERE / 'results.md'}, {HERE / 'results.csv'}, {HERE / 'fscore.png'}")
    return out / "results.md"


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="1 view per object (and the prisms); < 2 minutes")
    parser.add_argument("--chain", action="append", default=[], metavar="NAME=path.mlx",
                        help="benchmark another filter script too (repeatable)")
    parser.add_argument("--out", type=Path, default=HERE / "out", help="output folder (default benchmarks/out)")
    parser.add_argument("--jobs", type=int, default=2, help="worker processes per method (0: run in this process)")
    parser.add_argument("--objects", nargs="+", help="only these objects (names without extension)")
    parser.add_argument("--methods", nargs="+", help="only these methods")
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--publish", dest="publish", action="store_true", default=None,
                       help="also write benchmarks/results.{md,csv} and fscore.png (default for full runs)")
    group.add_argument("--no-publish", dest="publish", action="store_false")
    args = parser.parse_args(argv)

    chains = {k: str(v) for k, v in DEFAULT_CHAINS.items()}
    from symfilter.plugin.mlx import read_mlx

    for item in args.chain:
        name, sep, path = item.partition("=")
        if not sep or not name or not path:
            parser.error(f"--chain wants NAME=path.mlx: {item!r}")
        if name in BUILTIN_METHODS:
            parser.error(f"--chain {name}: that name is a built-in method")
        read_mlx(path)  # fail now, not in every worker
        chains[name] = str(Path(path).resolve())
    config = Config(objects=args.objects, views=QUICK_VIEWS if args.quick else FULL_VIEWS, methods=args.methods,
                    chains=chains, jobs=args.jobs, out=args.out)
    publish = (not args.quick) if args.publish is None else args.publish
    command = "python benchmarks/run.py" + ("" if not argv else " " + " ".join(argv))
    start = time.perf_counter()
    result = run_benchmark(config)
    write_outputs(result, config, command, args.quick, publish)
    print(f"done in {time.perf_counter() - start:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
