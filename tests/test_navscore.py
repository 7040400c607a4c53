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


def test_false_free_alone_counts_only_the_cells_no_inflation_covers():
    """Two of a box's cells marked free: one beside a cell the map marks occupied (inside any
    costmap's inflation), one with nothing occupied around it (a planner drives into it)."""
    from baywindow.sim.navscore import nav_score
    from baywindow.sim.scene import Scene

    grid = _grid()
    scene = Scene(boxes=np.array([(1.05, -0.15, 0.0, 1.45, 0.15, 0.5)]))
    X, Y = np.meshgrid(grid.xs, grid.ys)
    occ = np.full(X.shape, -1, dtype=np.int8)
    occ[(X < 1.0 + 1e-6) & (np.abs(Y) < 0.55) & (X > 0.15)] = 0   # the floor before the box
    occ[(np.abs(Y - 0.2) < 1e-6) & (X > 1.0) & (X < 1.5)] = 0     # and beside it
    box = (X > 1.05) & (X < 1.45) & (np.abs(Y) < 0.15)
    occ[box & (np.abs(X - 1.1) < 1e-6)] = 100                     # its front column
    beside_hit = (np.abs(X - 1.1) < 1e-6) & (np.abs(Y - 0.1) < 1e-6)
    alone = (np.abs(X - 1.3) < 1e-6) & (np.abs(Y - 0.1) < 1e-6)
    occ[beside_hit] = 0
    occ[alone] = 0
    kw = {"t_end": 0.0, "sensor_poses": np.array([(0.0, 0.0, 0.0)]),
          "sensor_times": np.array([0.0]), "max_range": 4.0, "half_fov": math.radians(60),
          "ceiling_threshold": 1.0, "obstacle_threshold": 0.1}
    m = nav_score(occ, grid, scene, **kw)
    assert m["false_free_cells"] == 2
    assert m["false_free_alone"] == pytest.approx(m["false_free"] / 2, abs=1e-5)
    assert m["false_free_alone"] > 0
    # with an occupied cell diagonally beside it, the second is inside the inflation too
    occ[(np.abs(X - 1.4) < 1e-6) & (np.abs(Y - 0.0) < 1e-6)] = 100
    m2 = nav_score(occ, grid, scene, **kw)
    assert m2["false_free_alone"] == 0 and m2["false_free_cells"] == 2
