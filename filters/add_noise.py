# SPDX-License-Identifier: BSD-3-Clause
"""Add noise: the thesis's Gaussian noise generator, seeded."""

from typing import Annotated

import numpy as np
from scipy.special import erfinv

from symfilter.plugin import Cloud, Length, Param, register

#: P(|N(0, sigma)| >= q) = 0.10  <=>  q = sigma * sqrt(2) * erfinv(0.9) = 1.6449 sigma
TAIL_QUANTILE = float(np.sqrt(2.0) * erfinv(0.9))


@register(category="Noise")
def add_noise(
    cloud: Cloud,
    *,
    noise: Annotated[Length, Param("Offset that a point's noise reaches or exceeds with 10 % chance, per axis.",
                                   range=(0.0, 1e9), unit="model units")] = Length(0.01),
    seed: Annotated[int, Param("Random seed; the same seed gives the same noise.", range=(0, 2**32 - 1))] = 0,
) -> Cloud:
    """Move every point by Gaussian noise whose value has a 10 % chance of reaching ``noise``.

    Notes
    -----
    The thesis (section 5.2): "The noise value generated is a value that has a 10% chance of being
    equal to or greater than this input noise value." We read "value" as the absolute offset
    along each axis, so sigma = noise / 1.6449 (the two-sided 90 % quantile of N(0, 1)).
    Normals are left unchanged.

    Examples
    --------
    >>> import numpy as np
    >>> from symfilter.plugin import Cloud
    >>> noisy = add_noise(Cloud(np.zeros((100000, 3))), noise=0.01, seed=1)
    >>> round(float(np.mean(np.abs(noisy.points) >= 0.01)), 2)
    0.1
    """
    sigma = noise / TAIL_QUANTILE
    offsets = np.random.default_rng(seed).normal(0.0, sigma, size=cloud.points.shape)
    report = {"sigma": float(sigma), "noise": float(noise), "seed": seed}
    return cloud.replace(points=cloud.points + offsets, meta={**cloud.meta, "report": report})
