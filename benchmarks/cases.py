# SPDX-License-Identifier: BSD-3-Clause
"""The benchmark's cases, fixed in code: objects, their class and half, views, scans, ground truth.

Every case is one virtual Kinect v1 view (640x480, focal 525 px) of one mesh, clean or with the
Kinect axial noise (``noisy``: independent per pixel; ``correlated`` and ``stereo``, asked for: mostly
smooth over neighbouring pixels, as a Kinect's and a RealSense's noise are; ``stereo-edges``, asked for:
``stereo`` whose small depth steps ramp over a few pixels, as the RealSense frames' do), optionally standing on a
table. Everything a method or the evaluation sees is in the **camera frame** (camera at the origin,
OpenCV axes: x right, y down, z forward). Every random draw is seeded by ``crc32`` of a name: the
views by the object's name, the noise and the ground-truth samples by the case id.
"""

from __future__ import annotations

import json
import zlib
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from symfilter.measure.scanner import STEREO_EDGE_KEEP, STEREO_EDGE_SMEAR_PX

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
SHARED_MESHES = REPO.parent / "shared" / "data" / "meshes"
SAMPLE_MESHES = REPO / "samples" / "meshes"

CAMERA = dict(width=640, height=480, focal_px=525.0)
GT_POINTS = 16384
RESCALED_DIAGONAL = 0.30
VIEWS = 4
AZIMUTH_DEG = (0.0, 360.0)
ELEVATION_DEG = (15.0, 60.0)
DISTANCE_M = (0.6, 1.2)
TABLE_VIEWS = (1, 3)
CONDITIONS = {"clean": dict(noise="none"), "noisy": dict(noise="kinect"), "correlated": dict(noise="kinect-correlated"),
              "stereo": dict(noise="stereo-correlated"),
              "stereo-edges": dict(noise="stereo-correlated", edge_smear_px=STEREO_EDGE_SMEAR_PX,
                                   edge_keep=STEREO_EDGE_KEEP)}
#: Conditions that draw the noise (and ground-truth samples) of another, so that the two differ in one thing
SAME_NOISE_AS = {"stereo-edges": "stereo"}
#: What a run scans unless told (``--conditions``): ``correlated`` and ``stereo`` are the same Kinect
#: sigma, part of it smooth over the image as on real frames (measured on mOSD's Kinect frames and on the
#: RealSense frames, see measure.scanner.CORRELATION_PX and STEREO_CORRELATION_PX); ``stereo-edges`` also
#: ramps the small depth steps as the RealSense frames do (measure.scanner.STEREO_EDGE_SMEAR_PX, STEREO_EDGE_KEEP)
DEFAULT_CONDITIONS = ("clean", "noisy")
HALVES = ("reporting", "tuning")
CLASSES = ("box", "round", "other", "control")

#: class -> half -> objects. The tuning/reporting split: parameters are chosen on the tuning half
#: only, and only the reporting half is claimed. Never change it.
SPLIT: dict[str, dict[str, tuple[str, ...]]] = {
    "box": {"tuning": ("box", "062_dice", "073-a_lego_duplo"),
            "reporting": ("003_cracker_box", "026_sponge", "house")},
    "round": {"tuning": ("cylinder", "005_tomato_soup_can", "065-b_cups", "053_mini_soccer_ball", "013_apple",
                         "028_skillet_lid"),
              "reporting": ("024_bowl", "065-f_cups", "065-h_cups", "054_softball", "057_racquetball", "014_lemon",
                            "016_pear")},
    "other": {"tuning": ("pyramid", "006_mustard_bottle", "048_hammer", "033_spatula", "072-a_toy_airplane"),
              "reporting": ("025_mug", "airplane_0001", "chair_model", "038_padlock", "050_medium_clamp")},
    "control": {"tuning": ("011_banana", "037_scissors"),
                "reporting": ("035_power_drill", "022_windex_bottle")},
}

#: objects in arbitrary units, rescaled about their bbox centre to a 0.30 m bbox diagonal
RESCALED = frozenset({"box", "pyramid", "cylinder", "house", "airplane_0001", "chair_model"})
#: objects whose file is y-up: turned z-up by +90 degrees about x before anything else
Y_UP = frozenset({"chair_model"})
SAMPLE_OBJECTS = ("box", "pyramid", "cylinder", "house")
MESH_SUFFIXES = (".ply", ".off", ".obj")
#: bump when the preparation changes, so cached cases are rebuilt
CASE_FORMAT = 1


def seed_of(text: str) -> int:
    """The seed of a named random draw: ``crc32`` of the name, as a non-negative int."""
    return zlib.crc32(text.encode()) & 0x7FFFFFFF


@dataclass(frozen=True)
class Obj:
    name: str
    cls: str
    half: str
    path: str


@dataclass(frozen=True)
class Case:
    """One scan of one object; ``seed`` seeds its noise and its ground-truth samples."""

    id: str
    object: str
    cls: str
    half: str
    view: int
    azimuth: float
    elevation: float
    distance: float
    table: bool
    condition: str
    path: str
    seed: int

    def key(self) -> str:
        """What the prepared file must have been made from (checked before a cache is reused)."""
        return json.dumps({"format": CASE_FORMAT, "scan": CONDITIONS[self.condition], **asdict(self)}, sort_keys=True)


def split_of(name: str) -> tuple[str, str]:
    """(class, half) of an object of the split table; KeyError for any other name."""
    for cls, halves in SPLIT.items():
        for half, names in halves.items():
            if name in names:
                return cls, half
    raise KeyError(name)


def object_names(half: str = "both") -> list[str]:
    """The objects of ``half`` ("tuning", "reporting" or "both"), reporting half first, in table order."""
    halves = HALVES if half == "both" else (half,)
    return [name for h in halves for cls in CLASSES for name in SPLIT[cls][h]]


def mesh_path(name: str, shared: Path | None = SHARED_MESHES) -> Path | None:
    """Where the mesh of ``name`` is: the repository's samples, ``shared/`` or ``shared/dev/``."""
    folders = [SAMPLE_MESHES] if name in SAMPLE_OBJECTS else []
    if shared is not None:
        folders += [Path(shared), Path(shared) / "dev"]
    for folder in folders:
        for suffix in MESH_SUFFIXES:
            if (folder / f"{name}{suffix}").is_file():
                return folder / f"{name}{suffix}"
    return None


def find_objects(names: Sequence[str] | None = None, half: str = "both", shared: Path | None = SHARED_MESHES,
                 note: Callable[[str], None] = print) -> tuple[list[Obj], list[str]]:
    """The objects of ``half`` (optionally only ``names``) whose mesh exists, and the names skipped.

    Raises
    ------
    ValueError
        For a name that is not in the split table.
    """
    wanted = object_names(half)
    if names is not None:
        unknown = sorted(set(names) - set(object_names("both")))
        if unknown:
            raise ValueError(f"unknown objects {unknown}; known: {' '.join(object_names('both'))}")
        wanted = [n for n in wanted if n in set(names)]
    objects, skipped = [], []
    for name in wanted:
        path = mesh_path(name, shared)
        if path is None:
            skipped.append(name)
            continue
        objects.append(Obj(name, *split_of(name), str(path)))
    if skipped:
        note(f"note: no mesh for {len(skipped)} object(s), skipped: {' '.join(skipped)}")
    return objects, skipped


def views_of(name: str) -> np.ndarray:
    """The (4, 3) views (azimuth deg, elevation deg, distance m) of an object, drawn from its name."""
    rng = np.random.default_rng(seed_of(name))
    return np.column_stack([rng.uniform(*AZIMUTH_DEG, VIEWS), rng.uniform(*ELEVATION_DEG, VIEWS),
                            rng.uniform(*DISTANCE_M, VIEWS)])


def make_cases(objects: Sequence[Obj], views: Sequence[int] = tuple(range(VIEWS)),
               conditions: Sequence[str] = DEFAULT_CONDITIONS, twins: bool = False) -> list[Case]:
    """Every (object, view, condition), in that order. With ``twins``, every table view is scanned a
    second time from the same pose without its table (id ``OBJECT__vN-float__CONDITION``, the same seed:
    the same noise draw and ground-truth samples): the object-only form of the very same view, for a
    paired table-form comparison."""
    cases = []
    for obj in objects:
        drawn = views_of(obj.name)
        for view in views:
            azimuth, elevation, distance = (round(float(x), 6) for x in drawn[view])
            forms = [(f"v{view}", view in TABLE_VIEWS)]
            if twins and view in TABLE_VIEWS:
                forms.append((f"v{view}-float", False))
            for condition in conditions:
                # a twin shares its noise and samples, and stereo-edges stereo's (only the smear differs)
                seed = seed_of(f"{obj.name}__v{view}__{SAME_NOISE_AS.get(condition, condition)}")
                for name, table in forms:
                    cases.append(Case(f"{obj.name}__{name}__{condition}", obj.name, obj.cls, obj.half, view, azimuth,
                                      elevation, distance, table, condition, obj.path, seed))
    return cases


def load_object(name: str, path: str) -> tuple[np.ndarray, np.ndarray]:
    """World-frame mesh of an object, z up, in metres: (v, 3) float vertices, (f, 3) int faces."""
    from symfilter.plugin.io import load_scan

    cloud = load_scan(path)
    if cloud.faces is None or len(cloud.faces) == 0:
        raise ValueError(f"{path}: no faces")
    vertices = np.asarray(cloud.points, dtype=np.float64)
    if name in Y_UP:
        vertices = np.column_stack([vertices[:, 0], -vertices[:, 2], vertices[:, 1]])
    if name in RESCALED:
        low, high = vertices.min(axis=0), vertices.max(axis=0)
        centre = (low + high) / 2
        vertices = centre + (vertices - centre) * (RESCALED_DIAGONAL / np.linalg.norm(high - low))
    return vertices, np.asarray(cloud.faces, dtype=np.int64)


def table_plane(vertices: np.ndarray, extrinsic: np.ndarray) -> np.ndarray:
    """(4,) the scanner's table ``[a, b, c, d]`` (``n·x + d = 0``) in the camera frame, from the object's
    (k, 3) camera-frame ``vertices`` and the (4, 4) world-to-camera ``extrinsic``: the table lies at the
    object's lowest world z, its unit normal is the world's up (towards the camera, as ``separate`` has it)."""
    up = extrinsic[:3, 2] / np.linalg.norm(extrinsic[:3, 2])
    return np.r_[up, -float((vertices @ up).min())]


def to_camera(points: np.ndarray, extrinsic: np.ndarray) -> np.ndarray:
    """(n, 3) world points in the camera frame of a (4, 4) world-to-camera ``extrinsic``."""
    return points @ extrinsic[:3, :3].T + extrinsic[:3, 3]


def prepare_case(case: Case, cases_dir: str) -> dict:
    """Scan one case and sample its ground truth into ``cases_dir/<id>.npz`` (reused when current).

    The file holds, all in the camera frame: ``points`` (n, 3) scan, ``labels`` (n,) int32 (0
    object, -1 table), ``vertices`` (v, 3) and ``faces`` (f, 3) of the mesh, ``gt`` (16384, 3)
    surface samples, ``visible`` (16384,) bool (seen from the origin), plus ``extrinsic`` (4, 4)
    world-to-camera, ``intrinsic`` (3, 3) and ``key``.

    Returns
    -------
    dict
        ``file``, ``n_scan`` (all points), ``n_input`` (object points), ``cropped`` (the object
        touches the image border).
    """
    from symfilter.measure import sample_surface, scan_mesh, visible_mask

    out = Path(cases_dir) / f"{case.id}.npz"
    if out.is_file():
        try:
            with np.load(out) as data:
                if str(data["key"]) == case.key():
                    return _facts(out, data["labels"], data["pixels"])
        except (OSError, KeyError, ValueError):
            pass
    vertices, faces = load_object(case.object, case.path)
    scan = scan_mesh(vertices, faces, **CAMERA, azimuth_deg=case.azimuth, elevation_deg=case.elevation,
                     distance=case.distance, table=case.table, seed=case.seed, **CONDITIONS[case.condition])
    points = to_camera(scan.points, scan.extrinsic)
    vertices = to_camera(scan.vertices, scan.extrinsic)
    gt = sample_surface(vertices, faces, n=GT_POINTS, seed=case.seed)
    visible = visible_mask(gt, vertices, faces, np.zeros(3))
    tmp = out.with_name(out.stem + ".tmp.npz")
    np.savez(tmp, points=points, labels=scan.object.astype(np.int32), pixels=scan.pixels, vertices=vertices,
             faces=faces, gt=gt, visible=visible, extrinsic=scan.extrinsic, intrinsic=scan.intrinsic,
             key=np.array(case.key()))
    tmp.replace(out)
    return _facts(out, scan.object, scan.pixels)


def _facts(path: Path, labels: np.ndarray, pixels: np.ndarray) -> dict:
    on_object = np.asarray(labels) == 0
    u, v = np.asarray(pixels)[on_object].T
    cropped = bool(len(u) and (u.min() == 0 or v.min() == 0 or u.max() == CAMERA["width"] - 1
                               or v.max() == CAMERA["height"] - 1))
    return {"file": str(path), "n_scan": int(len(labels)), "n_input": int(on_object.sum()), "cropped": cropped}
