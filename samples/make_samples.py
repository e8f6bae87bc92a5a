# SPDX-License-Identifier: BSD-3-Clause
"""Build the thesis's shapes and their single-view scans (seeded: identical bytes on every run).

Writes ``meshes/<name>.ply`` (watertight triangle meshes, double x y z), ``scans/<name>.ply`` (single
objects) and ``scenes/tabletop.ply`` (several objects on a table)
(binary PLY, float x y z nx ny nz, int ``object``, header ``comment symfilter viewpoint x y z``)
next to this file, or into the folder given as the only argument::

    python samples/make_samples.py [OUT_DIR]

Units are the thesis's: objects 1-3 units across, standing on z = 0 with z up, so its voxel size
0.1 and RANSAC threshold 0.015 apply as they are. Every scan comes from the same 320 x 240 camera
(Kinect field of view, focal 262.5 px) at azimuth 35 deg, elevation 30 deg, which sees the +x, +y and
top faces of the box; single objects are seen from 4.5 units away (a pixel covers ~0.017 units
there, so a 0.1 voxel holds ~30 points of a facing plane), the tabletop from 7.5 units.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from symfilter.measure.scanner import scan_scene
from symfilter.plugin import Cloud
from symfilter.plugin.io import save_ply

HERE = Path(__file__).resolve().parent

CAMERA = dict(width=320, height=240, focal_px=262.5, azimuth_deg=35.0, elevation_deg=30.0)
SINGLE_DISTANCE = 4.5
TABLETOP_DISTANCE = 7.5
#: (across, along) the viewing direction: covers the three objects with ~0.4 units to spare
TABLE_SIZE = (9.5, 3.5)
NOISY_BOX = dict(noise="tail10", tail_noise=0.02, seed=20240601)
#: tabletop objects stand on a line across the view direction (azimuth 35 deg), 3 units apart
ACROSS = np.array([-np.sin(np.radians(35.0)), np.cos(np.radians(35.0)), 0.0])
TABLETOP = (("box", -3.0), ("pyramid", 0.0), ("cylinder", 3.0))


def extrude(polygon: np.ndarray, height: float, axes: tuple[int, int, int] = (0, 1, 2)) -> tuple[np.ndarray, np.ndarray]:
    """Closed prism over a convex counter-clockwise ``polygon`` (k, 2), from 0 to ``height``.

    ``axes`` names the world axes of the polygon's two coordinates and of the extrusion; it must be
    a cyclic permutation of (0, 1, 2) so that faces stay outward. Returns (vertices, faces).
    """
    polygon = np.asarray(polygon, dtype=np.float64)
    k = len(polygon)
    local = np.vstack([np.column_stack([polygon, np.zeros(k)]), np.column_stack([polygon, np.full(k, height)]),
                       [[*polygon.mean(axis=0), 0.0], [*polygon.mean(axis=0), height]]])
    vertices = np.empty_like(local)
    vertices[:, list(axes)] = local
    i = np.arange(k)
    j = (i + 1) % k
    bottom, top = 2 * k, 2 * k + 1
    faces = np.vstack([
        np.column_stack([np.full(k, bottom), j, i]),
        np.column_stack([np.full(k, top), k + i, k + j]),
        np.column_stack([i, j, k + j]),
        np.column_stack([i, k + j, k + i]),
    ])
    return vertices, faces


def rectangle(size_x: float, size_y: float) -> np.ndarray:
    hx, hy = size_x / 2, size_y / 2
    return np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])


def box() -> tuple[np.ndarray, np.ndarray]:
    """2 x 1.5 x 1 box."""
    return extrude(rectangle(2.0, 1.5), 1.0)


def pyramid() -> tuple[np.ndarray, np.ndarray]:
    """Square pyramid, base 2 x 2, height 1.5."""
    base = np.column_stack([rectangle(2.0, 2.0), np.zeros(4)])
    vertices = np.vstack([base, [[0.0, 0.0, 1.5]]])
    faces = np.array([[0, 2, 1], [0, 3, 2], [0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4]])
    return vertices, faces


def cylinder(segments: int = 48) -> tuple[np.ndarray, np.ndarray]:
    """Cylinder of radius 0.75 and height 2 (a 48-sided prism)."""
    angle = 2 * np.pi * np.arange(segments) / segments
    return extrude(0.75 * np.column_stack([np.cos(angle), np.sin(angle)]), 2.0)


def house() -> tuple[np.ndarray, np.ndarray]:
    """Walls 2 (x) x 1.5 (y) x 1 under a gable roof whose ridge runs along x at height 1.8."""
    gable = np.array([[-0.75, 0.0], [0.75, 0.0], [0.75, 1.0], [0.0, 1.8], [-0.75, 1.0]])
    vertices, faces = extrude(gable, 2.0, axes=(1, 2, 0))
    return vertices - [1.0, 0.0, 0.0], faces


SHAPES = {"box": box, "pyramid": pyramid, "cylinder": cylinder, "house": house}


def tabletop_meshes() -> list[tuple[str, np.ndarray, np.ndarray]]:
    """The tabletop scene's objects, placed: (name, vertices, faces), object labels in this order."""
    placed = []
    for name, offset in TABLETOP:
        vertices, faces = SHAPES[name]()
        placed.append((name, vertices + offset * ACROSS, faces))
    return placed


def _mesh_cloud(meshes: list[tuple[np.ndarray, np.ndarray]], name: str) -> Cloud:
    vertices = np.vstack([v for v, _ in meshes])
    offsets = np.cumsum([0] + [len(v) for v, _ in meshes])
    faces = np.vstack([f + o for (_, f), o in zip(meshes, offsets)])
    attrs = {}
    if len(meshes) > 1:
        attrs["object"] = np.repeat(np.arange(len(meshes), dtype=np.int32), [len(v) for v, _ in meshes])
    return Cloud(vertices, faces=faces, attrs=attrs, name=name)


def _scan_cloud(meshes: list[tuple[np.ndarray, np.ndarray]], name: str, **options) -> Cloud:
    return scan_scene(meshes, **CAMERA, **options).to_cloud(name=name)


def build(out_dir: Path = HERE) -> dict[str, Path]:
    """Write every mesh and scan under ``out_dir``; returns {relative name: path}."""
    out_dir = Path(out_dir)
    written: dict[str, Path] = {}

    def save(cloud: Cloud, relative: str, float32: bool) -> None:
        path = out_dir / relative
        save_ply(cloud, path, float32=float32)
        written[relative] = path

    for name, make in SHAPES.items():
        mesh = make()
        save(_mesh_cloud([mesh], name), f"meshes/{name}.ply", float32=False)
        save(_scan_cloud([mesh], name, distance=SINGLE_DISTANCE), f"scans/{name}.ply", float32=True)
    save(_scan_cloud([box()], "box_noisy", distance=SINGLE_DISTANCE, **NOISY_BOX), "scans/box_noisy.ply",
         float32=True)
    scene = [(v, f) for _, v, f in tabletop_meshes()]
    save(_mesh_cloud(scene, "tabletop"), "meshes/tabletop.ply", float32=False)
    save(_scan_cloud(scene, "tabletop", distance=TABLETOP_DISTANCE, table=True, table_size=TABLE_SIZE),
         "scenes/tabletop.ply", float32=True)
    return written


def main(argv: list[str]) -> int:
    out_dir = Path(argv[1]) if len(argv) > 1 else HERE
    for relative, path in build(out_dir).items():
        print(f"{relative:24s} {path.stat().st_size / 1024:8.1f} kB")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
