# SPDX-License-Identifier: BSD-3-Clause
"""samples/make_samples.py reproduces the committed meshes and scans byte for byte."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from symfilter.plugin.io import load_scan

SAMPLES = Path(__file__).resolve().parents[1] / "samples"
SCANS = ("scans/box", "scans/pyramid", "scans/cylinder", "scans/house", "scans/box_noisy", "scenes/tabletop")
MESHES = ("box", "pyramid", "cylinder", "house", "tabletop")


def _make_samples():
    spec = importlib.util.spec_from_file_location("make_samples", SAMPLES / "make_samples.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def regenerated(tmp_path_factory):
    out = tmp_path_factory.mktemp("samples")
    return _make_samples().build(out)


def test_regenerated_samples_are_byte_identical(regenerated):
    expected = {f"{n}.ply" for n in SCANS} | {f"meshes/{n}.ply" for n in MESHES}
    assert set(regenerated) == expected
    committed = {p.relative_to(SAMPLES).as_posix() for d in ("scans", "scenes", "meshes") for p in (SAMPLES / d).glob("*.ply")}
    assert committed == expected, "samples/ holds files make_samples.py does not write (or lacks some)"
    for relative, path in regenerated.items():
        assert path.read_bytes() == (SAMPLES / relative).read_bytes(), f"{relative} differs: rerun make_samples.py"


def test_byte_comparison_can_fail(tmp_path, monkeypatch):
    module = _make_samples()
    monkeypatch.setitem(module.NOISY_BOX, "seed", module.NOISY_BOX["seed"] + 1)
    written = module.build(tmp_path)
    assert written["scans/box_noisy.ply"].read_bytes() != (SAMPLES / "scans/box_noisy.ply").read_bytes()
    assert written["scans/box.ply"].read_bytes() == (SAMPLES / "scans/box.ply").read_bytes()


@pytest.mark.parametrize("name", SCANS)
def test_scans_have_viewpoint_labels_and_size(name):
    path = SAMPLES / f"{name}.ply"
    assert path.stat().st_size < 800 * 1024
    cloud = load_scan(path)
    assert cloud.viewpoint is not None and cloud.normals is not None
    labels = cloud.attrs["object"]
    objects = [labels == i for i in range(labels.max() + 1)]
    assert all(3000 <= mask.sum() <= 20000 for mask in objects)
    assert (labels == -1).any() == (name == "scenes/tabletop")
    # normals face the camera
    assert np.all(np.einsum("ij,ij->i", cloud.normals, cloud.viewpoint - cloud.points) > 0)


@pytest.mark.parametrize("name", MESHES)
def test_meshes_are_closed_and_outward(name):
    mesh = load_scan(SAMPLES / "meshes" / f"{name}.ply")
    faces = mesh.faces
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert np.all(counts == 2)  # every edge shared by exactly two triangles
    a, b, c = (mesh.points[faces[:, i]] for i in range(3))
    assert np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6 > 0  # positive volume: outward faces
    assert mesh.points[:, 2].min() == 0.0
