# SPDX-License-Identifier: BSD-3-Clause
"""Cloud — one layer (point cloud or triangle mesh) — and Document, a stack of layers as in MeshLab."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

#: Roles a layer can have: ``object`` layers are processed by filters, ``support`` is the plane the
#: objects stand on, ``aux`` layers (corners, symmetry planes, sources) are for looking at.
ROLES = ("object", "support", "aux")


@dataclass(frozen=True)
class Attribute:
    """One of our per-vertex attributes: its dtype, the value of a point that lacks it, what it
    means, and how it crosses into a MeshLab MeshSet (``custom``: a custom per-vertex scalar of
    the same name; ``selection`` / ``quality``: MeshLab's own vertex selection / quality)."""

    name: str
    dtype: str
    default: int | float
    meaning: str
    meshlab: str = "custom"

    def array(self, values: Any) -> np.ndarray:
        return np.ascontiguousarray(values).astype(self.dtype, copy=False)


#: The one table of our per-vertex attributes: the readers cast to these dtypes, ``Cloud.concat``
#: fills with these defaults, the MeshSet bridge reads these back from MeshLab.
ATTRIBUTES: dict[str, Attribute] = {a.name: a for a in (
    Attribute("object", "int32", -1, "index of the object (separate) the point belongs to; -1 = support or unassigned"),
    Attribute("synthesized", "uint8", 0, "1 for a point a completion created, 0 for an observed one"),
    Attribute("plane", "int32", -1, "split-planes' plane id (meta['planes']); -1 = edge or no plane"),
    Attribute("edge", "uint8", 0, "1 for a point strip-edges marked as lying on an edge"),
    Attribute("mirror", "int32", -1, "index into meta['symmetry_planes'] of the plane that made the point; -1 = not mirrored"),
    Attribute("pixel", "int32", -1, "row-major index of the depth-image pixel the point came from (RGB-D frames)"),
    Attribute("selected", "uint8", 0, "MeshLab's vertex selection (1 = selected)", meshlab="selection"),
    Attribute("quality", "float64", 0.0, "MeshLab's per-vertex quality", meshlab="quality"),
)}


def typed_attrs(attrs: Mapping[str, Any]) -> dict[str, np.ndarray]:
    """``attrs`` with every attribute of :data:`ATTRIBUTES` in its dtype (others as they are)."""
    return {k: ATTRIBUTES[k].array(v) if k in ATTRIBUTES else v for k, v in attrs.items()}


def _as_points(array: Any, name: str, n: int | None = None) -> np.ndarray:
    array = np.ascontiguousarray(array, dtype=np.float64)
    if array.ndim != 2 or array.shape[1] != 3:
        raise ValueError(f"{name} must have shape (n, 3), got {array.shape}")
    if n is not None and len(array) != n:
        raise ValueError(f"{name} has {len(array)} rows for {n} points")
    return array


@dataclass(frozen=True, eq=False)
class Cloud:
    """One layer: points with optional per-vertex normals, colours, attributes and faces.

    Attributes
    ----------
    points : (n, 3) float
    normals : (n, 3) float or None
    colors : (n, 3) float in [0, 1] or None
    faces : (m, 3) int or None — a triangle mesh when present
    attrs : name -> (n,) array, e.g. ``object`` (int), ``synthesized`` (0/1), ``plane`` (int)
    name : layer name
    role : one of :data:`ROLES`
    viewpoint : (3,) float or None — the scanning camera's position, when known
    meta : JSON-ready facts filters leave for later filters and the report (planes, corners, ...)
    """

    points: np.ndarray
    normals: np.ndarray | None = None
    colors: np.ndarray | None = None
    faces: np.ndarray | None = None
    attrs: Mapping[str, np.ndarray] = field(default_factory=dict)
    name: str = "scan"
    role: str = "object"
    viewpoint: np.ndarray | None = None
    meta: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        points = _as_points(self.points, "points")
        n = len(points)
        set_ = lambda key, value: object.__setattr__(self, key, value)  # noqa: E731
        set_("points", points)
        if self.normals is not None:
            set_("normals", _as_points(self.normals, "normals", n))
        if self.colors is not None:
            set_("colors", _as_points(self.colors, "colors", n))
        if self.faces is not None:
            faces = np.ascontiguousarray(self.faces, dtype=np.int64).reshape(-1, 3)
            if len(faces) and (faces.min() < 0 or faces.max() >= n):
                raise ValueError("faces index points that do not exist")
            set_("faces", faces)
        attrs = {}
        for key, values in self.attrs.items():
            values = np.ascontiguousarray(values)
            if values.shape != (n,):
                raise ValueError(f"attribute {key!r} must have shape ({n},), got {values.shape}")
            attrs[key] = values
        set_("attrs", attrs)
        if self.role not in ROLES:
            raise ValueError(f"role must be one of {ROLES}: {self.role!r}")
        if self.viewpoint is not None:
            set_("viewpoint", np.asarray(self.viewpoint, dtype=np.float64).reshape(3))
        set_("meta", dict(self.meta))

    # --- basics ----------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.points)

    @property
    def is_mesh(self) -> bool:
        return self.faces is not None and len(self.faces) > 0

    @property
    def bbox_diagonal(self) -> float:
        if len(self.points) == 0:
            return 0.0
        return float(np.linalg.norm(self.points.max(axis=0) - self.points.min(axis=0)))

    def replace(self, **changes: Any) -> "Cloud":
        """A copy with some fields changed (the original is never modified)."""
        return dataclasses.replace(self, **changes)

    def with_attrs(self, **attrs: np.ndarray) -> "Cloud":
        return self.replace(attrs={**self.attrs, **attrs})

    def with_meta(self, **meta: Any) -> "Cloud":
        return self.replace(meta={**self.meta, **meta})

    def attr(self, name: str, default: float | int | None = None, dtype: Any = None) -> np.ndarray:
        """Attribute ``name`` as an (n,) array, ``default`` where the layer lacks it (by default the
        one of :data:`ATTRIBUTES`, else 0 as int32)."""
        if name in self.attrs:
            return self.attrs[name]
        known = ATTRIBUTES.get(name)
        default = default if default is not None else known.default if known else 0
        return np.full(len(self), default, dtype=dtype if dtype is not None else known.dtype if known else np.int32)

    def select(self, mask: np.ndarray) -> "Cloud":
        """Keep the points where ``mask`` (bool (n,) or int indices) selects; faces are dropped."""
        index = np.asarray(mask)
        pick = lambda a: None if a is None else a[index]  # noqa: E731
        return self.replace(points=self.points[index], normals=pick(self.normals),
                            colors=pick(self.colors), faces=None,
                            attrs={k: v[index] for k, v in self.attrs.items()})

    @staticmethod
    def concat(clouds: Sequence["Cloud"], **fields: Any) -> "Cloud":
        """Stack the points (and faces) of several clouds into one; attributes missing in some
        clouds get their default of :data:`ATTRIBUTES` (0 for others)."""
        clouds = list(clouds)
        if not clouds:
            return Cloud(np.empty((0, 3)), **fields)
        keys = sorted({k for c in clouds for k in c.attrs})

        def stack(get):
            parts = [get(c) for c in clouds]
            if all(p is None for p in parts):
                return None
            return np.concatenate([p if p is not None else np.zeros((len(c), 3))
                                   for p, c in zip(parts, clouds)])

        attrs = {}
        for key in keys:
            dtype = next(c.attrs[key].dtype for c in clouds if key in c.attrs)
            neutral = ATTRIBUTES[key].default if key in ATTRIBUTES else 0
            attrs[key] = np.concatenate([c.attr(key, neutral, dtype) for c in clouds])
        offsets = np.cumsum([0] + [len(c) for c in clouds])
        faces = [c.faces + o for c, o in zip(clouds, offsets) if c.faces is not None]
        first = clouds[0]
        defaults = dict(name=first.name, role=first.role, viewpoint=first.viewpoint, meta={})
        defaults.update(fields)
        return Cloud(np.concatenate([c.points for c in clouds]), normals=stack(lambda c: c.normals),
                     colors=stack(lambda c: c.colors),
                     faces=np.concatenate(faces) if faces else None, attrs=attrs, **defaults)

    # --- adapters at the edges -------------------------------------------------------------
    def to_open3d(self):
        """An ``open3d.geometry.PointCloud`` (or ``TriangleMesh`` when the layer has faces)."""
        import open3d as o3d

        if self.is_mesh:
            mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(self.points),
                                             o3d.utility.Vector3iVector(self.faces.astype(np.int32)))
            if self.normals is not None:
                mesh.vertex_normals = o3d.utility.Vector3dVector(self.normals)
            if self.colors is not None:
                mesh.vertex_colors = o3d.utility.Vector3dVector(self.colors)
            return mesh
        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(self.points))
        if self.normals is not None:
            pcd.normals = o3d.utility.Vector3dVector(self.normals)
        if self.colors is not None:
            pcd.colors = o3d.utility.Vector3dVector(self.colors)
        return pcd

    @classmethod
    def from_open3d(cls, geometry, **fields: Any) -> "Cloud":
        import open3d as o3d

        if isinstance(geometry, o3d.geometry.TriangleMesh):
            normals = np.asarray(geometry.vertex_normals) if geometry.has_vertex_normals() else None
            colors = np.asarray(geometry.vertex_colors) if geometry.has_vertex_colors() else None
            return cls(np.asarray(geometry.vertices), normals=normals, colors=colors,
                       faces=np.asarray(geometry.triangles), **fields)
        normals = np.asarray(geometry.normals) if geometry.has_normals() else None
        colors = np.asarray(geometry.colors) if geometry.has_colors() else None
        return cls(np.asarray(geometry.points), normals=normals, colors=colors, **fields)

    def to_meshlab(self, **extra: Any):
        """A ``pymeshlab.Mesh`` (``extra`` are further ``pymeshlab.Mesh`` arguments; attributes are
        added by :func:`symfilter.plugin.meshlab.add_layer`)."""
        import pymeshlab

        kwargs = {"vertex_matrix": self.points, **extra}
        if self.is_mesh:
            kwargs["face_matrix"] = self.faces.astype(np.int32)
        if self.normals is not None:
            kwargs["v_normals_matrix"] = self.normals
        if self.colors is not None:
            kwargs["v_color_matrix"] = np.hstack([np.clip(self.colors, 0, 1), np.ones((len(self), 1))])
        return pymeshlab.Mesh(**kwargs)

    @classmethod
    def from_meshlab(cls, mesh, **fields: Any) -> "Cloud":
        points = np.array(mesh.vertex_matrix(), dtype=np.float64)
        faces = np.array(mesh.face_matrix(), dtype=np.int64) if mesh.face_number() else None
        normals = np.array(mesh.vertex_normal_matrix(), dtype=np.float64)
        # pymeshlab always has normals; all-zero means "not computed"
        if not len(normals) or not np.any(normals):
            normals = None
        colors = None
        if mesh.has_vertex_color():
            rgba = np.array(mesh.vertex_color_matrix(), dtype=np.float64)
            # MeshLab's default vertex colour is opaque grey-white; keep colours only when they vary
            if len(rgba) and np.ptp(rgba[:, :3], axis=0).any():
                colors = rgba[:, :3]
        return cls(points, normals=normals, colors=colors, faces=faces, **fields)


@dataclass
class Document:
    """A run's stack of named layers, MeshLab style, with a current layer and the scan's source."""

    layers: list[Cloud]
    current: int = 0
    source: str = ""

    @property
    def viewpoint(self) -> np.ndarray | None:
        return next((c.viewpoint for c in self.layers if c.viewpoint is not None), None)

    def by_role(self, *roles: str) -> list[Cloud]:
        return [c for c in self.layers if c.role in roles]
