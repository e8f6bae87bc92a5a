# SPDX-License-Identifier: BSD-3-Clause
"""`check` of a one-filter script answers ok or one line for every filter pymeshlab offers (issue 12)."""

from __future__ import annotations

import pytest
from click.testing import CliRunner

pymeshlab = pytest.importorskip("pymeshlab")

from symfilter.cli import main  # noqa: E402
from symfilter.plugin.meshlab import builtin_signature, python_to_gui  # noqa: E402

FILTERS = sorted(pymeshlab.filter_list())


def _default_params(python_name: str) -> str:
    """pymeshlab's defaults of the plainly typed parameters, written as MeshLab writes them."""
    params = []
    for name, param in builtin_signature(python_name).items():
        if param.kind == "bool":
            params.append(f'<Param name="{name}" type="RichBool" value="{param.default.lower()}"/>')
        elif param.kind == "int":
            params.append(f'<Param name="{name}" type="RichInt" value="{param.default}"/>')
        elif param.kind == "float" and param.bounds is not None:
            low, high = param.bounds
            params.append(f'<Param name="{name}" type="RichDynamicFloat" value="{param.default}" min="{low!r}" '
                          f'max="{high!r}"/>')
        elif param.kind == "float":
            params.append(f'<Param name="{name}" type="RichFloat" value="{param.default}"/>')
    return "".join(params)


def _check(tmp_path, body: str):
    chain = tmp_path / "one.mlx"
    chain.write_text(f"<!DOCTYPE FilterScript>\n<FilterScript>{body}</FilterScript>\n")
    result = CliRunner().invoke(main, ["check", str(chain)])
    assert result.exception is None or isinstance(result.exception, SystemExit), result.exception
    if result.exit_code == 0:
        assert result.stdout.splitlines()[-1] == f"{chain}: ok, 1 filters"
    else:
        assert result.exit_code == 2 and result.stdout == ""
        assert len(result.stderr.strip().splitlines()) == 1, result.stderr
    return result


@pytest.mark.parametrize("python_name", FILTERS)
def test_check_of_every_builtin_is_ok_or_one_line(python_name, tmp_path):
    label = python_to_gui().get(python_name, python_name)
    bare = _check(tmp_path, f'<filter name="{label}"/>')
    written = _check(tmp_path, f'<filter name="{label}">{_default_params(python_name)}</filter>')
    if python_name in python_to_gui() and python_name != "delete_current_mesh":
        assert bare.exit_code == 0, bare.stderr
        assert written.exit_code == 0, written.stderr
