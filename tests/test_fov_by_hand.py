"""The window's field of view (``clearing: window``) in small hand-built scenes: the polygon's
vertices and the cells it clears, worked out by hand from the rule — each column reaches its
nearest obstacle less one local cell, the polygon crosses the ray between two columns at the
nearer reach, and it returns to the robot across a column that holds nothing."""

import math

import numpy as np
import pytest

from baywindow import Config, GlobalElevationMap, Pose2D, SlidingBayWindowMap
from maphelpers import occ_at

CFG = Config.from_dict({"global_map": {"clearing": "window", "map_resolution": 0.1,
                                       "width": 10.0, "length": 10.0}})
R = CFG.local_map.map_resolution  # 0.1: the pull-back


def _wall(x, y0, y1, step=0.004):
    """Readings of a vertical face at ``x`` from ``y0`` to ``y1``, 0.2–0.9 m high."""
    ys = np.arange(y0, y1 + 1e-9, step)
    zs = np.arange(0.2, 0.91, 0.1)
    Y, Z = np.meshgrid(ys, zs)
    return np.column_stack([np.full(Y.size, x), Y.ravel(), Z.ravel()])


def _window(points):
    bay = SlidingBayWindowMap(CFG.local_map)
    # random order: the neighbour filter (made for scan order) then keeps every reading
    bay.insert(points[np.random.default_rng(0).permutation(len(points))])
    return bay


def _column_azimuth(bay, j, edge=0.0):
    """Azimuth of the front pane's column ``j`` centre (``edge`` −0.5/+0.5: its edges)."""
    c = (j + edge - 0.5 * (bay.cols - 1)) * bay.resolution
    p = bay.pane("front")
    e = p.origin[:2] + c * p.col_axis[:2]
    return math.atan2(e[1], e[0])


def test_a_wall_is_reached_less_one_cell_and_the_cell_before_it_stays_unknown():
    """A face at x = 3.06: straight ahead the reach is 3.06 − 0.1 = 2.96 m, so the cell centred
    at x = 2.9 is free, the one at 3.0 (its centre beyond 2.96, no reading in it) unknown, and
    the one at 3.1 (the readings) occupied."""
    bay = _window(_wall(3.06, -0.6, 0.6))
    g = GlobalElevationMap(CFG.global_map)
    (_, front, _) = g.field_of_view(bay, Pose2D())
    ranges = np.hypot(front[1:, 0], front[1:, 1])
    az = np.arctan2(front[1:, 1], front[1:, 0])
    centre = np.argmin(np.where(ranges > 0.01, np.abs(az), np.inf))  # not the robot's vertex
    assert ranges[centre] * math.cos(az[centre]) == pytest.approx(2.96, abs=2e-3)
    g.integrate(bay, Pose2D())
    for x in (0.5, 1.5, 2.5, 2.9):
        assert occ_at(g, x, 0.0) == 0, x
    assert occ_at(g, 3.0, 0.0) == -1
    assert occ_at(g, 3.1, 0.0) == 100


def test_between_a_near_column_and_a_far_one_the_polygon_crosses_at_the_nearer_reach():
    """A post 1.5 m ahead that fills only the centre column, the wall at 3.06 m in the columns
    beside it: on the ray between the post's column and its neighbour the polygon's vertex lies
    at the post's reach, 1.5 − 0.1 = 1.4 m, not at the wall's."""
    bay = _window(np.concatenate([_wall(3.06, -0.6, 0.6),
                                  _wall(1.5, -0.012, 0.012, step=0.002)]))
    j = bay.cols // 2
    g = GlobalElevationMap(CFG.global_map)
    (_, front, _) = g.field_of_view(bay, Pose2D())
    verts = front[1:]
    az = np.arctan2(verts[:, 1], verts[:, 0])
    rng = np.hypot(verts[:, 0], verts[:, 1])
    for edge in (-0.5, 0.5):
        on_ray = np.abs(az - _column_azimuth(bay, j, edge)) < 1e-6
        assert on_ray.any()
        assert rng[on_ray] == pytest.approx(1.4 / math.cos(_column_azimuth(bay, j, edge)),
                                            abs=2e-3)


def test_the_polygon_returns_to_the_robot_across_an_empty_column():
    """Readings in the columns either side of the centre one but none in it: the polygon goes
    back to the robot between them, so nothing behind the empty column is cleared."""
    bay = _window(_wall(3.06, -0.6, 0.6))
    j = bay.cols // 2
    lo, hi = _column_azimuth(bay, j, -0.5), _column_azimuth(bay, j, 0.5)
    # empty the front pane's centre column (through the layers, as a sensor that never swept
    # it would have left it)
    bay.elevation_layer[:, 1, j] = np.nan
    bay.flags[:, 1, j] = 0
    assert bay.read_mask("front")[:, j].sum() == 0 and bay.read_mask("front")[:, j + 1].any()
    g = GlobalElevationMap(CFG.global_map)
    (_, front, _) = g.field_of_view(bay, Pose2D())
    verts = front[1:]
    at_robot = np.flatnonzero(np.all(verts == 0.0, axis=1))
    assert at_robot.size >= 1
    az = np.arctan2(verts[:, 1], verts[:, 0])
    k = at_robot[0]
    assert az[k - 1] < lo + 1e-9 and az[k + 1] > hi - 1e-9
    g.integrate(bay, Pose2D())
    # a cell 2.5 m out on the empty column's ray: not cleared
    assert occ_at(g, 2.5, 0.0) == -1
    assert occ_at(g, 2.5, 0.2) == 0
