# SPDX-License-Identifier: BSD-3-Clause
"""`symfilter run` end to end: mixed chains, bad scans in a batch, outputs, determinism."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from symfilter.cli import main
from symfilter.plugin import Cloud
from symfilter.plugin.io import save_ply

MIXED = """<!DOCTYPE FilterScript>
<FilterScript>
 <filter name="Remove Duplicate Vertices"/>
 <filter name="Voxelize"><Param name="voxel_size" type="RichString" value="2%"/></filter>
 <filter name="Compute normals for point sets"><Param type="RichInt" value="12" name="K"/><Param type="RichBool" value="false" name="flipFlag"/></filter>
 <filter name="Add Noise"><Param name="noise" type="RichFloat" value="0.001"/><Param name="seed" type="RichInt" value="7"/></filter>
</FilterScript>
"""


def _sphere_points(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    points = rng.normal(size=(n, 3))
    return points / np.linalg.norm(points, axis=1, keepdims=True)


@pytest.fixture
def scans(tmp_path: Path) -> Path:
    """A folder with good PLY/PCD/XYZ scans and a corrupt, an empty and a NaN-only file."""
    import open3d as o3d

    folder = tmp_path / "scans"
    (folder / "sub").mkdir(parents=True)
    save_ply(Cloud(_sphere_points(3000, 1), viewpoint=[0, 0, 5]), folder / "ball.ply")
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(_sphere_points(2500, 2) * 2.0))
    o3d.io.write_point_cloud(str(folder / "sub" / "big_ball.pcd"), pcd)
    np.savetxt(folder / "small_ball.xyz", _sphere_points(2000, 3) * 0.5)
    (folder / "corrupt.ply").write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 50\nproperty float x\nend_header\n\x00\x01")
    (folder / "empty.pcd").write_bytes(b"")
    (folder / "nan.xyz").write_text("nan nan nan\nnan nan nan\n")
    (folder / "notes.txt.bak").write_text("not a scan")
    return folder


def _digest(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def _run(*args: str):
    return CliRunner().invoke(main, list(args), catch_exceptions=False)


def test_mixed_chain_over_a_folder_with_bad_scans(tmp_path, scans):
    chain = tmp_path / "mixed.mlx"
    chain.write_text(MIXED)
    before = _digest(scans)
    out = tmp_path / "out"
    result = _run("run", str(chain), str(scans), "-o", str(out))
    assert result.exit_code == 1
    errors = [line for line in result.stderr.splitlines() if ": error: " in line]
    assert len(errors) == 3
    for name, problem in [("corrupt.ply", "cannot read PLY"), ("empty.pcd", "empty file"),
                          ("nan.xyz", "no finite points")]:
        assert any(name in line and problem in line for line in errors), (name, errors)
    assert "3 ok, 3 failed" in result.stdout
    assert _digest(scans) == before  # inputs untouched
    for stem in ("ball", "big_ball", "small_ball"):
        assert (out / f"{stem}.ply").is_file() and (out / f"{stem}.mlp").is_file()
        report = json.loads((out / f"{stem}.json").read_text())
        assert [f["filter"] for f in report["filters"]] == [
            "meshing_remove_duplicate_vertices", "voxelize", "compute_normal_for_point_clouds", "add-noise"]
        assert all("seconds" in f and f["layers"] for f in report["filters"])
    assert not list(out.glob("corrupt*")) and not list(out.glob("empty*")) and not list(out.glob("nan*"))
    assert not list(out.rglob(".*.tmp"))


def test_outputs_open_in_meshlab_and_carry_vertex_properties(tmp_path, scans):
    import open3d as o3d
    import pymeshlab

    chain = tmp_path / "mixed.mlx"
    chain.write_text(MIXED)
    out = tmp_path / "out"
    _run("run", str(chain), str(scans / "ball.ply"), "-o", str(out))
    meshset = pymeshlab.MeshSet()
    meshset.load_project(str(out / "ball.mlp"))
    layers = json.loads((out / "ball.json").read_text())["filters"][-1]["layers"]
    assert meshset.mesh_number() == len(layers) >= 1
    tensor = o3d.t.io.read_point_cloud(str(out / "ball.ply"))
    for key in ("positions", "normals", "object", "synthesized"):
        assert key in tensor.point, key
    assert tensor.point["object"].numpy().dtype == np.int32
    report = json.loads((out / "ball.json").read_text())
    assert report["viewpoint"] == [0.0, 0.0, 5.0]


def test_same_input_and_chain_give_byte_identical_outputs(tmp_path, scans):
    chain = tmp_path / "mixed.mlx"
    chain.write_text(MIXED)
    first, second, parallel = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    _run("run", "--reproducible", str(chain), str(scans), "-o", str(first))
    _run("run", "--reproducible", str(chain), str(scans), "-o", str(second))
    _run("run", "--reproducible", "--jobs", "2", str(chain), str(scans), "-o", str(parallel))
    assert _digest(first) == _digest(second) == _digest(parallel)
    assert len(_digest(first)) == 3 * 4 + 1  # ply, mlp, json, one layer file per good scan; the failure record


BAD_CHAINS = {
    "unknown filter": '<FilterScript><filter name="Voxelize"/><filter name="Mirror Everything"/></FilterScript>',
    "wrong parameter": '<FilterScript><filter name="Voxelize"><Param name="voxel" type="RichFloat" value="1"/></filter></FilterScript>',
    "bad value": '<FilterScript><filter name="Voxelize"><Param name="voxel_size" type="RichFloat" value="abc"/></filter></FilterScript>',
    "False": '<FilterScript><filter name="Compute normals for point sets"><Param name="flipFlag" type="RichBool" value="False"/></filter></FilterScript>',
    "billion laughs": '<!DOCTYPE l [<!ENTITY a "aaaa"><!ENTITY b "&a;&a;&a;&a;">]><FilterScript><filter name="&b;"/></FilterScript>',
    "external entity": '<!DOCTYPE x [<!ENTITY e SYSTEM "file:///etc/hostname">]><FilterScript><filter name="&e;"/></FilterScript>',
}


@pytest.mark.parametrize("case", sorted(BAD_CHAINS))
def test_bad_chain_exits_2_before_any_output(tmp_path, scans, case):
    chain = tmp_path / "bad.mlx"
    chain.write_text(BAD_CHAINS[case])
    out = tmp_path / "out"
    result = _run("run", str(chain), str(scans), "-o", str(out))
    assert result.exit_code == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"symfilter: error: {chain}")
    assert not out.exists()


def test_huge_file_is_refused_by_the_size_limit(tmp_path, scans):
    chain = tmp_path / "c.mlx"
    chain.write_text('<FilterScript><filter name="Voxelize"/></FilterScript>')
    result = _run("run", "--max-file-mb", "0.01", str(chain), str(scans / "ball.ply"), "-o", str(tmp_path / "o"))
    assert result.exit_code == 1 and "over the 0.01 MB limit" in result.stderr


def test_usage_errors_exit_2(tmp_path):
    chain = tmp_path / "c.mlx"
    chain.write_text('<FilterScript><filter name="Voxelize"/></FilterScript>')
    assert _run("run", str(chain), str(tmp_path / "missing")).exit_code == 2
    assert _run("run", str(tmp_path / "nochain.mlx"), str(tmp_path)).exit_code == 2


def test_help_and_catalogue_list_ours_and_meshlab_builtins():
    assert "run" in _run("--help").stdout
    listing = _run("filters").stdout
    assert "voxelize" in listing and "Remove Duplicate Vertices" in listing
    assert "Compute normals for point sets" in _run("describe", "Compute normals for point sets").stdout
    assert "--voxel-size" in _run("describe", "voxelize").stdout
    catalogue = json.loads(_run("filters", "--json").stdout)
    assert len(catalogue["meshlab"]) > 250


def test_chain_command_writes_a_script_that_runs(tmp_path):
    path = tmp_path / "built.mlx"
    result = _run("chain", "-o", str(path), "voxelize", "--voxel-size", "2%", "add-noise", "--seed", "3")
    assert result.exit_code == 0
    assert _run("check", str(path)).exit_code == 0
    text = path.read_text()
    assert 'value="2%"' in text and 'value="3"' in text


def test_report_summarizes_a_run_of_the_thesis_chain(tmp_path):
    samples = Path(__file__).resolve().parents[2] / "samples"
    out = tmp_path / "out"
    result = _run("run", str(samples / "chains" / "thesis.mlx"), str(samples / "scans" / "box.ply"), "-o", str(out))
    assert result.exit_code == 0
    table = _run("report", str(out)).stdout.splitlines()
    assert table[0].split()[:8] == ["scan", "layer", "in", "out", "planes", "corners", "candidates", "accepted"]
    row = table[1].split()
    assert row[0] == "box" and row[4] == "3" and row[7] == "3"  # 3 planes found, 3 mirrors accepted
    assert "mirror-complete=" in table[1]


def test_a_scan_whose_name_is_not_utf8_gets_escaped_outputs(tmp_path):
    import os

    folder = tmp_path / "in"
    folder.mkdir()
    name = os.fsdecode(b"pyr\xfe.ply")
    (folder / name).write_bytes((Path(__file__).resolve().parents[2] / "samples" / "scans" / "pyramid.ply").read_bytes())
    result = CliRunner().invoke(main, ["run", str(Path(__file__).resolve().parents[2] / "samples" / "chains" / "thesis.mlx"),
                                       str(folder), "-o", str(tmp_path / "out")])
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["pyr\\xfe", "pyr\\xfe.json", "pyr\\xfe.mlp",
                                                                      "pyr\\xfe.ply"]


def test_check_upgrade_writes_the_modern_script_and_lists_each_change(tmp_path):
    old = tmp_path / "old.mlx"
    old.write_text('<!DOCTYPE FilterScript>\n<FilterScript>\n <filter name="Remove Duplicated Vertex"/>\n'
                   ' <filter name="Compute normals for point sets"><Param type="RichInt" value="10" name="K"/></filter>\n'
                   '</FilterScript>\n')
    new = tmp_path / "new.mlx"
    result = CliRunner().invoke(main, ["check", "--upgrade", str(old), "-o", str(new)])
    assert result.exit_code == 0, result.output
    assert "renamed 'Remove Duplicate Vertices'" in result.output and "written, 1 change(s)" in result.output
    assert '<filter name="Remove Duplicate Vertices"' in new.read_text()
    again = CliRunner().invoke(main, ["check", "--upgrade", str(new), "-o", str(tmp_path / "same.mlx")])
    assert "written, 0 change(s)" in again.output  # the modern script needs nothing more
    plain = CliRunner().invoke(main, ["check", str(old)])
    assert plain.exit_code == 0 and "warning" in plain.output and "renamed" in plain.output


def test_the_project_shows_synthesized_points_as_a_red_layer_of_their_own(tmp_path):
    from symfilter.plugin.batch import SYNTHESIZED_RGB
    from symfilter.plugin.io import load_scan

    root = Path(__file__).resolve().parents[2]
    result = CliRunner().invoke(main, ["run", str(root / "samples" / "chains" / "symfilter.mlx"),
                                       str(root / "samples" / "scans" / "box.ply"), "-o", str(tmp_path)])
    assert result.exit_code == 0, result.output
    listed = [line.split('label="')[1].split('"')[0] for line in (tmp_path / "box.mlp").read_text().splitlines()
              if "<MLMesh" in line]
    assert listed == ["box", "box-synthesized", "box-mirrors"]
    merged = load_scan(tmp_path / "box.ply")
    observed, added = load_scan(tmp_path / "box" / "00-box.ply"), load_scan(tmp_path / "box" / "01-box-synthesized.ply")
    assert len(added) == int(merged.attrs["synthesized"].sum()) and len(observed) + len(added) == len(merged)
    assert np.allclose(added.colors, SYNTHESIZED_RGB, atol=1 / 255)


def test_depth_pngs_without_camera_json_run_with_intrinsics_and_depth_scale(tmp_path):
    """A TUM-style depth/ folder: no camera_params.json, so --intrinsics and --depth-scale name the
    camera; they are recorded in the report, --resume reruns when they change, a bad value exits 2."""
    import open3d as o3d

    folder = tmp_path / "depth"
    folder.mkdir()
    depth = np.full((48, 64), 5000, dtype=np.uint16)  # 1 m at TUM's 5000 units per metre
    depth[10:30, 20:40] = 4000
    o3d.io.write_image(str(folder / "0001.png"), o3d.geometry.Image(depth))
    out = tmp_path / "out"
    chain = tmp_path / "chain.mlx"
    chain.write_text(MIXED)
    assert _run("run", str(chain), str(folder), "-o", str(out)).exit_code == 2  # a PNG alone is a picture
    args = ["run", str(chain), str(folder), "-o", str(out), "--intrinsics", "52.5,52.5,31.5,23.5", "--depth-scale", "5000"]
    first = _run(*args)
    assert first.exit_code == 0, first.output
    report = json.loads((out / "0001.json").read_text())
    assert report["camera_options"] == {"fx": 52.5, "fy": 52.5, "cx": 31.5, "cy": 23.5, "depth_scale": 5000.0}
    assert report["points_in"] == 64 * 48
    assert "up to date" in _run(*args, "--resume").output
    changed = _run(*args[:-1], "1000", "--resume")
    assert changed.exit_code == 0 and "up to date" not in changed.output
    bad = _run(*args[:-4], "--intrinsics", "-52.5,52.5,31.5,23.5")
    assert bad.exit_code == 2 and "four numbers" in bad.output
    for scale in ("inf", "nan", "0"):
        refused = _run(*args[:-1], scale)
        assert refused.exit_code == 2 and "positive number" in refused.output


def test_intrinsics_take_a_tum_root_with_its_colour_folder_and_a_ply_beside(tmp_path):
    """--intrinsics on a TUM dataset's root: depth/ holds 16-bit PNGs, rgb/ 8-bit colour ones, which are
    no scans; a PLY beside them runs as always, without camera_options in its report."""
    import open3d as o3d

    root = tmp_path / "tum"
    (root / "depth").mkdir(parents=True)
    (root / "rgb").mkdir()
    depth = np.full((48, 64), 5000, dtype=np.uint16)
    depth[10:30, 20:40] = 4000
    o3d.io.write_image(str(root / "depth" / "0001.png"), o3d.geometry.Image(depth))
    o3d.io.write_image(str(root / "rgb" / "0001.png"), o3d.geometry.Image(np.zeros((48, 64, 3), np.uint8)))
    save_ply(Cloud(_sphere_points(3000, 1), viewpoint=[0, 0, 5]), root / "ball.ply")
    (root / "camera_params.json").write_text("{}")  # a stray, empty camera file: the options say it all
    chain = tmp_path / "chain.mlx"
    chain.write_text(MIXED)
    out = tmp_path / "out"
    result = _run("run", str(chain), str(root), "-o", str(out), "--intrinsics", "52.5,52.5,31.5,23.5",
                  "--reproducible")
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in out.glob("*.json")) == ["0001.json", "ball.json"]
    assert "camera_options" in json.loads((out / "0001.json").read_text())
    assert "camera_options" not in json.loads((out / "ball.json").read_text())
    again = _run("run", str(chain), str(root), "-o", str(out), "--intrinsics", "52.5,52.5,31.5,23.5",
                 "--depth-scale", "1000", "--resume")
    # the PLY does not depend on the depth scale; the depth image does
    assert "ball.ply: skipped, outputs up to date" in again.output and "0001.png: ok" in again.output
