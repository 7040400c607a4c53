"""The omnidirectional local map: assignment against the reference, ring-buffer shifting,
and no drift over a long drive."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import reference as ref
from baywindow import GlobalMapConfig, LocalMapConfig, OmniMap, Pose2D


def make(res=0.1, **g):
    return OmniMap(LocalMapConfig(map_resolution=res), GlobalMapConfig(**g))


def test_floor_and_ceiling_by_hand():
    omni = make(base_height=0.2)
    omni.insert(np.array([[1.0, 0.0, 0.3], [0.0, 1.0, 1.1], [0.5, 0.5, -0.2]]), Pose2D())
    f, c = omni.floor, omni.ceiling
    assert f[15, 25] == pytest.approx(0.5)   # height 0.3 + 0.2 above the floor
    assert c[25, 15] == pytest.approx(0.7)   # ceiling 2.0 − (1.1 + 0.2)
    assert f[20, 20] == pytest.approx(0.0)
    assert omni.nbytes == 2 * 31 * 31 * 4


@pytest.mark.twin
@given(st.integers(0, 2**32 - 1), st.integers(1, 2000), st.floats(-3.1, 3.1),
       st.floats(-5, 5), st.floats(-5, 5))
def test_insert_matches_reference(seed, n, yaw, x, y):
    omni = make()
    rng = np.random.default_rng(seed)
    pts = np.column_stack([rng.uniform(-2, 2, n), rng.uniform(-2, 2, n),
                           rng.uniform(-0.3, 2.3, n)])
    pose = Pose2D(x, y, yaw)
    omni.insert(pts, pose)
    f, c = ref.omni_insert(omni, pts, pose)
    assert np.array_equal(omni.floor, f, equal_nan=True)
    assert np.array_equal(omni.ceiling, c, equal_nan=True)


@given(st.integers(0, 2**32 - 1), st.floats(-4, 4), st.floats(-4, 4))
def test_shift_keeps_what_stays_and_drops_what_leaves(seed, dx, dy):
    omni = make()
    rng = np.random.default_rng(seed)
    pts = np.column_stack([rng.uniform(-1.6, 1.6, 400), rng.uniform(-1.6, 1.6, 400),
                           rng.uniform(0, 0.9, 400)])
    omni.insert(pts, Pose2D())
    before = omni.to_points()
    omni.move_to(Pose2D(dx, dy, 0.3))
    after = omni.to_points()
    cx, cy = omni.center
    assert abs(cx - dx) <= 0.05 + 1e-9 and abs(cy - dy) <= 0.05 + 1e-9
    half = 0.5 * 30 * 0.1 + 1e-9
    stays = (np.abs(before[:, 0] - cx) <= half) & (np.abs(before[:, 1] - cy) <= half)
    key = lambda a: a[np.lexsort(a.T[::-1])]  # noqa: E731
    assert after.shape == (stays.sum(), 3)
    assert np.allclose(key(after), key(before[stays]), atol=1e-9)


def test_no_drift_over_a_hundred_metres():
    omni = make()
    step = 0.0371                    # odometry steps that are no multiple of the cell
    n = int(100.0 / step)
    landmark = None
    checked = 0
    for k in range(1, n + 1):
        pose = Pose2D(k * step, 0.01 * math.sin(k / 50.0), 0.0)
        omni.move_to(pose)
        if k % 97 == 1:  # a new static landmark, 30 cm high, ahead of the robot now and then
            omni.clear()
            landmark = np.array([pose.x + 1.0, pose.y + 0.4])
            local = Pose2D.between(pose, Pose2D(*landmark, 0.0))
            omni.insert(np.array([[local.x, local.y, 0.3]]), pose)
        cell = omni.cell_of(*landmark)
        pts = omni.to_points()
        if cell is None:  # it has left the grid: dropped, not wrapped round to the far side
            assert len(pts) == 0
            continue
        # the reading is still in the cell that holds its world position
        assert omni.floor[cell] == pytest.approx(0.3)
        assert len(pts) == 1
        assert np.all(np.abs(pts[0, :2] - landmark) <= 0.05 + 1e-9)
        checked += 1
    assert checked > n // 3
    # the centre is the start plus a whole number of cells, within half a cell of the robot
    cx, _cy = omni.center
    assert abs(cx - n * step) <= 0.05 + 1e-9
    cells = (cx - step) / 0.1
    assert abs(cells - round(cells)) < 1e-9


def test_bad_input_leaves_the_map_alone():
    omni = make()
    omni.insert(np.array([[1.0, 0.0, 0.3]]), Pose2D())
    snap = (omni.floor_layer.copy(), omni.ceiling_layer.copy(), omni.center)
    with pytest.raises(ValueError, match="shape"):
        omni.insert(np.zeros((3, 2)), Pose2D(5, 5, 0))
    with pytest.raises(TypeError, match="Pose2D"):
        omni.insert(np.zeros((3, 3)), (5, 5, 0))
    assert np.array_equal(omni.floor_layer, snap[0], equal_nan=True)
    assert omni.center == snap[2]
    assert omni.insert(np.array([[np.nan, 0, 0], [1e4, 0, 0]]), Pose2D()) == 0
    assert omni.last_insert.nonfinite == 1 and omni.last_insert.too_far == 1


@given(st.integers(0, 2**32 - 1), st.floats(-3.1, 3.1), st.floats(-2, 2), st.floats(-2, 2))
def test_readings_land_in_the_cell_of_their_map_position_off_the_cell_grid(seed, yaw, x, y):
    """The grid centre snaps to whole cells from its anchor, so at most poses the robot stands
    off the centre by a sub-cell offset: every reading must still land in the cell that holds
    its own map position (worked out with the pose, not the kernel's offset), and every
    filled cell centre lies within half a cell of a reading."""
    omni = make()
    omni.move_to(Pose2D(0.013, -0.021, 0.0))  # anchor off the robot's later positions
    pose = Pose2D(x, y, yaw)
    rng = np.random.default_rng(seed)
    n = 50
    pts = np.column_stack([rng.uniform(-1.4, 1.4, n), rng.uniform(-1.4, 1.4, n),
                           rng.uniform(-0.1, 0.5, n)])
    omni.insert(pts, pose)
    keep, _, _ = ref.neighbour_filter(pts, 0.05, omni.config.max_range)
    pts = pts[keep]
    cx, cy = omni.center
    off = (pose.x - cx, pose.y - cy)
    assert max(abs(off[0]), abs(off[1])) <= 0.05 + 1e-9
    world = pose.transform_points(pts)
    height = pts[:, 2] + omni.global_config.base_height
    floor = omni.floor
    kept = 0
    for p, h in zip(world, height, strict=True):
        cell = omni.cell_of(p[0], p[1])
        if cell is None:
            continue
        # nearest to a cell edge than float rounding: either cell is right
        fx = (p[0] - cx) / 0.1 % 1.0
        fy = (p[1] - cy) / 0.1 % 1.0
        if min(abs(fx - 0.5), abs(fy - 0.5)) < 1e-9:
            continue
        assert np.isfinite(floor[cell]) and floor[cell] >= h - 1e-6
        kept += 1
    centres = omni.to_points()
    for c in centres:
        d = np.abs(world[:, :2] - c[:2])
        assert np.any(np.all(d <= 0.05 + 1e-9, axis=1))
    assert len(centres) <= kept or kept == 0


def test_the_sub_cell_offset_by_hand():
    """Anchored at the origin, the robot at (0.14, 0.03) facing +y: the grid centre snaps to
    (0.1, 0.0), 4 cm and 3 cm off the robot. A point 0.5 m ahead and 4 cm right of the robot
    is at map (0.18, 0.53): 0.08 m and 0.53 m from the centre, logical cell (20, 16). The
    offset taken the wrong way round would put it 0.00 m across: cell (20, 15)."""
    omni = make()
    omni.move_to(Pose2D())
    omni.insert(np.array([[0.5, -0.04, 0.3]]), Pose2D(0.14, 0.03, math.pi / 2))
    assert omni.center == pytest.approx((0.1, 0.0))
    assert omni.cell_of(0.18, 0.53) == (20, 16)
    assert np.argwhere(np.isfinite(omni.floor)).tolist() == [[20, 16]]
