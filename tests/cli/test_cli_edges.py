# SPDX-License-Identifier: BSD-3-Clause
"""CLI cases a QA probe found mishandled: `scan` write errors, infinite noise and overwriting its own
input, `chain` given nan, and the HTML report's count of kept planes."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner

from symfilter.cli import main

SAMPLES = Path(__file__).resolve().parents[2] / "samples"
BOX = SAMPLES / "meshes" / "box.ply"


def _one_line_usage_error(result, words: str) -> None:
    assert result.exit_code == 2, result.output
    line, = [line for line in result.output.splitlines() if line.strip()]
    assert line.startswith("symfilter: error:") and words in line, line


@pytest.mark.parametrize("arguments, words", [
    (["--noise", "kinect", "--noise-scale", "inf"], "--noise-scale must be finite"),  # before: exit 0, every point inf
    (["--noise", "tail10", "--tail-noise", "inf"], "--tail-noise must be finite"),
    (["--distance", "inf"], "--distance must be finite"),  # before: numpy warnings, exit 1
])
def test_scan_refuses_infinite_numbers(tmp_path, arguments, words):
    _one_line_usage_error(CliRunner().invoke(main, ["scan", str(BOX), "-o", str(tmp_path / "s.ply"), *arguments]), words)


def test_scan_names_a_file_it_cannot_write(tmp_path):
    (tmp_path / "file").write_text("")
    result = CliRunner().invoke(main, ["scan", str(BOX), "-o", str(tmp_path / "file" / "s.ply")])
    _one_line_usage_error(result, "cannot write")  # before: a traceback


def test_scan_does_not_overwrite_its_mesh_or_its_scan(tmp_path):
    mesh = tmp_path / "box.ply"
    shutil.copy(BOX, mesh)
    before = mesh.read_bytes()
    _one_line_usage_error(CliRunner().invoke(main, ["scan", str(mesh), "-o", str(mesh)]), "would be overwritten")
    assert mesh.read_bytes() == before
    _one_line_usage_error(CliRunner().invoke(main, ["scan", str(mesh), "-o", str(tmp_path / "s.ply"), "--gt",
                                                    str(tmp_path / "s.ply")]), "name the same file")


def test_chain_refuses_nan_in_one_line():
    _one_line_usage_error(CliRunner().invoke(main, ["chain", "symmetry-complete", "--tolerance", "nan"]),
                          "'tolerance' must be finite")  # before: a traceback


def test_the_html_report_counts_every_kept_plane():
    from symfilter.plugin.html_report import _object_summary

    judged = [{"support": 0.5, "rejected_because": "violation"} for _ in range(8)] + [{"support": 0.9, "accepted": True}]
    summary = _object_summary("symmetry-complete", {"layer": "box", "planes": [{"accepted": True}] * 2 + judged})
    assert summary["kept"] == 3 and len(summary["judged"]) == 8  # before: 2 of the 3 (only the first 8 looked at)
    json.dumps(summary)


@pytest.mark.parametrize("arguments, words", [(["--tau", "nan"], "--tau must be finite"),
                                              (["--camera", "nan", "0", "0"], "--camera must be a finite point")])
def test_eval_blames_the_option_not_a_file(arguments, words):
    result = CliRunner().invoke(main, ["eval", str(SAMPLES / "scans" / "box.ply"), str(BOX), *arguments])
    _one_line_usage_error(result, words)  # before: "…/box.ply: 'tau' must be > 0: nan"
    assert "box.ply" not in result.output
