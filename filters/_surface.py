# SPDX-License-Identifier: BSD-3-Clause
"""Local surface geometry of a scan: point spacing, noise, normals and denoised points (private)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree


@dataclass(frozen=True)
class Surface:
    """Per-point local plane fits of a scan, and the scale they reveal.

    Attributes
    ----------
    points : (n, 3) float — the observed points
    normals : (n, 3) float — unit normals of the k-neighbourhood plane fits, facing the viewpoint
    smooth : (n, 3) float — each point projected onto its neighbourhood's plane (denoised)
    spacing : float — median distance to the nearest other point
    noise : float — median RMS distance of a neighbourhood to its plane
    tree : cKDTree on ``points``
    """

    points: np.ndarray
    normals: np.ndarray
    smooth: np.ndarray
    spacing: float
    noise: float
    tree: cKDTree


def fit_surface(points: np.ndarray, viewpoint: np.ndarray, neighbours: int = 16) -> Surface:
    """Fit a plane to every point's ``neighbours`` nearest points (PCA, as PCL's NormalEstimation).

    Normals face ``viewpoint``; ``smooth`` is the point projected onto its neighbourhood's plane,
    a one-step moving-least-squares denoising (Alexa et al. 2003 at degree 1).
    """
    tree = cKDTree(points)
    k = int(min(neighbours, len(points)))
    distances, index = tree.query(points, k=k)
    spacing = float(np.median(distances[:, 1])) if k > 1 else 0.0
    around = points[index]  # (n, k, 3)
    centres = around.mean(axis=1)
    centred = around - centres[:, None]
    covariance = np.matmul(centred.transpose(0, 2, 1), centred) / k  # batched BLAS: 3x faster than einsum
    eigenvalues, eigenvectors = np.linalg.eigh(covariance)
    normals = eigenvectors[:, :, 0]
    flip = np.einsum("ij,ij->i", normals, viewpoint - points) < 0
    normals[flip] *= -1.0
    offset = np.einsum("ij,ij->i", points - centres, normals)
    smooth = points - offset[:, None] * normals
    noise = float(np.median(np.sqrt(np.maximum(eigenvalues[:, 0], 0.0))))
    return Surface(points, normals, smooth, spacing, noise, tree)


def perpendicular_basis(vector: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors (3,), (3,) that make a right-handed orthonormal frame with the unit ``vector`` (3,)."""
    helper = np.eye(3)[np.argmin(np.abs(vector))]
    first = np.cross(vector, helper)
    first /= np.linalg.norm(first)
    return first, np.cross(vector, first)


def normal_noise(noise: float, spacing: float, neighbours: int) -> float:
    """Standard deviation (radians) of a ``neighbours``-point plane fit's normal under depth ``noise``:
    2 sqrt(pi) noise / (spacing k), the slope error of a least-squares plane over a disc of k points
    at that ``spacing`` (its radius spacing sqrt(k / pi)). Approximate when given the fits' own residual
    (``Surface.noise`` is about 0.83 of the true noise at k = 16) and for scattered points."""
    return 2.0 * np.sqrt(np.pi) * noise / (max(spacing, 1e-12) * neighbours)
