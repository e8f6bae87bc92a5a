# SPDX-License-Identifier: BSD-3-Clause
"""mirror-complete on a 2 x 1.5 x 1 box seen from 3 sides, with analytic corners and viewpoint."""

import doctest
import importlib

import numpy as np
import pytest
from scipy.spatial import cKDTree

from symfilter.filters._mirror_scoring import RAY_VOXELS, SUPPORT_VOXELS, Rays
from symfilter.filters.mirror_complete import mirror_complete
from symfilter.plugin import Cloud, Document

# the package attribute of the same name is the filter, not the module
module = importlib.import_module("symfilter.filters.mirror_complete")

HALF = np.array([1.0, 0.75, 0.5])
VIEWPOINT = np.array([4.0, 3.5, 3.0])
VOXEL = 0.1


def face(axis: int, sign: int, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    u, w = [a for a in range(3) if a != axis]
    grid_u, grid_w = np.meshgrid(np.arange(-HALF[u] + spacing / 2, HALF[u], spacing),
                                 np.arange(-HALF[w] + spacing / 2, HALF[w], spacing), indexing="ij")
    points = np.zeros((grid_u.size, 3))
    points[:, u], points[:, w], points[:, axis] = grid_u.ravel(), grid_w.ravel(), sign * HALF[axis]
    normals = np.zeros_like(points)
    normals[:, axis] = sign
    return points, normals


def box_corners() -> np.ndarray:
    """make-corners' output for the 3 visible faces: per pair, both faces' ends of their shared edge."""
    corners = []
    for a, b in [(0, 1), (0, 2), (1, 2)]:
        far = HALF.copy()
        far[3 - a - b] *= -1
        corners += [far, HALF, far, HALF]
    return np.array(corners)


def box(spacing: float = 0.03, noise: float = 0.002, **meta) -> Cloud:
    faces = [face(axis, 1, spacing) for axis in range(3)]
    points = np.concatenate([p for p, _ in faces])
    points += np.random.default_rng(0).normal(0.0, noise, points.shape)
    edge = (np.abs(np.abs(points) - HALF) < 0.05).sum(axis=1) >= 2
    return Cloud(points, normals=np.concatenate([n for _, n in faces]), name="box", viewpoint=VIEWPOINT,
                 attrs={"edge": edge.astype(np.uint8)},
                 meta={"corners": box_corners().tolist(), **meta})


def hidden_faces(spacing: float = 0.05) -> np.ndarray:
    return np.concatenate([face(axis, -1, spacing)[0] for axis in range(3)])


def skewed_parallelepiped(spacing: float = 0.03) -> Cloud:
    """Three faces of a parallelepiped with unequal, oblique edges: no reflective symmetry."""
    edges = np.array([[-2.0, 0, 0], [-0.7, -1.4, 0], [0.4, -0.3, -1.0]])
    parts = []
    for i, j in [(0, 1), (0, 2), (1, 2)]:
        s, t = np.meshgrid(np.linspace(0, 1, int(np.linalg.norm(edges[i]) / spacing)),
                           np.linspace(0, 1, int(np.linalg.norm(edges[j]) / spacing)), indexing="ij")
        parts.append(s.reshape(-1, 1) * edges[i] + t.reshape(-1, 1) * edges[j])
    corners = np.r_[np.zeros((1, 3)), edges]
    return Cloud(np.concatenate(parts), name="skewed", viewpoint=[3.0, 3.0, 3.0],
                 meta={"corners": corners.tolist()})


def split(out):
    return (out[0], out[1:]) if isinstance(out, list) else (out, [])


def test_visibility_score_accepts_the_three_mid_planes_and_covers_the_hidden_faces():
    result, _ = split(mirror_complete(box()))
    planes = result.meta["symmetry_planes"]
    normals = np.array([p["normal"] for p in planes])
    assert len(planes) == 3
    assert sorted(np.argmax(np.abs(normals), axis=1)) == [0, 1, 2]
    assert np.all(np.abs(normals).max(axis=1) > 0.999)
    assert np.all(np.abs([p["d"] for p in planes]) < 0.01)  # through the box's centre
    distance = cKDTree(result.points).query(hidden_faces())[0]
    assert np.mean(distance <= 2 * VOXEL) > 0.9
    assert set(np.unique(result.attrs["synthesized"])) == {0, 1}
    assert "warnings" not in result.meta["report"]


def test_visibility_score_rejects_the_diagonal_planes_of_all_pairs():
    result, _ = split(mirror_complete(box(), corner_pairs="all"))
    report = result.meta["report"]
    assert len(report["candidates"]) == 6
    assert len(report["accepted"]) == 3
    for candidate in report["candidates"]:
        axis_aligned = max(np.abs(candidate["normal"])) > 0.999
        assert candidate["accepted"] == axis_aligned
        if not axis_aligned:
            assert candidate["violation_fraction"] > 0.1
            assert "violation_fraction" in candidate["rejected_because"]


def test_thesis_sum_score_cannot_accept_the_true_planes():
    """The numbers behind the default: the thesis's summed NN distance is far above its
    acceptance score 2.0 for the true planes, and a false plane scores below a true one."""
    result, _ = split(mirror_complete(box(), corner_pairs="all", score="sum"))
    report = result.meta["report"]
    true = {int(np.argmax(np.abs(c["normal"]))): c["summed_nn_distance"] for c in report["candidates"]
            if max(np.abs(c["normal"])) > 0.999}
    false = [c["summed_nn_distance"] for c in report["candidates"] if max(np.abs(c["normal"])) <= 0.999]
    assert report["accepted"] == []
    assert "no candidate plane accepted" in report["warnings"][0]
    assert min(true.values()) > 30 * 2.0
    assert min(false) < max(true.values())  # no threshold separates them
    assert true[0] == pytest.approx(67.7, rel=0.05)
    assert true[1] == pytest.approx(91.6, rel=0.05)
    assert true[2] == pytest.approx(163.8, rel=0.05)


def test_non_symmetric_object_accepts_nothing_and_warns():
    for pairs in ("nearest", "all"):
        result, aux = split(mirror_complete(skewed_parallelepiped(), corner_pairs=pairs))
        assert result.meta["symmetry_planes"] == []
        assert aux == []
        assert any("no candidate plane accepted" in w for w in result.meta["report"]["warnings"])
        assert np.all(result.attrs["synthesized"] == 0)


@pytest.mark.parametrize("cloud, why", [
    (Cloud(np.zeros((1, 3)), meta={"corners": box_corners().tolist()}), "1 point"),
    (Cloud(np.empty((0, 3))), "0 point"),
    (box().replace(meta={}), "0 corner"),
    (box().replace(meta={"corners": [[1.0, 0.75, 0.5]] * 4}), "merge into 1"),
])
def test_degenerate_input_is_returned_unchanged_with_a_warning(cloud, why):
    out = mirror_complete(cloud)
    assert isinstance(out, Cloud)
    assert np.array_equal(out.points, cloud.points)
    assert any(why in w for w in out.meta["report"]["warnings"])
    assert out.meta["symmetry_planes"] == []


def test_normals_are_mirrored():
    result, _ = split(mirror_complete(box()))
    inner = (np.abs(result.points[:, 1]) < 0.45) & (np.abs(result.points[:, 2]) < 0.25)
    back = inner & (result.points[:, 0] < -0.9)  # interior of the hidden face x = -1
    assert back.sum() > 5
    assert np.all(result.attrs["synthesized"][back] == 1)
    assert np.all(result.normals[back] @ np.array([-1.0, 0, 0]) > 0.99)


def test_attributes_are_carried_over():
    result, _ = split(mirror_complete(box()))
    assert {"edge", "synthesized", "mirror"} <= set(result.attrs)
    mirror = result.attrs["mirror"]
    assert set(np.unique(mirror)) == {-1, 0, 1, 2}
    assert np.all(result.attrs["synthesized"][mirror == -1] == 0)
    assert result.attrs["edge"].sum() > 0


def test_is_deterministic():
    first, first_aux = split(mirror_complete(box(), corner_pairs="all"))
    second, second_aux = split(mirror_complete(box(), corner_pairs="all"))
    assert np.array_equal(first.points, second.points)
    assert np.array_equal(first.normals, second.normals)
    assert all(np.array_equal(first.attrs[k], second.attrs[k]) for k in first.attrs)
    assert first.meta["report"] == second.meta["report"]
    assert np.array_equal(first_aux[0].points, second_aux[0].points)


def test_drop_occluding_removes_mirrored_points_in_front_of_the_observed_surface():
    # the 'mean' score accepts diagonal planes, whose mirrors partly hide the visible faces
    kept, _ = split(mirror_complete(box(), corner_pairs="all", score="mean", drop_occluding=False))
    dropped, _ = split(mirror_complete(box(), corner_pairs="all", score="mean", drop_occluding=True))
    assert kept.meta["report"]["occluding_points_dropped"] == 0
    assert dropped.meta["report"]["occluding_points_dropped"] > 20
    support = SUPPORT_VOXELS * VOXEL
    rays = Rays(box().points, VIEWPOINT, RAY_VOXELS * VOXEL, support)
    observed = cKDTree(box().points)

    def occluding(cloud):
        points = cloud.points[cloud.attrs["synthesized"] == 1]
        return int(np.sum(rays.free(points) & (observed.query(points)[0] > support)))

    assert occluding(kept) > 20
    assert occluding(dropped) <= occluding(kept) / 10


def test_plane_layer_has_one_square_per_plane():
    result, aux = split(mirror_complete(box()))
    (quads,) = aux
    assert (quads.name, quads.role) == ("box-mirrors", "aux")
    assert (len(quads), len(quads.faces)) == (12, 6)
    for index, plane in enumerate(result.meta["symmetry_planes"]):
        corners = quads.points[4 * index:4 * index + 4]
        assert np.allclose(corners @ plane["normal"] + plane["d"], 0.0, atol=1e-9)
        assert np.linalg.norm(corners[1] - corners[0]) == pytest.approx(result.bbox_diagonal)
    assert isinstance(mirror_complete(box(), plane_layer=False), Cloud)


def test_fill_bottom_adds_the_footprint_on_the_support_plane():
    result, _ = split(mirror_complete(box(support_plane=[0.0, 0.0, 2.0, 1.0]), fill_bottom=True,
                                      corner_pairs="all", score="mean", drop_occluding=False))
    assert result.meta["report"]["footprint_points"] > 0
    bottom = np.abs(result.points[:, 2] + 0.5) < 0.05
    footprint = face(2, -1, 0.05)[0]
    assert np.mean(cKDTree(result.points[bottom]).query(footprint)[0] < 2 * VOXEL) > 0.95
    plain, _ = split(mirror_complete(box(), fill_bottom=True))
    assert any("support_plane" in w for w in plain.meta["report"]["warnings"])


def test_without_viewpoint_the_visibility_score_falls_back_to_mean():
    result, _ = split(mirror_complete(box().replace(viewpoint=None)))
    report = result.meta["report"]
    assert report["score"] == "mean"
    assert any("fell back to 'mean'" in w for w in report["warnings"])
    assert "violation_fraction" not in report["candidates"][0]


def test_runner_moves_the_report_and_passes_support_layers_through():
    support = Cloud(np.zeros((3, 3)), name="table", role="support")
    doc, entry = mirror_complete.spec.bind(voxel_size="4%").run(Document([box(), support]))
    assert [c.name for c in doc.layers] == ["box", "box-mirrors", "table"]
    assert all("report" not in c.meta for c in doc.layers)
    (explained,) = entry["explain"]
    assert explained["layer"] == "box" and len(explained["accepted"]) == 3


def planes_summary(result: Cloud) -> dict:
    return {"planes": [[round(v, 4) + 0.0 for v in p["normal"] + [p["d"]]] for p in result.meta["symmetry_planes"]]}


def test_golden_box(golden):
    out = mirror_complete(box())
    golden.check("mirror-complete/box", list(out), rel_tol=1e-6, geometry=True, extra=planes_summary(out[0]))


def test_golden_box_can_fail(golden):
    result, aux = split(mirror_complete(box()))
    moved = result.replace(points=result.points + [0.01, 0.0, 0.0])
    with pytest.raises(AssertionError):
        golden.compare("mirror-complete/box", [moved, *aux], rel_tol=1e-6, geometry=True,
                       extra=planes_summary(result))
    with pytest.raises(AssertionError, match="extra"):
        golden.compare("mirror-complete/box", [result, *aux], rel_tol=1e-6, geometry=True,
                       extra={"planes": planes_summary(result)["planes"][:2]})


def test_golden_box_fill_bottom(golden):
    out = mirror_complete(box(support_plane=[0.0, 0.0, 1.0, 0.5]), fill_bottom=True)
    golden.check("mirror-complete/box-fill-bottom", list(out), rel_tol=1e-6, geometry=True)


def test_golden_box_fill_bottom_can_fail(golden):
    result, aux = split(mirror_complete(box(support_plane=[0.0, 0.0, 1.0, 0.5]), fill_bottom=True))
    # same bbox and counts, one point moved inside the object: only the geometry check sees it
    points = result.points.copy()
    points[0] = result.points.mean(axis=0)
    with pytest.raises(AssertionError):
        golden.compare("mirror-complete/box-fill-bottom", [result.replace(points=points), *aux],
                       rel_tol=1e-6, geometry=True)


def test_docstring_examples():
    outcome = doctest.testmod(module)
    assert outcome.attempted > 0 and outcome.failed == 0
