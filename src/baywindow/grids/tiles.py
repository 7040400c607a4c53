"""Tiles of the unbounded global map, the boxes of cells it is read through, and their kernels.

The global map (:class:`~baywindow.GlobalElevationMap`) numbers its cells in one index that does
not change as the map grows: cell ``(i, j)`` has its centre at ``(j·r, i·r)`` of ``map`` (row
``i`` along +y, column ``j`` along +x, ``r`` the resolution), so cell ``(0, 0)`` is centred on
the origin. The cells are kept in square tiles of :data:`TILE` × :data:`TILE`; tile
``(ti, tj)`` holds the cells ``i >> 5 == ti``, ``j >> 5 == tj`` (floor division, negative
indices included), at ``(i & 31, j & 31)`` inside it. A tile is allocated the first time a
cell of it becomes known. The map's kernels run on a dense scratch box of cells gathered from
the tiles and scattered back (:func:`gather`, :func:`scatter`).

::

        +y (rows i)
         ^
         |  tile (0, -1) | tile (0, 0)
         |  ------------ +------------
         |  tile (-1,-1) | tile (-1, 0)      cell (i, j) centred at (j·r, i·r)
         +-------------------------------> +x (columns j)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

__all__ = ["TILE", "TILE_SHIFT", "CellBox"]

#: Cells along a tile's side.
TILE = 32
#: ``log2(TILE)``: a cell's tile index is its cell index shifted right by this.
TILE_SHIFT = 5
_MASK = TILE - 1
_BIG = 1 << 62


@dataclass(frozen=True)
class CellBox:
    """A box of the global map's cells: rows ``row0 … row0 + rows − 1`` along +y, columns
    ``col0 … col0 + cols − 1`` along +x, in the global cell index (see :mod:`.tiles`).

    A dense array over the box (what :meth:`GlobalElevationMap.occupancy` and the layer
    reads return) has row ``r``, column ``c`` for cell ``(row0 + r, col0 + c)``; its first cell
    is centred at ``(x0, y0)``.

    Parameters
    ----------
    row0, col0 : int
        Global index of the first cell.
    rows, cols : int
        Size, cells (≥ 0).
    resolution : float
        Cell size, metres.
    """

    row0: int
    col0: int
    rows: int
    cols: int
    resolution: float

    def __post_init__(self) -> None:
        for name in ("row0", "col0", "rows", "cols"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer):
                raise TypeError(f"CellBox.{name} = {v!r}: expected an integer")
            object.__setattr__(self, name, int(v))
        if self.rows < 0 or self.cols < 0:
            raise ValueError(f"CellBox of {self.rows} × {self.cols} cells: sizes must be ≥ 0")
        if not (math.isfinite(self.resolution) and self.resolution > 0.0):
            raise ValueError(f"CellBox.resolution = {self.resolution!r}: must be > 0 metres")

    @classmethod
    def around(cls, xmin: float, ymin: float, xmax: float, ymax: float,
               resolution: float) -> CellBox:
        """The smallest box holding every cell whose area meets ``[xmin, xmax] × [ymin, ymax]``
        (``map`` metres)."""
        vals = (xmin, ymin, xmax, ymax)
        if not all(math.isfinite(v) for v in vals) or xmax < xmin or ymax < ymin:
            raise ValueError(f"box x ∈ [{xmin!r}, {xmax!r}], y ∈ [{ymin!r}, {ymax!r}]: "
                             "expected finite bounds with min ≤ max")
        inv = 1.0 / resolution
        c0 = math.floor(xmin * inv + 0.5)
        c1 = math.floor(xmax * inv + 0.5)
        r0 = math.floor(ymin * inv + 0.5)
        r1 = math.floor(ymax * inv + 0.5)
        return cls(r0, c0, r1 - r0 + 1, c1 - c0 + 1, resolution)

    @property
    def shape(self) -> tuple[int, int]:
        """``(rows, cols)``."""
        return (self.rows, self.cols)

    @property
    def x0(self) -> float:
        """``map`` x of the centre of the box's first column, metres."""
        return self.col0 * self.resolution

    @property
    def y0(self) -> float:
        """``map`` y of the centre of the box's first row, metres."""
        return self.row0 * self.resolution

    @property
    def empty(self) -> bool:
        """Whether the box holds no cell."""
        return self.rows == 0 or self.cols == 0

    def index_of(self, x: float, y: float) -> tuple[int, int] | None:
        """``(r, c)`` in an array over this box of the cell holding ``(x, y)``, or ``None``."""
        if not (math.isfinite(x) and math.isfinite(y)):
            raise ValueError(f"position ({x!r}, {y!r}): must be finite")
        inv = 1.0 / self.resolution
        r = math.floor(y * inv + 0.5) - self.row0
        c = math.floor(x * inv + 0.5) - self.col0
        if 0 <= r < self.rows and 0 <= c < self.cols:
            return r, c
        return None

    def intersect(self, other: CellBox) -> CellBox:
        """The cells both boxes hold (possibly an empty box)."""
        r0 = max(self.row0, other.row0)
        c0 = max(self.col0, other.col0)
        r1 = min(self.row0 + self.rows, other.row0 + other.rows)
        c1 = min(self.col0 + self.cols, other.col0 + other.cols)
        return CellBox(r0, c0, max(r1 - r0, 0), max(c1 - c0, 0), self.resolution)

    @property
    def tile_span(self) -> tuple[int, int]:
        """``(tile rows, tile columns)``: how many tiles of :data:`TILE` × :data:`TILE` cells
        the box's cells fall in (a box seen whole takes that many tiles; 0 × 0 when empty)."""
        if self.empty:
            return (0, 0)
        return (((self.row0 + self.rows - 1) >> TILE_SHIFT) - (self.row0 >> TILE_SHIFT) + 1,
                ((self.col0 + self.cols - 1) >> TILE_SHIFT) - (self.col0 >> TILE_SHIFT) + 1)

    def grow(self, cells: int) -> CellBox:
        """The box with ``cells`` more on every side."""
        return CellBox(self.row0 - cells, self.col0 - cells, self.rows + 2 * cells,
                       self.cols + 2 * cells, self.resolution)


# ---------------------------------------------------------------------------------- kernels
@njit(cache=True, inline="always")
def _span(t0, k, lo, n):
    """Of tile ``t0 + k``'s cells along one axis, the ones in ``[lo, lo + n)``: ``(first cell
    of the tile, start, stop)``."""
    first = (t0 + k) * TILE
    return first, max(first, lo), min(first + TILE, lo + n)


@njit(cache=True)
def new_tile(floor_pool, ceiling_pool, stamp_pool, keys, count, lut, a, b, ti0, tj0, unknown):
    """Allocate tile ``(ti0 + a, tj0 + b)`` from the reserved pool at ``count[0]``: every cell
    ``unknown``, stamps 0; record its key and its index in ``lut``. Returns the index."""
    t = count[0]
    count[0] += 1
    lut[a, b] = t
    keys[t, 0] = ti0 + a
    keys[t, 1] = tj0 + b
    floor_pool[t] = unknown
    ceiling_pool[t] = unknown
    stamp_pool[t] = 0
    return t


@njit(cache=True)
def gather(pool, lut, ti0, tj0, i0, j0, out, fill):
    """Fill ``out`` (a dense box whose first cell is ``(i0, j0)``) from the tiles: tile
    ``(ti0 + a, tj0 + b)`` is ``pool[lut[a, b]]``, or absent (``lut`` −1: ``fill``).

    Row by row of each tile's part, with unsigned offsets (numba checks every signed index
    for a negative one): twice as fast as the cell-by-cell loop."""
    h, w = out.shape
    for a in range(lut.shape[0]):
        ti, r0, r1 = _span(ti0, a, i0, h)
        for b in range(lut.shape[1]):
            tj, c0, c1 = _span(tj0, b, j0, w)
            if c1 <= c0:
                continue
            t = lut[a, b]
            n = np.uint64(c1 - c0)
            ob = np.uint64(c0 - j0)
            sb = np.uint64(c0 - tj)
            for i in range(r0, r1):
                orow = out[i - i0]
                if t < 0:
                    for q in range(n):
                        orow[ob + q] = fill
                else:
                    srow = pool[t, i - ti]
                    for q in range(n):
                        orow[ob + q] = srow[sb + q]


@njit(cache=True)
def scatter_existing(pool, lut, ti0, tj0, i0, j0, values):
    """Write a dense box (first cell ``(i0, j0)``) into the tiles ``lut`` holds; the cells of
    absent tiles (``lut`` −1) are dropped."""
    h, w = values.shape
    for a in range(lut.shape[0]):
        ti, r0, r1 = _span(ti0, a, i0, h)
        for b in range(lut.shape[1]):
            tj, c0, c1 = _span(tj0, b, j0, w)
            t = lut[a, b]
            if t < 0 or c1 <= c0:
                continue
            n = np.uint64(c1 - c0)
            vb = np.uint64(c0 - j0)
            pb = np.uint64(c0 - tj)
            for i in range(r0, r1):
                vrow = values[i - i0]
                prow = pool[t, i - ti]
                for q in range(n):
                    prow[pb + q] = vrow[vb + q]


@njit(cache=True)
def gather_layers(floor_pool, ceiling_pool, stamp_pool, lut, ti0, tj0, i0, j0, floor, ceiling,
                  stamp, unknown, with_ceiling):
    """:func:`gather` of the three layers at once (the ceiling only ``with_ceiling``)."""
    gather(floor_pool, lut, ti0, tj0, i0, j0, floor, unknown)
    gather(stamp_pool, lut, ti0, tj0, i0, j0, stamp, np.uint16(0))
    if with_ceiling:
        gather(ceiling_pool, lut, ti0, tj0, i0, j0, ceiling, unknown)


@njit(cache=True)
def cell_bounds(points, n, inv_r, out):
    """``out[:] = (i_min, i_max, j_min, j_max)`` of the cells holding the finite rows of
    ``points[:n, :2]`` (x, y), binned as the map bins them; returns how many are finite."""
    xmin = ymin = math.inf
    xmax = ymax = -math.inf
    m = 0
    for k in range(n):
        x = points[k, 0]
        y = points[k, 1]
        if not (math.isfinite(x) and math.isfinite(y)):
            continue
        m += 1
        xmin = min(xmin, x)
        xmax = max(xmax, x)
        ymin = min(ymin, y)
        ymax = max(ymax, y)
    if m:
        out[0] = int(math.floor(ymin * inv_r + 0.5))
        out[1] = int(math.floor(ymax * inv_r + 0.5))
        out[2] = int(math.floor(xmin * inv_r + 0.5))
        out[3] = int(math.floor(xmax * inv_r + 0.5))
    return m


@njit(cache=True)
def scatter(floor_pool, ceiling_pool, stamp_pool, keys, count, lut, ti0, tj0, i0, j0, floor,
            ceiling, stamp, unknown, with_ceiling):
    """Write a dense box (first cell ``(i0, j0)``) back into the tiles.

    A tile that is absent (``lut`` −1) is allocated — at ``count[0]``, which is then
    incremented, its key written to ``keys`` and ``lut`` — only if the box holds a known
    cell of it (floor, or with ``with_ceiling`` the ceiling, not ``unknown``) or a stamp. The
    pools must have room for every tile of ``lut``. ``ceiling`` is written only ``with_ceiling``.
    Returns the tiles allocated."""
    h, w = floor.shape
    new = 0
    for a in range(lut.shape[0]):
        ti, r0, r1 = _span(ti0, a, i0, h)
        for b in range(lut.shape[1]):
            tj, c0, c1 = _span(tj0, b, j0, w)
            if r1 <= r0 or c1 <= c0:
                continue
            n = np.uint64(c1 - c0)
            vb = np.uint64(c0 - j0)
            pb = np.uint64(c0 - tj)
            t = lut[a, b]
            if t < 0:
                known = False
                for i in range(r0, r1):
                    frow = floor[i - i0]
                    srow = stamp[i - i0]
                    crow = ceiling[i - i0] if with_ceiling else frow
                    for q in range(n):
                        if (frow[vb + q] != unknown or srow[vb + q] != 0
                                or (with_ceiling and crow[vb + q] != unknown)):
                            known = True
                            break
                    if known:
                        break
                if not known:
                    continue
                t = new_tile(floor_pool, ceiling_pool, stamp_pool, keys, count, lut, a, b,
                             ti0, tj0, unknown)
                new += 1
            for i in range(r0, r1):
                frow = floor[i - i0]
                srow = stamp[i - i0]
                pf = floor_pool[t, i - ti]
                ps = stamp_pool[t, i - ti]
                for q in range(n):
                    pf[pb + q] = frow[vb + q]
                    ps[pb + q] = srow[vb + q]
                if with_ceiling:
                    crow = ceiling[i - i0]
                    pc = ceiling_pool[t, i - ti]
                    for q in range(n):
                        pc[pb + q] = crow[vb + q]
    return new


@njit(cache=True)
def known_bounds(floor_pool, ceiling_pool, keys, n_tiles, unknown, out):
    """``out[:] = (i_min, i_max, j_min, j_max)``, inclusive, of the cells known (floor or
    ceiling) in the first ``n_tiles`` tiles; returns whether any is."""
    i_min = j_min = _BIG
    i_max = j_max = -_BIG
    any_known = False
    for t in range(n_tiles):
        ti = keys[t, 0] * TILE
        tj = keys[t, 1] * TILE
        for r in range(TILE):
            for c in range(TILE):
                if floor_pool[t, r, c] != unknown or ceiling_pool[t, r, c] != unknown:
                    any_known = True
                    i_min = min(i_min, ti + r)
                    i_max = max(i_max, ti + r)
                    j_min = min(j_min, tj + c)
                    j_max = max(j_max, tj + c)
    out[0] = i_min
    out[1] = i_max
    out[2] = j_min
    out[3] = j_max
    return any_known
