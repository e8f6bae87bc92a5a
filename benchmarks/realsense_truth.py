# SPDX-License-Identifier: BSD-3-Clause
"""Completion on the real RealSense frames against registered YCB meshes: ``python -m benchmarks.realsense_truth``.

The four frames (``rgbd-realsense/*-depth.png``) show four objects whose complete meshes are in
``../shared/data/meshes/``: the cracker box, the soup can, the mustard bottle and the drill (YCB's
Google 16k scans of the same physical objects). Each is registered once to its frame
(``--register``, about 10 s an object; poses and fit statistics in ``realsense_poses.json``), then
each run scores the chain's layer that holds the object (found by its mark in
``realsense_objects.json``, as :mod:`benchmarks.realsense_objects` does) against the posed mesh:
F-score at 1 % of the mesh's bbox diagonal and Chamfer-L1, for the layer's observed points (the
scan) and for the whole layer (the completion).

Registration (independent of the chain's separation): the points above the table plane within
1.3 bounding radii of the mark; the mesh stood on the table on each of its six axes at twelve
yaws; point-to-plane ICP (open3d) from those points to the mesh at 20 mm, then 6 mm, then 3 mm
correspondence distance; the pose kept where most points lie within 4 mm of the mesh, less twice
the share of mesh points in space the camera saw empty (over 1 cm in front of the observed depth)
and under the table. The truth is only as good as the fit: the table shows each pose's median
distance of the inliers and the share of the mesh in seen-empty space.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Sequence

import numpy as np

from benchmarks.cases import load_object
from benchmarks.realsense_objects import MARKS, score_frame
from benchmarks.separation import SHARED_SCANS

HERE = Path(__file__).resolve().parent
POSES = HERE / "realsense_poses.json"
CHAIN = HERE.parent / "samples" / "chains" / "tabletop-complete.mlx"
REGISTER_CHAIN = HERE.parent / "samples" / "chains" / "tabletop.mlx"  # only its support plane is used
#: the frames' objects that have a complete mesh, under ``../shared/data/meshes/``
MESHES = {"cracker box": "003_cracker_box.ply", "soup can": "005_tomato_soup_can.ply",
          "mustard bottle": "006_mustard_bottle.ply", "drill": "dev/035_power_drill.ply"}
#: mesh samples scored against (the completion benchmark's count)
GT_SAMPLES = 16384
INLIER, SEEN_EMPTY_SLACK, BELOW_SLACK = 0.004, 0.01, 0.005  # metres


def _axis_rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    axis = axis / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def _turn_onto(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """A rotation (3, 3) taking unit vector ``a`` onto unit vector ``b``."""
    v, c = np.cross(a, b), float(a @ b)
    if np.linalg.norm(v) < 1e-9:
        if c > 0:
            return np.eye(3)
        other = np.array([1.0, 0, 0]) if abs(a[0]) < 0.9 else np.array([0, 1.0, 0])
        return _axis_rotation(np.cross(a, other), np.pi)
    k = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + k + k @ k / (1 + c)


class _Frame:
    """A depth frame's depth image (h, w) in metres and pinhole intrinsics, for seen-empty tests."""

    def __init__(self, points: np.ndarray, pixels: np.ndarray, grid: tuple[int, int], intrinsics: Sequence[float]):
        self.width, self.height = grid
        self.fx, self.fy, self.cx, self.cy = intrinsics
        self.depth = np.zeros(self.width * self.height)
        self.depth[pixels] = points[:, 2]
        self.depth = self.depth.reshape(self.height, self.width)

    def seen_empty(self, points: np.ndarray) -> np.ndarray:
        """(m,) bool: in front of the observed depth at its pixel by more than SEEN_EMPTY_SLACK."""
        z = np.maximum(points[:, 2], 1e-9)
        u = np.round(points[:, 0] / z * self.fx + self.cx).astype(np.int64)
        v = np.round(points[:, 1] / z * self.fy + self.cy).astype(np.int64)
        inside = (u >= 0) & (u < self.width) & (v >= 0) & (v < self.height) & (points[:, 2] > 0)
        observed = np.where(inside, self.depth[np.clip(v, 0, self.height - 1), np.clip(u, 0, self.width - 1)], 0.0)
        return inside & (observed > 0) & (points[:, 2] < observed - SEEN_EMPTY_SLACK)


def _fit(pose: np.ndarray, samples: np.ndarray, crop: np.ndarray, tree, frame: _Frame, plane: np.ndarray) -> tuple[float, dict]:
    """Score of a mesh->camera ``pose`` (4, 4) and its statistics."""
    inverse = np.linalg.inv(pose)
    distance = tree.query(crop @ inverse[:3, :3].T + inverse[:3, 3])[0]
    posed = samples @ pose[:3, :3].T + pose[:3, 3]
    inliers = float((distance < INLIER).mean())
    seen_empty = float(frame.seen_empty(posed).mean())
    below = float((posed @ plane[:3] + plane[3] < -BELOW_SLACK).mean())
    close = distance[distance < INLIER]
    return inliers - 2 * seen_empty - 2 * below, {
        "inliers": round(inliers, 4), "median_mm": round(float(np.median(close)) * 1000, 2) if len(close) else None,
        "seen_empty": round(seen_empty, 4), "below_table": round(below, 4), "points": int(len(crop))}


def register(points: np.ndarray, pixels: np.ndarray, grid: tuple[int, int], intrinsics: Sequence[float],
             plane: np.ndarray, mark: Sequence[float], vertices: np.ndarray, faces: np.ndarray,
             seed: int = 0) -> tuple[np.ndarray, dict]:
    """Pose (4, 4, mesh -> camera) of a mesh in a depth frame, and its fit statistics.

    ``points`` (n, 3) in the camera frame with their row-major ``pixels`` (n,) in a ``grid``
    (width, height) image; ``plane`` (4,) the table, normal towards the camera; ``mark`` (u, v) a
    pixel on the object; ``vertices`` (v, 3) and ``faces`` (f, 3) the mesh, in metres.
    """
    import open3d as o3d
    from scipy.spatial import cKDTree

    from symfilter.measure.scanner import sample_surface

    reg = o3d.pipelines.registration
    plane = np.asarray(plane, dtype=np.float64)
    normal, offset = plane[:3], plane[3]
    frame = _Frame(points, pixels, grid, intrinsics)
    samples = sample_surface(vertices, faces, n=20000, seed=seed)
    sample_normals = _sample_normals(samples, vertices, faces)
    radius = 0.5 * float(np.linalg.norm(np.ptp(samples, axis=0)))
    over_table = points @ normal + offset > BELOW_SLACK
    above = points[over_table]
    u, v = pixels % grid[0], pixels // grid[0]
    seen = points[np.argmin(np.where(over_table, (u - mark[0]) ** 2 + (v - mark[1]) ** 2, np.inf))]
    centre = seen + seen / np.linalg.norm(seen) * 0.5 * radius  # the object lies behind its seen front
    crop = above[np.linalg.norm(above - centre, axis=1) < 1.3 * radius]
    source = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(crop))
    coarse_source = source.voxel_down_sample(0.004)
    target = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(samples))
    target.normals = o3d.utility.Vector3dVector(sample_normals)
    coarse_target = target.select_by_index(np.arange(0, len(samples), 5))
    tree = cKDTree(samples)
    coarse_tree = cKDTree(np.asarray(coarse_target.points))
    mesh_centre = samples.mean(axis=0)
    on_plane = centre - (centre @ normal + offset) * normal
    point_to_plane = reg.TransformationEstimationPointToPlane()
    stop = reg.ICPConvergenceCriteria(max_iteration=30)
    starts = []
    for up in np.vstack([np.eye(3), -np.eye(3)]):
        for yaw in np.arange(12) * np.pi / 6:
            rotation = _axis_rotation(normal, yaw) @ _turn_onto(up, normal)
            lowest = float(((samples - mesh_centre) @ rotation.T @ normal).min())
            pose = np.eye(4)
            pose[:3, :3] = rotation
            pose[:3, 3] = on_plane - lowest * normal - rotation @ mesh_centre
            fitted = np.linalg.inv(pose)
            for distance in (0.02, 0.006):
                fitted = reg.registration_icp(coarse_source, coarse_target, distance, fitted, point_to_plane, stop).transformation
            pose = np.linalg.inv(fitted)
            starts.append((_fit(pose, samples[::5], np.asarray(coarse_source.points), coarse_tree, frame, plane)[0], pose))
    starts.sort(key=lambda s: -s[0])
    best = None
    for _, pose in starts[:3]:  # the three best starts, refined on every point
        fitted = reg.registration_icp(source, target, 0.003, np.linalg.inv(pose), point_to_plane, stop).transformation
        pose = np.linalg.inv(fitted)
        score, stats = _fit(pose, samples, crop, tree, frame, plane)
        if best is None or score > best[0]:
            best = (score, pose, stats)
    return best[1], best[2]


def _sample_normals(samples: np.ndarray, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """The normal (m, 3) of each sample's nearest mesh face centre (for point-to-plane ICP)."""
    from scipy.spatial import cKDTree

    corners = vertices[faces]
    normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-300)
    return normals[cKDTree(corners.mean(axis=1)).query(samples)[1]]


def _load_mesh(meshes: Path, name: str) -> tuple[np.ndarray, np.ndarray]:
    """The mesh of a frame's object, read as the completion benchmark reads its objects."""
    path = meshes / MESHES[name]
    return load_object(path.stem, str(path))


def _frames(data: Path):
    from symfilter.plugin.io import load_scan

    for frame, marks in json.loads(MARKS.read_text()).items():
        yield frame, marks, load_scan(data / "rgbd-realsense" / f"{frame}-depth.png")


def register_all(data: Path = SHARED_SCANS, meshes: Path | None = None) -> dict:
    """Poses of every mesh object in every frame: {frame: {object: {"pose": 4x4 list, stats...}}}."""
    from symfilter.plugin.engine import Engine
    from symfilter.plugin.mlx import read_mlx

    meshes = meshes or data.parent / "meshes"
    camera = json.loads((data / "rgbd-realsense" / "camera_params.json").read_text())
    intrinsics = (camera["fx"], camera["fy"], camera["x_offset"], camera["y_offset"])
    engine = Engine(read_mlx(REGISTER_CHAIN))
    poses: dict = {}
    for frame, marks, cloud in _frames(data):
        support = [layer for layer in engine.run(cloud).layers if layer.role == "support"][0]
        plane = np.asarray(support.meta["support_plane"])
        grid = tuple(int(g) for g in cloud.meta["grid"])
        poses[frame] = {}
        for name in MESHES:
            if name in marks:
                vertices, faces = _load_mesh(meshes, name)
                pose, stats = register(cloud.points, cloud.attrs["pixel"], grid, intrinsics, plane, marks[name],
                                       vertices, faces)
                poses[frame][name] = {"pose": np.round(pose, 6).tolist(), **stats}
                print(frame, name, stats, file=sys.stderr)
    return poses


def run(chain: Path = CHAIN, data: Path = SHARED_SCANS, meshes: Path | None = None,
        poses_path: Path = POSES) -> list[dict]:
    """One row per posed object: its layer, apart, completed, and scan / chain metrics."""
    from symfilter.measure.metrics import evaluate
    from symfilter.measure.scanner import sample_surface
    from symfilter.plugin.engine import Engine
    from symfilter.plugin.mlx import read_mlx

    meshes = meshes or data.parent / "meshes"
    poses = json.loads(poses_path.read_text())
    engine = Engine(read_mlx(chain))
    rows = []
    for frame, marks, cloud in _frames(data):
        layers = engine.run(cloud).layers
        found = {r["object"]: r for r in score_frame(layers, marks, int(cloud.meta["grid"][0]))}
        by_name = {layer.name: layer for layer in layers}
        for name, truth in poses.get(frame, {}).items():
            vertices, faces = _load_mesh(meshes, name)
            pose = np.asarray(truth["pose"])
            posed = vertices @ pose[:3, :3].T + pose[:3, 3]
            gt = sample_surface(posed, faces, n=GT_SAMPLES, seed=0)
            hit = found[name]
            layer = by_name.get(hit["layer"]) if hit["layer"] else None
            row = {"frame": frame, "object": name, "layer": hit["layer"], "apart": hit["apart"],
                   "completed": hit["completed"], "fit_median_mm": truth["median_mm"],
                   "fit_seen_empty": truth["seen_empty"]}
            if layer is not None:
                observed = layer.attr("synthesized", 0, np.uint8) == 0
                for key, points in (("scan", layer.points[observed]), ("chain", layer.points)):
                    m = evaluate(points, gt, gt_mesh=(posed, faces))
                    row[f"{key}_f"], row[f"{key}_cd"] = m["fscore"], m["chamfer_l1_rel"]
                    row[f"{key}_precision"], row[f"{key}_recall"] = m["precision"], m["recall"]
            rows.append(row)
    return rows


def markdown(rows: list[dict], chain_name: str) -> str:
    """Per object, then medians over the objects apart and over those completed."""
    def f(x):
        return "–" if x is None else f"{x:.3f}"
    lines = [f"| frame | object | layer | apart | completed | F@1 % scan | F@1 % `{chain_name}` | CD-L1 scan | "
             f"CD-L1 chain | precision chain | fit: median mm, seen empty |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['frame']} | {r['object']} | {r['layer'] or 'none'} | {'yes' if r['apart'] else 'no'} | "
                     f"{'yes' if r['completed'] else 'no'} | {f(r.get('scan_f'))} | {f(r.get('chain_f'))} | "
                     f"{f(r.get('scan_cd'))} | {f(r.get('chain_cd'))} | {f(r.get('chain_precision'))} | "
                     f"{r['fit_median_mm']}, {r['fit_seen_empty']:.3f} |")
    lines += ["", "| objects | count | median F@1 % scan | median F@1 % chain | sum of F changes | better / worse (> 0.02) |",
              "|---|---|---|---|---|---|"]
    for label, keep in (("apart", lambda r: r["apart"]), ("apart and completed", lambda r: r["apart"] and r["completed"]),
                        ("in a layer", lambda r: "scan_f" in r)):
        chosen = [r for r in rows if "scan_f" in r and keep(r)]
        if not chosen:
            continue
        scan, done = np.array([r["scan_f"] for r in chosen]), np.array([r["chain_f"] for r in chosen])
        change = done - scan
        lines.append(f"| {label} | {len(chosen)} | {np.median(scan):.3f} | {np.median(done):.3f} | {change.sum():+.3f} | "
                     f"{int((change > 0.02).sum())} / {int((change < -0.02).sum())} |")
    return "\n".join(lines) + "\n"


def mesh_mirrors(samples: np.ndarray, count: int = 3, directions: int = 3000) -> list[tuple[np.ndarray, float, float]]:
    """A mesh's best ``count`` distinct mirror planes through its centroid, from ``directions`` normals
    on a Fibonacci sphere: (unit normal (3,), offset d, mean distance of the mirrored samples (m, 3) to
    the samples as a share of their bbox diagonal)."""
    from scipy.spatial import cKDTree

    centre, tree, probe = samples.mean(axis=0), cKDTree(samples), samples[::8]
    k = np.arange(directions) + 0.5
    polar, turn = np.arccos(1 - k / directions), np.pi * (1 + 5 ** 0.5) * k  # the upper half sphere
    normals = np.c_[np.cos(turn) * np.sin(polar), np.sin(turn) * np.sin(polar), np.cos(polar)]
    offsets = -normals @ centre
    error = np.array([tree.query(probe - 2 * (probe @ n + d)[:, None] * n)[0].mean() for n, d in zip(normals, offsets)])
    kept: list[int] = []
    for c in np.argsort(error):
        if all(abs(normals[c] @ normals[j]) < 0.9 for j in kept):
            kept.append(int(c))
        if len(kept) == count:
            break
    diagonal = float(np.linalg.norm(np.ptp(samples, axis=0)))
    return [(normals[c], float(offsets[c]), float(error[c]) / diagonal) for c in kept]


def true_planes(data: Path = SHARED_SCANS, meshes: Path | None = None, poses_path: Path = POSES,
                slack_factors: Sequence[float] = (1.0, 1.5, 2.0, 3.0)) -> list[dict]:
    """The posed meshes' own best mirror plane judged as ``symmetry-complete`` judges a candidate, on the
    layer ``separate`` cuts (tabletop-complete.mlx's settings) for the box and the bottle when apart:
    its violation, consistency and support before and after the search's own refinement (which fits the
    plane to the points, so the pose's error drops out), at the filter's depth slack times each factor,
    and where the violating mirror images lie (mm in front of the observed depth, px inside the silhouette)."""
    from scipy import ndimage

    from symfilter.filters._evidence import Judge
    from symfilter.filters._planes import FINE_PROBE, VIOLATION_WEIGHT, plane_evidence, reflect, refine_plane
    from symfilter.filters._surface import fit_surface
    from symfilter.filters._view import DepthView
    from symfilter.filters.symmetry_complete import NEIGHBOURS, WORK_POINTS, _oriented_support, surface_slack
    from symfilter.measure.scanner import sample_surface
    from symfilter.plugin import registry
    from symfilter.plugin.engine import Engine
    from symfilter.plugin.mlx import chain_of, read_mlx

    meshes = meshes or data.parent / "meshes"
    poses = json.loads(poses_path.read_text())
    engine = Engine(chain_of(read_mlx(CHAIN).steps[0]))  # tabletop-complete.mlx's separate step only
    rows = []
    for frame, marks, cloud in _frames(data):
        layers = engine.run(cloud).layers
        found = {r["object"]: r for r in score_frame(layers, marks, int(cloud.meta["grid"][0]))}
        by_name = {layer.name: layer for layer in layers}
        for name in ("cracker box", "mustard bottle"):
            if name not in poses.get(frame, {}) or not found[name]["apart"]:
                continue
            layer = by_name[found[name]["layer"]]
            vertices, faces = _load_mesh(meshes, name)
            pose = np.asarray(poses[frame][name]["pose"])
            normal, offset, _ = mesh_mirrors(sample_surface(vertices, faces, n=8000, seed=0), count=1)[0]
            normal_cam = pose[:3, :3] @ normal
            offset_cam = offset - normal_cam @ pose[:3, 3]
            points = layer.points[np.arange(0, len(layer), -(-len(layer) // WORK_POINTS))]
            surface = fit_surface(points, np.zeros(3), NEIGHBOURS)
            slack = surface_slack(surface, registry.get("symmetry-complete").param("tolerance").default)
            probe = np.arange(0, len(points), max(1, len(points) // FINE_PROBE))
            smooth, normals = surface.smooth[probe], surface.normals[probe]
            row = {"frame": frame, "object": name, "slack_mm": slack * 1000, "noise_mm": surface.noise * 1000}
            for factor in slack_factors:
                view = DepthView(points, surface.normals, np.zeros(3), surface.spacing, slack * factor)
                view.ignore_silhouette()
                judge = Judge(view, _oriented_support(layer.meta.get("support_plane"), points), slack * factor)
                refined = refine_plane(judge, smooth, normals, normal_cam, offset_cam, slack * factor,
                                       VIOLATION_WEIGHT, extent=surface.smooth)
                for key, (n, d) in (("true", (normal_cam, offset_cam)), ("refined", refined)):
                    evidence = plane_evidence(judge, smooth, normals, n[None], np.array([d]))
                    row[f"{key}_x{factor:g}"] = (float(evidence.violation[0]), float(evidence.consistency[0]),
                                                 float(evidence.support[0]))
                if factor == 1.0:
                    mirrored = reflect(smooth, refined[0][None], np.array([refined[1]]))[0]
                    _, _, violation = judge.classify(mirrored, None)
                    local, uv, _ = view._project(mirrored[violation > 0])
                    cells = np.clip(view._cells(uv), 0, np.array(view.shape) - 1)
                    inside = ndimage.distance_transform_edt(np.pad(view.mask, 1))[1:-1, 1:-1][cells[:, 0], cells[:, 1]]
                    front = view.near[cells[:, 0], cells[:, 1]] - np.linalg.norm(local, axis=1)
                    row.update(violators=float((violation > 0).mean()), front_mm=float(np.median(front)) * 1000,
                               inside_px=float(np.median(inside)))
            rows.append(row)
    return rows


def planes_markdown(rows: list[dict]) -> str:
    """One line per object: the true plane's and the refined plane's violation at each slack factor."""
    factors = sorted({float(k.split("_x")[1]) for r in rows for k in r if k.startswith("refined_x")})
    head = " | ".join(f"violation ×{f:g} true / refined" for f in factors)
    lines = [f"| frame | object | slack mm (noise mm) | {head} | consistency ×1 refined | violators: mm in front, px inside |",
             "|---|---|---|" + "---|" * len(factors) + "---|---|"]
    for r in rows:
        cells = " | ".join(f"{r[f'true_x{f:g}'][0]:.3f} / {r[f'refined_x{f:g}'][0]:.3f}" for f in factors)
        lines.append(f"| {r['frame']} | {r['object']} | {r['slack_mm']:.1f} ({r['noise_mm']:.2f}) | {cells} | "
                     f"{r['refined_x1'][1]:.3f} | {r['front_mm']:.1f}, {r['inside_px']:.1f} |")
    return "\n".join(lines) + "\n"


def picture(poses: dict, out: Path, data: Path = SHARED_SCANS, meshes: Path | None = None) -> Path:
    """The colour frames with each posed mesh's vertices drawn over them (2 x 2), to check the truth by eye."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    meshes = meshes or data.parent / "meshes"
    camera = json.loads((data / "rgbd-realsense" / "camera_params.json").read_text())
    fx, fy, cx, cy = camera["fx"], camera["fy"], camera["x_offset"], camera["y_offset"]
    colours = dict(zip(MESHES, ("cyan", "lime", "blue", "magenta")))
    figure, axes = plt.subplots(2, 2, figsize=(12.8, 9.6))
    for ax, (frame, objects) in zip(axes.ravel(), poses.items()):
        ax.imshow(plt.imread(data / "rgbd-realsense" / f"{frame}-color.png"))
        for name, truth in objects.items():
            vertices, _ = _load_mesh(meshes, name)
            pose = np.asarray(truth["pose"])
            posed = vertices[::2] @ pose[:3, :3].T + pose[:3, 3]
            ax.scatter(posed[:, 0] / posed[:, 2] * fx + cx, posed[:, 1] / posed[:, 2] * fy + cy, s=1.0,
                       c=colours[name], alpha=0.5, linewidths=0)
        ax.set_title(frame)
        ax.set_axis_off()
    figure.tight_layout()
    figure.savefig(out, dpi=60)
    plt.close(figure)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.realsense_truth", description=__doc__.splitlines()[0])
    p.add_argument("--data", type=Path, default=SHARED_SCANS, help="the real-scans folder")
    p.add_argument("--chain", type=Path, default=CHAIN)
    p.add_argument("--poses", type=Path, default=POSES)
    p.add_argument("--register", action="store_true", help="register the meshes again and write --poses")
    p.add_argument("--out", type=Path, default=HERE / "realsense_truth.md")
    p.add_argument("--picture", type=Path, help="also draw the posed meshes over the colour frames (PNG)")
    p.add_argument("--true-planes", action="store_true",
                   help="also judge the meshes' own mirror planes on the layers (appended to --out)")
    args = p.parse_args(argv)
    meshes = args.data.parent / "meshes"
    if not (args.data / "rgbd-realsense").is_dir() or not all((meshes / m).is_file() for m in MESHES.values()):
        print(f"skipped: no RealSense frames or meshes under {args.data.parent}", file=sys.stderr)
        return 0
    if args.register:
        args.poses.write_text(json.dumps(register_all(args.data, meshes), indent=1) + "\n")
    if args.picture:
        picture(json.loads(args.poses.read_text()), args.picture, args.data, meshes)
    chain = args.chain.resolve()
    shown = chain.relative_to(HERE.parent) if chain.is_relative_to(HERE.parent) else chain
    table = markdown(run(chain, args.data, meshes, args.poses), chain.name)
    if args.true_planes:
        table += ("\nThe meshes' own best mirror plane on the layers (`--true-planes`; see `true_planes`), at "
                  "`symmetry-complete`'s depth slack times 1, 1.5, 2 and 3; its limit is 0.015:\n\n"
                  + planes_markdown(true_planes(args.data, meshes, args.poses)))
    args.out.write_text("# The RealSense frames against registered meshes\n\nWritten by `python -m "
                        f"benchmarks.realsense_truth --chain {shown}{' --true-planes' if args.true_planes else ''}`. See the module's docstring for how the "
                        "meshes were posed.\n\n" + table)
    print(table, end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
