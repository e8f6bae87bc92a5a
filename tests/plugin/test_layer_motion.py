# SPDX-License-Identifier: BSD-3-Clause
"""A MeshLab built-in that moves a layer (Transform: Rotate, Translate, Scale, Freeze Matrix) moves
what the layer carries with it: the viewpoint, the support plane, planes, corners and axes. And a
built-in asked to go over all layers runs once, as in MeshLab."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

pytest.importorskip("pymeshlab")

from symfilter.cli import main  # noqa: E402
from symfilter.plugin.io import load_scan  # noqa: E402
from symfilter.plugin.motion import affine_motion, moved_layer  # noqa: E402

SAMPLES = Path(__file__).resolve().parents[2] / "samples"
SCENE = SAMPLES / "scenes" / "tabletop.ply"


def _rotation_z(degrees: float) -> np.ndarray:
    a = np.radians(degrees)
    return np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])


@pytest.mark.parametrize("linear", [
    _rotation_z(35.0),
    2.5 * _rotation_z(-80.0),
    np.diag([1.0, -1.0, 1.0]),  # MeshLab's flip
    np.diag([1.0, 3.0, 0.5]) @ _rotation_z(20.0),  # a non-uniform scale
])
def test_a_matrix_applied_to_the_vertices_is_found(linear):
    points = np.random.default_rng(0).normal(size=(500, 3))
    offset = np.array([0.3, -2.0, 5.0])
    found = affine_motion(points, points @ linear.T + offset)
    assert found is not None
    np.testing.assert_allclose(found[0], linear, atol=1e-9)
    np.testing.assert_allclose(found[1], offset, atol=1e-9)


def test_a_flat_layer_still_gives_its_rotation():
    u, v = np.meshgrid(np.linspace(0, 1, 20), np.linspace(0, 1, 20))
    table = np.c_[u.ravel(), v.ravel(), np.zeros(u.size)]
    turn = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]) @ _rotation_z(10.0)
    linear, offset = affine_motion(table, table @ turn.T + [0.0, 0.0, 1.0])
    np.testing.assert_allclose(linear, turn, atol=1e-9)
    np.testing.assert_allclose(offset, [0.0, 0.0, 1.0], atol=1e-9)


def test_no_motion_is_read_into_a_smoothing_or_an_unchanged_layer():
    points = np.random.default_rng(1).normal(size=(300, 3))
    assert affine_motion(points, points.copy()) is None
    assert affine_motion(points, points + np.random.default_rng(2).normal(scale=1e-3, size=points.shape)) is None
    assert affine_motion(points, points[:-1]) is None
    assert affine_motion(points, points[::-1]) is None  # the same points, reordered
    broken = points.copy()
    broken[7, 0] = np.nan
    assert affine_motion(broken, broken + 1.0) is None and affine_motion(points, broken) is None
    # four vertices fit any change with a general matrix exactly: only a similarity is read into so few
    four = points[:4]
    assert affine_motion(four, np.c_[four[:, 0] ** 2, four[:, 1] ** 3, four[:, 2]]) is None
    assert affine_motion(four, four @ _rotation_z(30.0).T + 2.0) is not None


def test_a_tiny_scale_is_a_matrix_and_a_stretch_drops_the_support_noise():
    points = np.random.default_rng(3).normal(size=(100, 3))
    linear, _ = affine_motion(points, 1e-5 * points)
    np.testing.assert_allclose(linear, 1e-5 * np.eye(3), rtol=1e-9, atol=1e-15)
    meta = {"support_noise": {"sigma": 0.002, "range": 1.0}, "support_plane": [0.0, 0.0, 1.0, 0.0]}
    assert "support_noise" not in moved_layer(None, meta, np.diag([1.0, 1.0, 3.0]), np.zeros(3))[1]
    assert moved_layer(None, meta, 1e-5 * np.eye(3), np.zeros(3))[1]["support_noise"]["sigma"] == pytest.approx(2e-8)


def test_the_metadata_moves_with_the_points_and_the_camera_stays_on_the_planes_side():
    linear, offset = 2.0 * _rotation_z(90.0), np.array([1.0, 0.0, 0.0])
    viewpoint = np.array([0.0, 0.0, 3.0])
    meta = {"support_plane": [0.0, 0.0, 1.0, -1.0],  # z = 1, the camera above it
            "planes": [{"id": 0, "normal": [1.0, 0.0, 0.0], "d": -2.0, "points": 9, "centroid": [2.0, 0.0, 0.0]}],
            "symmetry_planes": [{"normal": [0.0, 1.0, 0.0], "d": 0.0, "point": [0.0, 0.0, 0.0]}],
            "corners": [[1.0, 1.0, 1.0]], "rotation_axis": {"direction": [0.0, 0.0, 1.0], "point": [1.0, 0.0, 0.0]},
            "support_noise": {"sigma": 0.002, "range": 1.5}, "grid": [640, 480]}
    moved_viewpoint, moved = moved_layer(viewpoint, meta, linear, offset)
    np.testing.assert_allclose(moved_viewpoint, [1.0, 0.0, 6.0])
    np.testing.assert_allclose(moved["support_plane"], [0.0, 0.0, 1.0, -2.0], atol=1e-12)  # z = 2
    plane = np.asarray(moved["support_plane"])
    assert plane[:3] @ moved_viewpoint + plane[3] > 0
    np.testing.assert_allclose(moved["planes"][0]["normal"], [0.0, 1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(moved["planes"][0]["d"], -4.0, atol=1e-12)  # x = 2 became y = 4
    np.testing.assert_allclose(moved["planes"][0]["centroid"], [1.0, 4.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(moved["symmetry_planes"][0]["normal"], [-1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(moved["symmetry_planes"][0]["d"], 1.0, atol=1e-12)  # y = 0 became x = 1
    np.testing.assert_allclose(moved["corners"], [[-1.0, 2.0, 2.0]], atol=1e-12)
    np.testing.assert_allclose(moved["rotation_axis"]["point"], [1.0, 2.0, 0.0], atol=1e-12)
    assert moved["support_noise"] == pytest.approx({"sigma": 0.004, "range": 3.0})
    assert moved["grid"] == [640, 480] and meta["support_plane"] == [0.0, 0.0, 1.0, -1.0]  # the input is untouched


def test_a_builtin_that_leaves_nan_vertices_fails_nothing_after_it(tmp_path):
    """x / (x - x) makes NaN coordinates; the next built-in's motion check used to raise (SVD did not converge)."""
    chain = tmp_path / "nan.mlx"
    chain.write_text((SAMPLES / "chains" / "tabletop.mlx").read_text().replace("</FilterScript>", (
        ' <filter name="Per Vertex Geometric Function"><Param name="x" type="RichString" value="x/(x-x)"/>'
        '<Param name="y" type="RichString" value="y"/><Param name="z" type="RichString" value="z"/>'
        '<Param name="onselected" type="RichBool" value="false"/></filter>\n' + _rotate(10.0) + "</FilterScript>")))
    result = CliRunner().invoke(main, ["run", str(chain), str(SCENE), "-o", str(tmp_path / "out")])
    assert result.exit_code == 0, result.output


def _chain(tmp_path: Path, name: str, rotate_after_separate: str, rotate_at_end: str = "") -> Path:
    source = (SAMPLES / "chains" / "tabletop-complete.mlx").read_text()
    head, tail = source.split(' <filter name="Symmetry Complete">')
    chain = tmp_path / name
    chain.write_text(head + rotate_after_separate + ' <filter name="Symmetry Complete">'
                     + tail.replace("</FilterScript>", rotate_at_end + "</FilterScript>"))
    return chain


def _rotate(angle: float, freeze: bool = True, all_layers: bool = False) -> str:
    return (f' <filter name="Transform: Rotate"><Param name="rotAxis" type="RichEnum" value="2" enum_cardinality="4"/>'
            f'<Param name="rotCenter" type="RichEnum" value="0" enum_cardinality="3"/>'
            f'<Param name="angle" type="RichDynamicFloat" value="{angle}" min="-360" max="360"/>'
            f'<Param name="Freeze" type="RichBool" value="{str(freeze).lower()}"/>'
            f'<Param name="ToAll" type="RichBool" value="{str(all_layers).lower()}"/></filter>\n')


def _run(chain: Path, out: Path) -> dict:
    result = CliRunner().invoke(main, ["run", str(chain), str(SCENE), "-o", str(out), "--reproducible"])
    assert result.exit_code == 0, result.output
    report = json.loads((out / "tabletop.json").read_text())
    return {layer["layer"]: layer["points_added"] for step in report["filters"] if step["filter"] == "symmetry-complete"
            for layer in step["explain"]}


@pytest.mark.parametrize("freeze", [True, False])
def test_a_rotation_between_separate_and_the_completion_changes_nothing_but_the_frame(tmp_path, freeze):
    """Completing then turning the scene, or turning it then completing, add the same: the viewpoint
    and the support plane turn with the points (before, they stayed: 28,699 points out instead of
    46,205). Not bit for bit: the searches' voxel grids and candidate directions are the world's."""
    turned_first = _run(_chain(tmp_path, "mid.mlx", _rotate(90.0, freeze)), tmp_path / "mid")
    turned_last = _run(_chain(tmp_path, "last.mlx", "", _rotate(90.0)), tmp_path / "last")
    assert turned_first.keys() == turned_last.keys() and len(turned_last) >= 3
    for layer, added in turned_last.items():
        assert turned_first[layer] == pytest.approx(added, rel=0.03, abs=20), layer
    assert sum(turned_first.values()) == pytest.approx(sum(turned_last.values()), rel=0.01)


def test_a_builtin_over_all_layers_runs_once(tmp_path):
    """Rotate by 10 degrees 'apply to all layers' after separate: every layer turns by 10 degrees, not
    by 10 degrees once per object layer (30 degrees on this three-object scene, before)."""
    plain = tmp_path / "plain.mlx"
    plain.write_text((SAMPLES / "chains" / "tabletop.mlx").read_text())
    turned = tmp_path / "turned.mlx"
    turned.write_text(plain.read_text().replace("</FilterScript>", _rotate(10.0, all_layers=True) + "</FilterScript>"))
    for chain in (plain, turned):
        result = CliRunner().invoke(main, ["run", str(chain), str(SCENE), "-o", str(tmp_path / chain.stem), "--reproducible"])
        assert result.exit_code == 0, result.output
    before = sorted((tmp_path / "plain" / "tabletop").glob("*.ply"))
    after = sorted((tmp_path / "turned" / "tabletop").glob("*.ply"))
    assert [p.name for p in before] == [p.name for p in after] and sum("object" in p.name for p in before) >= 3
    for was, now in zip(before, after):
        np.testing.assert_allclose(load_scan(now).points, load_scan(was).points @ _rotation_z(10.0).T, atol=1e-9)


@pytest.mark.parametrize("freeze", [True, False])
def test_a_layer_turned_by_hand_in_a_meshset_keeps_its_viewpoint_and_support(freeze):
    """Python API: separate, then pymeshlab's own rotation of one object layer, then the completion
    adds what it adds unturned (before, the viewpoint and the support plane stayed where they were)."""
    import symfilter

    def completed(turn: bool) -> int:
        meshset = symfilter.MeshSet()
        meshset.load_new_mesh(str(SCENE))
        meshset.separate(split="convexity", min_cluster_size=220)
        layer = next(i for i in range(meshset.mesh_number()) if meshset.mesh(i).label() == "object-00")
        meshset.set_current_mesh(layer)
        if turn:
            meshset.compute_matrix_from_rotation(rotaxis="Z axis", angle=90.0, freeze=freeze)
        return sum(len(layer) for layer in meshset.symmetry_complete() if layer.role == "object")

    assert completed(True) == pytest.approx(completed(False), rel=0.03)


def test_a_flat_table_mirrored_with_its_objects_keeps_the_camera_on_its_side(tmp_path):
    """Flip X on all layers after separate: the sample's table lies exactly on z = 0, so its own vertices
    cannot tell the mirror from a half turn; the objects moved by the same run decide (before: the
    table's viewpoint landed below it, at z = -4.75)."""
    flip = ('<filter name="Transform: Flip and/or swap axis"><Param name="flipX" type="RichBool" value="true"/>'
            '<Param name="Freeze" type="RichBool" value="true"/><Param name="allLayers" type="RichBool" value="true"/>'
            '</filter>\n')
    chain = tmp_path / "flip.mlx"
    chain.write_text((SAMPLES / "chains" / "tabletop.mlx").read_text().replace("</FilterScript>", flip + "</FilterScript>"))
    result = CliRunner().invoke(main, ["run", str(chain), str(SCENE), "-o", str(tmp_path / "out")])
    assert result.exit_code == 0, result.output
    camera = load_scan(SCENE).viewpoint * [-1.0, 1.0, 1.0]
    for layer in sorted((tmp_path / "out" / "tabletop").glob("*.ply")):
        np.testing.assert_allclose(load_scan(layer).viewpoint, camera, atol=1e-9, err_msg=layer.name)
