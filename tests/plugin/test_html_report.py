# SPDX-License-Identifier: BSD-3-Clause
"""The HTML report of a run folder: pictures drawn right, every scan on the page, read by a real browser."""

import io
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from symfilter.plugin.batch import run_batch
from symfilter.plugin.html_report import collect, write_report
from symfilter.plugin.mlx import read_mlx
from symfilter.plugin.render import OBSERVED, SYNTHESIZED, render_png

ROOT = Path(__file__).resolve().parents[2]


def decode(png: bytes) -> np.ndarray:
    import matplotlib.image

    return matplotlib.image.imread(io.BytesIO(png), format="png")[..., :3]


def share_near(image: np.ndarray, colour) -> float:
    return float(np.mean(np.all(np.abs(image - np.asarray(colour)) < 0.06, axis=-1)))


def test_synthesized_points_are_drawn_red_and_observed_grey():
    points = np.array([[0.0, 0.0, 1.0], [0.1, 0.0, 1.0]])
    both = decode(render_png(points, np.array([0, 1]), views=1))
    only_observed = decode(render_png(points, np.array([0, 0]), views=1))
    assert share_near(both, SYNTHESIZED) > 0 and share_near(both, OBSERVED) > 0
    assert share_near(only_observed, SYNTHESIZED) == 0 and share_near(only_observed, OBSERVED) > 0
    # the red one is on the right (x grows to the right in the camera's view)
    columns = np.flatnonzero(np.all(np.abs(both - np.asarray(SYNTHESIZED)) < 0.06, axis=-1).any(axis=0))
    grey = np.flatnonzero(np.all(np.abs(both - np.asarray(OBSERVED)) < 0.06, axis=-1).any(axis=0))
    assert columns.min() > grey.max()


def test_pictures_are_deterministic():
    rng = np.random.default_rng(0)
    points, synthesized = rng.normal(size=(500, 3)) + [0, 0, 3], rng.integers(0, 2, 500)
    planes = [([1.0, 0.0, 0.0], 0.0)]
    assert render_png(points, synthesized, planes=planes) == render_png(points, synthesized, planes=planes)


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    scans = [ROOT / "samples" / "scans" / name for name in ("cylinder.ply", "pyramid.ply")]
    outcomes = run_batch(read_mlx(ROOT / "samples" / "chains" / "symfilter.mlx"), scans, out, reproducible=True)
    assert all(o.ok for o in outcomes)
    (out / "broken.json").write_text("{not json")  # a damaged report is a failed scan, not a crash
    return out


def test_report_groups_every_scan(run_folder):
    groups = {e.stem: e.group for e in collect(run_folder)}
    assert groups == {"cylinder": "completed", "pyramid": "completed", "broken": "failed"}


def test_page_opens_in_headless_chromium_with_every_scan_and_image(run_folder, tmp_path):
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        pytest.skip("no chromium: `bash tools/setup.sh --tests` installs Debian's")
    page = write_report(run_folder, tmp_path / "report.html")
    dom = subprocess.run([browser, "--headless=new", "--no-sandbox", "--disable-gpu", "--virtual-time-budget=5000",
                          "--dump-dom", page.as_uri()], capture_output=True, text=True, timeout=120).stdout
    for stem in ("cylinder", "pyramid", "broken"):
        assert f"id=\"scan-{stem}\"" in dom
    assert re.search(r'data-images-decoded="2/2"', dom), "every picture decodes in the browser"
    assert dom.count("<img") == 2 and "cylinder.mlp" in dom
    text = page.read_text()
    assert "2 completed, 0 with no symmetry accepted, 1 failed" in text


def test_no_images_leaves_them_out(run_folder, tmp_path):
    page = write_report(run_folder, tmp_path / "plain.html", images=False)
    assert "<img" not in page.read_text() and "id='scan-cylinder'" in page.read_text()


def test_cli_report_html_lists_the_failed_scans_of_the_run(tmp_path):
    from click.testing import CliRunner

    from symfilter.cli import main

    scans = tmp_path / "scans"
    scans.mkdir()
    (scans / "good.ply").write_bytes((ROOT / "samples" / "scans" / "pyramid.ply").read_bytes())
    (scans / "bad.ply").write_bytes(b"ply\nformat ascii 1.0\nelement vertex 5\n")
    out = tmp_path / "out"
    run = CliRunner().invoke(main, ["run", str(ROOT / "samples" / "chains" / "symfilter.mlx"), str(scans), "-o", str(out)])
    assert run.exit_code == 1
    result = CliRunner().invoke(main, ["report", str(out), "--html", "--no-images"])
    assert result.exit_code == 0, result.output
    text = (out / "report.html").read_text()
    assert "1 completed, 0 with no symmetry accepted, 1 failed" in text
    failed = text[text.index("id='group-failed'"):text.index("id='group-completed'")]
    assert "bad.ply" in failed and "good" not in failed
