# SPDX-License-Identifier: BSD-3-Clause
"""The filter catalogue and generated docs are goldens: a rename or default change shows in review."""

import doctest
import importlib
import json
import runpy
from pathlib import Path

import pytest

from symfilter.plugin import registry

ROOT = Path(__file__).resolve().parents[1]


def _catalogue() -> str:
    return json.dumps([spec.to_dict() for spec in registry.specs()], indent=1, sort_keys=True) + "\n"


def test_catalogue_matches_golden(golden):
    golden.check_text("catalog.json", _catalogue())


def test_catalogue_golden_can_fail(golden):
    changed = json.loads(_catalogue())
    changed[0]["params"][0]["default"] = "changed"
    with pytest.raises(AssertionError):
        golden.compare_text("catalog.json", json.dumps(changed, indent=1, sort_keys=True) + "\n")


def test_docs_pages_are_current():
    generator = runpy.run_path(str(ROOT / "docs" / "gen_filter_docs.py"))
    expected = generator["pages"]()
    actual = {p.name: p.read_text() for p in (ROOT / "docs" / "filters").glob("*.md")}
    assert actual == expected, "docs/filters is stale: run `python docs/gen_filter_docs.py`"


@pytest.mark.parametrize("name", [s.name for s in registry.specs()])
def test_docstring_examples_pass(name):
    module = importlib.import_module(registry.get(name).func.__module__)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0 and result.failed == 0


def test_every_filter_has_doc_label_and_generated_parameters_section():
    for spec in registry.specs():
        assert spec.summary and spec.label and spec.category
        assert all(p.doc for p in spec.params), spec.name
        wrapper = getattr(importlib.import_module(spec.func.__module__), spec.python_name)
        assert wrapper.spec is spec
        assert "Parameters\n----------" in wrapper.__doc__
        assert all(f"{p.name} :" in wrapper.__doc__ for p in spec.params)
