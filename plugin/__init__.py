# SPDX-License-Identifier: BSD-3-Clause
"""The contract between filters and the MeshLab world: declarations, layers, chains."""

from symfilter.plugin.cloud import ATTRIBUTES, ROLES, Attribute, Cloud, Document
from symfilter.plugin.params import Length, Param, ParamError, ParamSpec, rel
from symfilter.plugin.script import FilterError, Step
from symfilter.plugin.spec import Contract, FilterSpec, register
from symfilter.plugin.engine import ContractError, Engine, Run, run_chain  # noqa: I001  (needs script and spec)

__all__ = ["ATTRIBUTES", "ROLES", "Attribute", "Cloud", "ContractError", "Contract", "Document", "Engine",
           "FilterError", "FilterSpec", "Length", "Param", "ParamError", "ParamSpec", "Run", "Step", "register", "rel",
           "run_chain"]
