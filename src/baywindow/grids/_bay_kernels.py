"""Numba kernels of the sliding bay window: assignment, read-back, and motion compensation.

Plain functions on plain arrays, no validation; the public wrappers are the methods of
:class:`baywindow.SlidingBayWindowMap`, and ``tests/reference.py`` holds a numpy twin of each.

Storage conventions:

* layers have shape ``(rows, 3, cols)``: row ``i`` (growing with z), pane ``k`` (0 right,
  1 front, 2 left), column ``j`` (growing counter-clockwise). Row-major, so
  ``layer.reshape(rows, 3 * cols)`` is the dissertation's concatenated ``s × 3s`` strip;
* pane geometry is one ``(3, G_FIELDS)`` float64 array ``geom`` (:func:`pane_geometry`), one
  row per pane, its columns named by the ``G_*`` offsets (the table at their definition); the
  kernels that index it flat, ``g = geom.reshape(-1)``, read pane ``k``'s field ``F`` at
  ``k·G_FIELDS + F``;
* the window's geometry, frame and layers travel together as one :class:`BayArrays` named
  tuple, the transform's working arrays as one :class:`MoveWork`. Inside the jitted code a
  tuple of arrays costs nothing. From Python, numba types a named tuple field by field in
  Python (about 0.2 µs a field, a tenth of a 682-point scan's insert) but a plain tuple at C
  speed, nearly as fast as plain arguments: so the entry kernels take the fields as a plain
  tuple (what :meth:`~baywindow.SlidingBayWindowMap._arrays` gives) and name it first thing,
  ``bay = BayArrays(*arrays)`` (a named tuple works too, slower). :func:`bay_insert`, once
  per scan, and :func:`bay_shift` keep plain arguments (the paired asv runs showed a cost:
  docs/performance.md), and :func:`bay_column_vertices`, which the global map calls;
* a point ``p`` is put on a pane by **central projection** in the horizontal plane: its column
  coordinate is where the ray from the robot through ``p`` meets the pane,
  ``c = u·(s·p − o)`` with ``s = D / (D − h)``, its row is ``v = z − e`` and its value the
  elevation ``h = n·(p − o)``; back again, ``p_xy = (o + c·u)_xy · (D − h) / D``;
* rounding residuals are fixed point, measured from the cell centre of the reading's **home**
  column: the column residual is int16, ``q / RESIDUAL_SCALE · r`` with ``|q| ≤ 32766``; the
  row residual is int8, ``q / ROW_RESIDUAL_SCALE · r`` with ``|q| ≤ 126``. A point's height
  never changes under the robot's planar motion, so the row residual is quantised once, at
  insert, and every later re-quantisation gives the same step back: coarse steps cost a fixed
  error of at most r/254 in z (half a step, a whole one at a cell edge), never a drift. The
  column residual is re-quantised on every move, so it keeps fine steps. A window without
  residuals holds ``(1, 1, 1)`` zero arrays instead, never written;
* ``flags`` bits: ``READ`` (the cell holds a reading), ``DERIVED`` (it holds a value
  interpolated by the motion compensation, not a reading), bits 4–6 the count of readings
  averaged into it less one (see :func:`bay_assign`), ``HOME_PREV`` / ``HOME_NEXT`` (the
  reading stored here is hosted: its home column — the nearest centre — is ``j − 1`` /
  ``j + 1``), ``TOUCHED`` (scratch bit, set only while one insert runs).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numba import njit

from ..motion.planar import rigid_inverse_2d
from ._kernels import _FAR, filter_block

if TYPE_CHECKING:
    from ..geometry import Pane

RESIDUAL_SCALE = 65534.0
#: Residuals are stored within ±32766 steps (one step inside the cell's edge), so that a reading
#: exactly on an edge comes back strictly inside its cell, whatever the rounding noise.
Q_MAX = 32766.0
ROW_RESIDUAL_SCALE = 254.0
ROW_Q_MAX = 126.0
#: A row step in column steps (65534 / 254, rounded), so the tie rule weighs both alike.
ROW_WEIGHT = 258
READ = np.uint8(1)
DERIVED = np.uint8(2)
HOME_PREV = np.uint8(4)
HOME_NEXT = np.uint8(8)
TOUCHED = np.uint8(128)
#: Bits 4–6: how many readings a merged cell's mean holds, less one (0–7; 7 = eight or more).
COUNT_SHIFT = 4
COUNT_MASK = np.uint8(0x70)
COUNT_MAX = 7
#: A reading that is neither derived nor hosted: one a new reading may merge with.
PLAIN = np.uint8(15)  # READ | DERIVED | HOME_PREV | HOME_NEXT, to be compared with READ
FILLED = np.uint8(3)  # READ | DERIVED


# ------------------------------------------------------------------------------ pane geometry
# The fields of one pane's row of ``geom``, all in base_link (x forward, y left, z up), metres
# or unit vectors. Unsigned, so that a flat index ``k·G_FIELDS + F`` with an unsigned ``k``
# stays unsigned (numba adds negative-index handling to every signed index, and mixing signed
# and unsigned integers gives a float).
#
# ================ ===== =====================================================================
# offsets          field meaning
# ================ ===== =====================================================================
# G_OX, G_OY, G_OZ o     the pane's centre (x, y, z), metres; z is the window's elevation e
# G_UX, G_UY       u     the column axis, a horizontal unit vector (z = 0): columns grow along
#                        it, counter-clockwise seen from above
# G_NX, G_NY       n     the inward normal, a horizontal unit vector (z = 0), towards the robot
# G_LOX, G_LOY     lo    the sector's clockwise edge point (x, y), metres: the outer side of
#                        column 0 on the pane's plane
# G_HIX, G_HIY     hi    the sector's counter-clockwise edge point (x, y), metres: the outer
#                        side of the last column
# G_D              D     −n·o, metres: the distance from the robot (base_link's origin) to the
#                        pane's plane
# G_UO             u·o   metres: the centre's coordinate along u
# ================ ===== =====================================================================
G_OX = np.uint64(0)
G_OY = np.uint64(1)
G_OZ = np.uint64(2)
G_UX = np.uint64(3)
G_UY = np.uint64(4)
G_NX = np.uint64(5)
G_NY = np.uint64(6)
G_LOX = np.uint64(7)
G_LOY = np.uint64(8)
G_HIX = np.uint64(9)
G_HIY = np.uint64(10)
G_D = np.uint64(11)
G_UO = np.uint64(12)
#: Numbers per pane in ``geom``.
G_FIELDS = np.uint64(13)


def pane_geometry(panes: Sequence[Pane]) -> np.ndarray:
    """The kernels' ``(3, G_FIELDS)`` float64 geometry of three
    :class:`~baywindow.geometry.Pane` (right, front, left), laid out as the ``G_*`` offsets
    name it."""
    geom = np.empty((len(panes), int(G_FIELDS)), dtype=np.float64)
    for k, p in enumerate(panes):
        g = geom[k]
        g[G_OX], g[G_OY], g[G_OZ] = p.origin
        g[G_UX], g[G_UY] = p.col_axis[:2]
        g[G_NX], g[G_NY] = p.normal[:2]
        g[G_LOX], g[G_LOY] = p.edge_lo
        g[G_HIX], g[G_HIY] = p.edge_hi
        g[G_D] = -(p.normal @ p.origin)
        g[G_UO] = p.col_axis @ p.origin
    return geom


class BayArrays(NamedTuple):
    """The bay window as the kernels take it: its pane geometry, its frame and its layers
    (:class:`~baywindow.SlidingBayWindowMap` holds them; the arrays are its own, written in
    place)."""

    geom: np.ndarray         #: (3, G_FIELDS) float64, :func:`pane_geometry`
    elevation_m: float       #: the panes' centre height ``e`` in base_link, metres
    resolution: float        #: cell side ``r``, metres
    elevation: np.ndarray    #: (rows, 3, cols) float32, metres, NaN where empty
    res_col: np.ndarray      #: int16 column residuals (or a (1, 1, 1) zero)
    res_row: np.ndarray      #: int8 row residuals (or a (1, 1, 1) zero)
    has_residuals: bool      #: whether the residual layers are kept
    flags: np.ndarray        #: (rows, 3, cols) uint8, the bits above
    stamp: np.ndarray        #: (rows, 3, cols) integer stamp ticks
    floor_reach: np.ndarray  #: (3, cols) uint16, millimetres


class MoveWork(NamedTuple):
    """The transform compensation's working arrays (:func:`bay_transform`), kept by the
    window from move to move: the gathered readings (one row per cell at most) and
    :func:`bay_place`'s candidates (three per reading at most), owners, hosts and marks."""

    points: np.ndarray  #: (n, 3) float64 gathered readings, base_link, metres
    stamps: np.ndarray  #: (n,) their stamp ticks (the stamp layer's dtype)
    counts: np.ndarray  #: (n,) uint8 their averaging counts (flags bits 4–6)
    runs: np.ndarray    #: (n,) int32 the run each sits in
    seqs: np.ndarray    #: (n,) int32 its place in the run
    c_m: np.ndarray     #: (c,) int32 candidate → reading
    c_i: np.ndarray     #: (c,) int32 candidate's row
    c_k: np.ndarray     #: (c,) int32 candidate's pane
    c_j: np.ndarray     #: (c,) int32 candidate's column
    c_tc: np.ndarray    #: (c,) float64 continuous column coordinate, cells
    c_tv: np.ndarray    #: (c,) float64 continuous row coordinate, cells
    c_h: np.ndarray     #: (c,) float64 elevation, metres
    occ: np.ndarray     #: (rows, 3, cols) int32 the candidate holding each cell, −1: none
    host: np.ndarray    #: (rows, 3, cols) int8 storage column − home column
    placed: np.ndarray  #: (n,) bool whether the reading found a cell


class Scratch(NamedTuple):
    """One insert call's bookkeeping (:func:`_call_scratch`)."""

    written: np.ndarray  #: (cap,) int64 flat index of each cell the call reached, in order
    held: np.ndarray     #: (cap, 3) float64 per such cell: elevation, column, row residual


@njit(cache=True, inline="always")
def _in_sector(g, k, x, y):
    """Whether ``(x, y)`` lies in pane ``k``'s sector. ``g`` is the flat pane geometry and
    ``k`` an unsigned pane index: numba adds negative-index handling to every signed index,
    and these run in the hot loops."""
    b = k * G_FIELDS
    return ((g[b + G_LOX] * y - g[b + G_LOY] * x >= 0.0)
            and (x * g[b + G_HIY] - y * g[b + G_HIX] >= 0.0))


@njit(cache=True, inline="always")
def _project(g, k, x, y):
    """Central projection of (x, y) on pane k (flat geometry, unsigned index): ``(ok, c, h)``
    with ``c`` in metres from the pane centre along ``u`` and ``h`` the elevation; ``ok`` is
    False at or behind the robot."""
    b = k * G_FIELDS
    d = g[b + G_D]
    den = -(x * g[b + G_NX] + y * g[b + G_NY])  # = D − h
    if not den > 1e-12 * d:
        return False, 0.0, 0.0
    h = d - den
    c = (x * g[b + G_UX] + y * g[b + G_UY]) * (d / den) - g[b + G_UO]
    return True, c, h


@njit(cache=True, inline="always")
def _pane_column(g, k, x, y, inv_r, half_c, cols):
    """The column of pane ``k`` (flat geometry, unsigned index) that the point ``(x, y)`` lands
    in: ``(j, tc, h)`` with the continuous column coordinate ``tc`` and the elevation ``h``;
    ``j = -1`` when the point is outside the pane's sector, behind the robot, or past the
    pane's last column."""
    if not _in_sector(g, k, x, y):
        return -1, 0.0, 0.0
    ok, c, h = _project(g, k, x, y)
    if not ok:
        return -1, 0.0, 0.0
    tc = c * inv_r + half_c
    j = int(math.floor(tc + 0.5))
    if j >= cols:
        j = -1
    return j, tc, h


@njit(cache=True, inline="always")
def _quantise(frac):
    """Offset from the cell centre, in cells (within ±0.5), → int16 residual steps."""
    # np.rint is round(), half to even, without its detour through an integer
    return np.int16(min(max(np.rint(frac * RESIDUAL_SCALE), -Q_MAX), Q_MAX))


@njit(cache=True, inline="always")
def _quantise_row(frac):
    """Offset from the cell centre, in cells (within ±0.5), → int8 row residual steps."""
    return np.int8(min(max(np.rint(frac * ROW_RESIDUAL_SCALE), -ROW_Q_MAX), ROW_Q_MAX))


@njit(cache=True, inline="always")
def _wins(dh, tie, qc_new, qr_new, qc_old, qr_old):
    """Whether a new reading beats the one holding a cell: larger elevation; within ``tie``,
    the one nearer the cell centre (in residual steps), then the lower, then the one further
    clockwise — a total order, so the winner never depends on the order of arrival."""
    if dh > tie:
        return True
    if dh < -tie:
        return False
    c_new = abs(np.int64(qc_new)) + ROW_WEIGHT * abs(np.int64(qr_new))
    c_old = abs(np.int64(qc_old)) + ROW_WEIGHT * abs(np.int64(qr_old))
    if c_new != c_old:
        return c_new < c_old
    if qr_new != qr_old:
        return qr_new < qr_old
    return qc_new < qc_old


@njit(cache=True)
def _tie_wins(dh, tie, fc_new, fr_new, fc_old, fr_old):
    """:func:`_wins` on residuals in cells, quantised here. A real call, not inlined: the tie is
    rare, and inlined LLVM hoisted the new reading's quantisation to every point."""
    return _wins(dh, tie, _quantise(fc_new), _quantise_row(fr_new), _quantise(fc_old),
                 _quantise_row(fr_old))


@njit(cache=True, inline="always")
def cell_point(bay, i, k, j):
    """The point cell ``(i, k, j)`` of the window ``bay`` (:class:`BayArrays`) stands for, in
    base_link: ``o + c·u + h·n + (e + v)·ẑ``.

    ``c`` and ``v`` are the home cell's centre plus the stored residuals (the centre alone
    without residuals); a hosted reading's home is the neighbouring column its flag names.
    """
    geom = bay.geom
    elevation = bay.elevation
    res_col = bay.res_col
    res_row = bay.res_row
    resolution = bay.resolution
    rows = elevation.shape[0]
    cols = elevation.shape[2]
    f = bay.flags[i, k, j]
    home = j
    if f & HOME_PREV:
        home = j - 1
    elif f & HOME_NEXT:
        home = j + 1
    # without residuals the layers are a single zero cell: index it rather than branch (a
    # branch here stops LLVM from optimising the callers' loops, ten times slower)
    m = 1 if bay.has_residuals else 0
    c = home - 0.5 * (cols - 1) + res_col[i * m, k * m, j * m] / RESIDUAL_SCALE
    v = i - 0.5 * (rows - 1) + res_row[i * m, k * m, j * m] / ROW_RESIDUAL_SCALE
    c *= resolution
    v *= resolution
    h = np.float64(elevation[i, k, j])
    scale = (geom[k, G_D] - h) / geom[k, G_D]
    x = (geom[k, G_OX] + c * geom[k, G_UX]) * scale
    y = (geom[k, G_OY] + c * geom[k, G_UY]) * scale
    return x, y, bay.elevation_m + v


@njit(cache=True)
def bay_assign(arrays, points, idx, n_idx, stamps, gate, floor_z):
    """Assign points to the panes of the bay window ``arrays`` (:class:`BayArrays`' fields).

    ``points[idx[:n_idx]]`` are assigned in order. A point goes to every pane whose azimuth
    sector contains it (``cross(lo, p) ≥ 0`` and ``cross(p, hi) ≥ 0``); the cell is the nearest
    centre of its central projection ``c`` and of ``v = z − e``; the value is
    ``h = n·(p − o)``.

    With ``gate > 0`` (metres) a reading within ``gate`` of the elevation a cell holds is the
    same surface: it is averaged in — elevation and both residuals move towards it by
    ``1/(n + 2)``, ``n`` the count bits (then ``n + 1``, at most 7) — whether the cell was
    reached earlier in this call or holds a plain reading (not derived, not hosted) from
    before. Otherwise the first point to reach a cell in this call overwrites what it held
    (count 0), and later ones win only with a larger ``h``: elevations within ``1e-5·r``
    (plus the float32 rounding of the stored one) tie, and with residuals kept a tie goes by
    :func:`_wins` (nearer the cell centre first, the held reading's residuals quantised);
    without them the first reading keeps the cell. ``stamps`` holds one stamp per point, or a
    single one for all; a merge takes the new stamp.

    While the call runs, a cell it has reached holds its reading in double precision —
    elevation in metres, both residuals in cells — and the call stores it when it ends: the
    elevation as float32, the residuals quantised (:func:`_finish`). A mean is rounded once,
    not once per reading averaged in.

    A point at or below ``floor_z`` (a floor reading) also raises its column's
    ``floor_reach[k, j]`` (uint16 millimetres, 0 = none) to its horizontal range.

    Returns ``(n_points_assigned, n_cells_written)``.
    """
    bay = BayArrays(*arrays)
    scratch = _call_scratch(n_idx, bay.flags.size)
    n_assigned, n_written = _assign_run(bay, points, idx, n_idx, stamps, gate, floor_z,
                                        scratch, 0)
    _finish(bay, scratch, n_written)
    return n_assigned, n_written


#: Points per block of :func:`bay_insert`: 786 KB of float64 points, well inside L2.
INSERT_BLOCK = 32768


@njit(cache=True)
def bay_insert(points, radius, max_range, geom, elevation_m, resolution, elevation, res_col,
               res_row, has_residuals, flags, stamp, stamps, gate, floor_z, floor_reach):
    """:func:`~baywindow.grids._kernels.neighbour_filter` then :func:`bay_assign` over the
    whole cloud, in blocks of ``INSERT_BLOCK`` points: each block is assigned while its points
    are still in cache, the filter's state carries from block to block, and one call's
    bookkeeping (which cells it has reached, and what they hold) spans the blocks, so the
    result is the same.

    The one entry that keeps the window's arrays as plain arguments (the filter's ``radius``
    and ``max_range``, metres, then :class:`BayArrays`' fields interleaved with
    :func:`bay_assign`'s): it runs once per scan, and even a plain tuple of them cost about a
    microsecond more, 2–5 % of a 682-point scan, in the paired asv runs (docs/performance.md).
    The tuple is made here instead, where it costs nothing.

    Returns ``(n_kept, n_nonfinite, n_far, n_assigned, n_written)``.
    """
    bay = BayArrays(geom, elevation_m, resolution, elevation, res_col, res_row, has_residuals,
                    flags, stamp, floor_reach)
    n = points.shape[0]
    r2 = radius * radius
    m2 = max_range * max_range
    keep = np.empty(max(min(n, INSERT_BLOCK), 1), dtype=np.int64)
    replay = np.empty(max(min(n, INSERT_BLOCK) // 4, 1), dtype=np.int64)
    counts = np.zeros(4, dtype=np.int64)
    scratch = _call_scratch(n, bay.flags.size)
    lx = ly = lz = _FAR
    n_kept = n_nonfinite = n_far = n_assigned = n_written = 0
    for b in range(0, n, INSERT_BLOCK):
        stop = min(b + INSERT_BLOCK, n)
        nk, lx, ly, lz, nf, nr = filter_block(points, b, stop, r2, m2, lx, ly, lz, keep, replay,
                                              counts)
        na, n_written = _assign_run(bay, points, keep, nk, stamps, gate, floor_z, scratch,
                                    n_written)
        n_kept += nk
        n_nonfinite += nf
        n_far += nr
        n_assigned += na
    _finish(bay, scratch, n_written)
    return n_kept, n_nonfinite, n_far, n_assigned, n_written


#: ``1 / (n + 2)``, the weight of a reading averaged into a cell whose count bits are ``n``.
MERGE_WEIGHT = 1.0 / (np.arange(COUNT_MAX + 1) + 2.0)


@njit(cache=True)
def _call_scratch(n_points, n_cells):
    """One call's bookkeeping (:class:`Scratch`): ``written`` (flat index of each cell it
    reached, in order) and ``held`` (per such cell: elevation, column and row residual,
    float64). A cell is reached at most once per pane a point reaches, and never twice."""
    cap = min(3 * n_points, n_cells) + 1
    return Scratch(np.empty(cap, dtype=np.int64), np.empty((cap, 3), dtype=np.float64))


@njit(cache=True)
def _finish(bay, scratch, n_written):
    """End a call: store what each cell it reached holds (elevation as float32, residuals
    quantised) and clear their scratch bit (they stay READ, with their count)."""
    has_residuals = bay.has_residuals
    written = scratch.written
    held = scratch.held
    fl = bay.flags.reshape(-1)
    el = bay.elevation.reshape(-1)
    rc = bay.res_col.reshape(-1)
    rr = bay.res_row.reshape(-1)
    for s in range(n_written):
        f = written[s]
        el[f] = held[s, 0]
        if has_residuals:
            rc[f] = _quantise(held[s, 1])
            rr[f] = _quantise_row(held[s, 2])
        fl[f] = fl[f] & ~TOUCHED


@njit(cache=True)
def _assign_run(bay, points, idx, n_idx, stamps, gate, floor_z, scratch, n_written):
    """The loop of :func:`bay_assign`, appending the cells it reaches first to
    ``scratch.written`` (and what they hold to ``scratch.held``) from ``n_written``; returns
    ``(n_points_assigned, n_written)``.

    A cell this call has reached carries the TOUCHED bit, and its float32 elevation slot holds
    (as int32) its index in ``written`` and ``held`` until :func:`_finish`. Indices are
    unsigned and the layers flat: numba adds negative-index handling to every signed index,
    which here cost a tenth of the time.
    """
    elevation_m = bay.elevation_m
    resolution = bay.resolution
    has_residuals = bay.has_residuals
    written = scratch.written
    held = scratch.held
    elevation = bay.elevation
    rows = elevation.shape[0]
    cols = elevation.shape[2]
    half_c = 0.5 * (cols - 1)
    half_r = 0.5 * (rows - 1)
    inv_r = 1.0 / resolution
    single_stamp = stamps.shape[0] == 1
    ucols = np.uint64(cols)
    pts = points.reshape(-1)
    g = bay.geom.reshape(-1)
    el = elevation.reshape(-1)
    slot_of = el.view(np.int32)  # while TOUCHED: the cell's index in written / held
    fl_ = bay.flags.reshape(-1)
    st_ = bay.stamp.reshape(-1)
    rc = bay.res_col.reshape(-1)
    rr = bay.res_row.reshape(-1)
    reach = bay.floor_reach.reshape(-1)
    # a band of heights a little wider than the rows' (by a millionth of a cell, far more than
    # the rounding of the row coordinate), tested before the exact row
    z_lo = elevation_m - (half_r + 0.5 + 1e-6) * resolution
    z_hi = elevation_m + (rows - half_r - 0.5 + 1e-6) * resolution
    n_assigned = 0
    for t in range(n_idx):
        p = np.uint64(idx[np.uint64(t)])
        b = p * np.uint64(3)
        x = pts[b]
        y = pts[b + np.uint64(1)]
        z = pts[b + np.uint64(2)]
        if not (z >= z_lo and z < z_hi):  # most points of a dense cloud: two compares
            continue
        tv = (z - elevation_m) * inv_r + half_r
        ri = math.floor(tv + 0.5)
        if not (ri >= 0.0 and ri < rows):
            continue
        i = np.uint64(ri)
        st = stamps[0] if single_stamp else stamps[p]
        reached = 0  # a counter, not a boolean flag: a flag here slows the loop down
        rng = -1.0  # a floor reading's horizontal range, mm (computed here, once per point:
        if z <= floor_z:  # inside the pane loop LLVM hoists the sqrt to every point)
            rng = min(math.floor(math.sqrt(x * x + y * y) * 1000.0 + 0.5), 65535.0)
        for kk in range(3):
            k = np.uint64(kk)
            jj, tc, h = _pane_column(g, k, x, y, inv_r, half_c, cols)
            if jj < 0:
                continue
            j = np.uint64(jj)
            fc = tc - jj  # offsets from the cell centre, in cells
            fr = tv - ri
            reached += 1
            if rng >= 0.0:  # a floor reading: the column is clear at least this far
                if rng > reach[k * ucols + j]:
                    reach[k * ucols + j] = np.uint16(rng)
            f = (i * np.uint64(3) + k) * ucols + j
            fl = fl_[f]
            touched = fl & TOUCHED
            if touched:
                s = np.uint64(slot_of[f])
                old = held[s, 0]
            else:
                s = np.uint64(n_written)
                old = np.float64(el[f])
            dh = h - old
            if gate > 0.0 and (touched or (fl & PLAIN) == READ) and abs(dh) <= gate:
                # the same surface: average it in
                cnt = (fl & COUNT_MASK) >> COUNT_SHIFT
                w = MERGE_WEIGHT[cnt]
                if not touched:
                    held[s, 1] = rc[f] / RESIDUAL_SCALE if has_residuals else 0.0
                    held[s, 2] = rr[f] / ROW_RESIDUAL_SCALE if has_residuals else 0.0
                    written[s] = f
                    slot_of[f] = np.int32(s)
                    n_written += 1
                held[s, 0] = old + dh * w
                held[s, 1] += (fc - held[s, 1]) * w
                held[s, 2] += (fr - held[s, 2]) * w
                st_[f] = st
                fl_[f] = (READ | TOUCHED) | (min(cnt + 1, COUNT_MAX) << COUNT_SHIFT)
                continue
            if touched:
                tie = 1e-5 * resolution + 2.4e-7 * abs(old)
                if not dh > tie:
                    if dh < -tie or not has_residuals:  # without residuals the first keeps it
                        continue
                    if not _tie_wins(dh, tie, fc, fr, held[s, 1], held[s, 2]):
                        continue
            else:
                written[s] = f
                slot_of[f] = np.int32(s)
                n_written += 1
            fl_[f] = TOUCHED | READ
            held[s, 0] = h
            held[s, 1] = fc
            held[s, 2] = fr
            st_[f] = st
        if reached:
            n_assigned += 1
    return n_assigned, n_written


@njit(cache=True)
def bay_to_points(arrays, which, pane_mask, out, stamp_out, min_stamp=0):
    """Turn every cell of the window ``arrays`` (:class:`BayArrays`' fields) whose flags meet
    ``which`` (READ, DERIVED or both) in the selected panes, and whose stamp is at least
    ``min_stamp`` (ticks), back into a point in base_link; writes ``out`` and ``stamp_out`` in
    storage order and returns the count."""
    bay = BayArrays(*arrays)
    flags = bay.flags
    stamp = bay.stamp
    rows = flags.shape[0]
    cols = flags.shape[2]
    n = 0
    for i in range(rows):
        for k in range(3):
            if not pane_mask[k]:
                continue
            for j in range(cols):
                if not (flags[i, k, j] & which) or stamp[i, k, j] < min_stamp:
                    continue
                x, y, z = cell_point(bay, i, k, j)
                out[n, 0] = x
                out[n, 1] = y
                out[n, 2] = z
                stamp_out[n] = stamp[i, k, j]
                n += 1
    return n


@njit(cache=True)
def bay_column_vertices(geom, elevation_m, resolution, elevation, res_col, res_row,
                        has_residuals, flags, floor_reach, base_height, obstacle_threshold,
                        ceiling_threshold, out, counts):
    """Field-of-view polygon of each pane, in base_link (xy), without the robot's vertex.

    A column is one azimuth bin seen from the robot. Its reach is the horizontal range of its
    nearest obstacle (a filled cell whose height above the floor lies in
    ``(obstacle_threshold, ceiling_threshold)``); a column without an obstacle reaches its
    farthest floor reading (the beam that hit the floor there crossed nothing on the way):
    the farther of its floor cells and of ``floor_reach[k, j]`` (millimetres, the farthest
    floor reading the column has seen, kept beside the cells: the floor is edge-on to a
    vertical pane, so its cells keep only the nearest). Either way less one cell: the surface
    may come nearer elsewhere in the bin, and a floor reading may be the foot of a wall.
    Nothing else shows free space: readings above the obstacles prove nothing below them. A
    column with neither is skipped, and the polygon returns to the robot there instead of
    bridging it.

    The polygon runs through each column's reach point (its nearest reading, pulled back to
    the reach along its own ray), and crosses the ray between two columns at the nearer of
    their reaches: one reading samples one azimuth of the bin, and the surface may come
    nearer elsewhere in it — at grazing incidence a wall's range changes by more than a cell
    across one bin, so a bin's far sample must not clear what its neighbour shows nearer.
    A run of columns starts and ends on its first and last samples' own rays (what lies
    beyond a run's last sample, towards an empty column or the window's edge, was not seen).
    Writes ``out[k, :counts[k]]``.

    The window comes as its arrays (the global map calls this with them); the
    :class:`BayArrays` is made here, without a stamp layer (none is read: ``flags`` stands in).
    """
    bay = BayArrays(geom, elevation_m, resolution, elevation, res_col, res_row, has_residuals,
                    flags, flags, floor_reach)
    rows = elevation.shape[0]
    cols = elevation.shape[2]
    reach = np.empty(cols)
    px = np.empty(cols)
    py = np.empty(cols)
    for k in range(3):
        for j in range(cols):
            obst = math.inf
            floor = -math.inf
            ox = oy = fx = fy = 0.0
            for i in range(rows):
                if not (flags[i, k, j] & FILLED):
                    continue
                x, y, z = cell_point(bay, i, k, j)
                height = z + base_height
                if height >= ceiling_threshold:
                    continue
                rng = math.sqrt(x * x + y * y)
                if height <= obstacle_threshold:
                    if rng > floor:
                        floor, fx, fy = rng, x, y
                elif rng < obst:
                    obst, ox, oy = rng, x, y
            kept = floor_reach[k, j] * 0.001
            if obst == math.inf and kept > 0.0 and kept > floor:
                # the kept reach lies on the column's centre ray
                floor = kept
                fx, fy = _ray_point(geom, k, (j - 0.5 * (cols - 1)) * resolution, kept)
            near = obst if obst < math.inf else floor
            if near == -math.inf:
                reach[j] = math.inf  # nothing seen: an empty column
                continue
            # less one cell: the surface may come nearer elsewhere in the bin, and a floor
            # reading may be the foot of a wall
            reach[j] = max(near - resolution, 0.0)
            scale = reach[j] / near if near > 0.0 else 0.0
            px[j] = (ox if obst < math.inf else fx) * scale
            py[j] = (oy if obst < math.inf else fy) * scale
        n = 0
        for j in range(cols):
            if reach[j] == math.inf:
                if n > 0 and (out[k, n - 1, 0] != 0.0 or out[k, n - 1, 1] != 0.0):
                    # back to the robot: never bridge a column the sensor has not shown
                    out[k, n, 0] = 0.0
                    out[k, n, 1] = 0.0
                    n += 1
                continue
            if j > 0 and reach[j - 1] < math.inf:
                # the ray between this column and the previous one, at the nearer reach
                x, y = _ray_point(geom, k, (j - 0.5 * cols) * resolution,
                                  min(reach[j], reach[j - 1]))
                out[k, n, 0] = x
                out[k, n, 1] = y
                n += 1
            out[k, n, 0] = px[j]
            out[k, n, 1] = py[j]
            n += 1
        counts[k] = n


@njit(cache=True, inline="always")
def _ray_point(geom, k, c, reach):
    """The point at horizontal range ``reach`` on the ray from the robot through the pane
    position ``c`` (metres from pane ``k``'s centre along ``u``)."""
    ex = geom[k, G_OX] + c * geom[k, G_UX]
    ey = geom[k, G_OY] + c * geom[k, G_UY]
    scale = reach / math.sqrt(ex * ex + ey * ey)
    return ex * scale, ey * scale


# ----------------------------------------------------------------------- transform compensation
@njit(cache=True)
def bay_gather(bay, work):
    """Collect every reading of the window ``bay`` (:class:`BayArrays`) once, with the run
    structure it sits in, into ``work`` (:class:`MoveWork`): ``points``, ``stamps``,
    ``counts``, ``runs``, ``seqs``.

    Readings come out row by row in strip order. A *run* is a stretch of consecutive filled
    cells (read or derived) of one row of one pane; ``out_run`` numbers the runs and
    ``out_seq`` counts the readings within each run, so two readings are neighbours on a
    surface when they share a run and their ``seq`` differ by one. Derived cells are not
    gathered (they are re-derived after every move) but do not break a run. A reading near a
    hinge stored in both panes is gathered once (from the earlier pane in strip order).
    ``counts`` takes each reading's averaging count (flags bits 4–6). Returns the number
    of readings.
    """
    flags = bay.flags
    stamp = bay.stamp
    elevation_m = bay.elevation_m
    out = work.points
    out_stamp = work.stamps
    out_count = work.counts
    out_run = work.runs
    out_seq = work.seqs
    rows = flags.shape[0]
    cols = flags.shape[2]
    half_c = 0.5 * (cols - 1)
    half_r = 0.5 * (rows - 1)
    inv_r = 1.0 / bay.resolution
    g = bay.geom.reshape(-1)
    n = 0
    run = 0
    for i in range(rows):
        for k in range(3):
            run += 1
            seq = 0
            for j in range(cols):
                f = flags[i, k, j]
                if not (f & FILLED):
                    run += 1
                    seq = 0
                    continue
                if not (f & READ):
                    continue
                x, y, z = cell_point(bay, i, k, j)
                if k > 0 and _in_sector(g, np.uint64(k - 1), x, y):
                    # the same reading may also sit in the previous pane: look it up there
                    ok, c2, _h2 = _project(g, np.uint64(k - 1), x, y)
                    j2 = int(math.floor(c2 * inv_r + half_c + 0.5)) if ok else -9
                    i2 = int(math.floor((z - elevation_m) * inv_r + half_r + 0.5))
                    dup = False
                    for jj in range(j2 - 1, j2 + 2):
                        if 0 <= jj < cols and 0 <= i2 < rows and flags[i2, k - 1, jj] & READ:
                            x2, y2, z2 = cell_point(bay, i2, k - 1, jj)
                            # equal up to float32 rounding of the two panes' elevations
                            tol = 1e-5 * bay.resolution * (1.0 + abs(x) + abs(y))
                            if abs(x2 - x) + abs(y2 - y) + abs(z2 - z) < tol:
                                dup = True
                    if dup:
                        continue
                out[n, 0] = x
                out[n, 1] = y
                out[n, 2] = z
                out_stamp[n] = stamp[i, k, j]
                out_count[n] = (f & COUNT_MASK) >> COUNT_SHIFT
                out_run[n] = run
                out_seq[n] = seq
                seq += 1
                n += 1
    return n


@njit(cache=True)
def _place_homes(bay, work, n):
    """Phase 1 of :func:`bay_place`: every reading's candidate cells (written to the ``c_*``
    arrays, room for ``3·n`` at least), and per cell the one that wins it (``occ``, reset to
    −1 here). Returns the candidates' count and the readings that reached no cell."""
    elevation_m = bay.elevation_m
    resolution = bay.resolution
    c_m = work.c_m
    c_i = work.c_i
    c_k = work.c_k
    c_j = work.c_j
    c_tc = work.c_tc
    c_tv = work.c_tv
    c_h = work.c_h
    occ = work.occ
    rows = occ.shape[0]
    cols = occ.shape[2]
    half_c = 0.5 * (cols - 1)
    half_r = 0.5 * (rows - 1)
    inv_r = 1.0 / resolution
    occ_flat = occ.reshape(-1)
    for q in range(occ_flat.size):
        occ_flat[q] = -1
    pts = work.points.reshape(-1)
    g = bay.geom.reshape(-1)
    ucols = np.uint64(cols)
    # elevations equal to within the float32 storage are a tie, decided as in insert
    tie_r = 1e-5 * resolution
    n_cand = 0
    n_left = 0
    for m in range(n):
        b = np.uint64(m) * np.uint64(3)
        x = pts[b]
        y = pts[b + np.uint64(1)]
        tv = (pts[b + np.uint64(2)] - elevation_m) * inv_r + half_r
        ri = math.floor(tv + 0.5)
        n_before = n_cand  # (no boolean flag here: one made this loop 3.6 times slower)
        if ri >= 0.0 and ri < rows:
            i = np.uint64(ri)
            for kk in range(3):
                k = np.uint64(kk)
                jj, tc, h = _pane_column(g, k, x, y, inv_r, half_c, cols)
                if jj < 0:
                    continue
                c = np.uint64(n_cand)
                c_m[c] = m
                c_i[c] = np.int32(ri)
                c_k[c] = kk
                c_j[c] = jj
                c_tc[c] = tc
                c_tv[c] = tv
                c_h[c] = h
                f = (i * np.uint64(3) + k) * ucols + np.uint64(jj)
                o = occ_flat[f]
                if o < 0:
                    occ_flat[f] = n_cand
                else:
                    # a real call: inlined, LLVM hoisted the quantisation to every reading
                    uo = np.uint64(o)
                    tie = tie_r + 2.4e-7 * abs(c_h[uo])
                    if _tie_wins(h - c_h[uo], tie, tc - jj, tv - ri, c_tc[uo] - jj,
                                 c_tv[uo] - ri):
                        occ_flat[f] = n_cand
                n_cand += 1
        if n_cand == n_before:
            n_left += 1
    return n_cand, n_left


@njit(cache=True)
def _place_hosts(work, n, n_cand, gap_repair):
    """Phase 2 of :func:`bay_place`: mark the readings that won a cell and host the others
    beside their home (``host`` and ``placed`` are reset here). Returns ``(n_hosted,
    n_unplaced)``."""
    c_m = work.c_m
    c_i = work.c_i
    c_k = work.c_k
    c_j = work.c_j
    c_tc = work.c_tc
    occ = work.occ
    host = work.host
    placed = work.placed
    cols = occ.shape[2]
    host_flat = host.reshape(-1)
    for q in range(host_flat.size):
        host_flat[q] = 0
    for m in range(n):
        placed[m] = False
    for c in range(n_cand):
        if occ[c_i[c], c_k[c], c_j[c]] == c:
            placed[c_m[c]] = True
    n_hosted = 0
    if gap_repair:
        for c in range(n_cand):
            i = c_i[c]
            k = c_k[c]
            j = c_j[c]
            if occ[i, k, j] == c or placed[c_m[c]]:
                continue  # it won its home, or won a cell in the other pane of a hinge
            side = 1 if c_tc[c] >= j else -1
            for jj in (j + side, j - side):
                if 0 <= jj < cols and occ[i, k, jj] < 0:
                    occ[i, k, jj] = c
                    host[i, k, jj] = jj - j
                    n_hosted += 1
                    placed[c_m[c]] = True
                    break
    n_unplaced = 0
    for m in range(n):
        if not placed[m]:
            n_unplaced += 1
    return n_hosted, n_unplaced


@njit(cache=True)
def _place_write(bay, work):
    """Phase 3 of :func:`bay_place`: write the winning and hosted readings to the layers
    (flat, with unsigned indices)."""
    has_residuals = bay.has_residuals
    stamps = work.stamps
    counts = work.counts
    c_m = work.c_m
    c_j = work.c_j
    c_tc = work.c_tc
    c_tv = work.c_tv
    c_h = work.c_h
    rows = bay.elevation.shape[0]
    per_row = np.uint64(3 * bay.elevation.shape[2])
    occ_ = work.occ.reshape(-1)
    host_ = work.host.reshape(-1)
    el = bay.elevation.reshape(-1)
    st_ = bay.stamp.reshape(-1)
    fl_ = bay.flags.reshape(-1)
    rc = bay.res_col.reshape(-1)
    rr = bay.res_row.reshape(-1)
    for i in range(rows):
        q0 = np.uint64(i) * per_row
        for q in range(q0, q0 + per_row):
            o = occ_[q]
            if o < 0:
                continue
            c = np.uint64(o)
            m = np.uint64(c_m[c])
            el[q] = c_h[c]
            st_[q] = stamps[m]
            f = READ | (counts[m] << COUNT_SHIFT)
            if host_[q] == 1:
                f |= HOME_PREV
            elif host_[q] == -1:
                f |= HOME_NEXT
            fl_[q] = f
            if has_residuals:
                rc[q] = _quantise(c_tc[c] - c_j[c])
                rr[q] = _quantise_row(c_tv[c] - i)


@njit(cache=True)
def _place_derived(bay, work):
    """Phase 4 of :func:`bay_place`: derived values in the one-column gaps a move opened
    between neighbours of one run. Returns the cells written."""
    elevation_m = bay.elevation_m
    resolution = bay.resolution
    has_residuals = bay.has_residuals
    elevation = bay.elevation
    res_col = bay.res_col
    res_row = bay.res_row
    flags = bay.flags
    stamp = bay.stamp
    points = work.points
    stamps = work.stamps
    runs = work.runs
    seqs = work.seqs
    c_m = work.c_m
    c_tc = work.c_tc
    occ = work.occ
    rows = elevation.shape[0]
    cols = elevation.shape[2]
    half_c = 0.5 * (cols - 1)
    half_r = 0.5 * (rows - 1)
    inv_r = 1.0 / resolution
    max_gap = 2.0 * math.sqrt(2.0) * resolution
    g = bay.geom.reshape(-1)
    n_derived = 0
    for i in range(rows):
        for k in range(3):
            last = -1
            for j in range(cols):
                c = occ[i, k, j]
                if c < 0:
                    continue
                if last >= 0 and j - last == 2:
                    a = occ[i, k, last]
                    ma = c_m[a]
                    mb = c_m[c]
                    if runs[ma] == runs[mb] and seqs[mb] == seqs[ma] + 1 and c_tc[c] > c_tc[a]:
                        ax, ay, az = points[ma, 0], points[ma, 1], points[ma, 2]
                        bx, by, bz = points[mb, 0], points[mb, 1], points[mb, 2]
                        dist = math.sqrt((bx - ax) ** 2 + (by - ay) ** 2 + (bz - az) ** 2)
                        jd = j - 1
                        t = min(max((jd - c_tc[a]) / (c_tc[c] - c_tc[a]), 0.0), 1.0)
                        px = ax + t * (bx - ax)
                        py = ay + t * (by - ay)
                        pz = az + t * (bz - az)
                        ok, cc, hd = _project(g, np.uint64(k), px, py)
                        tc = cc * inv_r + half_c
                        tv = (pz - elevation_m) * inv_r + half_r
                        if dist <= max_gap and ok and abs(tc - jd) <= 0.5 \
                                and abs(tv - i) <= 0.5:
                            elevation[i, k, jd] = hd
                            stamp[i, k, jd] = stamps[ma]
                            flags[i, k, jd] = DERIVED
                            if has_residuals:
                                res_col[i, k, jd] = _quantise(tc - jd)
                                res_row[i, k, jd] = _quantise_row(tv - i)
                            n_derived += 1
                last = j
    return n_derived


@njit(cache=True)
def bay_place(bay, work, n, gap_repair):
    """Re-assign the first ``n`` gathered (and moved) readings of ``work`` (:class:`MoveWork`)
    to the cleared window ``bay`` (:class:`BayArrays`).

    1. Every reading goes to each pane whose sector holds it, to the cell of its nearest
       centre (its *home*); per cell the reading closest to the robot wins, as in insert
       (with the same ties as insert: the reading nearer the cell centre wins).
    2. With ``gap_repair``: a reading that lost its home to a closer one (and is not kept in
       the other pane of a hinge) is *hosted* in the neighbouring column (its side first) if
       no reading has that column as home; the flag names the home, the residuals stay
       relative to it, so the position is kept exactly.
    3. With ``gap_repair``: between two readings that were neighbours in one run before the
       move (same run, consecutive ``seq``) and now stand one empty column apart, the empty
       cell gets a **derived** value, interpolated on the segment joining the two readings,
       if those are no farther apart than ``2·√2·r`` (√2·r per column: a surface at most 45°
       from the pane; a jump in depth is an edge, not a gap, and is left empty). A derived
       point is thus never farther than ``√2·r`` from a reading.

    A placed reading keeps its averaging count ``work.counts[m]``.

    The working arrays come from the caller, who keeps them from move to move (a move would
    otherwise fault in megabytes of fresh pages each time): the candidates ``c_m`` (reading),
    ``c_i``, ``c_k``, ``c_j`` (cell), ``c_tc``, ``c_tv`` (continuous column and row) and
    ``c_h`` (elevation), room for ``3·n`` each; ``occ`` (int32, layer shape: the candidate
    holding each cell) and ``host`` (int8, layer shape: storage column − home column); and
    ``placed`` (one per reading).

    Returns ``(n_left, n_merged, n_hosted, n_derived)``: readings that left the window, that
    were lost to a closer reading with no room beside it, that were hosted, and the derived
    cells written. (Split in four kernels: as one function numba compiled the first loop
    three times slower.)
    """
    n_cand, n_left = _place_homes(bay, work, n)
    n_hosted, n_unplaced = _place_hosts(work, n, n_cand, gap_repair)
    _place_write(bay, work)
    n_derived = 0
    if gap_repair:
        n_derived = _place_derived(bay, work)
    return n_left, n_unplaced - n_left, n_hosted, n_derived


@njit(cache=True)
def bay_transform(arrays, work_arrays, dx, dy, dyaw, gap_repair):
    """The transform compensation of the robot's motion ``(dx, dy, dyaw)`` (metres, radians,
    in the old base_link): :func:`bay_gather` the readings into ``work``, move them by
    :func:`~baywindow.motion.planar.rigid_inverse_2d`, clear the layers and
    :func:`bay_place` them again, in one call from Python. ``arrays`` and ``work_arrays`` are
    the fields of the window's :class:`BayArrays` and of its :class:`MoveWork` (plain tuples,
    see the module docstring).

    Returns ``(n_readings, n_left, n_merged, n_hosted, n_derived)`` (see :func:`bay_place`).
    """
    bay = BayArrays(*arrays)
    work = MoveWork(*work_arrays)
    n = bay_gather(bay, work)
    rigid_inverse_2d(work.points, n, dx, dy, dyaw)
    bay.elevation.fill(np.nan)
    bay.res_col.fill(0)
    bay.res_row.fill(0)
    bay.flags.fill(0)
    bay.stamp.fill(0)
    left, merged, hosted, derived = bay_place(bay, work, n, gap_repair)
    return n, left, merged, hosted, derived


# --------------------------------------------------------------------------- shift compensation
@njit(cache=True)
def bay_shift(elevation, res_col, res_row, has_residuals, flags, stamp, count, fa, fb):
    """Shift the whole ``rows × 3·cols`` strip by ``count`` columns (negative: towards column
    0), for a rotation of the robot.

    Columns that leave an end are dropped, those that enter are empty; a hosted reading loses
    its home offset (the shift is an approximation anyway). Each one-column step from source
    column ``s`` to destination ``t`` gives every moved filled cell the elevation
    ``M_t = fa[t] · M_s + fb[t]``, the factors of the step's direction worked out once by the
    caller (:meth:`~baywindow.SlidingBayWindowMap.shift_factors`: the reading keeps its range
    from the robot; ``fa = 1``, ``fb = 0`` moves elevations unchanged).
    Returns the number of read cells dropped off the ends.

    Each layer moves in its own loop of fixed direction, which LLVM vectorises: one loop over
    all five, its direction a variable, ran at a fifth of the speed.
    """
    rows = elevation.shape[0]
    width = 3 * elevation.shape[2]
    e2 = elevation.reshape(rows, width)
    f2 = flags.reshape(rows, width)
    s2 = stamp.reshape(rows, width)
    rc2 = res_col.reshape(res_col.shape[0], res_col.shape[1] * res_col.shape[2])
    rr2 = res_row.reshape(res_row.shape[0], res_row.shape[1] * res_row.shape[2])
    dropped = 0
    steps = min(abs(count), width)
    back = count < 0  # towards column 0: destination t takes source t + 1
    last = width - 1
    for _ in range(steps):
        for i in range(rows):
            if f2[i, 0 if back else last] & READ:
                dropped += 1
            _shift_row(f2, i, 0, last, back)
            _shift_row(s2, i, 0, last, back)
            if has_residuals:
                _shift_row(rc2, i, 0, last, back)
                _shift_row(rr2, i, 0, last, back)
            _shift_row(e2, i, 0, last, back)
            enter = last if back else 0
            f2[i, enter] = 0
            e2[i, enter] = np.nan
            s2[i, enter] = 0
            if has_residuals:
                rc2[i, enter] = 0
                rr2[i, enter] = 0
            _correct_row(e2, f2, i, 0 if back else 1, last if back else last + 1, fa, fb)
    return dropped


@njit(cache=True, inline="always")
def _correct_row(e2, f2, i, first, stop, fa, fb):
    """After a one-column step, on row ``i``'s moved cells ``[first, stop)``: clear the hosted
    bits (a hosted reading loses its home offset), and give each filled cell its corrected
    elevation ``fa[t]·M + fb[t]`` — without a branch, so that the loop vectorises."""
    e = e2.reshape(-1)
    f = f2.reshape(-1)
    base = np.uint64(i * e2.shape[1])
    for t in range(np.uint64(first), np.uint64(stop)):
        q = base + t
        fl = f[q] & FILLED
        f[q] = fl
        m = np.float64(e[q])
        moved = m * fa[t] + fb[t]
        e[q] = moved if fl != 0 else m


@njit(cache=True, inline="always")
def _shift_row(a, i, lo, last, back):
    """Move row ``i`` of the flat layer one column: ``a[i, lo:last] = a[i, lo + 1:last + 1]``
    (``back``, ascending) or ``a[i, lo + 1:last + 1] = a[i, lo:last]`` (descending). Each
    direction is its own loop of fixed step, so that LLVM vectorises it."""
    flat = a.reshape(-1)
    base = np.uint64(i * a.shape[1])
    one = np.uint64(1)
    if back:
        for t in range(np.uint64(lo), np.uint64(last)):
            flat[base + t] = flat[base + t + one]
    else:
        t = np.uint64(last)
        while t > np.uint64(lo):
            flat[base + t] = flat[base + t - one]
            t -= one


# ------------------------------------------------------------------ clearing by a scan's rays
@njit(cache=True)
def _argsort_descending_run(a):
    """``np.argsort(a, kind="stable")`` (ties in index order) for an array that runs mostly
    downhill, as a vertical fan's elevation angles do in beam order: insertion sort from the
    reversed order, in about ``n`` steps for such an array; after ``8·n`` moves (an array in
    no such order), or with a NaN, the stable sort itself. The same indices either way."""
    n = a.shape[0]
    order = np.empty(n, dtype=np.int64)
    for i in range(n):
        if math.isnan(a[i]):
            return np.argsort(a, kind="mergesort")
        order[i] = n - 1 - i
    budget = 8 * n
    for i in range(1, n):
        m = order[i]
        v = a[m]
        p = i - 1
        while p >= 0:
            q = order[p]
            w = a[q]
            if w > v or (w == v and q > m):  # (value, index) after the one moved
                order[p + 1] = q
                p -= 1
                budget -= 1
            else:
                break
        order[p + 1] = m
        if budget < 0:
            return np.argsort(a, kind="mergesort")
    return order


@njit(cache=True, inline="always")
def _unflat(f, cols):
    """``(i, k, j)`` of the flat index ``(i·3 + k)·cols + j`` of a window cell."""
    ik = f // cols
    return ik // 3, ik % 3, f % cols


@njit(cache=True, inline="always")
def _row_holds(mark, i, k, value):
    """Whether row ``i`` of pane ``k`` of ``mark`` holds ``value``."""
    for c in range(mark.shape[2]):
        if mark[i, k, c] == value:
            return True
    return False


@njit(cache=True, inline="always")
def _pseudo_angle(y, x):
    """A number in (−2, 2] that grows with ``atan2(y, x)`` over (−π, π] (the same order, a
    division where atan2 costs a series): ``y / (|x| + |y|)`` on the right half, mirrored
    beyond ±π/2; the origin's signed zeros and the infinities as atan2 has them."""
    r = abs(x) + abs(y)
    if not 0.0 < r < math.inf:  # the origin, an infinite coordinate, NaN: as atan2 has them
        if r != r:
            return r
        if r == math.inf:  # an infinity counts as 1, a finite coordinate beside it as 0
            x = math.copysign(1.0 if math.isinf(x) else 0.0, x)
            y = math.copysign(1.0 if math.isinf(y) else 0.0, y)
            r = abs(x) + abs(y)
        elif math.copysign(1.0, x) > 0.0:  # both zeros: atan2 gives ±0 or ±π
            return y
        else:
            return 2.0 if math.copysign(1.0, y) > 0.0 else -2.0
    p = y / r
    if x >= 0.0:
        return p
    # (−0.0 below the negative x axis, as atan2 has it: −π there, π above)
    return 2.0 - p if math.copysign(1.0, y) > 0.0 else -2.0 - p


@njit(cache=True, inline="always")
def _passed(s, dz, ths, order, rho, ss, dzs, n_points, margin, max_gap):
    """``s`` if the two beams of a vertical fan (in-plane pseudo-angles ``ths``, sorted,
    ``order`` into ``rho`` and into their along-plane and height offsets ``ss``, ``dzs``)
    around the direction to a reading ``s`` along the plane and ``dz`` above the sensor
    reached farther than it by more than ``margin``, no more than ``max_gap`` radians apart;
    NaN otherwise."""
    t = _pseudo_angle(dz, s)
    r = math.sqrt(s * s + dz * dz)
    q = np.searchsorted(ths, t)
    if q <= 0 or q >= n_points:
        return np.nan
    a = order[q - 1]
    b = order[q]
    if math.atan2(dzs[b], ss[b]) - math.atan2(dzs[a], ss[a]) > max_gap:
        return np.nan
    if rho[a] > r + margin and rho[b] > r + margin:
        return s
    return np.nan


@njit(cache=True)
def bay_clear_fan(arrays, points, n_points, ox, oy, oz, fx, fy, tol, margin, max_gap,
                  wide=0.0, wide_run=3):
    """Forget the readings of the window ``arrays`` (:class:`BayArrays`' fields) that one scan
    of a **vertical** fan shows gone: a reading within ``tol`` (metres, horizontally) of the
    scan plane through the sensor ``(ox, oy, oz)`` along ``(fx, fy)`` (both halves), between
    two beams of the scan (neighbours in elevation angle, no more than ``max_gap`` radians
    apart) that both reached farther than the reading by more than ``margin`` metres: the
    beams passed where it was (a person who walked away). A nearer reading wins a window cell
    (:func:`bay_assign`), so a reading of what left is never overwritten by what stood behind
    it; this is what forgets it.

    With ``wide`` > ``tol`` (metres), a reading farther than ``tol`` from the plane but within
    ``wide`` of it is forgotten too when its beams passed as above and it belongs to a **wide**
    object the plane passed through: a run of at least ``wide_run`` filled cells of its row
    and pane in neighbouring columns, each within ``margin`` of the next in elevation, that
    holds, not at either end of the run, a reading the rule above forgets no farther than
    ``margin`` from this one along the plane. Had that object still stood there, the plane
    would have met it where it crossed the run; a thin object (a pole, in one or two columns)
    makes no such run, and a static surface's reading the rule above forgets at the end of
    its run (the plane passing a corner or an edge beside it) forgets nothing more.
    ``points[:n_points]`` are the scan's hits in base_link. Returns the cells cleared."""
    bay = BayArrays(*arrays)
    elevation = bay.elevation
    flags = bay.flags
    rows = elevation.shape[0]
    cols = elevation.shape[2]
    if n_points < 2:
        return 0
    # the beams' in-plane angles as pseudo-angles (their order, for the sort and the search;
    # the true angles only for the two beams around a reading tested, _passed): an atan2 per
    # beam was two thirds of this kernel's time
    th = np.empty(n_points)
    rho = np.empty(n_points)
    ss = np.empty(n_points)
    dzs = np.empty(n_points)
    for n in range(n_points):
        dx = points[n, 0] - ox
        dy = points[n, 1] - oy
        s = dx * fx + dy * fy
        dz = points[n, 2] - oz
        ss[n] = s
        dzs[n] = dz
        th[n] = _pseudo_angle(dz, s)
        rho[n] = math.sqrt(s * s + dz * dz)
    order = _argsort_descending_run(th)
    ths = th[order]
    # 0: kept, 1: forgotten (within tol), 2: passed, within wide of the plane (forgotten if
    # its run is wide and holds a 1 inside it, near it along the plane; 3 while deciding)
    mark = np.zeros(elevation.shape, dtype=np.uint8)
    along = np.empty(elevation.shape)  # the marked readings' distance along the plane
    size = rows * 3 * cols
    gone = np.empty(size, dtype=np.int64)  # flat indices of the cells to forget
    cand = np.empty(size, dtype=np.int64)  # within wide, beyond tol: tested if need be
    n_gone = 0
    n_cand = 0
    for i in range(rows):
        for k in range(3):
            for j in range(cols):
                if not flags[i, k, j] & FILLED:
                    continue
                x, y, z = cell_point(bay, i, k, j)
                dx = x - ox
                dy = y - oy
                off = abs(dx * fy - dy * fx)
                if off > tol:
                    if off <= wide:
                        cand[n_cand] = (i * 3 + k) * cols + j
                        n_cand += 1
                    continue
                s = _passed(dx * fx + dy * fy, z - oz, ths, order, rho, ss, dzs, n_points,
                            margin, max_gap)
                if s == s:  # not NaN: the beams passed it
                    mark[i, k, j] = 1
                    along[i, k, j] = s
                    gone[n_gone] = (i * 3 + k) * cols + j
                    n_gone += 1
    if n_gone and n_cand:
        # only rows (of one pane) where the strict rule forgot something can hold a wide
        # object the plane passed through: their candidates get the beams' test
        n_wide = 0
        for q in range(n_cand):
            i, k, j = _unflat(cand[q], cols)
            if not _row_holds(mark, i, k, 1):
                continue
            x, y, z = cell_point(bay, i, k, j)
            s = _passed((x - ox) * fx + (y - oy) * fy, z - oz, ths, order, rho, ss, dzs,
                        n_points, margin, max_gap)
            if s == s:
                mark[i, k, j] = 2
                along[i, k, j] = s
                n_wide += 1
        if n_wide:
            # the runs of neighbouring filled cells, in the rows that hold a candidate
            for i in range(rows):
                for k in range(3):
                    if not _row_holds(mark, i, k, 2):
                        continue
                    j = 0
                    while j < cols:
                        if not flags[i, k, j] & FILLED:
                            j += 1
                            continue
                        e = j + 1
                        while (e < cols and flags[i, k, e] & FILLED
                               and abs(elevation[i, k, e] - elevation[i, k, e - 1]) <= margin):
                            e += 1
                        if e - j >= wide_run:
                            for c in range(j, e):
                                if mark[i, k, c] != 2:
                                    continue
                                for c2 in range(j + 1, e - 1):
                                    if mark[i, k, c2] == 1 and abs(along[i, k, c2]
                                                                   - along[i, k, c]) <= margin:
                                        mark[i, k, c] = 3
                                        break
                            for c in range(j, e):
                                if mark[i, k, c] == 3:
                                    gone[n_gone] = (i * 3 + k) * cols + c
                                    n_gone += 1
                        j = e
    for q in range(n_gone):
        i, k, j = _unflat(gone[q], cols)
        elevation[i, k, j] = np.nan
        flags[i, k, j] = 0
        if bay.has_residuals:
            bay.res_col[i, k, j] = 0
            bay.res_row[i, k, j] = 0
    return n_gone
