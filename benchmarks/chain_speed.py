# SPDX-License-Identifier: BSD-3-Clause
"""Seconds per object of the recommended chain, alone in one process (one core), best of a few runs.

    python -m benchmarks.chain_speed [--chain samples/chains/symfilter.mlx] [--repeat 3] [--low 3000] [--high 8000]

The completion benchmark times every method once per scan, two workers at a time, on whatever else
the machine runs; this times the chain on the same floating scans of ``--low``..``--high`` object
points (both halves; the cases ``python -m benchmarks`` wrote to ``benchmarks/out/cases``), each run
``--repeat`` times in this process, keeping the fastest: the chain's own cost. Writes
``benchmarks/chain_speed.md``.
"""

from __future__ import annotations

import argparse
import csv
import os
import platform
import subprocess
import time
from pathlib import Path
from typing import Sequence

if __name__ == "__main__":  # one core, as the issue measures: BLAS and open3d start their thread pools at import
    for _variable in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
        os.environ.setdefault(_variable, "1")

import numpy as np  # noqa: E402 (after the thread limits)

ROOT = Path(__file__).resolve().parents[1]


def best_seconds(chain: Path, scans: Sequence[np.ndarray], repeat: int = 3) -> list[float]:
    """The fastest of ``repeat`` runs of ``chain`` on each (n, 3) scan (camera at the origin), in seconds."""
    from symfilter.plugin.cloud import Cloud
    from symfilter.plugin.engine import Engine
    from symfilter.plugin.mlx import read_mlx

    engine = Engine(read_mlx(str(chain)))
    times = []
    for points in scans:
        best = np.inf
        for _ in range(repeat):
            start = time.perf_counter()
            engine.run(Cloud(points, viewpoint=np.zeros(3)))
            best = min(best, time.perf_counter() - start)
        times.append(float(best))
    return times


def floating_scans(results: Path, cases: Path, low: int, high: int) -> tuple[list[str], list[np.ndarray]]:
    """Names and points of the benchmark's floating scans with ``low``..``high`` object points."""
    with results.open() as table:
        names = sorted({r["case"] for r in csv.DictReader(table) if r["table"] == "False"
                        and low <= int(r["n_input"]) <= high})
    scans = []
    for name in names:
        with np.load(cases / f"{name}.npz") as data:
            scans.append(data["points"])
    return names, scans


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--chain", type=Path, default=ROOT / "samples" / "chains" / "symfilter.mlx")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--low", type=int, default=3000)
    parser.add_argument("--high", type=int, default=8000)
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "chain_speed.md")
    args = parser.parse_args(argv)
    names, scans = floating_scans(ROOT / "benchmarks" / "results.csv", ROOT / "benchmarks" / "out" / "cases",
                                  args.low, args.high)
    if not scans:
        parser.error("no cases: run `python -m benchmarks` first (it writes benchmarks/out/cases)")
    times = best_seconds(args.chain, scans, args.repeat)
    model = next((line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                  if line.startswith("model name")), platform.processor() or "cpu") if Path("/proc/cpuinfo").exists() \
        else platform.processor() or "cpu"
    commit = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True).stdout.strip()
    lines = ["# Seconds per object, the chain alone", "",
             f"* command: `python -m benchmarks.chain_speed --chain {args.chain.relative_to(ROOT)} --repeat {args.repeat}`",
             f"* git commit: {commit}; {platform.machine()}, {model}, "
             f"{os.cpu_count()} cores; load average {' / '.join(f'{x:.1f}' for x in os.getloadavg())}",
             f"* scans: the {len(scans)} floating benchmark scans of {args.low}-{args.high} object points; "
             f"each run {args.repeat} times in one process, the fastest kept; threads: "
             f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS')}, "
             f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}", "",
             "| statistic | seconds |", "|---|---|",
             f"| median | {np.median(times):.4f} |", f"| 90th percentile | {np.percentile(times, 90):.4f} |",
             f"| slowest | {max(times):.4f} ({names[int(np.argmax(times))]}) |", ""]
    args.out.write_text("\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
