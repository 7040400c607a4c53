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


@njit(cache=True)
def neighbour_filter(points, radius, max_range, keep):
    """Sequential neighbour filter over a cloud in scan order.

    Drops non-finite points and points farther than ``max_range`` from the origin, then walks
    the rest in order and keeps a point only if its 3D distance to the last kept point is at
    least ``radius``. Writes the kept indices to ``keep`` and returns
    ``(n_kept, n_nonfinite, n_far)``.
    """
    r2 = radius * radius
    m2 = max_range * max_range
    # one rarely taken branch catches NaN, inf and far points together (q is NaN or inf for a
    # non-finite point, and never ≤ the largest double); three isfinite tests on every point
    # cost a fifth of the loop
    m2_fast = min(m2, 1.7976931348623157e308)
    n_kept = 0
    n_nonfinite = 0
    n_far = 0
    # the "last kept point" starts at infinity, so the first finite point is always kept (no
    # boolean flag: one in this loop made it five times slower)
    lx = math.inf
    ly = math.inf
    lz = math.inf
    for i in range(points.shape[0]):
        x = points[i, 0]
        y = points[i, 1]
        z = points[i, 2]
        q = x * x + y * y + z * z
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
        keep[n_kept] = i
        n_kept += 1
        lx = x
        ly = y
        lz = z
    return n_kept, n_nonfinite, n_far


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
