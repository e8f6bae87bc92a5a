# SPDX-License-Identifier: BSD-3-Clause
"""measure/edges.py: depth steps that jump, ramp, or are no steps at all (a surface seen obliquely)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from symfilter.measure.edges import flanked_ramp_share, ramp_shares_by_change

FOCAL = 525.0


def box_on_table(ramp_px: int = 0) -> np.ndarray:
    """(100, 120) depth: a table at 1 m and a box face 5 cm nearer (26 pixel widths), its edges ramped
    over ``ramp_px`` pixels by a box filter when given."""
    depth = np.full((100, 120), 1.0)
    depth[30:70, 40:80] = 0.95
    return ndimage.uniform_filter(depth, size=ramp_px) if ramp_px else depth


def test_a_sharp_step_jumps_and_a_smoothed_one_ramps():
    sharp, smooth = box_on_table(), box_on_table(ramp_px=7)
    # the box's 5 cm edges fall in the 40-60 mm bin; no other bin holds a run
    (count, share), *others = ramp_shares_by_change(sharp)
    assert count > 0 and share == 0.0 and all(n == 0 and np.isnan(s) for n, s in others)
    (count, share), *_ = ramp_shares_by_change(smooth)
    assert count > 0 and share == 1.0
    share, steps = flanked_ramp_share(sharp, FOCAL)
    assert steps > 100 and share == 0.0
    share, steps = flanked_ramp_share(smooth, FOCAL)
    assert steps > 100 and share > 0.9


def test_a_surface_seen_obliquely_ramps_but_is_no_step():
    oblique = 1.0 + 0.006 * np.arange(120)[None, :].repeat(100, axis=0)  # 48 mm per 8 px, evenly
    (count, share), *_ = ramp_shares_by_change(oblique)
    assert count > 1000 and share == 1.0  # the plain run test is fooled
    assert flanked_ramp_share(oblique, FOCAL) == (0.0, 0)  # no flat flanks: no step


def test_holes_cut_runs_and_bad_input_is_refused():
    holed = box_on_table(ramp_px=7)
    holed[:, 35:85:3] = 0.0  # a hole every third column across the box's side edges
    holed[:, 36:86:3] = np.nan
    assert flanked_ramp_share(holed, FOCAL)[1] < flanked_ramp_share(box_on_table(ramp_px=7), FOCAL)[1] / 2
    with pytest.raises(ValueError, match="2-D"):
        ramp_shares_by_change(np.zeros((2, 3, 4)))
    with pytest.raises(ValueError, match="focal_px"):
        flanked_ramp_share(box_on_table(), 0.0)


def test_a_step_counts_in_pixel_widths_along_rows_and_columns():
    far = box_on_table(ramp_px=7) * 2.5  # 12.5 cm at 2.5 m: 26 pixel widths, a step
    assert flanked_ramp_share(far, FOCAL)[1] > 100
    shallow = box_on_table(ramp_px=7) + 1.5  # 5 cm at 2.5 m: 10.5 widths, below 15: no step
    assert flanked_ramp_share(shallow, FOCAL) == (0.0, 0)
    across = np.full((100, 120), 1.0)
    across[30:70, :] = 0.95  # edges along the rows: only the columns cross them
    assert ramp_shares_by_change(across)[0][0] == 0 and flanked_ramp_share(across, FOCAL)[1] > 100


def test_flanks_must_be_flat():
    profile = np.r_[0.0025 * np.arange(8), 0.0175 + 0.005 * np.arange(1, 11), 0.0675 + 0.0025 * np.arange(1, 9)]
    sloped = 1.0 + np.tile(profile, (20, 1))  # flanks at half the ramp's slope
    assert flanked_ramp_share(sloped, FOCAL) == (0.0, 0)
    assert flanked_ramp_share(sloped, FOCAL, flatness=1.0)[1] > 0
