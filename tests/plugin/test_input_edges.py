# SPDX-License-Identifier: BSD-3-Clause
"""Inputs a QA probe found mishandled: a depth frame's camera and colour files under --resume, a
truncated PNG, a viewpoint that is no point, a PLY comment that reads like its format line, a file
name with a newline, and ``MeshSet.mesh`` hidden by pymeshlab's own method."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from symfilter.cli import main
from symfilter.plugin.io import ScanError, load_scan, save_ply
from symfilter.plugin import Cloud

sys.path.insert(0, str(Path(__file__).parent))
from test_rgbd import CAMERA, HEIGHT, WIDTH, frame_depth, write_frame  # noqa: E402

SAMPLES = Path(__file__).resolve().parents[2] / "samples"


def _run(*arguments: str):
    return CliRunner().invoke(main, ["run", *map(str, arguments)])


def _voxelize(tmp_path: Path) -> Path:
    chain = tmp_path / "chain.mlx"
    chain.write_text('<!DOCTYPE FilterScript>\n<FilterScript>\n <filter name="Voxelize"/>\n</FilterScript>\n')
    return chain


@pytest.mark.parametrize("change", ["camera", "colour"])
def test_resume_runs_a_frame_again_when_its_camera_or_colour_changes(tmp_path, change):
    frames = tmp_path / "frames"
    frames.mkdir()
    write_frame(frames, frame_depth(), color=np.full((HEIGHT, WIDTH, 3), 100, dtype=np.uint8))
    chain, out = _voxelize(tmp_path), tmp_path / "out"
    assert _run(chain, frames, "-o", out).exit_code == 0
    assert "skipped" in _run(chain, frames, "-o", out, "--resume").output
    if change == "camera":
        (frames / "camera_params.json").write_text(json.dumps({**CAMERA, "fx": 5.0}))
    else:
        write_frame(frames, frame_depth(), color=np.full((HEIGHT, WIDTH, 3), 200, dtype=np.uint8))
    result = _run(chain, frames, "-o", out, "--resume")
    assert result.exit_code == 0 and "skipped" not in result.output  # before: skipped, outputs up to date
    redone = load_scan(out / "000007-depth.ply")
    if change == "colour":
        assert np.allclose(redone.colors, 200 / 255)


def test_a_truncated_depth_png_says_so(tmp_path):
    path = write_frame(tmp_path, frame_depth())
    path.write_bytes(path.read_bytes()[: int(0.9 * path.stat().st_size)])
    with pytest.raises(ScanError, match="truncated or corrupt"):  # before: "no points in file"
        load_scan(path)


@pytest.mark.parametrize("suffix, header", [
    (".ply", "comment symfilter viewpoint nan nan nan"),
    (".ply", "comment symfilter viewpoint inf 0 0"),
    (".pcd", "VIEWPOINT inf 0 0 1 0 0 0"),
])
def test_a_viewpoint_that_is_no_point_is_named(tmp_path, suffix, header):
    path = tmp_path / f"scan{suffix}"
    if suffix == ".ply":
        path.write_text(f"ply\nformat ascii 1.0\n{header}\nelement vertex 3\nproperty float x\nproperty float y\n"
                        "property float z\nend_header\n0 0 1\n1 0 1\n0 1 1\n")
    else:
        path.write_text(f"VERSION .7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 3\nHEIGHT 1\n{header}\n"
                        "POINTS 3\nDATA ascii\n0 0 1\n1 0 1\n0 1 1\n")
    result = _run(_voxelize(tmp_path), path, "-o", tmp_path / "out")
    assert result.exit_code == 1
    line, = [line for line in result.output.splitlines() if "error" in line]
    assert "viewpoint is not a finite point" in line and "internal error" not in line


def test_a_binary_ply_whose_comment_says_format_ascii_reads(tmp_path):
    cloud = Cloud(np.random.default_rng(0).normal(size=(50, 3)))
    path = tmp_path / "scan.ply"
    save_ply(cloud, path)
    data = path.read_bytes()
    assert b"format binary" in data[:200]
    path.write_bytes(data.replace(b"end_header", b"comment exported as format ascii by a tool\nend_header", 1))
    np.testing.assert_allclose(load_scan(path).points, cloud.points, rtol=1e-6)  # before: rows miscounted


def test_a_file_name_with_a_newline_stays_on_one_line(tmp_path):
    scans = tmp_path / "scans"
    scans.mkdir()
    (scans / "bad\nname.ply").write_bytes(b"")
    result = _run(_voxelize(tmp_path), scans, "-o", tmp_path / "out")
    assert result.exit_code == 1
    error, = [line for line in result.output.splitlines() if "error" in line]
    assert "bad\\nname.ply: error:" in error  # the newline written as an escape
    assert not any(line.startswith("name") for line in result.output.splitlines())  # before: split in two


def test_the_mesh_filter_is_reachable_on_a_meshset():
    import symfilter

    meshset = symfilter.MeshSet()
    meshset.load_new_mesh(str(SAMPLES / "scans" / "box.ply"))
    layers = meshset.mesh(method="convex-hull")  # before: pymeshlab's mesh(id) refused the keyword
    assert len(layers) == 1 and layers[0].faces is not None and len(layers[0].faces) > 0
    assert meshset.mesh(0).vertex_number() == 12464  # pymeshlab's own still answers with an id


@pytest.mark.parametrize("failing", ["ply", "json", "folder"])
def test_a_rerun_that_cannot_write_keeps_the_result_it_found(tmp_path, monkeypatch, failing):
    """The old set is moved aside and put back when a rename fails (before: its PLY was deleted first,
    so a failed rerun left an incomplete set; found with chattr +i on a layer folder)."""
    import os

    from symfilter.plugin import batch

    out, stage = tmp_path / "out", tmp_path / "out" / ".stage"
    names = batch.output_names("scan")  # layers folder, ply, mlp, json
    for root, text in ((out, "old"), (stage, "new")):
        root.mkdir(parents=True, exist_ok=True)
        (root / ("scan" if root == stage else names[0])).mkdir()
        (root / ("scan" if root == stage else names[0]) / "00-scan.ply").write_text(text)
        for name in names[1:]:
            (root / name).write_text(text)
    blocked = {"ply": names[1], "json": names[3], "folder": names[0]}[failing]

    def guard(real):
        def call(source, target, *rest):
            if Path(source).parent == stage and Path(target).name == blocked:  # installing the new one
                raise PermissionError(1, "Operation not permitted")
            return real(source, target, *rest)
        return call

    monkeypatch.setattr(batch.os, "rename", guard(os.rename))
    monkeypatch.setattr(batch.os, "replace", guard(os.replace))
    with pytest.raises(batch.OutputError):
        batch.commit_outputs(stage, out, "scan")
    assert [(out / name).read_text() for name in names[1:]] == ["old", "old", "old"]
    assert (out / names[0] / "00-scan.ply").read_text() == "old"
