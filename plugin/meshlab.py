# SPDX-License-Identifier: BSD-3-Clause
"""The pymeshlab bridge: MeshLab built-in filters by GUI name, strict .mlx parameter parsing,
the live MeshSet consecutive built-ins share (:class:`MeshLabSession`), Cloud <-> MeshSet
conversion at the boundary with our filters, and the layer stack ``check`` follows
(:class:`LayerModel`). The one place pymeshlab's naming rules live."""

from __future__ import annotations

import dataclasses
import functools
import json
import os
import re
import weakref
from dataclasses import dataclass, field
from importlib import resources
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from symfilter.plugin.cloud import ATTRIBUTES, Cloud, Document
from symfilter.plugin.io import kept_cwd, safe_name
from symfilter.plugin.motion import affine_motion, is_flat, maps, moved_layer
from symfilter.plugin.params import ParamError, parse_float, parse_int
from symfilter.plugin.script import FilterError

#: our per-vertex attributes held as MeshLab custom per-vertex scalars, and their dtypes
SCALAR_ATTRS = {a.name: a.dtype for a in ATTRIBUTES.values() if a.meshlab == "custom"}


def _norm(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "", text.lower())


@functools.lru_cache(maxsize=None)
def python_to_gui() -> dict[str, str]:
    """pymeshlab python filter name -> MeshLab GUI name, for filters the installed pymeshlab has."""
    import pymeshlab

    table = json.loads(resources.files("symfilter.plugin").joinpath("meshlab_names.json").read_text())["filters"]
    installed = set(pymeshlab.filter_list())
    return {py: gui for py, gui in sorted(table.items()) if py in installed}


@functools.lru_cache(maxsize=None)
def _gui_lookup() -> dict[str, str]:
    """Normalised GUI name (and python name) -> python name."""
    lookup = {}
    for py, gui in python_to_gui().items():
        lookup.setdefault(_norm(gui), py)
        lookup.setdefault(_norm(py), py)
    return lookup


def find_builtin(name: str) -> str | None:
    """The pymeshlab python name of MeshLab filter ``name`` (GUI or python name), or None."""
    return _gui_lookup().get(_norm(name))


@dataclass(frozen=True)
class BuiltinParam:
    """One parameter of a MeshLab built-in as pymeshlab declares it."""

    name: str
    kind: str  # pymeshlab's type: bool int float str PercentageValue Color numpy.ndarray[...] Shotf
    default: str  # as pymeshlab prints it (computed on a unit cube)
    bounds: tuple[float, float] | None = None  # "float (bounded)": MeshLab's RichDynamicFloat

    @property
    def accepts(self) -> tuple[str, ...]:
        """The .mlx ``type=`` strings whose value pymeshlab can take for this parameter."""
        return _MLX_TYPES.get(self.kind, ())


#: pymeshlab type -> .mlx types (MESHLAB-FACTS: RichEnum and RichString both arrive as str,
#: RichMesh as an int mesh id, RichAbsPerc as a PercentageValue)
_MLX_TYPES = {
    "bool": ("RichBool",),
    "int": ("RichInt", "RichMesh"),
    "float": ("RichFloat", "RichDynamicFloat"),
    "str": ("RichEnum", "RichString", "RichOpenFile", "RichSaveFile"),
    "PercentageValue": ("RichAbsPerc",),
    "Color": ("RichColor",),
    "numpy.ndarray[numpy.float64[3]]": ("RichPosition", "RichDirection", "RichPoint3f"),
    "numpy.ndarray[numpy.float64[4, 4]]": ("RichMatrix44f", "RichMatrix44"),
}

_SIGNATURE_LINE = re.compile(r"\t(\w+) : (.+?)(?: \[still unsupported\])? = (.*?)"
                             r"(?: \[min: ([^;]+); max: ([^\]]+)\])?")


def _printed(function, *args) -> str:
    """What a pymeshlab function prints on the C++ standard output (it returns nothing)."""
    import ctypes
    import sys
    import tempfile

    libc = ctypes.CDLL(None)
    sys.stdout.flush()
    libc.fflush(None)
    saved = os.dup(1)
    with tempfile.TemporaryFile() as capture:
        os.dup2(capture.fileno(), 1)
        try:
            function(*args)
            libc.fflush(None)
        finally:
            os.dup2(saved, 1)
            os.close(saved)
        capture.seek(0)
        return capture.read().decode("utf-8", "replace")


def _printed_elsewhere(python_name: str) -> str:
    """What ``print_filter_parameter_list`` prints for ``python_name``, from a fresh Python process."""
    return _all_printed_elsewhere().get(python_name, "")


@functools.lru_cache(maxsize=None)
def _all_printed_elsewhere() -> dict[str, str]:
    import subprocess
    import sys

    code = "import pymeshlab\nfor name in pymeshlab.filter_list(): pymeshlab.print_filter_parameter_list(name)"
    printed = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300).stdout
    sections = re.split(r"^(?=\w+ filter - list of parameter names:)", printed, flags=re.M)
    return {section.split(" ", 1)[0]: section for section in sections if " filter - list of parameter names:" in section}


@functools.lru_cache(maxsize=None)
def builtin_signature(python_name: str) -> dict[str, BuiltinParam]:
    """pymeshlab's own parameter list of a filter: names, types, defaults and bounds.

    Read from ``pymeshlab.print_filter_parameter_list``, which needs no mesh (reading
    ``MeshSet.filter_parameter_values`` off a bare cube fails for filters that need per-face
    quality and the like).
    """
    import pymeshlab

    printed = _printed(pymeshlab.print_filter_parameter_list, python_name)
    if f"{python_name} filter - list of parameter names:" not in printed:
        # once a pymeshlab filter has failed in this process, its C++ standard output can stay
        # silent: ask a fresh interpreter instead
        printed = _printed_elsewhere(python_name)
    params = {}
    for line in printed.splitlines():
        match = _SIGNATURE_LINE.fullmatch(line.rstrip("\r"))
        if match:
            name, kind, default, low, high = match.groups()
            bounds = (float(low), float(high)) if kind == "float (bounded)" and low is not None else None
            params[name] = BuiltinParam(name, "float" if kind == "float (bounded)" else kind.strip(), default, bounds)
    return params


@functools.lru_cache(maxsize=None)
def builtin_defaults(python_name: str) -> dict[str, Any]:
    """pymeshlab's parameter names and defaults for a filter, computed on a unit cube; as
    pymeshlab prints them (text) when the cube lacks what the filter needs (per-face quality)."""
    import pymeshlab

    meshset = pymeshlab.MeshSet()
    meshset.create_cube()
    try:
        return dict(meshset.filter_parameter_values(python_name))
    except (pymeshlab.PyMeshLabException, pymeshlab.MissingComponentException):
        return {name: param.default for name, param in builtin_signature(python_name).items()}


def _parse_param(attrib: dict[str, str]) -> Any:
    """A MeshLab ``<Param>`` element's value as pymeshlab wants it; strict where MeshLab is silent."""
    import pymeshlab

    kind = attrib.get("type", "")

    def number(key: str, cast=float) -> Any:
        if key not in attrib:
            raise ParamError(f"{kind} needs attribute {key!r}")
        try:
            value = (parse_int if cast is int else parse_float)(attrib[key])
        except ValueError:
            raise ParamError(f"{key}={attrib[key]!r} is not {'an integer' if cast is int else 'a number'}") from None
        if cast is float and not np.isfinite(value):
            raise ParamError(f"{key}={attrib[key]!r} is not finite")
        return value

    if kind == "RichBool":
        value = attrib.get("value")
        if value not in ("true", "false"):
            raise ParamError(f'value={value!r} must be "true" or "false" in lower case '
                             f"(MeshLab silently reads {value!r} as {'false' if value == 'false' else 'true'})")
        return value == "true"
    if kind in ("RichInt", "RichMesh"):
        return number("value", int)
    if kind in ("RichFloat", "RichDynamicFloat"):
        return number("value")
    if kind == "RichAbsPerc":
        number("min"), number("max")  # MeshLab drops the param without them
        return pymeshlab.PureValue(number("value"))
    if kind == "RichEnum":
        index, count = number("value", int), number("enum_cardinality", int)
        if not 0 <= index < count:
            raise ParamError(f"enum index {index} outside 0..{count - 1}")
        return index
    if kind in ("RichPosition", "RichDirection", "RichPoint3f"):
        return np.array([number(k) for k in "xyz"])
    if kind in ("RichMatrix44f", "RichMatrix44"):
        return np.array([number(f"val{i}") for i in range(16)]).reshape(4, 4)
    if kind == "RichColor":
        return pymeshlab.Color(*[number(k, int) for k in "rgba"])
    if kind in ("RichString", "RichOpenFile", "RichSaveFile"):
        if "value" not in attrib:
            raise ParamError(f"{kind} needs attribute 'value'")
        return attrib["value"]
    raise ParamError(f"unsupported MeshLab parameter type {kind!r}")


def _checked_value(param: BuiltinParam, attrib: dict[str, str]) -> Any:
    """``attrib`` parsed, after checking its type against pymeshlab's signature (a mismatch
    otherwise surfaces on every scan as "RuntimeError: Unable to cast")."""
    kind = attrib.get("type", "")
    if not param.accepts:
        raise ParamError(f"pymeshlab cannot take a value for this parameter (type {param.kind})")
    if kind not in param.accepts:
        raise ParamError(f"type {kind!r} does not fit pymeshlab's {param.kind} parameter "
                         f"(write type {param.accepts[0]!r}; default {param.default})")
    value = _parse_param(attrib)
    bounds = _bounds(param, attrib)
    if bounds is not None and not bounds[0] <= value <= bounds[1]:
        raise ParamError(f"must be in [{bounds[0]:g}, {bounds[1]:g}]: {value:g}")
    return value


def _bounds(param: BuiltinParam, attrib: dict[str, str]) -> tuple[float, float] | None:
    """The range a RichDynamicFloat value must lie in: the script's own min/max (MeshLab computes
    them on the mesh the script was saved from), else pymeshlab's unless computed on its cube
    from a property the cube lacks (a range such as [0, 0] for face quality)."""
    if param.bounds is None:
        return None
    if "min" in attrib and "max" in attrib:
        try:
            return parse_float(attrib["min"]), parse_float(attrib["max"])
        except ValueError:
            raise ParamError(f"min={attrib['min']!r} or max={attrib['max']!r} is not a number") from None
    return param.bounds if param.bounds[0] < param.bounds[1] else None


@dataclass(frozen=True, eq=False)
class MeshLabStep:
    """A MeshLab built-in filter from an .mlx, validated against the installed pymeshlab."""

    label: str  # the GUI name as written in the .mlx
    python_name: str
    params: tuple[dict[str, str], ...] = ()  # the <Param> attributes as read, for lossless writing
    kwargs: dict[str, Any] = field(default_factory=dict)
    mesh_params: tuple[str, ...] = ()  # pymeshlab names of the RichMesh (mesh id) parameters

    @property
    def name(self) -> str:
        return self.python_name

    def __eq__(self, other: object) -> bool:
        return isinstance(other, MeshLabStep) and (self.python_name, self.params) == (other.python_name, other.params)

    __hash__ = object.__hash__

    @classmethod
    def from_mlx(cls, label: str, params: list[dict[str, str]]) -> "MeshLabStep":
        python_name = find_builtin(label)
        if python_name is None:
            raise KeyError(label)
        known = builtin_signature(python_name)
        kwargs, mesh_params = {}, []
        for attrib in params:
            raw = attrib.get("name", "")
            key = _norm(raw)
            match = next((k for k in known if _norm(k) == key), None)
            if match is None:
                raise ParamError(f"unknown parameter {raw!r}; {label!r} takes {[k for k in known] or 'none'}")
            if match in kwargs:
                raise ParamError(f"parameter {raw!r} given twice")
            try:
                kwargs[match] = _checked_value(known[match], attrib)
            except ParamError as error:
                raise ParamError(f"parameter {raw!r}: {error}") from None
            if attrib.get("type") == "RichMesh":
                if kwargs[match] < 0:
                    raise ParamError(f"parameter {raw!r}: mesh id {kwargs[match]} is negative")
                mesh_params.append(match)
        return cls(label, python_name, tuple(dict(p) for p in params), kwargs, tuple(mesh_params))

    def mlx_params(self) -> list[dict[str, str]]:
        return [dict(p) for p in self.params]

    def written_name(self, key: str) -> str:
        """Parameter ``key`` (pymeshlab's name) as the script spells it."""
        return next((p["name"] for p in self.params if _norm(p.get("name", "")) == _norm(key)), key)

    def new_session(self) -> "MeshLabSession":
        return MeshLabSession()

    def run(self, doc: Document) -> tuple[Document, dict[str, Any]]:
        """Run on ``doc`` alone (a chain keeps one session across consecutive built-ins)."""
        session = MeshLabSession()
        session.load(doc)
        entry = self.run_in(session)
        return session.to_document(), entry

    def run_in(self, session: "MeshLabSession") -> dict[str, Any]:
        """Apply the filter in ``session``'s MeshSet, once per object layer, that layer current."""
        session.apply(self)
        return {"params": {p.get("name", ""): {k: v for k, v in p.items() if k not in ("name", "description", "tooltip")}
                           for p in self.params}, "explain": [], "python_name": self.python_name}


#: parameters that make a built-in go over every (visible) layer itself (Transform: Rotate's "apply to
#: all layers", Screened Poisson's "merge all visible layers"): it then runs once, as in MeshLab
ALL_LAYER_FLAGS = ("alllayers", "apply_to_all", "toall", "visiblelayer", "allvisiblemesh")
#: built-ins that always work on every visible layer at once
ALL_LAYER_FILTERS = ("generate_by_merging_visible_meshes", "compute_matrix_by_mesh_global_alignment")
#: built-ins whose output layer merges the visible layers: its attributes come from all of them
MERGING_FILTERS = ("generate_by_merging_visible_meshes",)

#: per-vertex attributes with a native MeshLab counterpart (not mirrored as custom scalars)
SELECTION_ATTR, QUALITY_ATTR = (next(a.name for a in ATTRIBUTES.values() if a.meshlab == kind)
                                for kind in ("selection", "quality"))


@dataclass(frozen=True)
class _LayerInfo:
    """What a MeshSet mesh cannot hold of one of our layers."""

    name: str
    role: str
    viewpoint: np.ndarray | None = None
    meta: dict[str, Any] = field(default_factory=dict)
    attr_dtypes: dict[str, Any] = field(default_factory=dict)  # attrs mirrored as custom scalars
    origin: Cloud | None = None  # the layer as it entered: attrs move by nearest vertex when vertices change
    lineage: int = -1  # the mesh it descends from as it entered (a copy or a sample has its source's)


class MeshLabSession:
    """One live pymeshlab MeshSet in which consecutive MeshLab built-ins run, as in MeshLab.

    The layer stack, the current layer, selections, pending matrices, normals, face flags, quality
    and colours stay exactly as MeshLab leaves them between built-ins. :meth:`load` and
    :meth:`to_document` are the boundary with our filters: they carry what a :class:`Cloud` can
    hold (vertex selection as the ``selected`` attribute, vertex quality as ``quality``, normals,
    colours, our attributes as custom per-vertex scalars, one layer per mesh in id order).
    A pending matrix is applied when leaving (our filters see the mesh where MeshLab shows it).
    Face selection and face quality do not cross the boundary: our filters rebuild or drop faces.
    """

    def __init__(self, meshset=None):
        import pymeshlab

        self.meshset = pymeshlab.MeshSet() if meshset is None else meshset
        self.layers: dict[int, _LayerInfo] = {}
        self.source = ""

    @classmethod
    def adopt(cls, meshset, viewpoint: np.ndarray | None = None) -> "MeshLabSession":
        """A session on an existing MeshSet, kept in place: its current mesh is the object layer
        (seen from ``viewpoint``, else from the viewpoint our filters left with it), the others are
        ``aux``; the viewpoint and metadata :func:`add_layer` recorded for a mesh come back with it."""
        session = cls(meshset)
        current = meshset.current_mesh_id() if meshset.mesh_number() else -1
        recorded = _RECORDED.get(meshset, {})
        for mesh_id in session.mesh_ids():
            mesh = meshset.mesh(mesh_id)
            dtypes = {key: np.dtype(dtype) for key, dtype in SCALAR_ATTRS.items() if _read_scalar(mesh, key) is not None}
            is_current = mesh_id == current
            seen, meta = recorded[mesh_id].now(mesh) if mesh_id in recorded else (None, {})
            seen = viewpoint if is_current and viewpoint is not None else seen
            session.layers[mesh_id] = _LayerInfo(_layer_name(mesh.label()) or "layer",
                                                 "object" if is_current else "aux",
                                                 seen, dict(meta), attr_dtypes=dtypes, lineage=mesh_id)
        return session

    def flow(self):
        """What the object layers carry, for the engine's contract check (see :class:`~symfilter.plugin.engine.Flow`)."""
        from symfilter.plugin.engine import Flow

        objects = [i for i in self.layers.values() if i.role == "object"]
        if not objects:
            return Flow.unknown()
        return Flow(frozenset.intersection(*(frozenset(i.meta) for i in objects)),
                    frozenset.intersection(*(frozenset(i.attr_dtypes) for i in objects)),
                    all(i.viewpoint is not None for i in objects))

    def mesh_ids(self) -> list[int]:
        ids, candidate = [], 0
        while len(ids) < self.meshset.mesh_number():
            if self.meshset.mesh_id_exists(candidate):
                ids.append(candidate)
            candidate += 1
        return ids

    def load(self, doc: Document) -> None:
        """Replace the MeshSet's contents with ``doc``'s layers (ids 0..n-1 in layer order)."""
        self.meshset.clear()
        _RECORDED.pop(self.meshset, None)
        self.layers = {}
        self.source = doc.source
        families: dict[str, int] = {}
        for cloud in doc.layers:
            add_layer(self.meshset, cloud)
            mesh_id = self.meshset.current_mesh_id()
            # layers of one name are one object's (the sample one of our filters completed, and the
            # layer it was sampled from): a deletion among them hands the object on within them
            self.layers[mesh_id] = _LayerInfo(
                cloud.name, cloud.role, cloud.viewpoint, dict(cloud.meta),
                {k: v.dtype for k, v in cloud.attrs.items() if k not in (SELECTION_ATTR, QUALITY_ATTR)}, cloud,
                lineage=families.setdefault(cloud.name, mesh_id))
        ids = self.mesh_ids()
        if ids:
            self.meshset.set_current_mesh(ids[min(max(doc.current, 0), len(ids) - 1)])

    def describe(self) -> str:
        return ", ".join(f"{i} {self.layers[i].name!r}" for i in self.mesh_ids()) or "none"

    def apply(self, step: MeshLabStep) -> None:
        import pymeshlab

        targets = [i for i in self.mesh_ids() if self.layers[i].role == "object"]
        # a built-in that goes over every layer itself, or names the meshes it works on (Hausdorff
        # Distance between meshes 0 and 1), runs once, as in MeshLab, on the first object layer, or
        # on the current layer when no object is left (a table with nothing on it turns all the same)
        once = (step.python_name in ALL_LAYER_FILTERS or bool(step.mesh_params)
                or any(step.kwargs.get(flag) is True for flag in ALL_LAYER_FLAGS))
        if once:
            targets = targets[:1] or ([self.meshset.current_mesh_id()] if self.meshset.mesh_number() else [])
        # where every layer is, to tell after each run whether a matrix moved it (vertices are read
        # again only for a layer whose count, matrix or bounding box changed)
        positions = {i: (self._fingerprint(i), self._vertices(i)) for i in self.mesh_ids()}
        for target in targets:
            if not self.meshset.mesh_id_exists(target):
                continue
            info = self.layers[target]
            where = f"{step.label} on layer {info.name!r}"
            for key in step.mesh_params:
                if not self.meshset.mesh_id_exists(step.kwargs[key]):
                    raise FilterError(f"{where}: {step.written_name(key)} names mesh {step.kwargs[key]}, which does not exist "
                                      f"(layers: {self.describe()})")
            self.meshset.set_current_mesh(target)
            order = self.mesh_ids()
            before = set(order)
            merged_origin = self._union() if step.python_name in MERGING_FILTERS else None
            try:
                with kept_cwd():
                    self.meshset.apply_filter(step.python_name, **step.kwargs)
            except (pymeshlab.PyMeshLabException, pymeshlab.MissingComponentException) as error:
                message = " ".join(str(error).split())
                raise FilterError(f"{where}: {message}") from None
            after = self.mesh_ids()
            motions = {}
            for moved_id in after:
                fingerprint = self._fingerprint(moved_id)
                known = positions.get(moved_id)
                if known is not None and known[0] == fingerprint:
                    continue
                vertices = self._vertices(moved_id)
                positions[moved_id] = (fingerprint, vertices)
                if known is not None and known[1].shape == vertices.shape:
                    motions[moved_id] = (known[1], vertices, affine_motion(known[1], vertices), is_flat(known[1]))
            # matrices read off layers that fix one (not flat)
            general = [motion for _, _, motion, flat in motions.values() if motion is not None and not flat]
            for moved_id, (was, now, motion, flat) in motions.items():
                # a matrix moved the layer (pending or frozen): what it carries moves with it. A flat
                # layer (or one of a few points) cannot tell a mirror across its plane from a turn by its
                # own vertices: the matrix of a layer that is not flat, moved by the same run, decides
                # when it fits this one too
                if motion is None or flat:
                    motion = next((other for other in general if maps(was, now, *other)), motion)
                if motion is None:
                    continue
                moved = self.layers[moved_id]
                viewpoint, meta = moved_layer(moved.viewpoint, moved.meta, *motion)
                self.layers[moved_id] = dataclasses.replace(moved, viewpoint=viewpoint, meta=meta)
            for new in (i for i in after if i not in before):
                # a layer a filter creates inherits what the filter ran on (viewpoint, attributes)
                self.layers[new] = dataclasses.replace(info, name=_layer_name(self.meshset.mesh(new).label()),
                                                       role="aux")
            if not after:
                raise FilterError(f"{where}: no layer is left")
            current = self.meshset.current_mesh_id()
            if current not in before:
                # a layer the filter made is current (a copy, a sample, a merge): it carries on as the object
                moved = self.layers[current]
                self.layers[current] = dataclasses.replace(
                    moved, name=info.name, role=info.role,
                    **({"origin": merged_origin, "attr_dtypes": {**moved.attr_dtypes, **self._union_dtypes()}}
                       if merged_origin is not None else {}))
                if target in after:
                    self.layers[target] = dataclasses.replace(
                        info, name=_layer_name(self.meshset.mesh(target).label()) or info.name, role="aux")
                if once:
                    # it went over every layer (a merge, a reconstruction of all visible layers): its result
                    # is the one object, the table in it; the layers it read stay as MeshLab keeps them
                    for other in after:
                        if other != current and self.layers[other].role in ("object", "support"):
                            self.layers[other] = dataclasses.replace(self.layers[other], role="aux")
            elif target not in after:
                # the object layer was deleted. With one object layer the chain is MeshLab's own: the layer
                # MeshLab makes current carries on. With several (after separate), each object's layers
                # are their own MeshSet: the one of its lineage that takes the deleted one's place, else
                # its first, carries on (Duplicate or Poisson-disk, then Delete Current Mesh, gives every
                # object back); another object's layer, or the table, stays what it is
                heir = current if len(targets) == 1 else _heir([i for i in order if self.layers[i].lineage == info.lineage],
                                                              target, after)
                if heir is not None and self.layers[heir].role != "support":  # the table is never the object
                    self.layers[heir] = dataclasses.replace(self.layers[heir], name=info.name, role=info.role)
            elif current != target:
                # MeshLab made another layer current: it carries on as the object
                moved = self.layers[current]
                self.layers[current] = dataclasses.replace(moved, name=info.name, role=info.role)
                self.layers[target] = dataclasses.replace(
                    info, name=_layer_name(self.meshset.mesh(target).label()) or info.name, role="aux")
            elif merged_origin is not None:
                self.layers[target] = dataclasses.replace(info, origin=merged_origin,
                                                          attr_dtypes={**info.attr_dtypes, **self._union_dtypes()})
            self.layers = {i: self.layers[i] for i in after}
            if self.meshset.current_mesh().vertex_number() == 0:
                raise FilterError(f"{where}: the layer is left empty")

    def _vertices(self, mesh_id: int) -> np.ndarray:
        return shown_vertices(self.meshset.mesh(mesh_id))

    def _union(self) -> Cloud:
        """Every layer as it is now, in one Cloud (where a merge's vertices take their attributes from)."""
        return Cloud.concat([self.cloud(i) for i in self.mesh_ids()])

    def _union_dtypes(self) -> dict[str, Any]:
        return {k: v for i in self.mesh_ids() for k, v in self.layers[i].attr_dtypes.items()}

    def _fingerprint(self, mesh_id: int) -> tuple:
        """What changes, cheaply read, when a filter moves or changes a mesh's vertices: their count,
        its pending matrix and its bounding box (MeshLab updates the box after every filter)."""
        mesh = self.meshset.mesh(mesh_id)
        box = mesh.bounding_box()
        return (mesh.vertex_number(), np.asarray(mesh.transform_matrix()).tobytes(),
                np.asarray(box.min()).tobytes(), np.asarray(box.max()).tobytes())

    def layer_summary(self) -> list[dict[str, Any]]:
        summary = []
        for mesh_id in self.mesh_ids():
            mesh, info = self.meshset.mesh(mesh_id), self.layers[mesh_id]
            summary.append({"name": info.name, "role": info.role, "points": mesh.vertex_number(),
                            "faces": mesh.face_number()})
        return summary

    def to_document(self) -> Document:
        """The layers as Clouds, in MeshSet id order; the MeshSet itself is left unchanged."""
        ids = self.mesh_ids()
        layers = [self.cloud(i) for i in ids]
        current = ids.index(self.meshset.current_mesh_id()) if ids else 0
        return Document(layers, current=current, source=self.source)

    def cloud(self, mesh_id: int) -> Cloud:
        """Mesh ``mesh_id`` as one of our layers (see the class notes for what crosses)."""
        info = self.layers[mesh_id]
        origin = info.origin
        cloud = cloud_from_mesh(self.meshset.mesh(mesh_id), name=info.name, role=info.role,
                                viewpoint=info.viewpoint, meta=info.meta,
                                had_quality=origin is not None and QUALITY_ATTR in origin.attrs)
        if cloud.colors is None and origin is not None and origin.colors is not None and len(cloud) == len(origin):
            cloud = cloud.replace(colors=origin.colors)
        attrs = dict(cloud.attrs)
        nearest = None
        for key, dtype in info.attr_dtypes.items():
            scalar = _read_scalar(self.meshset.mesh(mesh_id), key)
            if scalar is not None and len(scalar) == len(cloud):
                attrs[key] = scalar.astype(dtype)
            elif origin is not None and key in origin.attrs and len(origin) and len(cloud):
                if nearest is None:  # vertices changed: each takes the attribute of its nearest origin vertex
                    nearest = cKDTree(origin.points).query(cloud.points)[1]
                attrs[key] = origin.attrs[key][nearest]
        return cloud.replace(attrs=attrs)


def current_after_delete(ids: list[int], deleted: int) -> int | None:
    """The mesh MeshLab makes current on deleting the current ``deleted`` from meshes ``ids`` (in id
    order, ``deleted`` among them): the one now at its place, else the first; None when none is left."""
    position = ids.index(deleted)
    left = [i for i in ids if i != deleted]
    if not left:
        return None
    return left[position] if position < len(left) else left[0]


def _heir(family: list[int], deleted: int, after: list[int]) -> int | None:
    """The layer of ``family`` (ids in MeshSet order, ``deleted`` among them) that MeshLab would make
    current on deleting ``deleted`` in a MeshSet of that family alone (those still in ``after``)."""
    return current_after_delete([i for i in family if i == deleted or i in after], deleted)


def _layer_name(label: str) -> str:
    """Our layer name for a MeshSet mesh label (a loaded file's label is its file name)."""
    from symfilter.plugin.io import KNOWN_EXTENSIONS

    stem, dot, extension = label.rpartition(".")
    return stem if dot and "." + extension.lower() in KNOWN_EXTENSIONS else label


def cloud_from_mesh(mesh, *, had_quality: bool = False, **fields: Any) -> Cloud:
    """A Cloud of a MeshSet mesh: pending matrix applied, vertex selection and quality as attributes.

    A ``pymeshlab.Mesh`` built from arrays always has an all-zero quality: that reads as no quality
    unless the layer had one (``had_quality``).
    """
    cloud = Cloud.from_meshlab(mesh, **fields)
    matrix = np.asarray(mesh.transform_matrix(), dtype=np.float64)
    if not np.array_equal(matrix, np.eye(4)):
        linear = matrix[:3, :3]
        normals = cloud.normals
        if normals is not None:
            normals = normals @ np.linalg.inv(linear)
            normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-300)
        cloud = cloud.replace(points=np.array(mesh.transformed_vertex_matrix(), dtype=np.float64), normals=normals)
    attrs = {}
    if mesh.selected_vertex_number():
        attrs[SELECTION_ATTR] = ATTRIBUTES[SELECTION_ATTR].array(mesh.vertex_selection_array())
    if mesh.has_vertex_scalar():
        quality = ATTRIBUTES[QUALITY_ATTR].array(mesh.vertex_scalar_array())
        if had_quality or quality.any():
            attrs[QUALITY_ATTR] = quality
    return cloud.with_attrs(**attrs) if attrs else cloud


def shown_vertices(mesh) -> np.ndarray:
    """(n, 3) vertices of a pymeshlab mesh where MeshLab shows them (its pending matrix applied)."""
    if np.array_equal(np.asarray(mesh.transform_matrix()), np.eye(4)):
        return np.array(mesh.vertex_matrix(), dtype=np.float64)
    return np.array(mesh.transformed_vertex_matrix(), dtype=np.float64)


#: vertices of a recorded mesh kept to tell later whether a matrix moved it (see :func:`_anchor`)
ANCHOR_VERTICES = 256


@dataclass(frozen=True)
class _Recorded:
    """What a MeshSet mesh cannot hold of the layer it was made from, and where some of its
    vertices were then: a built-in run on the MeshSet by hand may move it."""

    viewpoint: np.ndarray | None = None
    meta: dict[str, Any] = field(default_factory=dict)
    count: int = 0
    anchor: np.ndarray = field(default_factory=lambda: np.empty((0, 3)))

    def now(self, mesh) -> tuple[np.ndarray | None, dict[str, Any]]:
        """The viewpoint and metadata for ``mesh`` as it is now: moved with it when a matrix moved it."""
        if mesh.vertex_number() == self.count and len(self.anchor):
            motion = affine_motion(self.anchor, shown_vertices(mesh)[_anchor_ids(self.count)])
            if motion is not None:
                return moved_layer(self.viewpoint, self.meta, *motion)
        return self.viewpoint, dict(self.meta)


def _anchor_ids(count: int) -> np.ndarray:
    return np.arange(0, count, max(1, count // ANCHOR_VERTICES))


def _record(meshset, mesh_id: int, viewpoint: np.ndarray | None, meta: dict[str, Any]) -> None:
    mesh = meshset.mesh(mesh_id)
    count = mesh.vertex_number()
    _RECORDED.setdefault(meshset, {})[mesh_id] = _Recorded(
        None if viewpoint is None else np.asarray(viewpoint, dtype=np.float64), dict(meta), count,
        shown_vertices(mesh)[_anchor_ids(count)])


#: what a MeshSet mesh cannot hold of the layer :func:`add_layer` made it from (its viewpoint and
#: metadata), per MeshSet and mesh id, so the next of our filters on that mesh finds them
_RECORDED: "weakref.WeakKeyDictionary[Any, dict[int, _Recorded]]" = weakref.WeakKeyDictionary()


def recorded_viewpoint(meshset, mesh_id: int) -> np.ndarray | None:
    """The viewpoint recorded for mesh ``mesh_id`` (:func:`add_layer`, :func:`record_viewpoint`), or None
    (moved with the mesh when a matrix moved it since)."""
    recorded = _RECORDED.get(meshset, {}).get(mesh_id)
    return None if recorded is None else recorded.now(meshset.mesh(mesh_id))[0]


def record_viewpoint(meshset, mesh_id: int, viewpoint: np.ndarray | None) -> None:
    """Remember the camera centre of mesh ``mesh_id`` (a loaded scan's, read from its file)."""
    recorded = _RECORDED.get(meshset, {}).get(mesh_id)
    _record(meshset, mesh_id, viewpoint, {} if recorded is None else recorded.now(meshset.mesh(mesh_id))[1])


def add_layer(meshset, cloud: Cloud) -> None:
    """Append ``cloud`` to ``meshset`` as a new current mesh: vertex quality and selection as
    MeshLab's own, every other attribute as a custom per-vertex scalar of the same name; its
    viewpoint and metadata are recorded beside the MeshSet (:meth:`MeshLabSession.adopt` reads them)."""
    quality = cloud.attrs.get(QUALITY_ATTR)
    mesh = cloud.to_meshlab(**({} if quality is None else {"v_scalar_array": ATTRIBUTES[QUALITY_ATTR].array(quality)}))
    meshset.add_mesh(mesh, safe_name(cloud.name))
    added = meshset.current_mesh()
    _record(meshset, meshset.current_mesh_id(), cloud.viewpoint, cloud.meta)
    # attributes must be added after add_mesh (adding them before makes saving segfault)
    for key, values in cloud.attrs.items():
        if key != QUALITY_ATTR:
            added.add_vertex_custom_scalar_attribute(values.astype(np.float64), key)
    if SELECTION_ATTR in cloud.attrs and cloud.attrs[SELECTION_ATTR].any():
        meshset.apply_filter("compute_selection_by_condition_per_vertex", condselect=f"{SELECTION_ATTR} > 0.5")


def _read_scalar(mesh, key: str) -> np.ndarray | None:
    try:
        return np.asarray(mesh.vertex_custom_scalar_attribute_array(key))
    except Exception:  # pymeshlab raises a generic error when the attribute is absent
        return None


@functools.lru_cache(maxsize=None)
def layer_effects() -> dict[str, dict[str, Any]]:
    """python name -> how the built-in changes the layer stack (``meshlab_layers.json``)."""
    text = resources.files("symfilter.plugin").joinpath("meshlab_layers.json").read_text()
    return json.loads(text)["filters"]


def _flag(step: MeshLabStep, name: str) -> bool:
    if name in step.kwargs:
        return bool(step.kwargs[name])
    param = builtin_signature(step.python_name).get(name)
    return param is not None and param.default == "True"


class LayerModel:
    """The MeshSet ids a chain will have, followed without running a filter (for ``check``).

    A chain starts on one loaded scan (id 0). After one of our filters, or a built-in whose
    layer count depends on the data, the ids are unknown and only negative ids are refused.
    """

    def __init__(self, ids: list[int] | None = None, current: int | None = None) -> None:
        self.ids: list[int] | None = [0] if ids is None else list(ids)
        self.next_id = max(self.ids, default=-1) + 1
        self.current = current if current is not None else (self.ids[0] if self.ids else 0)

    @classmethod
    def of_meshset(cls, meshset) -> "LayerModel":
        """The model of a chain run on ``meshset`` as it is: its mesh ids and current mesh (MeshLab
        numbers new meshes after the highest id it ever gave; the ids left are the best guess)."""
        session = MeshLabSession(meshset)
        ids = session.mesh_ids()
        return cls(ids, meshset.current_mesh_id() if ids else None)

    def describe(self) -> str:
        return ", ".join(map(str, self.ids)) if self.ids else "none"

    def check(self, step: MeshLabStep) -> None:
        """Raise ParamError if ``step`` names a mesh id that will not exist; then apply its effect."""
        if self.ids is not None:
            for key in step.mesh_params:
                if step.kwargs[key] not in self.ids:
                    raise ParamError(f"parameter {step.written_name(key)!r} names mesh {step.kwargs[key]}, but the "
                                     f"chain has mesh id(s) {self.describe()} here")
        effect = layer_effects().get(step.python_name)
        if effect is None or self.ids is None:
            return
        if effect.get("deletes") == "current":
            current = current_after_delete(self.ids, self.current)
            if current is None:
                raise ParamError("deletes the only layer, and MeshLab then has no current mesh")
            self.ids.remove(self.current)
            self.current = current
            return
        adds = effect.get("adds", 0)
        if adds == "unknown":
            self.ids = None
            return
        adds += sum(count for flag, count in effect.get("extra_if", {}).items() if _flag(step, flag))
        new = list(range(self.next_id, self.next_id + adds))
        self.ids += new
        self.next_id += adds
        if new and effect.get("current") in ("new", "first"):
            self.current = new[-1] if effect["current"] == "new" else new[0]
        deletes = effect.get("deletes", "")
        if deletes.startswith("others_if:") and _flag(step, deletes.split(":", 1)[1]):
            self.ids = [self.current]

    def forget(self) -> None:
        """One of our filters ran: its outputs are reloaded as ids 0..n-1, n known only at run time."""
        self.ids = None
