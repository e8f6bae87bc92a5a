# SPDX-License-Identifier: BSD-3-Clause
"""Reading scans (PLY, PCD, XYZ, PTS, OBJ, OFF, STL, E57, ...) and writing PLY, atomically."""

from __future__ import annotations

import os
import re
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from symfilter.plugin.cloud import Cloud

OPEN3D_EXTENSIONS = {".pcd", ".xyz", ".xyzn", ".xyzrgb", ".pts"}
MESHLAB_EXTENSIONS = {".obj", ".off", ".stl", ".e57", ".asc", ".ptx"}
KNOWN_EXTENSIONS = {".ply"} | OPEN3D_EXTENSIONS | MESHLAB_EXTENSIONS

DEFAULT_MAX_FILE_MB = 2048.0
DEFAULT_MAX_POINTS = 50_000_000

_VIEWPOINT_COMMENT = "symfilter viewpoint"


class ScanError(ValueError):
    """A scan that cannot be used; the message is one line naming the problem."""


# --------------------------------------------------------------------------------------------
# reading
# --------------------------------------------------------------------------------------------
def load_scan(path: str | os.PathLike, *, max_file_mb: float = DEFAULT_MAX_FILE_MB,
              max_points: int = DEFAULT_MAX_POINTS) -> Cloud:
    """Read one scan into a Cloud; non-finite points are dropped (organized PCD), empty loads refused.

    Raises
    ------
    ScanError
        For a missing, empty, corrupt, oversized or point-less file (message is one line).
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if not path.is_file():
        raise ScanError("no such file")
    if suffix not in KNOWN_EXTENSIONS:
        raise ScanError(f"unknown format {suffix!r}; known: {' '.join(sorted(KNOWN_EXTENSIONS))}")
    size = path.stat().st_size
    if size == 0:
        raise ScanError("empty file (0 bytes)")
    if size > max_file_mb * 2**20:
        raise ScanError(f"file is {size / 2**20:.0f} MB, over the {max_file_mb:g} MB limit (--max-file-mb)")
    try:
        if suffix == ".ply":
            cloud = _read_ply(path)
        elif suffix == ".pcd":
            cloud = _read_pcd(path)
        elif suffix in OPEN3D_EXTENSIONS:
            cloud = _read_open3d(path)
        else:
            cloud = _read_meshlab(path)
    except ScanError:
        raise
    except Exception as error:  # corrupt files raise anything; report it on one line
        message = " ".join(str(error).split()) or type(error).__name__
        raise ScanError(f"cannot read {suffix[1:].upper()}: {message}") from None
    return _checked(cloud, max_points)


def _checked(cloud: Cloud, max_points: int) -> Cloud:
    total = len(cloud)
    if total == 0:
        raise ScanError("no points in file")
    finite = np.isfinite(cloud.points).all(axis=1)
    if not finite.any():
        raise ScanError(f"no finite points (all {total} are NaN or infinite)")
    if not finite.all():
        if cloud.is_mesh:
            raise ScanError(f"{int((~finite).sum())} mesh vertices are NaN or infinite")
        cloud = cloud.select(finite).with_meta(dropped_nonfinite=int((~finite).sum()))
    if len(cloud) > max_points:
        raise ScanError(f"{len(cloud)} points, over the {max_points} point limit (--max-points)")
    if cloud.normals is not None and not np.isfinite(cloud.normals).all():
        cloud = cloud.replace(normals=None)
    return cloud


def _read_ply(path: Path) -> Cloud:
    from plyfile import PlyData

    ply = PlyData.read(str(path))
    if "vertex" not in ply:
        raise ScanError("PLY has no vertex element")
    vertex = ply["vertex"].data
    names = set(vertex.dtype.names or ())
    if not {"x", "y", "z"} <= names:
        raise ScanError("PLY vertices have no x y z")
    column = lambda *keys: np.column_stack([vertex[k] for k in keys]).astype(np.float64)  # noqa: E731
    points = column("x", "y", "z")
    normals = column("nx", "ny", "nz") if {"nx", "ny", "nz"} <= names else None
    colors = None
    if {"red", "green", "blue"} <= names:
        colors = column("red", "green", "blue")
        if vertex["red"].dtype.kind == "u":
            colors = colors / float(np.iinfo(vertex["red"].dtype).max)
    standard = {"x", "y", "z", "nx", "ny", "nz", "red", "green", "blue", "alpha"}
    attrs = {k: np.asarray(vertex[k]) for k in vertex.dtype.names if k not in standard}
    for key in ("object", "synthesized", "plane", "edge"):
        if key in attrs:
            attrs[key] = attrs[key].astype(np.uint8 if key in ("synthesized", "edge") else np.int32)
    faces = None
    if "face" in ply and ply["face"].count:
        lists = ply["face"].data[ply["face"].data.dtype.names[0]]
        if not all(len(f) == 3 for f in lists):
            raise ScanError("PLY faces must be triangles")
        faces = np.stack(lists).astype(np.int64)
    viewpoint = _viewpoint_from_comments(ply.comments + list(getattr(ply, "obj_info", [])))
    return Cloud(points, normals=normals, colors=colors, faces=faces, attrs=attrs, name=path.stem,
                 viewpoint=viewpoint)


def _viewpoint_from_comments(comments: list[str]) -> np.ndarray | None:
    for comment in comments:
        if comment.startswith(_VIEWPOINT_COMMENT):
            values = comment[len(_VIEWPOINT_COMMENT):].split()
            if len(values) == 3:
                return np.array([float(v) for v in values])
    return None


def read_pcd_header(path: Path) -> dict[str, list[str]]:
    """The header fields of a PCD file (VERSION, FIELDS, ..., DATA) as lists of words."""
    header: dict[str, list[str]] = {}
    with open(path, "rb") as stream:
        for _ in range(64):
            line = stream.readline(4096).decode("ascii", errors="replace").strip()
            if not line or line.startswith("#"):
                continue
            key, *words = line.split()
            header[key.upper()] = words
            if key.upper() == "DATA":
                break
    if "DATA" not in header or "FIELDS" not in header:
        raise ScanError("not a PCD file (no FIELDS/DATA header)")
    return header


def _read_pcd(path: Path) -> Cloud:
    import open3d as o3d

    header = read_pcd_header(path)
    declared = int(header.get("POINTS", ["0"])[0])
    # the tensor reader keeps extra fields (mOSD's ground-truth ``label``) that the legacy one drops
    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        tensor = o3d.t.io.read_point_cloud(str(path), remove_nan_points=False, remove_infinite_points=False)
    fields = {key: tensor.point[key].numpy() for key in tensor.point}
    if "positions" not in fields or len(fields["positions"]) == 0:
        raise ScanError(f"cannot read PCD data ({header['DATA'][0]}, {declared} points declared)")
    points = fields.pop("positions").astype(np.float64)
    if len(points) != declared:
        raise ScanError(f"PCD declares {declared} points but {len(points)} were read")
    colors = fields.pop("colors", None)
    if colors is not None:
        colors = colors / 255.0 if colors.dtype.kind in "ui" else colors.astype(np.float64)
    normals = fields.pop("normals", None)
    attrs = {key: (values[:, 0].astype(np.int32) if values.dtype.kind in "ui" else values[:, 0].astype(np.float32))
             for key, values in fields.items() if values.ndim == 2 and values.shape[1] == 1}
    viewpoint = header.get("VIEWPOINT")
    # VIEWPOINT tx ty tz qw qx qy qz: the sensor's pose in the cloud's frame
    position = np.array([float(v) for v in viewpoint[:3]]) if viewpoint and len(viewpoint) == 7 else None
    return Cloud(points, normals=None if normals is None else normals.astype(np.float64), colors=colors,
                 attrs=attrs, name=path.stem, viewpoint=position)


def _open3d_read(path: Path):
    import open3d as o3d

    # open3d reports read failures as console warnings and an empty cloud; we raise instead
    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        return o3d.io.read_point_cloud(str(path), remove_nan_points=False, remove_infinite_points=False)


def _read_open3d(path: Path) -> Cloud:
    geometry = _open3d_read(path)
    if not geometry.has_points():
        raise ScanError(f"no points read (as {path.suffix[1:]} by open3d)")
    return Cloud.from_open3d(geometry, name=path.stem)


def _read_meshlab(path: Path) -> Cloud:
    import pymeshlab

    meshset = pymeshlab.MeshSet()
    meshset.load_new_mesh(str(path))
    mesh = meshset.current_mesh()
    if mesh.vertex_number() == 0:
        raise ScanError("no points read (pymeshlab loaded 0 vertices)")
    return Cloud.from_meshlab(mesh, name=path.stem)


# --------------------------------------------------------------------------------------------
# writing
# --------------------------------------------------------------------------------------------
def atomic_write(path: str | os.PathLike, data: bytes | str) -> None:
    """Write ``data`` to ``path`` via a temporary file in the same folder and a rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = data.encode() if isinstance(data, str) else data
    handle, temporary = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(handle, "wb") as stream:
            stream.write(payload)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(temporary, 0o666 & ~umask)  # mkstemp makes 0600; outputs are ordinary files
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


_PLY_TYPES = {"f8": "double", "f4": "float", "i4": "int", "u1": "uchar", "i1": "char", "u2": "ushort",
              "i2": "short", "u4": "uint"}


def ply_bytes(cloud: Cloud, *, float32: bool = False, attrs: dict[str, Any] | None = None) -> bytes:
    """The cloud as a binary little-endian PLY (deterministic bytes).

    Vertex properties: ``x y z`` (double, or float with ``float32``), ``nx ny nz`` when known,
    ``red green blue`` (uchar) when known, then every attribute (``object`` int, ``synthesized``
    uchar, ...). The viewpoint goes into a ``comment symfilter viewpoint x y z`` header line.
    """
    real = "<f4" if float32 else "<f8"
    columns: list[tuple[str, str, np.ndarray]] = [(k, real, cloud.points[:, i]) for i, k in enumerate("xyz")]
    if cloud.normals is not None:
        columns += [(k, "<f4", cloud.normals[:, i]) for i, k in enumerate(("nx", "ny", "nz"))]
    if cloud.colors is not None:
        rgb = np.clip(np.rint(cloud.colors * 255.0), 0, 255).astype(np.uint8)
        columns += [(k, "u1", rgb[:, i]) for i, k in enumerate(("red", "green", "blue"))]
    for key, values in sorted((attrs if attrs is not None else cloud.attrs).items()):
        if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", key):
            continue
        kind = values.dtype
        dtype = "u1" if kind in (np.bool_, np.uint8) else "<i4" if kind.kind in "iu" else "<f4"
        columns.append((key, dtype, values))
    vertex = np.empty(len(cloud), dtype=[(name, dtype) for name, dtype, _ in columns])
    for name, _, values in columns:
        vertex[name] = values
    lines = ["ply", "format binary_little_endian 1.0", "comment written by symfilter"]
    if cloud.viewpoint is not None:
        lines.append(f"comment {_VIEWPOINT_COMMENT} " + " ".join(repr(float(v)) for v in cloud.viewpoint))
    lines.append(f"element vertex {len(cloud)}")
    lines += [f"property {_PLY_TYPES[np.dtype(d).str[1:]]} {n}" for n, d, _ in columns]
    faces = b""
    if cloud.is_mesh:
        lines += [f"element face {len(cloud.faces)}", "property list uchar int vertex_indices"]
        face = np.empty(len(cloud.faces), dtype=[("n", "u1"), ("v", "<i4", (3,))])
        face["n"], face["v"] = 3, cloud.faces
        faces = face.tobytes()
    lines.append("end_header")
    return ("\n".join(lines) + "\n").encode("ascii") + vertex.tobytes() + faces


def save_ply(cloud: Cloud, path: str | os.PathLike, *, float32: bool = False) -> None:
    """Write ``cloud`` as binary PLY to ``path``, atomically (see :func:`ply_bytes`)."""
    atomic_write(path, ply_bytes(cloud, float32=float32))
