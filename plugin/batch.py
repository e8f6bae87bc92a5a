# SPDX-License-Identifier: BSD-3-Clause
"""Running a chain over many scans: discovery, per-scan outputs written atomically, reports."""

from __future__ import annotations

import json
import os
import re
import resource
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Any, Callable, Iterable
from xml.sax.saxutils import quoteattr

import numpy as np

from symfilter.plugin.cloud import Cloud, Document
from symfilter.plugin.io import (DEFAULT_MAX_FILE_MB, DEFAULT_MAX_POINTS, KNOWN_EXTENSIONS, ScanError,
                                 atomic_write, load_scan, ply_bytes)
from symfilter.plugin.mlx import Chain, parse_mlx
from symfilter.plugin.script import FilterError, run_chain

TIMING_KEYS = ("seconds", "peak_memory_mb")


def discover(inputs: Iterable[str | os.PathLike]) -> list[Path]:
    """Files among ``inputs`` (folders recursed, by known extension), sorted, without repeats."""
    found: list[Path] = []
    for item in map(Path, inputs):
        if item.is_dir():
            found += sorted(p for p in item.rglob("*") if p.is_file() and p.suffix.lower() in KNOWN_EXTENSIONS
                            and not any(part.startswith(".") for part in p.relative_to(item).parts))
        else:
            found.append(item)
    unique, seen = [], set()
    for path in found:
        key = path.resolve()
        if key not in seen:
            seen.add(key)
            unique.append(path)
    return unique


def output_stems(paths: list[Path]) -> list[str]:
    """One output name per scan: the file stem, made unique with its extension/parent when needed."""
    plain = [p.stem for p in paths]
    stems = [f"{p.stem}_{p.suffix[1:].lower()}" if plain.count(p.stem) > 1 else p.stem for p in paths]
    typed = list(stems)
    return [f"{p.parent.name}_{s}" if typed.count(s) > 1 else s for p, s in zip(paths, stems)]


def _layer_file(index: int, name: str) -> str:
    return f"{index:02d}-{re.sub(r'[^A-Za-z0-9_.-]+', '_', name)}.ply"


def result_cloud(doc: Document) -> Cloud:
    """The merged result with ``object`` (int, -1 = support/unassigned) and ``synthesized`` (0/1)."""
    parts = []
    for layer in doc.by_role("object", "support"):
        neutral = -1 if layer.role == "support" else 0
        parts.append(layer.with_attrs(object=layer.attr("object", neutral).astype(np.int32),
                                      synthesized=layer.attr("synthesized", 0, np.uint8).astype(np.uint8)))
    merged = Cloud.concat(parts, name="result", role="object", viewpoint=doc.viewpoint)
    if not parts:
        merged = merged.with_attrs(object=np.empty(0, np.int32), synthesized=np.empty(0, np.uint8))
    keep = {k: merged.attrs[k] for k in ("object", "synthesized")}
    return merged.replace(attrs=keep)


def project_xml(stem: str, doc: Document) -> str:
    """A MeshLab project (.mlp) listing every layer file; aux layers start hidden."""
    lines = ["<!DOCTYPE MeshLabDocument>", "<MeshLabProject>", " <MeshGroup>"]
    for index, layer in enumerate(doc.layers):
        filename = f"{stem}/{_layer_file(index, layer.name)}"
        visible = "0" if layer.role == "aux" and not layer.name.endswith(("-corners", "-mirrors")) else "1"
        lines += [f"  <MLMesh visible=\"{visible}\" label={quoteattr(layer.name)} filename={quoteattr(filename)}>",
                  "   <MLMatrix44>", "1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1 ", "</MLMatrix44>", "  </MLMesh>"]
    lines += [" </MeshGroup>", " <RasterGroup/>", "</MeshLabProject>", ""]
    return "\n".join(lines)


@dataclass
class ScanOutcome:
    path: str
    stem: str
    ok: bool
    message: str = ""
    points_in: int = 0
    points_out: int = 0
    seconds: float = 0.0


def process_scan(path: Path, stem: str, chain: Chain, out_dir: Path, *, reproducible: bool = False,
                 max_file_mb: float = DEFAULT_MAX_FILE_MB, max_points: int = DEFAULT_MAX_POINTS,
                 progress: Callable[[int, Any], None] | None = None) -> ScanOutcome:
    """Load one scan, run the chain, and write its outputs (nothing is written if it fails)."""
    start = time.perf_counter()
    try:
        cloud = load_scan(path, max_file_mb=max_file_mb, max_points=max_points)
        doc = Document([cloud.replace(name=stem)], source=str(path))
        doc, entries = run_chain(doc, list(chain.steps), progress=progress)
        result = result_cloud(doc)
        payload = {  # everything is serialised before anything is written
            f"{stem}/{_layer_file(i, layer.name)}": ply_bytes(layer) for i, layer in enumerate(doc.layers)}
        report = {
            "input": str(path), "chain": chain.source, "points_in": len(cloud),
            "dropped_nonfinite": int(cloud.meta.get("dropped_nonfinite", 0)),
            "viewpoint": None if doc.viewpoint is None else doc.viewpoint.tolist(),
            "points_out": len(result), "synthesized": int(result.attrs["synthesized"].sum()),
            "filters": entries, "seconds": round(time.perf_counter() - start, 4),
            "peak_memory_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, 1),
        }
        if reproducible:
            report = _without_timings(report)
        payload[f"{stem}.mlp"] = project_xml(stem, doc).encode()
        payload[f"{stem}.json"] = (json.dumps(report, indent=1, sort_keys=True, allow_nan=False) + "\n").encode()
        payload[f"{stem}.ply"] = ply_bytes(result)
    except (ScanError, FilterError) as error:
        return ScanOutcome(str(path), stem, False, str(error), seconds=time.perf_counter() - start)
    except MemoryError:
        return ScanOutcome(str(path), stem, False, "out of memory", seconds=time.perf_counter() - start)
    except Exception as error:  # a bug must not stop the batch; name it plainly
        return ScanOutcome(str(path), stem, False, f"internal error: {type(error).__name__}: {error}",
                           seconds=time.perf_counter() - start)
    for relative, data in payload.items():  # the result PLY last: its presence marks a complete scan
        atomic_write(out_dir / relative, data)
    return ScanOutcome(str(path), stem, True, "ok", len(cloud), len(result), time.perf_counter() - start)


def _without_timings(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _without_timings(v) for k, v in value.items() if k not in TIMING_KEYS}
    if isinstance(value, list):
        return [_without_timings(v) for v in value]
    return value


# --- parallel workers -------------------------------------------------------------------------
_worker_chain: Chain | None = None


def _init_worker(mlx_text: str, source: str) -> None:
    global _worker_chain
    _worker_chain = parse_mlx(mlx_text, source)


def _work(job: tuple[str, str, str, dict[str, Any]]) -> ScanOutcome:
    path, stem, out_dir, options = job
    return process_scan(Path(path), stem, _worker_chain, Path(out_dir), **options)


def run_batch(chain: Chain, paths: list[Path], out_dir: Path, *, jobs: int = 1,
              report: Callable[[str], None] | None = None, **options: Any) -> list[ScanOutcome]:
    """Process every scan; return one outcome per scan in input order."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    for path in paths:
        if path.resolve().is_relative_to(out_dir.resolve()):
            raise ValueError(f"{path}: input lies inside the output folder {out_dir}; choose another -o")
    stems = output_stems(paths)
    progress = _Progress(len(paths), report)
    outcomes: list[ScanOutcome] = []
    if jobs <= 1 or len(paths) <= 1:
        for path, stem in zip(paths, stems):
            outcome = process_scan(path, stem, chain, out_dir, **options,
                                   progress=lambda i, step, p=path: progress.stage(p, i, len(chain), step))
            outcomes.append(outcome)
            progress.done(outcome)
    else:
        jobs_list = [(str(p), s, str(out_dir), options) for p, s in zip(paths, stems)]
        context = get_context("spawn")  # open3d and pymeshlab are not fork-safe
        with ProcessPoolExecutor(max_workers=jobs, mp_context=context, initializer=_init_worker,
                                 initargs=(chain.to_mlx(), chain.source)) as pool:
            for outcome in pool.map(_work, jobs_list):
                outcomes.append(outcome)
                progress.done(outcome)
    return outcomes


class _Progress:
    """A one-line progress bar on a terminal; plain lines otherwise."""

    def __init__(self, total: int, report: Callable[[str], None] | None):
        self.total, self.finished, self.report = total, 0, report
        self.tty = report is None and sys.stderr.isatty()

    def _emit(self, text: str, final: bool) -> None:
        if self.report is not None:
            if final:
                self.report(text)
        elif self.tty:
            sys.stderr.write("\r\033[K" + text + ("\n" if final else ""))
            sys.stderr.flush()
        elif final:
            print(text, file=sys.stderr)

    def bar(self) -> str:
        width = 20
        filled = width * self.finished // max(self.total, 1)
        return f"[{'#' * filled}{'.' * (width - filled)}] {self.finished}/{self.total}"

    def stage(self, path: Path, step_index: int, steps: int, step: Any) -> None:
        if self.tty:
            self._emit(f"{self.bar()} {path.name}: {step.name} ({step_index + 1}/{steps})", False)

    def done(self, outcome: ScanOutcome) -> None:
        self.finished += 1
        if outcome.ok:
            text = f"{outcome.path}: ok, {outcome.points_in} -> {outcome.points_out} points, {outcome.seconds:.2f} s"
        else:
            text = f"{outcome.path}: error: {outcome.message}"
        self._emit(f"{self.bar()} {text}" if self.tty else text, True)


def summary_table(outcomes: list[ScanOutcome]) -> str:
    """A plain-text table: one row per scan."""
    rows = [("scan", "status", "points in", "points out", "seconds")]
    for o in outcomes:
        rows.append((o.stem, "ok" if o.ok else "FAILED", str(o.points_in) if o.ok else "-",
                     str(o.points_out) if o.ok else "-", f"{o.seconds:.2f}"))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip() for row in rows]
    failed = sum(not o.ok for o in outcomes)
    lines.append(f"{len(outcomes) - failed} ok, {failed} failed")
    return "\n".join(lines)
