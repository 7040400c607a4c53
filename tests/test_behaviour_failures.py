"""Calls that fail leave the maps as they were (issue 19, items 4 and 5): a bad motion or a bad
time stamp is refused with a ValueError naming it, before anything is changed, and a yaw is
taken modulo a full turn."""

import math
import re

import numpy as np
import pytest

from baywindow import (
    GlobalElevationMap,
    GlobalMapConfig,
    LocalMapConfig,
    Pose2D,
    SlidingBayWindowMap,
)
from baywindow.synthetic import sequential_cloud

CLOUD = sequential_cloud(20_000)
METHODS = ("transform", "shift")
STATE = ("elevation_layer", "res_col", "res_row", "flags", "stamp", "floor_reach")


def filled(method: str) -> SlidingBayWindowMap:
    bay = SlidingBayWindowMap(LocalMapConfig(compensation=method), floor_max_z=0.1)
    bay.insert(CLOUD, stamp=10.0)
    return bay


def state(bay: SlidingBayWindowMap) -> list:
    return ([getattr(bay, n).copy() for n in STATE]
            + [bay._yaw_acc, bay._yaw_steps, bay._along_acc.copy(), bay._along_steps.copy(),
               bay.stamp_epoch, bay.last_move])


def same(a: list, b: list) -> bool:
    return all(np.array_equal(x, y, equal_nan=True) if isinstance(x, np.ndarray) else x == y
               for x, y in zip(a, b, strict=True))


# ----------------------------------------------------------------- item 4: move
@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize(("delta", "name", "value"), [(Pose2D(1e20, 0.0, 0.0), "x", 1e20),
                                                      (Pose2D(0.0, -2e8, 0.0), "y", -2e8),
                                                      (Pose2D(0.3, 1e9, 0.1), "y", 1e9)])
def test_an_absurd_motion_is_refused_and_changes_nothing(method, delta, name, value):
    bay = filled(method)
    bay.move(Pose2D(0.0, 0.0, 0.3 * bay.step_angle))  # leave some shift remainder behind
    before = state(bay)
    with pytest.raises(ValueError, match=re.escape(f"delta.{name} = {value!r}")):
        bay.move(delta)
    assert same(before, state(bay))
    # and the window still works: a later translation moves the readings as the motion says
    pts = bay.to_points()
    bay.move(Pose2D(0.1, 0.0, 0.0))
    after = bay.to_points()
    assert len(after) > 0.8 * len(pts)
    assert bay.last_move.method == method


@pytest.mark.parametrize("method", METHODS)
def test_non_finite_motion_is_refused_and_changes_nothing(method):
    bay = filled(method)
    before = state(bay)
    # a Pose2D cannot be made non-finite; one smuggled past its checks is refused by move
    for bad in (math.nan, math.inf, -math.inf):
        delta = Pose2D(0.1, 0.0, 0.0)
        object.__setattr__(delta, "yaw", bad)
        with pytest.raises(ValueError, match="yaw"):
            bay.move(delta)
        assert same(before, state(bay))


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("turns", [1, -1, 3])
def test_a_whole_turn_is_no_motion(method, turns):
    bay = filled(method)
    before = state(bay)
    stats = bay.move(Pose2D(0.0, 0.0, turns * 2.0 * math.pi))
    assert stats.method == "none"
    assert same(before[:-1], state(bay)[:-1])


@pytest.mark.parametrize("method", METHODS)
def test_yaw_is_wrapped_before_it_is_applied(method):
    """A turn of 2π + θ moves the window as a turn of θ (to the rounding of 2π + θ, 1e-15)."""
    a, b = filled(method), filled(method)
    theta = 3.0 * a.step_angle
    a.move(Pose2D(0.05, 0.02, theta + 2.0 * math.pi))
    b.move(Pose2D(0.05, 0.02, theta))
    assert a.last_move == b.last_move
    assert a._yaw_acc == pytest.approx(b._yaw_acc, abs=1e-14)
    assert np.array_equal(a.flags, b.flags) and np.array_equal(a.stamp, b.stamp)
    assert np.allclose(a.elevation_layer, b.elevation_layer, atol=1e-6, equal_nan=True)
    assert np.max(np.abs(a.res_col.astype(int) - b.res_col), initial=0) <= 1


# ----------------------------------------------------------------- item 5: stamps
BAD_STAMPS = [1e300, -5.0, math.nan, math.inf, -math.inf, 1e13]


@pytest.mark.parametrize("stamp", BAD_STAMPS)
def test_a_bad_insert_stamp_is_refused_and_changes_nothing(stamp):
    bay = filled("transform")
    before = state(bay)
    with pytest.raises(ValueError, match="stamp"):
        bay.insert(CLOUD[:100] + 0.01, stamp=stamp)
    assert same(before, state(bay))
    per_point = np.full(100, 11.0)
    per_point[7] = stamp
    with pytest.raises(ValueError, match="stamp"):
        bay.insert(CLOUD[:100] + 0.01, stamp=per_point)
    assert same(before, state(bay))


@pytest.mark.parametrize("stamp", BAD_STAMPS)
def test_a_bad_integrate_stamp_is_refused_and_changes_nothing(stamp):
    bay = filled("transform")
    g = GlobalElevationMap(GlobalMapConfig())
    g.integrate(bay, Pose2D(), stamp=1.0)
    before = (g.floor_mm.copy(), g.ceiling_mm.copy(), g.stamp.copy())
    with pytest.raises(ValueError, match="stamp"):
        g.integrate(bay, Pose2D(0.5, 0.0, 0.0), stamp=stamp)
    assert all(np.array_equal(x, y) for x, y in
               zip(before, (g.floor_mm, g.ceiling_mm, g.stamp), strict=True))


def test_good_stamps_still_work_at_both_ends():
    bay = SlidingBayWindowMap(LocalMapConfig())
    bay.insert(CLOUD[:1000], stamp=0.0)
    bay.insert(CLOUD[:1000] + 0.01, stamp=2.0e9)  # a Unix time: the epoch moves on
    assert bay.stamp_epoch is not None and bay.stamp_epoch > 1.9e9
    g = GlobalElevationMap(GlobalMapConfig())
    g.integrate(bay, Pose2D(), stamp=0.0)
    g.integrate(bay, Pose2D(), stamp=2.0e9)
    assert g.stamp.any()
