"""The fused kernels of the per-scan pipeline (issue 14's speed work) against the chains of the
kernels they replace, on random tiles and scans: bit for bit the same layers, tiles, counts."""

import math

import numpy as np
import pytest

from baywindow.geometry import Pose2D
from baywindow.grids import _kernels as K
from baywindow.grids import tiles as T
from baywindow.grids.tiles import TILE

R = 0.1
THR, CEIL, DROP = 0.2, 1.0, 0.1


def _pools(rng, n_tiles, cap):
    """A tile pool of ``cap`` with ``n_tiles`` random tiles in a 3 × 4 block (the rest of its
    slots -1): unknown, free, floor readings, obstacles, drops; stamps; hits."""
    floor = np.full((cap, TILE, TILE), K.UNKNOWN_MM, dtype=np.int16)
    ceiling = np.full((cap, TILE, TILE), K.UNKNOWN_MM, dtype=np.int16)
    stamp = np.zeros((cap, TILE, TILE), dtype=np.uint16)
    hits = np.zeros((cap, TILE, TILE), dtype=np.uint32)
    keys = np.zeros((cap, 2), dtype=np.int64)
    ti0, tj0 = int(rng.integers(-3, 3)), int(rng.integers(-3, 3))
    lut = np.full((3, 4), -1, dtype=np.int64)
    slots = rng.choice(12, size=n_tiles, replace=False)
    for t, s in enumerate(slots):
        a, b = divmod(int(s), 4)
        lut[a, b] = t
        keys[t] = (ti0 + a, tj0 + b)
        floor[t] = rng.choice(np.array([K.UNKNOWN_MM, 0, 30, 150, 400, -300], dtype=np.int16),
                              size=(TILE, TILE), p=[0.6, 0.3, 0.04, 0.03, 0.02, 0.01])
        stamp[t] = np.where(floor[t] != K.UNKNOWN_MM,
                            rng.integers(1, 60000, (TILE, TILE)), 0).astype(np.uint16)
        # where fans hit (low half) and, in some cells, the squares rays crossed (high half)
        hits[t] = np.where(rng.random((TILE, TILE)) < 0.05,
                           rng.integers(1, 65535, (TILE, TILE)), 0).astype(np.uint32)
        hits[t] |= np.where(rng.random((TILE, TILE)) < 0.3,
                            rng.integers(1, 65535, (TILE, TILE)), 0).astype(np.uint32) << 16
    count = np.array([n_tiles], dtype=np.int64)
    return [floor, ceiling, stamp, hits, keys, count], lut, ti0, tj0


def _fan_points(rng, ox, oy, oz, az, n):
    """One vertical fan's hits in map (z above the floor) from ``(ox, oy, oz)`` along ``az``,
    in beam order: the forward half, then the backward one, each the floor out to a wall at a
    random distance (a step in it) and the wall above; range noise, a few non-finite."""
    rows = []
    for sgn in (1.0, -1.0):
        wall = rng.uniform(1.0, 3.5)
        step = rng.uniform(0.3, wall)
        for el in np.linspace(-1.45, 1.0, n // 2):
            s = oz / math.tan(-el) if el < 0 else math.inf
            if s < step:
                z = 0.0
            elif el < 0 and oz - step * math.tan(-el) < 0.15:  # the step's face, 15 cm high
                s, z = step, oz - step * math.tan(-el)
            elif s < wall:
                z = 0.15
            else:
                s, z = wall, oz + wall * math.tan(el)
            s += rng.normal(0.0, 0.01)
            rows.append((ox + sgn * s * math.cos(az), oy + sgn * s * math.sin(az), z))
    pts = np.array(rows)
    pts[rng.random(len(pts)) < 0.01] = np.nan
    return np.ascontiguousarray(pts)


def _chain(pools, lut, where, pts, fan, prev, st, mem, reach):
    """What clear_scan ran before the fused kernel: its kernels one call at a time."""
    floor_t, ceiling_t, stamp_t, hits_t, keys, count = pools
    i0, j0, h, w, ti0, tj0 = where
    ox, oy, oz, fx, fy, x0, y0, r, thr, ceil, drop, margin, a_inc, mark = fan
    floor = np.empty((h, w), dtype=np.int16)
    stamp = np.empty((h, w), dtype=np.uint16)
    T.gather_layers(floor_t, ceiling_t, stamp_t, lut, ti0, tj0, i0, j0, floor,
                    np.empty((0, 0), dtype=np.int16), stamp, K.UNKNOWN_MM, False)
    hits = np.empty((h, w), dtype=np.uint32)
    T.gather(hits_t, lut, ti0, tj0, i0, j0, hits, np.uint32(0))
    n = K.fan_clear(pts, pts.shape[0], ox, oy, oz, fx, fy, floor, stamp, hits, x0, y0, r, thr,
                    ceil, drop, margin, np.uint16(st), a_inc, np.uint16(mem), reach, mark)
    has_prev, px, py, pux, puy, pr0, pr1, obstacle_mm, drop_mm = prev
    if has_prev:
        for hp, pr in ((0, pr0), (1, pr1)):
            d = min(float(reach[hp]), pr)
            if d <= r:
                continue
            sgn = 1.0 if hp == 0 else -1.0
            n += K.fan_wedge(floor, stamp, hits, x0, y0, r, px, py, ox, oy, sgn * pux,
                             sgn * puy, sgn * fx, sgn * fy, d, r, obstacle_mm, drop_mm,
                             np.uint16(st))
    new = T.scatter(floor_t, ceiling_t, stamp_t, keys, count, lut, ti0, tj0, i0, j0, floor,
                    floor, stamp, K.UNKNOWN_MM, False)
    T.scatter_existing(hits_t, lut, ti0, tj0, i0, j0, hits)
    return n, new


@pytest.mark.parametrize("seed", range(8))
def test_clear_scan_tiles_equals_the_chain_of_kernels(seed):
    """Random tiles (some absent), a random fan and a previous plane (or none) over a box
    inside the tile table: the same layers, hits, new tiles and keys, counts and reaches."""
    rng = np.random.default_rng(seed)
    pools, lut, ti0, tj0 = _pools(rng, int(rng.integers(3, 11)), 16)
    i0 = ti0 * TILE + int(rng.integers(0, 20))
    j0 = tj0 * TILE + int(rng.integers(0, 20))
    h, w = int(rng.integers(40, 3 * TILE - (i0 - ti0 * TILE))), int(
        rng.integers(40, 4 * TILE - (j0 - tj0 * TILE)))
    cx, cy = (j0 + w / 2) * R, (i0 + h / 2) * R
    ox, oy, oz = cx + rng.uniform(-0.5, 0.5), cy + rng.uniform(-0.5, 0.5), 0.45
    az = rng.uniform(-math.pi, math.pi)
    pts = _fan_points(rng, ox, oy, oz, az, int(rng.integers(200, 700)))
    fan = (ox, oy, oz, math.cos(az), math.sin(az), j0 * R, i0 * R, R, THR, CEIL, DROP,
           0.5 * R, math.radians(360 / 1024), THR + 0.1)
    pa = az - rng.uniform(0.01, 0.1)
    prev = ((1, ox - 0.02, oy + 0.01, math.cos(pa), math.sin(pa), rng.uniform(0.5, 3.0),
             rng.uniform(0.05, 3.0), 200, 100) if seed % 4 else
            (0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 200, 100))
    st, mem = int(rng.integers(0, 65536)), int(rng.integers(0, 100))
    where = (i0, j0, h, w, ti0, tj0)
    ours = [p.copy() for p in pools]
    theirs = [p.copy() for p in pools]
    lut_o, lut_t = lut.copy(), lut.copy()
    reach_o, reach_t = np.zeros(2), np.zeros(2)
    n_o, new_o = K.clear_scan_tiles(tuple(ours), lut_o, where, pts, fan, prev, st, mem, reach_o)
    n_t, new_t = _chain(theirs, lut_t, where, pts, fan, prev, st, mem, reach_t)
    assert n_t > 0  # the fan cleared something: the comparison is not vacuous
    assert (n_o, new_o) == (n_t, new_t)
    np.testing.assert_array_equal(reach_o, reach_t)
    np.testing.assert_array_equal(lut_o, lut_t)
    for a, b in zip(ours, theirs, strict=True):
        np.testing.assert_array_equal(a, b)
    assert any((a != b).any() for a, b in zip(ours, pools, strict=True))  # and the tiles changed


@pytest.mark.parametrize("seed", range(4))
def test_scan_to_map_equals_transform_points_and_cell_bounds(seed):
    """The points moved into map and raised, and their cells' bounds, as
    Pose2D.transform_points, ``+= dz`` and cell_bounds give them (NaN rows skipped)."""
    rng = np.random.default_rng(seed)
    pts = rng.uniform(-5, 5, (int(rng.integers(1, 500)), 3))
    pts[rng.random(len(pts)) < 0.05] = np.nan
    pose = Pose2D(rng.uniform(-50, 50), rng.uniform(-50, 50), rng.uniform(-math.pi, math.pi))
    dz = rng.uniform(0.0, 0.3)
    want = pose.transform_points(pts)
    want[:, 2] += dz
    bounds_want = np.zeros(4, dtype=np.int64)
    m_want = T.cell_bounds(want, want.shape[0], 1.0 / R, bounds_want)
    out, bounds = np.empty(pts.shape), np.zeros(4, dtype=np.int64)
    m = K.scan_to_map(pts, math.cos(pose.yaw), math.sin(pose.yaw), pose.x, pose.y, dz, out,
                      bounds, 1.0 / R)
    assert m == m_want > 0
    np.testing.assert_array_equal(bounds, bounds_want)
    assert out.tobytes() == want.tobytes()
