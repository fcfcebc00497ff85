"""Outlines cut into runs, and polylines smoothed and resampled."""

import numpy as np
import pytest

from bbcs.outline import outline_runs, smooth_polyline


def test_an_outline_is_cut_where_it_leaves_the_kept_pixels():
    mask = np.zeros((20, 20), bool)
    mask[5:15, 5:15] = True
    keep = np.zeros_like(mask)
    keep[:, 14] = True                                 # only the right edge
    runs = outline_runs(mask, keep)
    assert len(runs) == 1 and set(runs[0][:, 0]) == {14} and len(runs[0]) == 10
    (closed,) = outline_runs(mask, np.ones_like(mask))
    assert (closed[0] == closed[-1]).all()


def test_a_staircase_is_smoothed_onto_its_line_and_resampled_evenly():
    steps = np.array([[i // 2 + (i % 2), i // 2] for i in range(41)], float)   # a 45° staircase, 1-unit steps
    line = smooth_polyline(steps, window=5, spacing=0.5)
    spacing = np.linalg.norm(np.diff(line, axis=0), axis=1)
    assert spacing == pytest.approx(np.full(len(spacing), spacing.mean()), rel=0.02) and spacing.mean() <= 0.5
    inner = line[5:-5]
    assert np.abs(inner[:, 0] - inner[:, 1] - 0.5).max() < 0.15       # on the staircase's mid-line x = y + 0.5
