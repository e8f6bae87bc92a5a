# SPDX-License-Identifier: BSD-3-Clause
"""MeshLab FilterScript (.mlx) reading and writing: our filters and MeshLab built-ins in one chain.

The whole script is parsed and validated before anything runs; every problem is one
:class:`ChainError` naming the file, the filter and its position. XML is parsed without entity
expansion or external entities, and with a size limit.
"""

from __future__ import annotations

import difflib
import os
import stat
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence
from xml.etree import ElementTree as ET

import defusedxml.ElementTree as SafeET
from defusedxml import DefusedXmlException

from symfilter.plugin import registry
from symfilter.plugin.params import ParamError
from symfilter.plugin.script import Runnable, Step

MAX_MLX_BYTES = 1 << 20


class ChainError(ValueError):
    """A chain that cannot run; the message is one line naming file, filter and fix."""


@dataclass(frozen=True)
class Chain:
    """A validated filter chain and where it came from."""

    steps: tuple[Runnable, ...]
    source: str = "<chain>"

    def __len__(self) -> int:
        return len(self.steps)

    def to_mlx(self) -> str:
        return write_mlx(self.steps)


def _suggest(name: str) -> str:
    from symfilter.plugin import meshlab

    names = [s.label for s in registry.specs()] + [s.name for s in registry.specs()]
    names += list(meshlab.python_to_gui().values())
    close = difflib.get_close_matches(name, names, n=3, cutoff=0.6)
    return f"did you mean {' or '.join(repr(c) for c in close)}? " if close else ""


def parse_mlx(text: str | bytes, source: str = "<string>") -> Chain:
    """Parse and validate a FilterScript; raise ChainError on the first problem."""
    from symfilter.plugin import meshlab

    size = len(text.encode() if isinstance(text, str) else text)
    if size > MAX_MLX_BYTES:
        raise ChainError(f"{source}: filter script is {size} bytes, over the {MAX_MLX_BYTES} byte limit")
    try:
        root = SafeET.fromstring(text, forbid_dtd=False, forbid_entities=True, forbid_external=True)
    except DefusedXmlException as error:
        raise ChainError(f"{source}: refused unsafe XML ({type(error).__name__}: entity declarations "
                         "and external references are not allowed in a filter script)") from None
    except ET.ParseError as error:
        raise ChainError(f"{source}: not well-formed XML: {error}") from None
    if root.tag != "FilterScript":
        raise ChainError(f"{source}: root element is <{root.tag}>, expected <FilterScript>")
    steps: list[Runnable] = []
    layers = meshlab.LayerModel()
    for position, element in enumerate(root, start=1):
        name = element.get("name", "")
        where = f"{source}: filter #{position} {name!r}"
        if element.tag != "filter":
            raise ChainError(f"{source}: element #{position} is <{element.tag}>; only <filter> is supported")
        if not name:
            raise ChainError(f"{source}: filter #{position} has no name attribute")
        params = []
        for child in element:
            if child.tag != "Param":
                raise ChainError(f"{where}: unexpected <{child.tag}> inside <filter> (only <Param>)")
            if not child.get("name"):
                raise ChainError(f"{where}: a <Param> has no name attribute")
            params.append(dict(child.attrib))
        spec = registry.find(name)
        try:
            if spec is not None:
                steps.append(_our_step(spec, params))
                layers.forget()
                continue
            steps.append(meshlab.MeshLabStep.from_mlx(name, params))
            layers.check(steps[-1])
        except ParamError as error:
            raise ChainError(f"{where}: {error}") from None
        except KeyError:
            raise ChainError(f"{where}: unknown filter; {_suggest(name)}see `symfilter filters` "
                             "(ours) and `symfilter filters --meshlab` (MeshLab built-ins, by GUI name)") from None
    return Chain(tuple(steps), source)


def _our_step(spec, params: list[dict[str, str]]) -> Step:
    known = {p.name: p for p in spec.params}
    args = {}
    for attrib in params:
        name = attrib["name"]
        if name not in known:
            raise ParamError(f"unknown parameter {name!r}; {spec.label!r} takes {sorted(known)}")
        if name in args:
            raise ParamError(f"parameter {name!r} given twice")
        try:
            args[name] = known[name].from_mlx(attrib)
        except ParamError as error:
            raise ParamError(f"{error}; see `symfilter describe {spec.name}`") from None
    return spec.bind(**args)


def read_mlx(path: str | os.PathLike) -> Chain:
    """Read and validate the FilterScript at ``path`` (a regular file of at most 1 MB)."""
    from symfilter.plugin.io import file_kind, one_line

    path = Path(path)
    shown = one_line(str(path))
    try:
        # stat first: opening a FIFO blocks until a writer comes, /dev/zero never ends
        mode = path.stat().st_mode
        if not stat.S_ISREG(mode):
            raise ChainError(f"{shown}: cannot read filter script: not a regular file ({file_kind(mode)})")
        with open(path, "rb") as stream:
            data = stream.read(MAX_MLX_BYTES + 1)
    except OSError as error:
        raise ChainError(f"{shown}: cannot read filter script: {error.strerror}") from None
    if len(data) > MAX_MLX_BYTES:
        raise ChainError(f"{shown}: filter script is over the {MAX_MLX_BYTES} byte limit")
    return parse_mlx(data, shown)


def write_mlx(steps: Sequence[Runnable]) -> str:
    """A FilterScript for ``steps`` (floats written with repr so they round-trip exactly)."""
    root = ET.Element("FilterScript")
    for step in steps:
        element = ET.SubElement(root, "filter", name=step.label)
        for attrs in step.mlx_params():
            ET.SubElement(element, "Param", attrs)
    ET.indent(root, space=" ")
    return "<!DOCTYPE FilterScript>\n" + ET.tostring(root, encoding="unicode") + "\n"


def chain_of(*steps: Runnable | str, source: str = "<python>") -> Chain:
    """A Chain from steps or names (``chain_of("voxelize", registry.get("add-noise").bind(seed=2))``)."""
    out = []
    for step in steps:
        if isinstance(step, str):
            spec = registry.find(step)
            if spec is None:
                from symfilter.plugin import meshlab

                try:
                    step = meshlab.MeshLabStep.from_mlx(step, [])
                except KeyError:
                    raise ChainError(f"{source}: unknown filter {step!r}; {_suggest(step)}") from None
            else:
                step = spec.bind()
        out.append(step)
    return Chain(tuple(out), source)
