"""The global floor/ceiling maps: kernels against the reference, worked cases, occupancy."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import reference as ref
from baywindow import (
    Config,
    GlobalElevationMap,
    GlobalMapConfig,
    LocalMapConfig,
    OmniMap,
    Pose2D,
    SlidingBayWindowMap,
)
from baywindow.grids import _kernels as K
from baywindow.grids.tiles import TILE, TILE_SHIFT
from maphelpers import layer_at, occ_at


def wall_cloud(x=3.0, y_half=1.0, top=1.0, step=0.02):
    """A wall across the robot's path at distance x, from the floor up to `top`."""
    ys, zs = np.meshgrid(np.arange(-y_half, y_half + 1e-9, step), np.arange(0.0, top, step))
    return np.column_stack([np.full(ys.size, x), ys.ravel(), zs.ravel()])


@given(st.integers(0, 2**32 - 1), st.integers(0, 1500), st.sampled_from([0.1, 0.2]),
       st.booleans())
def test_field_of_view_matches_reference(seed, n, res, with_floor_reach):
    """The field-of-view kernel against its numpy twin, on random readings: walls, floor and
    things above the ceiling threshold, with and without kept floor reaches."""
    from baywindow.grids import _bay_kernels as BK

    rng = np.random.default_rng(seed)
    cfg = Config()
    bay = SlidingBayWindowMap(LocalMapConfig(map_resolution=res),
                              floor_max_z=0.1 if with_floor_reach else None)
    pts = np.column_stack([rng.uniform(0.3, 6, n), rng.uniform(-5, 5, n),
                           rng.choice([0.0, 0.05, 0.5, 1.5, 2.4], n) + rng.normal(0, 0.01, n)])
    bay.insert(pts[rng.permutation(n)])
    out = np.empty((3, 3 * bay.cols, 2))
    counts = np.zeros(3, dtype=np.int64)
    g = cfg.global_map
    BK.bay_column_vertices(bay._geom, bay.config.map_elevation, bay.resolution,
                           bay.elevation_layer, bay.res_col, bay.res_row, bay.has_residuals,
                           bay.flags, bay.floor_reach, g.base_height, g.obstacle_threshold,
                           g.ceiling_threshold, out, counts)
    expected = ref.column_vertices(bay, bay.floor_reach, g.base_height, g.obstacle_threshold,
                                   g.ceiling_threshold)
    for k in range(3):
        assert counts[k] == len(expected[k])
        assert np.allclose(out[k, :counts[k]], expected[k], rtol=0, atol=1e-9)


class DenseGrid:
    """Plain dense layers over a configuration's bound, for the kernels' tests."""

    def __init__(self, cfg):
        box = GlobalElevationMap(cfg).extent
        self.shape, self.x0, self.y0 = box.shape, box.x0, box.y0
        self.floor_mm = np.full(box.shape, K.UNKNOWN_MM, dtype=np.int16)
        self.ceiling_mm = np.full(box.shape, K.UNKNOWN_MM, dtype=np.int16)
        self.stamp = np.zeros(box.shape, dtype=np.uint16)


#: The previous releases' free space: the window's field of view at each integration.
WINDOW = Config.from_dict({"global_map": {"clearing": "window"}})


def test_open_floor_is_free_to_the_farthest_floor_reading():
    """In the open (no wall behind), only the floor shows free space: with the window's floor
    reach the field of view runs out to the farthest floor reading, less a cell; without it,
    to the nearest, the only one the floor row of a vertical pane keeps. A thin post stops it."""
    c = WINDOW  # the window's field of view (clearing: window)
    xs, ys = np.meshgrid(np.linspace(0.8, 4.5, 80), np.linspace(-0.6, 0.6, 25))
    floor = np.column_stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)])
    post = np.column_stack([np.full(30, 2.0), np.zeros(30), np.linspace(0.0, 0.6, 30)])
    cloud = np.concatenate([floor, post])
    g = GlobalElevationMap(c.global_map)
    bay = SlidingBayWindowMap(c.local_map, floor_max_z=c.global_map.obstacle_threshold)
    bay.insert(cloud)
    g.integrate(bay, Pose2D())
    for x, y in ((1.2, 0.2), (2.4, 0.4), (3.2, 0.4), (4.2, 0.4)):
        assert occ_at(g, x, y) == 0
    assert occ_at(g, 2.0, 0.0) == 100
    assert occ_at(g, 3.0, 0.0) == -1   # behind the post (its column stops at it)
    g2 = GlobalElevationMap(c.global_map)
    near = SlidingBayWindowMap(c.local_map)
    near.insert(cloud)
    g2.integrate(near, Pose2D())
    assert occ_at(g2, 2.4, 0.4) == -1
    # a window that calls floor something else than this map does: its reach is not used
    g3 = GlobalElevationMap(c.global_map)
    other = SlidingBayWindowMap(c.local_map, floor_max_z=0.3)
    other.insert(cloud)
    g3.integrate(other, Pose2D())
    assert occ_at(g3, 2.4, 0.4) == -1


@pytest.mark.parametrize(("res", "cells"), [(0.4, 51), (0.2, 101), (0.1, 201), (0.05, 401)])
def test_table5_bound_and_tiled_memory(res, cells):
    """The dissertation's 20 m square (table 5) as a bound: its cell counts; seen whole, it
    takes the tiles over it, 8 bytes a cell (four layers); seen not at all, nothing."""
    g = GlobalElevationMap(GlobalMapConfig(map_resolution=res, width=20.0, length=20.0))
    assert g.shape == (cells, cells) and g.tiles == 0 and g.nbytes == 0
    xs = (np.arange(cells) - cells // 2) * res
    x, y = np.meshgrid(xs, xs)
    g.assign_points(np.column_stack([x.ravel(), y.ravel(), np.full(x.size, 0.5)]))
    side = len({int(v) >> TILE_SHIFT for v in range(-(cells // 2), cells // 2 + 1)})
    assert g.tiles == side * side
    assert g.nbytes == g.tiles * TILE * TILE * 10
    assert (g.occupancy() == 100).all()
    assert g.outside == 0


def test_cells_and_positions_by_hand():
    g = GlobalElevationMap(GlobalMapConfig())  # unbounded
    assert g.cell_of(0.0, 0.0) == (0, 0)
    assert g.cell_of(1.0, 0.0) == (0, 5)  # x → column
    assert g.cell_of(0.0, 1.0) == (5, 0)  # y → row
    assert g.cell_of(10.0, -10.0) == (-50, 50)
    assert g.cell_of(-0.1, -0.1) == (0, 0) and g.cell_of(-0.1001, 0.0) == (0, -1)
    assert g.cell_of(5e5, 4e6) == (20_000_000, 2_500_000)
    assert g.position_of(5, 0) == pytest.approx((0.0, 1.0))
    assert g.position_of(-50, 50) == pytest.approx((10.0, -10.0))
    bounded = GlobalElevationMap(GlobalMapConfig(width=20.0, length=20.0))
    assert bounded.cell_of(10.0, -10.0) == (-50, 50)
    assert bounded.cell_of(10.2, 0.0) is None
    with pytest.raises(TypeError, match="integer"):
        g.position_of(1.5, 0)


@given(st.floats(-1e6, 1e6), st.floats(-1e6, 1e6), st.sampled_from([0.05, 0.2, 0.4]))
def test_cell_and_position_agree(x, y, res):
    g = GlobalElevationMap(GlobalMapConfig(map_resolution=res))
    cell = g.cell_of(x, y)
    cx, cy = g.position_of(*cell)
    tol = res / 2 + 1e-9 * max(1.0, abs(x), abs(y))
    assert abs(cx - x) <= tol and abs(cy - y) <= tol
    assert g.cell_of(cx, cy) == cell


def random_polygon(rng, n):
    """A star-shaped polygon around a random centre (often non-convex)."""
    c = rng.uniform(-8, 8, 2)
    ang = np.sort(rng.uniform(0, 2 * np.pi, n))
    rad = rng.uniform(0.2, 5, n)
    return c + np.column_stack([rad * np.cos(ang), rad * np.sin(ang)])


@given(st.integers(0, 2**32 - 1), st.integers(3, 60), st.sampled_from([0.05, 0.2, 0.4]))
def test_fill_polygon_matches_reference(seed, n, res):
    g = DenseGrid(GlobalMapConfig(map_resolution=res, width=20.0, length=20.0))
    poly = random_polygon(np.random.default_rng(seed), n)
    n_set = K.fill_polygon(g.floor_mm, g.stamp, poly, n, g.x0, g.y0, res, np.int16(0),
                           np.uint16(7))
    expected = ref.fill_polygon(g.shape, poly, g.x0, g.y0, res)
    assert np.array_equal(g.floor_mm == 0, expected)
    assert n_set == expected.sum()
    assert np.array_equal(g.stamp == 7, expected)


def test_fill_polygon_by_hand():
    g = DenseGrid(GlobalMapConfig(map_resolution=1.0, width=10, length=10))
    # a 2 m × 2 m square from (0, 0) to (2, 2): centres x ∈ {0, 1}, y ∈ {0, 1} are inside
    # (the crossing rule includes the left/bottom edges and excludes the right/top ones)
    sq = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]])
    K.fill_polygon(g.floor_mm, g.stamp, sq, 4, g.x0, g.y0, 1.0, np.int16(0), np.uint16(0))
    assert sorted(zip(*np.nonzero(g.floor_mm == 0), strict=True)) == [(5, 5), (5, 6), (6, 5),
                                                                      (6, 6)]


@given(st.integers(0, 2**32 - 1), st.integers(0, 3000), st.booleans(), st.booleans())
def test_global_assign_matches_reference(seed, n, overwrite, rays):
    cfg = GlobalMapConfig(map_resolution=0.2, width=20.0, length=20.0)
    g = DenseGrid(cfg)
    rng = np.random.default_rng(seed)
    g.floor_mm[:] = rng.integers(-32768, 1500, g.shape, dtype=np.int16)
    g.ceiling_mm[:] = rng.integers(-32768, 1500, g.shape, dtype=np.int16)
    pts = np.column_stack([rng.uniform(-11, 11, n), rng.uniform(-11, 11, n),
                           rng.uniform(-0.5, 2.5, n)])
    pts[rng.random(n) < 0.02] = np.nan
    thr = (0.1, 0.1) if rays else (-np.inf, -np.inf)
    exp_f, exp_c = ref.global_assign(pts, g.shape, g.x0, g.y0, 0.2, 1.0, 2.0, g.floor_mm,
                                     g.ceiling_mm, overwrite, *thr)
    K.global_assign(pts, n, g.floor_mm, g.ceiling_mm, g.stamp, g.x0, g.y0, 0.2, 1.0, 2.0,
                    overwrite, np.uint16(1), *thr)
    assert np.array_equal(g.floor_mm, exp_f) and np.array_equal(g.ceiling_mm, exp_c)


def test_wall_in_front_clears_the_way_and_is_occupied():
    c = WINDOW  # the window's field of view (clearing: window)
    bay = SlidingBayWindowMap(LocalMapConfig(merge_within=0.0))  # the tie rule, below
    bay.insert(wall_cloud())
    g = GlobalElevationMap(c.global_map)
    g.integrate(bay, Pose2D())
    occ = g.occupancy()
    assert occ.dtype == np.int8 and set(np.unique(occ)) <= {-1, 0, 100}
    for x in (0.4, 1.0, 2.0, 2.6):        # between the robot and the wall: free
        assert occ_at(g, x, 0.0) == 0
    for y in (-0.8, 0.0, 0.8):            # the wall: occupied, its height kept
        assert occ_at(g, 3.0, y) == 100
    # the wall's top row, z = 0.98, shares window row 15 (z 0.95–1.05) with z = 0.96 at the
    # same elevation: a tie, won by the reading nearer the cell centre (0.98)
    assert layer_at(g, "floor", 3.0, 0.0) == pytest.approx(0.98, abs=1e-3)
    assert occ_at(g, 3.6, 0.0) == -1  # behind the wall: never seen
    assert occ_at(g, -1.0, 0.0) == -1  # behind the robot
    assert g.last_cleared > 0


def test_pose_rotates_the_local_map_into_map():
    c = WINDOW  # the window's field of view (clearing: window)
    bay = SlidingBayWindowMap(c.local_map)
    bay.insert(wall_cloud())
    g = GlobalElevationMap(c.global_map)
    g.integrate(bay, Pose2D(1.0, 2.0, math.pi / 2))  # robot at (1, 2) looking along +y
    assert occ_at(g, 1.0, 5.0) == 100   # the wall is 3 m ahead: at y = 5
    assert occ_at(g, 1.0, 3.5) == 0
    assert occ_at(g, 4.0, 2.0) == -1


def test_ceiling_split_and_values():
    c = Config()
    bay = SlidingBayWindowMap(c.local_map)
    # a tabletop at 0.8 m (x from 2 to 3) and a beam at 1.6 m further on
    xs, ys = np.meshgrid(np.arange(2.0, 3.0, 0.03), np.arange(-0.5, 0.5, 0.03))
    table = np.column_stack([xs.ravel(), ys.ravel(), np.full(xs.size, 0.8)])
    beam = np.column_stack([np.full(30, 3.5), np.linspace(-0.5, 0.5, 30), np.full(30, 1.6)])
    bay.insert(np.concatenate([table, beam]))
    g = GlobalElevationMap(c.global_map)
    g.integrate(bay, Pose2D())
    assert layer_at(g, "ceiling", 3.5, 0.0) == pytest.approx(0.4, abs=1e-3)  # 2.0 − 1.6
    assert np.isnan(layer_at(g, "floor", 3.5, 0.0)) or layer_at(g, "floor", 3.5, 0.0) < 0.1
    # at ceiling_threshold 0.6 the tabletop is ceiling (the floor under it navigable)
    g2 = GlobalElevationMap(GlobalMapConfig(ceiling_threshold=0.6, obstacle_threshold=0.1))
    g2.integrate(bay, Pose2D())
    assert layer_at(g2, "ceiling", 2.0, 0.0) == pytest.approx(1.2, abs=1e-3)
    assert occ_at(g2, 2.0, 0.0) != 100


def test_bad_arguments():
    g = GlobalElevationMap(GlobalMapConfig())
    with pytest.raises(TypeError, match="Pose2D"):
        g.integrate(SlidingBayWindowMap(LocalMapConfig()), (0, 0, 0))
    with pytest.raises(TypeError, match="local_map"):
        g.integrate(np.zeros((3, 3)), Pose2D())
    with pytest.raises(TypeError, match="GlobalMapConfig"):
        GlobalElevationMap(LocalMapConfig())
    with pytest.raises(ValueError, match="finite"):
        g.cell_of(float("nan"), 0.0)


def test_omni_map_feeds_the_global_map():
    c = WINDOW  # the window's field of view (clearing: window)
    omni = OmniMap(c.local_map, c.global_map)
    pts = np.array([[1.0, 0.0, 0.5], [1.0, 0.5, 0.0], [0.0, -1.0, 1.5]])
    omni.insert(pts, Pose2D(2.0, 1.0, math.pi / 2))
    g = GlobalElevationMap(c.global_map)
    assert g.integrate(omni, Pose2D(2.0, 1.0, math.pi / 2)) == 3
    assert occ_at(g, 2.0, 2.0) == 100            # (1, 0) ahead, rotated 90°: (2, 2)
    assert layer_at(g, "floor", 1.5, 2.0) == pytest.approx(0.0)
    assert layer_at(g, "ceiling", 3.0, 1.0) == pytest.approx(0.5)
    # the omni grid is the newer belief: a cell it reaches again forgets its old value
    omni.insert(np.array([[1.0, 0.0, 0.02]]), Pose2D(2.0, 1.0, math.pi / 2))
    g.integrate(omni, Pose2D(2.0, 1.0, math.pi / 2))
    assert occ_at(g, 2.0, 2.0) == 0
