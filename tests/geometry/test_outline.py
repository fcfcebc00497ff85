"""Outlines cut into runs, and polylines smoothed and resampled."""

import numpy as np
import pytest

from geometry.outline import outline_runs, smooth_polyline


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


def test_convex_outlines_and_the_gap_between_two():
    from geometry.outline import convex_outline, outline_distance
    square = convex_outline(np.array([[0, 0], [2, 0], [2, 2], [0, 2], [1, 1]], float))
    assert len(square) == 4                                        # the inner point is not on the hull
    circle = np.column_stack([np.cos(np.linspace(0, 2 * np.pi, 100)), np.sin(np.linspace(0, 2 * np.pi, 100))])
    assert len(convex_outline(circle, max_vertices=32)) <= 32
    beside = square + [5.0, 0.5]
    assert outline_distance(square, beside) == pytest.approx(3.0)
    assert outline_distance(square, square + [1.0, 1.0]) == 0.0     # overlapping
    assert outline_distance(square, np.array([[1.0, 1.0]])) == 0.0  # a point inside
    assert outline_distance(np.array([[4.0, 1.0]]), square) == pytest.approx(2.0)
    assert outline_distance(np.array([[0.0, 5.0]]), np.array([[3.0, 9.0]])) == pytest.approx(5.0)
