"""The neighbour filter worked out by hand (issue 19, item 7: mutants of the filter must die by a
behaviour test, not only by the comparison with the numpy twin)."""

import numpy as np
import pytest

from baywindow import LocalMapConfig, SlidingBayWindowMap
from baywindow.grids import _kernels as K


def line(n, spacing, start=(3.0, -0.5, 1.0)):
    """``n`` points round and round a tilted circle of radius 1 m centred on ``start`` (all
    three coordinates vary), each ``spacing`` metres (chord) from the one before: a path whose
    every stretch of ``m`` steps spans a chord of ``2·sin(m·θ/2)``, so the filter keeps every
    ``k``-th point however long the path."""
    theta = 2.0 * np.arcsin(spacing / 2.0)
    a = theta * np.arange(n)
    e1 = np.array([0.0, 1.0, 0.0])
    e2 = np.array([0.6, 0.0, 0.8])
    return np.asarray(start) + np.cos(a)[:, None] * e1 + np.sin(a)[:, None] * e2


@pytest.mark.parametrize("n", [7, 1000, 4 * 2048 + 5, 4 * 2048 * 4 + 3])
@pytest.mark.parametrize(("spacing", "every"), [(0.03, 2), (0.02, 3), (0.06, 1), (0.012, 5)])
def test_a_line_keeps_every_kth_point(n, spacing, every):
    """Points ``spacing`` apart with a radius of 0.05 m: kept are the first and then each point
    at least 0.05 m from the last kept one — every ``ceil(0.05 / spacing)``-th. Long lines run
    as four chains mended afterwards: the same result."""
    keep = np.empty(n, dtype=np.int64)
    n_kept, n_nonfinite, n_far = K.neighbour_filter(line(n, spacing), 0.05, 30.0, keep)
    assert (n_nonfinite, n_far) == (0, 0)
    assert keep[:n_kept].tolist() == list(range(0, n, every))


def test_far_and_non_finite_points_are_dropped_and_counted():
    pts = line(40, 0.06, start=(0.0, 0.0, 0.0))
    pts[5] = [31.0, 0.0, 0.0]      # 31 m: past max_range = 30
    pts[6] = [29.9, 0.0, 0.0]      # inside
    pts[9] = [np.nan, 0.0, 0.0]
    pts[12] = [0.0, np.inf, 0.0]
    keep = np.empty(len(pts), dtype=np.int64)
    n_kept, n_nonfinite, n_far = K.neighbour_filter(pts, 0.05, 30.0, keep)
    assert (n_nonfinite, n_far) == (2, 1)
    assert keep[:n_kept].tolist() == [i for i in range(40) if i not in (5, 9, 12)]


@pytest.mark.parametrize("n", [50, 40_000])
def test_insert_filters_a_line_before_it_assigns(n):
    """Through ``insert`` (blocks of 32768 points, the filter's state carried across): a line
    with 3 cm spacing keeps every other point."""
    bay = SlidingBayWindowMap(LocalMapConfig())
    bay.insert(line(n, 0.03))
    assert bay.last_insert.filtered == n - len(range(0, n, 2))
