"""Numba kernels shared by the maps, and those of the global and omnidirectional maps.

Plain functions on plain arrays, no validation. Each kernel has a public wrapper (a map
method) that validates the input, converts dtypes and carries the documentation, and a slow,
obvious numpy twin in ``tests/reference.py`` that the test suite checks it against. The bay
window's own kernels are in :mod:`baywindow.grids._bay_kernels`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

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


@njit(cache=True)
def global_assign(points, n_points, floor, ceiling, stamp, x0, y0, resolution,
                  ceiling_threshold, ceiling_height, overwrite, stamp_value):
    """Assign points of the ``map`` frame (z = height above the floor) to the global grids.

    Heights below ``ceiling_threshold`` go to the floor grid (value = height), the others to
    the ceiling grid (value = ``ceiling_height − height``); both int16 millimetres, the largest
    value wins. With ``overwrite``, every cell this call reaches first forgets what it held
    (the local map's content is the newer belief for it). Returns the points assigned.
    """
    rows = floor.shape[0]
    cols = floor.shape[1]
    inv_r = 1.0 / resolution
    if overwrite:
        for n in range(n_points):
            col = int(math.floor((points[n, 0] - x0) * inv_r + 0.5))
            row = int(math.floor((points[n, 1] - y0) * inv_r + 0.5))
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
        col = int(math.floor((x - x0) * inv_r + 0.5))
        row = int(math.floor((y - y0) * inv_r + 0.5))
        if row < 0 or row >= rows or col < 0 or col >= cols:
            continue
        if z < ceiling_threshold:
            mm = min(max(round(z * 1000.0), -32767.0), 32767.0)
            if mm > floor[row, col]:
                floor[row, col] = np.int16(mm)
        else:
            mm = min(max(round((ceiling_height - z) * 1000.0), -32767.0), 32767.0)
            if mm > ceiling[row, col]:
                ceiling[row, col] = np.int16(mm)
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
