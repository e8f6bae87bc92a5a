# SPDX-License-Identifier: BSD-3-Clause
"""MeshLab FilterScript (.mlx) reading and writing: our filters and MeshLab built-ins in one chain.

The whole script is parsed and validated before anything runs; every problem is one
:class:`ChainError` naming the file, the filter and its position. XML is parsed without entity
expansion or external entities, and with a size limit.
"""

from __future__ import annotations

import difflib
import functools
import json
import os
import re
import stat
from dataclasses import dataclass
from importlib import resources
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
    changes: tuple[str, ...] = ()  # what reading translated from older MeshLab releases, one line each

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


def parse_mlx(text: str | bytes, source: str = "<string>", layers=None) -> Chain:
    """Parse and validate a FilterScript; raise ChainError on the first problem.

    Forms of older MeshLab releases are translated first (see :func:`upgrade_mlx`); the chain's
    ``changes`` list what was translated. Mesh ids are followed from ``layers`` (a
    :class:`~symfilter.plugin.meshlab.LayerModel`; by default one loaded scan, id 0).
    """
    root, changes = _read_tree(text, source)
    return Chain(tuple(_steps(root, source, layers)), source, tuple(changes))


def _read_tree(text: str | bytes, source: str) -> tuple[ET.Element, list[str]]:
    """The script's XML tree in today's forms, and one line per translation made."""
    size = len(text.encode() if isinstance(text, str) else text)
    if size > MAX_MLX_BYTES:
        raise ChainError(f"{source}: filter script is {size} bytes, over the {MAX_MLX_BYTES} byte limit")
    text, changes = _without_repeated_doctype(text)
    try:
        root = SafeET.fromstring(text, forbid_dtd=False, forbid_entities=True, forbid_external=True)
    except DefusedXmlException as error:
        raise ChainError(f"{source}: refused unsafe XML ({type(error).__name__}: entity declarations "
                         "and external references are not allowed in a filter script)") from None
    except ET.ParseError as error:
        raise ChainError(f"{source}: not well-formed XML: {error}") from None
    if root.tag != "FilterScript":
        raise ChainError(f"{source}: root element is <{root.tag}>, expected <FilterScript>")
    return root, changes + _upgrade_tree(root, source)


def _steps(root: ET.Element, source: str, layers=None) -> list[Runnable]:
    """The validated steps of a FilterScript tree; mesh ids followed through the layer stack."""
    from symfilter.plugin import meshlab

    steps: list[Runnable] = []
    layers = meshlab.LayerModel() if layers is None else layers
    for position, element in enumerate(root, start=1):
        name = element.get("name", "")
        where = f"{source}: filter #{position} {name!r}"
        if element.tag == _DROPPED:
            continue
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
    return steps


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


# --- scripts of older MeshLab releases -------------------------------------------------------
_DOCTYPE = re.compile(rb"<!DOCTYPE\s+FilterScript\s*>")
_DROPPED = "dropped-by-upgrade"


def _without_repeated_doctype(text: str | bytes) -> tuple[str | bytes, list[str]]:
    """``text`` with a repeated ``<!DOCTYPE FilterScript>`` removed (MeshLab's Qt reader accepts it)."""
    data = text.encode() if isinstance(text, str) else text
    found = list(_DOCTYPE.finditer(data))
    if len(found) < 2:
        return text, []
    for match in reversed(found[1:]):
        data = data[:match.start()] + data[match.end():]
    change = f"{len(found) - 1} repeated <!DOCTYPE FilterScript> removed"
    return (data.decode() if isinstance(text, str) else data), [change]


def _key(text: str) -> str:
    """A name as MeshLab names are matched: lower case, letters and digits only."""
    return re.sub(r"[^a-z0-9]+", "", text.lower())


@functools.lru_cache(maxsize=None)
def renames() -> dict:
    """MeshLab's renamed filters and parameters by matching key (``meshlab_renames.json``)."""
    table = json.loads(resources.files("symfilter.plugin").joinpath("meshlab_renames.json").read_text())

    def keyed(rules: dict, era: str | None = None) -> dict:
        return {_key(old): {"era": era, **rule, "old": old} for old, rule in rules.items()}

    return {"filters": {_key(old): dict(entry, params=keyed(entry.get("params", {}), entry["era"]))
                        for old, entry in table["filters"].items()},
            "params": {_key(name): keyed(rules) for name, rules in table["params"].items()},
            "sources": table["sources"]}


def _upgrade_tree(root: ET.Element, source: str) -> list[str]:
    """Rewrite older MeshLab forms in ``root`` into today's, in place; one line per change."""
    changes: list[str] = []
    for position, element in enumerate(list(root), start=1):
        where = f"filter #{position} {element.get('name', '')!r}"
        if element.tag == "xmlfilter":
            element.tag = "filter"
            changes.append(f"{where}: <xmlfilter> of MeshLab 2016.12 read as <filter>")
        if registry.find(element.get("name", "")) is not None:
            continue  # one of ours
        rules = _upgrade_filter(element, where, source, changes)
        if element.tag != _DROPPED:
            rules = {**rules, **renames()["params"].get(_key(element.get("name", "")), {})}
            for child in list(element):
                _upgrade_param(element, child, rules, where, source, changes)
    return changes


def _upgrade_filter(element: ET.Element, where: str, source: str, changes: list[str]) -> dict:
    """Rename (or drop, or refuse) one built-in; return the parameter rules of its old form."""
    entry = renames()["filters"].get(_key(element.get("name", "")))
    if entry is None:
        _respell(element, where, changes)
        return {}
    if "refuse" in entry:
        raise ChainError(f"{source}: {where}: {entry['refuse']}")
    if "drop" in entry:
        element.tag = _DROPPED  # kept in place so later positions stay those of the file
        changes.append(f"{where} (MeshLab {entry['era']}) dropped: {entry['drop']}")
        return {}
    element.set("name", entry["to"])
    changes.append(f"{where} (MeshLab {entry['era']}) renamed {entry['to']!r}")
    for added in entry.get("add", []):
        ET.SubElement(element, "Param", added)
        changes.append(f"{where}: parameter {added['name']!r} set to {added['value']} (the old filter's behaviour)")
    return entry["params"]


def _upgrade_param(element: ET.Element, param: ET.Element, rules: dict, where: str, source: str,
                   changes: list[str]) -> None:
    """Type a 2016.12 <xmlparam>; rename, re-value or drop a parameter of an older release."""
    if param.tag == "xmlparam":
        param.tag = "Param"
        _type_xmlparam(param, element.get("name", ""))
        changes.append(f"{where}: <xmlparam> {param.get('name')!r} read as <Param type={param.get('type')!r}>")
    rule = rules.get(_key(param.get("name", "")))
    if rule is None:
        return
    old = param.get("name")
    if "drop" in rule:
        element.remove(param)
        changes.append(f"{where}: parameter {old!r} (MeshLab {rule['era']}) dropped: {rule['drop']}")
        return
    param.set("name", rule["to"])
    if "values" in rule:
        value = param.get("value", "")
        if value not in rule["values"]:
            raise ChainError(f"{source}: {where}: parameter {old!r}={value!r} has no current form "
                             f"(known: {sorted(rule['values'])})")
        param.attrib.update(value=rule["values"][value], type=rule["type"], enum_cardinality=rule["enum_cardinality"])
    changes.append(f"{where}: parameter {old!r} renamed {param.get('name')!r}"
                   + (f" = {param.get('value')}" if "values" in rule else ""))


def _respell(element: ET.Element, where: str, changes: list[str]) -> None:
    """Write a built-in's name as today's MeshLab does (older releases differ in case and punctuation)."""
    from symfilter.plugin import meshlab

    python_name = meshlab.find_builtin(element.get("name", ""))
    current = meshlab.python_to_gui().get(python_name) if python_name else None
    if current is not None and current != element.get("name"):
        element.set("name", current)
        changes.append(f"{where} spelled {current!r} as today")


#: pymeshlab type -> the .mlx type an untyped <xmlparam> of that parameter is read as
_XMLPARAM_TYPES = {"bool": "RichBool", "int": "RichInt", "float": "RichFloat", "str": "RichString",
                   "PercentageValue": "RichAbsPerc"}


def _type_xmlparam(param: ET.Element, filter_name: str) -> None:
    """Give an untyped 2016.12 <xmlparam> the type pymeshlab declares for it."""
    from symfilter.plugin import meshlab

    python_name = meshlab.find_builtin(filter_name)
    signature = meshlab.builtin_signature(python_name) if python_name else {}
    declared = next((p for n, p in signature.items() if _key(n) == _key(param.get("name", ""))), None)
    kind = _XMLPARAM_TYPES.get(declared.kind) if declared else None
    if kind is None:
        return  # left untyped: the parameter check names it
    if declared.bounds is not None and declared.bounds[0] < declared.bounds[1]:
        kind = "RichDynamicFloat"
        param.set("min", repr(declared.bounds[0]))
        param.set("max", repr(declared.bounds[1]))
    if kind == "RichAbsPerc":
        param.set("min", "0")
        param.set("max", param.get("value", "0"))
    param.set("type", kind)


def upgrade_mlx(text: str | bytes, source: str = "<string>") -> tuple[str, list[str]]:
    """A script of any MeshLab release in today's names and forms, and every change made.

    The script is validated as :func:`parse_mlx` does (ChainError on a problem); what needed no
    translation is written back as it was (our filters' parameters are not filled in). A current
    script comes back as it was, with no changes.
    """
    root, changes = _read_tree(text, source)
    _steps(root, source)
    if not changes:
        return text.decode() if isinstance(text, bytes) else text, []
    for element in [e for e in root if e.tag == _DROPPED]:
        root.remove(element)
    root.text, root.tail = None, None
    for element in root.iter():
        element.text = element.text if element.text and element.text.strip() else None
        element.tail = None
    ET.indent(root, space=" ")
    return "<!DOCTYPE FilterScript>\n" + ET.tostring(root, encoding="unicode") + "\n", changes


def _read_script(path: str | os.PathLike) -> tuple[bytes, str]:
    """The bytes of the FilterScript at ``path`` (a regular file of at most 1 MB) and its shown name."""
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
    return data, shown


def read_mlx(path: str | os.PathLike, layers=None) -> Chain:
    """Read and validate the FilterScript at ``path`` (a regular file of at most 1 MB); ``layers``
    as in :func:`parse_mlx`."""
    data, shown = _read_script(path)
    return parse_mlx(data, shown, layers)


def upgrade_mlx_file(path: str | os.PathLike, output: str | os.PathLike) -> list[str]:
    """Write the FilterScript at ``path`` in today's forms to ``output`` (atomically); return the
    changes, one line each. Nothing is written when the script is refused (ChainError)."""
    from symfilter.plugin.io import atomic_write

    data, shown = _read_script(path)
    text, changes = upgrade_mlx(data, shown)
    atomic_write(output, text)
    return changes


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
