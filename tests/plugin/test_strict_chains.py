# SPDX-License-Identifier: BSD-3-Clause
"""Chains refused at parse/`check` time: zero lengths, MeshLab built-in types and bounds, special
files and non-UTF-8 names as chain files."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from symfilter.cli import main
from symfilter.plugin import meshlab
from symfilter.plugin.io import load_scan, safe_name
from symfilter.plugin.mlx import ChainError, parse_mlx, read_mlx
from symfilter.plugin.params import parse_float, parse_int

SAMPLES = Path(__file__).resolve().parents[2] / "samples"


def _chain(*filters: str) -> str:
    return "<FilterScript>" + "".join(filters) + "</FilterScript>"


@pytest.mark.parametrize("body, message", [
    ('<filter name="Voxelize"><Param name="voxel_size" type="RichString" value="0%"/></filter>',
     r"filter #1 'Voxelize': 'voxel_size' must be in \(0%, 100%\] of the bbox diagonal: 0%"),
    ('<filter name="Voxelize"><Param name="voxel_size" type="RichString" value="-2%"/></filter>',
     r"'voxel_size' must be in \(0%, 100%\]"),
    ('<filter name="Voxelize"><Param name="voxel_size" type="RichFloat" value="0"/></filter>',
     r"'voxel_size' must be in \[1e-09, 1000000000.0\]: 0.0"),
    ('<filter name="Voxelize"><Param name="voxel_size" type="RichFloat" value="1_0"/></filter>',
     r"'voxel_size' must be a number: '1_0'"),
    ('<filter name="Split Planes"><Param name="seed" type="RichInt" value="1_0"/></filter>',
     r"'seed' must be an integer: '1_0'"),
    ('<filter name="Compute normals for point sets"><Param type="RichFloat" value="12.5" name="K"/></filter>',
     r"parameter 'K': type 'RichFloat' does not fit pymeshlab's int parameter \(write type 'RichInt'; default 10\)"),
    ('<filter name="Compute normals for point sets"><Param type="RichInt" value="1_2" name="K"/></filter>',
     r"parameter 'K': value='1_2' is not an integer"),
    ('<filter name="Merge Close Vertices"><Param type="RichFloat" value="0.1" name="Threshold"/></filter>',
     r"type 'RichFloat' does not fit pymeshlab's PercentageValue parameter \(write type 'RichAbsPerc'"),
    ('<filter name="Transform: Rotate"><Param name="angle" type="RichDynamicFloat" value="400" min="-360" '
     'max="360"/></filter>', r"parameter 'angle': must be in \[-360, 360\]: 400"),
    ('<filter name="Compute normals for point sets"><Param type="RichInt" value="12" name="K"/>'
     '<Param type="RichInt" value="10" name="k"/></filter>', r"parameter 'k' given twice"),
])
def test_bad_parameters_are_refused_by_check_with_exit_2(tmp_path, body, message):
    chain = tmp_path / "c.mlx"
    chain.write_text(_chain(body))
    result = CliRunner().invoke(main, ["check", str(chain)])
    assert result.exit_code == 2 and result.stdout == ""
    line, = result.stderr.strip().splitlines()
    assert line.startswith(f"symfilter: error: {chain}: filter #1") and re.search(message, line), line


def test_a_mistyped_builtin_fails_before_any_scan_is_read(tmp_path):
    chain = tmp_path / "c.mlx"
    chain.write_text(_chain('<filter name="Compute normals for point sets"><Param type="RichFloat" '
                            'value="12.5" name="K"/></filter>'))
    result = CliRunner().invoke(main, ["run", str(chain), str(SAMPLES / "scans" / "box.ply"), "-o",
                                       str(tmp_path / "out")])
    assert result.exit_code == 2 and "does not fit pymeshlab's int parameter" in result.stderr
    assert not (tmp_path / "out").exists()


def test_well_typed_builtins_still_parse_and_run():
    chain = parse_mlx(_chain('<filter name="Transform: Rotate"><Param name="angle" type="RichDynamicFloat" '
                             'value="30" min="-360" max="360"/><Param name="rotAxis" type="RichEnum" value="2" '
                             'enum_cardinality="4"/></filter>'))
    assert chain.steps[0].kwargs == {"angle": 30.0, "rotaxis": 2}
    for path in sorted((SAMPLES / "chains").glob("*.mlx")):
        read_mlx(path)  # every shipped chain, MeshLab built-ins included, passes the stricter check


def test_signatures_cover_every_builtin_without_a_mesh(capfd):
    import pymeshlab

    # per-face-quality filters made reading defaults off a bare cube raise MissingComponentException
    signature = meshlab.builtin_signature("compute_color_from_scalar_per_face")
    assert signature["perc"].bounds == (0.0, 100.0) and signature["colormap"].kind == "str"
    kinds = {p.kind for name in pymeshlab.filter_list() for p in meshlab.builtin_signature(name).values()}
    assert kinds <= set(meshlab._MLX_TYPES) | {"Shotf"}
    assert meshlab.builtin_defaults("compute_color_from_scalar_per_face")["colormap"] == "'RGB'"
    text = meshlab._printed(pymeshlab.print_filter_parameter_list, "compute_normal_for_point_clouds")
    assert "\tk : int = 10" in text
    os.write(1, b"after the capture\n")  # standard output is back where it was
    assert capfd.readouterr().out.endswith("after the capture\n")


@pytest.mark.parametrize("special, kind", [("/dev/zero", "a character device"), ("fifo", "a FIFO"),
                                           ("folder", "a folder")])
def test_special_files_are_refused_as_chains_without_reading_them(tmp_path, special, kind):
    if special == "fifo":
        special = tmp_path / "chain.mlx"
        os.mkfifo(special)
    elif special == "folder":
        special = tmp_path
    with pytest.raises(ChainError, match=f"not a regular file \\({kind}\\)"):
        read_mlx(special)


def test_an_oversized_chain_is_read_only_up_to_the_limit(tmp_path):
    big = tmp_path / "big.mlx"
    big.write_bytes(b" " * (1 << 21))
    with pytest.raises(ChainError, match="over the 1048576 byte limit"):
        read_mlx(big)


def test_non_utf8_names_print_and_load(tmp_path):
    raw = os.fsencode(tmp_path) + b"/ch\xfe.mlx"
    with open(raw, "wb") as stream:
        stream.write(b"<FilterScript><filter name='Nope'/></FilterScript>")
    with pytest.raises(ChainError) as caught:
        read_mlx(os.fsdecode(raw))
    str(caught.value).encode("utf-8")  # printable: no lone surrogates
    assert "ch\\xfe.mlx: filter #1 'Nope': unknown filter" in str(caught.value)
    scan = os.fsencode(tmp_path) + b"/py\xffr.off"
    with open(scan, "wb") as stream:
        stream.write(b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n")
    cloud = load_scan(os.fsdecode(scan))
    assert cloud.is_mesh and cloud.name == "py\\xffr" == safe_name(Path(os.fsdecode(scan)).stem)


def test_check_on_a_fifo_returns_at_once():
    # a subprocess, so a regression hangs only it: the FIFO has no writer
    import tempfile

    with tempfile.TemporaryDirectory() as folder:
        fifo = os.path.join(folder, "c.mlx")
        os.mkfifo(fifo)
        run = subprocess.run([str(Path(sys.executable).with_name("symfilter")), "check", fifo],
                             capture_output=True, text=True, timeout=60)
    assert run.returncode == 2 and "not a regular file (a FIFO)" in run.stderr


@pytest.mark.parametrize("text", ["1_0", "١", " ", "0x10", "1e", "--1", "1.2.3"])
def test_numbers_are_plain_decimals(text):
    with pytest.raises(ValueError):
        parse_float(text)
    with pytest.raises(ValueError):
        parse_int(text)


def test_plain_decimals_parse():
    assert [parse_float(t) for t in ("1", "-2.5", ".5", "1e-3", "+4.")] == [1.0, -2.5, 0.5, 0.001, 4.0]
    assert parse_int("-12") == -12
