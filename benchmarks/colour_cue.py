# SPDX-License-Identifier: BSD-3-Clause
"""Would colour tell objects apart where convexity joins them? ``python -m benchmarks.colour_cue``.

Measured before deciding (issue 8: "objects apart where the geometry (and colour, when present)
allows"): on each mOSD scene, ``separate``'s patch graph (the points it puts in object layers,
patches of ``patch_spacings`` median spacings, the same convexity test) is built; every patch takes
its points' majority true label and its mean CIELAB colour. A connection the convexity test keeps
between patches of two different true objects is a join colour would have to cut; one it keeps within
one object is a join colour must leave alone. If colour were a cue, the first kind would differ in
colour much more often than the second. The table gives, per half and colour difference ΔE*ab, the
share of each kind above it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Sequence

import numpy as np

from benchmarks.separation import SHARED_SCANS, TABLETOP, scenes, true_objects

THRESHOLDS = (10.0, 20.0, 30.0, 40.0)


def cielab(rgb: np.ndarray) -> np.ndarray:
    """(n, 3) CIELAB (D65) of (n, 3) sRGB in [0, 1] (no library here does it without a new dependency)."""
    linear = np.where(rgb > 0.04045, ((rgb + 0.055) / 1.055) ** 2.4, rgb / 12.92)
    xyz = linear @ np.array([[0.4124, 0.3576, 0.1805], [0.2126, 0.7152, 0.0722], [0.0193, 0.1192, 0.9505]]).T
    xyz /= np.array([0.9505, 1.0, 1.089])
    f = np.where(xyz > 0.008856, np.cbrt(xyz), 7.787 * xyz + 16.0 / 116.0)
    return np.c_[116.0 * f[:, 1] - 16.0, 500.0 * (f[:, 0] - f[:, 1]), 200.0 * (f[:, 1] - f[:, 2])]


def scene_differences(cloud) -> tuple[np.ndarray, np.ndarray]:
    """ΔE*ab (k,) of the kept connections within one true object and (j,) of those between two."""
    from symfilter.filters import separate
    from symfilter.filters._segment import median_spacing, patch_graph
    from symfilter.plugin import registry

    settings = {name: TABLETOP.get(name, registry.get("separate").param(name).default)
                for name in ("patch_spacings", "concavity_deg")}

    cloud = cloud.with_attrs(point_id=np.arange(len(cloud), dtype=np.int64))
    layers = separate(cloud, **TABLETOP)
    objects = [layer for layer in layers if layer.role == "object"]
    if not objects or cloud.colors is None:
        return np.empty(0), np.empty(0)
    ids = np.concatenate([layer.attrs["point_id"] for layer in objects])
    points = cloud.points[ids]
    plane = np.asarray(objects[0].meta["support_plane"])
    graph = patch_graph(points, voxel=settings["patch_spacings"] * median_spacing(points), viewpoint=cloud.viewpoint,
                        up=plane[:3], concavity_deg=settings["concavity_deg"])
    truth = true_objects(cloud.attrs["label"])[ids]
    patches = len(graph.centroids)
    # majority true label per patch: count (patch, label) pairs, keep each patch's most frequent
    labels, label_index = np.unique(truth, return_inverse=True)
    votes = np.zeros((patches, len(labels)), dtype=np.int64)
    np.add.at(votes, (graph.voxel_of, label_index.reshape(-1)), 1)
    majority = labels[votes.argmax(axis=1)]
    colour = cielab(np.clip(cloud.colors[ids], 0.0, 1.0))
    mean_colour = np.stack([np.bincount(graph.voxel_of, colour[:, k], minlength=patches) for k in range(3)], axis=1)
    mean_colour /= graph.counts[:, None]
    kept = graph.pairs[graph.keep]
    first, second = majority[kept[:, 0]], majority[kept[:, 1]]
    difference = np.linalg.norm(mean_colour[kept[:, 0]] - mean_colour[kept[:, 1]], axis=1)
    objects_both = (first >= 0) & (second >= 0)
    return difference[objects_both & (first == second)], difference[objects_both & (first != second)]


def run(data: Path = SHARED_SCANS) -> list[dict]:
    from symfilter.plugin.io import load_scan

    rows = []
    for half in ("tuning", "reporting"):
        within, between = [], []
        for scene in scenes():
            if scene.half != half:
                continue
            same, across = scene_differences(load_scan(data / scene.relative_path))
            within.append(same)
            between.append(across)
        if not within:
            continue
        within, between = np.concatenate(within), np.concatenate(between)
        rows.append({"half": half, "within": len(within), "between": len(between),
                     **{f"within>{t:g}": float((within > t).mean()) for t in THRESHOLDS},
                     **{f"between>{t:g}": float((between > t).mean()) for t in THRESHOLDS},
                     "median within": float(np.median(within)), "median between": float(np.median(between))})
    return rows


def markdown(rows: list[dict]) -> str:
    head = ["half", "kept joins within one object", "kept joins between two objects", "median ΔE within / between",
            *[f"share ΔE > {t:g}: within / between" for t in THRESHOLDS]]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        lines.append("| " + " | ".join([r["half"], str(r["within"]), str(r["between"]),
                                        f"{r['median within']:.1f} / {r['median between']:.1f}",
                                        *[f"{r[f'within>{t:g}']:.3f} / {r[f'between>{t:g}']:.3f}" for t in THRESHOLDS]])
                     + " |")
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.colour_cue", description=__doc__.splitlines()[0])
    p.add_argument("--data", type=Path, default=SHARED_SCANS, help="the real-scans folder")
    p.add_argument("--out", type=Path, default=Path(__file__).with_name("colour_cue.md"))
    args = p.parse_args(argv)
    if not (args.data / "mosd-learn").is_dir():
        print(f"skipped: no mOSD scenes in {args.data}", file=sys.stderr)
        return 0
    table = markdown(run(args.data))
    args.out.write_text("# Colour as a separation cue (mOSD)\n\nWritten by `python -m benchmarks.colour_cue`."
                        " See the module's docstring for what is counted.\n\n" + table)
    print(table, end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
