# SPDX-License-Identifier: BSD-3-Clause
"""The filter registry: lookup by name, python name or MeshLab label; third-party entry points."""

from __future__ import annotations

import re
import sys
from importlib.metadata import entry_points
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from symfilter.plugin.spec import FilterSpec

ENTRY_POINT_GROUP = "symfilter.filters"
BUILTIN = "symfilter"  # the entry point of our own filters

_SPECS: dict[str, "FilterSpec"] = {}
_ALIASES: dict[str, str] = {}  # renamed filters: old key -> current name
_loaded = False


class UnknownFilter(KeyError):
    def __str__(self) -> str:  # KeyError quotes its message; we want it plain
        return str(self.args[0])


def _key(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "", text.lower())


def add(spec: "FilterSpec") -> None:
    """Register ``spec``; a second filter with the same name or label is an error."""
    for other in _SPECS.values():
        if _key(other.name) == _key(spec.name) or _key(other.label) == _key(spec.label):
            if other.func.__module__ == spec.func.__module__ and other.func.__qualname__ == spec.func.__qualname__:
                raise RuntimeError(f"filter {spec.name!r} registered twice (module imported twice? "
                                   "use absolute symfilter.* imports)")
            raise RuntimeError(f"filter {spec.name!r} clashes with {other.name!r} from {other.func.__module__}")
    _SPECS[spec.name] = spec


def _load() -> None:
    """Import every filter module named in the entry-point group ``symfilter.filters``: ours (entry
    point ``symfilter``, declared in setup.cfg) first, then third-party ones. Their ``@register``
    decorators fill the registry; the registry itself never imports a filter module, so
    ``symfilter.plugin`` does not depend on ``symfilter.filters``."""
    global _loaded
    if _loaded:
        return
    _loaded = True
    points = sorted(entry_points(group=ENTRY_POINT_GROUP), key=lambda p: (p.name != BUILTIN, p.name))
    for point in points:
        if point.name == BUILTIN:
            point.load()  # our own filters failing to import is a bug: let it raise
            continue
        try:
            point.load()
        except Exception as error:  # a broken plug-in must not break the tool
            print(f"symfilter: warning: plug-in {point.name!r} ({point.value}) failed to load: {error}",
                  file=sys.stderr)
    if not any(p.name == BUILTIN for p in points) and not _SPECS:
        raise RuntimeError(f"symfilter's own filters are not registered: the installed metadata has no "
                           f"{ENTRY_POINT_GROUP!r} entry point {BUILTIN!r} (an install older than setup.cfg); "
                           "reinstall with `pip install -e .` (or `bash tools/setup.sh`)")


def specs() -> list["FilterSpec"]:
    """All registered filters, sorted by name."""
    _load()
    return [_SPECS[k] for k in sorted(_SPECS)]


def find(name: str) -> "FilterSpec | None":
    """The filter called ``name`` (kebab, snake or MeshLab label, case-insensitive), or None."""
    _load()
    key = _key(name)
    key = _key(_ALIASES.get(key, key))
    for spec in _SPECS.values():
        if key in (_key(spec.name), _key(spec.label)):
            return spec
    return None


def get(name: str) -> "FilterSpec":
    spec = find(name)
    if spec is None:
        raise UnknownFilter(f"unknown filter {name!r}; symfilter filters are {[s.name for s in specs()]} "
                            "(MeshLab built-ins are listed by `symfilter filters --meshlab`)")
    return spec
