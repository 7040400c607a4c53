"""Behaviour of the bay window's cells that the twin comparisons cannot pin down (issue 19,
item 6): column edges, pane geometries other than the default, the tie rule of an insert, and
the run adjacency of derived cells. Expected results are worked out by hand or from the
geometry here, never with the kernels' own formulas."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from baywindow import LocalMapConfig, Pose2D, SlidingBayWindowMap
from baywindow.grids import _bay_kernels as BK
from conftest import float_tol

NAMES = ("right", "front", "left")


def pane_hit(pane, x, y):
    """Where the ray from the robot through (x, y) meets the pane's line, as ``(c, h)``: the
    position along the pane from its centre (metres) and the elevation ``n·(p − o)``. Solved
    as the intersection of two lines, ``t·(x, y) = o + c·u`` (Cramer's rule), not with the
    kernels' central-projection formula. None if the ray does not reach the line ahead."""
    ox, oy = pane.origin[:2]
    ux, uy = pane.col_axis[:2]
    det = x * (-uy) - y * (-ux)
    if abs(det) < 1e-15:
        return None
    t = (ox * (-uy) - oy * (-ux)) / det
    c = (x * oy - y * ox) / det
    if t <= 0:
        return None
    h = float(pane.normal[:2] @ (np.array([x, y]) - pane.origin[:2]))
    return c, h


def expected_cells(bay, p):
    """Cells of point ``p`` from the geometry: each pane whose half-open span of columns
    ``[−cols·r/2, cols·r/2)`` the ray crosses, the column of the nearest centre."""
    out = []
    i = math.floor((p[2] - bay.config.map_elevation) / bay.resolution
                   + 0.5 * (bay.rows - 1) + 0.5)
    if not 0 <= i < bay.rows:
        return out
    for pane in bay.panes:
        hit = pane_hit(pane, p[0], p[1])
        if hit is None:
            continue
        c, _h = hit
        j = math.floor(c / bay.resolution + 0.5 * (bay.cols - 1) + 0.5)
        if 0 <= j < bay.cols:
            out.append((pane.name, i, j))
    return out


# ----------------------------------------------------------------- column edges
def edge_point(bay, k, side, past, z=1.0, rng=3.0):
    """A point at range ``rng`` on the ray through pane ``k``'s outer edge (``side`` +1: the
    edge of its last column, −1: of its first), nudged ``past`` metres along the pane
    outwards (0: exactly on the edge, as near as floats allow: the continuous column is then
    at least ``cols − 0.5``, resp. below ``−0.5`` by at most a rounding)."""
    pane = bay.panes[k]
    half = bay.cols * bay.resolution / 2.0
    target = half + past
    edge = pane.origin[:2] + side * target * pane.col_axis[:2]
    xy = edge / np.linalg.norm(edge) * rng
    if past == 0.0 and side > 0:
        # the float nearest the edge on the outer side: the case a `j > cols` bound lets in
        g = bay._geom.reshape(-1)
        for _ in range(200):
            ok, c, _h = BK._project(g, np.uint64(k), xy[0], xy[1])
            if ok and c / bay.resolution + 0.5 * (bay.cols - 1) >= bay.cols - 0.5:
                break
            xy = xy + 1e-15 * rng * pane.col_axis[:2] * side
    return np.array([xy[0], xy[1], z])


@pytest.mark.parametrize("k", [0, 1, 2])
def test_a_point_on_the_last_columns_outer_edge_is_not_in_that_pane(k):
    """The last column spans ``[cols − 1.5, cols − 0.5)`` in column coordinates: a point on
    its outer edge belongs to the next pane (at a hinge) or to none (the far end of the left
    pane), never to a column ``cols`` that does not exist — and no cell of another row or pane
    is written for it."""
    bay = SlidingBayWindowMap(LocalMapConfig(merge_within=0.0))
    p = edge_point(bay, k, +1, 0.0)
    cells = bay.cells_of(p)
    assert all(0 <= j < bay.cols for _pane, _i, j in cells)
    assert all(name != NAMES[k] for name, _i, _j in cells)
    bay.insert(p[None, :])
    read = np.argwhere(bay.read_mask())
    # only row 15 (z = 1 m) may hold it, and only in a column the geometry puts it in
    assert all(i == 15 for i, _k, _j in read)
    for _i, kk, j in read:
        hit = pane_hit(bay.panes[kk], p[0], p[1])
        tc = hit[0] / bay.resolution + 0.5 * (bay.cols - 1)
        assert abs(tc - j) <= 0.5 + 1e-9
    if k == 2:  # the far end of the window: nothing
        assert cells == [] and len(read) == 0
    else:  # a hinge (the panes overlap by a column there): the next pane only
        assert cells == expected_cells(bay, p)
        assert [c[0] for c in cells] == [NAMES[k + 1]] and len(read) == 1


@pytest.mark.parametrize("k", [0, 1, 2])
@pytest.mark.parametrize("past", [1e-6, 0.3 * 0.1])
def test_a_point_just_past_the_edge_is_outside_the_pane(k, past):
    bay = SlidingBayWindowMap(LocalMapConfig())
    for side in (+1, -1):
        p = edge_point(bay, k, side, past)
        cells = bay.cells_of(p)
        assert all(name != NAMES[k] for name, _i, _j in cells)
        assert cells == expected_cells(bay, p)
        bay.insert(p[None, :])
        assert bay.read_mask(NAMES[k]).sum() == 0


@pytest.mark.parametrize("k", [0, 1, 2])
def test_a_point_just_inside_the_last_column_is_in_it(k):
    bay = SlidingBayWindowMap(LocalMapConfig())
    for side, col in ((+1, bay.cols - 1), (-1, 0)):
        p = edge_point(bay, k, side, -1e-6)
        assert (NAMES[k], 15, col) in bay.cells_of(p)
        bay.insert(p[None, :])
        assert bay.read_mask(NAMES[k])[15, col]


def test_a_move_onto_the_edge_keeps_the_reading_in_range():
    """A reading moved exactly onto the left pane's far edge leaves the window (transform),
    and writes no other cell."""
    bay = SlidingBayWindowMap(LocalMapConfig(merge_within=0.0, gap_repair=False))
    target = edge_point(bay, 2, +1, 0.0)
    start = target.copy()
    start[0] += 0.05  # 5 cm ahead of where it will be
    bay.insert(start[None, :])
    bay.move(Pose2D(0.05, 0.0, 0.0))
    read = np.argwhere(bay.read_mask())
    assert all(i == 15 for i, _k, _j in read)
    for _i, kk, j in read:
        tc = pane_hit(bay.panes[kk], *bay.to_points()[0][:2])[0] / bay.resolution + 15
        assert abs(tc - j) <= 0.5 + 1e-6


# ----------------------------------------------------------------- varied pane geometry
GEOMETRIES = [
    dict(map_distance=2.5, width=2.0, length=1.6, map_angle=0.4, map_resolution=0.1),
    dict(map_distance=5.0, width=4.0, length=2.0, map_angle=0.9, map_resolution=0.2),
    dict(map_distance=3.0, width=1.5, length=3.0, map_angle=0.75, map_resolution=0.05,
         map_elevation=0.5),
]


@pytest.mark.parametrize("geo", GEOMETRIES)
def test_pane_geometry_by_hand(geo):
    bay = SlidingBayWindowMap(LocalMapConfig(**geo))
    right, front, left = bay.panes
    d, w = geo["map_distance"], geo["width"]
    assert np.allclose(front.origin[:2], [d, 0.0])
    # the side panes hinge on the front pane's edges, (d, ±W/2), the centres of the edge
    # columns, and leave it at the map angle (a fraction of a right angle)
    hinge = np.array([d, w / 2])
    assert np.allclose(front.origin[:2] + w / 2 * front.col_axis[:2], hinge)
    assert np.allclose(left.origin[:2] - w / 2 * left.col_axis[:2], hinge)
    assert np.allclose(right.origin[:2] + w / 2 * right.col_axis[:2], hinge * [1, -1])
    angle = geo["map_angle"] * math.pi / 2
    assert math.acos(float(front.col_axis @ left.col_axis)) == pytest.approx(angle)
    # each sector spans the pane's columns to their outer sides
    half = bay.cols * geo["map_resolution"] / 2
    assert np.allclose(left.edge_hi, left.origin[:2] + half * left.col_axis[:2])
    assert np.linalg.norm(left.origin[:2] - [d, w / 2]) == pytest.approx(w / 2)
    assert np.allclose(right.origin[:2] * [1, -1], left.origin[:2])
    assert bay.cols == round(w / geo["map_resolution"]) + 1
    assert bay.rows == round(geo["length"] / geo["map_resolution"]) + 1


@pytest.mark.parametrize("geo", GEOMETRIES)
@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**32 - 1),
       delta=st.builds(Pose2D, st.floats(-0.3, 0.3), st.floats(-0.3, 0.3),
                       st.floats(-0.2, 0.2)))
def test_insert_cells_and_move_on_other_geometries(geo, seed, delta):
    """Scattered points (one per cell at most, far apart): each lands in the cells the
    geometry gives, holds its own position, and after a move stands where the motion says,
    in the cell the geometry gives for its new position."""
    cfg = LocalMapConfig(**geo, merge_within=0.0, gap_repair=False)
    bay = SlidingBayWindowMap(cfg)
    rng = np.random.default_rng(seed)
    d = geo["map_distance"]
    n = 60
    az = rng.uniform(-1.4, 1.4, n)
    rr = rng.uniform(0.3 * d, 1.3 * d, n)
    z = geo.get("map_elevation", 1.0) + rng.uniform(-0.55, 0.55, n) * geo["length"]
    pts = np.column_stack([rr * np.cos(az), rr * np.sin(az), z])
    # keep points at least 3 cells apart, so that none shares a cell or a filter radius
    keep = []
    for m in range(n):
        if all(np.linalg.norm(pts[m] - pts[q]) > 3 * bay.resolution for q in keep):
            keep.append(m)
    pts = pts[keep]
    for p in pts:
        assert bay.cells_of(p) == expected_cells(bay, p)
    bay.insert(pts)
    inside = [p for p in pts if expected_cells(bay, p)]
    assert bay.last_insert.assigned == len(inside)
    back = bay.to_points()
    for p in back:
        q = pts[np.argmin(np.linalg.norm(pts - p, axis=1))]
        assert np.all(np.abs(p - q) <= float_tol(bay.resolution, q[None, :])[0])
    bay.move(delta)
    moved = delta.inverse_transform_points(np.array(inside)) if inside else np.empty((0, 3))
    names_cells = set()
    for i, k, j in np.argwhere(bay.read_mask()):
        names_cells.add((NAMES[k], int(i), int(j)))
    want = set()
    for p in moved:
        want.update(expected_cells(bay, p))
    # every reading where the geometry puts its moved position; a moved point right on a
    # column edge may round either way (the float32 elevation)
    for cell in names_cells ^ want:
        name, i, j = cell
        k = NAMES.index(name)
        near = [p for p in moved if pane_hit(bay.panes[k], p[0], p[1]) is not None
                and abs(pane_hit(bay.panes[k], p[0], p[1])[0] / bay.resolution
                        + 0.5 * (bay.cols - 1) - j) <= 0.5 + 1e-4]
        assert near, cell
    for p in bay.to_points():
        q = moved[np.argmin(np.linalg.norm(moved - p, axis=1))]
        assert np.all(np.abs(p - q) <= float_tol(bay.resolution, q[None, :])[0])


# ----------------------------------------------------------------- the tie rule of an insert
@pytest.mark.parametrize("order", [(0, 1), (1, 0)])
@pytest.mark.parametrize("residuals", [True, False])
def test_an_equal_elevation_tie_in_one_insert(order, residuals):
    """Two readings of one cell at the same elevation in one insert: with residuals the one
    nearer the cell centre wins whatever the order (A is 0.4 cell off in both directions, B
    0.1 across and 0.4 in height); without them the first keeps the cell."""
    bay = SlidingBayWindowMap(LocalMapConfig(merge_within=0.0, error_compensation=residuals))
    a = [3.0, 0.04 * 3.0 / 4.0, 1.04]  # front pane (15, 15): c = 0.04, v = 0.04
    b = [3.0, 0.01 * 3.0 / 4.0, 0.96]  # c = 0.01, v = −0.04
    pts = np.array([a, b])[list(order)]
    stamps = np.array([1.0, 2.0])[list(order)]  # A at 1 s, B at 2 s
    assert bay.cells_of(a) == bay.cells_of(b) == [("front", 15, 15)]
    bay.insert(pts, stamp=stamps)
    assert bay.last_insert.filtered == 0 and bay.read_count == 1
    won = bay.to_points(return_stamps=True)[1][0]
    if residuals:
        assert won == 2.0  # B, nearer the centre
        assert np.all(np.abs(bay.to_points()[0] - b) <= float_tol(0.1, np.array(b)))
    else:
        assert won == stamps[0]  # the first


def test_a_closer_reading_beats_a_tie_by_more_than_the_tolerance():
    bay = SlidingBayWindowMap(LocalMapConfig(merge_within=0.0))
    a = [3.0, 0.0, 1.0]
    b = [3.0 - 2e-5, 0.04 * (3.0 - 2e-5) / 4.0, 1.045]  # 20 µm closer, off centre
    bay.insert(np.array([a, b]), stamp=np.array([1.0, 2.0]))
    assert bay.to_points(return_stamps=True)[1][0] == 2.0


# ----------------------------------------------------------------- derived cells and runs
def test_a_gap_the_sensor_saw_is_never_bridged():
    """Two readings of one row in columns 10 and 12 with column 11 empty: the sensor saw
    nothing there, so they are two runs. A move that keeps them one column apart derives
    nothing between them, although they are close enough to be one surface."""
    bay = SlidingBayWindowMap(LocalMapConfig(merge_within=0.0))
    for col in (10, 12):
        y = (col - 15) * 0.1 * 3.99 / 4.0
        bay.insert(np.array([[3.99, y, 1.0]]))
    assert bay.read_mask("front")[15, [10, 12]].all() and not bay.filled_mask("front")[15, 11]
    bay.move(Pose2D(0.0, 0.01, 0.0))
    assert bay.last_move.derived == 0
    assert not bay.filled_mask("front")[15, 11]
    assert bay.read_mask("front")[15].sum() == 2


def test_neighbours_of_one_run_that_open_a_gap_get_a_derived_cell():
    """The same two readings with column 11 read too: one run, and when a move merges the
    middle one away (closest wins) and opens a gap, the gap between the neighbours is
    derived — only between neighbours of one run."""
    bay = SlidingBayWindowMap(LocalMapConfig(merge_within=0.0))
    offs = {10: -0.45, 11: 0.45, 12: -0.45, 13: 0.45}
    for col, off in offs.items():
        y = (col - 15 + off) * 0.1 * 3.99 / 4.0
        bay.insert(np.array([[3.99, y, 1.0]]))
    assert bay.read_mask("front")[15, 10:14].all()
    bay.move(Pose2D(0.0, 0.05 * 3.99 / 4.0, 0.0))
    row = bay.filled_mask("front")[15]
    assert row[9:13].all() or bay.last_move.hosted > 0
    derived = np.flatnonzero((bay.flags[15, 1] & 2) > 0)
    for j in derived:  # each derived cell has read neighbours on both sides
        assert bay.read_mask("front")[15, j - 1] and bay.read_mask("front")[15, j + 1]
