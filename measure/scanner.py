# SPDX-License-Identifier: BSD-3-Clause
"""A virtual single-view depth camera: ray-cast triangle meshes into a 2.5D scan.

Conventions
-----------
* World: right-handed, **z up**; objects stand on the plane ``z = min z`` of their vertices.
* Camera pose: the camera sits at ``centre + distance * (cos(el) cos(az), cos(el) sin(az), sin(el))``
  where ``centre`` is the bounding-box centre of the scanned meshes, ``az`` is measured in the
  xy-plane from +x towards +y and ``el`` above the xy-plane. It looks at ``centre`` with +z up.
* ``extrinsic`` is the 4x4 **world-to-camera** transform in the OpenCV/open3d convention (camera
  x right, y down, z forward), as ``open3d.t.geometry.RaycastingScene.create_rays_pinhole`` takes it.
* Pixel ``(u, v)`` looks through its centre ``((u + 0.5 - width / 2) / f, (v + 0.5 - height / 2) / f, 1)``.
* Everything returned is in world coordinates and model units. Kinect noise treats model units
  as metres.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Sequence, get_args

import numpy as np
from scipy import ndimage
from scipy.special import erfinv

#: P(|N(0, sigma)| >= q) = 0.10  <=>  q = 1.6449 sigma (same reading as ``filters.add_noise``)
TAIL_QUANTILE = float(np.sqrt(2.0) * erfinv(0.9))

NoiseModel = Literal["none", "kinect", "kinect-correlated", "stereo-correlated", "tail10"]
NOISE_MODELS: tuple[str, ...] = get_args(NoiseModel)
#: ``"kinect-correlated"``: the Kinect's axial sigma, split into a part smooth over the image (white
#: noise blurred by a Gaussian of this many pixels: block matching correlates neighbouring pixels) and
#: a white part of this share of the sigma; chosen so that a scanned table's residuals spread 2.3-2.8
#: times what local plane fits measure, as mOSD's Kinect tables do (2.2-3.0)
CORRELATION_PX = 3.0
WHITE_SHARE = 0.45
#: ``"stereo-correlated"``: the same sigma, smooth over more pixels with less of it white, chosen so that
#: a scanned table's residuals spread 6.0-7.3 times what local plane fits measure, as the RealSense
#: frames' tables do (6-8: a stereo camera's block matching correlates wider windows)
STEREO_CORRELATION_PX = 8.0
STEREO_WHITE_SHARE = 0.17
#: the models smooth over the image: (Gaussian blur in pixels, share of the sigma left white)
SMOOTH_NOISE = {"kinect-correlated": (CORRELATION_PX, WHITE_SHARE),
                "stereo-correlated": (STEREO_CORRELATION_PX, STEREO_WHITE_SHARE)}
#: ``edge_smear_px`` and ``edge_keep`` that make depth edges ramp as on the RealSense frames. Over the
#: rows of a frame, the runs of 8 pixels whose depth changes by 40-60 / 60-100 / 100-200 / 200-400 mm
#: ramp (largest single step under 0.3 of the change) in 0.59-0.74 / 0.55-0.76 / 0.16-0.48 / 0.02-0.25
#: of the cases on the four frames, 0.64 / 0.81 / 0.22 / 0.00 with these on a table scene at 1 m, and
#: 0.00 on mOSD's Kinect frames and on scans without smear (``python -m benchmarks.edge_ramps``): small
#: steps ramp, large ones stay sharp, as behind an edge-preserving filter (librealsense's spatial filter
#: smooths across small steps only)
STEREO_EDGE_SMEAR_PX = 2.0
STEREO_EDGE_KEEP = 0.10


@dataclass(frozen=True, eq=False)
class ScanResult:
    """One view of a scene, in world coordinates.

    Attributes
    ----------
    points : (n, 3) float — hit points (noisy when noise was asked for), in pixel row-major order
    normals : (n, 3) float — unit normals of the hit triangles, facing the camera (never noisy)
    object : (n,) int32 — index of the mesh hit (0 for :func:`scan_mesh`), -1 for the table
    pixels : (n, 2) int32 — ``(u, v)`` pixel of each point
    depth : (n,) float — camera-frame z of the hit itself (before any edge smear and noise)
    camera_position : (3,) float
    extrinsic : (4, 4) float — world-to-camera transform
    intrinsic : (3, 3) float — pinhole matrix
    vertices : (v, 3) float — the scanned meshes after rescaling, concatenated (table excluded)
    faces : (f, 3) int — their triangles
    face_object : (f,) int32 — the mesh each triangle belongs to
    scale : float — factor applied to the meshes about their bbox centre (1.0 without rescaling)
    """

    points: np.ndarray
    normals: np.ndarray
    object: np.ndarray
    pixels: np.ndarray
    depth: np.ndarray
    camera_position: np.ndarray
    extrinsic: np.ndarray
    intrinsic: np.ndarray
    vertices: np.ndarray
    faces: np.ndarray
    face_object: np.ndarray
    scale: float = 1.0

    def __len__(self) -> int:
        return len(self.points)

    def to_cloud(self, name: str = "scan"):
        """The scan as a :class:`symfilter.plugin.Cloud` (``object`` attribute, ``viewpoint`` set)."""
        from symfilter.plugin import Cloud

        meta = {"camera": {"extrinsic": self.extrinsic.tolist(), "intrinsic": self.intrinsic.tolist()},
                "scale": self.scale}
        return Cloud(self.points, normals=self.normals, attrs={"object": self.object}, name=name,
                     viewpoint=self.camera_position, meta=meta)


def look_at(camera_position: np.ndarray, target: np.ndarray, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """World-to-camera (4, 4) extrinsic of a camera at ``camera_position`` looking at ``target``.

    Camera axes follow OpenCV: x right, y down, z forward. ``up`` must not be parallel to the
    viewing direction (then +y is used instead).
    """
    eye = np.asarray(camera_position, dtype=np.float64)
    forward = np.asarray(target, dtype=np.float64) - eye
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, np.asarray(up, dtype=np.float64))
    if np.linalg.norm(right) < 1e-9:
        right = np.cross(forward, [0.0, 1.0, 0.0])
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    rotation = np.stack([right, down, forward])
    extrinsic = np.eye(4)
    extrinsic[:3, :3] = rotation
    extrinsic[:3, 3] = -rotation @ eye
    return extrinsic


def camera_position_of(extrinsic: np.ndarray) -> np.ndarray:
    """Camera centre (3,) of a world-to-camera (4, 4) extrinsic."""
    extrinsic = np.asarray(extrinsic, dtype=np.float64)
    return -extrinsic[:3, :3].T @ extrinsic[:3, 3]


def kinect_sigma(depth: np.ndarray, noise_scale: float = 1.0) -> np.ndarray:
    """Axial noise of a Kinect v1 at camera depth ``depth`` (metres): 0.0012 + 0.0019 (z - 0.4)^2.

    Nguyen, Izadi, Lovell, "Modeling Kinect Sensor Noise for Improved 3D Reconstruction and
    Tracking", 3DIMPVT 2012, eq. 6 (valid for 0.4 m < z < 3 m at view angles below ~60 deg).
    """
    depth = np.asarray(depth, dtype=np.float64)
    return noise_scale * (0.0012 + 0.0019 * (depth - 0.4) ** 2)


def _meshes(meshes) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    vertices, faces, face_object, offset = [], [], [], 0
    for index, (v, f) in enumerate(meshes):
        v = np.asarray(v, dtype=np.float64).reshape(-1, 3)
        f = np.asarray(f, dtype=np.int64).reshape(-1, 3)
        if len(f) and (f.min() < 0 or f.max() >= len(v)):
            raise ValueError(f"mesh {index}: faces index vertices that do not exist")
        vertices.append(v)
        faces.append(f + offset)
        face_object.append(np.full(len(f), index, dtype=np.int32))
        offset += len(v)
    if not vertices or offset == 0:
        raise ValueError("nothing to scan: no vertices")
    return np.concatenate(vertices), np.concatenate(faces), np.concatenate(face_object)


def _cast(vertices: np.ndarray, faces: np.ndarray, origins: np.ndarray, directions: np.ndarray):
    """First hit of each ray: (t in units of |direction|, triangle id or -1)."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(vertices.astype(np.float32)),
                        o3d.core.Tensor(faces.astype(np.uint32)))
    rays = np.hstack([origins, directions]).astype(np.float32)
    hit = scene.cast_rays(o3d.core.Tensor(rays))
    t = hit["t_hit"].numpy().astype(np.float64)
    triangle = hit["primitive_ids"].numpy().astype(np.int64)
    triangle[~np.isfinite(t)] = -1
    return t, triangle


def _face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    a, b, c = (vertices[faces[:, i]] for i in range(3))
    normals = np.cross(b - a, c - a)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    return normals / np.where(length > 0, length, 1.0)


def _table(vertices: np.ndarray, size, eye: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    low, high = vertices.min(axis=0), vertices.max(axis=0)
    centre = (low + high) / 2
    if size is None:
        size = 2.0 * float(np.linalg.norm(high - low))
    width, depth = (float(size), float(size)) if np.isscalar(size) else (float(size[0]), float(size[1]))
    if not (width > 0 and depth > 0):
        raise ValueError(f"'table_size' must be > 0: {size}")
    forward = (centre - eye)[:2]
    forward = forward / np.linalg.norm(forward) if np.linalg.norm(forward) > 1e-12 else np.array([1.0, 0.0])
    right = np.array([forward[1], -forward[0]])
    corners = np.array([centre[:2] + a * width / 2 * right + b * depth / 2 * forward
                        for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
    return np.column_stack([corners, np.full(4, low[2])]), np.array([[0, 1, 2], [0, 2, 3]])


def _smeared(depth: np.ndarray, u: np.ndarray, v: np.ndarray, width: int, height: int, sigma_px: float,
             keep: float = np.inf) -> np.ndarray:
    """Camera depth (n,) of the hits at pixels (u, v) smoothed over ``sigma_px`` among the hit pixels only:
    a stereo camera's matching window straddles a depth edge, so the edge ramps from the near surface to
    the far one over a few pixels; smooth surfaces barely move. ``keep`` infinite: one Gaussian blur
    (normalized convolution); finite: passes of a 3x3 mean (variance 2/3 pixel^2 each, as many as make
    ``sigma_px``) over the neighbours whose depth differs by less than ``keep`` times the squared depth
    (a disparity step), so that larger steps stay sharp (an edge-preserving filter's)."""
    image, hit = np.zeros((height, width)), np.zeros((height, width), dtype=bool)
    image[v, u], hit[v, u] = depth, True
    if not np.isfinite(keep):
        blurred = ndimage.gaussian_filter(image, sigma_px, mode="constant")
        weight = ndimage.gaussian_filter(hit.astype(float), sigma_px, mode="constant")
        return blurred[v, u] / weight[v, u]
    # which of its 3x3 neighbours of a hit are hits too: the same in every pass
    offsets = [(di, dj) for di in (0, 1, 2) for dj in (0, 1, 2)]
    padded_hit = np.pad(hit, 1)
    both = {(di, dj): padded_hit[di:di + height, dj:dj + width] & hit for di, dj in offsets}
    for _ in range(max(1, round(1.5 * sigma_px**2))):
        padded = np.pad(image, 1)
        step = keep * image**2
        total, count = np.zeros_like(image), np.zeros_like(image)
        for di, dj in offsets:
            neighbour = padded[di:di + height, dj:dj + width]
            near = both[di, dj] & ((np.abs(neighbour - image) < step) | (di == dj == 1))  # a pixel counts itself
            total += np.where(near, neighbour, 0.0)
            count += near
        image = np.where(hit, total / np.maximum(count, 1), 0.0)
    return image[v, u]


def scan_scene(
    meshes: Sequence[tuple[np.ndarray, np.ndarray]],
    *,
    width: int = 640,
    height: int = 480,
    focal_px: float = 525.0,
    azimuth_deg: float = 35.0,
    elevation_deg: float = 30.0,
    distance: float | None = None,
    extrinsic: np.ndarray | None = None,
    table: bool = False,
    table_size: float | tuple[float, float] | None = None,
    noise: NoiseModel = "none",
    noise_scale: float = 1.0,
    tail_noise: float = 0.0,
    edge_smear_px: float = 0.0,
    edge_keep: float = np.inf,
    seed: int = 0,
    target_diagonal: float | None = None,
) -> ScanResult:
    """Scan several meshes at once (object ``i`` is labelled ``i``); see :func:`scan_mesh`."""
    if noise not in NOISE_MODELS:
        raise ValueError(f"'noise' must be one of {NOISE_MODELS}: {noise!r}")
    for name, value in (("noise_scale", noise_scale), ("tail_noise", tail_noise), ("edge_smear_px", edge_smear_px),
                        ("edge_keep", edge_keep)):
        if not value >= 0:
            raise ValueError(f"'{name}' must be >= 0: {value}")
    if not np.isfinite(edge_smear_px):
        raise ValueError(f"'edge_smear_px' must be finite: {edge_smear_px}")
    if width < 1 or height < 1 or not focal_px > 0:
        raise ValueError(f"image must be at least 1x1 with focal_px > 0: {width}x{height}, {focal_px}")

    vertices, faces, face_object = _meshes(meshes)
    low, high = vertices.min(axis=0), vertices.max(axis=0)
    centre = (low + high) / 2
    diagonal = float(np.linalg.norm(high - low))
    scale = 1.0
    if target_diagonal is not None:
        if not target_diagonal > 0 or diagonal == 0:
            raise ValueError(f"'target_diagonal' must be > 0 for a mesh with extent: {target_diagonal}")
        scale = float(target_diagonal) / diagonal
        vertices = centre + (vertices - centre) * scale
        diagonal = float(target_diagonal)

    if extrinsic is None:
        if distance is None and not diagonal > 0:
            raise ValueError("the mesh has no extent (bbox diagonal 0): give a distance or an extrinsic")
        if distance is None:
            # the bounding sphere fills the narrower field of view, with 10 % margin
            half_fov = np.arctan(min(width, height) / 2 / focal_px)
            distance = 1.1 * (diagonal / 2) / np.sin(half_fov)
        az, el = np.radians(azimuth_deg), np.radians(elevation_deg)
        eye = centre + distance * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        extrinsic = look_at(eye, centre)
    extrinsic = np.asarray(extrinsic, dtype=np.float64).reshape(4, 4)
    eye = camera_position_of(extrinsic)
    rotation = extrinsic[:3, :3]
    intrinsic = np.array([[focal_px, 0.0, width / 2], [0.0, focal_px, height / 2], [0.0, 0.0, 1.0]])

    v, u = np.mgrid[0:height, 0:width]
    u, v = u.ravel(), v.ravel()
    rays_camera = np.stack([(u + 0.5 - width / 2) / focal_px, (v + 0.5 - height / 2) / focal_px,
                            np.ones(u.size)], axis=1)
    directions = rays_camera @ rotation  # R^T d for each row
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)

    scene_vertices, scene_faces = vertices, faces
    labels = face_object
    if table:
        table_vertices, table_faces = _table(vertices, table_size, eye)
        scene_vertices = np.vstack([vertices, table_vertices])
        scene_faces = np.vstack([faces, table_faces + len(vertices)])
        labels = np.concatenate([face_object, np.full(2, -1, dtype=np.int32)])

    _, triangle = _cast(scene_vertices, scene_faces, np.broadcast_to(eye, directions.shape), directions)
    hit = triangle >= 0
    triangle, directions, u, v = triangle[hit], directions[hit], u[hit], v[hit]
    normals = _face_normals(scene_vertices, scene_faces)[triangle]
    # exact float64 ray/plane intersection on the hit triangle (Embree's t is float32)
    anchor = scene_vertices[scene_faces[triangle, 0]]
    t = np.einsum("ij,ij->i", normals, anchor - eye) / np.einsum("ij,ij->i", normals, directions)
    points = eye + t[:, None] * directions
    normals = np.where((np.einsum("ij,ij->i", normals, directions) > 0)[:, None], -normals, normals)
    depth = (points - eye) @ rotation[2]
    if edge_smear_px > 0:
        along = _smeared(depth, u, v, width, height, edge_smear_px, edge_keep) / (directions @ rotation[2])
        points = eye + along[:, None] * directions

    rng = np.random.default_rng(seed)
    if noise == "kinect":
        points = points + (rng.standard_normal(len(points)) * kinect_sigma(depth, noise_scale))[:, None] * directions
    elif noise in SMOOTH_NOISE:
        pixels, share = SMOOTH_NOISE[noise]
        field = ndimage.gaussian_filter(rng.standard_normal((height, width)), pixels, mode="wrap")
        field /= max(float(np.sqrt(np.mean(field**2))), 1e-300)  # unit RMS, also on a tiny image
        unit = np.sqrt(1.0 - share**2) * field[v, u] + share * rng.standard_normal(len(points))
        points = points + (unit * kinect_sigma(depth, noise_scale))[:, None] * directions
    elif noise == "tail10":
        points = points + rng.normal(0.0, tail_noise / TAIL_QUANTILE, size=points.shape)

    return ScanResult(points=points, normals=normals, object=labels[triangle].astype(np.int32),
                      pixels=np.stack([u, v], axis=1).astype(np.int32), depth=depth,
                      camera_position=eye, extrinsic=extrinsic, intrinsic=intrinsic,
                      vertices=vertices, faces=faces, face_object=face_object, scale=scale)


def scan_mesh(
    vertices: np.ndarray,
    faces: np.ndarray,
    *,
    width: int = 640,
    height: int = 480,
    focal_px: float = 525.0,
    azimuth_deg: float = 35.0,
    elevation_deg: float = 30.0,
    distance: float | None = None,
    extrinsic: np.ndarray | None = None,
    table: bool = False,
    table_size: float | tuple[float, float] | None = None,
    noise: NoiseModel = "none",
    noise_scale: float = 1.0,
    tail_noise: float = 0.0,
    edge_smear_px: float = 0.0,
    edge_keep: float = np.inf,
    seed: int = 0,
    target_diagonal: float | None = None,
) -> ScanResult:
    """Scan a triangle mesh from one viewpoint with a virtual pinhole depth camera.

    Parameters
    ----------
    vertices : (v, 3) float
        Mesh vertices, z up.
    faces : (f, 3) int
        Triangles (any orientation: normals are turned to face the camera).
    width, height : int
        Image size in pixels; one ray through each pixel centre.
    focal_px : float
        Focal length in pixels (525 at 640x480 is the Kinect v1's 57 x 43 deg field of view).
    azimuth_deg, elevation_deg : float
        Camera direction from the mesh's bbox centre: azimuth in the xy-plane from +x towards +y,
        elevation above it. The default (35, 30) sees the +x, +y and top faces of a box.
    distance : float or None
        Camera distance from the bbox centre, in model units. None: the bounding sphere fills
        the narrower field of view with a 10 % margin.
    extrinsic : (4, 4) float or None
        World-to-camera transform (OpenCV axes); overrides azimuth, elevation and distance.
    table : bool
        Add a support table: a horizontal rectangle at the mesh's lowest z, centred under its bbox
        centre, with edges parallel and perpendicular to the camera's horizontal viewing
        direction. Its points get ``object = -1``, the mesh's ``object = 0``.
    table_size : float, (width, depth) or None
        Table side, or its extent across and along the viewing direction, in model units;
        None: a square of twice the bbox diagonal.
    noise : {"none", "kinect", "kinect-correlated", "stereo-correlated", "tail10"}
        ``"kinect"``: axial Gaussian noise along each ray with sigma(z) = noise_scale *
        (0.0012 + 0.0019 (z - 0.4)^2), z the camera depth, model units read as metres (see
        :func:`kinect_sigma`), independent from pixel to pixel. ``"kinect-correlated"``: the same
        sigma, ``1 - WHITE_SHARE**2`` of its variance smooth over the image (white noise blurred by a
        Gaussian of ``CORRELATION_PX`` pixels) and the rest independent: a plane fitted to a few
        neighbouring points then sees 0.4 of it, as on real Kinect frames (mOSD tables: their residuals'
        sigma is 2.2-3.0 times what local plane fits measure; 1.2-1.4 times with ``"kinect"``, 2.3-2.8
        with this). ``"stereo-correlated"``: the same sigma, smooth over ``STEREO_CORRELATION_PX``
        pixels with a white share of ``STEREO_WHITE_SHARE``, as on the RealSense frames (their tables'
        ratio is 6-8; 6.0-7.3 with this). ``"tail10"``: the thesis's generator, per-axis Gaussian offsets
        whose absolute value reaches ``tail_noise`` with 10 % chance (sigma = tail_noise / 1.6449),
        the same reading as the ``add_noise`` filter.
    noise_scale : float
        Multiplier of the Kinect sigma.
    tail_noise : float
        Offset reached with 10 % chance by ``"tail10"`` noise, model units.
    edge_smear_px : float
        Before the noise, each hit moves along its ray to its depth smoothed over this many pixels
        (a Gaussian's sigma) among the hit pixels, so that depth edges ramp as a stereo camera's do
        (0: sharp).
    edge_keep : float
        Depth steps larger than this times the squared depth (model units; a disparity step) are not
        smoothed across: an edge-preserving filter's. Infinite: every step ramps. ``STEREO_EDGE_SMEAR_PX``
        and ``STEREO_EDGE_KEEP`` match the RealSense frames.
    seed : int
        Seed of the numpy generator; the same seed gives the same points.
    target_diagonal : float or None
        Rescale the mesh about its bbox centre to this bbox diagonal before scanning.

    Returns
    -------
    ScanResult
        Points, camera-facing normals, ``object`` labels, pixels, depth, camera position,
        extrinsic, intrinsic and the (rescaled) mesh, all in world coordinates.

    Examples
    --------
    >>> import numpy as np
    >>> from symfilter.measure.scanner import scan_mesh
    >>> v = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float)
    >>> f = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
    ...               [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    >>> scan = scan_mesh(v, f, width=64, height=48, focal_px=52.5)
    >>> bool(np.all(np.einsum("ij,ij->i", scan.normals, scan.camera_position - scan.points) > 0))
    True
    """
    return scan_scene([(vertices, faces)], width=width, height=height, focal_px=focal_px,
                      azimuth_deg=azimuth_deg, elevation_deg=elevation_deg, distance=distance,
                      extrinsic=extrinsic, table=table, table_size=table_size, noise=noise,
                      noise_scale=noise_scale, tail_noise=tail_noise, edge_smear_px=edge_smear_px,
                      edge_keep=edge_keep, seed=seed, target_diagonal=target_diagonal)


def visible_mask(points_on_surface: np.ndarray, vertices: np.ndarray, faces: np.ndarray,
                 camera_position: np.ndarray, *, tol: float | None = None) -> np.ndarray:
    """Which surface points a camera at ``camera_position`` sees.

    Parameters
    ----------
    points_on_surface : (m, 3) float
        Points on the mesh, e.g. from :func:`sample_surface`.
    vertices : (v, 3) float
    faces : (f, 3) int
        The occluding mesh (include every object of a scene for mutual occlusion).
    camera_position : (3,) float
    tol : float or None
        A point is visible when the ray from the camera towards it hits nothing more than
        ``tol`` before it. None: 1e-4 of the mesh's bbox diagonal.

    Returns
    -------
    (m,) bool

    Notes
    -----
    The field of view is not checked: a point is visible if it is in the camera's line of sight.
    A ray that misses the mesh altogether (grazing a silhouette) counts as visible.
    """
    points = np.asarray(points_on_surface, dtype=np.float64).reshape(-1, 3)
    vertices = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    eye = np.asarray(camera_position, dtype=np.float64).reshape(3)
    if len(points) == 0:
        return np.zeros(0, dtype=bool)
    if tol is None:
        tol = 1e-4 * float(np.linalg.norm(vertices.max(axis=0) - vertices.min(axis=0)))
    offsets = points - eye
    length = np.linalg.norm(offsets, axis=1)
    directions = offsets / np.where(length > 0, length, 1.0)[:, None]
    t, _ = _cast(vertices, faces, np.broadcast_to(eye, points.shape), directions)
    return ~(t < length - tol)


def sample_surface(vertices: np.ndarray, faces: np.ndarray, n: int = 16384, seed: int = 0) -> np.ndarray:
    """Sample ``n`` points uniformly by area on a triangle mesh (seeded numpy, deterministic).

    Parameters
    ----------
    vertices : (v, 3) float
    faces : (f, 3) int
    n : int
    seed : int

    Returns
    -------
    (n, 3) float

    Examples
    --------
    >>> import numpy as np
    >>> from symfilter.measure.scanner import sample_surface
    >>> square = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    >>> points = sample_surface(square, [[0, 1, 2], [0, 2, 3]], n=1000, seed=1)
    >>> points.shape, bool(np.all((points >= 0) & (points <= 1)))
    ((1000, 3), True)
    """
    vertices = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    a, b, c = (vertices[faces[:, i]] for i in range(3))
    areas = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    if n < 0:
        raise ValueError(f"'n' must be >= 0: {n}")
    if not areas.sum() > 0 or not np.isfinite(areas.sum()):
        raise ValueError(f"the mesh has no surface to sample: its {len(faces)} triangles have total area "
                         f"{areas.sum():g}")
    rng = np.random.default_rng(seed)
    chosen = np.searchsorted(np.cumsum(areas) / areas.sum(), rng.random(n), side="right")
    chosen = np.minimum(chosen, len(faces) - 1)
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    # Osada et al. 2002: (1 - sqrt r1) A + sqrt r1 (1 - r2) B + sqrt r1 r2 C is uniform on the triangle
    return ((1 - s)[:, None] * a[chosen] + (s * (1 - r2))[:, None] * b[chosen]
            + (s * r2)[:, None] * c[chosen])
