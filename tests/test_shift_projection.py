"""The shift compensation against exact re-projection (issue 19, items 1 and 2).

Under the central projection a point's column is where the ray from the robot through it meets
the pane, so a translation changes columns unevenly: shift mode re-bins translations exactly,
and turns by whole columns with an elevation correction that keeps each reading's range."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from baywindow import (
    GlobalElevationMap,
    GlobalMapConfig,
    LocalMapConfig,
    Pose2D,
    SlidingBayWindowMap,
)
from baywindow.synthetic import compact_room, sequential_cloud

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from compensation import shift_step_error, translation_error
from test_motion import LAYERS, scene

ROOM = sequential_cloud(150_000, noise=0.0, room=compact_room())


def window(method: str, **kw) -> SlidingBayWindowMap:
    return SlidingBayWindowMap(LocalMapConfig(compensation=method, **kw))


# ----------------------------------------------------------------- translations
@pytest.mark.parametrize("method", ["shift", "transform"])
def test_a_point_driven_towards_changes_pane(method):
    """(3, 1, 1) seen from the origin projects on the front pane, column 28; 1 m forward it is
    at (2, 1, 1), whose ray meets the left pane in column 6."""
    bay = window(method)
    bay.insert(np.array([[3.0, 1.0, 1.0]]))
    assert bay.cells_of([3.0, 1.0, 1.0]) == [("front", 15, 28)]
    bay.move(Pose2D(1.0, 0.0, 0.0))
    assert bay.last_move.method == method
    pts = bay.to_points()
    assert pts.shape == (1, 3)
    assert np.allclose(pts[0], [2.0, 1.0, 1.0], atol=1e-5)
    assert bay.read_mask("left")[15, 6] and bay.read_count == 1
    # the elevation is the left pane's: n·(p − o)
    left = bay.pane("left")
    assert bay.elevation("left")[15, 6] == pytest.approx(
        float(left.normal @ (np.array([2.0, 1.0, 1.0]) - left.origin)), abs=1e-5)


@pytest.mark.parametrize("forward", [0.3, 1.0])
def test_shift_translation_error_on_a_room(forward):
    """Driving ahead in 5 cm steps: every reading kept is where the motion says (the target is
    0.5 resolution RMS; exact re-binning gives float precision) and in the cell its true
    position projects to."""
    rms, mx, wrong = translation_error("shift", forward, cloud=ROOM)
    assert rms <= 1e-3 and mx <= 1e-3
    assert wrong == 0


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), dx=st.floats(-0.4, 0.4), dy=st.floats(-0.4, 0.4),
       steps=st.integers(0, 4))
def test_shift_translates_as_the_transform_then_turns(seed, dx, dy, steps):
    """A motion with a translation and a yaw of whole steps: shift mode ends as a transform
    window translated, then shifted by whole columns (translation first: R(−yaw)·(p − t))."""
    cloud = scene(seed)
    shift, trans = window("shift"), window("transform")
    shift.insert(cloud)
    trans.insert(cloud)
    yaw = steps * shift.step_angle
    shift.move(Pose2D(dx, dy, yaw))
    trans.move(Pose2D(dx, dy, 0.0))
    if steps:
        trans._shift_factors = shift._shift_factors
        trans._move_shift(0.0, 0.0, yaw)  # the turn alone, on the translated window
    for name in LAYERS:
        assert np.array_equal(getattr(shift, name), getattr(trans, name), equal_nan=True)


def test_an_obstacle_is_integrated_at_its_own_map_cell_all_the_way():
    """A post at (3, 1, 0.5) seen from the origin, then 3.5 m straight ahead in 5 cm steps with
    no new scan: whenever the window still holds it, a global map fed from the window has it in
    the cell of (3, 1) and nowhere else."""
    bay = window("shift", merge_within=0.0)
    bay.insert(np.array([[3.0, 1.0, 0.5]]))
    gcfg = GlobalMapConfig()
    held = 0
    for k in range(1, 71):
        bay.move(Pose2D(0.05, 0.0, 0.0))
        g = GlobalElevationMap(gcfg)
        g.integrate(bay, Pose2D(0.05 * k, 0.0, 0.0), stamp=1.0)
        ext = g.extent  # the map's known cells; their global index is ext's origin + (r, c)
        obstacle = (np.argwhere(g.layer("floor_mm", ext) > 1000 * gcfg.obstacle_threshold)
                    + np.array([ext.row0, ext.col0]))
        if bay.read_count:
            held += 1
            assert obstacle.tolist() == [list(g.cell_of(3.0, 1.0))], k
        else:
            assert len(obstacle) == 0
    assert held >= 20  # it stayed in the window for a metre at least


# ----------------------------------------------------------------- rotations
def test_a_turn_keeps_the_range_of_readings_on_column_rays():
    """Readings on the central rays of their columns (no residual): each shift step moves a
    reading to the next column's central ray, and it keeps its range from the robot exactly,
    whichever pane it enters (the correction of every step)."""
    bay = window("shift", merge_within=0.0)
    c = (np.arange(bay.cols) - 0.5 * (bay.cols - 1)) * bay.resolution
    pts = []
    for p in bay.panes:
        ray = p.origin[:2] + c[:, None] * p.col_axis[:2]
        for frac, z in ((0.6, 0.5), (0.9, 1.0), (1.1, 1.5)):  # before the pane and past it
            pts.append(np.column_stack([frac * ray, np.full(bay.cols, z)]))
    pts = np.concatenate(pts)
    for p in pts:
        bay.insert(p[None, :])
    before = bay.to_points()
    assert len(before) == len(pts)
    for steps in (1, 4, -7):
        start = bay.to_points()
        bay.move(Pose2D(0.0, 0.0, steps * bay.step_angle))
        after = bay.to_points()
        assert len(after) > 0.7 * len(start)
        r0 = np.sort(np.hypot(start[:, 0], start[:, 1]))
        r1 = np.hypot(after[:, 0], after[:, 1])
        # each range found among the ranges before (to float32 elevation precision)
        idx = np.clip(np.searchsorted(r0, r1), 1, len(r0) - 1)
        near = np.minimum(np.abs(r0[idx] - r1), np.abs(r0[idx - 1] - r1))
        assert np.all(near <= 2e-6 * (1 + r1))


@pytest.mark.parametrize(("k", "rms_bound", "max_bound"), [(1, 0.3, 1.2), (10, 2.0, 4.1),
                                                           (30, 3.4, 5.2)])
def test_shift_turn_error_against_exact_reprojection(k, rms_bound, max_bound):
    """k moves of one step angle on a room: the readings kept stand within these distances of
    their exact re-projection (RMS and max, resolutions; measured 0.26/1.1, 1.94/4.0, 3.35/5.1
    — see docs/design-motion.md, where no correction gives 0.61, 5.1, 8.6)."""
    rms, mx = shift_step_error("range", k, cloud=ROOM)
    assert rms <= rms_bound and mx <= max_bound
    # and the window does use that correction by default
    assert rms < shift_step_error("none", k, cloud=ROOM)[0]
    assert rms < shift_step_error("distance", k, cloud=ROOM)[0]


def test_shift_factors_refuse_an_unknown_correction():
    with pytest.raises(ValueError, match="sideways"):
        window("shift").shift_factors("sideways")


def test_the_step_angle_is_the_front_centre_column():
    bay = window("shift", map_resolution=0.05, map_distance=3.0)
    assert bay.step_angle == pytest.approx(2 * math.atan(0.025 / 3.0))
