# SPDX-License-Identifier: BSD-3-Clause
import numpy as np
import pytest

from symfilter.filters import add_noise
from symfilter.filters.add_noise import TAIL_QUANTILE
from symfilter.plugin import Cloud


def test_ten_percent_of_offsets_reach_the_noise_value():
    cloud = Cloud(np.zeros((200_000, 3)))
    offsets = np.abs(add_noise(cloud, noise=0.02, seed=4).points)
    assert np.mean(offsets >= 0.02) == pytest.approx(0.10, abs=0.003)
    assert TAIL_QUANTILE == pytest.approx(1.6449, abs=1e-4)


def test_seeded_and_deterministic():
    cloud = Cloud(np.zeros((100, 3)))
    a, b, c = (add_noise(cloud, noise=0.1, seed=s).points for s in (1, 1, 2))
    assert np.array_equal(a, b) and not np.array_equal(a, c)

