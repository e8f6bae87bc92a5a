# SPDX-License-Identifier: BSD-3-Clause
"""`symfilter eval` and `scan` on hostile inputs: one-line errors, never NaN or a traceback."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from symfilter.cli import main
from symfilter.measure import evaluate
from symfilter.plugin import Cloud
from symfilter.plugin.io import save_ply

BOX = Path(__file__).resolve().parents[2] / "samples" / "meshes" / "box.ply"


def _run(*args):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


def _error(result) -> str:
    assert result.exit_code == 2 and result.stdout == "", result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("symfilter: error: "), result.stderr
    return lines[0]


@pytest.fixture
def pred(tmp_path):
    path = tmp_path / "pred.ply"
    save_ply(Cloud(np.random.default_rng(0).random((200, 3))), path)
    return path


@pytest.mark.parametrize("name, cloud, message", [
    ("huge.ply", Cloud(np.array([[1e300, 0, 0], [-1e300, 1, 1], [0, 0, 0]])), r"coordinate reaches 1e\+300, beyond"),
    ("flat.ply", Cloud(np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0]]), faces=[[0, 1, 2]]),
     r"no surface to sample: its 1 triangles have total area 0"),
    ("one.ply", Cloud(np.array([[1.0, 2, 3]])), r"no extent \(all 1 points coincide"),
])
@pytest.mark.parametrize("as_json", [False, True])
def test_eval_refuses_a_gt_it_cannot_score(tmp_path, pred, name, cloud, message, as_json):
    save_ply(cloud, tmp_path / name)
    line = _error(_run("eval", pred, tmp_path / name, *(["--json"] if as_json else [])))
    assert name in line
    import re
    assert re.search(message, line), line


def test_eval_json_is_strict_json_even_for_an_empty_unseen_part(tmp_path, pred):
    result = _run("eval", pred, BOX, "--json", "--camera", 5, 5, 5)
    assert result.exit_code == 0
    json.loads(result.output, parse_constant=lambda c: pytest.fail(f"{c} in JSON"))


def test_evaluate_refuses_overflowing_and_degenerate_gt():
    unrelated = np.random.default_rng(1).random((50, 3))
    with pytest.raises(ValueError, match="beyond"):
        evaluate(unrelated, np.array([[1e300, 0, 0], [-1e300, 0, 0]]))
    with pytest.raises(ValueError, match="no extent"):
        evaluate(unrelated, np.ones((4, 3)))
    with pytest.raises(ValueError, match="finite"):
        evaluate(unrelated, np.array([[0, 0, np.nan], [1, 1, 1]]))


@pytest.mark.parametrize("content, message", [
    ("garbage\n", r"not 16 numbers \(not a number: 'garbage'\)"),
    ("1 0 0 0 0 1 0 0 0 0 1 0\n", r"needs 16 finite numbers .* found 12"),
    ("1 0 0 0\n0 1 0 0\n0 0 1 nan\n0 0 0 1\n", r"needs 16 finite numbers"),
    ("2 0 0 0\n0 1 0 0\n0 0 1 5\n0 0 0 1\n", r"not a rigid world-to-camera transform"),
    ("1 0 0 0\n0 1 0 0\n0 0 1 1_0\n0 0 0 1\n", r"not a number: '1_0'"),
])
def test_scan_extrinsic_must_be_a_rigid_4x4(tmp_path, content, message):
    import re

    (tmp_path / "e.txt").write_text(content)
    line = _error(_run("scan", BOX, "-o", tmp_path / "s.ply", "--extrinsic", tmp_path / "e.txt"))
    assert "e.txt" in line and re.search(message, line), line
    assert not (tmp_path / "s.ply").exists()


def test_scan_image_size_limits_are_stated(tmp_path):
    result = _run("scan", BOX, "-o", tmp_path / "s.ply", "--width", 8192)
    assert result.exit_code == 2 and "8192 is not in the range 8<=x<=4096" in result.stderr
    line = _error(_run("scan", BOX, "-o", tmp_path / "s.ply", "--width", 4096, "--height", 2048))
    assert "8388608 pixels, over the 4194304 (2048 x 2048) limit" in line
