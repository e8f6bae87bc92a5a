# SPDX-License-Identifier: BSD-3-Clause
"""The benchmark's outputs: ``runs.csv`` (one row per run), ``results.md`` and ``summary.json``.

Every table is computed separately for the reporting half (the numbers we claim) and the tuning
half (used to choose parameters; not a claim). A failed run counts with its empty prediction
(F = P = recall = 0, CD = inf), so medians include failures.
"""

from __future__ import annotations

import csv
import datetime as _dt
import io
import json
import math
import os
import platform
import shutil
import subprocess
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

import numpy as np

from symfilter.measure.scanner import (CORRELATION_PX, STEREO_CORRELATION_PX, STEREO_EDGE_KEEP, STEREO_EDGE_SMEAR_PX,
                                       STEREO_WHITE_SHARE, WHITE_SHARE)

from .cases import (AZIMUTH_DEG, CAMERA, CLASSES, CONDITIONS, DISTANCE_M, ELEVATION_DEG, GT_POINTS, HERE, RESCALED,
                    RESCALED_DIAGONAL, REPO, SPLIT, TABLE_VIEWS, Y_UP)
from .methods import (BOHG_ANGLE_STEP_DEG, BOHG_CELL_PX, BOHG_OFFSET_STEP, BOHG_SAMPLES, BOHG_TOLERANCE,
                      POISSON_DEPTH, PRED_SAMPLES, THESIS_DIAGONAL, Method)
from .runner import ROW_KEYS, TAU, Result

HALF_TITLES = {"reporting": "reporting half — the numbers we claim",
               "tuning": "tuning half — used to choose parameters; not a claim"}
CONDITION_NAMES = tuple(CONDITIONS)
STAGE_BAND = (3000, 8000)
DIGITS = {"chamfer_l1_rel": 4, "seconds": 3, "ratio": 2, "peak_mb": 0}
METRICS = (("fscore", "F@1%"), ("chamfer_l1_rel", "CD-L1"), ("precision", "P@1%"), ("unseen_recall", "unseen R@1%"))

PEAK_MEMORY_NOTE = (
    "Peak MB is the peak resident set size (`getrusage(RUSAGE_SELF).ru_maxrss`) of the worker that ran the "
    "method, read right after the method returned and before its evaluation. Each method has its own pool of "
    "spawned workers, so the figure covers one method only, but it is a high-water mark: it includes the "
    "interpreter and the libraries (numpy, scipy, open3d, pymeshlab; the baseline below) and the largest earlier "
    "job of that method in that worker, with its evaluation.")


# --- numbers --------------------------------------------------------------------------------
def _values(rows: Iterable[dict], key: str) -> np.ndarray:
    return np.array([r[key] for r in rows if r[key] is not None and not _isnan(r[key])], dtype=float)


def _isnan(value: Any) -> bool:
    return isinstance(value, float) and math.isnan(value)


def median(rows: Sequence[dict], key: str) -> float:
    """Median of ``key`` over ``rows`` (None and NaN left out; NaN when nothing is left)."""
    values = _values(rows, key)
    return float(np.median(values)) if len(values) else float("nan")


def maximum(rows: Sequence[dict], key: str) -> float:
    values = _values(rows, key)
    return float(values.max()) if len(values) else float("nan")


def failed(rows: Iterable[dict]) -> int:
    return sum(r["status"] != "ok" for r in rows)


def select(rows: Iterable[dict], **where: Any) -> list[dict]:
    """The rows whose fields equal ``where`` (``class_`` stands for ``class``)."""
    where = {("class" if k == "class_" else k): v for k, v in where.items()}
    return [r for r in rows if all(r[k] == v for k, v in where.items())]


def group_stats(rows: Sequence[dict]) -> dict[str, Any]:
    """The medians reported for one group of runs (JSON-ready; non-finite numbers become None)."""
    stats = {"runs": len(rows), "failed": failed(rows),
             **{key: median(rows, key) for key, _ in METRICS},
             "ratio_median": median(rows, "ratio"), "ratio_max": maximum(rows, "ratio"),
             "seconds": median(rows, "seconds"), "peak_mb": median(rows, "peak_mb")}
    mirrored = [r for r in rows if r["mirrors"] is not None]
    stats["runs_with_mirror"] = sum(r["mirrors"] > 0 for r in mirrored) if mirrored else None
    return {k: (v if not isinstance(v, float) or math.isfinite(v) else None) for k, v in stats.items()}


def paired(rows: Sequence[dict], method: str, reference: str = "input") -> list[tuple[dict, float]]:
    """(row, F@1% of ``method`` - F@1% of ``reference`` on the same case) for every case both ran."""
    base = {r["case"]: r["fscore"] for r in rows if r["method"] == reference}
    return [(r, r["fscore"] - base[r["case"]]) for r in rows if r["method"] == method and r["case"] in base]


def summary(result: Result, info: dict[str, str], command: str) -> dict[str, Any]:
    """Medians keyed by half, method, condition (and "all"), class (and "all")."""
    halves: dict[str, Any] = {}
    for half in _halves(result.rows):
        rows = select(result.rows, half=half)
        halves[half] = {}
        for method in _methods(result):
            mine = select(rows, method=method.name)
            by_condition = {}
            for condition in (*_conditions(rows), "all"):
                sel = mine if condition == "all" else select(mine, condition=condition)
                by_condition[condition] = {cls: group_stats(sel if cls == "all" else select(sel, class_=cls))
                                           for cls in (*CLASSES, "all")}
            if method.name != "input":
                pairs = paired(rows, method.name)
                by_condition["vs_input"] = {
                    cls: _pair_stats([d for r, d in pairs if cls == "all" or r["class"] == cls])
                    for cls in (*CLASSES, "all")}
            halves[half][method.name] = by_condition
    return {"command": command, **info, "seconds": round(result.seconds, 1),
            "method_seconds": {k: round(v, 1) for k, v in result.method_wall.items()}, "tau": TAU,
            "halves": halves}


def _pair_stats(deltas: Sequence[float]) -> dict[str, Any]:
    d = np.asarray(deltas, dtype=float)
    return {"cases": len(d), "improved": int((d > 0).sum()),
            "median_delta_fscore": float(np.median(d)) if len(d) else None}


def _halves(rows: Sequence[dict]) -> list[str]:
    present = {r["half"] for r in rows}
    return [h for h in HALF_TITLES if h in present]


def _methods(result: Result) -> list[Method]:
    present = {r["method"] for r in result.rows}
    return [m for m in result.methods if m.name in present]


# --- text -----------------------------------------------------------------------------------
def _fmt(value: Any, digits: int = 3) -> str:
    if value is None or _isnan(value):
        return "-"
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "no"
    if isinstance(value, (float, np.floating)):
        return "inf" if math.isinf(value) else f"{value:.{digits}f}"
    return str(value)


def _table(header: Sequence[str], body: Iterable[Sequence[Any]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(c if isinstance(c, str) else _fmt(c) for c in row) + " |" for row in body]
    return "\n".join(lines)


def _conditions(rows: Sequence[dict]) -> list[str]:
    """The conditions that ``rows`` hold, in CONDITION_NAMES order."""
    present = {r["condition"] for r in rows}
    return [c for c in CONDITION_NAMES if c in present]


def _cell(rows: Sequence[dict], key: str) -> str:
    return _fmt(median(rows, key), DIGITS.get(key, 3))


def condition_table(rows: Sequence[dict], methods: Sequence[Method]) -> str:
    """Per method and condition: runs, failures, medians, output/input ratio, seconds, peak memory."""
    body = []
    for method in methods:
        for condition in CONDITION_NAMES:
            sel = select(rows, method=method.name, condition=condition)
            if sel:
                body.append([method.name, condition, str(len(sel)), str(failed(sel))]
                            + [_cell(sel, key) for key, _ in METRICS]
                            + [_cell(sel, "ratio"), _fmt(maximum(sel, "ratio"), 2), _cell(sel, "seconds"),
                               _cell(sel, "peak_mb")])
    return _table(["method", "condition", "runs", "failed", *(label for _, label in METRICS), "out/in median",
                   "out/in max", "seconds", "peak MB"], body)


def class_table(rows: Sequence[dict], methods: Sequence[Method]) -> str:
    """Per method, class and condition: medians and the runs that mirrored at least once."""
    body = []
    for method in methods:
        for cls in CLASSES:
            for condition in CONDITION_NAMES:
                sel = select(rows, method=method.name, class_=cls, condition=condition)
                if sel:
                    mirrored = [r for r in sel if r["mirrors"] is not None]
                    with_mirror = f"{sum(r['mirrors'] > 0 for r in mirrored)}/{len(sel)}" if mirrored else "-"
                    body.append([method.name, cls, condition, str(len(sel))]
                                + [_cell(sel, key) for key, _ in METRICS] + [with_mirror])
    return _table(["method", "class", "condition", "runs", *(label for _, label in METRICS),
                   "runs with ≥1 mirror"], body)


def stage_tables(rows: Sequence[dict], method: Method) -> str:
    """Median seconds per stage (one table per chain file) and per run on 3k–8k-point cases."""
    parts = []
    kinds = [("without table", False), ("with table", True)]
    if method.chains[0] == method.chains[1]:
        kinds = [("all cases", None)]
    for label, table in kinds:
        sel = [r for r in select(rows, method=method.name) if table is None or r["table"] == table]
        runs = [r for r in sel if r["status"] == "ok" and r["stages"]]
        if not runs:
            continue
        names = list(dict.fromkeys(name for r in runs for name, _ in r["stages"]))
        body = [[name, str(sum(any(n == name for n, _ in r["stages"]) for r in runs)),
                 _fmt(float(np.median([s for r in runs for n, s in r["stages"] if n == name])), 4)]
                for name in names]
        body.append(["**whole run**", str(len(sel)), _fmt(median(sel, "seconds"), 4)])
        chain = _relative(method.chains[1 if table else 0])
        parts += [f"`{method.name}` {label} (`{chain}`):", "", _table(["stage", "runs", "median s"], body), ""]
    low, high = STAGE_BAND
    band = [r for r in select(rows, method=method.name) if low <= r["n_input"] <= high]
    parts.append(f"Median seconds per run on the {len(band)} cases with {low // 1000}k–{high // 1000}k object "
                 f"points: {_fmt(median(band, 'seconds'), 3)}.")
    return "\n".join(parts)


def paired_table(rows: Sequence[dict], methods: Sequence[Method]) -> str:
    """Per method and class: cases, how many improve F@1% over ``input``, median ΔF@1%."""
    body = []
    for method in methods:
        if method.name == "input":
            continue
        pairs = paired(rows, method.name)
        for cls in (*CLASSES, "all"):
            deltas = [d for r, d in pairs if cls == "all" or r["class"] == cls]
            if deltas:
                stats = _pair_stats(deltas)
                body.append([method.name, cls if cls != "all" else "**all**", str(stats["cases"]),
                             f"{stats['improved']}/{stats['cases']}", _fmt(stats["median_delta_fscore"], 3)])
    return _table(["method", "class", "cases", "improve F@1%", "median ΔF@1%"], body)


def twin_of(case_id: str, view: int) -> str:
    """The id of a table case's twin (the same view scanned without its table; ``--table-twins``)."""
    return case_id.replace(f"__v{view}__", f"__v{view}-float__")


def table_form_table(rows: Sequence[dict], methods: Sequence[Method]) -> str:
    """Per method and condition, median F@1 % on the table scans against the same views scanned without
    their table (each method's own chain for them) and against the other, floating views; '' without twins."""
    by_case = {(r["method"], r["case"]): r for r in rows}
    body = []
    for method in methods:
        for condition in CONDITION_NAMES:
            runs = select(rows, method=method.name, condition=condition)
            table = [r for r in runs if r["table"]]
            twins = [by_case.get((method.name, twin_of(r["case"], r["view"]))) for r in table]
            pairs = [(r, t) for r, t in zip(table, twins) if t is not None]
            if not pairs:
                continue
            other = [r for r in runs if not r["table"] and "-float__" not in r["case"]]
            deltas = [float(r["fscore"]) - float(t["fscore"]) for r, t in pairs]
            body.append([method.name, condition, str(len(pairs)), _fmt(median([r for r, _ in pairs], "fscore")),
                         _fmt(median([t for _, t in pairs], "fscore")), _fmt(float(np.median(deltas)), 3),
                         f"{sum(d > 0.02 for d in deltas)} / {sum(d < -0.02 for d in deltas)}",
                         _fmt(median(other, "fscore")) if other else "–"])
    if not body:
        return ""
    return _table(["method", "condition", "pairs", "F@1% table scans", "F@1% same views, no table",
                   "median ΔF@1% (pair)", "better / worse by > 0.02", "F@1% other views, no table"], body)


def _relative(path: str) -> str:
    p = Path(path)
    return str(p.relative_to(REPO)) if p.is_relative_to(REPO) else str(p)


def describe_method(method: Method) -> str:
    if method.kind == "input":
        return "`input`: the object's points of the scan (oracle segmentation on table cases)"
    if method.kind == "convex-hull":
        return (f"`convex-hull`: scipy `ConvexHull` of the object's points, its surface sampled with "
                f"{PRED_SAMPLES} points")
    if method.kind == "poisson":
        return ("`poisson`: pymeshlab `compute_normal_for_point_clouds(k=10, flipflag=True, viewpos=camera)` + "
                f"`generate_surface_reconstruction_screened_poisson(depth={POISSON_DEPTH}, preclean=True, threads=1)` "
                f"on the object's points (threads=1: the default's busy-waiting pool made two workers 20–50x "
                f"slower), surface sampled with {PRED_SAMPLES} points")
    if method.kind == "thesis":
        return (f"`thesis`: `{_relative(method.chains[0])}` at the thesis's own scale: the object's points (oracle "
                f"segmentation: the thesis chain has no table removal) scaled about the camera to a bbox "
                f"diagonal of {THESIS_DIAGONAL} so its absolute lengths (voxel 0.1, RANSAC 0.015) fit, the "
                "result scaled back")
    if method.kind == "bohg-grid":
        return (f"`bohg-grid`: our numpy reference implementation of Bohg et al. 2011 (\"Mind the Gap\", ICRA) on "
                f"the object's points: mirror planes perpendicular to the support plane, normals every "
                f"{BOHG_ANGLE_STEP_DEG:g}° about the up direction, offsets every {BOHG_OFFSET_STEP:.0%} of the "
                f"object's diagonal across its extent; {BOHG_SAMPLES} points mirrored per candidate and scored "
                f"against the scan's depth image ({CAMERA['width'] // BOHG_CELL_PX}x"
                f"{CAMERA['height'] // BOHG_CELL_PX} cells of the camera's field of view; in front of the observed "
                f"depth by more than {BOHG_TOLERANCE:.0%} of the diagonal or off the silhouette = violation, "
                "within it = support); fewest violations wins, most support breaks ties; output = object points "
                "+ their mirror images minus the violating ones. Up = the normal of a least-squares plane "
                "through the table points (oracle split) on table cases, the camera's up (-y) otherwise — so "
                "on cases without a table its planes are tilted by the camera's elevation")
    if method.kind == "oracle-chain":
        return (f"`{method.name}`: `{_relative(method.chains[0])}` on cases without a table; on cases with one, the "
                f"steps of `{_relative(method.chains[1])}` after its `separate`, on the object's points (oracle "
                "segmentation) with the scanner's table plane as the support: the completion alone, as if "
                "`separate` were perfect")
    files = sorted(set(method.chains))
    if len(files) == 1:
        return f"`{method.name}`: `{_relative(files[0])}` on the whole scan"
    return (f"`{method.name}`: `{_relative(method.chains[0])}` on cases without a table, "
            f"`{_relative(method.chains[1])}` on cases with one, on the whole scan (it must find the object itself)")


def machine_info() -> dict[str, str]:
    """Date, machine, CPU, cores, Python and git commit (marked when the tree has changes)."""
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
        commit = (commit or "unknown") + (" (with uncommitted changes)" if dirty else "")
    except OSError:
        commit = "unknown"
    return {"date": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"), "machine": platform.machine(),
            "cpu": cpu, "cores": str(os.cpu_count()), "python": platform.python_version(), "commit": commit}


def _setup(result: Result) -> list[str]:
    config = result.config
    present = {o.name for o in result.objects}
    split = _table(["class", "tuning", "reporting"],
                   [[cls] + [", ".join(n if n in present else f"~~{n}~~" for n in SPLIT[cls][half])
                             for half in ("tuning", "reporting")] for cls in CLASSES])
    cropped = len({r["case"] for r in result.rows if r["cropped"]})
    views = ", ".join(str(v) for v in config.resolved_views())
    conditions = _conditions(result.rows)
    lines = [
        "## Setup", "",
        f"* objects: {len(result.objects)} ({len(result.skipped)} skipped: no mesh"
        + (": " + ", ".join(result.skipped) if result.skipped else "") + "); class and half (fixed; struck "
        "out = not run):", "", split, "",
        "  box = box-like, round = cylinders, cups, balls, fruit; other = everything else with a mirror plane; "
        "control = no or weak symmetry (a completion must not invent a back side). YCB meshes keep their size "
        f"in metres (all z-up: tall ones such as the mustard bottle stand along z). {', '.join(sorted(RESCALED))} "
        f"are rescaled about their bbox centre to a {RESCALED_DIAGONAL} m diagonal; "
        f"{', '.join(sorted(Y_UP))} is y-up in its file and turned z-up (+90° about x).",
        f"* views: {len(config.resolved_views())} per object (view {views}), drawn from a generator seeded by crc32 "
        f"of the object's name: azimuth uniform in [{AZIMUTH_DEG[0]:g}, {AZIMUTH_DEG[1]:g}) deg, elevation in "
        f"[{ELEVATION_DEG[0]:g}, {ELEVATION_DEG[1]:g}] deg, distance in [{DISTANCE_M[0]:g}, {DISTANCE_M[1]:g}] m "
        f"from the bbox centre (each run's view is in `results.csv`). Views {', '.join(map(str, TABLE_VIEWS))} stand "
        "on a table (the scanner's: a square of twice the bbox diagonal at the object's lowest z), the others "
        f"float. Kinect v1 camera: {CAMERA['width']}x{CAMERA['height']} px, focal {CAMERA['focal_px']:g} px. "
        f"{cropped} of {len(result.cases)} scans have the object touching the image border (`cropped`).",
        "* conditions: `clean`, and `noisy` = the Kinect v1 axial noise of the scanner (Nguyen et al. 2012, "
        "sigma = 1.2 mm + 1.9 mm (z - 0.4 m)^2 along each ray)"
        + (f", and `correlated` = the same sigma, {1 - WHITE_SHARE ** 2:.0%} of its variance smooth over the image (white "
           f"noise blurred by a Gaussian of {CORRELATION_PX:g} px, as block matching correlates neighbouring pixels) "
           "and the rest white" if "correlated" in conditions else "")
        + (f", and `stereo` = the same sigma, {1 - STEREO_WHITE_SHARE ** 2:.0%} of its variance smooth over "
           f"{STEREO_CORRELATION_PX:g} px, as on the RealSense frames" if "stereo" in conditions else "")
        + (f", and `stereo-edges` = `stereo` whose small depth steps ramp as the RealSense frames' do (before the "
           f"noise, each hit moved along its ray to its depth smoothed over {STEREO_EDGE_SMEAR_PX:g} px among the hit "
           f"pixels within {STEREO_EDGE_KEEP:g} m of its depth at 1 m, a step that grows with the squared depth)"
           if "stereo-edges" in conditions else "")
        + "; noise and ground truth seeded by crc32 of the case id.",
        "* frame: everything (scan, mesh, ground truth) is in the camera frame: camera at the origin, x right, "
        "y down, z forward. A method gets the scan (table included on table cases) and the viewpoint (0, 0, 0); "
        "only the built-in baselines and `thesis` read the scanner's per-point labels, as an oracle segmentation.",
        f"* ground truth: {GT_POINTS} surface samples, `visible_mask` from the camera for the *unseen* recall, and "
        "the mesh for exact point-to-surface precision.",
        "* methods:", *(f"  * {describe_method(m)}." for m in _methods(result)),
        *(f"  * note: {n}." for n in result.notes),
        "  * a chain result keeps the points whose `object` attribute is >= 0 (the support plane is -1); its "
        "mirrors are the entries of the `accepted` lists in its stages' reports (`mirror-complete`, "
        "`symmetry-complete`).",
        "* metrics (`symfilter.measure.evaluate`, tau = 1 % of the ground truth's bbox diagonal): F@1%, "
        "precision P@1%, unseen recall (recall of the ground-truth points the camera did not see) and CD-L1 = "
        "(mean pred→GT + mean GT→pred) / 2 in diagonals (lower is better). out/in = output points / the scan's "
        f"object points (surface-sampled outputs count their {PRED_SAMPLES} samples). A failed run counts with "
        "an empty prediction (F 0, CD inf). Seconds are the method's alone (evaluation excluded).",
        f"* {PEAK_MEMORY_NOTE} Baseline after imports (median per method, MB): "
        + ", ".join(f"{m} {_fmt(v, 0)}" for m, v in result.baseline_mb.items()) + ".", ""]
    return lines


def markdown(result: Result, command: str, info: dict[str, str]) -> str:
    """``results.md``: header, setup, then the four tables for each half (reporting half first)."""
    config = result.config
    methods = _methods(result)
    walls = ", ".join(f"{m} {v:.0f} s" for m, v in result.method_wall.items())
    parts = [
        f"# symfilter completion benchmark{' (quick)' if config.quick else ''}", "",
        f"* date: {info['date']}",
        f"* machine: {info['machine']}, {info['cpu']}; {info['cores']} cores; Python {info['python']}",
        f"* git commit: {info['commit']}",
        f"* command: `{command}`",
        f"* wall time: {result.seconds:.0f} s in all; preparing the cases {result.prepare_seconds:.0f} s; per method: "
        f"{walls} ({config.jobs or 'no'} worker process(es) per method, single-threaded)", "",
        *_setup(result)]
    for half in _halves(result.rows):
        rows = select(result.rows, half=half)
        parts += [f"## {HALF_TITLES[half][0].upper()}{HALF_TITLES[half][1:]}", "",
                  f"{len({r['object'] for r in rows})} objects, {len({r['case'] for r in rows})} cases.", "",
                  "### Per method and condition (medians)", "", condition_table(rows, methods), "",
                  "### Per method, class and condition (medians)", "", class_table(rows, methods), ""]
        chains = [m for m in methods if m.chains is not None]
        if chains:
            parts += ["### Seconds per stage (chains, medians)", ""]
            for method in chains:
                parts += [stage_tables(rows, method), ""]
        twins = table_form_table(rows, methods)
        if twins:
            parts += ["### Table form, paired (`--table-twins`)", "",
                      "Each table scan against its twin: the same view, scanned from the same pose without the "
                      "table (a method's chain for scans without a table runs on it). The last column is the "
                      "unpaired comparison: the other views (0, 2), which float.", "", twins, ""]
        if any(m.name == "input" for m in methods) and len(methods) > 1:
            parts += ["### Paired with `input` on the same case", "",
                      "ΔF@1% = F@1% of the method − F@1% of `input`; improve = cases with ΔF@1% > 0.", "",
                      paired_table(rows, methods), ""]
    parts += ["## Files", "",
              "`results.csv` (`runs.csv` in the output folder): one row per run — " + ", ".join(ROW_KEYS) + " "
              "(`stages` = `name=seconds` per chain stage). `summary.json`: the medians above keyed by "
              "half / method / condition (and `all`, `vs_input`) / class (and `all`).", ""]
    return "\n".join(parts)


def write_csv(rows: Sequence[dict], path: Path) -> None:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=ROW_KEYS, extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    for row in rows:
        cells = {}
        for key in ROW_KEYS:
            value = row[key]
            if key == "stages":
                cells[key] = ";".join(f"{name}={seconds:.4g}" for name, seconds in value)
            elif value is None:
                cells[key] = ""
            elif isinstance(value, float):
                cells[key] = f"{value:.6g}"
            else:
                cells[key] = value
        writer.writerow(cells)
    path.write_text(buffer.getvalue())


def write_outputs(result: Result, command: str, publish: bool, log: Callable[[str], None] = print) -> Path:
    """Write ``runs.csv``, ``results.md`` and ``summary.json`` to the output folder (and publish them)."""
    out = Path(result.config.out)
    out.mkdir(parents=True, exist_ok=True)
    info = machine_info()
    write_csv(result.rows, out / "runs.csv")
    (out / "results.md").write_text(markdown(result, command, info))
    (out / "summary.json").write_text(json.dumps(summary(result, info, command), indent=1, allow_nan=False) + "\n")
    log(f"wrote {out / 'results.md'}, {out / 'runs.csv'}, {out / 'summary.json'}")
    if publish:
        for source, target in (("results.md", "results.md"), ("runs.csv", "results.csv"),
                               ("summary.json", "summary.json")):
            shutil.copyfile(out / source, HERE / target)
        log(f"published {HERE / 'results.md'}, {HERE / 'results.csv'}, {HERE / 'summary.json'}")
    return out / "results.md"
