# SPDX-License-Identifier: BSD-3-Clause
"""The benchmark package: a tiny in-process run on two sample meshes (one per half), one view, clean."""

from __future__ import annotations

import csv
import importlib
import json
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # dash installs an unrelated top-level ``benchmarks`` package
    sys.path.insert(0, str(ROOT))
cases = importlib.import_module("benchmarks.cases")
methods = importlib.import_module("benchmarks.methods")
report = importlib.import_module("benchmarks.report")
runner = importlib.import_module("benchmarks.runner")

METHODS = ["input", "bohg-grid", "symfilter"]


def _config(out: Path) -> "runner.Config":
    return runner.Config(objects=["box", "house"], views=(0,), conditions=("clean",), methods=METHODS, jobs=0,
                         out=out, shared=None)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    return runner.run_benchmark(_config(tmp_path_factory.mktemp("bench")), log=lambda _: None)


def test_the_package_is_ours():
    assert Path(runner.__file__).parent == ROOT / "benchmarks"


def test_split_has_no_object_in_both_halves():
    tuning = {n for halves in cases.SPLIT.values() for n in halves["tuning"]}
    reporting = {n for halves in cases.SPLIT.values() for n in halves["reporting"]}
    assert not tuning & reporting
    names = cases.object_names("both")
    assert len(names) == len(set(names)) == 33
    assert set(cases.SPLIT) == set(cases.CLASSES)
    assert all(set(halves) == {"tuning", "reporting"} for halves in cases.SPLIT.values())
    assert cases.split_of("house") == ("box", "reporting") and cases.split_of("box") == ("box", "tuning")


def test_rows_and_statuses(tiny):
    rows = tiny.rows
    assert [(r["method"], r["object"], r["half"], r["view"], r["condition"], r["table"]) for r in rows] == [
        (m, o, h, 0, "clean", False) for m in METHODS for o, h in (("house", "reporting"), ("box", "tuning"))]
    assert all(r["status"] == "ok" for r in rows)
    for r in rows:
        assert 0.0 <= r["fscore"] <= 1.0 and 0.0 <= r["precision"] <= 1.0 and 0.0 < r["chamfer_l1_rel"] < 0.5
        assert r["n_input"] == r["n_scan"] > 1000 and r["seconds"] >= 0.0 and r["peak_mb"] > 50.0
    by = {(r["method"], r["object"]): r for r in rows}
    for obj in ("box", "house"):
        scan = by[("input", obj)]
        assert scan["precision"] > 0.99 and scan["unseen_recall"] < 0.1 and scan["ratio"] == 1.0
        assert scan["mirrors"] is None and not scan["stages"]
        assert by[("bohg-grid", obj)]["ratio"] > 1.0
        chain = by[("symfilter", obj)]
        assert chain["mirrors"] is not None and chain["synthesized"] is not None
        assert [name for name, _ in chain["stages"]] and all(s >= 0 for _, s in chain["stages"])


def test_cases_are_in_the_camera_frame(tiny, tmp_path):
    (box,) = [o for o in tiny.objects if o.name == "box"]
    floating, standing = cases.make_cases([box], views=(0, 1), conditions=("clean",))
    assert not floating.table and standing.table
    intrinsic = methods.kinect_intrinsic()
    for case in (floating, standing):
        facts = cases.prepare_case(case, str(tmp_path))
        with np.load(facts["file"]) as data:
            points, labels, pixels = data["points"], data["labels"], data["pixels"]
            assert np.all(points[:, 2] > 0) and np.all(data["vertices"][:, 2] > 0) and np.all(data["gt"][:, 2] > 0)
            projected = points @ intrinsic.T
            assert np.array_equal(np.floor(projected[:, :2] / projected[:, 2:]).astype(int), pixels)
            assert set(np.unique(labels)) == ({-1, 0} if case.table else {0})
            assert facts["n_input"] == int((labels == 0).sum()) and facts["n_scan"] == len(points)
            assert 0.2 < data["visible"].mean() < 0.8


def test_table_twins_scan_each_table_view_again_without_its_table(tiny, tmp_path):
    (box,) = [o for o in tiny.objects if o.name == "box"]
    plain = cases.make_cases([box], views=(0, 1), conditions=("clean",))
    twinned = cases.make_cases([box], views=(0, 1), conditions=("clean",), twins=True)
    assert [c.id for c in twinned] == ["box__v0__clean", "box__v1__clean", "box__v1-float__clean"]
    assert twinned[:2] == plain
    standing, twin = twinned[1:]
    assert standing.table and not twin.table and twin.seed == standing.seed
    assert (twin.view, twin.azimuth, twin.elevation, twin.distance) == (1, *[getattr(standing, k) for k in
                                                                              ("azimuth", "elevation", "distance")])
    scans = []
    for case in (standing, twin):
        with np.load(cases.prepare_case(case, str(tmp_path))["file"]) as data:
            scans.append(data["points"][data["labels"] >= 0])
    assert len(scans[1]) >= len(scans[0]) > 1000  # the same object points, less what the table hid
    rows = [{"method": "m", "case": c.id, "view": c.view, "table": c.table, "condition": "clean", "fscore": f}
            for c, f in zip(twinned, (0.9, 0.7, 0.5))]
    text = report.table_form_table(rows, [methods.Method("m", "chain", ("a.mlx", "b.mlx"))])
    assert "| m | clean | 1 | 0.700 | 0.500 | 0.200 | 1 / 0 | 0.900 |" in text
    assert report.table_form_table(rows[:2], [methods.Method("m", "chain", ("a.mlx", "b.mlx"))]) == ""


def test_the_correlated_conditions_are_asked_for_and_scan_the_same_pixels(tiny, tmp_path):
    main = importlib.import_module("benchmarks.__main__")
    assert main.parser().parse_args([]).conditions == ["clean", "noisy"]
    assert main.parser().parse_args(["--conditions", "correlated"]).conditions == ["correlated"]
    assert main.parser().parse_args(["--conditions", "stereo", "clean"]).conditions == ["stereo", "clean"]
    with pytest.raises(SystemExit):
        main.parser().parse_args(["--conditions", "speckled"])
    (box,) = [o for o in tiny.objects if o.name == "box"]
    assert [c.condition for c in cases.make_cases([box], views=(0,))] == ["clean", "noisy"]
    scans, pixels = {}, {}
    for case in cases.make_cases([box], views=(0,), conditions=("clean", "noisy", "correlated", "stereo")):
        with np.load(cases.prepare_case(case, str(tmp_path))["file"]) as data:
            scans[case.condition], pixels[case.condition] = data["points"], data["pixels"]
    assert all(np.array_equal(pixels["clean"], pixels[c]) for c in ("noisy", "correlated", "stereo"))
    # the offset along each ray, and how much it agrees between horizontal neighbours in the image
    offsets = {c: np.linalg.norm(scans[c], axis=1) - np.linalg.norm(scans["clean"], axis=1)
               for c in ("noisy", "correlated", "stereo")}
    key = pixels["clean"][:, 1] * 100000 + pixels["clean"][:, 0]
    right = np.searchsorted(key, key + 1).clip(max=len(key) - 1)
    pair = key[right] == key + 1
    agree = {c: np.corrcoef(o[pair], o[right[pair]])[0, 1] for c, o in offsets.items()}
    assert abs(agree["noisy"]) < 0.1 and agree["correlated"] > 0.6 and agree["stereo"] > agree["correlated"] + 0.1, agree
    rows = [{**r, "condition": "correlated"} for r in tiny.rows]
    stereo = [{**r, "condition": "stereo"} for r in tiny.rows]
    assert report._conditions(tiny.rows) == ["clean"] and report._conditions(rows + tiny.rows) == ["clean", "correlated"]
    assert report._conditions(stereo + rows) == ["correlated", "stereo"]


def test_stereo_edges_is_stereo_with_the_depth_edges_smoothed(tiny, tmp_path):
    main = importlib.import_module("benchmarks.__main__")
    assert main.parser().parse_args(["--conditions", "stereo-edges"]).conditions == ["stereo-edges"]
    assert cases.CONDITIONS["stereo-edges"] == {**cases.CONDITIONS["stereo"], "edge_smear_px": 2.0, "edge_keep": 0.1}
    (box,) = [o for o in tiny.objects if o.name == "box"]
    stereo, edges = cases.make_cases([box], views=(1,), conditions=("stereo", "stereo-edges"))  # on its table
    assert edges.seed == stereo.seed and edges.key() != stereo.key()  # the same noise draw, not the same scan
    scans = {}
    for case in (stereo, edges):
        folder = tmp_path / case.condition
        folder.mkdir()
        with np.load(cases.prepare_case(case, str(folder))["file"]) as data:
            scans[case.condition] = data["points"], data["pixels"]
    (plain, pixels), (smoothed, same_pixels) = scans["stereo"], scans["stereo-edges"]
    assert np.array_equal(pixels, same_pixels)
    moved = np.abs(np.linalg.norm(smoothed, axis=1) - np.linalg.norm(plain, axis=1))
    # where the box meets its table the depth steps a little and is smoothed over; most points stay put
    assert moved.max() > 0.002 and np.median(moved) < 1e-4, (moved.max(), np.median(moved))
    assert report._conditions([{"condition": "stereo-edges"}, {"condition": "clean"}]) == ["clean", "stereo-edges"]


def test_a_failing_method_is_a_result(tiny):
    case = cases.make_cases(tiny.objects[:1], views=(0,), conditions=("clean",))[0]
    facts = cases.prepare_case(case, str(tiny.config.out / "cases"))
    row = runner.run_job(methods.Method("broken", "chain", ("/nonexistent.mlx",) * 2), case, facts)
    assert row["status"].startswith("error: ") and row["fscore"] == 0.0 and row["n_pred"] == 0
    with pytest.raises(ValueError, match="NAME=path.mlx"):
        methods.chain_method("no-equals-sign")


def test_oracle_chain_completes_the_scanners_object_points_on_the_true_table(tiny, tmp_path):
    alone, table_chain = (str(ROOT / "samples" / "chains" / name) for name in ("symfilter.mlx", "tabletop-complete.mlx"))
    oracle = methods.oracle_chain_method(f"oracle={alone},{table_chain}")
    assert oracle.kind == "oracle-chain" and oracle.chains == (alone, table_chain)
    (box,) = [o for o in tiny.objects if o.name == "box"]
    standing = cases.make_cases([box], views=(1,), conditions=("clean",))[0]
    facts = cases.prepare_case(standing, str(tmp_path))
    with np.load(facts["file"]) as data:
        points, labels = data["points"], data["labels"]
        plane = cases.table_plane(data["vertices"], data["extrinsic"])
    assert np.abs(points[labels == -1] @ plane[:3] + plane[3]).max() < 1e-9 and plane[3] > 0  # faces the camera
    given = methods.MethodInput(points, labels, np.zeros(3), standing, plane)
    whole = methods.run_method(methods.chain_method(f"whole={alone},{table_chain}"), given)  # the same file first
    prediction = methods.run_method(oracle, given)
    assert [name for name, _ in whole.stages] == ["1. separate", "2. symmetry-complete"]
    assert [name for name, _ in prediction.stages] == ["1. symmetry-complete"]
    found = prediction.points
    # the observed part is exactly the scanner's object points: no table point, none of the object lost
    assert np.array_equal(np.unique(found[:int((labels == 0).sum())], axis=0), np.unique(points[labels == 0], axis=0))
    assert len(found) > 1.5 * int((labels == 0).sum()) and prediction.synthesized > 0
    # the unseen bottom is closed on the scanner's table, under the object (none without a support plane)
    height = found @ plane[:3] + plane[3]
    assert np.count_nonzero(np.abs(height) < 1e-6) > 20 and np.median(height) > 0.01
    with pytest.raises(ValueError, match="table plane"):
        methods.run_method(oracle, methods.MethodInput(points, labels, np.zeros(3), standing))
    with pytest.raises(ValueError, match="no separate step"):
        methods.oracle_chain_method(f"alone={alone}")


def test_report_tables(tiny, tmp_path):
    result = runner.Result(**{**tiny.__dict__, "config": _config(tmp_path)})
    text = report.write_outputs(result, "python -m benchmarks (test)", publish=False, log=lambda _: None).read_text()
    reporting, tuning = text.index("## Reporting half — the numbers we claim"), text.index(
        "## Tuning half — used to choose parameters; not a claim")
    assert reporting < tuning
    for line in ("| method | condition | runs | failed | F@1% | CD-L1 | P@1% | unseen R@1% | out/in median | "
                 "out/in max | seconds | peak MB |", "| input | clean | 1 | 0 |",
                 "| method | class | condition | runs | F@1% | CD-L1 | P@1% | unseen R@1% | runs with ≥1 mirror |",
                 "| method | class | cases | improve F@1% | median ΔF@1% |", "| stage | runs | median s |",
                 "* command: `python -m benchmarks (test)`", "Median seconds per run on the"):
        assert line in text, line
    assert text.count("| bohg-grid | box | clean | 1 |") == 2
    with open(tmp_path / "runs.csv", newline="") as stream:
        table = list(csv.DictReader(stream))
    assert [r["case"] for r in table] == [r["case"] for r in tiny.rows]
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["halves"]["reporting"]["input"]["clean"]["box"]["runs"] == 1
    assert summary["halves"]["tuning"]["bohg-grid"]["vs_input"]["all"]["cases"] == 1


def test_deterministic(tiny, tmp_path):
    again = runner.run_benchmark(_config(tmp_path), log=lambda _: None)
    assert runner.strip_timings(again.rows) == runner.strip_timings(tiny.rows)


def test_pictures_draw_synthesized_points_red_and_observed_grey(tmp_path):
    import matplotlib.image

    from benchmarks.pictures import render
    from symfilter.plugin import Cloud
    from symfilter.plugin.io import save_ply

    grid = np.mgrid[0:1:0.05, 0:1:0.05].reshape(2, -1).T
    points = np.r_[np.c_[grid, np.zeros(len(grid))], np.c_[grid + 2.0, np.zeros(len(grid))]]
    synthesized = np.r_[np.zeros(len(grid)), np.ones(len(grid))].astype(np.uint8)
    def colours(flags: np.ndarray, name: str) -> tuple[int, int]:
        save_ply(Cloud(points, attrs={"synthesized": flags}, viewpoint=[1.5, 1.5, 5.0]), tmp_path / f"{name}.ply")
        image = matplotlib.image.imread(render([tmp_path / f"{name}.ply"], tmp_path / f"{name}.png", dpi=80))[..., :3]
        red = (image[..., 0] - image[..., 1] > 0.3) & (np.abs(image[..., 1] - image[..., 2]) < 0.1)
        grey = (np.abs(image[..., 0] - image[..., 1]) < 0.03) & (image[..., 0] < 0.75) & (image[..., 0] > 0.3)
        return int(red.sum()), int(grey.sum())

    red_half, grey_half = colours(synthesized, "half")
    red_all, grey_all = colours(np.ones_like(synthesized), "all")
    assert red_half > 20 and red_all > 1.5 * red_half  # synthesized points are red
    assert grey_half > grey_all + 20  # observed ones grey (titles and frame are grey-free either way)


def test_worst_page_lays_methods_side_by_side():
    from benchmarks.page import _page
    from symfilter.plugin.render import render_png

    png = render_png(np.array([[0.0, 0.0, 1.0], [0.1, 0, 1]]), np.array([0, 1]), views=1, width_px=120)
    row = {"case": "box__v0__clean", "fscore": 0.5, "precision": 1.0, "unseen_recall": 0.2, "status": "ok"}
    text = _page([("input", [(row, png), (row, png)]), ("symfilter", [(row, png)])])
    assert text.count("<img") == 3 and "<th>input</th><th>symfilter</th>" in text
    assert "<tr><th>2</th>" in text and "<tr><th>3</th>" not in text and "<td></td>" in text  # symfilter's 2nd empty
