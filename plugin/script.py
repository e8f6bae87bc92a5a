# SPDX-License-Identifier: BSD-3-Clause
"""Steps: a filter with bound arguments, run on every object layer of a Document (the chain runner
is :mod:`symfilter.plugin.engine`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from symfilter.plugin.cloud import Document
from symfilter.plugin.params import Length


class FilterError(RuntimeError):
    """A filter could not process a layer (the message names the filter and the layer)."""


class Runnable(Protocol):
    name: str
    label: str

    def run(self, doc: Document) -> tuple[Document, dict[str, Any]]: ...

    def mlx_params(self) -> list[dict[str, str]]: ...


def _jsonable(value: Any) -> Any:
    if isinstance(value, Length):
        return str(value)
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (np.floating,)):
        return float(value)
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    return value


def layer_summary(doc: Document) -> list[dict[str, Any]]:
    return [{"name": c.name, "role": c.role, "points": len(c),
             "faces": 0 if c.faces is None else len(c.faces)} for c in doc.layers]


@dataclass(frozen=True)
class Step:
    """One of our filters with validated arguments; runs on every ``object`` layer."""

    spec: Any  # FilterSpec (import cycle)
    args: dict[str, Any] = field(default_factory=dict)

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def label(self) -> str:
        return self.spec.label

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Step) and self.spec.name == other.spec.name and self.args == other.args

    def __hash__(self) -> int:
        return hash((self.spec.name, tuple(sorted(self.args.items()))))

    def mlx_params(self) -> list[dict[str, str]]:
        return [p.to_mlx(self.args[p.name]) for p in self.spec.params]

    def run(self, doc: Document) -> tuple[Document, dict[str, Any]]:
        layers, explained = [], []
        current = 0  # the current layer stays current; processed, its first output is
        for position, layer in enumerate(doc.layers):
            if position == doc.current:
                current = len(layers)
            if layer.role != "object":
                layers.append(layer)
                continue
            try:
                outputs = self.spec.call(layer, self.args)
            except FilterError:
                raise
            except Exception as error:  # name the filter and the layer, keep the cause
                raise FilterError(f"{self.name} on layer {layer.name!r}: {type(error).__name__}: {error}") from error
            for out in outputs:
                meta = dict(out.meta)
                report = meta.pop("report", None)
                if report is not None:
                    explained.append({"layer": out.name, **_jsonable(report)})
                if out.viewpoint is None and layer.viewpoint is not None:
                    out = out.replace(viewpoint=layer.viewpoint)
                layers.append(out.replace(meta=meta))
        doc = Document(layers, current=min(current, max(0, len(layers) - 1)), source=doc.source)
        return doc, {"params": _jsonable(self.args), "explain": explained}


def __getattr__(name: str) -> Any:
    if name == "run_chain":  # moved to the engine; kept importable from here
        from symfilter.plugin.engine import run_chain

        return run_chain
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
