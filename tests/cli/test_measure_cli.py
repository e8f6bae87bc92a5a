# SPDX-License-Identifier: BSD-3-Clause
"""`symfilter scan` and `symfilter eval` on the sample box."""

import json
from pathlib import Path

from click.testing import CliRunner

from symfilter.cli import main

BOX = Path(__file__).resolve().parents[2] / "samples" / "meshes" / "box.ply"


def _run(*args):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


def test_scan_of_a_mesh_evaluated_against_it_and_against_itself(tmp_path):
    scan = tmp_path / "box_scan.ply"
    result = _run("scan", BOX, "-o", scan, "--width", 320, "--height", 240, "--focal", 262.5,
                  "--gt", tmp_path / "gt.ply", "--gt-points", 4096)
    assert result.exit_code == 0, result.output
    against_mesh = json.loads(_run("eval", scan, BOX, "--json").stdout)
    assert against_mesh["precision"] > 0.99  # every scanned point lies on the true surface
    assert against_mesh["recall"] < 0.6  # a single view sees about half of a box
    assert against_mesh["unseen_recall"] < 0.1
    against_itself = json.loads(_run("eval", scan, scan, "--json").stdout)
    assert against_itself["fscore"] == 1.0 and against_itself["chamfer_l1"] == 0.0
    assert "F-score@0.01" in _run("eval", scan, BOX).stdout


def test_scan_noise_is_seeded(tmp_path):
    a, b, c = (tmp_path / f"{n}.ply" for n in "abc")
    for path, seed in ((a, 1), (b, 1), (c, 2)):
        _run("scan", BOX, "-o", path, "--width", 64, "--height", 48, "--focal", 52.5, "--noise", "kinect",
             "--seed", seed)
    assert a.read_bytes() == b.read_bytes() != c.read_bytes()


def test_scan_offers_every_noise_model_of_the_scanner(tmp_path):
    from symfilter.cli.measure import scan
    from symfilter.measure.scanner import NOISE_MODELS

    (noise,) = [p for p in scan.params if p.name == "noise"]
    assert tuple(noise.type.choices) == NOISE_MODELS
    path = tmp_path / "correlated.ply"
    result = _run("scan", BOX, "-o", path, "--width", 64, "--height", 48, "--focal", 52.5, "--noise", "kinect-correlated")
    assert result.exit_code == 0 and path.stat().st_size > 0, result.output


def test_eval_names_a_bad_file(tmp_path):
    empty = tmp_path / "empty.ply"
    empty.write_bytes(b"")
    result = _run("eval", empty, BOX)
    assert result.exit_code == 2 and "empty.ply: empty file" in result.stderr
