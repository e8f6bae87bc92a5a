# SPDX-License-Identifier: BSD-3-Clause
"""The one chain runner and the declared data flow: a chain in an order that cannot work is refused
before any scan is read, naming the filter and what it lacks."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from symfilter.cli import main
from symfilter.plugin import Cloud, ContractError, Document, Engine, registry, run_chain
from symfilter.plugin.engine import SCAN, Flow
from symfilter.plugin.io import load_scan
from symfilter.plugin.mlx import chain_of, parse_mlx, read_mlx

ROOT = Path(__file__).resolve().parents[2]
SAMPLES = ROOT / "samples"
REQUIREMENTS = [(s.name, key) for s in registry.specs() for key in s.contract.requires]


def _mlx(*labels: str) -> str:
    return "<!DOCTYPE FilterScript>\n<FilterScript>\n" + "".join(f' <filter name="{x}"/>\n' for x in labels) + \
        "</FilterScript>\n"


def _flow_with(keys) -> Flow:
    """A layer that carries exactly ``keys`` (no viewpoint unless named)."""
    return Flow(frozenset(), frozenset(), False).plus(keys)


def test_every_filter_declares_its_data_flow_in_its_one_declaration():
    declared = {s.name: s.contract.to_dict() for s in registry.specs()}
    assert declared["make-corners"]["requires"] == ["meta.planes", "attr.plane"]
    assert declared["mirror-complete"]["requires"] == ["meta.corners"]
    assert "meta.planes" in declared["split-planes"]["provides"]
    assert registry.get("make-corners").to_dict()["requires"] == ["meta.planes", "attr.plane"]  # the catalogue


def test_a_contract_key_must_be_meta_attr_or_viewpoint():
    from symfilter.plugin.spec import Contract

    with pytest.raises(ValueError, match="'planes' is not 'meta.NAME'"):
        Contract(requires=("planes",))


@pytest.mark.parametrize("name,key", REQUIREMENTS, ids=[f"{n}:{k}" for n, k in REQUIREMENTS])
def test_each_declared_requirement_is_checked(name, key):
    """Refused without ``key`` (everything else it requires present), accepted with it."""
    spec = registry.get(name)
    engine = Engine([spec.bind()])
    others = [k for k in spec.contract.requires if k != key]
    with pytest.raises(ContractError, match=rf"filter #1 '{name}' needs .*{key.split('.')[-1]}"):
        engine.check(_flow_with(others))
    engine.check(_flow_with(spec.contract.requires))


@pytest.mark.parametrize("name,key", REQUIREMENTS, ids=[f"{n}:{k}" for n, k in REQUIREMENTS])
def test_each_declared_requirement_is_checked_on_the_document_before_anything_runs(name, key):
    spec = registry.get(name)
    kind, _, field = key.partition(".")
    cloud = Cloud(np.random.default_rng(0).random((50, 3)), viewpoint=[0, 0, 3],
                  attrs={"plane": np.zeros(50, np.int32)} if key != "attr.plane" else {},
                  meta={k: [] for k in ("planes", "corners") if f"meta.{k}" != key})
    ran = []
    with pytest.raises(ContractError, match=field):
        Engine([spec.bind()]).run(Document([cloud]), progress=lambda i, step: ran.append(i))
    assert ran == []


def test_the_provider_is_named():
    with pytest.raises(ContractError) as caught:
        Engine(parse_mlx(_mlx("Strip Edges", "Make Corners", "Split Planes"))).check()
    assert str(caught.value) == ("filter #2 'make-corners' needs meta['planes'], which no filter before it provides "
                                 "(split-planes provides it)")


def test_check_refuses_make_corners_before_split_planes_in_one_line(tmp_path):
    chain = tmp_path / "wrong.mlx"
    chain.write_text(_mlx("Make Corners", "Split Planes"))
    done = CliRunner().invoke(main, ["check", str(chain)])
    assert done.exit_code == 2
    lines = done.output.strip().splitlines()
    assert len(lines) == 1 and "make-corners" in lines[0] and "split-planes" in lines[0] and str(chain) in lines[0]


def test_run_refuses_it_before_any_scan_is_read(tmp_path, monkeypatch):
    chain = tmp_path / "wrong.mlx"
    chain.write_text(_mlx("Voxelize", "Mirror Complete"))
    import symfilter.plugin.batch as batch

    monkeypatch.setattr(batch, "run_batch", lambda *a, **k: pytest.fail("the batch started"))
    done = CliRunner().invoke(main, ["run", str(chain), str(SAMPLES / "scans" / "box.ply"), "-o", str(tmp_path / "out")])
    assert done.exit_code == 2 and "mirror-complete' needs meta['corners']" in done.output
    assert "make-corners provides it" in done.output
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("chain", sorted(p.name for p in (SAMPLES / "chains").glob("*.mlx")))
def test_every_sample_chain_passes_the_check(chain):
    Engine(read_mlx(SAMPLES / "chains" / chain)).check()
    done = CliRunner().invoke(main, ["check", str(SAMPLES / "chains" / chain)])
    assert done.exit_code == 0, done.output


def test_meshlab_builtins_pass_our_metadata_through():
    """A built-in that keeps the layer stack carries planes on; one that does not is not refused."""
    Engine(parse_mlx(_mlx("Split Planes", "Remove Duplicate Vertices", "Make Corners"))).check()
    with pytest.raises(ContractError, match="'make-corners' needs"):
        Engine(parse_mlx(_mlx("Remove Duplicate Vertices", "Make Corners"))).check()
    # Poisson-disk sampling makes a new layer (meshlab_layers.json): what it carries is not known
    Engine(parse_mlx(_mlx("Poisson-disk Sampling", "Make Corners"))).check()


def test_a_scan_carries_no_filter_metadata_but_may_carry_attributes():
    assert not SCAN.has("meta.planes") and SCAN.has("attr.plane") and SCAN.has("viewpoint")
    box = load_scan(SAMPLES / "scans" / "box.ply")
    assert Flow.of_layers([box]).has("viewpoint") and not Flow.of_layers([box.replace(viewpoint=None)]).has("viewpoint")


def test_run_returns_the_layers_and_the_reports_side_by_side():
    engine = Engine(read_mlx(SAMPLES / "chains" / "thesis.mlx"))
    run = engine.run(load_scan(SAMPLES / "scans" / "box.ply"))
    assert [r["filter"] for r in run.reports] == [s.name for s in engine.steps]
    assert any(x.get("accepted") for x in run.reports[-1]["explain"])
    assert run.layers and all("report" not in layer.meta for layer in run.layers)
    doc, reports = run  # unpacks as run_chain always did
    assert doc is run.document and reports is run.reports
    again = run_chain(Document([load_scan(SAMPLES / "scans" / "box.ply")]), list(engine.steps))
    assert [len(c) for c in again.layers] == [len(c) for c in run.layers]
    np.testing.assert_array_equal(again.result().points, run.result().points)


def _carries(layer: Cloud, key: str) -> bool:
    kind, _, name = key.partition(".")
    return layer.viewpoint is not None if kind == "viewpoint" else name in (layer.meta if kind == "meta" else layer.attrs)


@pytest.mark.parametrize("chain,scan", [("thesis.mlx", "scans/box.ply"), ("symfilter-table.mlx", "scenes/tabletop.ply"),
                                        ("thesis-mesh.mlx", "scans/pyramid.ply")])
def test_declared_provides_are_what_the_filters_leave(chain, scan):
    """Step by step through real chains: every object layer carries what its filter declares."""
    doc = Document([load_scan(SAMPLES / scan)])
    for step in read_mlx(SAMPLES / "chains" / chain).steps:
        doc, _ = Engine([step]).run(doc)
        for layer in doc.by_role("object"):
            missing = [k for k in step.spec.contract.provides if not _carries(layer, k)]
            assert not missing, f"{step.name} on {layer.name}: declared {missing} but left none"


@pytest.mark.parametrize("points", [np.zeros((1, 3)), np.c_[np.linspace(0, 1, 40), np.zeros(40), np.zeros(40)]],
                         ids=["one point", "collinear"])
def test_declared_provides_hold_on_degenerate_input(points):
    doc = Document([Cloud(points, viewpoint=[0, 0, 3])])
    names = ["separate", "voxelize", "strip-edges", "split-planes", "make-corners", "mirror-complete", "mesh",
             "symmetry-complete", "denoise", "add-noise"]
    for name in names:
        doc, _ = Engine(chain_of(registry.get(name).bind())).run(doc)
        for layer in doc.by_role("object"):
            assert all(_carries(layer, k) for k in registry.get(name).contract.provides), name


def test_the_bridge_refuses_a_layer_without_what_the_filter_requires(tmp_path):
    from symfilter.plugin.hosts import bridge
    from symfilter.plugin.io import save_ply

    save_ply(load_scan(SAMPLES / "scans" / "box.ply"), tmp_path / "in.ply")
    with pytest.raises(ContractError, match="attribute 'plane'"):
        bridge.run("make-corners", {"params": {}, "meta": {"planes": []}}, tmp_path / "in.ply", tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_the_bridge_leaves_a_layer_without_objects_alone(tmp_path):
    # MeshLab keeps no layer roles: separate's support layer (object -1 everywhere, e.g. a table with nothing
    # on it, left whole) comes back through the bridge unchanged by a completion filter
    from symfilter.plugin.hosts import bridge
    from symfilter.plugin.io import save_ply

    box = load_scan(SAMPLES / "scans" / "box.ply")
    for objects, completed in ((np.full(len(box), -1), False), (np.zeros(len(box)), True)):
        save_ply(box.with_attrs(object=objects.astype(np.int32)), tmp_path / "in.ply")
        listing = bridge.run("symmetry-complete", {"params": {}}, tmp_path / "in.ply", tmp_path / f"out{completed}")
        layers = listing["layers"]
        assert (layers[0]["points"] > len(box)) is completed, listing
        assert layers[0]["role"] == ("object" if completed else "support")
