# SPDX-License-Identifier: BSD-3-Clause
"""The one chain runner: ``Engine(steps).run(document)`` returns the layers and the per-filter
reports side by side; the order of the chain is checked against each filter's declared
:class:`~symfilter.plugin.spec.Contract` first (PDAL's ``PipelineManager.prepare``).

Every front-end runs chains through it: ``symfilter run`` (one scan in a worker), the Python API
(``run_chain``, ``symfilter.apply_filter``, ``symfilter.run_chain_on_meshset``), the MeshLab
plugin's entry point (``plugin/hosts/bridge.py``) and the benchmark.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Callable, Iterable, NamedTuple, Sequence

import numpy as np

from symfilter.plugin.cloud import ATTRIBUTES, Cloud, Document
from symfilter.plugin.script import FilterError, Runnable, layer_summary
from symfilter.plugin.spec import contract_text

KINDS = ("meta", "attr", "viewpoint")


class ContractError(FilterError):
    """A chain whose order cannot work: a filter needs what no filter before it provides."""


@dataclass(frozen=True)
class Flow:
    """What every object layer carries at one point of a chain, per kind (``meta`` keys, ``attr``
    names, ``viewpoint``); None for a kind that is not known before the scan is read."""

    meta: frozenset[str] | None = frozenset()
    attr: frozenset[str] | None = frozenset()
    viewpoint: bool | None = None

    @classmethod
    def unknown(cls) -> "Flow":
        return cls(None, None, None)

    @classmethod
    def of_layers(cls, layers: Iterable[Cloud]) -> "Flow":
        """What all the given object layers carry (unknown when there are none: nothing runs)."""
        objects = [c for c in layers if c.role == "object"]
        if not objects:
            return cls.unknown()
        return cls(frozenset.intersection(*(frozenset(c.meta) for c in objects)),
                   frozenset.intersection(*(frozenset(c.attrs) for c in objects)),
                   all(c.viewpoint is not None for c in objects))

    def has(self, key: str) -> bool:
        kind, _, name = key.partition(".")
        if kind == "viewpoint":
            return self.viewpoint is not False
        known = getattr(self, kind)
        return known is None or name in known

    def plus(self, keys: Iterable[str]) -> "Flow":
        meta, attr, viewpoint = self.meta, self.attr, self.viewpoint
        for key in keys:
            kind, _, name = key.partition(".")
            if kind == "meta" and meta is not None:
                meta = meta | {name}
            elif kind == "attr" and attr is not None:
                attr = attr | {name}
            elif kind == "viewpoint":
                viewpoint = True
        return Flow(meta, attr, viewpoint)


#: what a scan read from a file carries before the first filter: no filter metadata (files hold
#: none), attributes and viewpoint as the file has them (a PLY may carry ``plane``, a PCD a ``VIEWPOINT``)
SCAN = Flow(meta=frozenset(), attr=None, viewpoint=None)


def _and(items: list[str]) -> str:
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]


def _providers(keys: list[str]) -> str:
    from symfilter.plugin import registry

    names = [s.name for s in registry.specs()
             if all(k in s.contract.provides + s.contract.may_provide for k in keys)]
    if not names:
        return ""
    return f" ({' or '.join(names)} {'provides' if len(names) == 1 else 'provide'} {'it' if len(keys) == 1 else 'them'})"


def _changes_layers(step: Any) -> bool:
    """Whether a MeshLab built-in makes, deletes or switches layers (``meshlab_layers.json``)."""
    from symfilter.plugin.meshlab import layer_effects

    return step.python_name in layer_effects()


class Run(NamedTuple):
    """What a chain left: the final layers and one report entry per filter (``doc, reports = ...``)."""

    document: Document
    reports: list[dict[str, Any]]

    @property
    def layers(self) -> list[Cloud]:
        return self.document.layers

    def result(self) -> Cloud:
        """All object and support layers merged (see :func:`result_cloud`)."""
        return result_cloud(self.document)


class Engine:
    """A chain of steps (ours: :class:`~symfilter.plugin.script.Step`; MeshLab's:
    :class:`~symfilter.plugin.meshlab.MeshLabStep`), checked and run as one."""

    def __init__(self, steps: Sequence[Runnable] | Any, source: str | None = None):
        if hasattr(steps, "steps"):  # a Chain read from an .mlx
            source = source or getattr(steps, "source", None)
            steps = steps.steps
        self.steps: tuple[Runnable, ...] = tuple(steps)
        self.source = source or "<chain>"

    def __len__(self) -> int:
        return len(self.steps)

    def check(self, start: Flow = SCAN) -> Flow:
        """Follow the data flow from ``start``; raise :class:`ContractError` at the first filter
        that requires what no filter before it provides (one line: position, filter, what is
        missing, who provides it). MeshLab built-ins pass our metadata through, except those
        that make, delete or switch layers, after which nothing is known (and nothing refused).
        Returns the flow after the last step."""
        flow = start
        for position, step in enumerate(self.steps, start=1):
            spec = getattr(step, "spec", None)
            if spec is None:
                if _changes_layers(step):
                    flow = Flow.unknown()
                continue
            contract = spec.contract
            missing = [k for k in contract.requires if not flow.has(k)]
            if missing:
                raise ContractError(f"filter #{position} {step.name!r} needs {_and([contract_text(k) for k in missing])}, "
                                    f"which no filter before it provides{_providers(missing)}")
            flow = flow.plus(contract.provides + contract.may_provide)
        return flow

    def run(self, doc: Document | Cloud | None, *, progress: Callable[[int, Runnable], None] | None = None,
            session: Any = None) -> Run:
        """Apply the steps in order to ``doc`` (a Cloud is a one-layer document); the chain is
        checked against what ``doc``'s object layers carry before any filter runs.

        Consecutive MeshLab built-ins run in one live MeshSet (a session), so the state MeshLab keeps
        between filters survives; the layers become Clouds only where one of our filters comes.
        ``session`` (given with ``doc=None``) starts the chain on a live MeshSet and leaves the final
        layers in it.
        """
        if isinstance(doc, Cloud):
            doc = Document([doc])
        given = session is not None
        live = given and doc is None
        self.check(session.flow() if live else Flow.of_layers(doc.layers))
        entries = []
        for index, step in enumerate(self.steps):
            if progress is not None:
                progress(index, step)
            start = time.perf_counter()
            if hasattr(step, "run_in"):
                if session is None:
                    session = step.new_session()
                if not live:
                    session.load(doc)
                    live = True
                entry = step.run_in(session)
                layers = session.layer_summary()
            else:
                if live:
                    doc, live = session.to_document(), False
                doc, entry = step.run(doc)
                layers = layer_summary(doc)
            entries.append({"index": index + 1, "filter": step.name, "label": step.label, **entry,
                            "seconds": round(time.perf_counter() - start, 4), "layers": layers})
        if live:
            doc = session.to_document()
        elif given:
            session.load(doc)
        return Run(doc, entries)


def run_chain(doc: Document | None, steps: Sequence[Runnable], progress: Callable[[int, Runnable], None] | None = None,
              session: Any = None) -> Run:
    """``Engine(steps).run(doc, ...)``: the final document and one report entry per step."""
    return Engine(steps).run(doc, progress=progress, session=session)


def result_cloud(doc: Document) -> Cloud:
    """The merged result with ``object`` (int, -1 = support/unassigned) and ``synthesized`` (0/1).

    An object layer without ``object`` ids (a chain without separate) is object 0.
    """
    obj, synthesized = ATTRIBUTES["object"], ATTRIBUTES["synthesized"]
    parts = []
    for layer in doc.by_role("object", "support"):
        neutral = obj.default if layer.role == "support" else 0
        parts.append(layer.with_attrs(object=obj.array(layer.attr("object", neutral)),
                                      synthesized=synthesized.array(layer.attr("synthesized"))))
    merged = Cloud.concat(parts, name="result", role="object", viewpoint=doc.viewpoint)
    if not parts:
        merged = merged.with_attrs(object=np.empty(0, obj.dtype), synthesized=np.empty(0, synthesized.dtype))
    return merged.replace(attrs={k: merged.attrs[k] for k in ("object", "synthesized")})
