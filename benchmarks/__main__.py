# SPDX-License-Identifier: BSD-3-Clause
"""``python -m benchmarks [--quick] [--half H] [--methods M ...] [--objects O ...] [--chain NAME=a.mlx[,b.mlx]]
[--oracle-chain NAME=a.mlx[,b.mlx]] [--no-page]``."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Sequence

from .cases import CONDITIONS, DEFAULT_CONDITIONS, HERE, object_names
from .methods import chain_method, oracle_chain_method
from .page import write_worst_page
from .report import write_outputs
from .runner import Config, run_benchmark


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m benchmarks",
                                description="Measure single-view completion on fixed virtual Kinect scans.")
    p.add_argument("--quick", action="store_true",
                   help="tuning half, views 0 and 1, clean and noisy (4 cases per object)")
    p.add_argument("--half", choices=("tuning", "reporting", "both"),
                   help="which half of the objects (default: both; tuning with --quick)")
    p.add_argument("--methods", nargs="+", metavar="NAME", help="only these methods (default: all)")
    p.add_argument("--objects", nargs="+", metavar="NAME", help="only these objects: " + " ".join(object_names()))
    p.add_argument("--chain", action="append", default=[], metavar="NAME=path.mlx[,table.mlx]",
                   help="also run a filter script, with or without --methods; with two files, the second runs on the "
                        "table cases (repeatable)")
    p.add_argument("--oracle-chain", action="append", default=[], metavar="NAME=path.mlx[,table.mlx]",
                   help="as --chain, but on the table cases the table chain's steps after its separate step run on "
                        "the scanner's object points with the scanner's table plane: the completion alone, as if "
                        "separate were perfect (repeatable)")
    p.add_argument("--table-twins", dest="twins", action="store_true",
                   help="also scan every table view from the same pose without its table (the object-only form "
                        "of the same view), and compare the two forms pair by pair")
    p.add_argument("--conditions", nargs="+", choices=tuple(CONDITIONS), default=list(DEFAULT_CONDITIONS),
                   help="scan conditions (default: clean noisy); correlated: the Kinect noise, most of it smooth "
                        "over a few pixels, as real Kinect frames show it; stereo: smoother still, as the RealSense "
                        "frames show it; stereo-edges: stereo whose small depth steps ramp over a few pixels, as the "
                        "RealSense frames' do")
    p.add_argument("--jobs", type=int, default=2, help="worker processes per method (0: in this process)")
    p.add_argument("--out", type=Path, default=HERE / "out", help="output folder (default benchmarks/out)")
    p.add_argument("--no-page", dest="page", action="store_false",
                   help="skip worst.html (pictures of the ten worst reporting-half scans of each method)")
    group = p.add_mutually_exclusive_group()
    group.add_argument("--publish", dest="publish", action="store_true", default=None,
                       help="also write benchmarks/results.md, results.csv, summary.json (default for a full run: "
                            "not --quick, both halves, every object and method)")
    group.add_argument("--no-publish", dest="publish", action="store_false")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    p = parser()
    args = p.parse_args(argv)
    if args.jobs < 0:
        p.error(f"--jobs must be >= 0: {args.jobs}")
    try:
        chains = [chain_method(spec) for spec in args.chain] + [oracle_chain_method(s) for s in args.oracle_chain]
    except (ValueError, OSError) as error:
        p.error(str(error))
    half = args.half or ("tuning" if args.quick else "both")
    config = Config(objects=args.objects, half=half, quick=args.quick, methods=args.methods, chains=chains,
                    jobs=args.jobs, out=args.out, twins=args.twins,
                    conditions=tuple(args.conditions))
    full = (not args.quick and half == "both" and args.objects is None and args.methods is None and not args.twins
            and tuple(args.conditions) == DEFAULT_CONDITIONS)
    publish = full if args.publish is None else args.publish
    command = " ".join(["python -m benchmarks", *argv])
    start = time.perf_counter()
    try:
        result = run_benchmark(config)
    except ValueError as error:
        p.error(str(error))
    write_outputs(result, command, publish)
    if args.page:
        write_worst_page(result, Path(args.out))
    print(f"done in {time.perf_counter() - start:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
