"""The sliding bay window: hand-worked cells, the kernels against the numpy reference,
property tests, and bad input."""

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import reference as ref
from baywindow import LocalMapConfig, Pose2D, SlidingBayWindowMap
from baywindow.geometry import PANE_NAMES
from baywindow.grids import _kernels as K
from baywindow.grids.bay_window import MAX_LOCAL_AGE, WIDE_TOLERANCE
from conftest import float_tol


@pytest.fixture
def bay():
    return SlidingBayWindowMap(LocalMapConfig())


# ----------------------------------------------------------------- worked out by hand
# Defaults: d = 4, e = 1, α = 67.5° (sin 0.92388, cos 0.38268), r = 0.1, W = L = 3: 31 × 31.
# Left pane centre o = (4 − 1.5 sin α, 1.5 + 1.5 cos α, 1) = (2.61418, 2.07403, 1),
# u = (−0.92388, 0.38268, 0), n = (−0.38268, −0.92388, 0), distance to its plane
# D = −n·o = 4 cos α + 1.5 sin α = 2.91655, u·o = −1.62150. Sectors: front ±21.18°,
# left [20.10°, 66.10°], right the mirror image. A point p goes to the column where the ray
# from the robot through it meets the pane: c = (u·p)·D/(D − h) − u·o, h = n·(p − o).
HAND = [
    # point                       expected cells                               elevation(s)
    ((3.0, 0.0, 1.0), [("front", 15, 15)], [1.0]),            # 1 m in front of the centre
    ((5.0, 0.0, 1.0), [("front", 15, 15)], [-1.0]),           # 1 m behind the front pane
    ((3.0, 0.0, 0.0), [("front", 5, 15)], [1.0]),             # on the floor, 10 rows down
    # h = 0.5; c = 0.52 · 4/3.5 = 0.594 → 20.94 → col 21; z 2.43 → 29.3 → row 29
    ((3.5, 0.52, 2.43), [("front", 29, 21)], [0.5]),
    # o_left + 0.5 n_left: h = 0.5; u·p = u·o, so c = (D/(D − 0.5) − 1)·u·o = −0.3355 → col 12
    ((2.42284, 1.61209, 1.0), [("left", 15, 12)], [0.5]),
    ((2.42284, -1.61209, 1.0), [("right", 15, 18)], [0.5]),   # its mirror image
    # near the left hinge (azimuth 20.26°): both panes. Front: h = 0.1, c = 1.44·4/3.9 =
    # 1.4769 → col 30. Left: h = n·(p − o) = 0.09371, u·p = −3.05207,
    # c = −3.05207·2.91655/2.82284 + 1.62150 = −1.5319 → col 0
    ((3.9, 1.44, 1.0), [("front", 15, 30), ("left", 15, 0)], [0.1, 0.09371]),
    ((3.9, -1.44, 1.0), [("right", 15, 30), ("front", 15, 0)], [0.09371, 0.1]),
    ((-1.0, 0.0, 1.0), [], []),                               # behind the robot
    ((1.0, 3.0, 1.0), [], []),                                # azimuth 71.6°: no sector
    ((3.0, 0.0, 2.6), [], []),                                # above the window (z > 2.55)
    ((3.0, 0.0, -0.56), [], []),                              # below it
]


@pytest.mark.parametrize(("point", "cells", "elevations"), HAND)
def test_hand_worked_cells(bay, point, cells, elevations):
    assert bay.cells_of(point) == cells
    assert bay.cell_of(point) == (cells[0] if cells else None)
    written = bay.insert(np.array([point]))
    assert written == len(cells)
    for (pane, i, j), h in zip(cells, elevations, strict=True):
        assert bay.elevation(pane)[i, j] == pytest.approx(h, abs=1e-5)
    assert bay.read_count == len(cells)
    if cells:
        back = bay.to_points()
        assert np.all(np.abs(back - point) <= float_tol(bay.resolution, np.array([point])))


def test_closest_reading_wins_then_next_insert_overwrites(bay):
    bay.insert(np.array([[3.0, 0.0, 1.0], [2.0, 0.3, 0.5], [2.0, 0.0, 1.0], [3.5, 0.0, 1.0]]))
    assert bay.elevation("front")[15, 15] == pytest.approx(2.0)  # x = 2 is closest
    bay.insert(np.array([[3.5, 0.0, 1.0]]))
    assert bay.elevation("front")[15, 15] == pytest.approx(0.5)  # a new insert overwrites
    # (2, 0.3, 0.5): c = 0.3 · 4/2 = 0.6 → column 21; untouched cells keep their data
    assert bay.elevation("front")[10, 21] == pytest.approx(2.0)


@pytest.mark.parametrize(("res", "cells", "dissertation_kb"),
                         [(0.2, 16, 10.2), (0.1, 31, 35.58), (0.05, 61, 135.18),
                          (0.025, 121, 540.66)])
def test_table4_sizes_and_memory(res, cells, dissertation_kb):
    bay = SlidingBayWindowMap(LocalMapConfig(map_resolution=res))
    assert bay.shape == (cells, 3, cells)
    # 9 bytes a cell, and the floor reach: 2 bytes a column
    assert bay.nbytes == 3 * cells * cells * 9 + 3 * cells * 2
    # at most 75 % of table 4 while holding five layers, not three (the benchmark issue)
    assert bay.nbytes <= 0.75 * dissertation_kb * 1000
    no_res = SlidingBayWindowMap(LocalMapConfig(map_resolution=res, error_compensation=False))
    # + the two one-cell residual stand-ins
    assert no_res.nbytes == 3 * cells * cells * 6 + 3 + 3 * cells * 2


def test_strip_is_right_front_left(bay):
    bay.insert(np.array([[2.42284, -1.61209, 1.0], [3.0, 0.0, 1.0], [2.42284, 1.61209, 1.0]]))
    strip = bay.strip()
    assert strip.shape == (31, 93)
    assert np.flatnonzero(np.isfinite(strip[15])).tolist() == [18, 46, 62 + 12]  # see HAND


def test_position_of_by_hand(bay):
    assert np.allclose(bay.position_of("front", 15, 15), [4, 0, 1])
    assert np.allclose(bay.position_of("front", 0, 30), [4, 1.5, -0.5])
    assert np.allclose(bay.position_of("left", 15, 0), [4, 1.5, 1])  # the hinge
    with pytest.raises(ValueError, match="outside"):
        bay.position_of("front", 31, 0)
    with pytest.raises(ValueError, match="pane"):
        bay.position_of("back", 0, 0)


# ----------------------------------------------------------------- against the reference
def room_like_cloud(rng, n):
    """Points spread over and around the window, in random (not sequential) order."""
    return np.column_stack([rng.uniform(-1, 7, n), rng.uniform(-5, 5, n), rng.uniform(-1, 3, n)])


@pytest.mark.twin
@pytest.mark.parametrize("res", [0.025, 0.1, 0.2])
@pytest.mark.parametrize("elevation", [1.0, -0.35, 123.4])
def test_insert_at_the_row_edges_matches_reference(res, elevation):
    """Heights on the outer edges of the first and last rows, one float step either side, and
    either side of the quick height band the insert tests first (a millionth of a cell wider
    than the rows): the band must never turn away a point the exact row takes (the reference
    has no band)."""
    cfg = LocalMapConfig(map_resolution=res, map_elevation=elevation, max_range=500.0)
    bay = SlidingBayWindowMap(cfg)
    half = 0.5 * (bay.rows - 1)
    zs = []
    for edge in (elevation - (half + 0.5) * res, elevation + (bay.rows - half - 0.5) * res):
        zs += [np.nextafter(edge, -np.inf), edge, np.nextafter(edge, np.inf)]
        zs += [edge + d * res for d in (-2e-6, -1e-9, 1e-9, 2e-6)]  # past the band, inside
    ys = np.linspace(-1.0, 1.0, 9)
    pts = np.array([[3.0 + 0.37 * res * m, y, z] for m, z in enumerate(zs) for y in ys])
    bay.insert(pts)
    elev, _rc, _rr, flags, _stamp, _ = ref.bay_insert(bay, pts)
    assert np.array_equal(bay.flags, flags)
    assert np.array_equal(bay.elevation_layer, elev, equal_nan=True)
    assert bay.flags[0].any() and bay.flags[-1].any()  # both edge rows were reached


@pytest.mark.twin
@given(st.integers(0, 2**32 - 1), st.integers(1, 3000),
       st.sampled_from([0.025, 0.05, 0.1, 0.2]), st.floats(0, 1), st.booleans())
def test_insert_matches_reference(seed, n, res, angle, residuals):
    cfg = LocalMapConfig(map_resolution=res, map_angle=angle, error_compensation=residuals)
    bay = SlidingBayWindowMap(cfg, floor_max_z=-0.3)
    rng = np.random.default_rng(seed)
    pts = room_like_cloud(rng, n)
    pts[rng.random(n) < 0.5] *= 0.3  # some dense runs, so the filter has work
    bay.insert(pts, stamp=12.3)  # the first stamp sets the epoch: 12.25 s, so tick 0
    elev, rc, rr, flags, stamp, winners = ref.bay_insert(bay, pts, stamp_tick=0)
    assert np.array_equal(bay.elevation_layer, elev, equal_nan=True)
    assert np.array_equal(bay.flags, flags)
    assert np.array_equal(bay.stamp, stamp)
    if residuals:
        assert np.array_equal(bay.res_col, rc) and np.array_equal(bay.res_row, rr)
        # a cell that took one reading gives it back; a merged one gives back a mean
        back = bay.to_points()
        single = (bay.flags[bay.read_mask()] >> 4) == 0
        assert np.all(np.abs(back[single] - winners[single])
                      <= float_tol(res, winners[single]))
    assert np.allclose(bay.to_points(), ref.bay_to_points(bay), rtol=0, atol=1e-12)
    assert np.array_equal(bay.floor_reach, ref.floor_reach(bay, pts))


def test_floor_reach_is_the_farthest_floor_reading_while_the_robot_stands():
    """The floor is edge-on to a vertical pane: its cells keep the nearest floor reading only,
    and floor_reach the farthest of each column, until the robot moves."""
    xs = np.linspace(0.8, 5.0, 43)  # 10 cm apart: the neighbour filter keeps them all
    floor = np.column_stack([xs, np.zeros_like(xs), np.zeros_like(xs)])
    bay = SlidingBayWindowMap(LocalMapConfig(), floor_max_z=0.1)
    bay.insert(floor)
    front = bay.floor_reach[1]
    assert front[15] == 5000 and np.count_nonzero(front) == 1
    # the cells: one floor reading, the mean of the nearest two (0.8 and 0.9 m are within
    # merge_within; farther ones lose to it)
    assert np.allclose(bay.to_points(), [[0.85, 0.0, 0.0]], atol=1e-3)
    plain = SlidingBayWindowMap(LocalMapConfig())  # no floor_max_z: no floor reach kept
    plain.insert(floor)
    assert not plain.floor_reach.any()
    bay.move(Pose2D(0.0, 0.0, 0.01))  # any move forgets it
    assert not bay.floor_reach.any()
    bay.insert(floor)
    bay.clear()
    assert not bay.floor_reach.any()
    with pytest.raises(ValueError, match="floor_max_z"):
        SlidingBayWindowMap(LocalMapConfig(), floor_max_z=math.nan)


@given(st.integers(0, 2**32 - 1), st.integers(1, 2000), st.sampled_from([0.05, 0.1, 0.2]),
       st.sampled_from([0.0, 0.5, 1.5, 4.0]), st.booleans())
@pytest.mark.twin
def test_second_insert_merges_with_what_the_cells_hold(seed, n, res, merge, residuals):
    """A second cloud (the same scene seen again with noise, plus new points) averages into
    the plain readings within the gate and overwrites the others, as the reference says."""
    cfg = LocalMapConfig(map_resolution=res, merge_within=merge, error_compensation=residuals)
    bay = SlidingBayWindowMap(cfg)
    rng = np.random.default_rng(seed)
    pts = room_like_cloud(rng, n)
    bay.insert(pts)
    again = np.concatenate([pts + rng.normal(0, 0.02, pts.shape), room_like_cloud(rng, n)])
    held = tuple(a.copy() for a in (bay.elevation_layer, bay.res_col, bay.res_row, bay.flags,
                                    bay.stamp))
    if not residuals:  # the layers are one-cell stand-ins: the reference wants full ones
        held = (held[0], np.zeros(bay.shape, np.int16), np.zeros(bay.shape, np.int8),
                held[3], held[4])
    bay.insert(again, stamp=0.3)
    elev, rc, rr, flags, stamp, _ = ref.bay_insert(bay, again, stamp_tick=1, held=held)
    assert np.array_equal(bay.elevation_layer, elev, equal_nan=True)
    assert np.array_equal(bay.flags, flags)
    assert np.array_equal(bay.stamp, stamp)
    if residuals:
        assert np.array_equal(bay.res_col, rc) and np.array_equal(bay.res_row, rr)
    if merge > 0 and n > 50:
        assert np.any(bay.flags >> 4)  # the test has merged something


def test_merging_averages_noise_away():
    """Readings of one wall with 3 cm noise: the averaged window lies nearer the wall than
    the closest-wins one, and each cell holds the mean of its readings."""
    rng = np.random.default_rng(5)
    y, z = np.meshgrid(np.linspace(-1.2, 1.2, 60), np.linspace(0.2, 1.8, 40))
    wall = np.column_stack([np.full(y.size, 3.0), y.ravel(), z.ravel()])
    errors = {}
    for merge in (0.0, 1.5):
        bay = SlidingBayWindowMap(LocalMapConfig(merge_within=merge))
        for t in range(10):
            bay.insert(wall + rng.normal(0, 0.03, wall.shape) * [1, 0, 0], stamp=0.1 * t)
        errors[merge] = float(np.sqrt(np.mean((bay.to_points()[:, 0] - 3.0) ** 2)))
    assert errors[1.5] < 0.5 * errors[0.0]
    bay = SlidingBayWindowMap(LocalMapConfig())
    bay.insert(np.array([[3.0, 0.0, 1.0]]))
    bay.insert(np.array([[3.1, 0.0, 1.0]]))   # 10 cm farther: the same surface, averaged
    bay.insert(np.array([[2.95, 0.0, 1.0]]))
    assert bay.elevation("front")[15, 15] == pytest.approx(4.0 - (3.0 + 3.1 + 2.95) / 3)
    assert bay.flags[15, 1, 15] >> 4 == 2
    bay.insert(np.array([[2.5, 0.0, 1.0]]))   # half a metre closer: a new surface wins
    assert bay.elevation("front")[15, 15] == pytest.approx(1.5)
    assert bay.flags[15, 1, 15] >> 4 == 0


@pytest.mark.twin
@given(st.integers(0, 2**32 - 1), st.integers(0, 2000), st.floats(0.01, 0.5))
def test_neighbour_filter_matches_reference(seed, n, radius):
    rng = np.random.default_rng(seed)
    pts = np.cumsum(rng.normal(0, 0.05, (n, 3)), axis=0)
    bad = rng.random(n)
    pts[bad < 0.05] = np.nan
    pts[(bad > 0.05) & (bad < 0.08)] *= 1e4
    keep = np.empty(n, dtype=np.int64)
    n_kept, n_nonfinite, n_far = K.neighbour_filter(pts, radius, 30.0, keep)
    exp, exp_nf, exp_far = ref.neighbour_filter(pts, radius, 30.0)
    assert np.array_equal(keep[:n_kept], exp)
    assert (n_nonfinite, n_far) == (exp_nf, exp_far)


@settings(max_examples=40)
@given(st.integers(0, 2**32 - 1), st.integers(8192, 40000),
       st.sampled_from([0.0005, 0.005, 0.05, 0.3]), st.sampled_from([0.0, 0.05, 0.5, math.inf]),
       st.sampled_from([30.0, 2.0, math.inf]), st.sampled_from(["clean", "bad", "same"]))
@pytest.mark.twin
def test_chained_neighbour_filter_matches_reference(seed, n, step, radius, max_range, kind):
    """Long clouds run as four chains mended afterwards: the result must be the sequential
    filter's exactly, for dense and sparse clouds, NaN, inf, far and overflowing points, and
    a cloud of one repeated point (no guessed chain ever meets the true run)."""
    rng = np.random.default_rng(seed)
    pts = np.cumsum(rng.normal(0, step, (n, 3)), axis=0)
    if kind == "bad":
        u = rng.random(n)
        pts[u < 0.02] = np.nan
        pts[(u > 0.02) & (u < 0.03)] = np.inf
        pts[(u > 0.03) & (u < 0.05)] *= 1e4
        pts[(u > 0.05) & (u < 0.051)] = 1e200  # its squared range overflows
    elif kind == "same":
        pts[:] = pts[0]
    keep = np.empty(n, dtype=np.int64)
    n_kept, n_nonfinite, n_far = K.neighbour_filter(pts, radius, max_range, keep)
    with np.errstate(all="ignore"):
        exp, exp_nf, exp_far = ref.neighbour_filter(pts, radius, max_range)
    assert np.array_equal(keep[:n_kept], exp)
    assert (n_nonfinite, n_far) == (exp_nf, exp_far)


@pytest.mark.twin
@pytest.mark.parametrize("residuals", [True, False])
def test_blocked_insert_of_a_long_cloud_matches_reference(residuals):
    """``insert`` filters and assigns a long cloud block by block (the filter's state and the
    call's bookkeeping carry across blocks): the layers must be those of the reference's
    filter-then-assign over the whole cloud, with per-point stamps."""
    from baywindow.grids import _bay_kernels as BK
    from baywindow.synthetic import sequential_cloud

    pts = sequential_cloud(3 * BK.INSERT_BLOCK + 1234)
    stamps = np.linspace(0.0, 30.0, len(pts))
    bay = SlidingBayWindowMap(LocalMapConfig(error_compensation=residuals))
    bay.insert(pts, stamp=stamps)
    elev, rc, rr, flags, _stamp, _winners = ref.bay_insert(bay, pts)
    assert np.array_equal(bay.elevation_layer, elev, equal_nan=True)
    assert np.array_equal(bay.flags, flags)
    if residuals:
        assert np.array_equal(bay.res_col, rc) and np.array_equal(bay.res_row, rr)
    keep, nonfinite, far = ref.neighbour_filter(pts, 0.05, bay.config.max_range)
    stats = bay.last_insert
    assert (stats.nonfinite, stats.too_far) == (nonfinite, far)
    assert stats.received - stats.filtered - nonfinite - far == len(keep)
    # the stamps: each read cell holds the tick of the point that won it
    one = SlidingBayWindowMap(bay.config)
    idx = np.empty(len(pts), dtype=np.int64)
    n = K.neighbour_filter(pts, 0.05, bay.config.max_range, idx)[0]
    BK.bay_assign(one._arrays(), pts, idx, n, one._stamp_ticks(stamps, len(pts)),
                  one.config.merge_within * one.resolution, -math.inf)
    assert np.array_equal(bay.stamp, one.stamp)


# ----------------------------------------------------------------- properties
window_points = st.tuples(st.floats(-2, 8), st.floats(-6, 6), st.floats(-1, 3))


@given(window_points, st.sampled_from([0.025, 0.05, 0.1, 0.2]), st.floats(0, 1))
def test_cell_and_position_agree(p, res, angle):
    bay = SlidingBayWindowMap(LocalMapConfig(map_resolution=res, map_angle=angle))
    assume(math.hypot(p[0], p[1]) > 0.02)  # a LIDAR reads nothing closer than 2 cm
    cells = bay.cells_of(p)
    assume(cells)
    p = np.array(p)
    for pane, i, j in cells:
        centre = bay.position_of(pane, i, j)
        geo = bay.pane(pane)
        # where the ray from the robot through p meets the pane's plane
        dist = -geo.normal @ geo.origin
        h = geo.normal @ (p - geo.origin)
        hit = p[:2] * dist / (dist - h)
        assert abs(geo.col_axis[:2] @ (hit - centre[:2])) <= res / 2 + 1e-9
        assert abs(geo.normal[:2] @ (hit - centre[:2])) < 1e-9  # the hit is on the plane
        assert abs(p[2] - centre[2]) <= res / 2 + 1e-9
        assert (pane, i, j) in bay.cells_of(centre)  # a cell centre maps to its own cell


@given(st.integers(0, 2**32 - 1), st.integers(1, 500), st.sampled_from([0.025, 0.05, 0.1]))
def test_to_points_gives_back_the_winning_readings(seed, n, res):
    # without averaging (merge_within 0) every cell holds one reading
    bay = SlidingBayWindowMap(LocalMapConfig(map_resolution=res, merge_within=0.0))
    pts = room_like_cloud(np.random.default_rng(seed), n)
    bay.insert(pts)
    back = bay.to_points()
    assert back.shape == (bay.read_count, 3)
    # every point that comes back is one of the inserted ones, to float precision
    d = np.abs(back[:, None, :] - pts[None, :, :])
    match = np.all(d <= float_tol(res, pts)[None, :, :], axis=2)
    assert np.all(match.any(axis=1))


@given(arrays(np.float64, st.tuples(st.integers(0, 300), st.just(3)),
              elements=st.one_of(st.floats(-10, 10), st.sampled_from(
                  [np.nan, np.inf, -np.inf, 1e3, -1e3, 1e300]))))
def test_only_finite_values_enter_the_layers(pts):
    bay = SlidingBayWindowMap(LocalMapConfig())
    bay.insert(pts)
    read = bay.read_mask()
    assert np.all(np.isfinite(bay.elevation_layer[read]))
    assert np.all(np.isnan(bay.elevation_layer[~read]))
    assert np.all(np.abs(bay.layer("res_col")) <= bay.resolution / 2)
    assert np.all(np.abs(bay.layer("res_row")) <= bay.resolution / 2)
    st_ = bay.last_insert
    assert st_.received == len(pts)
    assert st_.nonfinite + st_.too_far + st_.filtered + st_.assigned + st_.outside == len(pts)


# ----------------------------------------------------------------- bad input
def snapshot(bay):
    return [a.copy() for a in (bay.elevation_layer, bay.res_col, bay.res_row, bay.flags,
                               bay.stamp)]


def unchanged(bay, snap):
    return all(np.array_equal(a, b, equal_nan=True) for a, b in zip(snapshot(bay), snap,
                                                                    strict=True))


@pytest.fixture
def filled():
    bay = SlidingBayWindowMap(LocalMapConfig())
    bay.insert(np.array([[3.0, 0.0, 1.0], [2.42284, 1.61209, 1.0]]))
    return bay


def test_empty_cloud(filled):
    snap = snapshot(filled)
    assert filled.insert(np.empty((0, 3))) == 0
    assert filled.last_insert.received == 0
    assert unchanged(filled, snap)


def test_nan_and_inf_are_dropped_and_counted(filled):
    pts = np.array([[np.nan, 0, 1], [3.0, np.inf, 1], [3.0, 0.0, -np.inf], [3.1, 0.5, 1.0]])
    assert filled.insert(pts) == 1
    assert filled.last_insert.nonfinite == 3
    assert filled.read_count == 3


def test_points_a_kilometre_away_are_dropped_and_counted(filled):
    snap = snapshot(filled)
    assert filled.insert(np.array([[1000.0, 0.0, 1.0], [0.0, -1000.0, 1.0]])) == 0
    assert filled.last_insert.too_far == 2
    assert unchanged(filled, snap)


@pytest.mark.parametrize("bad", [
    np.zeros((4, 2)), np.zeros(3), np.zeros((2, 3, 1)), np.array([["a", "b", "c"]]),
    np.array([[1 + 2j, 0, 0]]), np.array([[None, 1, 2]], dtype=object),
    np.array([[True, False, True]]), [[1.0, 2.0]], "points",
])
def test_wrong_shape_or_dtype_is_rejected(filled, bad):
    snap = snapshot(filled)
    with pytest.raises(ValueError, match=r"points has (shape|dtype)"):
        filled.insert(bad)
    assert unchanged(filled, snap)


def test_other_dtypes_are_converted(filled):
    assert filled.insert(np.array([[3, 0, 1]], dtype=np.int32)) == 1
    assert filled.insert(np.array([[3.0, 0.0, 1.0]], dtype=np.float32)) == 1
    assert filled.insert([[3.0, 0.0, 1.0]]) == 1
    assert filled.insert(np.asfortranarray(np.array([[3.0, 0.0, 1.0], [3, 1, 1]]))) == 2


def test_bad_arguments(filled):
    with pytest.raises(TypeError, match="LocalMapConfig"):
        SlidingBayWindowMap({"map_resolution": 0.1})
    with pytest.raises(ValueError, match="stamp"):
        filled.insert(np.zeros((1, 3)), stamp=float("nan"))
    with pytest.raises(ValueError, match="point"):
        filled.cell_of([1.0, 2.0])
    with pytest.raises(ValueError, match="layer"):
        filled.layer("colour")


def test_clear_and_ageing(filled):
    filled.insert(np.array([[3.0, 0.5, 1.0]]), stamp=10.0)
    assert filled.clear_older_than(now=10.0, max_age=5.0) == 2  # the two readings at t = 0
    assert filled.read_count == 1
    filled.clear()
    assert filled.read_count == 0 and np.all(np.isnan(filled.elevation_layer))


def test_stamps_after_a_moving_epoch_never_wrap():
    """The uint8 stamps count 0.25 s ticks after an epoch that moves on when time passes the
    top tick: recent ages stay exact, older ones saturate (never come back young)."""
    bay = SlidingBayWindowMap(LocalMapConfig())
    bay.insert(np.array([[3.0, 0.0, 1.0]]), stamp=100.1)  # first insert: epoch 100.0 s
    assert bay.stamp_epoch == 100.0
    bay.insert(np.array([[3.0, 0.5, 1.0]]), stamp=160.0)  # tick 240: fits
    assert bay.stamp_epoch == 100.0
    _, secs = bay.to_points(return_stamps=True)
    assert sorted(secs.tolist()) == [100.0, 160.0]
    bay.insert(np.array([[3.0, -0.5, 1.0]]), stamp=200.0)  # tick 400: the epoch moves on
    assert bay.stamp_epoch == pytest.approx(200.0 - MAX_LOCAL_AGE)
    _, secs = bay.to_points(return_stamps=True)
    # the reading at 160 s is 40 s old: still exact; the one at 100 s saturates at the epoch
    assert sorted(secs.tolist()) == pytest.approx([200.0 - MAX_LOCAL_AGE, 160.0, 200.0])
    assert bay.clear_older_than(now=200.0, max_age=39.0) == 2  # 160 s and 100 s
    assert bay.read_count == 1
    # a scan an hour later: nothing wraps round to look new
    bay.insert(np.array([[3.0, 0.3, 1.2]]), stamp=3800.0)
    assert bay.clear_older_than(now=3800.0, max_age=47.0) == 1
    assert bay.read_count == 1
    for bad in (-1.0, MAX_LOCAL_AGE):
        with pytest.raises(ValueError, match="max_age"):
            bay.clear_older_than(now=3800.0, max_age=bad)


def test_move_transform_keeps_world_positions():
    bay = SlidingBayWindowMap(LocalMapConfig())
    pts = np.array([[3.0, 0.0, 1.0], [3.2, 0.7, 0.4], [2.42284, 1.61209, 1.0]])
    bay.insert(pts)
    delta = Pose2D(0.3, 0.1, 0.05)
    bay.move(delta)
    expected = delta.inverse_transform_points(pts)
    back = bay.to_points()
    for p in expected:
        assert np.min(np.linalg.norm(back - p, axis=1)) < 1e-5
    snap = snapshot(bay)
    bay.move(Pose2D())
    assert unchanged(bay, snap)


def test_the_kernels_see_the_windows_own_arrays_under_their_names():
    """``_arrays()`` lists the window's state in the order of the kernels' BayArrays fields:
    each field is the window's own array or value (a wrong order would hand the kernels the
    wrong layer), and a kernel writes through it into the window."""
    from baywindow.grids import _bay_kernels as BK

    bay = SlidingBayWindowMap(LocalMapConfig(map_elevation=0.7))
    named = BK.BayArrays(*bay._arrays())
    assert named.geom is bay._geom and named.elevation is bay.elevation_layer
    assert named.res_col is bay.res_col and named.res_row is bay.res_row
    assert named.flags is bay.flags and named.stamp is bay.stamp
    assert named.floor_reach is bay.floor_reach
    assert (named.elevation_m, named.resolution, named.has_residuals) == (0.7, bay.resolution,
                                                                         True)
    out, st = np.empty((1, 3)), np.empty(1, dtype=np.uint8)
    bay.insert(np.array([[3.0, 0.0, 0.7]]))
    assert BK.bay_to_points(bay._arrays(), BK.READ, np.ones(3, dtype=np.bool_), out, st) == 1
    assert np.allclose(out[0], [3.0, 0.0, 0.7], atol=1e-6)


# ------------------------------------------------------------- clearing by a scan's rays
_INC = math.radians(360.0 / 1024.0)


def _vertical_fan(rng, sensor, az, ranges):
    """A vertical scan along azimuth ``az`` from ``sensor`` (base_link): beams every
    360°/1024 from 110° below to 110° above the horizontal, at ``ranges``."""
    el = -math.radians(110.0) + _INC * np.arange(ranges.size)
    return sensor + np.column_stack([ranges * np.cos(el) * math.cos(az),
                                     ranges * np.cos(el) * math.sin(az),
                                     ranges * np.sin(el)])


@pytest.mark.parametrize("seed", range(4))
def test_clear_by_scan_matches_reference(seed):
    """Random surfaces in the window, a random vertical scan through them: the cells the
    kernel forgets are the reference's (and some are)."""
    rng = np.random.default_rng(seed)
    bay = SlidingBayWindowMap(LocalMapConfig())
    sensor = np.array([rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), 0.35])
    az = rng.uniform(-1.1, 1.1)
    # scattered readings, and wide objects (people, boxes: 30-60 cm faces, square to their
    # line of sight) standing across the plane's azimuth, a little to either side of it
    slabs = []
    for _ in range(6):
        a = az + rng.uniform(-0.08, 0.08)
        d, w = rng.uniform(1.2, 3.5), rng.uniform(0.3, 0.6)
        lat = np.linspace(-0.5 * w, 0.5 * w, 24)
        z = np.linspace(0.1, 1.6, 30)
        L, Z = np.meshgrid(lat, z)
        slabs.append(np.column_stack([d * math.cos(a) - L.ravel() * math.sin(a),
                                      d * math.sin(a) + L.ravel() * math.cos(a), Z.ravel()]))
    bay.insert(np.vstack([rng.uniform([1.0, -3.0, -0.1], [4.5, 3.0, 1.8], (4000, 3)), *slabs]))
    n_beams = int(math.radians(220.0) / _INC)
    fan = _vertical_fan(rng, sensor, az, rng.uniform(0.3, 5.5, n_beams))
    fan = fan[rng.random(n_beams) > 0.05]  # some beams without a point (gaps)
    tol, margin = rng.uniform(0.02, 0.06), rng.uniform(0.05, 0.15)
    wide, run = (0.0, 3) if seed == 0 else (rng.uniform(0.08, 0.3), int(rng.integers(2, 5)))
    want = ref.bay_clear_fan(bay, fan, sensor, az, tol, margin, 2.5 * _INC, wide, run)
    filled = (bay.flags & 3) != 0
    n = bay.clear_by_scan(fan, sensor, az, tolerance=tol, margin=margin,
                          angle_increment=_INC, wide=wide, wide_run=run)
    gone = filled & (bay.flags == 0)
    assert want.any()
    assert n == int(want.sum())
    np.testing.assert_array_equal(gone, want)
    assert np.isnan(bay.elevation_layer[gone]).all()


@pytest.mark.parametrize("seed", range(3))
def test_a_wide_object_beside_the_plane_is_forgotten_a_pole_beside_it_is_kept(seed):
    """A person (40 cm across, mostly to one side of a scan plane) and a 4 cm pole (12 cm to
    the other side) were read 1.5-3 m out; the person left, the pole stands. The plane's beams now
    reach the wall at 4.5 m, passing beside the pole. The person's readings within
    ``WIDE_TOLERANCE`` of the plane go (the plane crossed the run they make), those beyond it
    stay; every reading of the pole stays, as with the strict rule alone."""
    rng = np.random.default_rng(seed)
    sensor = np.array([0.0, 0.0, 0.35])
    az = rng.uniform(-0.6, 0.6)
    u = np.array([math.cos(az), math.sin(az)])
    n = np.array([-u[1], u[0]])  # the plane's normal, horizontal
    z = np.arange(0.15, 1.6, 0.05)

    def column(d, lateral):
        xy = d * u + lateral * n
        return np.column_stack([np.full(z.size, xy[0]), np.full(z.size, xy[1]), z])

    side = rng.choice([-1.0, 1.0])
    d_person, d_pole = rng.uniform(1.5, 2.2), rng.uniform(2.5, 3.0)
    # the person's face from 2 cm on one side of the plane to 38 cm on the other; the pole
    # 12 cm off it on the first side (within the wide tolerance, outside the strict one)
    person = np.vstack([column(d_person, side * lat) for lat in np.arange(-0.02, 0.38, 0.02)])
    pole = column(d_pole, -side * 0.12)
    bay = SlidingBayWindowMap(LocalMapConfig())
    bay.insert(np.vstack([person, pole]))
    before = (bay.flags & 3) != 0
    pole_cells = set()
    for p in pole:
        pole_cells.update((pn, r, c) for pn, r, c in bay.cells_of(p))
    el = np.arange(-1.2, 1.2, _INC)
    ranges = np.minimum(4.5 / np.maximum(np.cos(el), 1e-9), 5.5)
    fan = sensor + np.column_stack([ranges * np.cos(el) * u[0], ranges * np.cos(el) * u[1],
                                    ranges * np.sin(el)])
    cleared = bay.clear_by_scan(fan, sensor, az, angle_increment=_INC)
    gone = before & ((bay.flags & 3) == 0)
    assert cleared == int(gone.sum()) > 0
    assert pole_cells and all(before[r, PANE_NAMES.index(pn), c] for pn, r, c in pole_cells)
    for pn, r, c in pole_cells:
        assert not gone[r, PANE_NAMES.index(pn), c], "a reading of the standing pole was forgotten"
    # the person's readings: gone within the wide tolerance of the plane, kept beyond it
    pts = bay.to_points()
    off = np.abs((pts[:, :2] - sensor[:2]) @ n)
    near_person = np.abs((pts[:, :2] - sensor[:2]) @ u - d_person) < 0.15
    assert not (near_person & (off < WIDE_TOLERANCE - 0.06)).any()
    assert (near_person & (off > WIDE_TOLERANCE + 0.06)).any()
    # without the rule, only the readings within half a cell go
    bay2 = SlidingBayWindowMap(LocalMapConfig())
    bay2.insert(np.vstack([person, pole]))
    assert bay2.clear_by_scan(fan, sensor, az, angle_increment=_INC, wide=0.0) < cleared


@pytest.mark.parametrize("side", [-1.0, 1.0])
def test_a_wall_whose_end_the_plane_passes_beside_keeps_its_readings_beyond_the_end(side):
    """A door frame: a wall 2.5 m ahead, square to the plane, ends 2 cm beside it; the plane's
    beams pass the end, through the door, to the far wall at 4.5 m. The end column's readings
    (2-3 cm off the plane) lie within half a cell of it and the beams passed them: the strict
    rule forgets them. But they end the wall's run: the wall's next columns, 4-15 cm beside the
    plane (within ``WIDE_TOLERANCE``, in the run), stay. Only a strict reading inside a run
    shows a wide object gone."""
    sensor = np.array([0.0, 0.0, 0.35])
    z = np.arange(0.25, 1.5, 0.1)
    wall = np.array([(2.5, side * lat, h) for lat in np.arange(0.02, 0.8, 0.01) for h in z])
    bay = SlidingBayWindowMap(LocalMapConfig())
    bay.insert(wall)
    end = {c for p in wall[np.abs(wall[:, 1]) < 0.035] for c in bay.cells_of(p)}
    rest = {c for p in wall[np.abs(wall[:, 1]) > 0.035] for c in bay.cells_of(p)}
    assert end and rest and not end & rest
    # the wall's next columns are within the wide tolerance of the plane, and in its run
    pts = bay.to_points()
    assert ((np.abs(pts[:, 1]) > 0.5 * bay.resolution)
            & (np.abs(pts[:, 1]) < WIDE_TOLERANCE)).sum() >= z.size
    el = np.arange(-1.2, 1.2, _INC)
    ranges = np.minimum(4.5 / np.maximum(np.cos(el), 1e-9), 5.5)
    fan = sensor + np.column_stack([ranges * np.cos(el), np.zeros(el.size), ranges * np.sin(el)])
    cleared = bay.clear_by_scan(fan, sensor, 0.0, angle_increment=_INC)
    kept = {(pn, r, c) for pn, r, c in end | rest if bay.flags[r, PANE_NAMES.index(pn), c] & 3}
    assert cleared == len(end - kept) > 0  # the end's readings the beams passed went
    assert rest <= kept, "a wall reading beyond the end of the wall's run was forgotten"


@pytest.mark.parametrize("bad", [{"wide": -0.1}, {"wide": math.nan}, {"wide": "0.2"},
                                 {"wide_run": 1}, {"wide_run": 2.5}, {"wide_run": True}])
def test_clear_by_scan_names_a_bad_wide_setting(bad):
    bay = SlidingBayWindowMap(LocalMapConfig())
    with pytest.raises(ValueError, match=next(iter(bad))):
        bay.clear_by_scan(np.zeros((3, 3)), (0.0, 0.0, 0.3), 0.0, **bad)


def test_a_reading_the_beams_passed_is_forgotten_one_they_stopped_at_is_kept():
    """A person 2 m ahead was read; they left, and the scan's beams now reach the wall at 4 m:
    the person's readings in the plane go, the wall's stay. A scan whose beams stop at the
    person keeps them."""
    sensor = np.array([0.0, 0.0, 0.35])
    person = np.array([(2.0, 0.0, z) for z in np.arange(0.1, 1.7, 0.05)])
    for beams_reach, kept in ((4.0, False), (2.0, True)):
        bay = SlidingBayWindowMap(LocalMapConfig())
        bay.insert(person)
        held = int(((bay.flags & 3) != 0).sum())
        el = np.arange(-1.2, 1.2, _INC)
        horizontal = beams_reach / np.maximum(np.cos(el), 1e-9)
        ranges = np.minimum(horizontal, 5.5) + 0.0 * el
        fan = sensor + np.column_stack([ranges * np.cos(el), 0.0 * el, ranges * np.sin(el)])
        n = bay.clear_by_scan(fan, sensor, 0.0, angle_increment=_INC)
        if kept:
            assert n == 0 and int(((bay.flags & 3) != 0).sum()) == held
        else:
            # every reading of the person lies in the plane, under beams that went on
            assert n == held > 10


def test_clear_by_scan_refuses_a_bad_sensor():
    bay = SlidingBayWindowMap(LocalMapConfig())
    with pytest.raises(ValueError, match="sensor_xyz"):
        bay.clear_by_scan(np.zeros((3, 3)), (0.0, math.nan, 0.3), 0.0)


def test_the_pseudo_angle_orders_as_atan2_does():
    """``bay_clear_fan`` sorts and searches its beams by a pseudo-angle instead of atan2: the
    same order for random directions and for the corners atan2 defines (zeros of both signs,
    infinities, the axes), and NaN for NaN."""
    from numba import njit

    from baywindow.grids._bay_kernels import _pseudo_angle

    @njit
    def pseudo(y, x):
        out = np.empty(y.size)
        for i in range(y.size):
            out[i] = _pseudo_angle(y[i], x[i])
        return out

    rng = np.random.default_rng(7)
    y, x = rng.normal(size=20000) * rng.choice([1e-6, 1.0, 1e6], 20000), rng.normal(size=20000)
    order = np.argsort(np.arctan2(y, x), kind="stable")
    assert np.all(np.diff(pseudo(y, x)[order]) > 0.0)
    special = np.array([0.0, -0.0, 1.0, -1.0, 2.5, -3.0, np.inf, -np.inf, 1e-300, -1e-300])
    ys, xs = (a.ravel() for a in np.meshgrid(special, special))
    a, p = np.arctan2(ys, xs), pseudo(ys, xs)
    assert np.array_equal(np.sign(a[:, None] - a[None, :]), np.sign(p[:, None] - p[None, :]))
    assert np.isnan(pseudo(np.array([np.nan, 1.0]), np.array([1.0, np.nan]))).all()
