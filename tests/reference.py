"""Slow, obvious numpy versions of every numba kernel, for the tests to check them against.

Each function mirrors one kernel of ``baywindow.grids._kernels`` or ``baywindow.scan`` but is
written for clarity: vectorised numpy where the work is parallel, a plain loop where it is
sequential by nature (the neighbour filter walks the cloud in scan order).
"""

from __future__ import annotations

import math

import numpy as np

RESIDUAL_SCALE = 65534.0
ROW_RESIDUAL_SCALE = 254.0
UNKNOWN_MM = -32768


def neighbour_filter(points, radius, max_range):
    """Indices kept by the sequential neighbour filter, and the drop counts."""
    finite = np.all(np.isfinite(points), axis=1)
    with np.errstate(invalid="ignore", over="ignore"):
        near = np.sum(points**2, axis=1) <= max_range**2
    keep, last = [], None
    for i in np.flatnonzero(finite & near):
        if last is None or np.sum((points[i] - last) ** 2) >= radius**2:
            keep.append(i)
            last = points[i]
    return np.array(keep, dtype=np.int64), int((~finite).sum()), int((finite & ~near).sum())


def pane_arrays(bay):
    o = np.array([p.origin for p in bay.panes])
    u = np.array([p.col_axis for p in bay.panes])
    n = np.array([p.normal for p in bay.panes])
    lo = np.array([p.edge_lo for p in bay.panes])
    hi = np.array([p.edge_hi for p in bay.panes])
    return o, u, n, lo, hi


def central_projection(bay, k, x, y):
    """Column coordinate c (m) where the ray from the robot through (x, y) meets pane k, the
    elevation h, and whether the point is in front of the robot — the same arithmetic as the
    kernel, so that rounding is equal."""
    o, u, n, _, _ = pane_arrays(bay)
    dist = -(n[k] @ o[k])
    den = -(x * n[k, 0] + y * n[k, 1])
    ok = den > 1e-12 * dist
    with np.errstate(divide="ignore", invalid="ignore"):
        c = (x * u[k, 0] + y * u[k, 1]) * (dist / den) - (u[k] @ o[k])
    return c, dist - den, ok


def bay_candidates(bay, points):
    """Every (point, pane, row, col, h, tc, tv) assignment candidate, vectorised."""
    _, _, _, lo, hi = pane_arrays(bay)
    r, rows, cols = bay.resolution, bay.rows, bay.cols
    x, y, z = points[:, 0], points[:, 1], points[:, 2]
    inv_r = 1.0 / r  # the kernels multiply by 1/r; so does the reference, for equal rounding
    tv = (z - bay.config.map_elevation) * inv_r + 0.5 * (rows - 1)
    i = np.floor(tv + 0.5).astype(np.int64)
    out = []
    for k in range(3):
        in_sector = (lo[k, 0] * y - lo[k, 1] * x >= 0) & (x * hi[k, 1] - y * hi[k, 0] >= 0)
        c, h, front = central_projection(bay, k, x, y)
        tc = c * inv_r + 0.5 * (cols - 1)
        j = np.floor(np.where(front, tc, -1.0) + 0.5).astype(np.int64)
        ok = in_sector & front & (i >= 0) & (i < rows) & (j >= 0) & (j < cols)
        idx = np.flatnonzero(ok)
        out.append(np.column_stack([idx, np.full(idx.size, k), i[idx], j[idx], h[idx],
                                    tc[idx] - j[idx], tv[idx] - i[idx]]))
    return np.concatenate(out) if out else np.empty((0, 7))


def bay_insert(bay, points, stamp_tick=0, held=None):
    """Expected layers after one insert of ``points`` into an empty bay window, or into one
    holding ``held = (elev, rc, rr, flags, stamp)``: the filter, then :func:`assign_cells`.

    Returns ``(elev, rc, rr, flags, stamp, winners)``; ``winners`` holds, per read cell in
    storage order, the input point that last won or merged into it (the cell's own point
    only where its count is 0)."""
    keep, _, _ = neighbour_filter(points, 0.5 * bay.resolution, bay.config.max_range)
    cand = bay_candidates(bay, points[keep])
    shape = (bay.rows, 3, bay.cols)
    if held is None:
        held = (np.full(shape, np.nan, dtype=np.float32), np.zeros(shape, dtype=np.int16),
                np.zeros(shape, dtype=np.int8), np.zeros(shape, dtype=np.uint8),
                np.zeros(shape, dtype=np.uint8))
    elev, rc, rr, flags, stamp = (a.copy() for a in held)
    cells = assign_cells(bay, cand, elev, rc, rr, flags)
    last = {}
    for (i, k, j), (h, frac_c, frac_r, count, m) in cells.items():
        elev[i, k, j] = h  # float32: the mean is rounded once, when the call ends
        if bay.has_residuals:
            rc[i, k, j], rr[i, k, j] = quantise(frac_c), quantise_row(frac_r)
        flags[i, k, j] = 1 | (count << 4)
        stamp[i, k, j] = stamp_tick
        last[(i, k, j)] = m
    order = [last.get((int(i), int(k), int(j)), -1)
             for i, k, j in zip(*np.nonzero(flags & 1), strict=True)]
    kept = points[keep]
    winners = np.array([kept[m] if m >= 0 else np.full(3, np.nan) for m in order]) \
        if order else np.empty((0, 3))
    return elev, rc, rr, flags, stamp, winners


def floor_reach(bay, points, held=None):
    """Expected ``floor_reach`` after one insert of ``points``: per (pane, column), the largest
    horizontal range (whole millimetres, rounded) of the kept points at or below
    ``floor_max_z`` that land in it, over what ``held`` held."""
    out = np.zeros((3, bay.cols), dtype=np.uint16) if held is None else held.copy()
    if bay.floor_max_z is None:
        return out
    keep, _, _ = neighbour_filter(points, 0.5 * bay.resolution, bay.config.max_range)
    pts = points[keep]
    cand = bay_candidates(bay, pts)
    for row in cand:
        p = pts[int(row[0])]
        if p[2] <= bay.floor_max_z:
            k, j = int(row[1]), int(row[3])
            rng = np.sqrt(p[0] * p[0] + p[1] * p[1])  # as the kernel computes it
            out[k, j] = max(out[k, j], min(int(np.floor(rng * 1000.0 + 0.5)),
                                           65535))
    return out


def assign_cells(bay, cand, elev, rc, rr, flags):
    """The insert rule, candidate by candidate in point order (see ``bay_assign``): a reading
    within ``merge_within`` resolutions of what a cell holds — a reading of this call, or a
    plain one from before (flags & 15 == 1) — is averaged in with weight 1/(count + 2); else
    the first of this call overwrites, and later ones win by :func:`wins`. While the call runs
    a cell holds floats (elevation in metres, residuals in cells); the caller stores them.
    Returns {cell: (h, frac_c, frac_r, count, point index)} for the cells this call wrote."""
    gate = bay.config.merge_within * bay.resolution
    out = {}
    for row in cand[np.argsort(cand[:, 0], kind="stable")]:
        key = (int(row[2]), int(row[1]), int(row[3]))
        h, frac_c, frac_r, m = float(row[4]), float(row[5]), float(row[6]), int(row[0])
        if key in out:
            old_h, old_c, old_r, count, _ = out[key]
            touched = True
        else:
            old_h = float(elev[key])
            old_c = int(rc[key]) / RESIDUAL_SCALE if bay.has_residuals else 0.0
            old_r = int(rr[key]) / ROW_RESIDUAL_SCALE if bay.has_residuals else 0.0
            count = (int(flags[key]) >> 4) & 7
            touched = False
        plain = (int(flags[key]) & 15) == 1
        dh = h - old_h
        if gate > 0 and (touched or plain) and abs(dh) <= gate:
            w = 1.0 / (count + 2.0)
            out[key] = (old_h + dh * w, old_c + (frac_c - old_c) * w,
                        old_r + (frac_r - old_r) * w, min(count + 1, 7), m)
            continue
        if touched and not wins(bay, h, old_h, quantise(frac_c), quantise_row(frac_r),
                                quantise(old_c), quantise_row(old_r)):
            continue
        out[key] = (h, frac_c, frac_r, 0, m)
    return out


def wins(bay, h, old_h, q_c, q_r, old_c, old_r, ties_by_centre=None):
    """Whether a reading beats the one holding a cell: larger elevation; within the tie
    (1e-5·r plus the float32 rounding of the held value), by the centre — the one nearer the
    cell centre (a row step weighs 258 column steps, 65534 / 254 rounded), then the lower,
    then the one further clockwise — or, without ``ties_by_centre`` (default: the window
    keeps residuals), the held one."""
    if ties_by_centre is None:
        ties_by_centre = bay.has_residuals
    tie = 1e-5 * bay.resolution + 2.4e-7 * abs(old_h)
    if h - old_h > tie:
        return True
    if h - old_h < -tie or not ties_by_centre:
        return False
    return (abs(q_c) + 258 * abs(q_r), q_r, q_c) < (abs(old_c) + 258 * abs(old_r), old_r, old_c)


def quantise(frac):
    """Offset from a cell centre (cells) → int16 residual steps, one step inside the edge."""
    return int(min(max(round(frac * RESIDUAL_SCALE), -32766), 32766))


def quantise_row(frac):
    """Offset from a cell centre (cells) → int8 row residual steps, one step inside the edge."""
    return int(min(max(round(frac * ROW_RESIDUAL_SCALE), -126), 126))


def closest_wins(bay, cand):
    """The move's rule: per cell, in the order the candidates come, the one that wins it by
    :func:`wins` (float64 elevations, ties by the centre). Returns {cell: (h, q_c, q_r, point
    index)}."""
    best = {}
    for row in cand[np.argsort(cand[:, 0], kind="stable")]:
        key = (int(row[2]), int(row[1]), int(row[3]))
        h, q_c, q_r = row[4], quantise(row[5]), quantise_row(row[6])
        if key in best:
            old_h, old_c, old_r, _ = best[key]
            if not wins(bay, h, old_h, q_c, q_r, old_c, old_r, ties_by_centre=True):
                continue
        best[key] = (h, q_c, q_r, int(row[0]))
    return best


def bay_to_points(bay, which=1):
    """Points of the cells whose flags meet ``which`` (1 read, 2 derived, 3 both), in storage
    order (row, pane, col); a hosted reading's home is the column its flag names."""
    o, u, n, _, _ = pane_arrays(bay)
    i, k, j = np.nonzero(bay.flags & which)
    f = bay.flags[i, k, j]
    home = j - ((f & 4) > 0) + ((f & 8) > 0)
    c = home - 0.5 * (bay.cols - 1)
    v = i - 0.5 * (bay.rows - 1)
    if bay.has_residuals:
        c = c + bay.res_col[i, k, j] / RESIDUAL_SCALE
        v = v + bay.res_row[i, k, j] / ROW_RESIDUAL_SCALE
    c, v = c * bay.resolution, v * bay.resolution
    h = bay.elevation_layer[i, k, j].astype(np.float64)
    dist = -np.sum(n * o, axis=1)[k]
    on_pane = o[k, :2] + c[:, None] * u[k, :2]          # where the cell's ray meets the pane
    xy = on_pane * ((dist - h) / dist)[:, None]          # back along the ray to the reading
    return np.column_stack([xy, bay.config.map_elevation + v])


def column_vertices(bay, floor_reach, base_height, obstacle_threshold, ceiling_threshold):
    """The field-of-view polygon of each pane (``bay_column_vertices``), without the robot's
    vertex: a list of three ``(V, 2)`` arrays in base_link.

    Per column: the nearest obstacle (a filled cell whose height above the floor lies in
    ``(obstacle_threshold, ceiling_threshold)``), else the farthest floor reading — of its
    floor cells and of ``floor_reach`` (mm, on the column's centre ray) — less one cell; no
    reading at all: an empty column. The polygon runs through each column's reach point,
    crosses the ray between two non-empty columns at the nearer reach, and goes back to the
    robot (a (0, 0) vertex) at an empty column that follows a non-empty one."""
    o, u, _, _, _ = pane_arrays(bay)
    r, cols = bay.resolution, bay.cols
    _rows, k, j = np.nonzero(bay.flags & 3)
    pts = bay_to_points(bay, which=3)
    height = pts[:, 2] + base_height
    rng = np.sqrt(pts[:, 0] * pts[:, 0] + pts[:, 1] * pts[:, 1])
    out = []
    for pane in range(3):
        reach = np.full(cols, np.inf)
        point = np.zeros((cols, 2))
        for col in range(cols):
            sel = (k == pane) & (j == col) & (height < ceiling_threshold)
            obst = sel & (height > obstacle_threshold)
            floor = sel & (height <= obstacle_threshold)
            if obst.any():
                m = np.flatnonzero(obst)[np.argmin(rng[obst])]
                near, xy = rng[m], pts[m, :2]
            else:
                near, xy = -np.inf, None
                if floor.any():
                    m = np.flatnonzero(floor)[np.argmax(rng[floor])]
                    near, xy = rng[m], pts[m, :2]
                kept = floor_reach[pane, col] * 0.001
                if kept > 0 and kept > near:
                    ray = o[pane, :2] + (col - 0.5 * (cols - 1)) * r * u[pane, :2]
                    near, xy = kept, ray * kept / np.linalg.norm(ray)
                if xy is None:
                    continue
            reach[col] = max(near - r, 0.0)
            point[col] = xy * (reach[col] / near) if near > 0 else 0.0
        verts = []
        for col in range(cols):
            if np.isinf(reach[col]):
                if verts and np.any(verts[-1] != 0.0):
                    verts.append(np.zeros(2))
                continue
            if col > 0 and not np.isinf(reach[col - 1]):
                ray = o[pane, :2] + (col - 0.5 * cols) * r * u[pane, :2]
                verts.append(ray * min(reach[col], reach[col - 1]) / np.linalg.norm(ray))
            verts.append(point[col])
        out.append(np.array(verts).reshape(-1, 2))
    return out


def inside_polygon(px, py, poly):
    """Even-odd crossing test of points against a polygon (vectorised over points)."""
    inside = np.zeros(np.shape(px), dtype=bool)
    nv = poly.shape[0]
    for v in range(nv):
        xa, ya = poly[v]
        xb, yb = poly[(v + 1) % nv]
        crosses = (ya > py) != (yb > py)
        with np.errstate(divide="ignore", invalid="ignore"):
            x_int = xa + (py - ya) * (xb - xa) / (yb - ya)
        inside ^= crosses & (px < x_int)
    return inside


def fill_polygon(shape, poly, x0, y0, resolution):
    """Mask of the cells whose centre lies inside ``poly``."""
    if poly.shape[0] < 3:
        return np.zeros(shape, dtype=bool)
    rows, cols = np.indices(shape)
    return inside_polygon(x0 + cols * resolution, y0 + rows * resolution, poly)


def global_assign(points, shape, x0, y0, resolution, ceiling_threshold, ceiling_height,
                  floor=None, ceiling=None, overwrite=False, obstacle_threshold=-np.inf,
                  drop_below=-np.inf):
    """Expected floor and ceiling int16 layers after assigning map-frame points: the ceiling's
    largest value wins; the floor's value farthest from 0 (on a tie the larger); a floor
    reading (``−drop_below < z ≤ obstacle_threshold``) counts only in a cell known before."""
    floor = np.full(shape, UNKNOWN_MM, np.int16) if floor is None else floor.copy()
    ceiling = np.full(shape, UNKNOWN_MM, np.int16) if ceiling is None else ceiling.copy()
    pts = points[np.all(np.isfinite(points), axis=1)]
    col = np.floor((pts[:, 0] - x0) * (1.0 / resolution) + 0.5).astype(np.int64)
    row = np.floor((pts[:, 1] - y0) * (1.0 / resolution) + 0.5).astype(np.int64)
    ok = (row >= 0) & (row < shape[0]) & (col >= 0) & (col < shape[1])
    pts, row, col = pts[ok], row[ok], col[ok]
    is_floor = pts[:, 2] < ceiling_threshold
    sel = ~is_floor
    mm = np.clip(np.round((ceiling_height - pts[sel, 2]) * 1000.0), -32767, 32767
                 ).astype(np.int16)
    if overwrite:
        ceiling[row[sel], col[sel]] = UNKNOWN_MM
    np.maximum.at(ceiling, (row[sel], col[sel]), mm)
    z = pts[is_floor, 2]
    r, c = row[is_floor], col[is_floor]
    mm = np.clip(np.round(z * 1000.0), -32767, 32767).astype(np.int64)
    if overwrite:
        floor[r, c] = UNKNOWN_MM
    known_before = floor[r, c] != UNKNOWN_MM
    floorlike = (z > -drop_below) & (z <= obstacle_threshold)
    keep = known_before | ~floorlike
    best = {}
    for rr, cc, v in zip(r[keep], c[keep], mm[keep], strict=True):
        key = (int(rr), int(cc))
        old = best.get(key)
        if old is None or abs(v) > abs(old) or (abs(v) == abs(old) and v > old):
            best[key] = int(v)
    for (rr, cc), v in best.items():
        old = int(floor[rr, cc])
        if old == UNKNOWN_MM or abs(v) > abs(old) or (abs(v) == abs(old) and v > old):
            floor[rr, cc] = v
    return floor, ceiling


def scan_to_points(ranges, angle_min, angle_increment, range_min, range_max, motor, mount,
                   horizontal):
    """Vectorised scan conversion: points of the valid beams and their indices."""
    beta = angle_min + angle_increment * np.arange(ranges.size)
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(ranges) & (ranges >= range_min) & (ranges <= range_max)
    rho, b, t = ranges[ok], beta[ok], motor[ok]
    if horizontal:
        p = np.column_stack([rho * np.cos(b) * np.cos(t), rho * np.sin(b),
                             -rho * np.cos(b) * np.sin(t)])
    else:
        p = np.column_stack([rho * np.cos(b) * np.cos(t), rho * np.cos(b) * np.sin(t),
                             -rho * np.sin(b)])
    return p + mount, np.flatnonzero(ok)


def omni_insert(omni, points, pose):
    """Expected logical floor and ceiling grids of an empty OmniMap after one insert at
    ``pose`` (the grid anchored at that pose)."""
    g = omni.global_config
    keep, _, _ = neighbour_filter(points, 0.5 * omni.resolution, omni.config.max_range)
    p = points[keep]
    c, s = np.cos(pose.yaw), np.sin(pose.yaw)
    cx, cy = omni.center
    mx = c * p[:, 0] - s * p[:, 1] + (pose.x - cx)
    my = s * p[:, 0] + c * p[:, 1] + (pose.y - cy)
    inv_r = 1.0 / omni.resolution
    j = np.floor(mx * inv_r + 0.5 * (omni.cols - 1) + 0.5).astype(np.int64)
    i = np.floor(my * inv_r + 0.5 * (omni.rows - 1) + 0.5).astype(np.int64)
    ok = (i >= 0) & (i < omni.rows) & (j >= 0) & (j < omni.cols)
    height = p[:, 2] + g.base_height
    floor = np.full((omni.rows, omni.cols), -np.inf)
    ceiling = np.full((omni.rows, omni.cols), -np.inf)
    is_floor = height < g.ceiling_threshold
    np.maximum.at(floor, (i[ok & is_floor], j[ok & is_floor]), height[ok & is_floor])
    np.maximum.at(ceiling, (i[ok & ~is_floor], j[ok & ~is_floor]),
                  g.ceiling_height - height[ok & ~is_floor])
    floor[np.isinf(floor)] = np.nan
    ceiling[np.isinf(ceiling)] = np.nan
    return floor.astype(np.float32), ceiling.astype(np.float32)


def bay_move_plain(bay, dx, dy, dyaw):
    """Expected layers after a plain transform move (no gap repair): every read cell's point,
    moved by ``R(−dyaw)·(p − t)``, re-assigned with the closest-wins rule (no filter)."""
    pts = bay_to_points(bay)
    i, k, j = np.nonzero(bay.flags & 1)
    stamps = bay.stamp[i, k, j]
    c, s = np.cos(dyaw), np.sin(dyaw)
    x, y = pts[:, 0] - dx, pts[:, 1] - dy
    moved = np.column_stack([c * x + s * y, -s * x + c * y, pts[:, 2]])
    cand = bay_candidates(bay, moved)
    shape = (bay.rows, 3, bay.cols)
    elev = np.full(shape, np.nan, dtype=np.float32)
    flags = np.zeros(shape, dtype=np.uint8)
    stamp = np.zeros(shape, dtype=bay.stamp.dtype)
    for (i, k, j), (h, _, _, m) in closest_wins(bay, cand).items():
        elev[i, k, j] = h
        flags[i, k, j] = 1
        stamp[i, k, j] = stamps[m]
    return elev, flags, stamp, moved


def shift_strip(bay, count, correct=True):
    """Expected (elevation, flags, stamp) after shifting the whole strip ``count`` columns
    (negative: towards column 0), one column at a time, for a rotation.

    Worked out from the geometry, point by point: a moved reading stands on the central ray of
    its source column's centre at its elevation (``p = P_s·(D_s − h)/D_s``, ``P_s`` where that
    ray meets the pane); a rotation keeps its range from the robot, so it goes to the same
    range on the destination column's central ray (``p' = P_t·|p|/|P_t|``), and its new
    elevation is ``n_t·(p' − o_t)``. Without ``correct`` elevations move unchanged."""
    rows, cols = bay.rows, bay.cols
    o, u, n, _, _ = pane_arrays(bay)
    c = (np.arange(cols) - 0.5 * (cols - 1)) * bay.resolution
    # per strip column: its pane's centre, normal, distance, and the centre ray's pane point
    k = np.repeat(np.arange(3), cols)
    centre = o[k, :2] + np.tile(c, 3)[:, None] * u[k, :2]
    normal = n[k, :2]
    dist = -np.sum(n[k] * o[k], axis=1)
    e = bay.elevation_layer.reshape(rows, 3 * cols).astype(np.float32).copy()
    f = (bay.flags.reshape(rows, 3 * cols) & 3).copy()
    st = bay.stamp.reshape(rows, 3 * cols).copy()
    for _ in range(abs(count)):
        src = np.arange(1, 3 * cols) if count < 0 else np.arange(0, 3 * cols - 1)
        dst = src - 1 if count < 0 else src + 1
        new_e = np.full_like(e, np.nan)
        new_f = np.zeros_like(f)
        new_s = np.zeros_like(st)
        h = e[:, src].astype(np.float64)
        if correct:
            p = centre[src] * ((dist[src] - h) / dist[src])[..., None]   # (rows, m, 2)
            ray = centre[dst] / np.linalg.norm(centre[dst], axis=1)[:, None]
            moved = ray * np.linalg.norm(p, axis=2)[..., None]
            h = np.sum((moved - (o[k[dst], :2])) * normal[dst], axis=2)
        new_e[:, dst] = np.where(f[:, src] > 0, h, e[:, src]).astype(np.float32)
        new_f[:, dst] = f[:, src]
        new_s[:, dst] = st[:, src]
        e, f, st = new_e, new_f, new_s
    return e.reshape(rows, 3, cols), f.reshape(rows, 3, cols), st.reshape(rows, 3, cols)


def cast_rays(origins, dirs, boxes, cylinders, ceiling, max_range):
    """Distance to the first surface per ray: planes, slab-method boxes and cylinders solved
    one primitive at a time with numpy, the nearest positive hit kept."""
    n = len(dirs)
    best = np.full(n, max_range, dtype=np.float64)
    o, d = origins, dirs
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where((d[:, 2] < 0) & (o[:, 2] > 0), -o[:, 2] / d[:, 2], np.inf)
        best = np.minimum(best, t)
        t = np.where((d[:, 2] > 0) & (o[:, 2] < ceiling), (ceiling - o[:, 2]) / d[:, 2], np.inf)
        best = np.minimum(best, t)
        for b in boxes:
            t0 = (b[:3] - o) / d
            t1 = (b[3:] - o) / d
            near = np.nanmax(np.minimum(t0, t1), axis=1)
            far = np.nanmin(np.maximum(t0, t1), axis=1)
            hit = (near <= far) & (near > 0)
            best = np.where(hit, np.minimum(best, near), best)
        for cx, cy, rad, z0, z1 in cylinders:
            px, py = o[:, 0] - cx, o[:, 1] - cy
            a = d[:, 0] ** 2 + d[:, 1] ** 2
            bb = px * d[:, 0] + py * d[:, 1]
            c = px**2 + py**2 - rad**2
            disc = bb**2 - a * c
            t = (-bb - np.sqrt(disc)) / a
            z = o[:, 2] + t * d[:, 2]
            side = (disc >= 0) & (a > 0) & (t > 0) & (z >= z0) & (z <= z1)
            best = np.where(side, np.minimum(best, t), best)
            for zc in (z0, z1):
                t = (zc - o[:, 2]) / d[:, 2]
                qx, qy = px + t * d[:, 0], py + t * d[:, 1]
                cap = (t > 0) & (qx**2 + qy**2 <= rad**2)
                best = np.where(cap, np.minimum(best, t), best)
    best[best >= max_range] = np.inf
    return best


def bay_insert_vectorised(bay, points):
    """The whole insert in numpy, for speed comparisons: the sequential filter (a plain loop:
    it cannot be vectorised), then vectorised candidates and a lexsort for the winner of each
    cell (ties by order, where the kernel breaks them by the residuals). Returns the layers."""
    keep, _, _ = neighbour_filter(points, 0.5 * bay.resolution, bay.config.max_range)
    cand = bay_candidates(bay, points[keep])
    shape = (bay.rows, 3, bay.cols)
    elev = np.full(shape, np.nan, dtype=np.float32)
    if cand.shape[0]:
        order, k, i, j = cand[:, 0], cand[:, 1].astype(int), cand[:, 2].astype(int), \
            cand[:, 3].astype(int)
        cell = (i * 3 + k) * bay.cols + j
        srt = np.lexsort((order, -cand[:, 4], cell))
        first = np.ones(srt.size, dtype=bool)
        first[1:] = cell[srt][1:] != cell[srt][:-1]
        win = srt[first]
        elev[i[win], k[win], j[win]] = cand[win, 4]
    return elev


# ------------------------------------------------------------------ planar motion
def rigid_inverse_2d(points, dx, dy, dyaw):
    """``R(−dyaw)·(p − (dx, dy))`` for every row (xy; z kept), as a new array: the twin of
    :func:`baywindow.motion.planar.rigid_inverse_2d`."""
    c, s = np.cos(dyaw), np.sin(dyaw)
    out = np.array(points, dtype=np.float64, copy=True)
    x, y = out[:, 0] - dx, out[:, 1] - dy
    out[:, 0] = c * x + s * y
    out[:, 1] = -s * x + c * y
    return out


def deskew(points, beams, n_beams, dx0, dy0, dyaw0):
    """Each point carried by its beam's share ``f = 1 − b/(n_beams − 1)`` of the first beam's
    pose in the last beam's frame: ``R(f·dyaw0)·p + f·(dx0, dy0)``, as a new array: the twin
    of :func:`baywindow.motion.planar.deskew`."""
    f = 1.0 - np.asarray(beams, dtype=np.float64) / max(n_beams - 1, 1)
    c, s = np.cos(f * dyaw0), np.sin(f * dyaw0)
    out = np.array(points, dtype=np.float64, copy=True)
    x, y = out[:, 0].copy(), out[:, 1].copy()
    out[:, 0] = c * x - s * y + f * dx0
    out[:, 1] = s * x + c * y + f * dy0
    return out


def bay_clear_fan(bay, points, sensor, azimuth, tol, margin, max_gap, wide=0.0, wide_run=3):
    """Mask ``(rows, 3, cols)`` of the window cells one vertical scan shows gone
    (``bay_clear_fan``): filled cells whose point lies within ``tol`` of the scan plane,
    between two beams (neighbours in in-plane angle, at most ``max_gap`` apart) that both
    reached farther than it by more than ``margin``; and, with ``wide``, the cells within
    ``wide`` of the plane under such beams that lie in a run of at least ``wide_run``
    neighbouring filled columns (one row, one pane; elevations within ``margin`` of the next)
    holding, not at either end, one of the first kind no farther than ``margin`` from them
    along the plane."""
    fx, fy = np.cos(azimuth), np.sin(azimuth)
    d = points - sensor
    s = d[:, 0] * fx + d[:, 1] * fy
    th = np.arctan2(d[:, 2], s)
    rho = np.hypot(s, d[:, 2])
    order = np.argsort(th, kind="stable")
    ths, rhos = th[order], rho[order]
    strict = np.zeros(bay.flags.shape, dtype=bool)
    near = np.zeros(bay.flags.shape, dtype=bool)
    along = np.zeros(bay.flags.shape)
    filled_mask = (bay.flags & 3) != 0
    filled = np.nonzero(filled_mask)
    pts = bay_to_points(bay, 3)  # storage order, as np.nonzero gives the cells
    for (i, k, j), p in zip(zip(*filled, strict=True), pts, strict=True):
        q = p - sensor
        off = abs(q[0] * fy - q[1] * fx)
        if off > max(tol, wide):
            continue
        sp = q[0] * fx + q[1] * fy
        t = np.arctan2(q[2], sp)
        r = np.hypot(sp, q[2])
        m = np.searchsorted(ths, t)
        if m <= 0 or m >= len(ths) or ths[m] - ths[m - 1] > max_gap:
            continue
        passed = rhos[m - 1] > r + margin and rhos[m] > r + margin
        along[i, k, j] = sp
        if off <= tol:
            strict[i, k, j] = passed
        else:
            near[i, k, j] = passed
    out = strict.copy()
    elev = bay.elevation_layer
    rows, _, cols = bay.flags.shape
    for i in range(rows):
        for k in range(3):
            runs: list[list[int]] = []
            for j in range(cols):
                if not filled_mask[i, k, j]:
                    continue
                if runs and runs[-1][-1] == j - 1 and \
                        abs(float(elev[i, k, j]) - float(elev[i, k, j - 1])) <= margin:
                    runs[-1].append(j)
                else:
                    runs.append([j])
            for run in runs:
                if len(run) < wide_run:
                    continue
                inner = [c for c in run[1:-1] if strict[i, k, c]]
                for c in run:
                    if near[i, k, c] and any(abs(along[i, k, c] - along[i, k, c2]) <= margin
                                             for c2 in inner):
                        out[i, k, c] = True
    return out


def fan_wedge(floor, a, b, u, v, d, margin, obstacle_mm, drop_mm, x0, y0, resolution,
              hits=None):
    """Mask of the cells ``fan_wedge`` fills (floor ``WEDGE_MM``): unknown cells whose centre
    lies inside the triangle from the midpoint ``m`` of ``a`` and ``b`` to ``m + d·u`` and
    ``m + d·v``, nearer ``m`` than the nearest obstacle or drop cell, or cell with ``hits``,
    inside it less ``margin`` (and than ``d``)."""
    rows, cols = np.indices(floor.shape)
    x = (round(x0 / resolution) + cols) * resolution
    y = (round(y0 / resolution) + rows) * resolution
    m = 0.5 * (np.asarray(a, dtype=float) + np.asarray(b, dtype=float))
    poly = np.array([m, m + d * np.asarray(u, dtype=float), m + d * np.asarray(v, dtype=float)])
    e1, e2 = poly[1] - poly[0], poly[2] - poly[0]
    sign = np.sign(e1[0] * e2[1] - e1[1] * e2[0])
    inside = np.ones(floor.shape, dtype=bool)
    for k in range(3):
        p, q = poly[k], poly[(k + 1) % 3]
        cross = (q[0] - p[0]) * (y - p[1]) - (q[1] - p[1]) * (x - p[0])
        inside &= cross * sign >= 0.0
    dist = np.hypot(x - m[0], y - m[1])
    known = floor != UNKNOWN_MM
    blocked = inside & known & ((floor > obstacle_mm) | (floor <= -drop_mm))
    if hits is not None:  # the cells fan hits landed in (the low half: where, not rays)
        blocked |= inside & ((hits.astype(np.int64) & 0xFFFF) != 0)
    limit = min(d, (dist[blocked] - margin).min()) if blocked.any() else d
    return inside & ~known & (dist < limit)


# ----------------------------------------------------------------------------- fan_clear
# The kernel's documented constants, restated (not imported: a change to the kernel's value
# must show as a difference from the twin).
HIT_SLACK = (0.02, 0.02)  # metres, fraction of the range
FACE_RUN = 3  # neighbouring band hits either side whose mean range is a face's
FACE_SLACK_MIN = 0.01  # metres: the least slack of a face's mean range
WEDGE_MM = 1  # a wedge's fill: free, but no beam's evidence
FACE_DIP = 0.02  # metres: a floor hit this far under the plane on a steep rise is on a face
FACE_GAP = 0.05  # metres before such a face where its own short hits lie
DIP = 0.03  # metres: a farther floor hit this much lower than its neighbour shows a hole
DROP_EDGE = 0.01  # metres past where a drop's beam went under the floor: its marks begin
RETRACT_CELLS = 1  # the block around a hit in a fill that goes back to unknown
PASS_BELOW = 0.03  # metres
PASS_MIN_SQUARES = 3
PASS_GROUP = 32
TALL_FACE_BEAMS = 64
WATCH_DISTANCE = 0.5  # metres a ray watches the side of an obstacle it passed beside
FREE_SHIFT = 16  # the hits' high half: the squares rays crossed while the cell was free
# the sides of a cell in the watch's order: (row offset, column offset)
_SIDES4 = ((1, 0), (-1, 0), (0, 1), (0, -1))
_FINE = 0.1875  # the squares' sampling step, in steps (a 16th of a cell)


def _walk(start, stop, step, inclusive=False):
    """The distances ``start, start + step, …`` below ``stop`` (with ``inclusive``: up to it),
    each one step added to the previous one, as a loop adds them (so that rounding is equal)."""
    if not start < stop and not (inclusive and start == stop):
        return np.empty(0)
    n = int(np.ceil((stop - start) / step)) + 2
    d = np.add.accumulate(np.concatenate([[start], np.full(n, step)]))
    return d[d <= stop] if inclusive else d[d < stop]


def _cells(x, y, c0, r0, inv_r, shape):
    """``(row, col, fr, fc, inside)`` of the cells whose centres are nearest ``(x, y)``, in a
    grid whose first cell is the map's cell ``(r0, c0)`` (``x / r`` binned as the map bins it)."""
    fc = np.asarray(x) * inv_r - c0
    fr = np.asarray(y) * inv_r - r0
    col = np.floor(fc + 0.5).astype(np.int64)
    row = np.floor(fr + 0.5).astype(np.int64)
    inside = (row >= 0) & (row < shape[0]) & (col >= 0) & (col < shape[1])
    return row, col, fr, fc, inside


def _run(n, pts, ranges, in_band, half, slack):
    """The ranges of hit ``n`` and of the neighbouring band hits of its half-plane within
    ``slack`` of its range, up to FACE_RUN beams either side, stopping at the first that is
    not: ``n``'s first, then those before it (nearest first), then those after."""
    got = [ranges[n]]
    for sgn in (-1, 1):
        for m in range(n + sgn, n + sgn * (FACE_RUN + 1), sgn):
            if not (0 <= m < len(pts) and in_band[m] and half[m] == half[n]
                    and abs(ranges[m] - ranges[n]) <= slack):
                break
            got.append(ranges[m])
    return got


def hit_square(dr, dc):
    """Bit of the 4 × 4 square of a cell holding offset ``(dr, dc)`` (cells) from its centre."""
    sr = np.clip(np.trunc((np.asarray(dr) + 0.5) * 4.0), 0, 3).astype(np.int64)
    sc = np.clip(np.trunc((np.asarray(dc) + 0.5) * 4.0), 0, 3).astype(np.int64)
    return (1 << (4 * sr + sc)).astype(np.uint16)


def _squares_crossed(ox, oy, u, ds, row, col, c0, r0, inv_r, shape):
    """OR of the square bits of cell ``(row, col)`` that the points at distances ``ds`` along
    direction ``u`` from ``(ox, oy)`` fall in (those outside the cell count for nothing)."""
    r2, c2, fr, fc, _ = _cells(ox + ds * u[0], oy + ds * u[1], c0, r0, inv_r, shape)
    mine = (r2 == row) & (c2 == col)
    return int(np.bitwise_or.reduce(hit_square(fr[mine] - row, fc[mine] - col), initial=0))


def tall_face(points, n, ranges, front, mark_below, resolution):
    """Whether a neighbour of hit ``n`` in beam order (either way, at most TALL_FACE_BEAMS),
    reached without leaving its half-plane or going more than half a cell off its range, is
    ``mark_below`` high or more."""
    for way in (-1, 1):
        for k in range(n + way, n + way * (TALL_FACE_BEAMS + 1), way):
            if not 0 <= k < len(points):
                break
            same_face = front[k] == front[n] and abs(ranges[k] - ranges[n]) <= 0.5 * resolution
            if not same_face:  # (NaN ranges compare False: they end the walk)
                break
            if points[k, 2] >= mark_below:
                return True
    return False


def fan_clear(points, origin, direction, floor, stamp, hits, x0, y0, resolution,
              obstacle_threshold, ceiling_threshold, drop_below, margin, stamp_value,
              angle_increment, memory_ticks, mark_below=-np.inf):
    """Expected ``(floor, stamp, hits, reach, count)`` after ``fan_clear`` of one vertical fan
    (``points`` in ``map``, beam order) from the sensor at ``origin`` along the horizontal
    unit ``direction``, over copies of the layers.

    Written from the kernel's documented rules: (0) a band hit in a wedge's fill returns the
    fill around it to unknown; (1) every hit in the band shadows its
    half-plane from ``R − margin``, a drop hit from ``margin`` before its beam crossed the
    floor; hits mark their square (if still in their cell HIT_SLACK farther on), refresh the
    obstacle of their cell, and low ones mark their cell unless a short reading of a tall
    face; (2) in beam order, drop beams mark the cells where they ran deeper than
    ``drop_below``, and each pair of neighbouring floor hits not too far apart clears the
    farther one's ray between them, up to the shadow; (3) the runs of beams that ended in the
    band or above end the memory of the obstacles they went through at their top's height;
    the reach is the far end of the cleared intervals contiguous from the sensor."""
    floor, stamp, hits = floor.copy(), stamp.copy(), hits.copy()
    shape = floor.shape
    ox, oy, oz = (float(v) for v in origin)
    fx, fy = (float(v) for v in direction)
    sv, mem = int(stamp_value), int(memory_ticks)
    inv_r = 1.0 / resolution
    c0, r0 = float(round(x0 * inv_r)), float(round(y0 * inv_r))
    thr_mm = round(obstacle_threshold * 1000.0)
    drop_mm = round(drop_below * 1000.0)
    step = resolution / 3.0

    pts = np.asarray(points, dtype=np.float64)
    dx, dy, z = pts[:, 0] - ox, pts[:, 1] - oy, pts[:, 2]
    with np.errstate(invalid="ignore"):
        ranges = np.sqrt(dx * dx + dy * dy)
        front = dx * fx + dy * fy >= 0.0
    valid = np.isfinite(ranges) & np.isfinite(z)
    half = np.where(front, 0, 1)
    in_band = valid & (z > obstacle_threshold) & (z < ceiling_threshold)
    is_drop = valid & (z <= -drop_below)
    is_floor = valid & (z > -drop_below) & (z <= obstacle_threshold)

    # (0) a band hit in a wedge's fill: the fill in the block around it goes back to unknown,
    # every such block found on the layers as they came in
    with np.errstate(invalid="ignore"):
        found = in_band & np.isfinite(pts[:, 0]) & np.isfinite(pts[:, 1])
    fr0, fc0, _, _, ins0 = _cells(pts[found, 0], pts[found, 1], c0, r0, inv_r, shape)
    wedge_cells = floor == WEDGE_MM
    retract = np.zeros(shape, dtype=bool)
    for i, j in zip(fr0[ins0], fc0[ins0], strict=True):
        if wedge_cells[i, j]:
            retract[max(i - RETRACT_CELLS, 0):i + RETRACT_CELLS + 1,
                    max(j - RETRACT_CELLS, 0):j + RETRACT_CELLS + 1] = True
    floor[retract & wedge_cells] = UNKNOWN_MM
    hits[retract & wedge_cells] &= 0xFFFF  # their rays' squares go with the fill

    # (1) shadows; a floor hit more than FACE_DIP under the plane with a neighbouring floor hit
    # (within FACE_RUN beams, only floor hits between) higher by more than FACE_DIP and than
    # their ranges differ lies on a face falling under the floor: it shadows as a drop does
    face_below = np.zeros(len(pts), dtype=bool)
    for n in np.flatnonzero(is_floor & (z < -FACE_DIP)):
        drop_h = oz - z[n]
        if not ranges[n] > drop_h:
            continue  # steeper than 45°: the noise is the hit's height there
        slant = math.hypot(ranges[n], drop_h)
        slack_h = max(HIT_SLACK[0], HIT_SLACK[1] * slant) * drop_h / slant
        if not z[n] < -max(FACE_DIP, 1.5 * slack_h):
            continue
        for sgn in (-1, 1):
            for m in range(n + sgn, n + sgn * (FACE_RUN + 1), sgn):
                if not (0 <= m < len(pts)) or half[m] != half[n] or not is_floor[m]:
                    break
                rise = z[m] - z[n]
                if rise > FACE_DIP + slack_h and rise > abs(ranges[m] - ranges[n]):
                    face_below[n] = True
        if face_below[n] and oz > 0:
            # unless the floor under the plane is seen between where its beam crossed the
            # plane and FACE_GAP before it: a ramp down, a shallow pit
            x_c = ranges[n] * oz / (oz - z[n])
            floor_there = (is_floor & (half == half[n]) & (z < -0.5 * FACE_DIP)
                           & (ranges > x_c) & (ranges < ranges[n] - FACE_GAP))
            face_below[n] = not floor_there.any()
    if not oz > 0:
        face_below[:] = False
    sub = is_drop | face_below
    shadow = [np.inf, np.inf]
    with np.errstate(divide="ignore", invalid="ignore"):
        starts = np.where(in_band, ranges - margin,
                          np.where(sub, ranges * oz / (oz - z) - margin if oz > 0 else 0.0,
                                   np.inf))
    for hp in (0, 1):
        mine = (in_band | sub) & (half == hp)
        if mine.any():
            shadow[hp] = float(starts[mine].min())

    # (1) the band's hits: squares, refreshed obstacles, low hits marking their cell
    band = np.flatnonzero(in_band)
    row, col, fr, fc, inside = _cells(pts[band, 0], pts[band, 1], c0, r0, inv_r, shape)
    band, row, col, fr, fc = band[inside], row[inside], col[inside], fr[inside], fc[inside]
    rb = ranges[band]
    slack = np.maximum(HIT_SLACK[0], HIT_SLACK[1] * rb)
    # the face each hit read: the mean range of the run of neighbouring band hits of its
    # half-plane within its slack of its range (FACE_RUN beams either side at most), the
    # slack divided by the square root of their count
    face = rb.copy()
    count = np.ones(band.size)
    for q, n in enumerate(band):
        got = _run(n, pts, ranges, in_band, half, slack[q])
        face[q] = sum(got) / len(got)
        count[q] = len(got)
    deep = slack
    slack = np.maximum(deep / np.sqrt(count), FACE_SLACK_MIN)
    with np.errstate(divide="ignore", invalid="ignore"):
        ex = ox + dx[band] / rb * face
        ey = oy + dy[band] / rb * face
        frow, fcol, ffr, ffc, fin = _cells(ex, ey, c0, r0, inv_r, shape)
        r2, c2, _, _, _ = _cells(ex + slack * dx[band] / rb, ey + slack * dy[band] / rb,
                                 c0, r0, inv_r, shape)
        # the square pinned: one reading's slack behind the face, or where its beam leaves
        # the face's cell if that comes first
        vr, vc = dy[band] / rb * inv_r, dx[band] / rb * inv_r
        ar, ac = ffr - frow, ffc - fcol
        t = deep.copy()
        t = np.where(vr > 0, np.minimum(t, (0.5 - ar) / vr), t)
        t = np.where(vr < 0, np.minimum(t, (-0.5 - ar) / vr), t)
        t = np.where(vc > 0, np.minimum(t, (0.5 - ac) / vc), t)
        t = np.where(vc < 0, np.minimum(t, (-0.5 - ac) / vc), t)
        fr2 = frow + ar + t * vr
        fc2 = fcol + ac + t * vc
    pinned = (rb > 0.0) & fin & (r2 == frow) & (c2 == fcol)
    # a hit that mean pins pins the square of the face's position moved on by the slack, in
    # the face's cell, and that square is no longer shown empty; it is sure of its own cell
    # (for the low hits below) when that is the face's
    sure = pinned & (frow == row) & (fcol == col)
    bits = np.zeros(shape, dtype=np.int64)
    np.bitwise_or.at(bits, (frow[pinned], fcol[pinned]),
                     hit_square(fr2[pinned] - frow[pinned],
                                fc2[pinned] - fcol[pinned]).astype(np.int64))
    hits[...] = (hits.astype(np.int64) | bits) & ~(bits << FREE_SHIFT) & 0xFFFFFFFF
    before = floor[row, col].astype(np.int64)
    obstacle = (before != UNKNOWN_MM) & (before > thr_mm)
    stamp[row[obstacle], col[obstacle]] = sv
    low = np.array([z[n] < mark_below and (s or not tall_face(pts, n, ranges, front,
                                                                mark_below, resolution))
                    for n, s in zip(band, sure, strict=True)], dtype=bool)
    best = np.full(shape, np.iinfo(np.int64).min, dtype=np.int64)
    np.maximum.at(best, (row[low], col[low]), np.round(z[band[low]] * 1000.0).astype(np.int64))
    old = floor.astype(np.int64)
    marked = (best > np.iinfo(np.int64).min) & (
        (old == UNKNOWN_MM) | ((old > -drop_mm) & (old < best)))
    floor[marked] = best[marked]
    stamp[marked] = sv

    # (2) each half-plane's watch along its farthest floor hit's line, on the layers as
    # they stand now; then drops and floor rays, in beam order (a later beam sees what an
    # earlier one did)
    watch = {}
    for hp in (0, 1):
        mine = np.flatnonzero(is_floor & (half == hp))
        watch[hp] = {}
        if mine.size:
            far = mine[np.argmax(ranges[mine])]
            watch[hp] = _watch(pts, far, ranges[far], ox, oy, floor, c0, r0, inv_r, step,
                               thr_mm)
    count = 0
    intervals = []  # (d0, d1, half-plane)
    prev = None
    run = None  # [far, half-plane, d0, d1]: touching intervals, cleared as one ray
    for n in range(len(pts)):
        if is_drop[n] and oz > 0.0:
            if run is not None:
                count += _clear_ray(pts, run[0], ranges[run[0]], ox, oy, floor, stamp, hits,
                                    c0, r0, inv_r, run[2], run[3], step, thr_mm, sv, mem,
                                    watch[run[1]])
                run = None
            count += _mark_drop(pts, n, ranges[n], ox, oy, oz, floor, stamp, c0, r0, inv_r,
                                drop_below, step, sv)
        if not is_floor[n]:
            prev = None
            continue
        p, prev = prev, n
        if p is None or half[p] != half[n]:
            continue
        far = n if ranges[n] >= ranges[p] else p
        R = ranges[far]
        near = ranges[p] + ranges[n] - R
        spacing = R * R * angle_increment / oz if oz > 0.0 else 0.0
        if R - near > resolution + 2.0 * spacing:
            continue  # a gap in the floor hits: a drop no beam went into
        if pts[p if far == n else n, 2] - pts[far, 2] > DIP:
            continue  # the farther one fell: a hole between them
        d0, d1 = max(near - margin, 0.0), min(R - margin, shadow[half[n]])
        if d1 > d0:
            intervals.append((d0, d1, half[n]))
            # (touching within the kernel's RUN_TOUCH, 1 nm)
            if (run is not None and run[1] == half[n] and d0 <= run[3] + 1e-9
                    and d1 >= run[2] - 1e-9):
                run[2], run[3] = min(run[2], d0), max(run[3], d1)
                if R > ranges[run[0]]:
                    run[0] = far
            else:
                if run is not None:
                    count += _clear_ray(pts, run[0], ranges[run[0]], ox, oy, floor, stamp,
                                        hits, c0, r0, inv_r, run[2], run[3], step, thr_mm, sv,
                                        mem, watch[run[1]])
                run = [far, half[n], d0, d1]
    if run is not None:
        count += _clear_ray(pts, run[0], ranges[run[0]], ox, oy, floor, stamp, hits, c0, r0,
                            inv_r, run[2], run[3], step, thr_mm, sv, mem, watch[run[1]])

    # (3) the pass-through of the runs of beams that ended in the band or above
    high = valid & (z > obstacle_threshold)
    n = 0
    while n < len(pts):
        if not high[n]:
            n += 1
            continue
        m = n + 1
        while m < len(pts) and m - n < PASS_GROUP and half[m] == half[n] and high[m]:
            m += 1
        _pass_through(pts, range(n, m), ranges, ox, oy, oz, floor, stamp, hits, c0, r0,
                      inv_r, margin, step, thr_mm, obstacle_threshold, ceiling_threshold, sv,
                      mem)
        n = m

    reach = np.zeros(2)
    for hp in (0, 1):
        far_end = 0.0
        for d0, d1, h in sorted(intervals):
            if h != hp:
                continue
            if d0 > far_end + resolution:
                break
            far_end = max(far_end, d1)
        reach[hp] = far_end
    return floor, stamp, hits, reach, count


def _mark_drop(pts, n, R, ox, oy, oz, floor, stamp, c0, r0, inv_r, drop_below, step, sv):
    """Mark the cells from DROP_EDGE past where beam ``n`` (deeper than ``drop_below``) went
    under the floor's plane with its depth there, at least ``drop_below`` deep, unless they
    hold a floor reading above 0 mm (a wedge's fill, WEDGE_MM, is free like 0 mm) or a deeper
    drop; the changes made."""
    if not R > 0.0:
        return 0
    u = ((pts[n, 0] - ox) / R, (pts[n, 1] - oy) / R)
    slope = (pts[n, 2] - oz) / R
    ds = _walk(oz / -slope + DROP_EDGE, R, step, inclusive=True)
    row, col, _, _, inside = _cells(ox + ds * u[0], oy + ds * u[1], c0, r0, inv_r, floor.shape)
    depth = np.minimum(np.round((oz + slope * ds) * 1000.0), -round(drop_below * 1000.0))
    mm = np.maximum(depth, -32767.0).astype(np.int64)
    changes = 0
    for i, j, v in zip(row[inside], col[inside], mm[inside], strict=True):
        old = int(floor[i, j])
        if old == UNKNOWN_MM or ((old <= 0 or old == WEDGE_MM) and old > v):
            floor[i, j], stamp[i, j] = v, sv
            changes += 1
    return changes


def _watch(pts, n, R, ox, oy, floor, c0, r0, inv_r, step, thr_mm):
    """The watch along hit ``n``'s line: ``{k: (dr, dc)}`` for the samples ``(k + ½)·step``
    within WATCH_DISTANCE after the last one whose cell had, across the line, a side
    neighbour holding an obstacle (the first such of the sides in _SIDES4's order)."""
    out = {}
    if not R > 0.0:
        return out
    ux, uy = (pts[n, 0] - ox) / R, (pts[n, 1] - oy) / R
    side, left = None, 0.0
    for k in range(int(R / step) + 2):
        d = (k + 0.5) * step
        left -= step
        i, j, _, _, inside = _cells(ox + d * ux, oy + d * uy, c0, r0, inv_r, floor.shape)
        if inside:
            for dr, dc in _SIDES4:
                if abs(dc * uy - dr * ux) < abs(dc * ux + dr * uy):
                    continue  # along the line
                i2, j2 = int(i) + dr, int(j) + dc
                if (0 <= i2 < floor.shape[0] and 0 <= j2 < floor.shape[1]
                        and floor[i2, j2] != UNKNOWN_MM and floor[i2, j2] > thr_mm):
                    side, left = (dr, dc), WATCH_DISTANCE
                    break
        if left > 0.0:
            out[k] = side
    return out


def _clear_ray(pts, n, R, ox, oy, floor, stamp, hits, c0, r0, inv_r, d0, d1, step, thr_mm,
               sv, mem, watch):
    """Clear the cells along beam ``n``'s ray between ``d0`` and ``d1`` that a ray may clear:
    unknown ones and obstacles unseen for more than ``mem`` ticks, through a hit square if
    the cell has any, else through its central half — but none whose neighbour on the side
    the ``watch`` names there is unknown. Every cell it crosses free (or clears) records the
    squares of its samples and of the points a third of a step either side, within the ray's
    part and the cell. Returns the cells cleared."""
    if not (R > 0.0 and d1 > d0):
        return 0
    u = ((pts[n, 0] - ox) / R, (pts[n, 1] - oy) / R)
    ds = _walk(step * np.floor(d0 / step) + 0.5 * step, d1, step)
    row, col, fr, fc, inside = _cells(ox + ds * u[0], oy + ds * u[1], c0, r0, inv_r,
                                      floor.shape)
    cleared = set()
    pending = (None, 0)  # the cell of the last sample and the squares crossed in it so far
    for d, i, j, a, b in zip(ds[inside], row[inside], col[inside], fr[inside], fc[inside],
                             strict=True):
        side = watch.get(int(d / step))
        if side is not None:
            i2, j2 = i + side[0], j + side[1]
            if (0 <= i2 < floor.shape[0] and 0 <= j2 < floor.shape[1]
                    and floor[i2, j2] == UNKNOWN_MM):
                continue  # beside the unknown, on the side of an obstacle passed
        sq = int(hit_square(a - i, b - j))
        for e in (d - step / 3.0, d + step / 3.0):
            if d0 <= e < d1:
                i3, j3, a3, b3, _ = _cells(ox + e * u[0], oy + e * u[1], c0, r0, inv_r,
                                           floor.shape)
                if i3 == i and j3 == j:
                    sq |= int(hit_square(a3 - i, b3 - j))
        pending = ((i, j), (pending[1] if pending[0] == (i, j) else 0) | sq)
        v = int(floor[i, j])
        unknown = v == UNKNOWN_MM
        stale = v > thr_mm and (sv - int(stamp[i, j])) % 65536 > mem
        if not (unknown or v > thr_mm):
            hits[i, j] = int(hits[i, j]) | (sq << FREE_SHIFT)  # free: shown empty there
            continue
        if not stale and not unknown:
            continue
        if int(hits[i, j]) & 0xFFFF:
            e = _walk(max(d - step, d0), min(d + step, d1), step * _FINE)
            if not int(hits[i, j]) & 0xFFFF & _squares_crossed(ox, oy, u, e, i, j, c0, r0,
                                                               inv_r, floor.shape):
                continue
        elif abs(b - j) > 0.25 or abs(a - i) > 0.25:
            continue
        floor[i, j], stamp[i, j], hits[i, j] = 0, sv, pending[1] << FREE_SHIFT
        cleared.add((i, j))
    return len(cleared)


def _pass_through(pts, beams, ranges, ox, oy, oz, floor, stamp, hits, c0, r0, inv_r, margin,
                  step, thr_mm, obstacle_threshold, ceiling_threshold, sv, mem):
    """End the memory (stamp ``mem`` + 1 ticks back) of the obstacles along the farthest of
    ``beams``' line, not hit in this scan and hit over PASS_MIN_SQUARES squares or more, that
    one of the beams went through within the band, up to PASS_BELOW under their reading, in
    a square they were hit in."""
    beams = np.asarray(beams)
    far = beams[np.argmax(ranges[beams])]
    R = ranges[far]
    if not R > 0.0:
        return
    u = ((pts[far, 0] - ox) / R, (pts[far, 1] - oy) / R)
    ds = _walk(0.5 * step, R - margin, step)
    row, col, _, _, inside = _cells(ox + ds * u[0], oy + ds * u[1], c0, r0, inv_r, floor.shape)
    for d, i, j in zip(ds[inside], row[inside], col[inside], strict=True):
        v = int(floor[i, j])
        if v == UNKNOWN_MM or v <= thr_mm or stamp[i, j] == sv:
            continue
        if bin(int(hits[i, j]) & 0xFFFF).count("1") < PASS_MIN_SQUARES:
            continue
        top = v * 0.001
        crossed = 0
        for k in beams:
            Rk = ranges[k]
            if not Rk > d + margin:
                continue
            e = _walk(max(d - step, 0.0), min(d + step, Rk - margin), step * _FINE)
            ze = oz + (pts[k, 2] - oz) / Rk * e
            at_top = ((ze > obstacle_threshold) & (ze < ceiling_threshold)
                      & (ze >= top - PASS_BELOW) & (ze <= top))
            crossed |= _squares_crossed(ox, oy, u, e[at_top], i, j, c0, r0, inv_r,
                                        floor.shape)
        if int(hits[i, j]) & crossed:
            stamp[i, j] = (sv - mem - 1) % 65536
