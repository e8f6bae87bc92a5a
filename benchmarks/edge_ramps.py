# SPDX-License-Identifier: BSD-3-Clause
"""Depth edges, sharp or ramped, on real frames and on our scans: ``python -m benchmarks.edge_ramps``.

Writes ``benchmarks/edge_ramps.md``: for the RealSense frames, mOSD's Kinect frames (test0, test33,
learn5) and a five-object table scene of ours at 1 m (sharp, and smoothed as ``--conditions
stereo-edges`` smooths it), the share of 8-pixel row runs that ramp by the size of their depth change
(:func:`symfilter.measure.edges.ramp_shares_by_change`) and the share of flanked depth steps that ramp
(:func:`~symfilter.measure.edges.flanked_ramp_share`), each on the camera's own pixel grid.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Sequence

import numpy as np

from benchmarks.cases import SHARED_MESHES
from benchmarks.separation import SHARED_SCANS

HERE = Path(__file__).resolve().parent
OUT = HERE / "edge_ramps.md"
#: mOSD's frames (Kinect v1: 640x480, focal 525 px)
MOSD_FRAMES = ("test0", "test33", "mosd-learn/learn5")
KINECT_FOCAL = 525.0
#: the five-object scene: YCB objects and their offsets (metres) on the table
SCENE = (("006_mustard_bottle", (0.0, 0.0)), ("003_cracker_box", (0.2, 0.05)), ("005_tomato_soup_can", (-0.15, 0.1)),
         ("024_bowl", (0.1, -0.2)), ("025_mug", (-0.15, -0.15)))


def realsense_frames(data: Path = SHARED_SCANS) -> list[tuple[str, np.ndarray, float]]:
    """(name, depth (h, w) metres, focal px) of every RealSense depth PNG."""
    import open3d as o3d

    from symfilter.plugin.io import read_intrinsics

    folder = data / "rgbd-realsense"
    intrinsics = read_intrinsics(folder / "camera_params.json")
    scale = float(intrinsics["depth_scale"])
    return [(f"RealSense {path.name[:-len('-depth.png')]}",
             np.asarray(o3d.io.read_image(str(path)), dtype=np.float64) / scale, float(intrinsics["fx"]))
            for path in sorted(folder.glob("*-depth.png"))]


def mosd_frames(data: Path = SHARED_SCANS) -> list[tuple[str, np.ndarray, float]]:
    """(name, depth (480, 640) metres, focal px) of mOSD's organized PCDs (z is the depth)."""
    import open3d as o3d

    frames = []
    for name in MOSD_FRAMES:
        cloud = o3d.io.read_point_cloud(str(data / f"{name}.pcd"), remove_nan_points=False)
        frames.append((f"mOSD {Path(name).name}", np.asarray(cloud.points)[:, 2].reshape(480, 640), KINECT_FOCAL))
    return frames


def scene_depth(meshes_dir: Path = SHARED_MESHES, *, smeared: bool = False) -> np.ndarray:
    """(480, 640) depth (metres, 0 = no hit) of the five-object table scene at 1 m under ``stereo`` noise,
    its small depth steps smoothed as ``stereo-edges`` smooths them when ``smeared``."""
    import open3d as o3d

    from symfilter.measure.scanner import STEREO_EDGE_KEEP, STEREO_EDGE_SMEAR_PX, scan_scene

    meshes = []
    for name, (dx, dy) in SCENE:
        mesh = o3d.io.read_triangle_mesh(str(meshes_dir / f"{name}.ply"))
        vertices = np.asarray(mesh.vertices) + [dx, dy, 0.0]
        vertices[:, 2] -= vertices[:, 2].min()
        meshes.append((vertices, np.asarray(mesh.triangles)))
    scan = scan_scene(meshes, table=True, distance=1.0, elevation_deg=40.0,
                      noise="stereo-correlated", seed=1, edge_smear_px=STEREO_EDGE_SMEAR_PX if smeared else 0.0,
                      edge_keep=STEREO_EDGE_KEEP)
    depth = np.zeros((480, 640))
    depth[scan.pixels[:, 1], scan.pixels[:, 0]] = (scan.points - scan.camera_position) @ scan.extrinsic[2, :3]
    return depth


def measure(frames: list[tuple[str, np.ndarray, float]]) -> list[dict]:
    """One row per frame: the binned run shares and the flanked step share."""
    from symfilter.measure.edges import flanked_ramp_share, ramp_shares_by_change

    rows = []
    for name, depth, focal in frames:
        share, steps = flanked_ramp_share(depth, focal)
        rows.append({"frame": name, "bins": ramp_shares_by_change(depth), "flanked": share, "steps": steps})
    return rows


def markdown(rows: list[dict]) -> str:
    from symfilter.measure.edges import CHANGE_BINS

    mm = [f"{1000 * a:.0f}–{1000 * b:.0f} mm" for a, b in zip(CHANGE_BINS[:-1], CHANGE_BINS[1:])]
    lines = ["# Depth edges: sharp or ramped", "",
             "Written by `python -m benchmarks.edge_ramps`. See the module's docstring for what is counted.", "",
             "| frame | " + " | ".join(f"runs ramping, change {b}" for b in mm) + " | flanked steps ramping (steps) |",
             "|---|" + "---|" * (len(mm) + 1)]
    for row in rows:
        cells = [f"{s:.2f} ({n})" if n else "– (0)" for n, s in row["bins"]]
        lines.append(f"| {row['frame']} | " + " | ".join(cells) + f" | {row['flanked']:.3f} ({row['steps']}) |")
    return "\n".join(lines) + "\n"


def run(data: Path = SHARED_SCANS, meshes: Path = SHARED_MESHES) -> list[dict]:
    frames = realsense_frames(data) + mosd_frames(data)
    frames += [("ours, five objects at 1 m, `stereo`", scene_depth(meshes), KINECT_FOCAL),
               ("ours, the same, `stereo-edges`", scene_depth(meshes, smeared=True), KINECT_FOCAL)]
    return measure(frames)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.edge_ramps", description=__doc__.splitlines()[0])
    p.add_argument("--data", type=Path, default=SHARED_SCANS, help="the real-scans folder")
    p.add_argument("--meshes", type=Path, default=SHARED_MESHES, help="the YCB meshes folder")
    p.add_argument("--out", type=Path, default=OUT)
    args = p.parse_args(argv)
    missing = [str(p) for p in (args.data / "rgbd-realsense", args.data / "test0.pcd", args.meshes) if not p.exists()]
    if missing:
        p.error(f"missing: {' '.join(missing)}")
    text = markdown(run(args.data, args.meshes))
    args.out.write_text(text)
    print(text, end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
