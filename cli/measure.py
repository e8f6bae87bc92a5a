# SPDX-License-Identifier: BSD-3-Clause
"""`symfilter scan` (virtual depth camera) and `symfilter eval` (completion metrics)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click
import numpy as np

from symfilter.cli import _fail, main
from symfilter.measure.scanner import NOISE_MODELS


#: largest image a scan renders: about 140 bytes of ray data per pixel, 600 MB at the limit
MAX_WIDTH, MAX_PIXELS = 4096, 2048 * 2048


def _extrinsic(path: Path) -> np.ndarray:
    """A 4x4 world-to-camera matrix from a text file: 16 finite numbers, a rigid motion."""
    from symfilter.plugin.io import ScanError, one_line
    from symfilter.plugin.params import parse_float

    try:
        words = path.read_bytes().decode("ascii").replace(",", " ").split()
        values = np.array([parse_float(w) for w in words])
    except (OSError, UnicodeDecodeError, ValueError) as error:
        raise ScanError(f"--extrinsic {one_line(str(path))}: not 16 numbers ({one_line(str(error))[:80]})") from None
    if values.size != 16 or not np.isfinite(values).all():
        raise ScanError(f"--extrinsic {one_line(str(path))}: needs 16 finite numbers (a 4x4 world-to-camera "
                        f"matrix, row by row), found {values.size}")
    matrix = values.reshape(4, 4)
    rotation = matrix[:3, :3]
    if (not np.allclose(matrix[3], [0, 0, 0, 1]) or not np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-6)
            or not np.linalg.det(rotation) > 0 or np.abs(matrix[:3, 3]).max() > 1e9):
        raise ScanError(f"--extrinsic {one_line(str(path))}: not a rigid world-to-camera transform (rotation "
                        "orthonormal to 1e-6 with determinant +1, last row 0 0 0 1, |translation| <= 1e9)")
    return matrix


def _finite_or_none(value):
    """JSON has no NaN or infinity: write them as null."""
    if isinstance(value, float) and not np.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite_or_none(v) for k, v in value.items()}
    return value


def _load(path: Path):
    from symfilter.plugin.io import ScanError, load_scan, one_line

    try:
        return load_scan(path)
    except ScanError as error:
        _fail(f"{one_line(str(path))}: {error}")


@main.command()
@click.argument("mesh", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path), required=True,
              help="Scan PLY to write (camera position in its header).")
@click.option("--azimuth", type=float, default=35.0, show_default=True, help="Camera azimuth from +x towards +y, degrees.")
@click.option("--elevation", type=float, default=30.0, show_default=True, help="Camera elevation, degrees.")
@click.option("--distance", type=click.FloatRange(min=0, min_open=True), default=None,
              help="Camera distance from the bbox centre [model units]; default: object fills the view.")
@click.option("--extrinsic", type=click.Path(exists=True, dir_okay=False, path_type=Path),
              help="Text file with a 4x4 world-to-camera matrix; overrides azimuth/elevation/distance.")
@click.option("--width", type=click.IntRange(8, MAX_WIDTH), default=640, show_default=True,
              help=f"Image width, pixels; width x height at most {MAX_PIXELS} (2048 x 2048).")
@click.option("--height", type=click.IntRange(8, MAX_WIDTH), default=480, show_default=True, help="Image height, pixels.")
@click.option("--focal", type=click.FloatRange(min=1), default=525.0, show_default=True, help="Focal length, pixels.")
@click.option("--table/--no-table", default=False, show_default=True, help="Put a support table under the object.")
@click.option("--noise", type=click.Choice(list(NOISE_MODELS)), default="none",
              show_default=True, help="kinect: sigma(z) = 0.0012 + 0.0019 (z - 0.4)^2 m along the ray; "
              "kinect-correlated: the same sigma, mostly smooth over a few pixels (as a Kinect's); stereo-correlated: "
              "smoother still (as a RealSense's); tail10: the thesis's generator.")
@click.option("--noise-scale", type=click.FloatRange(min=0), default=1.0, show_default=True, help="Multiplies the Kinect sigma.")
@click.option("--tail-noise", type=click.FloatRange(min=0), default=0.0, show_default=True,
              help="tail10: offset reached or exceeded with 10% chance [model units].")
@click.option("--edge-smear", type=click.FloatRange(min=0, max=50), default=0.0, show_default=True,
              help="Smooth depth over this many pixels (a Gaussian sigma) so that edges ramp, as a stereo camera's do "
              "(2: as the RealSense frames, with --edge-keep 0.1).")
@click.option("--edge-keep", type=click.FloatRange(min=0), default=None,
              help="With --edge-smear: depth steps larger than this times the squared depth stay sharp, as behind "
              "an edge-preserving filter (0.1: as the RealSense frames); default: every step ramps.")
@click.option("--seed", type=click.IntRange(0, 2**32 - 1), default=0, show_default=True)
@click.option("--target-diagonal", type=click.FloatRange(min=0, min_open=True), default=None,
              help="Rescale the mesh to this bbox diagonal first [model units].")
@click.option("--gt", type=click.Path(dir_okay=False, path_type=Path),
              help="Also write ground-truth surface samples of the (rescaled) mesh here.")
@click.option("--gt-points", type=click.IntRange(1), default=16384, show_default=True)
def scan(mesh, output, azimuth, elevation, distance, extrinsic, width, height, focal, table, noise,
         noise_scale, tail_noise, edge_smear, edge_keep, seed, target_diagonal, gt, gt_points):
    """Render a single-view depth scan of MESH with a virtual pinhole camera (default Kinect v1)."""
    from symfilter.measure import sample_surface, scan_mesh
    from symfilter.plugin import Cloud
    from symfilter.plugin.io import save_ply

    from symfilter.plugin.io import ScanError

    if width * height > MAX_PIXELS:
        _fail(f"--width x --height = {width} x {height} = {width * height} pixels, over the {MAX_PIXELS} "
              "(2048 x 2048) limit")
    for name, value in (("azimuth", azimuth), ("elevation", elevation), ("focal", focal), ("noise-scale", noise_scale),
                        ("tail-noise", tail_noise), ("distance", distance), ("target-diagonal", target_diagonal),
                        ("edge-keep", edge_keep)):
        if value is not None and not np.isfinite(value):  # inf noise made a scan of infinite points
            _fail(f"--{name} must be finite: {value}")
    written = [path.resolve() for path in (output, gt) if path is not None]
    if mesh.resolve() in written:
        _fail(f"{mesh}: the mesh would be overwritten by its own scan; write it elsewhere (-o, --gt)")
    if gt is not None and gt.resolve() == output.resolve():
        _fail(f"{output}: -o and --gt name the same file")
    source = _load(mesh)
    if not source.is_mesh:
        _fail(f"{mesh}: has no faces; scanning needs a triangle mesh")
    try:
        matrix = _extrinsic(extrinsic) if extrinsic else None
    except ScanError as error:
        _fail(str(error))
    try:
        result = scan_mesh(source.points, source.faces, width=width, height=height, focal_px=focal,
                           azimuth_deg=azimuth, elevation_deg=elevation, distance=distance, extrinsic=matrix,
                           table=table, noise=noise, noise_scale=noise_scale, tail_noise=tail_noise,
                           edge_smear_px=edge_smear, edge_keep=np.inf if edge_keep is None else edge_keep,
                           seed=seed, target_diagonal=target_diagonal)
    except ValueError as error:
        _fail(f"{mesh}: {error}")
    except MemoryError:
        _fail(f"{mesh}: out of memory rendering {width} x {height} pixels")
    if len(result) == 0:
        click.echo(f"symfilter: error: {mesh}: the camera sees nothing of the mesh", err=True)
        sys.exit(1)
    truth = Cloud(sample_surface(result.vertices, result.faces, n=gt_points, seed=seed)) if gt else None
    for path, cloud in ((output, result.to_cloud(name=output.stem)), (gt, truth)):
        if path is None:
            continue
        try:
            save_ply(cloud, path)
        except OSError as error:
            _fail(f"cannot write {path}: {error.strerror or error}")
    click.echo(f"{output}: {len(result)} points, camera at {np.round(result.camera_position, 4).tolist()}")
    if gt:
        click.echo(f"{gt}: {gt_points} ground-truth surface points")


@main.command("eval")
@click.argument("pred", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.argument("gt", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option("--tau", type=click.FloatRange(0, 1, min_open=True), default=0.01, show_default=True,
              help="F-score threshold, fraction of the GT bbox diagonal.")
@click.option("--gt-points", type=click.IntRange(1), default=16384, show_default=True,
              help="Samples drawn on a GT mesh (seeded).")
@click.option("--seed", type=click.IntRange(0, 2**32 - 1), default=0, show_default=True)
@click.option("--camera", type=(float, float, float), default=None,
              help="Scanning camera position; default: the viewpoint stored in PRED.")
@click.option("--json", "as_json", is_flag=True, help="Print the metrics as JSON.")
def evaluate_command(pred, gt, tau, gt_points, seed, camera, as_json):
    """Compare a completed cloud PRED with the true shape GT (a mesh, or points).

    Reports Chamfer-L1/L2, precision, recall and F-score at TAU, in units of the GT bbox diagonal
    and in model units; with a known camera and a GT mesh, also the recall of the unseen part.
    """
    from symfilter.measure import evaluate, sample_surface, visible_mask

    from symfilter.plugin.io import one_line

    if not np.isfinite(tau):  # the option's range lets nan through; it is no file's fault
        _fail(f"--tau must be finite: {tau}")
    if camera and not np.isfinite(np.asarray(camera, dtype=float)).all():
        _fail(f"--camera must be a finite point: {' '.join(map(str, camera))}")
    predicted, truth = _load(pred), _load(gt)
    mask, surface = None, None
    try:
        if truth.is_mesh:
            surface = (truth.points, truth.faces)
            points = sample_surface(truth.points, truth.faces, n=gt_points, seed=seed)
            eye = np.array(camera) if camera else predicted.viewpoint
            if eye is not None:
                if not np.isfinite(eye).all():
                    raise ValueError(f"the camera position must be finite: {eye.tolist()}")
                mask = visible_mask(points, truth.points, truth.faces, eye)
        else:
            points = truth.points
        metrics = evaluate(predicted.points, points, tau=tau, gt_visible_mask=mask, gt_mesh=surface)
    except ValueError as error:
        _fail(f"{one_line(str(gt))}: {error}")
    if as_json:
        click.echo(json.dumps(_finite_or_none(metrics), indent=1, sort_keys=True, allow_nan=False))
        return
    diag = metrics["diagonal"]
    click.echo(f"pred {metrics['n_pred']} points vs GT {metrics['n_gt']} points (bbox diagonal {diag:.4g})")
    click.echo(f"  F-score@{tau:g}: {metrics['fscore']:.4f}  precision {metrics['precision']:.4f}  "
               f"recall {metrics['recall']:.4f}")
    click.echo(f"  Chamfer-L1: {metrics['chamfer_l1_rel']:.5f} diag ({metrics['chamfer_l1']:.5g} units)  "
               f"Chamfer-L2: {metrics['chamfer_l2_rel']:.3g} diag^2")
    unseen = metrics.get("unseen_recall")
    click.echo(f"  unseen recall: {unseen:.4f} ({metrics['n_unseen']} unseen GT points)" if unseen is not None
               else "  unseen recall: n/a (needs a GT mesh and a known camera)")
