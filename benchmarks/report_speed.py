# SPDX-License-Identifier: BSD-3-Clause
"""How fast ``symfilter report --html`` draws a folder: 100 results (the bundled samples' outputs
copied under 100 names), timed with 1 and 2 drawing processes; writes ``report_speed.md``.

    python -m benchmarks.report_speed [--results 100] [--out benchmarks/out/report-speed]
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def make_folder(out: Path, count: int) -> Path:
    """``out/results``: ``count`` result sets copied from one run of the recommended chain on the samples."""
    source = out / "samples-run"
    if not (source / "box.ply").is_file():
        subprocess.run([sys.executable, "-c", "from symfilter.cli import main; main()", "run", "--reproducible",
                        str(ROOT / "samples" / "chains" / "symfilter.mlx"), str(ROOT / "samples" / "scans"),
                        "-o", str(source)], check=True, capture_output=True)
    stems = sorted(p.stem for p in source.glob("*.ply"))
    results = out / "results"
    shutil.rmtree(results, ignore_errors=True)
    results.mkdir(parents=True)
    for i in range(count):
        stem = stems[i % len(stems)]
        name = f"{i:03d}-{stem}"
        for suffix in (".ply", ".json", ".mlp"):
            shutil.copyfile(source / f"{stem}{suffix}", results / f"{name}{suffix}")
        shutil.copytree(source / stem, results / name)
    return results


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", type=int, default=100)
    parser.add_argument("--out", type=Path, default=HERE / "out" / "report-speed")
    args = parser.parse_args(argv)
    results = make_folder(args.out, args.results)
    rows = []
    for jobs in (1, 2):
        start = time.perf_counter()
        subprocess.run([sys.executable, "-c", "from symfilter.cli import main; main()", "report", str(results),
                        "--html", str(args.out / f"report-j{jobs}.html"), "-j", str(jobs)], check=True,
                       capture_output=True)
        seconds = time.perf_counter() - start
        size = (args.out / f"report-j{jobs}.html").stat().st_size / 1e6
        rows.append(f"| {args.results} | {jobs} | {seconds:.1f} | {seconds / args.results:.2f} | {size:.1f} |")
        print(rows[-1])
    table = ("| results | drawing processes | seconds (whole command) | seconds per result | page MB |\n"
             "|---|---|---|---|---|\n" + "\n".join(rows) + "\n")
    (args.out / "report_speed.md").write_text(table)
    print(f"wrote {args.out / 'report_speed.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
