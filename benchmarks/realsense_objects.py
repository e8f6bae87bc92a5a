# SPDX-License-Identifier: BSD-3-Clause
"""The four RealSense frames object by object: ``python -m benchmarks.realsense_objects``.

The frames (``rgbd-realsense/*-depth.png``) have no labels, so counting layers says little: a layer
may be a fragment of an object, or two objects joined. ``realsense_objects.json`` names every object
standing on the table in each frame, read off its colour image (depth is registered to colour), with
one pixel on it. An object's layer is the object layer of the chain (``tabletop-complete.mlx`` by
default) holding the observed pixel nearest that pixel, within ``MAX_PIXELS``; the object is *apart*
when no other named object has the same layer, *completed* when that layer got synthesized points.
A completed object that is not apart was completed as part of something else.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Sequence

import numpy as np

from benchmarks.separation import SHARED_SCANS

HERE = Path(__file__).resolve().parent
MARKS = HERE / "realsense_objects.json"
CHAIN = HERE.parent / "samples" / "chains" / "tabletop-complete.mlx"
#: How far (pixels) the nearest observed pixel of an object layer may lie from an object's mark.
MAX_PIXELS = 12.0


def score_frame(layers, marks: dict[str, Sequence[int]], width: int) -> list[dict]:
    """One row per named object: its layer (None when no object layer is near its mark), whether it
    is apart and completed, and the other objects in its layer. ``layers`` are the chain's final
    Clouds (object layers carry ``pixel``, row-major in an image ``width`` wide); ``marks`` maps an
    object's name to its (u, v) pixel."""
    objects = [layer for layer in layers if layer.role == "object" and "pixel" in layer.attrs]
    observed = [layer.attr("synthesized", 0, np.uint8) == 0 for layer in objects]
    none = [np.empty(0, dtype=np.int64)]  # so that a frame without object layers concatenates too
    pixels = np.concatenate(none + [layer.attrs["pixel"][seen] for layer, seen in zip(objects, observed)])
    owner = np.concatenate(none + [np.full(int(seen.sum()), k) for k, seen in enumerate(observed)])
    found: dict[str, int | None] = {}
    for name, (u, v) in marks.items():
        distance = np.hypot(pixels % width - u, pixels // width - v)
        nearest = int(np.argmin(distance)) if len(pixels) else -1
        found[name] = int(owner[nearest]) if nearest >= 0 and distance[nearest] <= MAX_PIXELS else None
    rows = []
    for name, k in found.items():
        shares = sorted(other for other, j in found.items() if other != name and j is not None and j == k)
        rows.append({"object": name, "layer": None if k is None else objects[k].name,
                     "apart": k is not None and not shares,
                     "completed": k is not None and not observed[k].all(),
                     "shares": shares})
    return rows


def run(data: Path = SHARED_SCANS, chain: Path = CHAIN, marks_path: Path = MARKS) -> dict[str, list[dict]]:
    """Every frame of ``marks_path`` through ``chain``: frame stem -> :func:`score_frame` rows."""
    from symfilter.plugin.engine import Engine
    from symfilter.plugin.io import load_scan
    from symfilter.plugin.mlx import read_mlx

    engine = Engine(read_mlx(chain))
    results = {}
    for frame, marks in json.loads(marks_path.read_text()).items():
        cloud = load_scan(data / "rgbd-realsense" / f"{frame}-depth.png")
        results[frame] = score_frame(engine.run(cloud).layers, marks, int(cloud.meta["grid"][0]))
    return results


def markdown(results: dict[str, list[dict]], chain_name: str) -> str:
    """Totals per frame, then one line per object."""
    lines = ["| frame | objects | apart | completed | completed and apart |", "|---|---|---|---|---|"]
    total = np.zeros(4, int)
    for frame, rows in results.items():
        counts = np.array([len(rows), sum(r["apart"] for r in rows), sum(r["completed"] for r in rows),
                           sum(r["apart"] and r["completed"] for r in rows)])
        total += counts
        lines.append(f"| {frame} | " + " | ".join(map(str, counts)) + " |")
    lines.append("| all | " + " | ".join(map(str, total)) + " |")
    lines += ["", f"Per object (`{chain_name}`; *with* names the other objects in the same layer):", "",
              "| frame | object | layer | apart | completed |", "|---|---|---|---|---|"]
    for frame, rows in results.items():
        for r in rows:
            with_ = f" (with {', '.join(r['shares'])})" if r["shares"] else ""
            lines.append(f"| {frame} | {r['object']} | {r['layer'] or 'none'}{with_} | "
                         f"{'yes' if r['apart'] else 'no'} | {'yes' if r['completed'] else 'no'} |")
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.realsense_objects", description=__doc__.splitlines()[0])
    p.add_argument("--data", type=Path, default=SHARED_SCANS, help="the real-scans folder")
    p.add_argument("--chain", type=Path, default=CHAIN)
    p.add_argument("--out", type=Path, default=HERE / "realsense_objects.md")
    args = p.parse_args(argv)
    if not (args.data / "rgbd-realsense").is_dir():
        print(f"skipped: no RealSense frames in {args.data}", file=sys.stderr)
        return 0
    chain = args.chain.resolve()
    shown = chain.relative_to(HERE.parent) if chain.is_relative_to(HERE.parent) else chain
    table = markdown(run(args.data, chain), chain.name)
    args.out.write_text("# The RealSense frames, object by object\n\nWritten by `python -m benchmarks.realsense_objects"
                        f" --chain {shown}`. See the module's docstring for what is counted.\n\n" + table)
    print(table, end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
