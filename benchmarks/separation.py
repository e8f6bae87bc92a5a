# SPDX-License-Identifier: BSD-3-Clause
"""Separation benchmark on real Kinect tabletops (mOSD): ``python -m benchmarks.separation``.

Scenes: the mOSD learn split (``learn0..44.pcd``) plus ``test0.pcd`` and ``test33.pcd`` from the shared
data folder. True objects are mOSD's modified labels >= 20, each part its own object (the dataset's
model-free annotation: disjoint parts of one object carry different labels). Per true object the score
is its best IoU with an output object; it is *missed* when that IoU is <= 0.5. An output object that is
no true object's match (IoU > 0.5, a match is unique at that threshold) is *spurious*. Seconds are the
separation alone (the file already read), one thread.

The tuning/reporting split is by scene and fixed here: methods are tuned on the tuning half only,
claims are made on the reporting half (which holds test0 and test33). Never change it.

The four RealSense frames (``rgbd-realsense/*-depth.png``, 640x480, no labels) are timed only.
``--phases`` re-runs the convexity methods with their voxel grid shifted by fractions of a patch, to
show how much a score owes to where the grid happens to fall.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # "one core", as the issue measures

import argparse  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Callable, Sequence  # noqa: E402

import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent
SHARED_SCANS = HERE.parent.parent / "shared" / "data" / "real-scans"

#: mOSD learn-set categories (mOSD_README.md), scene numbers inclusive
CATEGORIES = {"boxes": range(0, 17), "stacked": range(17, 25), "occluded": range(25, 33),
              "cylinders": range(33, 45)}
TEST_SCENES = {"test0": "boxes", "test33": "cylinders"}


@dataclass(frozen=True)
class Scene:
    name: str
    category: str
    half: str
    relative_path: str


def scenes() -> list[Scene]:
    """Every scene with its category and half: within a category, even scene numbers tune and odd
    ones report; test0 and test33 report."""
    found = [Scene(f"learn{i}", category, "tuning" if i % 2 == 0 else "reporting", f"mosd-learn/learn{i}.pcd")
             for category, numbers in CATEGORIES.items() for i in numbers]
    found += [Scene(name, category, "reporting", f"{name}.pcd") for name, category in TEST_SCENES.items()]
    return found


@dataclass
class SceneScore:
    scene: Scene
    best_iou: list[float]
    outputs: int
    spurious: int
    seconds: float
    cpu_seconds: float = float("nan")

    @property
    def missed(self) -> int:
        return sum(iou <= 0.5 for iou in self.best_iou)


def true_objects(labels: np.ndarray) -> np.ndarray:
    """The (n,) object id of every point: the mOSD label for labels >= 20, -1 for table and holes."""
    return np.where(labels >= 20, labels, -1)


def score_scene(truth: np.ndarray, predicted: np.ndarray) -> tuple[list[float], int, int]:
    """Best IoU per true object, output count and spurious count.

    ``truth`` and ``predicted`` are (n,) int ids over the same points, -1 for none.
    """
    true_ids = np.unique(truth[truth >= 0])
    out_ids = np.unique(predicted[predicted >= 0])
    if not len(true_ids):
        return [], len(out_ids), len(out_ids)
    both = (truth >= 0) & (predicted >= 0)
    t = np.searchsorted(true_ids, truth[both])
    p = np.searchsorted(out_ids, predicted[both])
    intersection = np.zeros((len(true_ids), max(len(out_ids), 1)))
    np.add.at(intersection, (t, p), 1)
    true_sizes = np.array([(truth == i).sum() for i in true_ids], float)
    out_sizes = np.array([(predicted == i).sum() for i in out_ids], float) if len(out_ids) else np.zeros(1)
    iou = intersection / (true_sizes[:, None] + out_sizes[None, :] - intersection)
    matched = (iou > 0.5).any(axis=0).sum() if len(out_ids) else 0
    return iou.max(axis=1).tolist(), len(out_ids), int(len(out_ids) - matched)


def predicted_ids(layers, n: int) -> np.ndarray:
    """(n,) output object id per input point from separate's layers (via the ``point_id`` attribute), or
    from a reference method's :class:`Labels`."""
    if isinstance(layers, Labels):
        return layers.ids
    ids = np.full(n, -1, dtype=np.int64)
    if not isinstance(layers, list):
        return ids
    objects = [layer for layer in layers if layer.role == "object"]
    for number, layer in enumerate(objects):
        ids[layer.attrs["point_id"]] = number
    return ids


def separate_with(**options) -> Callable:
    from symfilter.filters import separate

    return lambda cloud: separate(cloud, **options)


@dataclass(frozen=True)
class Labels:
    """What a reference method outside ``separate`` returns: (n,) output object id per point (-1 none) and
    the seconds of its segmentation alone (its own clock, without process start and file I/O)."""

    ids: np.ndarray
    seconds: float


class Unavailable(RuntimeError):
    """A reference method that cannot run here (PCL absent, the driver does not build); the message says why."""


#: PCL's LCCP settings: the example program's defaults (pcl/examples/segmentation/example_lccp_segmentation.cpp:
#: voxel 0.0075 m, seed 0.03 m, colour / spatial / normal importance 0 / 1 / 4, concavity 10 deg, smoothness
#: 0.1, no extended convexity, no sanity criterion, no small-segment merging) and the issue's tuned ones (voxel
#: 0.005, seed 0.015, concavity 20 deg, sanity on; its "smoothness 20" read as the example's ``-smooth``,
#: the minimum segment size in supervoxels). Plane out by RANSAC at 1 cm first, as for every method of the issue;
#: then, as tabletop.mlx's min_cluster_size, segments of fewer than LCCP_MIN_POINTS points are no object.
LCCP_SETTINGS = {
    "lccp-pcl": dict(voxel=0.0075, seed=0.03, color=0.0, spatial=1.0, normal=4.0, concavity=10.0, smoothness=0.1,
                     k_factor=0, min_segment=0, sanity=0, plane_distance=0.01),
    "lccp-pcl-tuned": dict(voxel=0.005, seed=0.015, color=0.0, spatial=1.0, normal=4.0, concavity=20.0,
                           smoothness=0.1, k_factor=0, min_segment=20, sanity=1, plane_distance=0.01),
}
LCCP_SOURCE = HERE / "lccp" / "lccp_driver.cpp"
#: separate's settings in samples/chains/tabletop.mlx (the other parameters at their defaults)
TABLETOP = dict(split="convexity", min_cluster_size=220)
LCCP_MIN_POINTS = TABLETOP["min_cluster_size"]


def lccp_driver(out: Path = HERE / "out" / "lccp_driver") -> Path:
    """The PCL LCCP driver, built by ``benchmarks/lccp/build.sh`` when missing or older than its source."""
    import shutil
    import subprocess

    if out.is_file() and out.stat().st_mtime >= LCCP_SOURCE.stat().st_mtime:
        return out
    if shutil.which("pkg-config") is None or subprocess.run(["pkg-config", "--exists", "pcl_segmentation"]).returncode:
        raise Unavailable("PCL is absent (no pkg-config pcl_segmentation; Debian: apt-get install libpcl-dev)")
    built = subprocess.run(["bash", str(HERE / "lccp" / "build.sh"), str(out)], capture_output=True, text=True)
    if built.returncode:  # PCL is there: a build that fails is a defect, not a reason to skip
        lines = (built.stderr or built.stdout).strip().splitlines()
        raise RuntimeError(f"the LCCP driver did not build: {lines[-1] if lines else 'no output'}")
    return out


def lccp_with(name: str, driver: Path | None = None) -> Callable:
    """A runner of PCL's LCCP (``LCCP_SETTINGS[name]``) through the C++ driver (built when None); raises
    :class:`Unavailable`."""
    import subprocess
    import tempfile

    driver, settings = driver or lccp_driver(), LCCP_SETTINGS[name]
    order = ("voxel", "seed", "color", "spatial", "normal", "concavity", "smoothness", "k_factor", "min_segment",
             "sanity", "plane_distance")

    def run_lccp(cloud) -> Labels:
        colours = np.zeros((len(cloud), 3), np.uint8) if cloud.colors is None else \
            np.clip(np.rint(cloud.colors * 255.0), 0, 255).astype(np.uint8)
        with tempfile.TemporaryDirectory() as folder:
            source, target = Path(folder) / "in.bin", Path(folder) / "out.bin"
            with open(source, "wb") as stream:
                stream.write(np.uint64(len(cloud)).tobytes())
                stream.write(np.ascontiguousarray(cloud.points, dtype=np.float32).tobytes())
                stream.write(np.ascontiguousarray(colours).tobytes())
            done = subprocess.run([str(driver), str(source), str(target), *(str(settings[k]) for k in order)],
                                  capture_output=True, text=True)
            if done.returncode:
                raise RuntimeError(f"{driver.name} exited {done.returncode}: {done.stderr.strip()[-300:]}")
            data = target.read_bytes()
        if len(data) != 4 * len(cloud) + 8:
            raise RuntimeError(f"{driver.name} wrote {len(data)} bytes for {len(cloud)} points")
        ids = np.frombuffer(data[:4 * len(cloud)], dtype=np.int32).astype(np.int64)
        _, inverse, counts = np.unique(ids, return_inverse=True, return_counts=True)
        ids[(counts < LCCP_MIN_POINTS)[inverse.reshape(-1)] & (ids >= 0)] = -1
        return Labels(ids, float(np.frombuffer(data[4 * len(cloud):], dtype=np.float64)[0]))

    return run_lccp


#: name -> (description, how to separate a Cloud). ``baseline`` is today's defaults, which are also the
#: settings of samples/chains/scene-kinect.mlx.
METHODS: dict[str, tuple[str, Callable[[], Callable]]] = {
    "baseline": ("separate, plane + Euclidean clusters (defaults = scene-kinect.mlx)", lambda: separate_with()),
    "convexity": ("separate split=convexity, min_cluster_size=220 (tabletop.mlx)",
                  lambda: separate_with(**TABLETOP)),
    "whole": ("the same with join_revolved=True (tabletop-complete.mlx: whole objects for completion)",
              lambda: separate_with(**TABLETOP, join_revolved=True)),
    "lccp-pcl": ("reference: PCL 1.13's LCCP, the example's defaults (C++ driver benchmarks/lccp/; needs libpcl-dev); "
                 f"segments under {LCCP_MIN_POINTS} points dropped, as for tabletop.mlx",
                 lambda: lccp_with("lccp-pcl")),
    "lccp-pcl-tuned": ("reference: PCL's LCCP with the issue's tuned settings (voxel 5 mm, seed 15 mm, concavity "
                       "20 deg, sanity criterion, segments of at least 20 supervoxels)",
                       lambda: lccp_with("lccp-pcl-tuned")),
}


def realsense_frames(data: Path = SHARED_SCANS) -> list[Scene]:
    """The unlabelled 640x480 RealSense frames, timed only."""
    return [Scene(path.name.removesuffix("-depth.png"), "realsense", "timing", str(path.relative_to(data)))
            for path in sorted((data / "rgbd-realsense").glob("*-depth.png"))]


def with_phase(phase: float, runner: Callable) -> Callable:
    """``runner`` with the convexity split's voxel grid shifted by ``phase`` of a patch."""
    import functools

    from symfilter.filters import _segment

    def shifted(cloud):
        original = _segment.voxel_patches
        _segment.voxel_patches = functools.partial(original, phase=phase)
        try:
            return runner(cloud)
        finally:
            _segment.voxel_patches = original

    return shifted


def run(methods: Sequence[str], halves: Sequence[str], data: Path = SHARED_SCANS,
        report: Callable[[str], None] = print, phases: Sequence[float] = (),
        timing: bool = True) -> dict[str, list[SceneScore]]:
    """Score every method on every scene of ``halves`` (and time it on the RealSense frames when
    ``timing``); scenes are read once. Each of ``phases`` adds a method ``NAME@PHASE`` per convexity
    method."""
    from symfilter.plugin.io import load_scan

    chosen = [s for s in scenes() if s.half in halves] + (realsense_frames(data) if timing else [])
    runners = {}
    for name in methods:
        try:
            runners[name] = METHODS[name][1]()
        except Unavailable as why:
            report(f"skipped {name}: {why}")
    for phase in phases:
        for name in methods:
            if "convexity" in name:
                runners[f"{name}@{phase:g}"] = with_phase(phase, runners[name])
    results: dict[str, list[SceneScore]] = {name: [] for name in runners}
    for scene in chosen:
        cloud = load_scan(data / scene.relative_path)
        cloud = cloud.with_attrs(point_id=np.arange(len(cloud), dtype=np.int64))
        labelled = "label" in cloud.attrs
        truth = true_objects(cloud.attrs["label"]) if labelled else None
        work = cloud.replace(attrs={"point_id": cloud.attrs["point_id"]})  # no ground truth inside the method
        for name, separate in runners.items():
            start, start_cpu = time.perf_counter(), time.process_time()
            try:
                layers = separate(work)
            except Exception as error:  # one failing scene is scored as finding nothing, not the end of the run
                report(f"{scene.name:8s} {scene.half:9s} {name:10s} failed: {type(error).__name__}: {error}")
                layers = Labels(np.full(len(cloud), -1, dtype=np.int64), float("nan"))
            seconds, cpu = time.perf_counter() - start, time.process_time() - start_cpu
            if isinstance(layers, Labels) and np.isfinite(layers.seconds):  # a reference method: its own clock
                seconds = cpu = layers.seconds
            if not labelled:
                results[name].append(SceneScore(scene, [], 0, 0, seconds, cpu))
                report(f"{scene.name:8s} {scene.half:9s} {name:10s} {seconds:.2f} s (cpu {cpu:.2f} s)")
                continue
            best, outputs, spurious = score_scene(truth, predicted_ids(layers, len(cloud)))
            score = SceneScore(scene, best, outputs, spurious, seconds, cpu)
            results[name].append(score)
            report(f"{scene.name:8s} {scene.half:9s} {name:10s} mean best-IoU {np.mean(best):.3f} "
                   f"missed {score.missed}/{len(best)} spurious {spurious} {seconds:.2f} s (cpu {cpu:.2f} s)")
    return results


def summary_rows(results: dict[str, list[SceneScore]]) -> list[dict]:
    """One row per (half, method, category), plus an ``all`` row per half and method."""
    rows = []
    for name, scores in results.items():
        for half in ("tuning", "reporting"):
            in_half = [s for s in scores if s.scene.half == half]
            if not in_half:
                continue
            groups = {"all": in_half}
            for category in CATEGORIES:
                groups[category] = [s for s in in_half if s.scene.category == category]
            groups["test0+test33"] = [s for s in in_half if s.scene.name in TEST_SCENES]
            for group, members in groups.items():
                if not members:
                    continue
                ious = [iou for s in members for iou in s.best_iou]
                rows.append(dict(half=half, method=name, group=group, scenes=len(members), objects=len(ious),
                                 mean_best_iou=float(np.mean(ious)) if ious else float("nan"),
                                 missed=sum(s.missed for s in members),
                                 spurious=sum(s.spurious for s in members),
                                 spurious_per_scene=sum(s.spurious for s in members) / len(members),
                                 median_seconds=statistics.median(s.seconds for s in members),
                                 median_cpu_seconds=statistics.median(s.cpu_seconds for s in members)))
        frames = [s for s in scores if s.scene.half == "timing"]
        if frames:
            rows.append(dict(half="timing", method=name, group="realsense 640x480", scenes=len(frames), objects=0,
                             mean_best_iou=float("nan"), missed=0, spurious=0, spurious_per_scene=0.0,
                             median_seconds=statistics.median(s.seconds for s in frames),
                             median_cpu_seconds=statistics.median(s.cpu_seconds for s in frames),
                             seconds=[round(s.seconds, 2) for s in frames]))
    return rows


def markdown(rows: list[dict]) -> str:
    lines = ["| half | method | scenes | objects | mean best-IoU | missed | spurious (per scene) "
             "| s/frame (median, wall) | CPU s/frame (median) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if r["half"] == "timing":
            lines.append(f"| {r['half']} | {r['method']} · {r['group']} | {r['scenes']} | – | – | – | – | "
                         f"{r['median_seconds']:.2f} ({', '.join(f'{t:.2f}' for t in r['seconds'])}) | "
                         f"{r['median_cpu_seconds']:.2f} |")
            continue
        lines.append(f"| {r['half']} | {r['method']} · {r['group']} | {r['scenes']} | {r['objects']} | "
                     f"{r['mean_best_iou']:.3f} | {r['missed']} | {r['spurious']} ({r['spurious_per_scene']:.2f}) | "
                     f"{r['median_seconds']:.2f} | {r['median_cpu_seconds']:.2f} |")
    legend = "\n".join(f"- `{name}`: {description}" for name, (description, _) in METHODS.items())
    legend += ("\n- `NAME@PHASE`: NAME with its voxel grid shifted by PHASE of a patch (``--phases``)"
               if any("@" in r["method"] for r in rows) else "")
    load = os.getloadavg() if hasattr(os, "getloadavg") else None
    note = (f"\nSeconds: separation alone, one call per frame, wall clock and CPU time of the process, OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS')}, "
            f"{os.cpu_count()} cores, load average at the end {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f} "
            "(1 / 5 / 15 min).\n" if load else "")
    return "\n".join(lines) + "\n\n" + legend + "\n" + note


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.separation", description=__doc__.splitlines()[0])
    p.add_argument("--methods", nargs="+", choices=sorted(METHODS), default=list(METHODS))
    p.add_argument("--half", choices=("tuning", "reporting", "both"), default="both")
    p.add_argument("--data", type=Path, default=SHARED_SCANS, help="the real-scans folder")
    p.add_argument("--out", type=Path, default=HERE / "separation.md", help="markdown table to write")
    p.add_argument("--phases", nargs="*", type=float, default=[],
                   help="also run the convexity methods with the voxel grid shifted by these fractions of a patch")
    p.add_argument("--no-timing", dest="timing", action="store_false", help="skip the RealSense frames")
    args = p.parse_args(argv)
    if not (args.data / "mosd-learn").is_dir():
        print(f"skipped: {args.data / 'mosd-learn'} is absent", file=sys.stderr)
        return 0
    halves = ("tuning", "reporting") if args.half == "both" else (args.half,)
    text = markdown(summary_rows(run(args.methods, halves, args.data, phases=args.phases, timing=args.timing)))
    args.out.write_text(text)
    print(text)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
