# SPDX-License-Identifier: BSD-3-Clause
"""Pictures of completed scans: observed points grey, synthesized red, seen from two sides.

    python -m benchmarks.pictures OUT.png RESULT.ply [RESULT.ply ...] [--titles a,b,...] [--dpi 110] [--no-table]

Each result is a PLY written by ``symfilter run`` (vertex property ``synthesized``). The first
view looks from the camera's side (the scan's viewpoint when the PLY header has one, else from
-z), the second from the opposite side, where the completion shows. Headless (matplotlib Agg),
deterministic; the closing notes of the completion work use it. ``--no-table`` leaves out the points
whose ``object`` attribute is negative (the support plane of a tabletop result).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Sequence

import numpy as np


def render(paths: Sequence[Path], out: Path, titles: Sequence[str] | None = None, dpi: int = 110,
           table: bool = True) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from symfilter.plugin.io import load_scan
    from symfilter.plugin.render import colours_of, draw, view_axes, view_frames

    fig, axes = plt.subplots(2, len(paths), figsize=(3.2 * len(paths), 6.2), squeeze=False)
    for column, path in enumerate(paths):
        cloud = load_scan(path)
        if not table and "object" in cloud.attrs:
            cloud = cloud.select(cloud.attrs["object"] >= 0)
        synthesized = cloud.attr("synthesized", 0, np.uint8)
        frames = view_frames(*view_axes(cloud.points, cloud.viewpoint))[:2]  # from the camera, from behind
        size = float(np.clip(4000.0 / max(len(cloud), 1), 0.3, 3.0))
        colours = colours_of(synthesized, np.zeros(len(cloud), bool))
        for row, (forward, up) in enumerate(frames):
            draw(axes[row, column], cloud.points, colours, forward, up, cloud.points.mean(axis=0), size)
        title = titles[column] if titles else Path(path).stem
        axes[0, column].set_title(f"{title}\n{int((synthesized == 0).sum())} observed, "
                                  f"{int(synthesized.sum())} added", fontsize=8)
    axes[0, 0].set_ylabel("from the camera", fontsize=8)
    axes[1, 0].set_ylabel("from behind", fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=dpi)
    plt.close(fig)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path)
    parser.add_argument("results", type=Path, nargs="+")
    parser.add_argument("--titles", help="comma-separated column titles")
    parser.add_argument("--dpi", type=int, default=110)
    parser.add_argument("--no-table", action="store_true", help="leave out the support plane's points")
    args = parser.parse_args(argv)
    render(args.results, args.out, args.titles.split(",") if args.titles else None, args.dpi, not args.no_table)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
