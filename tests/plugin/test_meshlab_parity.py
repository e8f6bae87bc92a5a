# SPDX-License-Identifier: BSD-3-Clause
"""A chain saved by pymeshlab runs unchanged through symfilter with pymeshlab's own result."""

import numpy as np
import pytest
from click.testing import CliRunner

from symfilter.cli import main
from symfilter.plugin import Cloud
from symfilter.plugin.io import load_scan, save_ply

pymeshlab = pytest.importorskip("pymeshlab")


def test_saved_builtin_chain_matches_apply_filter_script(tmp_path):
    rng = np.random.default_rng(5)
    points = rng.normal(size=(4000, 3))
    points /= np.linalg.norm(points, axis=1, keepdims=True)
    points = np.vstack([points, points[:300]])  # duplicates for Remove Duplicate Vertices
    scan = tmp_path / "scan.ply"
    save_ply(Cloud(points), scan)

    recorder = pymeshlab.MeshSet()
    recorder.load_new_mesh(str(scan))
    recorder.meshing_remove_duplicate_vertices()
    recorder.compute_normal_for_point_clouds(k=12, smoothiter=1)
    recorder.generate_simplified_point_cloud(samplenum=800)
    recorder.apply_normal_point_cloud_smoothing(k=8)
    recorder.compute_matrix_from_translation(traslmethod=0, axisx=0.25)
    chain = tmp_path / "saved.mlx"
    recorder.save_filter_script(str(chain))

    reference = pymeshlab.MeshSet()
    reference.load_new_mesh(str(scan))
    reference.load_filter_script(str(chain))
    reference.apply_filter_script()
    expected = reference.current_mesh().vertex_matrix()

    result = CliRunner().invoke(main, ["run", str(chain), str(scan), "-o", str(tmp_path / "out")])
    assert result.exit_code == 0, result.output
    ours = load_scan(tmp_path / "out" / "scan.ply")
    assert len(ours) == len(expected)
    np.testing.assert_allclose(ours.points, expected, rtol=0, atol=1e-12)
