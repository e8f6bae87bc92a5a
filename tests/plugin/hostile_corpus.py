# SPDX-License-Identifier: BSD-3-Clause
"""A seeded corpus of hostile scan files: every format symfilter reads x the ways files go wrong.

``write_corpus(folder)`` writes the files and returns one :class:`Case` per file with its expected
outcome: ``ok`` with the number of points read, or a regular expression the one-line error must
match. Nothing is committed; the files are rebuilt from ``samples/`` in each test's tmp folder.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from symfilter.plugin.io import load_scan

SAMPLES = Path(__file__).resolve().parents[2] / "samples"
GOOD_POINTS = 1500


@dataclass(frozen=True)
class Case:
    name: str  # file name inside the corpus folder
    kind: str  # corruption kind (for the table)
    expect: str  # "ok" or a regex the error message must match
    points: int | None = None  # points read when ok

    @property
    def fmt(self) -> str:
        return self.name.split("-", 1)[0]


def _base(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(points (n, 3), normals (n, 3)) of a seeded subsample of the box scan, and box mesh faces' points."""
    scan = load_scan(SAMPLES / "scans" / "box.ply")
    pick = np.sort(np.random.default_rng(seed).choice(len(scan), GOOD_POINTS, replace=False))
    mesh = load_scan(SAMPLES / "meshes" / "box.ply")
    return scan.points[pick], scan.normals[pick], mesh.points[mesh.faces]


def _rows(points: np.ndarray) -> str:
    return "".join(" ".join(repr(float(v)) for v in row) + "\n" for row in points)


def _ply(points: np.ndarray, *, binary: bool, count: int | None = None, magic: str = "ply") -> bytes:
    fmt = "binary_little_endian" if binary else "ascii"
    header = (f"{magic}\nformat {fmt} 1.0\nelement vertex {len(points) if count is None else count}\n"
              "property float x\nproperty float y\nproperty float z\nend_header\n").encode()
    return header + (points.astype("<f4").tobytes() if binary else _rows(points).encode())


def _pcd(points: np.ndarray, *, binary: bool, count: int | None = None, width: int | None = None,
         body: bytes | None = None) -> bytes:
    n = len(points) if count is None else count
    header = ("# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
              f"WIDTH {n if width is None else width}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\n"
              f"DATA {'binary' if binary else 'ascii'}\n").encode()
    if body is None:
        body = points.astype("<f4").tobytes() if binary else _rows(points).encode()
    return header + body


def _off(points: np.ndarray, count: int | None = None) -> bytes:
    return f"OFF\n{len(points) if count is None else count} 0 0\n{_rows(points)}".encode()


def _obj(points: np.ndarray) -> bytes:
    return "".join(f"v {x!r} {y!r} {z!r}\n" for x, y, z in points.tolist()).encode()


def _stl_binary(triangles: np.ndarray, declared: int | None = None, keep: int | None = None) -> bytes:
    n = len(triangles) if declared is None else declared
    record = np.zeros(len(triangles), dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
    record["v"] = triangles
    data = record.tobytes()
    return b"\0" * 80 + struct.pack("<I", n) + (data if keep is None else data[:keep])


def _stl_ascii(triangles: np.ndarray, newline: str = "\n") -> bytes:
    lines = ["solid box"]
    for tri in triangles.tolist():
        lines += ["facet normal 0 0 0", " outer loop", *[f"  vertex {x!r} {y!r} {z!r}" for x, y, z in tri],
                  " endloop", "endfacet"]
    return (newline.join(lines + ["endsolid box"]) + newline).encode()


def write_corpus(folder: Path, seed: int = 0) -> list[Case]:
    """Write the hostile files into ``folder`` (created); return their cases in file-name order."""
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    points, normals, triangles = _base(seed)
    n = len(points)
    one = points[:1]
    plane = np.column_stack([rng.random((n, 2)), np.zeros(n)])
    huge = points.copy()
    huge[7] = [1e30, 0.0, 0.0]
    nan_all = np.full((20, 3), np.nan)
    some_nan = points.copy()
    some_nan[::100] = np.nan
    text_nonnum = _rows(points[:50]) + "1.0 abc 2.0\n" + _rows(points[50:100])
    text_underscore = _rows(points[:50]) + "1_0 0.5 0.5\n" + _rows(points[50:100])
    binary_junk = rng.integers(0, 256, 4096, dtype=np.uint8).tobytes()
    wrong_magic = b"\x89PNG\r\n\x1a\n" + binary_junk[:200]

    ok = "ok"
    ply_t, ply_b = _ply(points, binary=False), _ply(points, binary=True)
    cases: list[tuple[str, str, bytes, str, int | None]] = [
        # --- PLY ascii
        ("ply_ascii-good.ply", "good", ply_t, ok, n),
        ("ply_ascii-empty.ply", "empty", b"", r"empty file \(0 bytes\)", None),
        ("ply_ascii-truncated.ply", "truncated", ply_t[: len(ply_t) // 2], r"row 747: property 'y': early end-of-line", None),
        ("ply_ascii-count_small.ply", "header < data", _ply(points, binary=False, count=n // 2),
         r"header declares 750 rows \(750 vertex\) but the data has 1500", None),
        ("ply_ascii-count_large.ply", "header > data", _ply(points, binary=False, count=2 * n),
         r"row 1500: early end-of-file", None),
        ("ply_ascii-nan_all.ply", "NaN/inf", _ply(nan_all, binary=False), r"no finite points \(all 20", None),
        ("ply_ascii-nan_some.ply", "NaN/inf", _ply(some_nan, binary=False), ok, n - 15),
        ("ply_ascii-inf.ply", "NaN/inf", _ply(np.vstack([points, [[np.inf, 0, 0]]]), binary=False), ok, n),
        ("ply_ascii-huge.ply", "huge coordinates", _ply(huge, binary=False), r"coordinate reaches 1e\+30, beyond", None),
        ("ply_ascii-nonnumeric.ply", "non-numeric row", _ply(points[:101], binary=False)[:-len(_rows(points[:101]))]
         + text_nonnum.encode(), r"malformed input", None),
        ("ply_ascii-underscore.ply", "non-numeric row", _ply(points[:101], binary=False)[:-len(_rows(points[:101]))]
         + text_underscore.encode(), r"non-numeric value '1_0'", None),
        ("ply_ascii-one_point.ply", "one point", _ply(one, binary=False), ok, 1),
        ("ply_ascii-plane.ply", "one plane", _ply(plane, binary=False), ok, n),
        ("ply_ascii-magic.ply", "wrong magic", wrong_magic, r"not a PLY file", None),
        # --- PLY binary
        ("ply_binary-good.ply", "good", ply_b, ok, n),
        ("ply_binary-truncated.ply", "truncated", ply_b[:-100], r"early end-of-file", None),
        ("ply_binary-count_small.ply", "header < data", _ply(points, binary=True, count=n - 1),
         r"12 bytes after the 1499 rows its header declares", None),
        ("ply_binary-count_large.ply", "header > data", _ply(points, binary=True, count=n + 1), r"early end-of-file", None),
        ("ply_binary-nan_all.ply", "NaN/inf", _ply(nan_all, binary=True), r"no finite points", None),
        ("ply_binary-huge.ply", "huge coordinates", _ply(huge, binary=True), r"coordinate reaches 1e\+30", None),
        ("ply_binary-one_point.ply", "one point", _ply(one, binary=True), ok, 1),
        ("ply_binary-header_only.ply", "empty", _ply(points[:0], binary=True), r"no points in file", None),
        # --- PCD ascii
        ("pcd_ascii-good.pcd", "good", _pcd(points, binary=False), ok, n),
        ("pcd_ascii-empty.pcd", "empty", b"", r"empty file", None),
        ("pcd_ascii-points_large.pcd", "header > data", _pcd(points, binary=False, count=n + 500),
         r"PCD declares 2000 points but the data has 1500 rows", None),
        ("pcd_ascii-points_small.pcd", "header < data", _pcd(points, binary=False, count=n - 500),
         r"PCD declares 1000 points but the data has 1500 rows", None),
        ("pcd_ascii-width.pcd", "header/header", _pcd(points, binary=False, width=n - 1),
         r"WIDTH x HEIGHT = 1499 x 1 = 1499 but POINTS is 1500", None),
        ("pcd_ascii-nonnumeric.pcd", "non-numeric row", _pcd(points[:101], binary=False, body=text_nonnum.encode()),
         r"non-numeric value 'abc'", None),
        ("pcd_ascii-underscore.pcd", "non-numeric row", _pcd(points[:101], binary=False, body=text_underscore.encode()),
         r"non-numeric value '1_0'", None),
        ("pcd_ascii-huge.pcd", "huge coordinates", _pcd(huge, binary=False), r"coordinate reaches 1e\+30", None),
        ("pcd_ascii-nan_all.pcd", "NaN/inf", _pcd(nan_all, binary=False), r"no finite points", None),
        ("pcd_ascii-one_point.pcd", "one point", _pcd(one, binary=False), ok, 1),
        ("pcd_ascii-magic.pcd", "wrong magic", wrong_magic, r"not a PCD file", None),
        # --- PCD binary
        ("pcd_binary-good.pcd", "good", _pcd(points, binary=True), ok, n),
        ("pcd_binary-points_large.pcd", "header > data", _pcd(points, binary=True, count=n + 500),
         r"PCD declares 2000 points \(24000 bytes of binary data\) but the file holds 18000", None),
        ("pcd_binary-truncated.pcd", "truncated", _pcd(points, binary=True)[:-7],
         r"holds 17993 bytes of data", None),
        ("pcd_binary-trailing.pcd", "header < data", _pcd(points, binary=True) + b"\0" * 12, r"holds 18012 bytes", None),
        ("pcd_binary-huge.pcd", "huge coordinates", _pcd(np.vstack([points[:-1], [[0, 0, 3e38]]]), binary=True),
         r"coordinate reaches 3e\+38", None),
        ("pcd_binary-nan_some.pcd", "NaN/inf", _pcd(some_nan, binary=True), ok, n - 15),
        # --- XYZ
        ("xyz-good.xyz", "good", _rows(points).encode(), ok, n),
        ("xyz-empty.xyz", "empty", b"", r"empty file", None),
        ("xyz-blank.xyz", "empty", b"\n\n  \n", r"no points in file", None),
        ("xyz-nonnumeric.xyz", "non-numeric row", text_nonnum.encode(), r"could not convert string 'abc'", None),
        ("xyz-underscore.xyz", "non-numeric row", text_underscore.encode(), r"could not convert string '1_0'", None),
        ("xyz-ragged.xyz", "truncated", _rows(points[:10]).encode() + b"1.0 2.0\n", r"number of columns changed", None),
        ("xyz-huge.xyz", "huge coordinates", _rows(huge).encode(), r"coordinate reaches 1e\+30", None),
        ("xyz-nan_some.xyz", "NaN/inf", _rows(some_nan).encode(), ok, n - 15),
        ("xyz-one_point.xyz", "one point", _rows(one).encode(), ok, 1),
        ("xyz-plane.xyz", "one plane", _rows(plane).encode(), ok, n),
        ("xyz-binary.xyz", "wrong magic", binary_junk, r"XYZ rows must hold numbers only: could not convert string", None),
        ("xyzn-good.xyzn", "good", _rows(np.hstack([points, normals])).encode(), ok, n),
        ("pts-count.pts", "header/data", f"{n + 1}\n{_rows(points)}".encode(), r"PTS declares 1501 points but the file has 1500", None),
        # --- OBJ
        ("obj-good.obj", "good", _obj(points), ok, n),
        ("obj-empty.obj", "empty", b"", r"empty file", None),
        ("obj-corrupt.obj", "non-numeric row", b"v 1 2\nf 1 2 3 garbage\nxx\n", r"OBJ face uses vertex 2 but the file has 1 vertices", None),
        ("obj-short_vertex.obj", "truncated", b"v 1 2\nv 3 4 5\n", r"cannot read OBJ: Vertex statement with fewer than 3 coords", None),
        ("obj-truncated.obj", "truncated", _obj(points)[:-9], ok, n),
        ("obj-huge.obj", "huge coordinates", _obj(np.vstack([points, [[1e30, 0, 0]]])),
         r"coordinate reaches 1e\+30", None),
        ("obj-one_point.obj", "one point", _obj(one), ok, 1),
        ("obj-faces_missing.obj", "header/data", _obj(points[:3]) + b"f 1 2 9\n", r"OBJ face uses vertex 9 but the file has 3", None),
        ("obj-magic.obj", "wrong magic", wrong_magic, r"cannot read OBJ: No vertex found", None),
        # --- OFF
        ("off-good.off", "good", _off(points), ok, n),
        ("off-count_large.off", "header > data", _off(points, count=n + 10), r"declares 1510 vertices and 0 faces \(1510 rows\) but the file has 1500", None),
        ("off-count_small.off", "header < data", _off(points, count=n - 10), r"declares 1490 vertices .* file has 1500", None),
        ("off-nonnumeric.off", "non-numeric row", b"OFF\n3 0 0\n0 0 0\n1 abc 0\n0 1 0\n", r"non-numeric value 'abc'", None),
        ("off-huge.off", "huge coordinates", _off(huge), r"coordinate reaches 1e\+30", None),
        ("off-magic.off", "wrong magic", wrong_magic, r"not an OFF file", None),
        # --- STL
        ("stl_binary-good.stl", "good", _stl_binary(triangles), ok, 10),
        ("stl_binary-truncated.stl", "truncated", _stl_binary(triangles, declared=1000, keep=100),
         r"binary STL declares 1000 triangles \(50084 bytes\) but the file has 184 bytes", None),
        ("stl_binary-zero_data.stl", "header > data", b"\0" * 80 + struct.pack("<I", 1000) + b"\0" * 100,
         r"binary STL declares 1000 triangles", None),
        ("stl_binary-huge.stl", "huge coordinates", _stl_binary(triangles * np.float32(1e20)),
         r"coordinate reaches", None),
        ("stl_ascii-good.stl", "good", _stl_ascii(triangles), ok, 10),
        ("stl_ascii-no_newline.stl", "truncated", _stl_ascii(triangles, newline=" "), r"ASCII STL has no line break", None),
        ("stl_ascii-truncated.stl", "truncated", _stl_ascii(triangles)[:-200], r"cannot read STL: Premature end of file", None),
        ("stl-magic.stl", "wrong magic", wrong_magic, r"binary STL declares 164923694 triangles", None),
        ("stl-empty.stl", "empty", b"", r"empty file", None),
    ]
    out = []
    for name, kind, data, expect, count in cases:
        (folder / name).write_bytes(data)
        out.append(Case(name, kind, expect, count))
    return sorted(out, key=lambda c: c.name)
