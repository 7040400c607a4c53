"""The tile pools' box copies (``tiles.gather``, ``scatter``, ``scatter_existing``, copied row
by row with unsigned offsets) against cell-by-cell twins: random tile tables with absent tiles
and negative tile indices, boxes that start anywhere in a tile and stop short of the table's
last tiles (an independent review's check, made a test)."""

import numpy as np
import pytest

from baywindow.grids import tiles as T
from baywindow.grids.tiles import TILE

U = np.int16(-32768)


def _ref_gather(pool, lut, ti0, tj0, i0, j0, shape, fill):
    out = np.full(shape, fill, dtype=pool.dtype)
    for i in range(shape[0]):
        for j in range(shape[1]):
            a, b = ((i0 + i) >> 5) - ti0, ((j0 + j) >> 5) - tj0
            if 0 <= a < lut.shape[0] and 0 <= b < lut.shape[1] and lut[a, b] >= 0:
                out[i, j] = pool[lut[a, b], (i0 + i) & (TILE - 1), (j0 + j) & (TILE - 1)]
    return out


def _case(rng):
    cap = 20
    ti0, tj0 = int(rng.integers(-5, 5)), int(rng.integers(-5, 5))
    lh, lw = int(rng.integers(1, 4)), int(rng.integers(1, 4))
    lut = np.full((lh, lw), -1, dtype=np.int64)
    n = int(rng.integers(0, lh * lw + 1))
    for t, s in enumerate(rng.choice(lh * lw, n, replace=False)):
        lut[divmod(int(s), lw)] = t
    floor = rng.integers(-500, 500, (cap, TILE, TILE)).astype(np.int16)
    ceil = rng.integers(-500, 500, (cap, TILE, TILE)).astype(np.int16)
    stamp = rng.integers(0, 65535, (cap, TILE, TILE)).astype(np.uint16)
    keys = np.zeros((cap, 2), dtype=np.int64)
    i0 = ti0 * TILE + int(rng.integers(0, TILE))
    j0 = tj0 * TILE + int(rng.integers(0, TILE))
    h = int(rng.integers(1, (ti0 + lh) * TILE - i0 + 1))
    w = int(rng.integers(1, (tj0 + lw) * TILE - j0 + 1))
    return cap, ti0, tj0, lut, n, floor, ceil, stamp, keys, i0, j0, h, w


@pytest.mark.parametrize("seed", range(6))
def test_box_copies_equal_cell_by_cell_twins(seed):
    rng = np.random.default_rng(seed)
    for _ in range(15):
        _cap, ti0, tj0, lut, n, floor, ceil, stamp, keys, i0, j0, h, w = _case(rng)
        for pool, fill in ((floor, U), (stamp, np.uint16(0))):
            out = np.empty((h, w), dtype=pool.dtype)
            T.gather(pool, lut, ti0, tj0, i0, j0, out, fill)
            np.testing.assert_array_equal(out, _ref_gather(pool, lut, ti0, tj0, i0, j0,
                                                           (h, w), fill))
        vals = rng.integers(0, 65535, (h, w)).astype(np.uint16)
        got = stamp.copy()
        T.scatter_existing(got, lut, ti0, tj0, i0, j0, vals)
        want = stamp.copy()
        for i in range(h):
            for j in range(w):
                a, b = ((i0 + i) >> 5) - ti0, ((j0 + j) >> 5) - tj0
                if lut[a, b] >= 0:
                    want[lut[a, b], (i0 + i) & (TILE - 1), (j0 + j) & (TILE - 1)] = vals[i, j]
        np.testing.assert_array_equal(got, want)
        # scatter allocates a tile only where the box holds something known
        fb = np.where(rng.random((h, w)) < 0.7, U, rng.integers(-300, 300, (h, w))
                      ).astype(np.int16)
        cb = np.where(rng.random((h, w)) < 0.9, U, rng.integers(-300, 300, (h, w))
                      ).astype(np.int16)
        sb = np.where(fb != U, 7, 0).astype(np.uint16)
        pools = [floor.copy(), ceil.copy(), stamp.copy(), keys.copy(), np.array([n]),
                 lut.copy()]
        new = T.scatter(*pools, ti0, tj0, i0, j0, fb, cb, sb, U, True)
        exist = np.array([[pools[5][((i0 + i) >> 5) - ti0, ((j0 + j) >> 5) - tj0] >= 0
                           for j in range(w)] for i in range(h)])
        for pool, box, fill in ((pools[0], fb, U), (pools[1], cb, U),
                                (pools[2], sb, np.uint16(0))):
            back = _ref_gather(pool, pools[5], ti0, tj0, i0, j0, (h, w), fill)
            np.testing.assert_array_equal(back[exist], box[exist])
        assert ((fb[~exist] == U) & (sb[~exist] == 0) & (cb[~exist] == U)).all()
        assert int(pools[4][0]) == n + new
