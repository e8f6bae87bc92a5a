# SPDX-License-Identifier: BSD-3-Clause
"""Running the benchmark: prepare the cases, run every method on every case, evaluate each run.

Each method runs in its own set of spawned, single-threaded worker processes (``jobs=0``: in
this process), so its seconds and peak memory are its own. A method that fails on a case, or
whose worker dies, gives a row with an empty prediction and the reason in ``status``; the run
goes on.
"""

from __future__ import annotations

import os
import resource
import time
from collections import deque
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from .cases import (DEFAULT_CONDITIONS, HERE, SHARED_MESHES, VIEWS, Case, Obj, find_objects, make_cases,
                    prepare_case, table_plane)
from .methods import Method, MethodInput, Prediction, default_methods, run_method

TAU = 0.01
QUICK_VIEWS = (0, 1)
THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS")
TIMING_KEYS = ("seconds", "peak_mb", "stages")

ROW_KEYS = ("case", "object", "class", "half", "view", "table", "condition", "azimuth", "elevation", "distance",
            "method", "status", "fscore", "chamfer_l1_rel", "precision", "recall", "unseen_recall", "n_scan",
            "n_input", "n_pred", "ratio", "cropped", "mirrors", "synthesized", "seconds", "peak_mb", "stages")


@dataclass
class Config:
    """What to run. ``views`` None: all four (quick: views 0 and 1); ``half``: tuning, reporting or both
    (None: both; tuning when quick)."""

    objects: Sequence[str] | None = None
    half: str | None = None
    quick: bool = False
    views: Sequence[int] | None = None
    conditions: Sequence[str] = DEFAULT_CONDITIONS
    methods: Sequence[str] | None = None
    chains: Sequence[Method] = ()
    jobs: int = 2
    twins: bool = False
    out: Path = HERE / "out"
    shared: Path | None = SHARED_MESHES

    def resolved_half(self) -> str:
        return self.half or ("tuning" if self.quick else "both")

    def resolved_views(self) -> tuple[int, ...]:
        if self.views is not None:
            return tuple(self.views)
        return QUICK_VIEWS if self.quick else tuple(range(VIEWS))


@dataclass
class Result:
    """Rows (see :data:`ROW_KEYS`) and what the report says about how they were made."""

    config: Config
    rows: list[dict[str, Any]]
    methods: list[Method]
    objects: list[Obj]
    skipped: list[str]
    cases: list[Case]
    notes: list[str]
    method_wall: dict[str, float]
    baseline_mb: dict[str, float]
    prepare_seconds: float
    seconds: float


def select_methods(config: Config) -> tuple[list[Method], list[str]]:
    """The methods to run, in order (defaults or ``config.methods``, then every ``--chain`` one), and notes.

    Raises
    ------
    ValueError
        For an unknown method name.
    """
    methods, notes = default_methods()
    for extra in config.chains:
        methods[extra.name] = extra
    if config.methods is None:
        return list(methods.values()), notes
    unknown = [m for m in config.methods if m not in methods]
    if unknown:
        raise ValueError(f"unknown methods {unknown}; known: {' '.join(methods)}")
    chosen = [methods[m] for m in dict.fromkeys([*config.methods, *(c.name for c in config.chains)])]
    if not any(m.name == "symfilter" for m in chosen):
        notes = []
    return chosen, notes


# --- inside the workers ----------------------------------------------------------------------
_BASELINE_MB: float | None = None


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def init_worker() -> None:
    """Import everything a method may need, so every method starts from the same memory baseline."""
    global _BASELINE_MB
    import open3d  # noqa: F401
    import pymeshlab  # noqa: F401
    import scipy.spatial  # noqa: F401

    import symfilter.filters  # noqa: F401
    import symfilter.measure  # noqa: F401
    from symfilter.plugin.engine import Engine  # noqa: F401
    from symfilter.plugin.mlx import read_mlx  # noqa: F401

    _BASELINE_MB = _rss_mb()


def _one_line(error: BaseException) -> str:
    return f"error: {type(error).__name__}: {' '.join(str(error).split())[:200]}"


def _load(facts: dict[str, Any]) -> dict[str, np.ndarray]:
    with np.load(facts["file"]) as stored:
        return {k: stored[k] for k in ("points", "labels", "vertices", "faces", "gt", "visible", "extrinsic")}


def run_job(method: Method, case: Case, facts: dict[str, Any]) -> dict[str, Any]:
    """Run ``method`` on one prepared case and evaluate it: one row (see :data:`ROW_KEYS`)."""
    data = _load(facts)
    status = "ok"
    start = time.perf_counter()
    try:
        plane = table_plane(data["vertices"], data["extrinsic"]) if case.table else None
        prediction = run_method(method, MethodInput(data["points"], data["labels"], np.zeros(3), case, plane))
        points = np.asarray(prediction.points, dtype=np.float64).reshape(-1, 3)
        if not np.isfinite(points).all():
            raise ValueError("the prediction has non-finite points")
    except Exception as error:  # a failing method is a result: empty prediction, reason kept
        prediction, points, status = Prediction(np.empty((0, 3))), np.empty((0, 3)), _one_line(error)
    seconds = time.perf_counter() - start
    return _row(method, case, facts, data, prediction, points, status, seconds, _rss_mb())


def crashed_job(method: Method, case: Case, facts: dict[str, Any], error: BaseException) -> dict[str, Any]:
    """The row of a run whose worker process died (an empty prediction, evaluated here)."""
    status = f"error: the worker process died ({type(error).__name__})"
    return _row(method, case, facts, _load(facts), Prediction(np.empty((0, 3))), np.empty((0, 3)), status,
                float("nan"), float("nan"))


def _row(method: Method, case: Case, facts: dict[str, Any], data: dict[str, np.ndarray], prediction: Prediction,
         points: np.ndarray, status: str, seconds: float, peak: float) -> dict[str, Any]:
    from symfilter.measure import evaluate

    metrics = evaluate(points, data["gt"], tau=TAU, gt_visible_mask=data["visible"],
                       gt_mesh=(data["vertices"], data["faces"]))
    n_input = int(facts["n_input"])
    return {
        "case": case.id, "object": case.object, "class": case.cls, "half": case.half, "view": case.view,
        "table": case.table, "condition": case.condition, "azimuth": case.azimuth, "elevation": case.elevation,
        "distance": case.distance, "method": method.name, "status": status,
        **{k: metrics[k] for k in ("fscore", "chamfer_l1_rel", "precision", "recall", "unseen_recall")},
        "n_scan": int(facts["n_scan"]), "n_input": n_input, "n_pred": len(points),
        "ratio": len(points) / n_input if n_input else float("nan"), "cropped": bool(facts["cropped"]),
        "mirrors": prediction.mirrors, "synthesized": prediction.synthesized, "seconds": seconds,
        "peak_mb": peak, "stages": list(prediction.stages), "baseline_mb": _BASELINE_MB,
    }


# --- orchestration ---------------------------------------------------------------------------
def _worker() -> ProcessPoolExecutor:
    # open3d and pymeshlab are not fork-safe; spawned workers also pick up the thread limits
    return ProcessPoolExecutor(max_workers=1, mp_context=get_context("spawn"), initializer=init_worker)


def parallel_map(jobs: int, fn: Callable, argses: Sequence[tuple], on_done: Callable[[int, Any], None],
                 order: Sequence[int] | None = None,
                 on_crash: Callable[[int, BaseException], Any] | None = None) -> list[Any]:
    """``fn(*args)`` for every args, results in input order; ``jobs`` spawned workers (0: here).

    Each worker is its own one-process executor holding one job at a time, so a worker that dies
    names its job: ``on_crash(i, error)`` gives that job's result and a fresh worker takes over
    (without ``on_crash`` the error is raised). ``order`` is the submission order (longest first
    balances the workers); ``on_done(i, result)`` is called as each job finishes.
    """
    queue = deque(range(len(argses)) if order is None else order)
    results: list[Any] = [None] * len(argses)
    if jobs <= 0:
        for i in queue:
            results[i] = fn(*argses[i])
            on_done(i, results[i])
        return results
    running: dict[Future, tuple[int, ProcessPoolExecutor]] = {}
    workers = [_worker() for _ in range(min(jobs, len(queue)))]
    try:
        for worker in workers:
            i = queue.popleft()
            running[worker.submit(fn, *argses[i])] = (i, worker)
        while running:
            finished, _ = wait(running, return_when=FIRST_COMPLETED)
            for future in finished:
                i, worker = running.pop(future)
                try:
                    results[i] = future.result()
                except BrokenProcessPool as error:
                    if on_crash is None:
                        raise
                    results[i] = on_crash(i, error)
                    worker.shutdown(wait=False)
                    worker = _worker()
                    workers.append(worker)
                on_done(i, results[i])
                if queue:
                    j = queue.popleft()
                    running[worker.submit(fn, *argses[j])] = (j, worker)
    finally:
        for worker in workers:
            worker.shutdown(wait=True, cancel_futures=True)
    return results


def run_benchmark(config: Config, log: Callable[[str], None] = print) -> Result:
    """Prepare the cases of ``config`` and run every method on each; rows in (method, case) order."""
    if config.jobs > 0:
        os.environ.update({name: "1" for name in THREAD_VARIABLES})
    else:
        init_worker()
    t0 = time.perf_counter()
    methods, notes = select_methods(config)
    objects, skipped = find_objects(config.objects, config.resolved_half(), config.shared, note=log)
    cases = make_cases(objects, config.resolved_views(), config.conditions, config.twins)
    if not cases:
        raise ValueError(f"no cases to run: half {config.resolved_half()}, objects {config.objects or 'all'}, "
                         f"skipped {skipped or 'none'}")
    cases_dir = Path(config.out) / "cases"
    cases_dir.mkdir(parents=True, exist_ok=True)
    log(f"{len(objects)} objects x {len(config.resolved_views())} views x {len(config.conditions)} conditions = "
        f"{len(cases)} cases; methods: {', '.join(m.name for m in methods)}; jobs {config.jobs}")
    for line in notes:
        log(f"note: {line}")

    start = time.perf_counter()
    facts = parallel_map(config.jobs, prepare_case, [(c, str(cases_dir)) for c in cases], lambda i, r: None)
    prepare_seconds = time.perf_counter() - start
    log(f"prepared {len(cases)} cases in {prepare_seconds:.1f} s")

    longest_first = sorted(range(len(cases)), key=lambda i: (-facts[i]["n_scan"], i))
    rows: list[dict[str, Any]] = []
    method_wall: dict[str, float] = {}
    baseline_mb: dict[str, float] = {}
    for method in methods:
        start = time.perf_counter()
        done = [0]

        def progress(i: int, row: dict, method=method, done=done) -> None:
            done[0] += 1
            if done[0] % 16 == 0 or done[0] == len(cases) or row["status"] != "ok":
                log(f"  {method.name:12s} {done[0]:3d}/{len(cases)} {row['case']}: F@1% {row['fscore']:.3f} "
                    f"{row['seconds']:.2f} s {'' if row['status'] == 'ok' else row['status']}")

        jobs = [(method, c, f) for c, f in zip(cases, facts)]
        results = parallel_map(config.jobs, run_job, jobs, progress, order=longest_first,
                               on_crash=lambda i, error: crashed_job(*jobs[i], error))
        method_wall[method.name] = time.perf_counter() - start
        baseline_mb[method.name] = float(np.median([r.pop("baseline_mb") or np.nan for r in results]))
        rows += results
        log(f"{method.name}: {len(results)} runs in {method_wall[method.name]:.1f} s wall")
    return Result(config, rows, methods, objects, skipped, cases, notes, method_wall, baseline_mb, prepare_seconds,
                  time.perf_counter() - t0)


def strip_timings(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """The rows without what depends on the machine's speed (seconds, peak memory, stage seconds)."""
    return [{k: v for k, v in row.items() if k not in TIMING_KEYS} for row in rows]


__all__ = ["Config", "Result", "parallel_map", "run_benchmark", "run_job", "select_methods", "strip_timings"]
