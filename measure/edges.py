# SPDX-License-Identifier: BSD-3-Clause
"""How a depth camera draws depth edges: whether its depth steps jump from one pixel to the next (a
Kinect, a ray-traced scan) or ramp over several pixels (a stereo camera's edge-preserving filter).

Both measures walk along the rows (and, for the second, the columns) of a depth image (h, w) in
metres, 0 or NaN where there is no depth. A *run* is a stretch of consecutive valid pixels; it ramps
when its largest single-pixel step is less than ``step_share`` of its whole depth change.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

#: Changes (metres) over a run of 8 pixels by which :func:`ramp_shares_by_change` bins the runs.
CHANGE_BINS = (0.04, 0.06, 0.10, 0.20, 0.40)


def _valid(depth: np.ndarray) -> np.ndarray:
    depth = np.asarray(depth, dtype=np.float64)
    if depth.ndim != 2:
        raise ValueError(f"a depth image is 2-D (h, w): shape {depth.shape}")
    return np.where(np.isfinite(depth) & (depth > 0), depth, np.nan)


def ramp_shares_by_change(depth: np.ndarray, bins: Sequence[float] = CHANGE_BINS, run: int = 8,
                          step_share: float = 0.3) -> list[tuple[int, float]]:
    """For each bin ``[bins[i], bins[i + 1])`` of depth change over a run of ``run`` pixels along the rows:
    how many runs changed that much, and the share of them that ramp; (len(bins) - 1) pairs, share NaN
    for an empty bin. A surface seen obliquely ramps too: see :func:`flanked_ramp_share`."""
    windows = sliding_window_view(_valid(depth), run, axis=1).reshape(-1, run)
    windows = windows[~np.isnan(windows).any(axis=1)]
    change = np.abs(windows[:, -1] - windows[:, 0])
    steepest = np.abs(np.diff(windows, axis=1)).max(axis=1)
    out = []
    for low, high in zip(bins[:-1], bins[1:]):
        chosen = (change >= low) & (change < high)
        count = int(np.count_nonzero(chosen))
        out.append((count, float(np.mean(steepest[chosen] < step_share * change[chosen])) if count else float("nan")))
    return out


def flanked_ramp_share(depth: np.ndarray, focal_px: float, run: int = 10, flank: int = 4,
                       change_widths: tuple[float, float] = (15.0, 60.0), flatness: float = 0.25,
                       step_share: float = 0.3) -> tuple[float, int]:
    """Share of the depth steps that ramp, and how many steps there are, along rows and columns.

    A step is a run of ``run`` pixel-to-pixel steps (``run + 1`` pixels) whose depth changes by
    ``change_widths`` pixel widths (depth / ``focal_px``, at the run's far end; one focal length for rows
    and columns) between two flanks of ``flank`` steps on either side, each flatter than
    ``flatness`` of the run's mean slope: a table seen at a grazing angle has an even slope and no
    flat flanks, so unlike :func:`ramp_shares_by_change` this does not count it. Share 0.0 without steps.
    """
    if not focal_px > 0:
        raise ValueError(f"focal_px must be > 0: {focal_px}")
    image = _valid(depth)
    span = run + 2 * flank + 1
    ramped = steps = 0
    for lines in (image, image.T):
        count = lines.shape[1] - span + 1  # windows per line, each cell taken as a shifted slice (no copies)
        if count <= 0:
            continue
        at = lambda k: lines[:, k:k + count]  # noqa: E731 - pixel k of every window
        holes = np.concatenate([np.zeros((len(lines), 1)), np.cumsum(np.isnan(lines), axis=1)], axis=1)
        whole = holes[:, span:span + count] == holes[:, :count]
        start, end = at(flank), at(flank + run)
        with np.errstate(invalid="ignore"):  # NaN windows are not whole and count for nothing
            change = np.abs(end - start)
            widths = change * focal_px / np.maximum(start, end)
            slope = change / run
            flat = ((np.abs(start - at(0)) / flank < flatness * slope)
                    & (np.abs(at(span - 1) - end) / flank < flatness * slope))
            step = whole & (widths > change_widths[0]) & (widths < change_widths[1]) & flat
            jumps = np.abs(np.diff(lines, axis=1))
            steepest = jumps[:, flank:flank + count]
            for k in range(1, run):  # the run's largest single step
                steepest = np.maximum(steepest, jumps[:, flank + k:flank + k + count])
            steps += int(np.count_nonzero(step))
            ramped += int(np.count_nonzero(step & (steepest < step_share * change)))
    return (ramped / steps if steps else 0.0), steps
