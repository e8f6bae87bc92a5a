# SPDX-License-Identifier: BSD-3-Clause
"""Goldens of every thesis stage on the bundled samples, the scene chain, and the recommended chain.

Tolerance: 1e-6 of the bbox diagonal on invariants and on geometry (nearest-neighbour, order-free):
the lock file pins every library, so outputs are reproducible to rounding. Regenerate with
``pytest --regen-goldens`` and review ``git diff tests/golden``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from symfilter.filters import voxelize
from symfilter.plugin import Cloud, Document, rel, run_chain
from symfilter.plugin.io import load_scan
from symfilter.plugin.mlx import read_mlx

SAMPLES = Path(__file__).resolve().parents[2] / "samples"
OBJECTS = ["box", "box_noisy", "cylinder", "house", "pyramid"]
TOL = 1e-6


def _stages(chain: str, scan: str) -> tuple[list[list[Cloud]], list[dict]]:
    """The layers after each step of ``chain`` on ``scan``, and the report entries."""
    steps = read_mlx(SAMPLES / "chains" / f"{chain}.mlx").steps
    doc = Document([load_scan(SAMPLES / f"{scan}.ply")])
    outputs, entries = [], []
    for step in steps:
        doc, (entry,) = run_chain(doc, [step])
        outputs.append(list(doc.layers))
        entries.append(entry)
    return outputs, entries


@pytest.fixture(scope="module")
def thesis_runs():
    return {name: _stages("thesis", f"scans/{name}") for name in OBJECTS}


@pytest.mark.parametrize("name", OBJECTS)
def test_thesis_stages_match_goldens(thesis_runs, golden, name):
    outputs, entries = thesis_runs[name]
    for index, (layers, entry) in enumerate(zip(outputs, entries)):
        geometry = entry["filter"] in ("voxelize", "mirror-complete")
        golden.check(f"samples/thesis/{name}/{index + 1:02d}-{entry['filter']}", layers, rel_tol=TOL,
                     geometry=geometry)


@pytest.mark.parametrize("name", OBJECTS)
def test_thesis_golden_can_fail(thesis_runs, golden, name):
    outputs, entries = thesis_runs[name]
    layers = outputs[-1]
    shift = 1e-3 * max(c.bbox_diagonal for c in layers)
    moved = [layers[0].replace(points=layers[0].points + [shift, 0.0, 0.0])] + layers[1:]
    with pytest.raises(AssertionError):
        golden.compare(f"samples/thesis/{name}/05-mirror-complete", moved, rel_tol=TOL, geometry=True)
    fewer = [layers[0].select(np.arange(1, len(layers[0])))] + layers[1:]
    with pytest.raises(AssertionError):
        golden.compare(f"samples/thesis/{name}/05-mirror-complete", fewer, rel_tol=TOL, geometry=True)


def test_thesis_box_gets_its_three_hidden_faces(thesis_runs):
    outputs, entries = thesis_runs["box"]
    explained = entries[-1]["explain"][0]
    normals = np.abs(np.array([plane["normal"] for plane in explained["accepted"]]))
    assert sorted(np.argmax(normals, axis=1).tolist()) == [0, 1, 2]  # the x, y and z mid-planes
    result = outputs[-1][0]
    synthesized = result.points[result.attrs["synthesized"] == 1]
    # the scan sees +x, +y and the top of the 2 x 1.5 x 1 box centred on x = y = 0, standing on z = 0
    for axis, hidden in ((0, -1.0), (1, -0.75), (2, 0.0)):
        assert np.any(np.abs(synthesized[:, axis] - hidden) < 0.15), axis


def test_thesis_verbatim_score_rejects_every_plane_of_the_box():
    _, entries = _stages("thesis-verbatim", "scans/box")
    explained = entries[-1]["explain"][0]
    assert explained["accepted"] == [] and len(explained["candidates"]) >= 3
    assert min(c["summed_nn_distance"] for c in explained["candidates"]) > 10 * 2.0


def test_scene_chain_completes_each_object_separately(golden):
    outputs, entries = _stages("scene", "scenes/tabletop")
    final = outputs[-1]
    objects = [c for c in final if c.role == "object"]
    assert len(objects) == 3 and sum(c.role == "support" for c in final) == 1
    completed = [e for e in entries[-1]["explain"]]
    assert len(completed) == 3 and all(e["accepted"] for e in completed)
    for layer in objects:
        assert layer.attrs["synthesized"].any() and len(np.unique(layer.attrs["object"])) == 1
    golden.check("samples/scene/tabletop", final, rel_tol=TOL, geometry=True)


def test_scene_golden_can_fail(golden):
    outputs, _ = _stages("scene", "scenes/tabletop")
    final = outputs[-1]
    with pytest.raises(AssertionError):
        golden.compare("samples/scene/tabletop", final[1:], rel_tol=TOL, geometry=True)


@pytest.fixture(scope="module")
def recommended_runs():
    return {name: _stages("corners", f"scans/{name}") for name in ("box", "cylinder")}


@pytest.mark.parametrize("name", ["box", "cylinder"])
def test_recommended_chain_matches_golden(recommended_runs, golden, name):
    final = recommended_runs[name][0][-1]
    # geometry on a 2 % voxel grid keeps the golden small; the invariants cover every point
    coarse = [voxelize(c, voxel_size=rel(0.02)) if c.role == "object" else c for c in final]
    golden.check(f"samples/corners/{name}", coarse, rel_tol=TOL, geometry=True,
                 extra={"points": [len(c) for c in final]})


def test_recommended_golden_can_fail(recommended_runs, golden):
    final = recommended_runs["box"][0][-1]
    coarse = [voxelize(c, voxel_size=rel(0.02)) if c.role == "object" else c for c in final]
    with pytest.raises(AssertionError):
        golden.compare("samples/corners/box", coarse, rel_tol=TOL, geometry=True,
                       extra={"points": [len(c) + 1 for c in final]})


def test_refined_planes_are_centred_where_corner_midpoints_are_not(recommended_runs, thesis_runs):
    refined = recommended_runs["box"][1][-1]["explain"][0]["accepted"]
    proposed = thesis_runs["box"][1][-1]["explain"][0]["accepted"]
    # true mid-planes: x = 0, y = 0, z = 0.5  (d = 0, 0, -0.5 with normals +x, +y, +z)
    truth = {0: 0.0, 1: 0.0, 2: -0.5}
    for planes, limit in ((refined, 0.01), (proposed, None)):
        errors = [abs(p["d"] * np.sign(p["normal"][int(np.argmax(np.abs(p["normal"])))])
                      - truth[int(np.argmax(np.abs(p["normal"])))]) for p in planes]
        if limit is not None:
            assert max(errors) < limit
        else:
            assert max(errors) > 0.05  # the thesis's corner midpoints sit off-centre


def test_plane_bisectors_propose_the_mirror_between_two_observed_faces():
    outputs, entries = _stages("corners", "scans/pyramid")
    candidates = entries[-1]["explain"][0]["candidates"]
    diagonal = [c for c in candidates if abs(abs(c["normal"][0]) - abs(c["normal"][1])) < 0.02
                and abs(c["normal"][2]) < 0.02]
    assert diagonal, "the bisector of the +x and +y faces (x = y) should be a candidate"
    assert any(c["accepted"] for c in diagonal)


@pytest.fixture(scope="module")
def table_run():
    return _stages("symfilter-table", "scenes/tabletop")


def test_table_chain_completes_each_object_on_its_own(table_run, golden):
    outputs, entries = table_run
    final = outputs[-1]
    objects = [c for c in final if c.role == "object"]
    assert len(objects) == 3 and all(c.attrs["synthesized"].any() for c in objects)
    assert all(len(np.unique(c.attrs["object"])) == 1 for c in objects)  # nothing mirrored across objects
    kept = [(len(x["accepted"]), bool(x["rotation"].get("accepted"))) for x in entries[-1]["explain"]]
    assert all(planes or axis for planes, axis in kept)
    coarse = [voxelize(c, voxel_size=rel(0.02)) for c in final]  # a small golden; counts below cover every point
    golden.check("samples/symfilter-table/tabletop", coarse, rel_tol=TOL, geometry=True,
                 extra={"points": [len(c) for c in final]})


def test_table_golden_can_fail(table_run, golden):
    final = table_run[0][-1]
    coarse = [voxelize(c, voxel_size=rel(0.02)) for c in final]
    moved = [c.replace(points=c.points + [0.01, 0.0, 0.0]) for c in coarse]
    with pytest.raises(AssertionError):
        golden.compare("samples/symfilter-table/tabletop", moved, rel_tol=TOL, geometry=True,
                       extra={"points": [len(c) for c in final]})
