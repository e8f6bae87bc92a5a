# SPDX-License-Identifier: BSD-3-Clause
"""Scan formats: Leica PTS, organized PCD with NaNs and VIEWPOINT, OFF meshes, PLY round trip."""

import numpy as np
import pytest

from symfilter.plugin import Cloud
from symfilter.plugin.io import ScanError, load_scan, save_ply


def test_leica_pts_text_is_read_with_colours(tmp_path):
    path = tmp_path / "scan.pts"
    path.write_text("3\n0 0 0 10 255 0 0\n1 0 0 10 0 255 0\n0 1 0 10 0 0 255\n")
    cloud = load_scan(path)
    assert len(cloud) == 3 and np.allclose(cloud.colors, np.eye(3))


def test_organized_ascii_pcd_drops_nans_and_keeps_viewpoint_and_fields(tmp_path):
    path = tmp_path / "organized.pcd"
    rows = ["1 0 0 5", "nan nan nan 0", "0 1 0 7", "nan nan nan 0"]
    path.write_text("# .PCD v0.7\nVERSION 0.7\nFIELDS x y z label\nSIZE 4 4 4 4\nTYPE F F F U\nCOUNT 1 1 1 1\n"
                    "WIDTH 2\nHEIGHT 2\nVIEWPOINT 0.5 0 2 1 0 0 0\nPOINTS 4\nDATA ascii\n" + "\n".join(rows) + "\n")
    cloud = load_scan(path)
    assert len(cloud) == 2 and cloud.meta["dropped_nonfinite"] == 2
    assert cloud.viewpoint.tolist() == [0.5, 0.0, 2.0]
    assert cloud.attrs["label"].tolist() == [5, 7]


def test_off_mesh_through_pymeshlab(tmp_path):
    path = tmp_path / "tri.off"
    path.write_text("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n")
    cloud = load_scan(path)
    assert cloud.is_mesh and len(cloud) == 3


def test_ply_round_trip_keeps_attributes_normals_and_viewpoint(tmp_path):
    rng = np.random.default_rng(0)
    cloud = Cloud(rng.random((50, 3)), normals=np.tile([0.0, 0.0, 1.0], (50, 1)), colors=np.full((50, 3), 0.5),
                  faces=[[0, 1, 2]], attrs={"object": np.arange(50, dtype=np.int32),
                                            "synthesized": np.ones(50, np.uint8)}, viewpoint=[1, 2, 3])
    save_ply(cloud, tmp_path / "c.ply")
    back = load_scan(tmp_path / "c.ply")
    assert np.array_equal(back.points, cloud.points) and back.faces.tolist() == [[0, 1, 2]]
    assert back.attrs["object"].tolist() == list(range(50)) and back.attrs["synthesized"].all()
    assert back.viewpoint.tolist() == [1.0, 2.0, 3.0] and np.allclose(back.colors, 128 / 255)


@pytest.mark.parametrize("name, content, message", [
    ("unknown.las", b"x", "unknown format '.las'"),
    ("noxyz.ply", b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float q\nend_header\n1\n", "no x y z"),
    ("junk.pcd", b"hello\n", "not a PCD file"),
])
def test_bad_files_get_one_line_reasons(tmp_path, name, content, message):
    path = tmp_path / name
    path.write_bytes(content)
    with pytest.raises(ScanError, match=message) as caught:
        load_scan(path)
    assert "\n" not in str(caught.value)
