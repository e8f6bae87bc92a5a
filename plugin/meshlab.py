# SPDX-License-Identifier: BSD-3-Clause
"""The pymeshlab bridge: MeshLab built-in filters by GUI name, strict .mlx parameter parsing,
and Cloud <-> MeshSet conversion. The one place pymeshlab's naming rules live."""

from __future__ import annotations

import functools
import json
import os
import re
from dataclasses import dataclass, field
from importlib import resources
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from symfilter.plugin.cloud import Cloud, Document
from symfilter.plugin.io import kept_cwd, safe_name
from symfilter.plugin.params import ParamError, parse_float, parse_int
from symfilter.plugin.script import FilterError

#: attributes we mirror into MeshLab custom per-vertex scalars
SCALAR_ATTRS = ("object", "synthesized", "plane", "edge")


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


@functools.lru_cache(maxsize=None)
def builtin_signature(python_name: str) -> dict[str, BuiltinParam]:
    """pymeshlab's own parameter list of a filter: names, types, defaults and bounds.

    Read from ``pymeshlab.print_filter_parameter_list``, which needs no mesh (reading
    ``MeshSet.filter_parameter_values`` off a bare cube fails for filters that need per-face
    quality and the like).
    """
    import pymeshlab

    params = {}
    for line in _printed(pymeshlab.print_filter_parameter_list, python_name).splitlines():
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
    if param.bounds is not None and not param.bounds[0] <= value <= param.bounds[1]:
        raise ParamError(f"must be in [{param.bounds[0]:g}, {param.bounds[1]:g}]: {value:g}")
    return value


@dataclass(frozen=True, eq=False)
class MeshLabStep:
    """A MeshLab built-in filter from an .mlx, validated against the installed pymeshlab."""

    label: str  # the GUI name as written in the .mlx
    python_name: str
    params: tuple[dict[str, str], ...] = ()  # the <Param> attributes as read, for lossless writing
    kwargs: dict[str, Any] = field(default_factory=dict)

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
        kwargs = {}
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
        return cls(label, python_name, tuple(dict(p) for p in params), kwargs)

    def mlx_params(self) -> list[dict[str, str]]:
        return [dict(p) for p in self.params]

    def run(self, doc: Document) -> tuple[Document, dict[str, Any]]:
        import pymeshlab

        layers = []
        for layer in doc.layers:
            if layer.role != "object":
                layers.append(layer)
                continue
            meshset = to_meshset([layer])
            try:
                with kept_cwd():
                    meshset.apply_filter(self.python_name, **self.kwargs)
            except pymeshlab.PyMeshLabException as error:
                message = " ".join(str(error).split())
                raise FilterError(f"{self.label} on layer {layer.name!r}: {message}") from None
            layers.extend(from_meshset(meshset, layer))
        doc = Document(layers, current=max(0, len(layers) - 1), source=doc.source)
        return doc, {"params": {p.get("name", ""): {k: v for k, v in p.items() if k not in ("name", "description", "tooltip")}
                                for p in self.params}, "explain": [], "python_name": self.python_name}


def to_meshset(layers: list[Cloud]):
    """A ``pymeshlab.MeshSet`` holding ``layers`` (attributes as custom per-vertex scalars)."""
    import pymeshlab

    meshset = pymeshlab.MeshSet()
    for cloud in layers:
        add_layer(meshset, cloud)
    return meshset


def add_layer(meshset, cloud: Cloud) -> None:
    """Append ``cloud`` to ``meshset`` as a new current mesh, attributes as custom scalars."""
    meshset.add_mesh(cloud.to_meshlab(), safe_name(cloud.name))
    mesh = meshset.current_mesh()
    # attributes must be added after add_mesh (adding them before makes saving segfault)
    for key in SCALAR_ATTRS:
        if key in cloud.attrs:
            mesh.add_vertex_custom_scalar_attribute(cloud.attrs[key].astype(np.float64), key)


def _read_scalar(mesh, key: str) -> np.ndarray | None:
    try:
        return np.asarray(mesh.vertex_custom_scalar_attribute_array(key))
    except Exception:  # pymeshlab raises a generic error when the attribute is absent
        return None


def from_meshset(meshset, source: Cloud) -> list[Cloud]:
    """Layers after a built-in ran on a MeshSet made from ``source``: the current mesh replaces
    ``source``; other meshes are kept as hidden ``aux`` layers (as MeshLab keeps them)."""
    current = meshset.current_mesh_id()
    out: list[Cloud] = []
    ids, candidate = [], 0
    while len(ids) < meshset.mesh_number():
        if meshset.mesh_id_exists(candidate):
            ids.append(candidate)
        candidate += 1
    for mesh_id in ids:
        mesh = meshset.mesh(mesh_id)
        label = mesh.label() or source.name
        cloud = Cloud.from_meshlab(mesh, name=source.name if mesh_id == current else label,
                                   role=source.role if mesh_id == current else "aux",
                                   viewpoint=source.viewpoint, meta=source.meta)
        if mesh_id == current and cloud.colors is None and source.colors is not None and len(cloud) == len(source):
            cloud = cloud.replace(colors=source.colors)
        attrs = {}
        for key, values in source.attrs.items():
            scalar = _read_scalar(mesh, key) if key in SCALAR_ATTRS else None
            if scalar is not None and len(scalar) == len(cloud):
                attrs[key] = scalar.astype(values.dtype)
            elif len(values) == len(cloud) and mesh_id == 0:
                attrs[key] = values
            elif len(source) and len(cloud):
                # vertex count changed: each new vertex takes the attribute of its nearest source point
                nearest = cKDTree(source.points).query(cloud.points)[1]
                attrs[key] = values[nearest]
        out.append(cloud.replace(attrs=attrs))
    return sorted(out, key=lambda c: c.role != source.role)  # the current layer first
