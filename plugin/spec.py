# SPDX-License-Identifier: BSD-3-Clause
"""FilterSpec and @register: a filter's signature becomes its one declaration."""

from __future__ import annotations

import functools
import inspect
import re
import typing
from dataclasses import dataclass
from typing import Annotated, Any, Callable, Literal

from symfilter.plugin.cloud import Cloud
from symfilter.plugin.params import Length, Param, ParamError, ParamSpec

#: what a filter can need from the filters before it, or leave for those after it: a layer
#: metadata key (``meta.planes``), a per-vertex attribute (``attr.plane``) or the ``viewpoint``
_CONTRACT_KEY = re.compile(r"(meta|attr)\.[a-z][a-z0-9_]*|viewpoint")


def contract_text(key: str) -> str:
    """``meta.planes`` -> "meta['planes']", ``attr.plane`` -> "attribute 'plane'" (for messages)."""
    kind, _, name = key.partition(".")
    return f"meta[{name!r}]" if kind == "meta" else f"attribute {name!r}" if kind == "attr" else key


@dataclass(frozen=True)
class Contract:
    """The data flow of one filter, checked over a chain before any scan is read (PDAL's
    ``addDimensions``/``prepare``): what every object layer must carry when the filter runs
    (``requires``), what it reads when present (``uses``), what every object layer it returns
    carries (``provides``) and what it adds when the scan allows (``may_provide``: a separate that
    finds no table leaves the scan whole)."""

    requires: tuple[str, ...] = ()
    uses: tuple[str, ...] = ()
    provides: tuple[str, ...] = ()
    may_provide: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        for field_name in ("requires", "uses", "provides", "may_provide"):
            keys = tuple(getattr(self, field_name))
            for key in keys:
                if not _CONTRACT_KEY.fullmatch(key):
                    raise ValueError(f"{field_name}: {key!r} is not 'meta.NAME', 'attr.NAME' or 'viewpoint'")
            object.__setattr__(self, field_name, keys)

    def to_dict(self) -> dict[str, list[str]]:
        return {k: list(getattr(self, k)) for k in ("requires", "uses", "provides", "may_provide")}


@dataclass(frozen=True)
class FilterSpec:
    """Everything known about one filter; derived once from its function."""

    name: str  # kebab-case: registry key, CLI command, docs page ("strip-edges")
    label: str  # MeshLab-style GUI name, used in .mlx ("Strip Edges")
    category: str
    doc: str  # the author's docstring (without the generated Parameters section)
    params: tuple[ParamSpec, ...]
    func: Callable[..., Cloud | list[Cloud]]
    contract: Contract = Contract()

    @property
    def python_name(self) -> str:
        return self.name.replace("-", "_")

    @property
    def summary(self) -> str:
        return self.doc.strip().splitlines()[0] if self.doc.strip() else ""

    def param(self, name: str) -> ParamSpec:
        for p in self.params:
            if p.name == name:
                return p
        raise ParamError(f"{self.name}: unknown parameter {name!r}; expected one of {[p.name for p in self.params]}")

    def bind(self, **args: Any) -> "Step":
        """Validate ``args``; unknown names are an error, missing ones take their defaults."""
        from symfilter.plugin.script import Step

        known = {p.name: p for p in self.params}
        unknown = sorted(set(args) - set(known))
        if unknown:
            raise ParamError(f"{self.name}: unknown parameter(s) {unknown}; expected one of {sorted(known)}")
        values = {}
        for name, p in known.items():
            try:
                values[name] = p.validate(args[name]) if name in args else p.default
            except ParamError as error:
                raise ParamError(f"{self.name}: {error}") from None
        return Step(self, values)

    def resolve(self, cloud: Cloud, values: dict[str, Any]) -> dict[str, Any]:
        """Validated values with every length made absolute on ``cloud``'s bbox diagonal."""
        diagonal = cloud.bbox_diagonal
        return {k: (v.resolve(diagonal) if isinstance(v, Length) else v) for k, v in values.items()}

    def call(self, cloud: Cloud, values: dict[str, Any]) -> list[Cloud]:
        """Run the filter on one layer with validated values; always a list of layers."""
        out = self.func(cloud, **self.resolve(cloud, values))
        return [out] if isinstance(out, Cloud) else list(out)

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "python_name": self.python_name, "label": self.label,
                "category": self.category, "summary": self.summary,
                "params": [p.to_dict() for p in self.params], **self.contract.to_dict()}

    def render_numpydoc(self) -> str:
        lines = ["", "Parameters", "----------", "cloud : Cloud", "    The layer to filter."]
        for p in self.params:
            kind = "length ('2%' of the bbox diagonal, or model units)" if p.type is Length else (
                "{" + ", ".join(repr(c) for c in p.choices) + "}" if p.choices else p.type.__name__)
            extra = f", range [{p.range[0]}, {p.range[1]}]" if p.range else ""
            unit = f" [{p.unit}]" if p.unit else ""
            lines += [f"{p.name} : {kind}, default {p.default}{extra}", f"    {p.doc}{unit}"]
        doc = inspect.cleandoc(self.doc)
        head, sep, tail = doc.partition("\nNotes\n")
        return head.rstrip() + "\n" + "\n".join(lines) + ("\n\nNotes\n" + tail if sep else "") + "\n"

    @classmethod
    def from_function(cls, func: Callable, *, name: str | None, label: str | None, category: str,
                      contract: Contract = Contract()) -> "FilterSpec":
        hints = typing.get_type_hints(func, include_extras=True)
        signature = inspect.signature(func)
        params = []
        positional = [p for p in signature.parameters.values() if p.kind is p.POSITIONAL_OR_KEYWORD]
        if len(positional) != 1:
            raise TypeError(f"{func.__name__}: a filter takes exactly one positional argument (the cloud)")
        for p in signature.parameters.values():
            if p.kind is p.POSITIONAL_OR_KEYWORD:
                continue
            if p.kind is not p.KEYWORD_ONLY:
                raise TypeError(f"{func.__name__}: parameter {p.name!r} must be keyword-only")
            hint = hints.get(p.name)
            if typing.get_origin(hint) is not Annotated:
                raise TypeError(f"{func.__name__}: parameter {p.name!r} must be Annotated[T, Param(...)]")
            base, *extras = typing.get_args(hint)
            decl = next((e for e in extras if isinstance(e, Param)), None)
            if decl is None or p.default is p.empty:
                raise TypeError(f"{func.__name__}: parameter {p.name!r} needs a Param(...) and a default")
            choices = None
            if typing.get_origin(base) is Literal:
                choices, base = tuple(typing.get_args(base)), str
            if base not in (bool, int, float, str, Length):
                raise TypeError(f"{func.__name__}: parameter {p.name!r} has unsupported type {base!r}")
            spec = ParamSpec(p.name, base, None, decl.doc, decl.unit, decl.range, choices)
            default = spec.validate(p.default)  # a bad default is the author's bug: fail at import
            params.append(ParamSpec(p.name, base, default, decl.doc, decl.unit, decl.range, choices))
        kebab = name or func.__name__.replace("_", "-")
        doc = inspect.cleandoc(func.__doc__ or "")
        return cls(kebab, label or kebab.replace("-", " ").title(), category, doc, tuple(params), func, contract)


def register(func: Callable | None = None, *, name: str | None = None, label: str | None = None,
             category: str = "Symfilter", requires: tuple[str, ...] = (), uses: tuple[str, ...] = (),
             provides: tuple[str, ...] = (), may_provide: tuple[str, ...] = ()):
    """Turn a filter function into a registered, validated, self-documenting filter.

    The function takes one cloud and keyword-only ``Annotated[T, Param(...)]`` parameters and
    returns a Cloud or a list of Clouds. The returned callable validates on every call.
    ``requires``/``uses``/``provides``/``may_provide`` declare its data flow (:class:`Contract`;
    keys ``meta.NAME``, ``attr.NAME``, ``viewpoint``), which chains are checked against.
    """
    contract = Contract(tuple(requires), tuple(uses), tuple(provides), tuple(may_provide))
    if func is None:
        return functools.partial(register, name=name, label=label, category=category, requires=contract.requires,
                                 uses=contract.uses, provides=contract.provides, may_provide=contract.may_provide)
    from symfilter.plugin import registry

    spec = FilterSpec.from_function(func, name=name, label=label, category=category, contract=contract)
    registry.add(spec)

    @functools.wraps(func)
    def checked(cloud: Cloud, **args: Any) -> Cloud | list[Cloud]:
        return func(cloud, **spec.resolve(cloud, spec.bind(**args).args))

    checked.spec = spec
    checked.__doc__ = spec.render_numpydoc()
    return checked
