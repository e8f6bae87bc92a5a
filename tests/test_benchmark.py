# SPDX-License-Identifier: BSD-3-Clause
"""benchmarks/run.py: a tiny configuration run in this process (1 object, 1 view, clean, 2 methods)."""

from __future__ import annotations

import csv
import math
import runpy
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
RUN = ROOT / "benchmarks" / "run.py"


@pytest.fixture(scope="module")
def bench():
    return runpy.run_path(str(RUN))


@pytest.fixture(scope="module")
def tiny(bench, tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    config = bench["Config"](objects=["box"], views=[(35.0, 30.0)], noises=["clean"], methods=["input", "thesis"],
                             prism_sides=(4, 8), jobs=0, out=out, shared=None)
    result = bench["run_benchmark"](config, log=lambda _: None)
    return bench, config, result


def _rows(result):
    return {r["method"]: r for r in result["rows"]}


def test_rows_are_the_expected_ones(tiny):
    _, _, result = tiny
    rows = result["rows"]
    assert [(r["object"], r["class"], r["view"], r["noise"], r["method"]) for r in rows] == [
        ("box", "planar", "az035_el30", "clean", "input"), ("box", "planar", "az035_el30", "clean", "thesis")]
    assert all(r["status"] == "ok" for r in rows)
    for r in rows:
        for key in ("fscore", "precision", "recall", "unseen_recall", "fscore_5", "fscore_10", "recall_10",
                    "unseen_recall_10"):
            assert 0.0 <= r[key] <= 1.0, (r["method"], key, r[key])
        assert 0.0 < r["chamfer_l1_rel"] < 0.2
        assert r["seconds"] >= 0.0 and r["peak_mb"] > 50.0


def test_numbers_are_plausible(tiny):
    _, _, result = tiny
    rows = _rows(result)
    scan, thesis = rows["input"], rows["thesis"]
    # the scan lies on the surface but covers only the faces the camera sees
    assert scan["precision"] > 0.95
    assert scan["recall"] < 0.7
    assert scan["unseen_recall"] < 0.1
    assert scan["n_pred"] == scan["n_input"] > 10000
    # the thesis mirrors the seen faces onto the unseen side. Its cloud is re-voxelized at 0.2 units
    # (8 % of the diagonal) and its planes sit ~0.1 off the box's mid-planes, so the gain shows at
    # tau = 10 %, not at 1 % (where its ~300 points cannot reach the recall of the 20k-point scan)
    assert thesis["recall_10"] >= scan["recall_10"]
    assert thesis["unseen_recall_10"] > scan["unseen_recall_10"] + 0.2
    assert thesis["n_pred"] < scan["n_pred"]
    assert thesis["mirrors"] >= 1 and thesis["n_synthesized"] > 0 and scan["mirrors"] is None
    # per-stage seconds of the chain, in order
    assert [name for name, _ in result["stages"]["thesis"][0]] == [
        "voxelize", "strip-edges", "split-planes", "make-corners", "mirror-complete"]


def test_prisms(tiny):
    _, _, result = tiny
    prisms = {p["sides"]: p for p in result["prisms"]}
    assert sorted(prisms) == [4, 8]
    assert prisms[4]["planes"] == 3  # a box seen from above a corner: top and two sides
    assert prisms[4]["accepted"] >= 1 and prisms[4]["corners"] == 12
    assert all(p["candidates"] >= p["accepted"] for p in prisms.values())


def test_outputs(tiny, tmp_path):
    bench, config, result = tiny
    summary = bench["write_outputs"](result, config, "python benchmarks/run.py (test)", quick=True, publish=False,
                                     log=lambda _: None)
    text = summary.read_text()
    for heading in ("Overall, median per method", "Overall, mean per method", "Per method and class",
                    "Per-stage seconds of the thesis chain", "Time vs planes", "thesis vs input"):
        assert heading in text
    assert "**planar**: box" in text and "Peak MB" in text
    with open(Path(config.out) / "runs.csv", newline="") as stream:
        table = list(csv.DictReader(stream))
    assert [r["method"] for r in table] == ["input", "thesis"]
    assert math.isclose(float(table[0]["precision"]), _rows(result)["input"]["precision"], rel_tol=1e-5)
    assert (Path(config.out) / "fscore.png").stat().st_size > 1000


def test_deterministic(tiny):
    bench, config, result = tiny
    again = bench["run_benchmark"](bench["Config"](**{**config.__dict__, "prism_sides": ()}), log=lambda _: None)
    strip = lambda rows: [{k: v for k, v in r.items() if k not in ("seconds", "peak_mb")} for r in rows]  # noqa: E731
    assert strip(again["rows"]) == strip(result["rows"])
