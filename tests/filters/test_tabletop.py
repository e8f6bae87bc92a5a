# SPDX-License-Identifier: BSD-3-Clause
"""samples/chains/tabletop.mlx on real frames (test0, test33) and on frames with no table or nothing on it."""

from __future__ import annotations

import importlib
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from symfilter.plugin import Cloud
from symfilter.plugin.io import load_scan, save_ply
from symfilter.plugin.mlx import read_mlx

ROOT = Path(__file__).resolve().parents[2]
TABLETOP = ROOT / "samples" / "chains" / "tabletop.mlx"
SYMFILTER = Path(sys.executable).parent / "symfilter"
if str(ROOT) not in sys.path:  # dash installs an unrelated top-level ``benchmarks`` package
    sys.path.insert(0, str(ROOT))
separation = importlib.import_module("benchmarks.separation")


def run_chain(cloud: Cloud):
    from symfilter.plugin.cloud import Document
    from symfilter.plugin.script import run_chain as run

    return run(Document([cloud]), list(read_mlx(TABLETOP).steps))[0].layers


@pytest.mark.parametrize("scene, objects, least_iou", [("test0", 2, 0.97), ("test33", 5, 0.95)])
def test_tabletop_separates_test0_and_test33(shared_data, scene, objects, least_iou):
    cloud = load_scan(shared_data / "real-scans" / f"{scene}.pcd")
    truth = separation.true_objects(cloud.attrs["label"])
    work = cloud.replace(attrs={"point_id": np.arange(len(cloud))})
    layers = run_chain(work)
    best, outputs, spurious = separation.score_scene(truth, separation.predicted_ids(layers, len(cloud)))
    assert len(best) == objects and outputs == objects and spurious == 0
    assert min(best) >= least_iou
    support = next(layer for layer in layers if layer.role == "support")
    assert np.count_nonzero(truth[support.attrs["point_id"]] >= 0) < 0.02 * np.count_nonzero(truth >= 0)



def test_tabletop_finds_the_inner_bottom_of_the_pot_in_learn38(shared_data):
    # a tuning-half scene: the pot's inner bottom (mOSD part 52, 1967 points) came out joined to the inner
    # wall (best IoU 0.22) while min_cluster_size was 300
    cloud = load_scan(shared_data / "real-scans" / "mosd-learn" / "learn38.pcd")
    truth = separation.true_objects(cloud.attrs["label"])
    layers = run_chain(cloud.replace(attrs={"point_id": np.arange(len(cloud))}))
    best, _, _ = separation.score_scene(truth, separation.predicted_ids(layers, len(cloud)))
    parts = np.unique(truth[truth >= 0]).tolist()
    assert best[parts.index(52)] > 0.8 and min(best) > 0.5

def test_table_cut_off_by_a_flat_object_stays_table(shared_data, tmp_path):
    # a spatula lying flat (the completion benchmark's view 3): the table beyond it, cut off from the rest
    # by its shadow, was an island given to the spatula (5065 table points in its layers; F@1 % 0.14)
    from benchmarks.cases import find_objects, make_cases, prepare_case
    from symfilter.filters import separate

    objects, _ = find_objects(["033_spatula"], shared=shared_data / "meshes", note=lambda _: None)
    case = make_cases(objects, views=[3], conditions=["clean"])[0]
    with np.load(prepare_case(case, str(tmp_path))["file"]) as data:
        points, labels = data["points"], data["labels"]
    layers = separate(Cloud(points, viewpoint=np.zeros(3)).with_attrs(point_id=np.arange(len(points))),
                      split="convexity", min_cluster_size=220)
    kept = np.concatenate([layer.attrs["point_id"] for layer in layers if layer.role == "object"])
    assert np.mean(labels[kept] >= 0) > 0.98 and np.mean(np.isin(np.flatnonzero(labels >= 0), kept)) > 0.9


def _run_cli(tmp_path: Path, cloud: Cloud, chain: Path = TABLETOP) -> tuple[subprocess.CompletedProcess, Cloud]:
    scan = tmp_path / "scene.ply"
    save_ply(cloud, scan)
    done = subprocess.run([str(SYMFILTER), "run", "-o", str(tmp_path / "out"), str(chain), str(scan)],
                          capture_output=True, text=True, timeout=120)
    return done, load_scan(tmp_path / "out" / "scene.ply")


@pytest.mark.parametrize("chain", ["tabletop.mlx", "tabletop-complete.mlx"])
@pytest.mark.parametrize("kind, words", [("no table", "no support plane"), ("empty table", "no object stands"),
                                         ("a crumb on the table", "no object stands")])
def test_a_frame_without_objects_on_a_table_says_so_in_one_line(tmp_path, kind, words, chain):
    rng = np.random.default_rng(4)
    if kind == "no table":
        points = rng.uniform(0, 1, (3000, 3))  # a cloud of clutter: no plane holds a fifth of it
    else:
        u, v = np.meshgrid(np.linspace(-0.5, 0.5, 60), np.linspace(0.5, 1.5, 60))
        points = np.c_[u.ravel(), 0.4 + 0.2 * v.ravel(), v.ravel()] + rng.normal(0, 0.001, (3600, 3))
    if kind == "a crumb on the table":  # 100 points, fewer than the chains' min_cluster_size (220)
        points = np.r_[points, rng.uniform(-0.02, 0.02, (100, 3)) + (0.0, 0.55, 1.0)]
    done, written = _run_cli(tmp_path, Cloud(points, viewpoint=(0, 0, 0)), ROOT / "samples" / "chains" / chain)
    assert done.returncode == 0, done.stderr
    said = [line for line in done.stderr.splitlines() if line.startswith("separate:")]
    assert len(said) == 1 and words in said[0] and "scene" in said[0]
    # the scene as-is: completion after separate must not mirror the table (it once added 181 points)
    assert np.allclose(written.points, points, atol=1e-6)


def test_the_benchmark_can_shift_the_voxel_grid_and_puts_it_back():
    from symfilter.filters import _segment

    points = np.random.default_rng(0).uniform(0, 1, (500, 3))
    original = _segment.voxel_patches
    seen = separation.with_phase(0.5, lambda cloud: _segment.voxel_patches(cloud, 0.3)[0])(points)
    assert _segment.voxel_patches is original
    assert not np.array_equal(seen, original(points, 0.3)[0])
    assert np.array_equal(seen, original(points, 0.3, phase=0.5)[0])


def test_a_die_below_the_least_object_size_leaves_the_table_as_it_is(shared_data, tmp_path):
    """The benchmark's die on its table (view 1): 137 points, fewer than min_cluster_size; tabletop-complete
    once completed the table and the die as one object (1010 -> 1191 points)."""
    from benchmarks.cases import find_objects, make_cases, prepare_case
    from symfilter.plugin.engine import Engine

    objects, _ = find_objects(["062_dice"], shared=shared_data / "meshes", note=lambda _: None)
    case = make_cases(objects, views=[1], conditions=["clean"])[0]
    with np.load(prepare_case(case, str(tmp_path))["file"]) as data:
        points = data["points"]
    run = Engine(read_mlx(ROOT / "samples" / "chains" / "tabletop-complete.mlx")).run(
        Cloud(points, viewpoint=np.zeros(3)))
    result = run.result()
    assert np.array_equal(result.points, points) and (result.attrs["object"] == -1).all()
