# SPDX-License-Identifier: BSD-3-Clause
"""The .mlx reader refuses every broken chain before anything runs; the writer round-trips."""

import pytest

from symfilter.plugin import registry, rel
from symfilter.plugin.mlx import ChainError, chain_of, parse_mlx, write_mlx


def _python_chain():
    return chain_of(
        "Remove Duplicate Vertices",
        registry.get("voxelize").bind(voxel_size=rel(0.01)),
        registry.get("add-noise").bind(noise=0.001, seed=7),
    )


def test_chain_built_in_python_round_trips_exactly():
    chain = _python_chain()
    again = parse_mlx(write_mlx(chain.steps))
    assert again.steps == chain.steps
    assert write_mlx(again.steps) == write_mlx(chain.steps)


def test_mlx_writer_matches_golden(golden):
    golden.check_text("mlx/python_chain.mlx", write_mlx(_python_chain().steps))


def test_mlx_golden_can_fail(golden):
    changed = chain_of(registry.get("voxelize").bind(voxel_size=rel(0.011)))
    with pytest.raises(AssertionError):
        golden.compare_text("mlx/python_chain.mlx", write_mlx(changed.steps))


def test_script_saved_by_pymeshlab_parses():
    pymeshlab = pytest.importorskip("pymeshlab")
    meshset = pymeshlab.MeshSet()
    meshset.create_cube()
    meshset.generate_sampling_poisson_disk(samplenum=300)
    meshset.compute_normal_for_point_clouds(k=8, flipflag=True)
    meshset.meshing_remove_duplicate_vertices()
    import tempfile, pathlib
    with tempfile.TemporaryDirectory() as folder:
        path = pathlib.Path(folder) / "saved.mlx"
        meshset.save_filter_script(str(path))
        chain = parse_mlx(path.read_text())
    assert [s.name for s in chain.steps] == ["create_cube", "generate_sampling_poisson_disk",
                                             "compute_normal_for_point_clouds", "meshing_remove_duplicate_vertices"]
    assert chain.steps[2].kwargs["k"] == 8 and chain.steps[2].kwargs["flipflag"] is True
    assert parse_mlx(write_mlx(chain.steps)).steps == chain.steps


BAD = {
    "unknown filter": ('<FilterScript><filter name="Voxelise"/></FilterScript>', "filter #1 'Voxelise': unknown filter; did you mean 'Voxelize'"),
    "unknown ours param": ('<FilterScript><filter name="Voxelize"><Param name="size" type="RichFloat" value="1"/></filter></FilterScript>', "unknown parameter 'size'"),
    "unknown builtin param": ('<FilterScript><filter name="Compute normals for point sets"><Param name="KK" type="RichInt" value="3"/></filter></FilterScript>', "unknown parameter 'KK'"),
    "out of range": ('<FilterScript><filter name="Voxelize"><Param name="voxel_size" type="RichFloat" value="-1"/></filter></FilterScript>', "must be in"),
    "ill-typed": ('<FilterScript><filter name="Add Noise"><Param name="seed" type="RichInt" value="2.5"/></filter></FilterScript>', "must be an integer"),
    "False bool": ('<FilterScript><filter name="Compute normals for point sets"><Param name="flipFlag" type="RichBool" value="False"/></filter></FilterScript>', "lower case"),
    "abs perc without min": ('<FilterScript><filter name="Point Cloud Simplification"><Param name="Radius" type="RichAbsPerc" value="0"/></filter></FilterScript>', "needs attribute 'min'"),
    "billion laughs": ('<?xml version="1.0"?><!DOCTYPE lolz [<!ENTITY lol "lol"><!ENTITY lol2 "&lol;&lol;&lol;&lol;"><!ENTITY lol3 "&lol2;&lol2;&lol2;">]><FilterScript><filter name="&lol3;"/></FilterScript>', "unsafe XML"),
    "external entity": ('<?xml version="1.0"?><!DOCTYPE x [<!ENTITY e SYSTEM "file:///etc/passwd">]><FilterScript><filter name="&e;"/></FilterScript>', "unsafe XML"),
    "not xml": ("<FilterScript><filter", "not well-formed"),
    "wrong root": ("<MeshLabProject/>", "expected <FilterScript>"),
    "second filter bad": ('<FilterScript><filter name="Voxelize"/><filter name="Nope"/></FilterScript>', "filter #2 'Nope'"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_chains_are_refused_with_a_message_naming_the_problem(case):
    text, expected = BAD[case]
    with pytest.raises(ChainError) as caught:
        parse_mlx(text, "chain.mlx")
    message = str(caught.value)
    assert message.startswith("chain.mlx: ") and expected in message and "\n" not in message


def test_oversized_script_is_refused():
    with pytest.raises(ChainError, match="byte limit"):
        parse_mlx("<FilterScript>" + " " * (1 << 20) + "</FilterScript>", "big.mlx")
