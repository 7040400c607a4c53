"""Numba kernels of the maps: plain functions on plain arrays, no validation.

Each kernel has a public wrapper (a map method) that validates the input, converts dtypes and
carries the documentation, and a slow, obvious numpy twin in ``tests/reference.py`` that the
test suite checks it against.

Storage conventions shared with :mod:`baywindow.grids.bay_window`:

* bay window layers have shape ``(rows, 3, cols)``: row ``i`` (growing with z), pane ``k``
  (0 right, 1 front, 2 left), column ``j`` (growing counter-clockwise). Row-major, so
  ``layer.reshape(rows, 3 * cols)`` is the dissertation's concatenated ``s × 3s`` strip;
* rounding residuals are int16 fixed point: ``residual = q / RESIDUAL_SCALE · resolution``,
  ``|q| ≤ 32767`` covering ``[−r/2, r/2]``;
* ``flags`` bits: ``READ`` (the cell holds a reading), ``DERIVED`` (filled in, not read),
  ``TOUCHED`` (scratch bit, set only while one insert runs).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

RESIDUAL_SCALE = 65534.0
READ = np.uint8(1)
DERIVED = np.uint8(2)
TOUCHED = np.uint8(128)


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
    n_kept = 0
    n_nonfinite = 0
    n_far = 0
    lx = 0.0
    ly = 0.0
    lz = 0.0
    have_last = False
    for i in range(points.shape[0]):
        x = points[i, 0]
        y = points[i, 1]
        z = points[i, 2]
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
            n_nonfinite += 1
            continue
        if x * x + y * y + z * z > m2:
            n_far += 1
            continue
        if have_last:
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
        have_last = True
    return n_kept, n_nonfinite, n_far


@njit(cache=True)
def bay_assign(points, idx, n_idx, origins, col_axes, normals, edges_lo, edges_hi,
               elevation_m, resolution, elevation, res_col, res_row, has_residuals,
               flags, stamp, stamps):
    """Assign points to the panes of the bay window.

    ``points[idx[:n_idx]]`` are assigned in order. A point goes to every pane whose azimuth
    sector contains it (``cross(lo, p) ≥ 0`` and ``cross(p, hi) ≥ 0``); the cell is the nearest
    centre of ``c = u·(p − o)`` and ``v = z − e``; the value is ``h = n·(p − o)``. The first
    point to reach a cell in this call overwrites what it held; later ones win only with a
    larger ``h``. ``stamps`` holds one stamp per point, or a single one for all.

    Returns ``(n_points_assigned, n_cells_written)``.
    """
    rows = elevation.shape[0]
    cols = elevation.shape[2]
    half_c = 0.5 * (cols - 1)
    half_r = 0.5 * (rows - 1)
    inv_r = 1.0 / resolution
    single_stamp = stamps.shape[0] == 1
    written = np.empty(2 * n_idx + 1, dtype=np.int64)
    n_written = 0
    n_assigned = 0
    for t in range(n_idx):
        pi = idx[t]
        x = points[pi, 0]
        y = points[pi, 1]
        z = points[pi, 2]
        tv = (z - elevation_m) * inv_r + half_r
        i = int(math.floor(tv + 0.5))
        if i < 0 or i >= rows:
            continue
        st = stamps[0] if single_stamp else stamps[pi]
        hit = False
        for k in range(3):
            if edges_lo[k, 0] * y - edges_lo[k, 1] * x < 0.0:
                continue
            if x * edges_hi[k, 1] - y * edges_hi[k, 0] < 0.0:
                continue
            dx = x - origins[k, 0]
            dy = y - origins[k, 1]
            tc = (dx * col_axes[k, 0] + dy * col_axes[k, 1]) * inv_r + half_c
            j = int(math.floor(tc + 0.5))
            if j < 0 or j >= cols:
                continue
            h = dx * normals[k, 0] + dy * normals[k, 1]
            hit = True
            f = flags[i, k, j]
            if f & TOUCHED:
                if not h > elevation[i, k, j]:
                    continue
            else:
                flags[i, k, j] = TOUCHED | READ
                written[n_written] = (i * 3 + k) * cols + j
                n_written += 1
            elevation[i, k, j] = h
            stamp[i, k, j] = st
            if has_residuals:
                res_col[i, k, j] = np.int16(round((tc - j) * RESIDUAL_SCALE))
                res_row[i, k, j] = np.int16(round((tv - i) * RESIDUAL_SCALE))
        if hit:
            n_assigned += 1
    flat = flags.reshape(-1)
    for w in range(n_written):
        flat[written[w]] = READ
    return n_assigned, n_written


@njit(cache=True)
def bay_to_points(origins, col_axes, normals, elevation_m, resolution, elevation, res_col,
                  res_row, has_residuals, flags, pane_mask, out, stamp, stamp_out):
    """Turn every read cell of the selected panes back into a point in base_link.

    ``p = o + c·u + h·n + (e + v)·ẑ`` with ``c``, ``v`` the cell centre plus the stored
    residuals (cell centre only without residuals). Writes to ``out`` (and the cell's stamp to
    ``stamp_out``) in storage order and returns the count.
    """
    rows = elevation.shape[0]
    cols = elevation.shape[2]
    half_c = 0.5 * (cols - 1)
    half_r = 0.5 * (rows - 1)
    n = 0
    for i in range(rows):
        for k in range(3):
            if not pane_mask[k]:
                continue
            for j in range(cols):
                if not (flags[i, k, j] & READ):
                    continue
                c = j - half_c
                v = i - half_r
                if has_residuals:
                    c += res_col[i, k, j] / RESIDUAL_SCALE
                    v += res_row[i, k, j] / RESIDUAL_SCALE
                c *= resolution
                v *= resolution
                h = elevation[i, k, j]
                out[n, 0] = origins[k, 0] + c * col_axes[k, 0] + h * normals[k, 0]
                out[n, 1] = origins[k, 1] + c * col_axes[k, 1] + h * normals[k, 1]
                out[n, 2] = elevation_m + v
                stamp_out[n] = stamp[i, k, j]
                n += 1
    return n


@njit(cache=True)
def rigid_inverse_2d(points, dx, dy, dyaw):
    """In place: ``p ← R(−dyaw)·(p − (dx, dy))`` on the xy columns of ``points``."""
    c = math.cos(dyaw)
    s = math.sin(dyaw)
    for n in range(points.shape[0]):
        x = points[n, 0] - dx
        y = points[n, 1] - dy
        points[n, 0] = c * x + s * y
        points[n, 1] = -s * x + c * y


# ---------------------------------------------------------------------------------- global map
#: Sentinel of the global map's int16 millimetre layers: never observed.
UNKNOWN_MM = np.int16(-32768)


@njit(cache=True)
def bay_column_vertices(origins, col_axes, normals, elevation_m, resolution, elevation,
                        res_col, res_row, has_residuals, flags, base_height, obstacle_threshold,
                        ceiling_threshold, out, counts):
    """Field-of-view vertices of each pane, column by column, in base_link (xy).

    Per column: the closest obstacle (largest elevation among read cells whose height above
    the floor lies in ``(obstacle_threshold, ceiling_threshold)``); failing that, the closest
    floor reading (height ≤ ``obstacle_threshold``); columns with neither are skipped. Cells
    at ceiling height do not bound the floor's free space. Writes ``out[k, :counts[k]]``.
    """
    rows = elevation.shape[0]
    cols = elevation.shape[2]
    half_c = 0.5 * (cols - 1)
    half_r = 0.5 * (rows - 1)
    for k in range(3):
        n = 0
        for j in range(cols):
            best_obst = -1
            best_floor = -1
            for i in range(rows):
                if not (flags[i, k, j] & READ):
                    continue
                v = i - half_r
                if has_residuals:
                    v += res_row[i, k, j] / RESIDUAL_SCALE
                height = elevation_m + v * resolution + base_height
                if height >= ceiling_threshold:
                    continue
                h = elevation[i, k, j]
                if height > obstacle_threshold:
                    if best_obst < 0 or h > elevation[best_obst, k, j]:
                        best_obst = i
                elif best_floor < 0 or h > elevation[best_floor, k, j]:
                    best_floor = i
            i = best_obst if best_obst >= 0 else best_floor
            if i < 0:
                continue
            c = j - half_c
            if has_residuals:
                c += res_col[i, k, j] / RESIDUAL_SCALE
            c *= resolution
            h = elevation[i, k, j]
            out[k, n, 0] = origins[k, 0] + c * col_axes[k, 0] + h * normals[k, 0]
            out[k, n, 1] = origins[k, 1] + c * col_axes[k, 1] + h * normals[k, 1]
            n += 1
        counts[k] = n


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
