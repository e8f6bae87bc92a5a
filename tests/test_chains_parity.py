# SPDX-License-Identifier: BSD-3-Clause
"""Every sample chain exists as .mlx and as Python (samples/chains/chains.py); the two agree."""

import runpy
from pathlib import Path

import pytest

from symfilter.plugin.mlx import read_mlx

CHAINS = Path(__file__).resolve().parents[1] / "samples" / "chains"
BUILT = runpy.run_path(str(CHAINS / "chains.py"))["chains"]()


def test_every_mlx_has_a_python_twin():
    assert {p.stem for p in CHAINS.glob("*.mlx")} == set(BUILT)


@pytest.mark.parametrize("name", sorted(BUILT))
def test_mlx_and_python_agree(name):
    path = CHAINS / f"{name}.mlx"
    assert path.read_text() == BUILT[name].to_mlx(), "rerun `python samples/chains/chains.py`"
    assert read_mlx(path).steps == BUILT[name].steps
