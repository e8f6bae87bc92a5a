# SPDX-License-Identifier: BSD-3-Clause
"""Reading scans (PLY, PCD, XYZ, PTS, OBJ, OFF, STL, E57, RGB-D frames, ...) and writing PLY, atomically.

Readers are strict: a header that disagrees with its data (PLY element counts, PCD ``POINTS``,
``WIDTH * HEIGHT`` and data size, a binary STL's triangle count), a non-numeric text value
(``abc``, ``1_0``), or a coordinate beyond ``MAX_COORDINATE`` (1e9 model units) is refused with a
one-line :class:`ScanError`. pymeshlab loads run with the working directory restored (its
loaders change it on a failed load).
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import stat
import tempfile
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from symfilter.plugin.cloud import Cloud, typed_attrs

OPEN3D_EXTENSIONS = {".pcd", ".xyz", ".xyzn", ".xyzrgb", ".pts"}
MESHLAB_EXTENSIONS = {".obj", ".off", ".stl", ".e57", ".asc", ".ptx"}
KNOWN_EXTENSIONS = {".ply"} | OPEN3D_EXTENSIONS | MESHLAB_EXTENSIONS

DEFAULT_MAX_FILE_MB = 2048.0
DEFAULT_MAX_POINTS = 50_000_000
#: largest absolute coordinate accepted, in model units: beyond it float64 lengths lose the
#: precision the filters need (1e9 m with 1e-6 relative spacing is already 1 km)
MAX_COORDINATE = 1e9

_VIEWPOINT_COMMENT = "symfilter viewpoint"

#: an RGB-D frame is ``NAME-depth.png`` (16-bit depth) with ``CAMERA_PARAMS`` beside it and, optionally,
#: ``NAME-color.png``
DEPTH_SUFFIX, COLOR_SUFFIX, CAMERA_PARAMS = "-depth.png", "-color.png", "camera_params.json"
#: depth units per metre when camera_params.json names none: RealSense and Kinect PNGs hold millimetres
DEFAULT_DEPTH_SCALE = 1000.0


class ScanError(ValueError):
    """A scan that cannot be used; the message is one line naming the problem."""


# --------------------------------------------------------------------------------------------
# reading
# --------------------------------------------------------------------------------------------
def load_scan(path: str | os.PathLike, *, max_file_mb: float = DEFAULT_MAX_FILE_MB,
              max_points: int = DEFAULT_MAX_POINTS, camera: dict[str, float] | None = None) -> Cloud:
    """Read one scan into a Cloud; non-finite points are dropped (organized PCD), empty loads refused.

    ``camera`` (``fx fy cx cy`` in pixels and/or ``depth_scale``, as ``symfilter run --intrinsics
    --depth-scale`` give them) overrides ``camera_params.json``; with ``fx fy cx cy`` every PNG but
    ``NAME-color.png`` is a depth image (a TUM ``depth/`` folder has no JSON).

    Raises
    ------
    ScanError
        For a missing, empty, corrupt, oversized or point-less file (message is one line).
    """
    path = Path(path)
    suffix = path.suffix.lower()
    try:
        mode = path.stat().st_mode
    except OSError:
        raise ScanError("no such file") from None
    if not stat.S_ISREG(mode):
        raise ScanError(f"not a regular file ({file_kind(mode)})")
    if is_depth_frame(path, camera):
        suffix = DEPTH_SUFFIX
    elif path.name.lower().endswith(COLOR_SUFFIX):
        raise ScanError(f"a colour image: it is read with its {path.name[:-len(COLOR_SUFFIX)]}{DEPTH_SUFFIX}")
    elif suffix == ".png":
        raise ScanError("a PNG is read as a depth image only beside a camera_params.json or with "
                        "--intrinsics FX,FY,CX,CY")
    elif suffix not in KNOWN_EXTENSIONS:
        raise ScanError(f"unknown format {suffix!r}; known: {' '.join(sorted(KNOWN_EXTENSIONS))}")
    size = path.stat().st_size
    if size == 0:
        raise ScanError("empty file (0 bytes)")
    if size > max_file_mb * 2**20:
        raise ScanError(f"file is {size / 2**20:.0f} MB, over the {max_file_mb:g} MB limit (--max-file-mb)")
    try:
        if suffix == DEPTH_SUFFIX:
            cloud = read_rgbd(path, intrinsics=frame_intrinsics(path, camera),
                              depth_scale=(camera or {}).get("depth_scale"))
        elif suffix == ".ply":
            cloud = _read_ply(path)
        elif suffix == ".pcd":
            cloud = _read_pcd(path)
        elif suffix in OPEN3D_EXTENSIONS:
            cloud = _read_text(path)
        else:
            cloud = _read_meshlab(path)
    except ScanError as error:
        raise ScanError(one_line(str(error))) from None
    except Exception as error:  # corrupt files raise anything; report it on one line
        raise ScanError(f"cannot read {suffix[1:].upper()}: {one_line(str(error)) or type(error).__name__}") from None
    return _checked(cloud, max_points)


def is_scan_file(path: str | os.PathLike, camera: dict[str, float] | None = None) -> bool:
    """Whether ``load_scan`` reads ``path`` as a scan: a known extension, or the depth image of an
    RGB-D frame (its colour image is part of that frame, not a scan of its own)."""
    path = Path(path)
    return path.suffix.lower() in KNOWN_EXTENSIONS or is_depth_frame(path, camera)


#: the intrinsics ``symfilter run --intrinsics`` gives, in this order
INTRINSICS = ("fx", "fy", "cx", "cy")


def _gives_intrinsics(camera: dict[str, float] | None) -> bool:
    """Whether the command-line ``camera`` options hold all of ``fx fy cx cy``."""
    return bool(camera) and all(k in camera for k in INTRINSICS)


def is_depth_frame(path: Path, camera: dict[str, float] | None = None) -> bool:
    """``NAME-depth.png`` with a ``camera_params.json`` beside it; with intrinsics in ``camera``, any
    PNG but ``NAME-color.png``."""
    name = Path(path).name.lower()
    if _gives_intrinsics(camera):
        return name.endswith(".png") and not name.endswith(COLOR_SUFFIX)
    return name.endswith(DEPTH_SUFFIX) and (Path(path).parent / CAMERA_PARAMS).is_file()


def is_depth_png(path: str | os.PathLike) -> bool:
    """Whether a PNG's header says 16-bit greyscale, as depth images are (a TUM dataset's rgb/ beside
    its depth/ is 8-bit colour): bit depth and colour type of the IHDR chunk, bytes 24 and 25."""
    try:
        with open(path, "rb") as file:
            head = file.read(26)
    except OSError:
        return False
    return len(head) == 26 and head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR" and head[24:26] == b"\x10\x00"


def frame_intrinsics(depth_path: Path, camera: dict[str, float] | None = None) -> dict[str, float]:
    """The intrinsics of a depth image: ``camera_params.json`` beside it, ``camera``'s values over them."""
    given = {k: float(v) for k, v in (camera or {}).items() if k in INTRINSICS}
    json_path = Path(depth_path).parent / CAMERA_PARAMS
    complete = _gives_intrinsics(camera)
    if complete and not json_path.is_file():
        return given
    return {**read_intrinsics(json_path, require=not complete), **given}


def read_intrinsics(path: str | os.PathLike, require: bool = True) -> dict[str, float]:
    """``fx fy cx cy`` (pixels), ``width height`` (or None) and ``depth_scale`` (depth units per metre)
    from a camera JSON: ``fx fy cx cy`` or RealSense-style ``x_offset y_offset``, ``img_width img_height``;
    without ``require``, a JSON lacking ``fx fy cx cy`` is no error (the command line gave them)."""
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, ValueError) as error:
        raise ScanError(f"cannot read {CAMERA_PARAMS}: {one_line(str(error))}") from None
    if not isinstance(data, dict):
        raise ScanError(f"{CAMERA_PARAMS} must hold a JSON object")
    aliases = {"cx": ("cx", "x_offset", "ppx"), "cy": ("cy", "y_offset", "ppy"), "fx": ("fx",), "fy": ("fy",),
               "width": ("width", "img_width"), "height": ("height", "img_height"),
               "depth_scale": ("depth_scale",)}
    found: dict[str, float] = {}
    for key, names in aliases.items():
        value = next((data[n] for n in names if n in data), None)
        if value is None:
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value) or value <= 0:
            raise ScanError(f"{CAMERA_PARAMS} {key} must be a positive number: {value!r}")
        found[key] = float(value)
    missing = [k for k in INTRINSICS if k not in found]
    if missing and require:
        raise ScanError(f"{CAMERA_PARAMS} lacks {' '.join(missing)}")
    found.setdefault("depth_scale", DEFAULT_DEPTH_SCALE)
    return found


def colour_sibling(depth_path: Path) -> Path | None:
    """``NAME-color.png`` beside ``NAME-depth.png``, when it exists."""
    if not depth_path.name.lower().endswith(DEPTH_SUFFIX):
        return None
    sibling = depth_path.with_name(depth_path.name[: -len(DEPTH_SUFFIX)] + COLOR_SUFFIX)
    return sibling if sibling.is_file() else None


def frame_files(depth_path: Path) -> list[Path]:
    """The files besides the depth image a frame is read from: its camera_params.json and colour image."""
    found = [Path(depth_path).parent / CAMERA_PARAMS, colour_sibling(Path(depth_path))]
    return [path for path in found if path is not None and path.is_file()]


#: the last chunk of every complete PNG file (IEND, its length and CRC)
_PNG_END = b"\x00\x00\x00\x00IEND\xaeB`\x82"


def _whole_png(path: Path, what: str) -> None:
    """Refuse a PNG cut short (open3d reads one as an all-zero image, without an error)."""
    with open(path, "rb") as stream:
        stream.seek(max(0, path.stat().st_size - 64))
        if _PNG_END not in stream.read():
            raise ScanError(f"{what} is truncated or corrupt: no PNG end chunk (IEND)")


def read_rgbd(depth_path: str | os.PathLike, *, intrinsics: dict[str, float] | None = None,
              depth_scale: float | None = None, color_path: str | os.PathLike | None = None) -> Cloud:
    """An organized cloud from a 16-bit depth PNG (+ an 8-bit colour PNG), camera at the origin.

    Axes are OpenCV's (x right, y down, z forward, metres when ``depth_scale`` is units per metre:
    1000 for millimetres, 5000 for TUM). ``intrinsics`` (``fx fy cx cy``) default to the
    ``camera_params.json`` beside the depth image, the colour to ``NAME-color.png`` when it exists.
    Holes (depth 0) are not points; attribute ``pixel`` (n,) int32 holds each point's row-major index
    ``row * width + column`` and ``meta["grid"] = [width, height]``, so the pixel grid can be rebuilt.
    """
    import open3d as o3d

    depth_path = Path(depth_path)
    if intrinsics is None:
        intrinsics = read_intrinsics(depth_path.parent / CAMERA_PARAMS)
    scale = float(depth_scale if depth_scale is not None else intrinsics.get("depth_scale", DEFAULT_DEPTH_SCALE))
    _whole_png(depth_path, "depth image")
    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        depth = np.asarray(o3d.io.read_image(str(depth_path)))
    if depth.ndim != 2 or depth.dtype != np.uint16:
        raise ScanError(f"depth image must be 16-bit single-channel, got {depth.dtype} of shape {depth.shape}")
    height, width = depth.shape
    expected = (intrinsics.get("width"), intrinsics.get("height"))
    if expected[0] is not None and (int(expected[0]), int(expected[1] or height)) != (width, height):
        raise ScanError(f"depth image is {width} x {height} but {CAMERA_PARAMS} says "
                        f"{int(expected[0])} x {int(expected[1] or height)}")
    is_pair = depth_path.name.lower().endswith(DEPTH_SUFFIX)
    name = depth_path.name[: -len(DEPTH_SUFFIX)] if is_pair else depth_path.stem
    if color_path is None:
        color_path = colour_sibling(depth_path)
    colors = None
    if color_path is not None:
        _whole_png(Path(color_path), f"colour image {Path(color_path).name}")
        with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
            color = np.asarray(o3d.io.read_image(str(color_path)))
        if color.shape[:2] != (height, width) or color.dtype != np.uint8 or color.ndim != 3:
            raise ScanError(f"colour image {Path(color_path).name} must be 8-bit RGB of {width} x {height}, "
                            f"got {color.dtype} of shape {color.shape}")
        colors = color.reshape(-1, color.shape[2])[:, :3]
    pixel = np.flatnonzero(depth.reshape(-1) > 0)
    row, column = np.divmod(pixel, width)
    z = depth.reshape(-1)[pixel] / scale
    points = np.c_[(column - intrinsics["cx"]) * z / intrinsics["fx"], (row - intrinsics["cy"]) * z / intrinsics["fy"], z]
    return Cloud(points, colors=None if colors is None else colors[pixel] / 255.0,
                 attrs={"pixel": pixel.astype(np.int32)}, name=safe_name(name), viewpoint=np.zeros(3),
                 meta={"grid": [width, height]})


def safe_name(text: str) -> str:
    """A file name or stem as valid UTF-8 text: bytes that are not UTF-8 (surrogate escapes in
    ``str`` paths) become ``\\xff`` escapes, so the name can be printed, written into XML and
    handed to pymeshlab."""
    return os.fsencode(text).decode("utf-8", "backslashreplace")


def one_line(text: str) -> str:
    """``text`` on one printable line: whitespace runs become one space, other control characters,
    stray bytes (surrogate escapes from file names) and the like are written as escapes."""
    return shown_path(" ".join(text.split()))


def shown_path(path: str | os.PathLike) -> str:
    """A file name as printed: control characters (a newline) and stray bytes as escapes, spaces kept."""
    text = os.fspath(path).encode("utf-8", "surrogateescape").decode("utf-8", "backslashreplace")
    return "".join(c if c.isprintable() else c.encode("unicode_escape").decode("ascii") for c in text)


def file_kind(mode: int) -> str:
    """What a non-regular file is, for messages: 'a FIFO', 'a folder', ..."""
    kinds = [(stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"),
             (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket")]
    return next((name for test, name in kinds if test(mode)), "not a plain file")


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
    largest = float(np.abs(cloud.points).max())
    if largest > MAX_COORDINATE:
        raise ScanError(f"a coordinate reaches {largest:.3g}, beyond the ±{MAX_COORDINATE:g} model units "
                        "symfilter accepts (rescale the scan)")
    if cloud.normals is not None and not np.isfinite(cloud.normals).all():
        cloud = cloud.replace(normals=None)
    return cloud


_NUMBER = re.compile(rb"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|[+-]?(?:nan|inf|infinity)", re.IGNORECASE)


def _first_non_number(tokens: list[bytes]) -> bytes | None:
    """The first token that is not a plain decimal number (Python's float also takes ``1_0``)."""
    return next((t for t in tokens if not _NUMBER.fullmatch(t)), None)


def _data_offset(path: Path, marker: bytes, limit: int = 1 << 16) -> int:
    """Byte offset just after the header line starting with ``marker`` (``end_header``, ``DATA``)."""
    with open(path, "rb") as stream:
        offset = 0
        for line in iter(lambda: stream.readline(limit), b""):
            offset += len(line)
            if line.strip().lower().startswith(marker):
                return offset
            if offset > limit:
                break
    raise ScanError(f"no {marker.decode()} line in the first {limit} bytes")


def _read_ply(path: Path) -> Cloud:
    from plyfile import PlyData

    with open(path, "rb") as stream:
        magic = stream.read(5)
        if not (magic[:4] == b"ply\n" or magic == b"ply\r\n"):
            raise ScanError("not a PLY file (no 'ply' magic line)")
        stream.seek(0)
        offset = _data_offset(path, b"end_header")
        text = any(line.strip().startswith(b"format ascii") for line in stream.read(offset).split(b"\n"))
        if text:  # plyfile closes a text stream it reads; it reads the file from its name instead
            rows = stream.read().split(b"\n")
        else:
            stream.seek(0)
            ply = PlyData.read(stream, mmap="c")  # mapped: 300x faster than its row-by-row stream reader
            trailing = len(stream.read())
    if text:
        ply = PlyData.read(str(path))
    declared = sum(element.count for element in ply.elements)
    counts = " + ".join(f"{element.count} {element.name}" for element in ply.elements) or "none"
    if text:
        rows = [row for row in rows if row.strip()]
        if len(rows) != declared:
            raise ScanError(f"PLY header declares {declared} rows ({counts}) but the data has {len(rows)}")
        bad = _first_non_number(b" ".join(rows).split())
        if bad is not None:
            raise ScanError(f"PLY data holds a non-numeric value {bad.decode('ascii', 'backslashreplace')!r}")
    elif trailing:
        raise ScanError(f"PLY has {trailing} bytes after the {declared} rows its header declares ({counts})")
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
    # copies: nothing keeps the map
    attrs = typed_attrs({k: np.array(vertex[k]) for k in vertex.dtype.names if k not in standard})
    faces = None
    if "face" in ply and ply["face"].count:
        lists = ply["face"].data[ply["face"].data.dtype.names[0]]
        if not all(len(f) == 3 for f in lists):
            raise ScanError("PLY faces must be triangles")
        faces = np.stack(lists).astype(np.int64)
        if faces.min() < 0 or faces.max() >= len(points):
            raise ScanError(f"PLY faces index vertices that do not exist (0..{len(points) - 1})")
    viewpoint = _viewpoint_from_comments(ply.comments + list(getattr(ply, "obj_info", [])))
    return Cloud(points, normals=normals, colors=colors, faces=faces, attrs=attrs, name=safe_name(path.stem),
                 viewpoint=viewpoint)


def _finite_viewpoint(position: np.ndarray) -> np.ndarray:
    if not np.all(np.isfinite(position)):
        raise ScanError(f"viewpoint is not a finite point: {' '.join(repr(float(v)) for v in position)}")
    return position


def _viewpoint_from_comments(comments: list[str]) -> np.ndarray | None:
    for comment in comments:
        if comment.startswith(_VIEWPOINT_COMMENT):
            values = comment[len(_VIEWPOINT_COMMENT):].split()
            if len(values) == 3 and _first_non_number([v.encode() for v in values]) is None:
                return _finite_viewpoint(np.array([float(v) for v in values]))
            raise ScanError(f"malformed '{_VIEWPOINT_COMMENT}' comment: {comment!r}")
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


def _pcd_int(header: dict[str, list[str]], key: str) -> int:
    words = header.get(key, [])
    if len(words) != 1 or not words[0].isascii() or not words[0].isdigit():
        raise ScanError(f"PCD {key} must be one non-negative integer: {' '.join(words)!r}")
    return int(words[0])


def _check_pcd(path: Path, header: dict[str, list[str]]) -> int:
    """Check a PCD header against itself and its data; return the declared point count."""
    fields = header["FIELDS"]
    sizes, counts = header.get("SIZE", []), header.get("COUNT", ["1"] * len(fields))
    if not {"x", "y", "z"} <= set(fields):
        raise ScanError(f"PCD FIELDS has no x y z: {' '.join(fields)!r}")
    if not len(sizes) == len(counts) == len(header.get("TYPE", [])) == len(fields):
        raise ScanError("PCD FIELDS, SIZE, TYPE and COUNT differ in length")
    if not all(w.isascii() and w.isdigit() for w in sizes + counts):
        raise ScanError("PCD SIZE and COUNT must be integers")
    declared = _pcd_int(header, "POINTS")
    width, height = _pcd_int(header, "WIDTH"), _pcd_int(header, "HEIGHT")
    if width * height != declared:
        raise ScanError(f"PCD WIDTH x HEIGHT = {width} x {height} = {width * height} but POINTS is {declared}")
    data = header["DATA"][0].lower() if header["DATA"] else ""
    offset = _data_offset(path, b"data")
    body = path.stat().st_size - offset
    if data == "ascii":
        with open(path, "rb") as stream:
            stream.seek(offset)
            rows = [row for row in stream.read().split(b"\n") if row.strip()]
        values = sum(int(c) for c in counts)
        if len(rows) != declared:
            raise ScanError(f"PCD declares {declared} points but the data has {len(rows)} rows")
        tokens = b" ".join(rows).split()
        if len(tokens) != declared * values:
            raise ScanError(f"PCD rows must hold {values} values each ({' '.join(fields)})")
        bad = _first_non_number(tokens)
        if bad is not None:
            raise ScanError(f"PCD data holds a non-numeric value {bad.decode('ascii', 'backslashreplace')!r}")
    elif data == "binary":
        expected = declared * sum(int(s) * int(c) for s, c in zip(sizes, counts))
        if body != expected:
            raise ScanError(f"PCD declares {declared} points ({expected} bytes of binary data) but the file "
                            f"holds {body} bytes of data")
    elif data == "binary_compressed":
        with open(path, "rb") as stream:
            stream.seek(offset)
            sizes_word = np.frombuffer(stream.read(8).ljust(8, b"\0"), "<u4")
        expected = declared * sum(int(s) * int(c) for s, c in zip(sizes, counts))
        if body < 8 or int(sizes_word[0]) > body - 8 or int(sizes_word[1]) != expected:
            raise ScanError(f"PCD declares {declared} points ({expected} bytes uncompressed) but its compressed "
                            f"block states {int(sizes_word[1])} bytes from {int(sizes_word[0])} of {max(body - 8, 0)}")
    else:
        raise ScanError(f"PCD DATA must be ascii, binary or binary_compressed: {data!r}")
    return declared


def _read_pcd(path: Path) -> Cloud:
    import open3d as o3d

    header = read_pcd_header(path)
    declared = _check_pcd(path, header)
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
    attrs = typed_attrs({key: (values[:, 0].astype(np.int32) if values.dtype.kind in "ui" else values[:, 0].astype(np.float32))
                         for key, values in fields.items() if values.ndim == 2 and values.shape[1] == 1})
    viewpoint = header.get("VIEWPOINT")
    # VIEWPOINT tx ty tz qw qx qy qz: the sensor's pose in the cloud's frame
    position = None
    if viewpoint:
        if len(viewpoint) != 7 or _first_non_number([v.encode() for v in viewpoint]) is not None:
            raise ScanError(f"PCD VIEWPOINT must be 7 numbers: {' '.join(viewpoint)!r}")
        position = _finite_viewpoint(np.array([float(v) for v in viewpoint[:3]]))
    return Cloud(points, normals=None if normals is None else normals.astype(np.float64), colors=colors,
                 attrs=attrs, name=safe_name(path.stem), viewpoint=position)


def _read_text(path: Path) -> Cloud:
    """XYZ (``x y z ...``), XYZN (``x y z nx ny nz``), XYZRGB (``x y z r g b``, 0..1) and Leica
    PTS (a count line, then ``x y z [intensity] [r g b]``, 0..255), read strictly by numpy."""
    suffix = path.suffix.lower()
    skip = 1 if suffix == ".pts" else 0
    if skip:
        with open(path, "rb") as stream:
            first = stream.readline(256).strip()
        if not first.isdigit():
            raise ScanError(f"PTS must start with a point count line, not {first[:40].decode('ascii', 'backslashreplace')!r}")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # "input contained no data": refused below
            table = np.loadtxt(path, dtype=np.float64, skiprows=skip, ndmin=2, encoding="latin-1")
    except ValueError as error:
        reason = str(error).split("; use `usecols`")[0]
        raise ScanError(f"{suffix[1:].upper()} rows must hold numbers only: {reason}") from None
    if table.size == 0 and not skip:
        raise ScanError("no points in file")
    width = table.shape[1]
    wanted = {".xyz": (3, 4, 6, 7, 9), ".xyzn": (6,), ".xyzrgb": (6,), ".pts": (3, 4, 6, 7)}[suffix]
    if len(table) and width not in wanted:
        raise ScanError(f"{suffix[1:].upper()} rows have {width} values; expected {' or '.join(map(str, wanted))}")
    if skip and int(first) != len(table):
        raise ScanError(f"PTS declares {int(first)} points but the file has {len(table)} rows")
    normals = colors = None
    if suffix == ".xyzn":
        normals = table[:, 3:6]
    elif suffix == ".xyzrgb":
        colors = table[:, 3:6]
    elif suffix == ".pts" and width in (6, 7):
        colors = table[:, width - 3:] / 255.0
    if colors is not None and not (np.isfinite(colors).all() and colors.min() >= 0 and colors.max() <= 1):
        raise ScanError(f"{suffix[1:].upper()} colours must be in {'0..255' if skip else '0..1'}")
    return Cloud(table[:, :3], normals=normals, colors=colors, name=safe_name(path.stem))


@contextlib.contextmanager
def kept_cwd():
    """Restore the working directory afterwards: MeshLab's loaders ``chdir`` into the file's
    folder and stay there when a load fails."""
    cwd = os.getcwd()
    try:
        yield
    finally:
        os.chdir(cwd)


def _check_stl(path: Path) -> None:
    """Refuse STLs that MeshLab's reader (vcg ``ImporterSTL``) would loop on or misread.

    vcg reads a file as binary when its size is 84 + 50 n for the n in its header; otherwise as
    ASCII, unless a byte above 127 shows it is a damaged binary. A binary file that declares more
    triangles than it holds of low bytes, or an ASCII file without a line break, never ends.
    """
    size = path.stat().st_size
    with open(path, "rb") as stream:
        head = stream.read(1084)
    if size >= 84:
        triangles = int.from_bytes(head[80:84], "little")
        if size == 84 + 50 * triangles:
            if triangles == 0:
                raise ScanError("binary STL with 0 triangles")
            return
    if head.lstrip()[:5].lower() == b"solid" and head.isascii():
        with open(path, "rb") as stream:
            text = stream.read()
        if not text.isascii():
            raise ScanError("ASCII STL holds non-ASCII bytes")
        if b"\n" not in text:
            raise ScanError("ASCII STL has no line break")
        return
    if size >= 84:
        raise ScanError(f"binary STL declares {triangles} triangles ({84 + 50 * triangles} bytes) "
                        f"but the file has {size} bytes")
    raise ScanError(f"not an STL file ({size} bytes: neither a binary header nor ASCII 'solid' lines)")


def _data_lines(path: Path) -> list[bytes]:
    with open(path, "rb") as stream:
        lines = (line.split(b"#", 1)[0].strip() for line in stream.read().split(b"\n"))
        return [line for line in lines if line]


def _check_off(path: Path) -> None:
    """The counts of an OFF header against its rows, and every value a number (vcg reads ``abc``
    as 0 and ignores rows beyond the counts)."""
    lines = _data_lines(path)
    magic = lines[0].split()[0] if lines else b""
    if not magic.endswith(b"OFF"):
        raise ScanError("not an OFF file (no OFF magic word)")
    words = lines[0].split()[1:] or (lines[1].split() if len(lines) > 1 else [])
    rows = lines[1:] if len(lines[0].split()) > 1 else lines[2:]
    if len(words) < 2 or not all(w.isdigit() for w in words[:3]):
        raise ScanError("OFF header must give vertex, face and edge counts")
    vertices, faces = int(words[0]), int(words[1])
    if len(rows) != vertices + faces:
        raise ScanError(f"OFF header declares {vertices} vertices and {faces} faces "
                        f"({vertices + faces} rows) but the file has {len(rows)}")
    bad = _first_non_number(b" ".join(rows).split())
    if bad is not None:
        raise ScanError(f"OFF data holds a non-numeric value {bad.decode('ascii', 'backslashreplace')!r}")


def _check_obj(path: Path) -> None:
    """Face indices of an OBJ against its vertex count (vcg drops such faces without a word)."""
    lines = _data_lines(path)
    vertices = sum(line.startswith(b"v ") or line.startswith(b"v\t") for line in lines)
    for line in lines:
        if line.startswith((b"f ", b"f\t")):
            for word in line.split()[1:]:
                index = word.split(b"/", 1)[0]
                if index.lstrip(b"-").isdigit() and not (1 <= abs(int(index)) <= vertices):
                    raise ScanError(f"OBJ face uses vertex {int(index)} but the file has {vertices} vertices")


@contextlib.contextmanager
def _meshlab_path(path: Path):
    """An absolute path pymeshlab can take: it wants UTF-8 text, so a name with other bytes is
    reached through a symbolic link with a plain name in a temporary folder."""
    name = os.fsdecode(path.resolve())
    if safe_name(name) == name:
        yield name
        return
    with tempfile.TemporaryDirectory(prefix="symfilter-") as folder:
        link = os.path.join(folder, "scan" + path.suffix.lower())
        os.symlink(os.fsencode(name), link)
        yield link


def _read_meshlab(path: Path) -> Cloud:
    import pymeshlab

    check = {".stl": _check_stl, ".off": _check_off, ".obj": _check_obj}.get(path.suffix.lower())
    if check is not None:
        check(path)
    meshset = pymeshlab.MeshSet()
    try:
        with kept_cwd(), _meshlab_path(path) as name:
            meshset.load_new_mesh(name)
    except pymeshlab.PyMeshLabException as error:
        # "Unable to open file: PATH Error encountered while loading file: NAME Error details: WHY"
        message = str(error)
        raise ScanError(f"cannot read {path.suffix[1:].upper()}: "
                        f"{message.split('Error details:', 1)[-1].strip() or message}") from None
    mesh = meshset.current_mesh()
    if mesh.vertex_number() == 0:
        raise ScanError("no points read (pymeshlab loaded 0 vertices)")
    return Cloud.from_meshlab(mesh, name=safe_name(path.stem))


# --------------------------------------------------------------------------------------------
# writing
# --------------------------------------------------------------------------------------------
def atomic_write(path: str | os.PathLike, data: bytes | str) -> None:
    """Write ``data`` to ``path`` via a temporary file in the same folder and a rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = data.encode() if isinstance(data, str) else data
    # the name's first 100 characters: a 250-character output name must still get a temporary
    handle, temporary = tempfile.mkstemp(prefix=f".{path.name[:100]}.", suffix=".tmp", dir=path.parent)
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
