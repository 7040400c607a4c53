"""Numba kernels shared by the maps, and those of the global and omnidirectional maps.

Plain functions on plain arrays, no validation. The global map's kernels run on a dense box
of its cells whose first cell is centred at ``(x0, y0)``, on multiples of the resolution; they
bin a position ``x`` as the map's cell index does, ``floor(x·(1/r) + 0.5)``, so that a box
anywhere gives the same cells. Each kernel has a public wrapper (a map
method) that validates the input, converts dtypes and carries the documentation, and a slow,
obvious numpy twin in ``tests/reference.py`` that the test suite checks it against. The bay
window's own kernels are in :mod:`baywindow.grids._bay_kernels`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..geometry import _transform
from .tiles import TILE_SHIFT, cell_bounds, gather, new_tile, scatter, scatter_existing

#: Clouds shorter than four times this run the plain sequential loop.
_CHAIN_MIN = 2048
#: A "last kept point" that keeps any finite point: its squared distance overflows to inf.
_FAR = 1e300
_DBL_MAX = 1.7976931348623157e308


@njit(cache=True)
def _filter_run(points, start, stop, r2, m2, lx, ly, lz, keep, pos):
    """The plain sequential filter over ``points[start:stop]`` from the last kept point
    ``(lx, ly, lz)``, writing kept indices from ``keep[pos]``. Returns ``(pos, lx, ly, lz,
    n_nonfinite, n_far)``."""
    n_nonfinite = 0
    n_far = 0
    m2_fast = min(m2, _DBL_MAX)
    for i in range(start, stop):
        x = points[i, 0]
        y = points[i, 1]
        z = points[i, 2]
        q = x * x + y * y + z * z
        # one rarely taken branch catches NaN, inf and far points together (q is NaN or inf
        # for a non-finite point, and never ≤ the largest double)
        if not q <= m2_fast:
            if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
                n_nonfinite += 1
                continue
            if q > m2:
                n_far += 1
                continue
        dx = x - lx
        dy = y - ly
        dz = z - lz
        if dx * dx + dy * dy + dz * dz < r2:
            continue
        keep[pos] = i
        pos += 1
        lx = x
        ly = y
        lz = z
    return pos, lx, ly, lz, n_nonfinite, n_far


@njit(cache=True, inline="always")
def _chain_step(pts, i, lx, ly, lz, r2, m2_fast, keep, n):
    """One step of one chain, without a branch: point ``i`` (of the flat cloud ``pts``) after
    the last kept point ``(lx, ly, lz)``. Writes ``i`` to ``keep[n]`` whatever happens (the
    slot is taken only when the point is kept) and returns ``(lx, ly, lz, n, near)``, the new
    state and whether the point was near: not a NaN, not an inf, not farther than
    ``max_range`` (``m2_fast`` is ``max_range²`` capped at the largest double, so an inf
    coordinate is never near). Counting the near points reuses the mask of the keep decision,
    where counting the others took a second compare. Indices are unsigned: numba adds
    negative-index handling to every signed one."""
    b = i * np.uint64(3)
    x = pts[b]
    y = pts[b + np.uint64(1)]
    z = pts[b + np.uint64(2)]
    near = x * x + y * y + z * z <= m2_fast
    dx = x - lx
    dy = y - ly
    dz = z - lz
    k = near & (dx * dx + dy * dy + dz * dz >= r2)
    keep[n] = i
    return (x if k else lx), (y if k else ly), (z if k else lz), n + np.uint64(k), \
        np.uint64(near)


@njit(cache=True)
def _filter_chains(points, start, length, r2, m2_fast, lx, ly, lz, keep, counts):
    """Four chains of the filter at once over the four segments ``start + c·length +
    [0, length)``: the first from the last kept point ``(lx, ly, lz)``, the others from a
    "last kept point" that keeps their first near point. Chain ``c`` writes its kept indices
    from ``keep[c·length]`` and their number to ``counts[c]``; returns how many points were
    not near. Without branches the four independent dependency chains overlap in the CPU,
    where the plain loop mispredicts about every other point of a dense cloud."""
    pts = points.reshape(-1)
    seg = np.uint64(length)
    ax, ay, az = lx, ly, lz
    bx = by = bz = _FAR
    cx = cy = cz = _FAR
    dx = dy = dz = _FAR
    na = np.uint64(0)
    nb = seg
    nc = np.uint64(2) * seg
    nd = np.uint64(3) * seg
    n_near = np.uint64(0)
    t = np.uint64(start)
    end = t + seg
    while t < end:
        ax, ay, az, na, fa = _chain_step(pts, t, ax, ay, az, r2, m2_fast, keep, na)
        bx, by, bz, nb, fb = _chain_step(pts, t + seg, bx, by, bz, r2, m2_fast, keep, nb)
        cx, cy, cz, nc, fc = _chain_step(pts, t + np.uint64(2) * seg, cx, cy, cz, r2, m2_fast,
                                         keep, nc)
        dx, dy, dz, nd, fd = _chain_step(pts, t + np.uint64(3) * seg, dx, dy, dz, r2, m2_fast,
                                         keep, nd)
        n_near += fa + fb + fc + fd
        t += np.uint64(1)
    counts[0] = na
    counts[1] = nb - seg
    counts[2] = nc - np.uint64(2) * seg
    counts[3] = nd - np.uint64(3) * seg
    return np.int64(np.uint64(4) * seg - n_near)


@njit(cache=True)
def _count_dropped(points, start, stop, m2):
    """``(n_nonfinite, n_far, n_huge)`` over ``points[start:stop]``; ``n_huge`` counts finite
    points whose squared range overflows (only with ``max_range = inf``, where they are
    kept)."""
    n_nonfinite = 0
    n_far = 0
    n_huge = 0
    for i in range(start, stop):
        x = points[i, 0]
        y = points[i, 1]
        z = points[i, 2]
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
            n_nonfinite += 1
            continue
        q = x * x + y * y + z * z
        if q > m2:
            n_far += 1
        elif q > _DBL_MAX:
            n_huge += 1
    return n_nonfinite, n_far, n_huge


@njit(cache=True)
def _move_indices(keep, src, dst, count):
    """``keep[dst:dst + count] = keep[src:src + count]`` for overlapping ranges."""
    if dst < src:
        for q in range(count):
            keep[dst + q] = keep[src + q]
    elif dst > src:
        for q in range(count - 1, -1, -1):
            keep[dst + q] = keep[src + q]


@njit(cache=True)
def neighbour_filter(points, radius, max_range, keep):
    """Sequential neighbour filter over a cloud in scan order.

    Drops non-finite points and points farther than ``max_range`` from the origin, then walks
    the rest in order and keeps a point only if its 3D distance to the last kept point is at
    least ``radius``. Writes the kept indices to ``keep`` and returns
    ``(n_kept, n_nonfinite, n_far)``. The work is :func:`filter_block` over the whole cloud.
    """
    n = points.shape[0]
    replay = np.empty(max(n // 4, 1), dtype=np.int64)
    counts = np.zeros(4, dtype=np.int64)
    n_kept, _lx, _ly, _lz, n_nonfinite, n_far = filter_block(
        points, 0, n, radius * radius, max_range * max_range, _FAR, _FAR, _FAR, keep, replay,
        counts)
    return n_kept, n_nonfinite, n_far


@njit(cache=True)
def filter_block(points, start, stop, r2, m2, lx, ly, lz, keep, replay, counts):
    """The neighbour filter over ``points[start:stop]`` from the last kept point
    ``(lx, ly, lz)`` (``_FAR`` each when none): kept indices to ``keep[0:n_kept]``. Returns
    ``(n_kept, lx, ly, lz, n_nonfinite, n_far)``, the state carrying on to the next block.
    ``replay`` holds at least ``(stop − start) // 4`` indices, ``counts`` four.

    A long block runs as four chains over four segments at once (:func:`_filter_chains`),
    each segment but the first from a guessed state: "nothing kept yet". The guess is then
    mended segment by segment: the filter's whole state is the last kept point, so replaying a
    segment from the true state meets the guessed run at the first point both keep, and from
    there on the two are the same. The result is exactly the sequential one.
    """
    length = (stop - start) // 4
    if length >= _CHAIN_MIN:
        m2_fast = min(m2, _DBL_MAX)
        n_out = _filter_chains(points, start, length, r2, m2_fast, lx, ly, lz, keep, counts)
        n_nonfinite = 0
        n_far = 0
        n_huge = 0
        if n_out > 0:
            n_nonfinite, n_far, n_huge = _count_dropped(points, start, start + 4 * length, m2)
        if n_huge == 0:  # else the chains' "near" was wrong somewhere: the plain loop below
            return _mend_chains(points, start, stop, length, r2, m2, m2_fast, lx, ly, lz,
                                keep, replay, counts, n_nonfinite, n_far)
    return _filter_run(points, start, stop, r2, m2, lx, ly, lz, keep, 0)


@njit(cache=True)
def _mend_chains(points, start, stop, length, r2, m2, m2_fast, lx, ly, lz, keep, replay,
                 counts, n_nonfinite, n_far):
    """Mend segments 1–3 of :func:`_filter_chains` from the true state, pack the kept indices
    to the front of ``keep``, run the tail; returns as :func:`filter_block`."""
    pos = counts[0]  # chain 0 started from the true state: exact as it stands
    if pos > 0:
        last = keep[pos - 1]
        lx, ly, lz = points[last, 0], points[last, 1], points[last, 2]
    for c in range(1, 4):
        seg = start + c * length
        out = c * length  # where the guessed run's kept indices are
        cnt = counts[c]
        g = 0  # the guessed run's next kept index is keep[out + g]
        m = 0
        met = False
        for i in range(seg, seg + length):
            x = points[i, 0]
            y = points[i, 1]
            z = points[i, 2]
            dx = x - lx
            dy = y - ly
            dz = z - lz
            if not (x * x + y * y + z * z <= m2_fast and dx * dx + dy * dy + dz * dz >= r2):
                continue
            while g < cnt and keep[out + g] < i:
                g += 1
            if g < cnt and keep[out + g] == i:
                met = True  # both keep i: the guessed run is exact from here on
                break
            replay[m] = i
            m += 1
            lx = x
            ly = y
            lz = z
        tail = cnt - g if met else 0
        _move_indices(keep, out + g, pos + m, tail)
        for q in range(m):
            keep[pos + q] = replay[q]
        pos += m + tail
        if tail > 0:
            last = keep[pos - 1]
            lx, ly, lz = points[last, 0], points[last, 1], points[last, 2]
    pos, lx, ly, lz, nf, nr = _filter_run(points, start + 4 * length, stop, r2, m2, lx, ly, lz,
                                          keep, pos)
    return pos, lx, ly, lz, n_nonfinite + nf, n_far + nr


# ---------------------------------------------------------------------------------- global map
#: Sentinel of the global map's int16 millimetre layers: never observed.
UNKNOWN_MM = np.int16(-32768)


@njit(cache=True)
def fill_polygon(grid, stamp, poly, n_vertices, x0, y0, resolution, value, stamp_value):
    """Set every cell whose centre lies inside a polygon to ``value`` (even-odd rule).

    Cell ``(row, col)`` has its centre at ``(x0 + col·r, y0 + row·r)``; ``poly[:n_vertices]``
    are the vertices (x, y), closed implicitly. A centre is inside when a ray towards +x
    crosses an odd number of edges, an edge counting when ``(ya > py) != (yb > py)`` — the
    standard crossing test, done here one grid row at a time. Returns the cells set.
    """
    rows = grid.shape[0]
    cols = grid.shape[1]
    if n_vertices < 3:
        return 0
    # cell centres on multiples of the resolution, as the map's cell index has them
    x0 = round(x0 / resolution) * resolution
    y0 = round(y0 / resolution) * resolution
    ymin = poly[0, 1]
    ymax = poly[0, 1]
    for v in range(1, n_vertices):
        ymin = min(ymin, poly[v, 1])
        ymax = max(ymax, poly[v, 1])
    r0 = max(0, int(math.floor((ymin - y0) / resolution)))
    r1 = min(rows - 1, int(math.ceil((ymax - y0) / resolution)))
    xs = np.empty(n_vertices, dtype=np.float64)
    n_set = 0
    for row in range(r0, r1 + 1):
        py = y0 + row * resolution
        m = 0
        for v in range(n_vertices):
            xa = poly[v, 0]
            ya = poly[v, 1]
            w = v + 1 if v + 1 < n_vertices else 0
            xb = poly[w, 0]
            yb = poly[w, 1]
            if (ya > py) != (yb > py):
                xs[m] = xa + (py - ya) * (xb - xa) / (yb - ya)
                m += 1
        if m < 2:
            continue
        xs[:m].sort()
        for p in range(0, m - 1, 2):
            lo = xs[p]
            hi = xs[p + 1]
            c = max(0, int(math.ceil((lo - x0) / resolution)))
            while c > 0 and x0 + (c - 1) * resolution >= lo:
                c -= 1
            while c < cols and x0 + c * resolution < lo:
                c += 1
            while c < cols and x0 + c * resolution < hi:
                grid[row, c] = value
                stamp[row, c] = stamp_value
                n_set += 1
                c += 1
    return n_set


@njit(cache=True, inline="always")
def _grid_cell(x, y, c0, r0, inv_r, rows, cols):
    """``(row, col, fr, fc)`` of the cell whose centre is nearest ``(x, y)``, with the
    continuous row and column coordinates, in a grid whose first cell is the map's cell
    ``(r0, c0)`` (floats holding integers: ``x·(1/r)`` is binned as the map's cell index
    bins it, whatever the grid's origin); ``row = -1`` outside the grid."""
    fc = x * inv_r - c0
    fr = y * inv_r - r0
    col = int(math.floor(fc + 0.5))
    row = int(math.floor(fr + 0.5))
    if row < 0 or row >= rows or col < 0 or col >= cols:
        return -1, col, fr, fc
    return row, col, fr, fc


#: After a ray has passed beside an obstacle's cell (the side neighbour, across the ray, of a
#: cell it crossed), for this distance (metres) it leaves every cell whose neighbour on that side
#: is unknown as it was (:func:`_clear_ray`'s watch).
WATCH_DISTANCE = 0.5
#: The hits layer (uint32) keeps the squares fan hits pinned in a cell in its low 16 bits
#: (:func:`hit_bit`; each hit's position moved on by :data:`HIT_SLACK` along its beam, see
#: :func:`fan_clear`) and, in the 16 bits from here, where rays crossed the cell while it was
#: free: the squares a ray has shown empty (:func:`_clear_ray`; the occupancy's edge guard
#: reads them).
FREE_SHIFT = 16


# the 4 sides of a cell, as the watch's codes 1–4 name them: row and column offsets
_SIDE_DR = (1, -1, 0, 0)
_SIDE_DC = (0, 0, 1, -1)


@njit(cache=True, inline="always")
def _beside(floor, row, col, ux, uy, thr_mm):
    """The side (code 1–4, :data:`_SIDE_DR`, :data:`_SIDE_DC`) of the first 4-neighbour of cell
    ``(row, col)`` that lies beside a line of direction ``(ux, uy)`` (across it rather than
    along it) and holds an obstacle; 0 for none."""
    rows = floor.shape[0]
    cols = floor.shape[1]
    for q in range(4):
        dr = _SIDE_DR[q]
        dc = _SIDE_DC[q]
        if abs(dc * uy - dr * ux) < abs(dc * ux + dr * uy):
            continue  # along the line, not beside it
        r2 = row + dr
        c2 = col + dc
        if 0 <= r2 < rows and 0 <= c2 < cols:
            v = floor[r2, c2]
            if v != UNKNOWN_MM and v > thr_mm:
                return q + 1
    return 0


@njit(cache=True)
def _watch_line(points, n, R, ox, oy, floor, c0, r0, inv_r, step, thr_mm, watch):
    """The watch along the line of hit ``n`` (at horizontal range ``R``, from the sensor at
    ``(ox, oy)``), into ``watch`` (int8): sample ``k`` (at ``(k + ½)·step``) gets the side
    (:func:`_beside`) of the obstacle's cell the line last passed beside, if that was within
    :data:`WATCH_DISTANCE` before it, else 0. Every other sample is 0."""
    rows = floor.shape[0]
    cols = floor.shape[1]
    watch[:] = 0
    if not R > 0.0:
        return
    ux = (points[n, 0] - ox) / R
    uy = (points[n, 1] - oy) / R
    side = 0
    left = 0.0
    for k in range(watch.size):
        d = (k + 0.5) * step
        left -= step
        row, col, _fr, _fc = _grid_cell(ox + d * ux, oy + d * uy, c0, r0, inv_r, rows, cols)
        if row >= 0:
            q = _beside(floor, row, col, ux, uy, thr_mm)
            if q != 0:
                side = q
                left = WATCH_DISTANCE
        if left > 0.0:
            watch[k] = side


@njit(cache=True)
def _clear_ray(points, n, R, ox, oy, floor, stamp, c0, r0, inv_r, d0, d1, step, thr_mm,
               stamp_value, memory_ticks, hits, watch):
    """Clear the cells along the ray of hit ``n`` from horizontal distance ``d0`` to ``d1``:
    unknown cells, and cells holding an obstacle that nothing has hit or asserted for more
    than ``memory_ticks`` stamp ticks (a person who left; an obstacle's cell that a ray crosses
    beside it, in the part it leaves free, is hit again within a sweep) — never a drop: a beam
    above the floor's plane does not show that the floor is back. A cell fan hits pinned
    squares of (``hits``, :func:`hit_bit`; each at its hit moved on by :data:`HIT_SLACK`, at
    or behind the face it hit, :func:`fan_clear`) is cleared only by a ray through one of
    those quarter-cell squares: through the rest the ray passed beside what was hit (a pole's
    cell, a step's edge); it is then forgotten. Any other cell only from its central half:
    off its centre a ray may pass beside an obstacle that fills the rest of the cell (tried:
    off-centre samples where no neighbour was occupied gave free recall 0.83 for false-free
    2.2–3.3 % in the office, against 0.71 and 1.7 %). The samples are a third of a cell
    apart, the first at the centre of the step that holds ``d0`` (up to half a step before
    it). Returns the cells changed."""
    rows = floor.shape[0]
    cols = floor.shape[1]
    if not (R > 0.0 and d1 > d0):
        return 0
    ux = (points[n, 0] - ox) / R
    uy = (points[n, 1] - oy) / R
    n_set = 0
    first = step * math.floor(d0 / step) + 0.5 * step  # the first sample cleared
    d = first
    # the squares this ray crossed in the cell of its last sample, before the sample that
    # clears it (off its centre, beside its hits): a cleared cell starts with all of them
    pend_row = -1
    pend_col = -1
    pend = np.uint32(0)
    while d < d1:
        row, col, fr, fc = _grid_cell(ox + d * ux, oy + d * uy, c0, r0, inv_r, rows, cols)
        here = d
        d += step
        if row < 0:
            continue
        # the half-plane's watch at this distance (_watch_line): beside the unknown on the
        # side of an obstacle the line passed, the cell is left as it is
        w = int(here / step)
        if w < watch.size and watch[w] != 0:
            r2 = row + _SIDE_DR[watch[w] - 1]
            c2 = col + _SIDE_DC[watch[w] - 1]
            if 0 <= r2 < rows and 0 <= c2 < cols and floor[r2, c2] == UNKNOWN_MM:
                continue
        v = floor[row, col]
        # the squares the ray crosses here: at the sample and a third of a step either side
        # (within the ray's part and the cell)
        ar = fr - row
        ac = fc - col
        sq = np.uint32(hit_bit(ar, ac))
        tr = uy * inv_r * step / 3.0
        tc = ux * inv_r * step / 3.0
        for q in (-1.0, 1.0):
            e = here + q * step / 3.0
            if d0 <= e < d1 and abs(ar + q * tr) <= 0.5 and abs(ac + q * tc) <= 0.5:
                sq |= np.uint32(hit_bit(ar + q * tr, ac + q * tc))
        if row != pend_row or col != pend_col:
            pend_row = row
            pend_col = col
            pend = np.uint32(0)
        pend |= sq
        if not (v == UNKNOWN_MM or v > thr_mm):
            # free (or a drop): the squares it crossed are shown empty
            hits[row, col] = hits[row, col] | (sq << np.uint32(FREE_SHIFT))
            continue
        if v != UNKNOWN_MM and (np.uint16(stamp_value - stamp[row, col])
                                <= memory_ticks):
            continue  # hit (or asserted by the window) too recently
        h = hits[row, col] & np.uint32(0xFFFF)
        if h != 0:
            # the squares of the cell the ray crosses, sampled at a 16th of a cell around
            # this sample (the samples are a third of a cell apart)
            crossed = np.uint16(0)
            e = max(here - step, d0)
            e1 = min(here + step, d1)
            while e < e1:
                r2, c2, fr2, fc2 = _grid_cell(ox + e * ux, oy + e * uy, c0, r0, inv_r, rows,
                                              cols)
                if r2 == row and c2 == col:
                    crossed |= hit_bit(fr2 - row, fc2 - col)
                e += step * 0.1875
            if not h & crossed:
                continue  # beside the squares the hits pinned
        elif abs(fc - col) > 0.25 or abs(fr - row) > 0.25:
            continue
        floor[row, col] = 0
        stamp[row, col] = stamp_value
        hits[row, col] = pend << np.uint32(FREE_SHIFT)
        n_set += 1
    return n_set


#: Two floor pairs' cleared intervals whose ends lie this close (metres) touch, and are cleared
#: as one ray (:func:`fan_clear`): their ends are equal but for rounding.
RUN_TOUCH = 1e-9


#: How far a fan hit may lie short of the face it hit: the larger of a constant (metres) and a
#: fraction of the range — 2σ of the URG-04LX's range noise (±10 mm to 1 m, 1 % beyond); see
#: :func:`fan_clear`.
HIT_SLACK = (0.02, 0.02)
#: A band hit's face is placed at the mean horizontal range of the run of up to this many
#: neighbouring band hits of its half-plane either side of it (consecutive beams, each within
#: the hit's :data:`HIT_SLACK` of its range: a vertical face), and the slack that run's is
#: divided by √k for its k hits, down to :data:`FACE_SLACK_MIN` (:func:`fan_clear`).
FACE_RUN = 3
#: The least slack of a face's mean range, metres (:data:`FACE_RUN`).
FACE_SLACK_MIN = 0.01
#: The floor value (mm) :func:`fan_wedge` gives the cells it fills: free, as a ray's 0 mm is,
#: but told apart from it — a fill between two scan planes, no beam's evidence — so that a
#: beam that later finds an obstacle in it takes the fill back (:func:`fan_clear`).
WEDGE_MM = 1
#: How many cells around a hit that landed in a wedge's fill :func:`fan_clear` returns that
#: fill to unknown (1: the 3 × 3 block).
RETRACT_CELLS = 1


@njit(cache=True, inline="always")
def hit_bit(dr, dc):
    """The bit of the hit layer for a position ``(dr, dc)`` cells from a cell's centre (each in
    ``[-0.5, 0.5]``): the cell is split into 4 × 4 squares, bit ``4·row + column``."""
    sr = min(max(int((dr + 0.5) * 4.0), 0), 3)
    sc = min(max(int((dc + 0.5) * 4.0), 0), 3)
    return np.uint16(1 << (4 * sr + sc))


#: How far below a cell's highest reading (metres) a beam passing through it counts as having
#: passed where that reading was (:func:`_pass_through`).
PASS_BELOW = 0.03
#: The fewest squares of a cell the fans' hits must have pinned for a beam passing through
#: to clear it (:func:`_pass_through`): a thin pole's hits fill one or two.
PASS_MIN_SQUARES = 3
#: The most consecutive beams :func:`_pass_through` takes along one line on the floor.
PASS_GROUP = 32


@njit(cache=True, inline="always")
def _popcount16(v):
    """Set bits of a uint16."""
    c = 0
    x = np.int64(v)
    while x:
        x &= x - 1
        c += 1
    return c


@njit(cache=True)
def _pass_through(points, n0, n1, rng, ox, oy, oz, floor, stamp, hits, c0, r0, inv_r, margin,
                  step, thr_mm, obstacle_threshold, ceiling_threshold, stamp_value,
                  memory_ticks):
    """End the obstacle memory of the cells the beams of hits ``n0 … n1 − 1`` (one
    half-plane's consecutive beams that ended in the band or above it, ranges ``rng``) went
    through, each up to ``margin`` before its end: each cell holding an obstacle whose stamp
    is not this scan's (nothing hit or marked it in this scan) and that fan hits pinned
    at least :data:`PASS_MIN_SQUARES`
    squares (``hits``), where a beam ran within the obstacle band at a height from
    :data:`PASS_BELOW` under the cell's highest reading up to it, through one of the squares
    the hits pinned. What the cell recorded stood there at that height: a beam through it
    would have stopped. Its stamp is set ``memory_ticks`` + 1 ticks back, and nothing else
    changes: the next floor ray through its hit squares frees it (:func:`_clear_ray`), unless
    the window asserts it again first. The hits record where, not at what height, the cell
    was hit, so a static object whose top stands beside the squares its lower part was hit in
    (a chair's back over its seat) may be passed at its top's height; it never reads free or
    unknown for that. The beams' line on the floor is the farthest one's (they lie in one
    vertical plane, a scan's de-skew apart). Returns the cells whose memory it ended."""
    rows = floor.shape[0]
    cols = floor.shape[1]
    far = n0
    for k in range(n0, n1):
        if rng[k] > rng[far]:
            far = k
    R = rng[far]
    if not R > 0.0:
        return 0
    ux = (points[far, 0] - ox) / R
    uy = (points[far, 1] - oy) / R
    n_set = 0
    d = 0.5 * step
    fine = step * 0.1875
    while d < R - margin:
        here = d
        d += step
        row, col, _fr, _fc = _grid_cell(ox + here * ux, oy + here * uy, c0, r0, inv_r, rows,
                                        cols)
        if row < 0:
            continue
        v = floor[row, col]
        if v == UNKNOWN_MM or v <= thr_mm or stamp[row, col] == stamp_value:
            continue
        hb = hits[row, col]
        if _popcount16(hb & np.uint32(0xFFFF)) < PASS_MIN_SQUARES:
            continue  # hit over less of the cell than a thin pole covers
        top = v * 0.001
        crossed = np.uint16(0)
        for k in range(n0, n1):
            Rk = rng[k]
            if not Rk > here + margin:
                continue
            slope = (points[k, 2] - oz) / Rk
            e = max(here - step, 0.0)
            e1 = min(here + step, Rk - margin)
            while e < e1:
                ze = oz + slope * e
                if obstacle_threshold < ze < ceiling_threshold and top - PASS_BELOW <= ze <= top:
                    r2, c2, fr2, fc2 = _grid_cell(ox + e * ux, oy + e * uy, c0, r0, inv_r,
                                                  rows, cols)
                    if r2 == row and c2 == col:
                        crossed |= hit_bit(fr2 - row, fc2 - col)
                e += fine
        if hb & crossed:
            # the obstacle memory ends now; the cell stays what it is until a floor ray
            # through its hit squares frees it (_clear_ray): the hits have no height, and an
            # object whose top stands beside the squares its lower part was hit in (a
            # chair's back over its seat) must not read free or unknown for it
            stamp[row, col] = np.uint16(stamp_value - memory_ticks - np.uint16(1))
            n_set += 1
    return n_set


#: Metres: two neighbouring floor hits of a plane whose farther one lies more than this lower
#: than the nearer show no floor between them (:func:`fan_clear`): the farther beam fell into
#: something between — a hole's far wall a few centimetres down, seen past its near rim. Along
#: a floor, or a ramp down, two neighbours lie within a centimetre or so of each other
#: (range noise; 1 cm over 22 cm is 2.6°).
DIP = 0.03
#: Metres: the least depth under the floor's plane, and the least rise to a neighbouring floor
#: hit (each with one reading's height slack on top), of a floor hit on a face that falls away
#: under the floor — a hole's far wall, its top read as floor (:func:`_face_below`): its beam
#: shadows the half-plane from where it went under the plane, as a drop's does. The floor's
#: own range noise puts a hit 2 cm under the plane rarely (4σ at 4 m for the URG 45 cm up),
#: and a ramp's neighbouring hits lie nearly level.
FACE_DIP = 0.02
#: Metres before a face under the floor within which :func:`_face_below` does not look for the
#: floor's hits (those are the face's own, read short).
FACE_GAP = 0.05


@njit(cache=True)
def _face_below(points, n, n_points, rng, half, drop_below, obstacle_threshold, x_c, oz):
    """Whether floor hit ``n`` (under the floor's plane, which its beam from ``oz`` metres up
    crossed at ``x_c`` metres) lies on a face that falls away under the floor: its beam less
    steep than 45° (near the nadir the range noise moves a hit up and down, not out), the hit
    under the plane by more than :data:`FACE_DIP` and 1.5 times the height one reading's
    :data:`HIT_SLACK` (2σ) moves it, a neighbouring floor hit of its half-plane, within
    :data:`FACE_RUN` beams and no other hit between, higher by more than :data:`FACE_DIP`
    and that height slack and by more than their horizontal ranges differ — and no
    floor hit of the half-plane under the plane by half that between ``x_c`` and the face
    (:data:`FACE_GAP` before it): a ramp down, or a shallow pit's far wall, has its floor
    there, seen by the beams below; a hole has none."""
    h = points[n, 2]
    R = rng[n]
    drop_h = oz - h
    if not R > drop_h:
        return False  # steeper than 45°: near the nadir the range noise is all height
    # the height one reading's slack (HIT_SLACK, 2σ) moves the hit: more than that under the
    # plane, and more than that under its neighbour, or it may be the noise
    slant = math.sqrt(R * R + drop_h * drop_h)
    slack_h = max(HIT_SLACK[0], HIT_SLACK[1] * slant) * drop_h / slant
    if not h < -max(FACE_DIP, 1.5 * slack_h):
        return False
    steep = False
    for sgn in (-1, 1):
        m = n + sgn
        while 0 <= m < n_points and abs(m - n) <= FACE_RUN and not steep:
            hm = points[m, 2]
            if half[m] != half[n] or not (-drop_below < hm <= obstacle_threshold):
                break
            rise = hm - h
            if rise > FACE_DIP + slack_h and rise > abs(rng[m] - rng[n]):
                steep = True
            m += sgn
    if not steep:
        return False
    for m in range(n_points):
        hm = points[m, 2]
        if (half[m] == half[n] and -drop_below < hm < -0.5 * FACE_DIP
                and x_c < rng[m] < rng[n] - FACE_GAP):
            return False  # the floor under the plane is there: a ramp or a shallow pit
    return True


#: Metres past where a drop's beam went under the floor's plane that :func:`_mark_drop` starts
#: marking the drop (the floor's edge lies there, whatever the range noise: the crossing is
#: the beam's direction's, not its range's).
DROP_EDGE = 0.01


@njit(cache=True)
def _mark_drop(points, n, R, ox, oy, oz, floor, stamp, c0, r0, inv_r, drop_below, step,
               stamp_value):
    """Along the beam of hit ``n`` (more than ``drop_below`` under the floor), mark every cell
    from :data:`DROP_EDGE` past where the beam went under the floor's plane as a drop: no
    floor is at the floor's height there (the beam passed), and what lies under it is
    deeper than the beam, which ended deeper than ``drop_below``. Its floor takes the beam's
    depth there, or ``−drop_below`` where the beam ran shallower (a bound: at least that
    deep), unless it holds a deeper one or a floor reading above the ground's (> 0 mm: what
    the integration or a low hit wrote) — a wedge's fill (:data:`WEDGE_MM`) is free, no
    beam's evidence, and takes the drop as a ray's free cell (0 mm) does. Until session 17
    the marks began only where the beam ran ``drop_below`` deep (44 cm past a dock's edge
    seen from 2 m, the URG 45 cm up), and rays of other planes, along the edge, freed the
    cells between (an outsider's dock, tests/test_outsider_scenes.py). Returns the cells
    changed."""
    rows = floor.shape[0]
    cols = floor.shape[1]
    h = points[n, 2]
    if not R > 0.0:
        return 0
    ux = (points[n, 0] - ox) / R
    uy = (points[n, 1] - oy) / R
    slope = (h - oz) / R  # height change per metre
    d = oz / -slope + DROP_EDGE  # past where the beam went under the floor's plane
    shallowest = -round(drop_below * 1000.0)
    n_set = 0
    while d <= R:
        depth = oz + slope * d
        row, col, _fr, _fc = _grid_cell(ox + d * ux, oy + d * uy, c0, r0, inv_r, rows, cols)
        d += step
        if row < 0:
            continue
        mm = max(min(round(depth * 1000.0), shallowest), -32767.0)
        v = floor[row, col]
        if v != UNKNOWN_MM and ((v > 0 and v != WEDGE_MM) or v <= mm):
            continue  # an obstacle, or a deeper drop already
        floor[row, col] = np.int16(mm)
        stamp[row, col] = stamp_value
        n_set += 1
    return n_set



#: The most neighbouring beams on each side :func:`_tall_face` walks.
TALL_FACE_BEAMS = 64


@njit(cache=True, inline="always")
def _tall_face(points, n, n_points, R, ox, oy, fx, fy, mark_below, resolution):
    """Whether hit ``n`` (range ``R``) lies on a face that stands as high as ``mark_below``:
    walking its neighbours in the scan (either way, at most :data:`TALL_FACE_BEAMS`) while
    they stay in its half-plane and within half a cell of its range (on the same face), one
    hit at ``mark_below`` or higher. Such a hit is the window's to map (its rows keep the
    face), and range noise may have brought it short of the face's cell."""
    front = (points[n, 0] - ox) * fx + (points[n, 1] - oy) * fy >= 0.0
    for step in (-1, 1):
        k = n + step
        while 0 <= k < n_points and abs(k - n) <= TALL_FACE_BEAMS:
            dx = points[k, 0] - ox
            dy = points[k, 1] - oy
            if (dx * fx + dy * fy >= 0.0) != front:
                break
            if not abs(math.sqrt(dx * dx + dy * dy) - R) <= 0.5 * resolution:
                break
            if points[k, 2] >= mark_below:
                return True
            k += step
    return False


@njit(cache=True, inline="always")
def _to_cell_edge(t, a, v):
    """``t`` (metres along a line), or less: as far as the line, at offset ``a`` (cells,
    within ±½) from a cell's centre along one axis and moving ``v`` cells a metre along it,
    goes before it leaves the cell on that axis."""
    if v > 0.0:
        return min(t, (0.5 - a) / v)
    if v < 0.0:
        return min(t, (-0.5 - a) / v)
    return t


@njit(cache=True)
def fan_clear(points, n_points, ox, oy, oz, fx, fy, floor, stamp, hits, x0, y0, resolution,
              obstacle_threshold, ceiling_threshold, drop_below, margin, stamp_value,
              angle_increment, memory_ticks, reach=None, mark_below=-math.inf):
    """Clear the floor cells over which one scan's vertical fan shows the obstacle band empty.

    ``points[:n_points]`` are the scan's hits in ``map`` (z = height above the floor), from the
    sensor at ``(ox, oy, oz)``; ``(fx, fy)`` is the horizontal direction of the scan plane
    (its forward half; hits behind the sensor form the backward half, handled alike). In the
    plane, at horizontal distance ``d``, the band of heights ``[0, ceiling_threshold]`` is
    shown empty when no beam that would have crossed it at ``d`` stopped before. A hit at
    range ``R`` and height ``h`` inside ``(obstacle_threshold, ceiling_threshold)`` stopped a
    beam in the band, so from ``R − margin`` on the plane's band is not known empty (the space
    behind it, under a tabletop or a seat, or beyond a low step, is in its shadow); a hit
    deeper than ``drop_below`` under the floor (a drop) shadows from ``margin`` before its beam
    went under the floor, and along it the cells from :data:`DROP_EDGE` past that crossing
    are marked as drops (no floor can be at the floor's height there: the beam passed; session
    17); so does a floor hit on a face falling under the floor (:func:`_face_below`: a hole's
    far wall). Each half-plane is known empty only out to its first shadow. The
    beams that reached the floor (hits from ``−drop_below`` to ``obstacle_threshold`` high)
    passed over everything nearer, but show the floor only where they hit it: two neighbouring
    floor hits (consecutive points of one half-plane, no miss between them) at ranges
    ``R₁ < R₂`` clear the farther one's ray from ``R₁ − margin`` to ``R₂ − margin`` or to the
    half-plane's first shadow,
    whichever is nearer — if they lie no farther apart than a cell plus twice the plane's
    floor-hit spacing there (``R₂²·angle_increment / oz``), and the farther lies no more than
    :data:`DIP` lower than the nearer (session 17: a hole between them). A wider gap between
    the floor hits
    (a drop no beam of the plane went into, seen past by a hit on its far wall) is never
    cleared; nor is the floor past a beam that hit anything else. The pairs' intervals of a
    half-plane that overlap or touch, in beam order, are cleared as one ray along the line of
    their farthest hit (session 12: near the sensor the pairs lie millimetres apart and each
    sampled again the step the last one had; :func:`clear_scan_tiles` 70 → 47 µs a call on the
    office stream; not bit for bit: the squares rays crossed differ, and 36 of the office's 40
    runs changed, their means by less than 0.1 point, docs/experiments.md).

    First, every hit in the band that landed in a cell a wedge filled (floor
    :data:`WEDGE_MM`, :func:`fan_wedge`: free between two planes, no beam's evidence) shows
    that something stood there between the planes: the wedges' fill within
    :data:`RETRACT_CELLS` of each such cell goes back to unknown, for all of them before
    anything else (office, 20 seeds: false-free 1.10 → 0.77 % at 10 cm and 1.47 → 1.30 % at
    20 cm, free recall 0.905 → 0.900 and 0.907 → 0.903). A ray's free cells (0 mm) stay; a
    fill a ray later crossed is still a fill (rays clear only unknown and obstacle cells), and
    every band hit counts here, also one range noise may have brought short of the next cell.

    Every hit in the band sets a quarter-cell square's bit in its cell of ``hits`` (uint32,
    the low half, :func:`hit_bit`: where in the cell something was hit, which
    :func:`_clear_ray` needs a ray through to clear it; a sure hit also takes that square out
    of the high half, :data:`FREE_SHIFT`) — if it would still lie in that cell
    :data:`HIT_SLACK` farther along
    its beam (else it may be a short reading of the next cell's face); the square is the one
    of that moved-on position, the farthest the face it hit may lie within the noise. The
    face's position is the mean horizontal range of the run of neighbouring band hits of the
    half-plane within the slack of the hit's range (up to :data:`FACE_RUN` beams either side:
    a vertical face), and the slack is divided by √k for those k hits (no less than
    :data:`FACE_SLACK_MIN`), so that a face read by several beams pins its own cell — the
    next one when the reading is short of it — where one noisy reading would pin none (a
    face entering its cell by less than the slack of one reading: office, 20 seeds,
    false-free 0.52 → 0.48 % at 10 cm and 1.07 → 1.02 % at 20 cm, free recall and ghosts
    unchanged, false-occupied 1.53 → 1.50 % at 20 cm). The moved-on square lies behind
    the face of a deep object, where a floor ray grazing the face does not pass (with the
    reading's own square, which holds the face and the floor just before it, such a ray
    freed a step's edge: office, 20 seeds, false-free 0.56 → 0.52 % at 10 cm and 1.11 →
    1.07 % at 20 cm; a thin object's square lies behind it instead, where a ray passing
    behind it frees the cell) — and refreshes the stamp
    of the obstacle its cell holds (whatever the slack); a hit in the band
    lower than ``mark_below`` (metres; default none) also marks its cell with its height, the
    highest winning and never over a drop, as the integration does (a low step's top, which
    the window loses: its
    10 cm rows keep the nearest reading, the step's face below the threshold) — unless range
    noise may have brought it from the next cell (as for ``hits``) and its neighbouring beams
    hit the same face higher than ``mark_below`` (:func:`_tall_face`: a wall's or a desk's
    foot, which the window maps; marked, its short readings made the cell before the face
    occupied). How a ray
    clears cells is :func:`_clear_ray`'s (an obstacle's cell only once nothing has hit it for
    ``memory_ticks``; none beside the unknown where its half-plane's line passed an obstacle's
    cell within :data:`WATCH_DISTANCE` before: :func:`_watch_line`, along the line of the
    half-plane's farthest floor hit, worked out before any ray clears); a cleared cell's
    floor becomes 0 mm (observed free), its stamp ``stamp_value``. A beam that ended in the
    band or above it also ends the obstacle memory of the cells it passed where their highest
    reading was, through where they were hit (:func:`_pass_through`: a person who left; the
    next floor ray through them frees them).
    With ``reach`` (a float64 array of 2), each half-plane's **reach** is written to it: the
    far end of its cleared rays, contiguous from the sensor (gaps of up to a cell), 0 where
    none (:func:`fan_wedge` fills between two planes out to it). Returns the cell updates of
    the rays and the drop marks — a drop's cell deepened by a later sample of its beam counts
    again, and low-hit marks, refreshed stamps and hit bits are not counted: a measure of the
    work done, not a count of distinct cells.
    """
    inv_r = 1.0 / resolution
    c0 = float(round(x0 * inv_r))  # the grid's first cell in the map's cell index
    r0 = float(round(y0 * inv_r))
    thr_mm = round(obstacle_threshold * 1000.0)
    drop_mm = round(drop_below * 1000.0)
    shadow = np.full(2, math.inf)
    rng = np.empty(n_points)
    half = np.empty(n_points, dtype=np.int8)
    # pass 0: a hit in the band that landed in a wedge's fill shows that fill wrong there (an
    # obstacle stood between two planes, a person 24 cm across 28 cm between them): the
    # fill around it goes back to unknown. The cells are found first, then unknown, so
    # that the points' order does not matter
    found_r = np.empty(n_points, dtype=np.int64)
    found_c = np.empty(n_points, dtype=np.int64)
    n_found = 0
    for n in range(n_points):
        h = points[n, 2]
        if not (obstacle_threshold < h < ceiling_threshold and math.isfinite(points[n, 0])
                and math.isfinite(points[n, 1])):
            continue
        row, col, _fr, _fc = _grid_cell(points[n, 0], points[n, 1], c0, r0, inv_r,
                                        floor.shape[0], floor.shape[1])
        if row >= 0 and floor[row, col] == WEDGE_MM:
            found_r[n_found] = row
            found_c[n_found] = col
            n_found += 1
    for q in range(n_found):
        for i in range(max(found_r[q] - RETRACT_CELLS, 0),
                       min(found_r[q] + RETRACT_CELLS + 1, floor.shape[0])):
            for j in range(max(found_c[q] - RETRACT_CELLS, 0),
                           min(found_c[q] + RETRACT_CELLS + 1, floor.shape[1])):
                if floor[i, j] == WEDGE_MM:
                    floor[i, j] = UNKNOWN_MM
                    hits[i, j] = hits[i, j] & np.uint32(0xFFFF)
    # every point's horizontal range and half-plane first: pass 1 reads its neighbours' for
    # the faces' mean ranges (a non-finite point's half becomes -1 there; it breaks any run)
    for n in range(n_points):
        dx = points[n, 0] - ox
        dy = points[n, 1] - oy
        rng[n] = math.sqrt(dx * dx + dy * dy)
        half[n] = 0 if dx * fx + dy * fy >= 0.0 else 1
    # pass 1: where each half-plane's first shadow begins
    for n in range(n_points):
        dx = points[n, 0] - ox
        dy = points[n, 1] - oy
        h = points[n, 2]
        R = rng[n]
        hp = half[n]
        if not (math.isfinite(R) and math.isfinite(h)):
            half[n] = -1
            continue
        if obstacle_threshold < h < ceiling_threshold:
            start = R - margin
            # a hit refreshes the obstacle its cell holds: the cell is seen to be there still
            row, col, _fr, _fc = _grid_cell(points[n, 0], points[n, 1], c0, r0, inv_r,
                                            floor.shape[0], floor.shape[1])
            sure = False
            if row >= 0 and R > 0.0:
                # a hit pins a square only if its cell holds what it hit whatever the range
                # noise: moved on along its beam by HIT_SLACK (a short reading of a face in
                # the next cell lands here too, and may not pin this cell)
                slack = max(HIT_SLACK[0], HIT_SLACK[1] * R)
                # the face: at the mean range of the run of neighbouring band hits at nearly
                # this range (FACE_RUN), its slack divided by √k
                total = R
                k = 1
                for sgn in (-1, 1):
                    m = n + sgn
                    while 0 <= m < n_points and abs(m - n) <= FACE_RUN:
                        hm = points[m, 2]
                        if not (obstacle_threshold < hm < ceiling_threshold
                                and half[m] == hp
                                and abs(rng[m] - R) <= slack):
                            break
                        total += rng[m]
                        k += 1
                        m += sgn
                face = total / k
                deep = slack
                slack = max(slack / math.sqrt(k), FACE_SLACK_MIN)
                ex = ox + dx / R * face
                ey = oy + dy / R * face
                frow, fcol, ffr, ffc = _grid_cell(ex, ey, c0, r0, inv_r, floor.shape[0],
                                                  floor.shape[1])
                r2, c2, _c, _d = _grid_cell(ex + slack * dx / R, ey + slack * dy / R, c0, r0,
                                            inv_r, floor.shape[0], floor.shape[1])
                if frow >= 0 and r2 == frow and c2 == fcol:
                    # the square pinned: one reading's slack behind the face, or where the
                    # beam leaves the cell if that comes first (t in metres along the beam)
                    vr = dy / R * inv_r
                    vc = dx / R * inv_r
                    ar = ffr - frow
                    ac = ffc - fcol
                    t = _to_cell_edge(_to_cell_edge(deep, ar, vr), ac, vc)
                    fr2 = frow + ar + t * vr
                    fc2 = fcol + ac + t * vc
                    # inside a deep object that square is behind the face, where a floor
                    # ray grazing the face does not pass (the face's own square holds the
                    # floor before it too: such a ray freed a step's edge in the office). A
                    # thin object's lies behind it, where a ray passing behind the object
                    # frees the cell (docs/design.md)
                    hb_ = hit_bit(fr2 - frow, fc2 - fcol)
                    # hit there: that square is no longer shown empty
                    hits[frow, fcol] = ((hits[frow, fcol] | hb_)
                                        & ~(np.uint32(hb_) << np.uint32(FREE_SHIFT)))
                    # (the face's cell may be the next one, the reading short of it)
                    sure = frow == row and fcol == col
            if row >= 0 and floor[row, col] != UNKNOWN_MM and floor[row, col] > thr_mm:
                stamp[row, col] = stamp_value
            if h < mark_below and row >= 0 and (sure or not _tall_face(
                    points, n, n_points, R, ox, oy, fx, fy, mark_below, resolution)):
                # a low obstacle (a step) the window's 1-cell rows lose behind the floor
                # readings in front of it: the hit marks its cell, the highest reading wins —
                # unless range noise may have brought it from the next cell and the beams
                # above it hit the same face higher (a wall's foot: the window maps it)
                mm = np.int16(round(h * 1000.0))
                v = floor[row, col]
                if v == UNKNOWN_MM or (-drop_mm < v < mm):
                    floor[row, col] = mm
                    stamp[row, col] = stamp_value
        elif h <= -drop_below:
            start = R * oz / (oz - h) - margin if oz > 0.0 else 0.0
        elif h < -FACE_DIP and oz > 0.0:
            # a floor hit under the floor's plane on a face that falls away (a hole's far
            # wall): its beam ran under the floor from where it crossed the plane, as a
            # drop's did, so the plane's floor is not known from there on
            x_c = R * oz / (oz - h)
            if not _face_below(points, n, n_points, rng, half, drop_below, obstacle_threshold,
                               x_c, oz):
                continue
            start = x_c - margin
        else:
            continue
        if start < shadow[hp]:
            shadow[hp] = start
    # pass 2: the floor beams clear their rays up to the shadow, pair by pair of neighbouring
    # floor hits; a beam that went deeper than ``drop_below`` under the floor's plane shows
    # that the floor is missing where it did
    step = resolution / 3.0
    n_set = 0
    # the cleared intervals, for each half-plane's run contiguous from the sensor
    iv0 = np.empty(n_points)
    iv1 = np.empty(n_points)
    ivh = np.empty(n_points, dtype=np.int8)
    n_iv = 0
    # each half-plane's watch (_watch_line), along the line of its farthest floor hit: the
    # floor rays of a half-plane lie on one line on the floor, a scan's de-skew apart
    far_hit = np.full(2, -1, dtype=np.int64)
    for n in range(n_points):
        hp = half[n]
        if hp >= 0 and -drop_below < points[n, 2] <= obstacle_threshold and (
                far_hit[hp] < 0 or rng[n] > rng[far_hit[hp]]):
            far_hit[hp] = n
    n_watch = 1
    for hp in range(2):
        if far_hit[hp] >= 0:
            n_watch = max(n_watch, int(rng[far_hit[hp]] / step) + 2)
    watch = np.zeros((2, n_watch), dtype=np.int8)
    for hp in range(2):
        if far_hit[hp] >= 0:
            _watch_line(points, far_hit[hp], rng[far_hit[hp]], ox, oy, floor, c0, r0, inv_r,
                        step, thr_mm, watch[hp])
    prev = -1  # the previous hit, if it was a floor hit
    # the pairs' cleared intervals of a half-plane that overlap or touch, in beam order, are
    # cleared as one ray, along the line of their farthest hit: the pairs near the sensor are
    # millimetres apart, and each would sample again the step a third of a cell long that
    # the last one did (the half-plane's floor rays lie on one line, a scan's de-skew apart:
    # in a 60 s office run at 10 cm, the floor hits lay a median 1-3 mm and at most 9.4 mm
    # off their half-plane's farthest hit's line; the bound grows with the robot's sideways
    # speed and turn rate times the scan's 0.1 s)
    run_far = -1
    run_hp = -1
    run_d0 = 0.0
    run_d1 = 0.0
    for n in range(n_points):
        hp = half[n]
        h = points[n, 2]
        if hp >= 0 and h <= -drop_below and oz > 0.0:
            if run_far >= 0:
                n_set += _clear_ray(points, run_far, rng[run_far], ox, oy, floor, stamp, c0,
                                    r0, inv_r, run_d0, run_d1, step, thr_mm, stamp_value,
                                    memory_ticks, hits, watch[run_hp])
                run_far = -1
            n_set += _mark_drop(points, n, rng[n], ox, oy, oz, floor, stamp, c0, r0, inv_r,
                                drop_below, step, stamp_value)
        if hp < 0 or not (-drop_below < h <= obstacle_threshold):
            prev = -1
            continue
        p = prev
        prev = n
        if p < 0 or half[p] != hp:
            continue
        # the floor is shown between two neighbouring floor hits no farther apart than a cell
        # and twice the beams' spacing on the floor there: a wider gap (a drop no beam of the
        # plane went into, seen past by a hit on its far side) stays unknown
        far = n if rng[n] >= rng[p] else p
        R = rng[far]
        near = rng[p] + rng[n] - R
        spacing = R * R * angle_increment / oz if oz > 0.0 else 0.0
        if R - near > resolution + 2.0 * spacing:
            continue
        # the farther hit fell from the nearer by more than a floor's noise or a ramp's: the
        # farther beam went into something between them (a hole's far wall a few cm down,
        # seen past its near rim: session 17, an outsider's hole): no floor is shown there
        if points[p if far == n else n, 2] - points[far, 2] > DIP:
            continue
        d0 = max(near - margin, 0.0)
        d1 = min(R - margin, shadow[hp])
        if d1 > d0:
            iv0[n_iv] = d0
            iv1[n_iv] = d1
            ivh[n_iv] = hp
            n_iv += 1
            # (touching: equal but for the rounding of near, a sum less a range)
            if (run_far >= 0 and hp == run_hp and d0 <= run_d1 + RUN_TOUCH
                    and d1 >= run_d0 - RUN_TOUCH):
                run_d0 = min(run_d0, d0)
                run_d1 = max(run_d1, d1)
                if R > rng[run_far]:
                    run_far = far
            else:
                if run_far >= 0:
                    n_set += _clear_ray(points, run_far, rng[run_far], ox, oy, floor, stamp,
                                        c0, r0, inv_r, run_d0, run_d1, step, thr_mm,
                                        stamp_value, memory_ticks, hits, watch[run_hp])
                run_far = far
                run_hp = hp
                run_d0 = d0
                run_d1 = d1
    if run_far >= 0:
        n_set += _clear_ray(points, run_far, rng[run_far], ox, oy, floor, stamp, c0, r0,
                            inv_r, run_d0, run_d1, step, thr_mm, stamp_value, memory_ticks,
                            hits, watch[run_hp])
    # pass 3: a beam that went on past where a cell's highest reading was, at that height
    # and through a square the fans hit it in, shows that reading gone (a person who left).
    # The beams of a run of up to PASS_GROUP consecutive ones of a half-plane that ended in
    # the band or above share one line on the floor (a vertical plane): it is walked once
    n = 0
    while n < n_points:
        if half[n] < 0 or not points[n, 2] > obstacle_threshold:
            n += 1
            continue
        m = n + 1
        while (m < n_points and m - n < PASS_GROUP and half[m] == half[n]
               and points[m, 2] > obstacle_threshold):
            m += 1
        _pass_through(points, n, m, rng, ox, oy, oz, floor, stamp, hits, c0, r0, inv_r,
                      margin, step, thr_mm, obstacle_threshold, ceiling_threshold,
                      stamp_value, memory_ticks)
        n = m
    if reach is not None:
        order = np.argsort(iv0[:n_iv])
        for hp in range(2):
            far_end = 0.0
            for q in order:
                if ivh[q] != hp:
                    continue
                if iv0[q] > far_end + resolution:
                    break
                far_end = max(far_end, iv1[q])
            reach[hp] = far_end
    return n_set


@njit(cache=True)
def fan_wedge(floor, stamp, hits, x0, y0, resolution, ax, ay, bx, by, ux, uy, vx, vy, d,
              margin, obstacle_mm, drop_mm, stamp_value):
    """Clear the unknown cells between two neighbouring scan planes of a sweep.

    ``(ax, ay)`` and ``(bx, by)`` are the sensor's positions at the previous plane and this
    one, ``(ux, uy)`` and ``(vx, vy)`` their directions (unit vectors). The region is the
    triangle from the two positions' midpoint along both directions out to ``d`` metres — the
    nearer of the two planes' reaches (:func:`fan_clear`): both planes showed the band empty
    and the floor there (the sensor moves a few centimetres between two scans; one apex keeps
    the region a triangle where two would cross). It stops ``margin`` before the nearest cell
    inside it (from that apex) that holds an obstacle or a drop, or that fan hits landed in
    (``hits``' low half nonzero, :func:`fan_clear`: something was hit there even if no reading
    of it reached the cell yet): the planes passed beside it, and what lies behind it between them
    is not shown empty. Cells whose centre lies inside
    (cell ``(i, j)`` of the grids at the map's cell ``(round(y0/r) + i, round(x0/r) + j)``)
    are tested; only unknown ones change: floor :data:`WEDGE_MM` (free, filled between two
    planes: :func:`fan_clear` takes it back around a later hit in it), stamp
    ``stamp_value``, and no squares rays crossed (``hits``' high half: those of an earlier
    free spell are no evidence for the fill). An obstacle cell stays what it is (a later
    reading of it wins over the free value). This fills the comb of unknown a sweep leaves
    between its scan planes, 5.4° apart at the dissertation's speed. Returns the cells
    changed.
    """
    rows = floor.shape[0]
    cols = floor.shape[1]
    inv_r = 1.0 / resolution
    c0 = float(round(x0 * inv_r))
    r0 = float(round(y0 * inv_r))
    mx = 0.5 * (ax + bx)
    my = 0.5 * (ay + by)
    px = np.array([mx, mx + d * ux, mx + d * vx])
    py = np.array([my, my + d * uy, my + d * vy])
    # orientation of the triangle, so that 'inside' is on one side of every edge
    area = (px[1] - px[0]) * (py[2] - py[0]) - (py[1] - py[0]) * (px[2] - px[0])
    sgn = 1.0 if area > 0.0 else -1.0
    if abs(area) < 1e-12:
        return 0
    j_lo = max(int(math.floor(px.min() * inv_r - c0)), 0)
    j_hi = min(int(math.ceil(px.max() * inv_r - c0)), cols - 1)
    i_lo = max(int(math.floor(py.min() * inv_r - r0)), 0)
    i_hi = min(int(math.ceil(py.max() * inv_r - r0)), rows - 1)
    limit = d
    for pass_ in range(2):
        n_set = 0
        for i in range(i_lo, i_hi + 1):
            y = (i + r0) * resolution
            for j in range(j_lo, j_hi + 1):
                x = (j + c0) * resolution
                inside = True
                for k in range(3):
                    w = (k + 1) % 3
                    cr = (px[w] - px[k]) * (y - py[k]) - (py[w] - py[k]) * (x - px[k])
                    if cr * sgn < 0.0:
                        inside = False
                        break
                if not inside:
                    continue
                dist = math.sqrt((x - mx) ** 2 + (y - my) ** 2)
                v = floor[i, j]
                if pass_ == 0:
                    if ((v != UNKNOWN_MM and (v > obstacle_mm or v <= -drop_mm))
                            or (hits[i, j] & np.uint32(0xFFFF))):
                        limit = min(limit, dist - margin)
                elif v == UNKNOWN_MM and dist < limit:
                    floor[i, j] = WEDGE_MM
                    stamp[i, j] = stamp_value
                    hits[i, j] = hits[i, j] & np.uint32(0xFFFF)
                    n_set += 1
    return n_set


@njit(cache=True)
def tiles_forget(points, floor, ceiling, lut, lut0, limits, params):
    """:func:`global_assign`'s ``overwrite`` pass on the tiles (arguments as
    :func:`tiles_assign`'s; ``lut`` must cover every point's tile): every known cell a finite
    point reaches, within the limits, forgets its floor (a point below the ceiling threshold)
    or its ceiling."""
    inv_r = 1.0 / params[0]
    ceiling_threshold = params[1]
    mask = (1 << TILE_SHIFT) - 1
    for n in range(points.shape[0]):
        x = points[n, 0]
        y = points[n, 1]
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(points[n, 2])):
            continue
        fj = math.floor(x * inv_r + 0.5)
        fi = math.floor(y * inv_r + 0.5)
        if not (limits[0] <= fi <= limits[1] and limits[2] <= fj <= limits[3]):
            continue
        i = int(fi)
        j = int(fj)
        t = lut[(i >> TILE_SHIFT) - lut0[0], (j >> TILE_SHIFT) - lut0[1]]
        if t >= 0:
            if points[n, 2] < ceiling_threshold:
                floor[t, i & mask, j & mask] = UNKNOWN_MM
            else:
                ceiling[t, i & mask, j & mask] = UNKNOWN_MM


@njit(cache=True, inline="always")
def _class_mm(obstacle_threshold, drop_below):
    """The floor layer's class thresholds in millimetres, as the occupancy reads them (a value
    above the first is an obstacle, one at or below minus the second a drop); −inf stays."""
    o = float(round(obstacle_threshold * 1000.0)) if math.isfinite(obstacle_threshold) \
        else obstacle_threshold
    d = float(round(drop_below * 1000.0)) if math.isfinite(drop_below) else drop_below
    return o, d


@njit(cache=True, inline="always")
def _is_obstacle(v, obstacle_mm, drop_mm):
    """Whether a known floor value (mm) is an obstacle or a drop."""
    return v != UNKNOWN_MM and (v > obstacle_mm or v <= -drop_mm)


@njit(cache=True, inline="always")
def _supports(mm, v, obstacle_mm, drop_mm):
    """Whether a floor reading of ``mm`` supports the value ``v`` its cell now holds: both an
    obstacle (or drop), or both floor."""
    return (mm > obstacle_mm or mm <= -drop_mm) == _is_obstacle(v, obstacle_mm, drop_mm)


@njit(cache=True)
def tiles_assign(points, frame, floor, ceiling, stamp, keys, count, lut, lut0, limits, params,
                 stamp_value, state, out, deferred):
    """:func:`global_assign` (without ``overwrite``: :func:`tiles_forget` first) on the global
    map's tiles, the same rule cell for cell (but for the sensor's short readings, below),
    resumable.

    ``points`` are moved into ``map`` on the way: ``frame`` = ``(cos yaw, sin yaw, x, y, dz,
    sx, sy)`` of a pose, each point taken at ``(c·px − s·py + x, s·px + c·py + y, pz + dz)``,
    bit for bit :meth:`~baywindow.Pose2D.transform_points` (``(1, 0, 0, 0, 0, …)`` leaves them
    as they are). ``(sx, sy)`` is the sensor's ``map`` position (NaN, or a frame of 5: none):
    a reading in the obstacle band (with classes) that :data:`HIT_SLACK` farther along its line
    from the sensor would lie in the next cell, where an obstacle stands, writes nothing — it
    may be a short reading of that obstacle's face. Such readings are put off (their indices
    in ``deferred``, int64, at least one a point; ``state[3]`` counts them) and taken after
    every other reading of the call, so that the obstacles those wrote count whatever the
    points' order (among themselves, the order still decides); with the sensor the result is
    so not :func:`global_assign`'s where that rule acts.

    ``floor``, ``ceiling``, ``stamp`` are the tile pools, shape ``(T, 32, 32)``; ``keys`` and
    ``count`` record a new tile (:func:`~.tiles.new_tile`). ``lut[a, b]`` is the pool index of
    tile ``(lut0[0] + a, lut0[1] + b)``, −1 absent: the map's tile directory, or a table over
    the points' box. Only cells ``(i, j)`` with ``limits[0] <= i <= limits[1]`` and
    ``limits[2] <= j <= limits[3]`` (float64: the map's bound, or ±2⁶²) are touched; the
    finite points beyond them are counted in ``state[2]``. ``params`` is ``(resolution,
    ceiling_threshold, ceiling_height, obstacle_threshold, drop_below)``.

    Starts at step ``state[0]`` (point ``state[0]``, or from ``N`` on the put-off point
    ``deferred[state[0] − N]``), with ``state[1]`` points assigned so far. Returns 0 with
    ``state[0]`` = the number of points when all are done (``state[1]`` the points assigned),
    or −1 when the step's point needs a tile beyond ``lut``, or a new tile and the pool is
    full: ``out[:2]`` is then its cell ``(i, j)``; the caller makes room and calls again."""
    inv_r = 1.0 / params[0]
    ceiling_threshold = params[1]
    ceiling_height = params[2]
    obstacle_threshold = params[3]
    drop_below = params[4]
    obstacle_mm, drop_mm = _class_mm(obstacle_threshold, drop_below)
    classes = math.isfinite(obstacle_threshold)  # else every reading writes the stamp
    lo_i = limits[0]
    hi_i = limits[1]
    lo_j = limits[2]
    hi_j = limits[3]
    # the test costs a fifth of the loop: an unbounded map's limits (±2⁶²) test only for
    # positions no map could be asked to hold, and those would overflow the cell index
    bounded = lo_i > -4.6e18 or hi_i < 4.6e18 or lo_j > -4.6e18 or hi_j < 4.6e18
    ti0 = lut0[0]
    tj0 = lut0[1]
    lw = lut.shape[1]
    ulh = np.uint64(lut.shape[0])
    ulw = np.uint64(lw)
    cap = keys.shape[0]
    # flat layers and unsigned indices: numba checks every signed index for a negative one,
    # which cost a third of this loop
    fl = floor.reshape(-1)
    ce = ceiling.reshape(-1)
    sp = stamp.reshape(-1)
    lt = lut.reshape(-1)
    mask = (1 << TILE_SHIFT) - 1
    fc = frame[0]
    fs = frame[1]
    fx = frame[2]
    fy = frame[3]
    fz = frame[4]
    # the sensor's map position (NaN: none); an obstacle reading that range noise may have
    # brought short of the next cell along its line from the sensor, where an obstacle stands,
    # is that obstacle's: it writes nothing here
    sx = frame[5] if frame.shape[0] >= 7 else math.nan
    sy = frame[6] if frame.shape[0] >= 7 else math.nan
    spill = math.isfinite(sx) and math.isfinite(sy) and classes
    n_pts = points.shape[0]
    n_assigned = state[1]
    # with the sensor, the readings in the band that noise may have brought short of the
    # next cell are put off until every other reading is written, so that they see every
    # obstacle of this call whatever the points' order (state[0] counts on through both)
    k = state[0]
    while True:
        late = k >= n_pts
        if not late:
            n = k
        elif k < n_pts + state[3]:
            n = deferred[k - n_pts]
        else:
            break
        cur = k
        k += 1
        px = points[n, 0]
        py = points[n, 1]
        x = fc * px - fs * py + fx
        y = fs * px + fc * py + fy
        z = points[n, 2] + fz
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
            continue
        fj = math.floor(x * inv_r + 0.5)
        fi = math.floor(y * inv_r + 0.5)
        i = int(fi)
        j = int(fj)
        short = False
        i2 = i
        j2 = j
        if spill and obstacle_threshold < z < ceiling_threshold:
            dx = x - sx
            dy = y - sy
            R = math.sqrt(dx * dx + dy * dy)
            if R > 0.0 and not (bounded and not (lo_i <= fi <= hi_i and lo_j <= fj <= hi_j)):
                sl = max(HIT_SLACK[0], HIT_SLACK[1] * R) / R
                i2 = int(math.floor((y + sl * dy) * inv_r + 0.5))
                j2 = int(math.floor((x + sl * dx) * inv_r + 0.5))
                short = i2 != i or j2 != j
        if short and not late:
            deferred[state[3]] = n
            state[3] += 1
            continue
        if bounded and not (lo_i <= fi <= hi_i and lo_j <= fj <= hi_j):
            state[2] += 1
            continue
        a = (i >> TILE_SHIFT) - ti0
        b = (j >> TILE_SHIFT) - tj0
        if np.uint64(a) >= ulh or np.uint64(b) >= ulw:  # one test each: negative wraps
            state[0] = cur
            state[1] = n_assigned
            out[0] = i
            out[1] = j
            return -1
        t = lt[np.uint64(a * lw + b)]
        cell = ((i & mask) << TILE_SHIFT) + (j & mask)
        if short:
            # an obstacle in the next cell along the line: this reading may be its face's
            a2 = (i2 >> TILE_SHIFT) - ti0
            b2 = (j2 >> TILE_SHIFT) - tj0
            if np.uint64(a2) < ulh and np.uint64(b2) < ulw:
                t2 = lt[np.uint64(a2 * lw + b2)]
                if t2 >= 0:
                    v2 = fl[np.uint64((t2 << (2 * TILE_SHIFT))
                                      + ((i2 & mask) << TILE_SHIFT) + (j2 & mask))]
                    if v2 != UNKNOWN_MM and v2 > obstacle_mm:
                        continue
        if z < ceiling_threshold:
            mm = min(max(round(z * 1000.0), -32767.0), 32767.0)
            old = UNKNOWN_MM if t < 0 else fl[np.uint64((t << (2 * TILE_SHIFT)) + cell)]
            if old == UNKNOWN_MM and -drop_below < z <= obstacle_threshold:
                continue
        elif t >= 0:
            mm = min(max(round((ceiling_height - z) * 1000.0), -32767.0), 32767.0)
            old = ce[np.uint64((t << (2 * TILE_SHIFT)) + cell)]
        else:
            mm = min(max(round((ceiling_height - z) * 1000.0), -32767.0), 32767.0)
            old = UNKNOWN_MM
        if t < 0:
            if count[0] >= cap:
                state[0] = cur
                state[1] = n_assigned
                out[0] = i
                out[1] = j
                return -1
            t = new_tile(floor, ceiling, stamp, keys, count, lut, a, b, ti0, tj0, UNKNOWN_MM)
        f = np.uint64((t << (2 * TILE_SHIFT)) + cell)
        if z < ceiling_threshold:
            if (old == UNKNOWN_MM or abs(mm) > abs(old)
                    or (abs(mm) == abs(old) and mm > old)):
                fl[f] = np.int16(mm)
            if not classes or _supports(mm, fl[f], obstacle_mm, drop_mm):
                sp[f] = stamp_value
        else:
            if mm > old:
                ce[f] = np.int16(mm)
            if not classes or not _is_obstacle(fl[f], obstacle_mm, drop_mm):
                sp[f] = stamp_value
        n_assigned += 1
    state[0] = n_pts
    state[1] = n_assigned
    return 0


@njit(cache=True)
def global_assign(points, n_points, floor, ceiling, stamp, x0, y0, resolution,
                  ceiling_threshold, ceiling_height, overwrite, stamp_value,
                  obstacle_threshold=-math.inf, drop_below=-math.inf):
    """Assign points of the ``map`` frame (z = height above the floor) to the global grids.

    Heights below ``ceiling_threshold`` go to the floor grid (value = height; the one farthest
    from the floor wins, so a drop's depth is kept as an obstacle's height is), the others to
    the ceiling grid (value = ``ceiling_height − height``, the largest wins); both int16
    millimetres (on a tie of distances from the floor the larger value wins, so the result
    does not depend on the points' order). With ``overwrite``, every cell this call reaches
    first forgets what it held (the local map's content is the newer belief for it). A floor
    reading (a height from ``−drop_below`` to ``obstacle_threshold``) shows the floor at one
    spot, not that the cell is free (a seat may stand over it): it goes only to a cell already
    known (cleared, or holding a reading); with the defaults (−inf: no reading is a floor
    reading) any reading goes to any cell. A reading writes the cell's stamp only where it
    supports what the floor holds (:func:`_supports`): a floor reading in a cell holding an
    obstacle, or a ceiling reading over one, leaves its stamp, so the obstacle memory of
    :func:`_clear_ray` runs from the last reading of the obstacle (the floor seen where a
    person stood does not keep them). Without classes (``obstacle_threshold`` −inf) every
    reading writes it. Returns the points assigned. The grid's first cell
    is the map's cell ``(round(y0/r), round(x0/r))``. :func:`tiles_assign` is the same rule on
    the global map's tiles; both are checked against one numpy twin.
    """
    rows = floor.shape[0]
    cols = floor.shape[1]
    inv_r = 1.0 / resolution
    c0 = round(x0 * inv_r)  # the grid's first cell in the map's cell index
    r0 = round(y0 * inv_r)
    obstacle_mm, drop_mm = _class_mm(obstacle_threshold, drop_below)
    classes = math.isfinite(obstacle_threshold)  # else every reading writes the stamp
    if overwrite:
        for n in range(n_points):
            col = int(math.floor(points[n, 0] * inv_r + 0.5)) - c0
            row = int(math.floor(points[n, 1] * inv_r + 0.5)) - r0
            if 0 <= row < rows and 0 <= col < cols:
                if points[n, 2] < ceiling_threshold:
                    floor[row, col] = UNKNOWN_MM
                else:
                    ceiling[row, col] = UNKNOWN_MM
    n_assigned = 0
    for n in range(n_points):
        x = points[n, 0]
        y = points[n, 1]
        z = points[n, 2]
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
            continue
        col = int(math.floor(x * inv_r + 0.5)) - c0
        row = int(math.floor(y * inv_r + 0.5)) - r0
        if row < 0 or row >= rows or col < 0 or col >= cols:
            continue
        if z < ceiling_threshold:
            mm = min(max(round(z * 1000.0), -32767.0), 32767.0)
            old = floor[row, col]
            if old == UNKNOWN_MM and -drop_below < z <= obstacle_threshold:
                continue
            if (old == UNKNOWN_MM or abs(mm) > abs(old)
                    or (abs(mm) == abs(old) and mm > old)):
                floor[row, col] = np.int16(mm)
            if not classes or _supports(mm, floor[row, col], obstacle_mm, drop_mm):
                stamp[row, col] = stamp_value
        else:
            mm = min(max(round((ceiling_height - z) * 1000.0), -32767.0), 32767.0)
            if mm > ceiling[row, col]:
                ceiling[row, col] = np.int16(mm)
            if not classes or not _is_obstacle(floor[row, col], obstacle_mm, drop_mm):
                stamp[row, col] = stamp_value
        n_assigned += 1
    return n_assigned


# ---------------------------------------------------------------------------------- omni map
@njit(cache=True)
def omni_assign(points, idx, n_idx, cos_yaw, sin_yaw, rel_x, rel_y, base_height, resolution,
                row0, col0, ceiling_threshold, ceiling_height, floor, ceiling):
    """Assign base_link points to the omnidirectional floor and ceiling grids.

    A point's offset from the grid centre in ``map`` axes is ``R(yaw)·p_xy + (rel_x, rel_y)``
    (``rel`` = robot position minus grid centre); its height above the floor ``z +
    base_height`` sends it to the floor grid (value = height) below ``ceiling_threshold``, to
    the ceiling grid (value = ``ceiling_height − height``) otherwise. Grids are ring buffers:
    logical ``(i, j)`` is stored at ``((i + row0) % rows, (j + col0) % cols)``. Within one call
    the largest value wins; a cell reached by this call forgets what it held. Returns
    ``(n_points_assigned, n_cells_written)``.
    """
    rows = floor.shape[0]
    cols = floor.shape[1]
    half_c = 0.5 * (cols - 1)
    half_r = 0.5 * (rows - 1)
    inv_r = 1.0 / resolution
    touched = np.zeros((2, rows, cols), dtype=np.bool_)
    n_assigned = 0
    n_written = 0
    for t in range(n_idx):
        p = idx[t]
        x = points[p, 0]
        y = points[p, 1]
        mx = cos_yaw * x - sin_yaw * y + rel_x
        my = sin_yaw * x + cos_yaw * y + rel_y
        j = int(math.floor(mx * inv_r + half_c + 0.5))
        i = int(math.floor(my * inv_r + half_r + 0.5))
        if i < 0 or i >= rows or j < 0 or j >= cols:
            continue
        pi = (i + row0) % rows
        pj = (j + col0) % cols
        height = points[p, 2] + base_height
        n_assigned += 1
        if height < ceiling_threshold:
            g = 0
            value = height
        else:
            g = 1
            value = ceiling_height - height
        grid = floor if g == 0 else ceiling
        if touched[g, pi, pj]:
            if value > grid[pi, pj]:
                grid[pi, pj] = value
        else:
            touched[g, pi, pj] = True
            grid[pi, pj] = value
            n_written += 1
    return n_assigned, n_written


# ------------------------------------------------------------------ clear_scan, fused
@njit(cache=True)
def scan_to_map(points, c, s, x, y, dz, out, bounds, inv_r):
    """A scan's points in ``map`` and their cells' bounds, in one call: ``out`` = ``points``
    rotated by ``(c, s)`` (cos, sin of the yaw), moved by ``(x, y)`` and raised by ``dz``
    (as :meth:`~baywindow.Pose2D.transform_points` and then ``out[:, 2] += dz``), and
    :func:`~baywindow.grids.tiles.cell_bounds` of them into ``bounds``. Returns how many are
    finite."""
    _transform(points, c, s, x, y, out)
    for k in range(out.shape[0]):
        out[k, 2] += dz
    return cell_bounds(out, out.shape[0], inv_r, bounds)


@njit(cache=True)
def clear_scan_tiles(pools, lut, where, points, fan, prev, stamp_value, memory_ticks, reach):
    """One scan's fan clearing (:func:`fan_clear`) and the wedges to the previous scan plane
    (:func:`fan_wedge`) on the global map's tiles, in one call from Python: gather the floor,
    stamp and hits layers of a dense box out of the tiles, clear, and write the box back
    (:func:`~baywindow.grids.tiles.scatter`, then the hits into the tiles that exist after
    it: :func:`~baywindow.grids.tiles.scatter_existing`) — the very kernels
    :meth:`~baywindow.grids.global_map.GlobalElevationMap.clear_scan` called one by one.

    ``pools`` = ``(floor, ceiling, stamp, hits, keys, count)`` of the tile pool (room for
    every tile of ``lut`` reserved); ``lut`` the tile table over the box, ``where`` =
    ``(row0, col0, rows, cols, ti0, tj0)`` the box and ``lut``'s first tile; ``points`` the
    scan's hits in ``map``; ``fan`` = ``(ox, oy, oz, fx, fy, x0, y0, resolution,
    obstacle_threshold, ceiling_threshold, drop_below, margin, angle_increment, mark_below)``
    :func:`fan_clear`'s floats; ``prev`` = ``(has_prev, px, py, pux, puy, reach0, reach1,
    obstacle_mm, drop_mm)`` the previous plane (sensor position, direction, reaches; 0 in
    ``has_prev``: no wedge) and :func:`fan_wedge`'s thresholds; ``stamp_value``,
    ``memory_ticks`` the uint16 ticks as plain integers. ``reach`` (2) receives this plane's
    reaches. Returns ``(cells changed, tiles allocated)``."""
    floor_t, ceiling_t, stamp_t, hits_t, keys, count = pools
    i0, j0, h, w, ti0, tj0 = where
    ox, oy, oz, fx, fy, x0, y0, r, thr, ceil_thr, drop, margin, a_inc, mark = fan
    st = np.uint16(stamp_value)
    floor = np.empty((h, w), dtype=np.int16)
    stamp = np.empty((h, w), dtype=np.uint16)
    hits = np.empty((h, w), dtype=np.uint32)
    gather(floor_t, lut, ti0, tj0, i0, j0, floor, UNKNOWN_MM)
    gather(stamp_t, lut, ti0, tj0, i0, j0, stamp, np.uint16(0))
    gather(hits_t, lut, ti0, tj0, i0, j0, hits, np.uint32(0))
    n = fan_clear(points, points.shape[0], ox, oy, oz, fx, fy, floor, stamp, hits, x0, y0, r,
                  thr, ceil_thr, drop, margin, st, a_inc, np.uint16(memory_ticks), reach, mark)
    has_prev, px, py, pux, puy, pr0, pr1, obstacle_mm, drop_mm = prev
    if has_prev:
        for hp in range(2):
            d = min(reach[hp], pr0 if hp == 0 else pr1)
            if d <= r:
                continue
            sgn = 1.0 if hp == 0 else -1.0
            n += fan_wedge(floor, stamp, hits, x0, y0, r, px, py, ox, oy, sgn * pux, sgn * puy,
                           sgn * fx, sgn * fy, d, r, obstacle_mm, drop_mm, st)
    new = scatter(floor_t, ceiling_t, stamp_t, keys, count, lut, ti0, tj0, i0, j0, floor,
                  floor, stamp, UNKNOWN_MM, False)
    scatter_existing(hits_t, lut, ti0, tj0, i0, j0, hits)
    return n, new
