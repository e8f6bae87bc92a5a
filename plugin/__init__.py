# SPDX-License-Identifier: BSD-3-Clause
"""The contract between filters and the MeshLab world: declarations, layers, chains."""

from symfilter.plugin.cloud import ROLES, Cloud, Document
from symfilter.plugin.params import Length, Param, ParamError, ParamSpec, rel
from symfilter.plugin.script import FilterError, Step, run_chain
from symfilter.plugin.spec import FilterSpec, register

__all__ = ["ROLES", "Cloud", "Document", "FilterError", "FilterSpec", "Length", "Param", "ParamError",
           "ParamSpec", "Step", "register", "rel", "run_chain"]
