# SPDX-License-Identifier: BSD-3-Clause
"""Scans per second of `symfilter run` with `--jobs 1/2` and on a dask cluster of 1 and 2 workers.

    python -m benchmarks.dask_scaling [--chain samples/chains/symfilter.mlx] [--copies 4] [--repeat 2]

The scans are ``--copies`` copies of each of ``samples/scans`` (5 scans each) under new names. The
cluster is a `dask scheduler` and `dask worker --nthreads 1` processes on localhost, started here;
each dask configuration runs once to warm its workers (their forkserver loads the libraries once, as a
long-lived cluster would have) and is then timed. Times are wall clock of the whole command, CLI start
included, best of ``--repeat``. Writes ``benchmarks/dask_scaling.md``.
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from symfilter.plugin.cluster import LocalProcessCluster

ROOT = Path(__file__).resolve().parents[1]
CLI = [sys.executable, "-c", "import sys; from symfilter.cli import main; sys.exit(main())"]


def _timed_run(chain: Path, scans: Path, out: Path, *options: str) -> float:
    shutil.rmtree(out, ignore_errors=True)
    start = time.perf_counter()
    done = subprocess.run([*CLI, "run", "--reproducible", *options, str(chain), str(scans), "-o", str(out)],
                          capture_output=True, text=True)
    seconds = time.perf_counter() - start
    if done.returncode != 0:
        raise RuntimeError(f"symfilter run {' '.join(options)} failed: {done.stderr.strip()[-500:]}")
    return seconds


def _digest(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--copies", type=int, default=4, help="copies of each sample scan")
    parser.add_argument("--chain", type=Path, default=ROOT / "samples/chains/symfilter.mlx")
    parser.add_argument("--repeat", type=int, default=2, help="timed runs per configuration (best kept)")
    parser.add_argument("-o", "--output", type=Path, default=ROOT / "benchmarks/dask_scaling.md")
    args = parser.parse_args(argv)

    load_before = os.getloadavg()[0]
    work = Path(tempfile.mkdtemp(prefix="symfilter-dask-scaling-"))
    try:
        scans = work / "scans"
        scans.mkdir()
        for source in sorted((ROOT / "samples/scans").glob("*.ply")):
            for copy in range(args.copies):
                shutil.copyfile(source, scans / f"{source.stem}-{copy:03d}.ply")
        count = len(list(scans.iterdir()))
        rows, reference = [], None
        configurations = [("`--jobs 1`", None, ["--jobs", "1"]), ("`--jobs 2`", None, ["--jobs", "2"]),
                          ("`--dask`, 1 worker", 1, []), ("`--dask`, 2 workers", 2, [])]
        for label, workers, options in configurations:
            cluster = LocalProcessCluster(work / f"cluster-{workers}", workers) if workers else None
            try:
                if cluster is not None:
                    options = ["--dask", cluster.address]
                    _timed_run(args.chain, scans, work / "warm-up", *options)
                seconds = min(_timed_run(args.chain, scans, work / "out", *options) for _ in range(args.repeat))
            finally:
                if cluster is not None:
                    cluster.close()
            outputs = _digest(work / "out")
            reference = outputs if reference is None else reference
            if outputs != reference:
                raise RuntimeError(f"{label}: outputs differ from those of --jobs 1")
            rows.append((label, seconds))
            print(f"{label}: {count} scans in {seconds:.1f} s, {count / seconds:.2f} scans/s", file=sys.stderr)
    finally:
        shutil.rmtree(work, ignore_errors=True)

    base = rows[0][1]
    chain = args.chain.resolve().relative_to(ROOT) if args.chain.resolve().is_relative_to(ROOT) else args.chain
    lines = [
        "# `symfilter run`: local workers and a dask cluster",
        "",
        f"`python -m benchmarks.dask_scaling --chain {chain} --copies {args.copies} --repeat {args.repeat}`: {count}"
        f" scans ({args.copies} copies of each of `samples/scans`), `--reproducible`, best of {args.repeat} timed"
        " runs; every configuration wrote the same bytes.",
        f"Machine: {os.cpu_count()} CPUs, Python {platform.python_version()}; load average {load_before:.1f} before and"
        f" {os.getloadavg()[0]:.1f} after (other work on the machine: above {os.cpu_count()}, the figures are noisy).",
        "Wall clock of the whole command (CLI start, a forkserver per run for `--jobs`); the dask workers",
        "(`dask worker --nthreads 1` on localhost, started beforehand) ran the batch once before the timed run.",
        "",
        "| how | scans/s | seconds | speed-up vs `--jobs 1` |",
        "|---|---|---|---|",
    ]
    lines += [f"| {label} | {count / seconds:.2f} | {seconds:.1f} | {base / seconds:.2f}x |" for label, seconds in rows]
    args.output.write_text("\n".join(lines) + "\n")
    print(f"{args.output}: written", file=sys.stderr)


if __name__ == "__main__":
    main()
