# SPDX-License-Identifier: BSD-3-Clause
"""The docstring examples of symfilter.measure run (doctest.testmod, not --doctest-modules)."""

import doctest
import importlib

import pytest


@pytest.mark.parametrize("name", ["symfilter.measure.metrics", "symfilter.measure.scanner",
                                  "symfilter.measure.synthetic"])
def test_measure_examples_pass(name):
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0
