# SPDX-License-Identifier: BSD-3-Clause
"""Scripts in the forms of older MeshLab releases run after translation with the result of today's
script, and `upgrade_mlx` writes that script and lists every change (issue 12).

The corpus is written here by a seeded generator: one old-form script per entry of
``plugin/meshlab_renames.json`` or construct, each next to the modern filters pymeshlab records."""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pytest

pymeshlab = pytest.importorskip("pymeshlab")

from symfilter.plugin.cloud import Document  # noqa: E402
from symfilter.plugin.io import load_scan  # noqa: E402
from symfilter.plugin.mlx import ChainError, parse_mlx, renames, upgrade_mlx  # noqa: E402
from symfilter.plugin.script import run_chain  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))
from meshlab_chains import layers_of, reference  # noqa: E402

sys.path.insert(0, str(Path(__file__).parents[1]))
from conftest import nn_distance  # noqa: E402

SAMPLES = Path(__file__).resolve().parents[2] / "samples"


@dataclass
class Case:
    """An old-form script and the modern filters (pymeshlab names and arguments) it stands for."""

    name: str
    kind: str  # "mesh" or "points"
    old: str  # <filter> elements in the old form
    modern: list[tuple[str, dict]]
    prefix: list[tuple[str, dict]] = field(default_factory=list)  # modern filters run first in both
    doctype: str = "<!DOCTYPE FilterScript>\n"
    covers: str = ""  # the table entry or construct this case checks


def _b(value: bool) -> str:
    return "true" if value else "false"


def corpus(seed: int = 12) -> list[Case]:
    """One old-form script per renamed filter, parameter rule and construct; values drawn from ``seed``."""
    rng = np.random.default_rng(seed)
    r = lambda low, high: float(np.round(rng.uniform(low, high), 4))  # noqa: E731
    a, b, c = r(-0.5, 0.5), r(-0.5, 0.5), r(-0.5, 0.5)
    angle, scale, faces = r(-90, 90), r(0.5, 2.0), int(rng.integers(200, 600))
    ratio, disp = r(20, 60), r(0.0, 0.2)
    # Screened Poisson gets threads=1 (a parameter of later releases): OpenMP threads crawl on a busy machine
    cases = [
        Case("remove-duplicated-vertex", "mesh", '<filter name="Remove Duplicated Vertex"/>',
             [("meshing_remove_duplicate_vertices", {})], covers="Remove Duplicated Vertex"),
        Case("remove-unreferenced-vertex", "mesh", '<filter name="Remove Unreferenced Vertex"/>',
             [("meshing_remove_unreferenced_vertices", {})], covers="Remove Unreferenced Vertex"),
        Case("split-vertexes", "mesh",
             f'<filter name="Split Vertexes Incident on Non Manifold Faces"><Param name="VertDispRatio" '
             f'type="RichFloat" value="{disp!r}"/></filter>',
             [("meshing_repair_non_manifold_vertices", {"vertdispratio": disp})],
             covers="Split Vertexes Incident on Non Manifold Faces"),
        Case("box", "mesh", f'<filter name="Box"><Param name="size" type="RichFloat" value="{scale!r}"/></filter>',
             [("create_cube", {"size": scale})], covers="Box"),
        Case("quadric", "mesh",
             f'<filter name="Quadric Edge Collapse Decimation"><Param name="TargetFaceNum" type="RichInt" '
             f'value="{faces}"/><Param name="QualityThr" type="RichFloat" value="0.3"/>'
             '<Param name="PreserveBoundary" type="RichBool" value="false"/>'
             '<Param name="PreserveTopology" type="RichBool" value="true"/></filter>',
             [("meshing_decimation_quadric_edge_collapse", {"targetfacenum": faces, "qualitythr": 0.3,
                                                             "preserveboundary": False, "preservetopology": True})],
             covers="Quadric Edge Collapse Decimation"),
        Case("quadric-texture", "mesh",
             f'<filter name="Quadric Edge Collapse Decimation (with texture)"><Param name="TargetFaceNum" '
             f'type="RichInt" value="{faces}"/><Param name="Extratcoordw" type="RichFloat" value="1"/></filter>',
             [("meshing_decimation_quadric_edge_collapse_with_texture", {"targetfacenum": faces, "extratcoordw": 1.0})],
             prefix=[("compute_texcoord_parametrization_triangle_trivial_per_wedge", {"textdim": 256})],
             covers="Quadric Edge Collapse Decimation (with texture)"),
        Case("geometric-function", "mesh",
             f'<filter name="Geometric Function"><Param name="x" type="RichString" value="x+({a!r})"/>'
             f'<Param name="y" type="RichString" value="y*{scale!r}"/><Param name="z" type="RichString" value="z"/>'
             "</filter>",
             [("compute_coord_by_function", {"x": f"x+({a!r})", "y": f"y*{scale!r}", "z": "z"})],
             covers="Geometric Function"),
        Case("move-translate", "mesh",
             '<filter name="Transform: Move, Translate, Center">'
             f'<Param name="axisX" type="RichDynamicFloat" value="{a!r}" min="-500" max="500"/>'
             f'<Param name="axisY" type="RichDynamicFloat" value="{b!r}" min="-500" max="500"/>'
             f'<Param name="axisZ" type="RichDynamicFloat" value="{c!r}" min="-500" max="500"/>'
             '<Param name="centerFlag" type="RichBool" value="false"/><Param name="Freeze" type="RichBool" '
             'value="true"/><Param name="ToAll" type="RichBool" value="false"/></filter>',
             [("compute_matrix_from_translation", {"traslmethod": 0, "axisx": a, "axisy": b, "axisz": c,
                                                   "freeze": True, "alllayers": False})],
             covers="Transform: Move, Translate, Center"),
        Case("move-center", "mesh",
             '<filter name="Transform: Move, Translate, Center"><Param name="centerFlag" type="RichBool" value="true"/>'
             '<Param name="Freeze" type="RichBool" value="true"/></filter>',
             [("compute_matrix_from_translation", {"traslmethod": 2, "freeze": True})],
             covers="Transform: Move, Translate, Center (centerFlag)"),
        Case("scale", "mesh",
             f'<filter name="Transform: Scale"><Param name="axisX" type="RichFloat" value="{scale!r}"/>'
             '<Param name="uniformFlag" type="RichBool" value="true"/>'
             '<Param name="scaleCenter" type="RichEnum" value="1" enum_cardinality="3"/>'
             '<Param name="customCenter" type="RichPoint3f" x="0" y="0" z="0"/>'
             '<Param name="unitFlag" type="RichBool" value="false"/><Param name="Freeze" type="RichBool" value="true"/>'
             '<Param name="ToAll" type="RichBool" value="false"/></filter>',
             [("compute_matrix_from_scaling_or_normalization", {"axisx": scale, "uniformflag": True, "scalecenter": 1,
                                                                 "unitflag": False, "freeze": True,
                                                                 "alllayers": False})],
             covers="Transform: Scale"),
        Case("freeze-matrix", "mesh", '<filter name="Freeze Current Matrix"/>', [("apply_matrix_freeze", {})],
             prefix=[("compute_matrix_from_translation", {"axisx": a, "axisz": c, "freeze": False})],
             covers="Freeze Current Matrix"),
        Case("rotate-to-all", "mesh",
             f'<filter name="Transform: Rotate"><Param name="rotAxis" type="RichEnum" value="2" enum_cardinality="4"/>'
             f'<Param name="angle" type="RichDynamicFloat" value="{angle!r}" min="-360" max="360"/>'
             '<Param name="customAxis" type="RichPoint3f" x="0" y="0" z="1"/>'
             '<Param name="Freeze" type="RichBool" value="true"/><Param name="ToAll" type="RichBool" value="false"/>'
             "</filter>",
             [("compute_matrix_from_rotation", {"rotaxis": 2, "angle": angle, "customaxis": np.array([0.0, 0, 1]),
                                                "freeze": True, "alllayers": False})],
             covers="Transform: Rotate / ToAll"),
        Case("ball-pivoting", "points",
             '<filter name="Ball Pivoting Surface Reconstruction"><Param name="BallRadius" type="RichAbsPerc" '
             'value="0.04" min="0" max="4"/><Param name="Clustering" type="RichFloat" value="20"/>'
             '<Param name="CreaseThr" type="RichFloat" value="90"/><Param name="DeleteFaces" type="RichBool" '
             'value="false"/></filter>',
             [("generate_surface_reconstruction_ball_pivoting", {"ballradius": pymeshlab.PureValue(0.04)})],
             covers="Ball Pivoting Surface Reconstruction"),
        Case("t-vertices-flip", "manifold",
             f'<filter name="Remove T-Vertices by edge flip"><Param name="Threshold" type="RichFloat" value="{ratio!r}"/>'
             '<Param name="Repeat" type="RichBool" value="true"/></filter>',
             [("meshing_remove_t_vertices", {"method": 1, "threshold": ratio, "repeat": True})],
             covers="Remove T-Vertices by edge flip"),
        Case("t-vertices-collapse", "manifold",
             f'<filter name="Remove T-Vertices by edge collapse"><Param name="Threshold" type="RichFloat" '
             f'value="{ratio!r}"/><Param name="Repeat" type="RichBool" value="false"/></filter>',
             [("meshing_remove_t_vertices", {"method": 0, "threshold": ratio, "repeat": False})],
             covers="Remove T-Vertices by edge collapse"),
        Case("reorient", "manifold", '<filter name="Re-Orient all faces coherentely"/>',
             [("meshing_re_orient_faces_coherently", {})], prefix=[("meshing_invert_face_orientation", {})],
             covers="Re-Orient all faces coherentely"),
        Case("smooth-normals", "points",
             '<filter name="Smooths normals on a point sets"><Param name="K" type="RichInt" value="8"/>'
             '<Param name="useDist" type="RichBool" value="false"/></filter>',
             [("apply_normal_point_cloud_smoothing", {"k": 8, "usedist": False})],
             covers="Smooths normals on a point sets"),
        Case("non-manifold-edges", "mesh", '<filter name="Remove Faces from Non Manifold Edges"/>',
             [("meshing_repair_non_manifold_edges", {"method": 0})], covers="Remove Faces from Non Manifold Edges"),
        Case("screened-poisson-xml", "points",
             '<xmlfilter name="Screened Poisson Surface Reconstruction"><xmlparam name="cgDepth" value="0"/>'
             '<xmlparam name="confidence" value="false"/><xmlparam name="depth" value="6"/>'
             '<xmlparam name="fullDepth" value="5"/><xmlparam name="iters" value="8"/>'
             '<xmlparam name="pointWeight" value="4"/><xmlparam name="preClean" value="false"/>'
             '<xmlparam name="samplesPerNode" value="1.5"/><xmlparam name="scale" value="1.1"/>'
             '<xmlparam name="visibleLayer" value="false"/><xmlparam name="threads" value="1"/></xmlfilter>',
             [("generate_surface_reconstruction_screened_poisson", {"depth": 6, "threads": 1})],
             covers="Screened Poisson Surface Reconstruction / <xmlfilter>"),
        Case("compact-vertices", "mesh",
             '<filter name="Remove Duplicated Vertex"/><filter name="Compact vertices"/>',
             [("meshing_remove_duplicate_vertices", {})], covers="Compact vertices"),
        Case("compact-faces", "mesh",
             '<filter name="Remove Faces from Non Manifold Edges"/><filter name="Compact faces"/>',
             [("meshing_repair_non_manifold_edges", {"method": 0})], covers="Compact faces"),
        Case("convex-hull-reorient", "points",
             '<filter name="Convex Hull"><Param name="reorient" type="RichBool" value="true"/></filter>',
             [("generate_convex_hull", {})], covers="Convex Hull / reorient"),
        Case("strict-select", "mesh",
             f'<filter name="Conditional Vertex Selection"><Param name="condSelect" type="RichString" '
             f'value="x &lt; {a!r}"/><Param name="strictSelect" type="RichBool" value="true"/></filter>'
             '<filter name="Delete Selected Vertices"/>',
             [("compute_selection_by_condition_per_vertex", {"condselect": f"x < {a!r}"}),
              ("meshing_remove_selected_vertices", {})], covers="Conditional Vertex Selection / strictSelect"),
        Case("geometric-measures-xml", "mesh", '<xmlfilter name="Compute Geometric Measures"/>',
             [("get_geometric_measures", {})], covers="<xmlfilter> Compute Geometric Measures"),
        Case("topological-measures-xml", "mesh", '<xmlfilter name="Compute Topological Measures"/>',
             [("get_topological_measures", {})], covers="<xmlfilter> Compute Topological Measures"),
        Case("repeated-doctype", "mesh", '<filter name="Remove Duplicated Vertex"/>',
             [("meshing_remove_duplicate_vertices", {})], doctype="<!DOCTYPE FilterScript>\n<!DOCTYPE FilterScript>\n",
             covers="repeated <!DOCTYPE>"),
        Case("vertices-wrt-quality", "mesh",
             f'<filter name="Per Vertex Quality Function"><Param name="q" type="RichString" value="y"/></filter>'
             f'<filter name="Remove vertices wrt quality"><Param name="MaxQualityThr" type="RichAbsPerc" '
             f'value="{b!r}" min="-1" max="1"/></filter>',
             [("compute_scalar_by_function_per_vertex", {"q": "y"}),
              ("meshing_remove_vertices_by_scalar", {"maxqualitythr": pymeshlab.PureValue(b)})],
             covers="MeshLab 1.x spelling: Remove vertices wrt quality"),
        Case("isolated-diameter", "mesh",
             '<filter name="Remove isolated pieces (wrt diameter)"><Param name="MinComponentDiag" type="RichAbsPerc" '
             'value="0.3" min="0" max="3"/></filter>',
             [("meshing_remove_connected_component_by_diameter", {"mincomponentdiag": pymeshlab.PureValue(0.3)})],
             covers="MeshLab 1.x spelling: Remove isolated pieces (wrt diameter)"),
        Case("isolated-face-num", "mesh",
             f'<filter name="Remove isolated pieces (wrt face num)"><Param name="MinComponentSize" type="RichInt" '
             f'value="{faces // 4}"/></filter>',
             [("meshing_remove_connected_component_by_face_number", {"mincomponentsize": faces // 4})],
             covers="MeshLab 1.x spelling: Remove isolated pieces (wrt face num)"),
        Case("cleaning-chain-1.3", "mesh",
             '<filter name="Remove Duplicated Vertex"/><filter name="Remove Faces from Non Manifold Edges"/>'
             f'<filter name="Quadric Edge Collapse Decimation"><Param name="TargetFaceNum" type="RichInt" '
             f'value="{faces}"/></filter><filter name="Compact faces"/><filter name="Remove Unreferenced Vertex"/>',
             [("meshing_remove_duplicate_vertices", {}), ("meshing_repair_non_manifold_edges", {"method": 0}),
              ("meshing_decimation_quadric_edge_collapse", {"targetfacenum": faces}),
              ("meshing_remove_unreferenced_vertices", {})], covers="a whole MeshLab 1.3 cleaning chain"),
        Case("reconstruction-chain-2016", "manifold",
             '<filter name="Compute normals for point sets"><Param name="K" type="RichInt" value="10"/></filter>'
             '<xmlfilter name="Screened Poisson Surface Reconstruction"><xmlparam name="depth" value="5"/>'
             '<xmlparam name="threads" value="1"/></xmlfilter><filter name="Re-Orient all faces coherentely"/>',
             [("compute_normal_for_point_clouds", {"k": 10}),
              ("generate_surface_reconstruction_screened_poisson", {"depth": 5, "threads": 1}),
              ("meshing_re_orient_faces_coherently", {})], covers="a whole MeshLab 2016.12 reconstruction chain"),
    ]
    return cases


CASES = corpus()


def _save(folder: Path, name: str, vertices: np.ndarray, faces: np.ndarray) -> Path:
    meshset = pymeshlab.MeshSet()
    meshset.add_mesh(pymeshlab.Mesh(vertex_matrix=vertices, face_matrix=faces.astype(np.int32)))
    meshset.save_current_mesh(str(folder / name), save_vertex_normal=False)
    return folder / name


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> dict[str, Path]:
    """Seeded noisy spheres with the defects the cleaning filters act on, and a point scan.

    ``manifold``: some faces flipped, one edge split by a T-vertex closed with a sliver;
    ``mesh``: that, plus a loose piece with duplicated corners, unreferenced vertices and a
    third face on an edge (non-manifold).
    """
    folder = tmp_path_factory.mktemp("upgrade-inputs")
    meshset = pymeshlab.MeshSet()
    meshset.create_sphere(subdiv=3)
    sphere = meshset.current_mesh()
    rng = np.random.default_rng(7)
    vertices = sphere.vertex_matrix() * (1 + 0.02 * rng.standard_normal((sphere.vertex_number(), 1)))
    faces = sphere.face_matrix().copy()
    faces[:100] = faces[:100, ::-1]
    n = len(vertices)
    p, q, r = faces[200]
    vertices = np.vstack([vertices, (vertices[p] + vertices[q]) / 2])  # vertex n: the T-vertex on edge p-q
    faces = np.vstack([np.delete(faces, 200, axis=0), [[p, n, r], [n, q, r], [q, n, p]]])
    manifold = _save(folder, "manifold.ply", vertices, faces)
    m = len(vertices)
    piece = vertices[faces[:6].ravel()] * 0.2 + np.array([2.0, 0, 0])
    vertices = np.vstack([vertices, piece, [[3.0, 3, 3], [3.1, 3, 3]], [vertices[faces[300, 0]] * 1.5]])
    faces = np.vstack([faces, np.arange(18).reshape(-1, 3) + m, [[faces[300, 0], faces[300, 1], m + 20]]])
    return {"mesh": _save(folder, "defects.ply", vertices, faces), "manifold": manifold,
            "points": SAMPLES / "scans" / "box.ply"}


def _record(filters: list[tuple[str, dict]], scan: Path, out: Path) -> Path:
    meshset = pymeshlab.MeshSet()
    meshset.load_new_mesh(str(scan))
    for python_name, kwargs in filters:
        meshset.apply_filter(python_name, **kwargs)
    meshset.save_filter_script(str(out))
    return out


def _scripts(case: Case, scan: Path, folder: Path) -> tuple[Path, str]:
    """The modern script pymeshlab records, and the old-form script (same prefix)."""
    modern = _record(case.prefix + case.modern, scan, folder / f"{case.name}-modern.mlx")
    prefix = ""
    if case.prefix:
        recorded = _record(case.prefix, scan, folder / f"{case.name}-prefix.mlx")
        prefix = "".join(ElementTree.tostring(e, encoding="unicode") for e in ElementTree.parse(recorded).getroot())
    return modern, f"{case.doctype}<FilterScript>{prefix}{case.old}</FilterScript>\n"


def _our_document(chain, scan: Path) -> Document:
    return run_chain(Document([load_scan(scan).replace(name=scan.stem)]), list(chain.steps))[0]


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_old_form_script_gives_the_modern_scripts_result_and_upgrade_round_trips(case, inputs, tmp_path):
    scan = inputs[case.kind]
    modern, old = _scripts(case, scan, tmp_path)
    chain = parse_mlx(old, f"{case.name}.mlx")
    assert chain.changes, "the old form was read as current"
    replayed = reference(modern, scan)
    expected = layers_of(replayed)
    doc = _our_document(chain, scan)
    ours = [(layer.points, np.empty((0, 3), int) if layer.faces is None else layer.faces) for layer in doc.layers]
    assert [(len(v), len(f)) for v, f in ours] == [(len(v), len(f)) for v, f in expected]
    mesh_ids = [i for i in range(replayed.mesh_number() + 8) if replayed.mesh_id_exists(i)]
    for layer, (our_v, _), (their_v, _), mesh_id in zip(doc.layers, ours, expected, mesh_ids):
        # order-free: Screened Poisson's threads order its vertices differently from run to run
        diagonal = float(np.linalg.norm(np.ptp(their_v, axis=0))) if len(their_v) else 1.0
        assert nn_distance(our_v, their_v) <= 1e-6 * diagonal
        if layer.normals is not None and np.array_equal(our_v, their_v):
            their_normals = replayed.mesh(mesh_id).vertex_normal_matrix()
            assert np.abs(layer.normals - their_normals).max() <= 1e-6
    upgraded, changes = upgrade_mlx(old, f"{case.name}.mlx")
    assert changes == list(chain.changes)
    assert upgrade_mlx(upgraded) == (upgraded, [])
    assert parse_mlx(upgraded).steps == chain.steps
    assert "xmlfilter" not in upgraded and upgraded.count("<!DOCTYPE") == 1


def test_corpus_covers_every_entry_of_the_table():
    table = json.loads(resources.files("symfilter.plugin").joinpath("meshlab_renames.json").read_text())
    runnable = {old for old, entry in table["filters"].items() if "refuse" not in entry}
    covered = {c.covers.split(" / ")[0] for c in CASES} | {c.covers.split(" (")[0] for c in CASES}
    assert runnable <= covered
    for name, params in table["params"].items():
        assert any(c.covers.startswith(name) for c in CASES), name
    assert len(CASES) >= 30
    assert all(entry["source"] and all(s in table["sources"] for s in entry["source"])
               for entry in [*table["filters"].values(), *(r for p in table["params"].values() for r in p.values())])


@pytest.mark.parametrize("old, reason", [("Surface Reconstruction: Poisson", "Screened Poisson"),
                                         ("Change the current layer", "set_current_mesh")])
def test_removed_filters_without_a_counterpart_are_refused_in_one_line(old, reason):
    with pytest.raises(ChainError, match=rf"^x\.mlx: filter #1 '{old}': removed .*{reason}"):
        parse_mlx(f'<!DOCTYPE FilterScript>\n<FilterScript><filter name="{old}"/></FilterScript>', "x.mlx")


def test_current_scripts_are_not_changed():
    text = ('<!DOCTYPE FilterScript>\n<FilterScript>\n <filter name="Remove Duplicate Vertices" />\n'
            "</FilterScript>\n")
    assert upgrade_mlx(text) == (text, [])
    assert renames()["filters"]  # the table is read from the package data


def test_readme_lists_every_translation():
    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    table = json.loads(resources.files("symfilter.plugin").joinpath("meshlab_renames.json").read_text())
    missing = [old for old in table["filters"] if f"| `{old}` |" not in readme]
    missing += [f"{name}: {old}" for name, params in table["params"].items() for old in params
                if f"| `{name}`: `{old}` |" not in readme]
    assert not missing, f"README's translation table lacks {missing}"


def test_upgrade_keeps_our_filters_as_written():
    ours = '<filter name="Voxelize"><Param name="voxel_size" type="RichString" value="2%" /></filter>'
    text = f'<!DOCTYPE FilterScript>\n<FilterScript><filter name="Remove Duplicated Vertex"/>{ours}</FilterScript>'
    upgraded, changes = upgrade_mlx(text)
    assert changes == ["filter #1 'Remove Duplicated Vertex' (MeshLab 1.3.x) renamed 'Remove Duplicate Vertices'"]
    assert '<filter name="Voxelize">\n  <Param name="voxel_size" type="RichString" value="2%" />' in upgraded
    assert parse_mlx(upgraded).steps == parse_mlx(text).steps


def test_upgrade_file_writes_the_modern_script_and_nothing_on_refusal(tmp_path):
    from symfilter.plugin.mlx import read_mlx, upgrade_mlx_file

    old = tmp_path / "old.mlx"
    old.write_text('<!DOCTYPE FilterScript>\n<!DOCTYPE FilterScript>\n<FilterScript>'
                   '<filter name="Remove Unreferenced Vertex"/></FilterScript>\n')
    changes = upgrade_mlx_file(old, tmp_path / "new.mlx")
    assert changes == ["1 repeated <!DOCTYPE FilterScript> removed",
                       "filter #1 'Remove Unreferenced Vertex' (MeshLab 1.3.x) renamed 'Remove Unreferenced Vertices'"]
    assert read_mlx(tmp_path / "new.mlx").changes == () and read_mlx(tmp_path / "new.mlx").steps == read_mlx(old).steps
    old.write_text('<FilterScript><filter name="Surface Reconstruction: Poisson"/></FilterScript>')
    with pytest.raises(ChainError, match="removed after MeshLab 1.3.4"):
        upgrade_mlx_file(old, tmp_path / "refused.mlx")
    assert not (tmp_path / "refused.mlx").exists()
