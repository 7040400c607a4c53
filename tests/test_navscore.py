"""The scoring's reference of what a sensor on the path saw, by hand."""

import math

import numpy as np
import pytest

from baywindow.sim.navscore import Grid, planes_of, swept_visibility, visibility


def _grid(res=0.1, n=80):
    xs = (np.arange(n) - n // 2) * res
    return Grid(xs, xs.copy(), res)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_swept_fan_sees_its_wedge_and_stops_at_the_first_obstacle(seed):
    rng = np.random.default_rng(seed)
    grid = _grid()
    blocked = np.zeros((grid.ys.size, grid.xs.size), dtype=bool)
    wall_x = rng.uniform(1.5, 2.5)
    blocked[:, grid.index(np.array([wall_x]), np.array([0.0]))[1][0]] = True
    a0, a1 = sorted(rng.uniform(-0.6, 0.6, 2))
    sx, sy = rng.uniform(-0.3, 0.3, 2)
    seen = swept_visibility(blocked, grid, np.array([(sx, sy, a0, a1, 0.0)]), 3.5) >= 0
    X, Y = np.meshgrid(grid.xs, grid.ys)
    az = np.arctan2(Y - sy, X - sx)
    d = np.hypot(X - sx, Y - sy)
    # a cell is crossed by a ray of the wedge if its centre lies within half a diagonal of it
    pad = 0.75 * grid.resolution / np.maximum(d, 1e-9) + math.radians(0.5)
    inside = (az > a0 + pad) & (az < a1 - pad) & (d > 0.3) & (X < wall_x - 0.15)
    outside = ((az < a0 - pad) | (az > a1 + pad)) & (d > 0.5)
    assert seen[inside].all()
    assert not seen[outside].any()
    assert not seen[X > wall_x + 0.15].any()   # behind the wall
    assert seen[blocked & (np.abs(az - 0.5 * (a0 + a1)) < 0.05) & (d < 3.0)].any()


def test_the_swept_reference_is_narrower_than_the_field_of_view():
    """A sensor whose planes swept only 10° of its ±60° sees less than the field of view says."""
    grid = _grid()
    blocked = np.zeros((grid.ys.size, grid.xs.size), dtype=bool)
    fov = visibility(blocked, grid, np.array([(0.0, 0.0, 0.0)]), 3.0, math.radians(60)) >= 0
    planes = planes_of(np.zeros((3, 2)), np.radians([0.0, 5.0, 10.0]), np.array([0, 0.1, 0.2]))
    swept = swept_visibility(blocked, grid, planes, 3.0) >= 0
    assert (swept & ~fov).sum() == 0
    assert 3 * swept.sum() < fov.sum()


def test_planes_of_links_consecutive_scans_only():
    planes = planes_of(np.zeros((3, 2)), np.array([0.1, 0.2, 0.3]), np.array([0.0, 0.1, 1.0]))
    assert planes[:, 3].tolist() == [0.2, 0.2, 0.3]   # the third scan came 0.9 s later
    with pytest.raises(ValueError, match="one of each per scan"):
        planes_of(np.zeros((2, 2)), np.zeros(3), np.zeros(3))
