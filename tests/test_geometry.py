"""Pose2D algebra and the pane geometry of docs/design.md, checked by hand."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from baywindow import LocalMapConfig, Pose2D
from baywindow.geometry import bay_window_panes, cells_per_side, wrap_angle

coord = st.floats(-50, 50, allow_nan=False)
angle = st.floats(-3.14, 3.14, allow_nan=False)
poses = st.builds(Pose2D, coord, coord, angle)


def close(a: Pose2D, b: Pose2D, tol=1e-9):
    return (abs(a.x - b.x) < tol and abs(a.y - b.y) < tol
            and abs(wrap_angle(a.yaw - b.yaw)) < tol)


def test_compose_by_hand():
    a = Pose2D(1.0, 2.0, math.pi / 2)
    b = Pose2D(1.0, 0.0, 0.0)
    c = a.compose(b)
    assert (c.x, c.y, c.yaw) == pytest.approx((1.0, 3.0, math.pi / 2))
    assert close(a.compose(a.inverse()), Pose2D())


@given(poses, poses, poses)
def test_pose_group_laws(a, b, c):
    assert close(a.compose(b).compose(c), a.compose(b.compose(c)), 1e-7)
    assert close(a.compose(a.inverse()), Pose2D(), 1e-9)
    assert close(a.inverse().compose(a), Pose2D(), 1e-9)
    assert close(a.compose(Pose2D.between(a, b)), b, 1e-7)


@given(poses, st.lists(st.tuples(coord, coord, coord), min_size=1, max_size=5))
def test_transform_and_inverse_transform(p, pts):
    pts = np.array(pts)
    back = p.inverse_transform_points(p.transform_points(pts))
    assert np.allclose(back, pts, atol=1e-9)
    m = p.as_matrix()
    hom = np.column_stack([pts[:, :2], np.ones(len(pts))]) @ m.T
    assert np.allclose(p.transform_points(pts)[:, :2], hom[:, :2])
    assert np.array_equal(p.transform_points(pts)[:, 2], pts[:, 2])


def test_pose_rejects_bad_values():
    with pytest.raises(ValueError, match=r"Pose2D\.x"):
        Pose2D(float("nan"), 0, 0)
    with pytest.raises(TypeError, match=r"Pose2D\.yaw"):
        Pose2D(0, 0, "north")


@pytest.mark.parametrize(("res", "cells"), [(0.2, 16), (0.1, 31), (0.05, 61), (0.025, 121)])
def test_table4_grid_sizes(res, cells):
    assert cells_per_side(3.0, res) == cells


def test_panes_by_hand():
    right, front, left = bay_window_panes(LocalMapConfig())
    a = 0.75 * math.pi / 2
    sa, ca = math.sin(a), math.cos(a)
    assert np.allclose(front.origin, [4, 0, 1]) and np.allclose(front.normal, [-1, 0, 0])
    assert np.allclose(front.col_axis, [0, 1, 0])
    assert np.allclose(left.origin, [4 - 1.5 * sa, 1.5 + 1.5 * ca, 1])
    assert np.allclose(left.col_axis, [-sa, ca, 0])
    assert np.allclose(left.normal, [-ca, -sa, 0])
    assert np.allclose(right.origin, [4 - 1.5 * sa, -1.5 - 1.5 * ca, 1])
    assert np.allclose(right.normal, [-ca, sa, 0])
    # the front sector reaches the outer side of its edge columns: 31 cells × 0.1 m / 2
    assert front.azimuth_hi == pytest.approx(math.atan2(1.55, 4.0))
    assert right.azimuth_lo == pytest.approx(-left.azimuth_hi)
    # sectors overlap a little at the hinges (a point there may go to both panes)
    assert left.azimuth_lo < front.azimuth_hi and right.azimuth_hi > front.azimuth_lo
    for p in (right, front, left):
        assert np.isclose(np.linalg.norm(p.normal), 1) and abs(p.normal @ p.col_axis) < 1e-12
        assert -p.normal[:2] @ p.origin[:2] > 0  # the robot is on the inward side


def test_flat_and_square_windows():
    _, _, lft = bay_window_panes(LocalMapConfig(map_angle=0.0))
    assert np.allclose(lft.normal, [-1, 0, 0]) and np.allclose(lft.origin, [4, 3, 1])
    _r, _f, lft = bay_window_panes(LocalMapConfig(map_angle=1.0))
    assert np.allclose(lft.normal, [0, -1, 0]) and np.allclose(lft.origin, [2.5, 1.5, 1])


def test_odometry_delta_and_interpolation():
    from baywindow.motion import interpolate_pose, odometry_delta

    d = odometry_delta(Pose2D(1.0, 1.0, math.pi / 2), Pose2D(1.0, 2.0, math.pi / 2))
    assert (d.x, d.y, d.yaw) == pytest.approx((1.0, 0.0, 0.0))
    a, b = Pose2D(0.0, 0.0, 3.0), Pose2D(2.0, 0.0, -3.0)  # across ±π: the short way round
    mid = interpolate_pose(0.5, 0.0, a, 1.0, b)
    assert mid.x == pytest.approx(1.0)
    assert abs(wrap_angle(mid.yaw - math.pi)) < 1e-9
    assert interpolate_pose(2.0, 1.0, a, 2.0, b) == b
    with pytest.raises(ValueError, match="t0 = t1"):
        interpolate_pose(1.0, 1.0, a, 1.0, b)
    with pytest.raises(TypeError):
        odometry_delta((0, 0, 0), a)
