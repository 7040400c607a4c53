"""Navigation scoring: what a planner would get wrong in an occupancy grid, against the truth.

Every figure is computed on the grid being scored (its cell centres ``xs`` × ``ys``), from the
scene's ground truth at the end of the run, the robot's true path, and nothing the mapper
knows, so baywindow's grid and OctoMap's projection are scored by one function:

``false_free``
    The safety figure: of the truly occupied cells a sensor on the path could have seen, the
    fraction the map marks **free**. A cell is truly occupied when an obstacle (any solid
    between ``obstacle_threshold`` and ``ceiling_threshold``) enters its square by more than
    :data:`GRAZE` — a face that only grazes a cell within the range noise may leave it either
    way. "Could have seen": the cell borders a cell of ``visible`` (below).
``false_free_alone``
    Of the same cells, the fraction the map marks free with no cell marked occupied in the
    3 × 3 block around them: a costmap that inflates the map's obstacles by at least a cell
    keeps the robot's centre off the other false-free cells, not off these (the robot's body
    may still reach into the others, by up to a cell).
``false_free_objects``
    Per kind of named object (desk, step, pole, pillar, ...): how many of its truly occupied
    cells the map marks free. A planner drives into any one of them.
``free_recall``
    Of the truly free cells within :data:`NEAR` of the path that a sensor on the path had a line
    of sight to (``visible``: horizontal rays in the obstacle band from the sensor's position,
    within its range, stopped by the first truly occupied cell), the fraction the map marks
    free. With ``planes`` (what the runs give), the rays are those of the azimuths the scan
    planes swept: from each scan's plane to the next one's (5.4° at the dissertation's sweep
    speed), from where the sensor was (:func:`swept_visibility`) — the space a vertical fan
    passed over. Without, every azimuth within ``±half_fov`` of the robot's heading at every
    sampled pose (:func:`visibility`): that counts the cells at the sweep's limits at times
    the sensor pointed elsewhere, and the side of a doorway or a corner the robot turned at,
    as seen.
``occupancy_iou``, ``false_occupied``
    As in :mod:`baywindow.sim.experiments`: over the cells the map knows, a cell whose centre
    lies on an obstacle must be occupied and one an obstacle only grazes may be either;
    false-occupied is the fraction of the known cells no obstacle touches that are occupied.
``unknown_fraction``
    Of the visible cells and their occupied border, the fraction the map leaves unknown.
``ghost_fraction``
    Of the cells a person stood or walked on that are free at the end, that the sensor had a
    line of sight to more than a second after the person last covered them, and that no
    static obstacle touches or borders (a cell beside a table's edge that the table's range
    noise fills is the table's false-occupied cell, not the person's ghost: ``false_occupied``
    counts it), the fraction the map still marks occupied.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from .scene import Scene

__all__ = ["FIGURES", "GRAZE", "NEAR", "Grid", "mid_plane", "nav_score", "planes_along",
           "planes_of", "swept_visibility", "visibility"]

#: The figures a table of navigation results shows, in order.
FIGURES = ("false_free", "false_free_alone", "free_recall", "occupancy_iou", "false_occupied",
           "unknown_fraction", "ghost_fraction")

#: An obstacle that enters a cell by less than this (metres) may leave it free or occupied.
GRAZE = 0.01
#: Free recall counts the free cells within this distance of the path, metres.
NEAR = 3.0


@dataclass(frozen=True)
class Grid:
    """The cells a map is scored on: centres ``xs`` (columns, along x) and ``ys`` (rows, along
    y), metres in ``map``, and their size."""

    xs: np.ndarray
    ys: np.ndarray
    resolution: float

    def index(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(row, col)`` of the cells holding the positions, unclipped."""
        col = np.floor((np.asarray(x) - self.xs[0]) / self.resolution + 0.5).astype(np.int64)
        row = np.floor((np.asarray(y) - self.ys[0]) / self.resolution + 0.5).astype(np.int64)
        return row, col


def _truth(scene: Scene, grid: Grid, ceiling_threshold: float, obstacle_threshold: float,
           **kw) -> np.ndarray:
    return scene.occupancy(grid.xs, grid.ys, grid.resolution, ceiling_threshold,
                           obstacle_threshold, **kw)


def visibility(blocked: np.ndarray, grid: Grid, sensors: np.ndarray, max_range: float,
               half_fov: float, *, step: float | None = None) -> np.ndarray:
    """Cells seen by horizontal rays from each sensor pose ``(x, y, yaw)`` (rows of
    ``sensors``), over azimuths ``yaw ± half_fov`` every 0.5°, out to ``max_range``: each ray
    marks the cells it crosses until (and including) the first ``blocked`` cell. Returns the
    last sensor index that saw each cell (−1: never)."""
    step = 0.25 * grid.resolution if step is None else step
    n_az = max(int(math.ceil(2.0 * half_fov / math.radians(0.5))), 1)
    rel = np.linspace(-half_fov, half_fov, n_az + 1)
    ts = np.arange(step, max_range + 1e-9, step)
    seen = np.full(blocked.shape, -1, dtype=np.int64)
    for s, (sx, sy, yaw) in enumerate(sensors):
        _mark_rays(blocked, grid, sx, sy, yaw + rel, ts, seen, s)
    return seen


def _mark_rays(blocked: np.ndarray, grid: Grid, sx: float, sy: float, az: np.ndarray,
               ts: np.ndarray, seen: np.ndarray, s: int) -> None:
    """``seen[cell] = s`` for the cells the rays from ``(sx, sy)`` at azimuths ``az`` cross
    at distances ``ts``: each up to and including its first ``blocked`` cell, stopping where it
    leaves the grid."""
    rows, cols = blocked.shape
    px = sx + np.cos(az)[:, None] * ts[None, :]
    py = sy + np.sin(az)[:, None] * ts[None, :]
    r, c = grid.index(px, py)
    inside = (r >= 0) & (r < rows) & (c >= 0) & (c < cols)
    rc = np.where(inside, r, 0)
    cc = np.where(inside, c, 0)
    hit = blocked[rc, cc] & inside
    stop = np.cumsum(hit | ~inside, axis=1)
    first = (stop == 0) | ((stop == 1) & hit)
    seen[rc[first], cc[first]] = s


def swept_visibility(blocked: np.ndarray, grid: Grid, planes: np.ndarray, max_range: float,
                     *, step: float | None = None) -> np.ndarray:
    """Cells seen by horizontal rays swept by a vertical fan: for each row ``(x, y, a0, a1,
    t)`` of ``planes`` (the sensor at ``(x, y)`` when its scan plane pointed at azimuth
    ``a0``, the next scan's plane at ``a1``, radians in ``map``), rays every 0.5° from ``a0``
    to ``a1`` (both included), out to ``max_range``, each marking the cells it crosses until
    (and including) the first ``blocked`` cell. Returns the last row index that saw each cell
    (−1: never)."""
    step = 0.25 * grid.resolution if step is None else step
    ts = np.arange(step, max_range + 1e-9, step)
    seen = np.full(blocked.shape, -1, dtype=np.int64)
    for s, (sx, sy, a0, a1, _t) in enumerate(planes):
        a1 = a0 + math.remainder(a1 - a0, 2.0 * math.pi)  # the short way round
        n_az = max(int(math.ceil(abs(a1 - a0) / math.radians(0.5))), 1)
        _mark_rays(blocked, grid, sx, sy, np.linspace(a0, a1, n_az + 1), ts, seen, s)
    return seen


def planes_of(xy: np.ndarray, azimuths: np.ndarray, times: np.ndarray,
              max_gap: float = 0.15) -> np.ndarray:
    """The ``planes`` rows of :func:`swept_visibility` for a run's scans: the sensor's true
    position ``xy`` (N, 2), its scan plane's azimuth in ``map`` and the scan's time, in scan
    order. Each scan sweeps to the next one's plane if that came within ``max_gap`` seconds,
    else it is its own plane only."""
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    az = np.asarray(azimuths, dtype=np.float64).ravel()
    t = np.asarray(times, dtype=np.float64).ravel()
    if not xy.shape[0] == az.size == t.size:
        raise ValueError(f"{xy.shape[0]} positions, {az.size} azimuths and {t.size} times: "
                         "expected one of each per scan")
    nxt = az.copy()
    if az.size > 1:
        close = np.diff(t) <= max_gap
        nxt[:-1] = np.where(close, az[1:], az[:-1])
    return np.column_stack([xy, az, nxt, t])


def mid_plane(scan, motor_angles: np.ndarray) -> tuple[float, float]:
    """A scan's plane for :func:`planes_along`: the time of its middle beam and the motor
    angle there (radians, 0 for a scan without angles)."""
    mid = motor_angles.size // 2
    return (scan.stamp + mid * scan.time_increment,
            float(motor_angles[mid]) if motor_angles.size else 0.0)


def planes_along(path, mount_xy: np.ndarray, times: np.ndarray,
                 motor_angles: np.ndarray) -> np.ndarray:
    """:func:`planes_of` for a run on ``path`` (a :class:`~baywindow.sim.Path`): the sensor at
    ``mount_xy`` in ``base_link`` on the true poses at the planes' ``times``, each plane at
    its motor angle from the heading (:func:`mid_plane` per scan)."""
    t = np.asarray(times, dtype=np.float64)
    p = path.pose(t)
    c, s = np.cos(p[:, 2]), np.sin(p[:, 2])
    xy = np.column_stack([p[:, 0] + c * mount_xy[0] - s * mount_xy[1],
                          p[:, 1] + s * mount_xy[0] + c * mount_xy[1]])
    return planes_of(xy, p[:, 2] + np.asarray(motor_angles, dtype=np.float64), t)


def _near_path(grid: Grid, path_xy: np.ndarray, distance: float) -> np.ndarray:
    X, Y = np.meshgrid(grid.xs, grid.ys)
    near = np.zeros(X.shape, dtype=bool)
    for x, y in path_xy:
        near |= (X - x) ** 2 + (Y - y) ** 2 <= distance * distance
    return near


def nav_score(occ: np.ndarray, grid: Grid, scene: Scene, *, t_end: float,
              sensor_poses: np.ndarray, sensor_times: np.ndarray, max_range: float,
              half_fov: float, ceiling_threshold: float, obstacle_threshold: float,
              named: dict[str, Sequence[tuple[float, float, float, float]]] | None = None,
              planes: np.ndarray | None = None
              ) -> dict[str, float | int | dict[str, int]]:
    """Score a tri-state occupancy grid (−1 unknown, 0 free, 100 occupied; rows along y) of a
    run whose sensor stood at ``sensor_poses`` ``(x, y, yaw)`` at ``sensor_times`` (the true
    path, sampled), and whose scan planes, if given, swept ``planes``
    (:func:`planes_of`; then ``half_fov`` is not used). See the module docstring for the
    figures."""
    if occ.shape != (grid.ys.size, grid.xs.size):
        raise ValueError(f"occupancy of shape {occ.shape} for a grid of "
                         f"{grid.ys.size} × {grid.xs.size}")
    final = scene.at(t_end)
    kw = {"ceiling_threshold": ceiling_threshold, "obstacle_threshold": obstacle_threshold}
    any_part = _truth(final, grid, **kw)
    centre = _truth(final, grid, centre_only=True, **kw)
    solid = _truth(final, grid, margin=GRAZE, **kw)
    if planes is not None:
        seen_by = swept_visibility(any_part, grid, planes, max_range)
        seen_times = planes[:, 4]
    else:
        seen_by = visibility(any_part, grid, sensor_poses, max_range, half_fov)
        seen_times = sensor_times
    near = _near_path(grid, sensor_poses[:, :2], NEAR)
    visible_free = (seen_by >= 0) & ~any_part & near
    border = ndimage.binary_dilation(visible_free, structure=np.ones((3, 3), dtype=bool))
    seeable_solid = solid & border
    free = occ == 0
    mapped = occ == 100
    known = occ >= 0
    out: dict[str, float | int | dict[str, int]] = {}
    n_solid = int(seeable_solid.sum())
    out["false_free"] = round(float((free & seeable_solid).sum() / n_solid), 5) \
        if n_solid else float("nan")
    out["false_free_cells"] = int((free & seeable_solid).sum())
    beside = ndimage.binary_dilation(mapped, structure=np.ones((3, 3), dtype=bool))
    alone = free & seeable_solid & ~beside
    out["false_free_alone"] = round(float(alone.sum() / n_solid), 5) if n_solid \
        else float("nan")
    out["free_recall"] = round(float((free & visible_free).sum() / max(1, visible_free.sum())),
                               4)
    union = ((mapped | centre) & known).sum()
    out["occupancy_iou"] = round(float(((mapped & any_part) & known).sum() / union), 4) \
        if union else float("nan")
    free_true = ~any_part & known
    out["false_occupied"] = round(float((mapped & free_true).sum() / max(1, free_true.sum())),
                                  4)
    ref = visible_free | seeable_solid
    out["unknown_fraction"] = round(float((~known & ref).sum() / max(1, ref.sum())), 4)
    # per named object: its truly occupied cells marked free
    if named:
        X, Y = np.meshgrid(grid.xs, grid.ys)
        per: dict[str, int] = {}
        h = 0.5 * grid.resolution - GRAZE
        for kind, boxes in named.items():
            cells = np.zeros(occ.shape, dtype=bool)
            for x0, y0, x1, y1 in boxes:
                cells |= (X + h > x0) & (X - h < x1) & (Y + h > y0) & (Y - h < y1)
            per[kind] = int((cells & solid & free).sum())
        out["false_free_objects"] = per
    # ghosts: cells people covered, free at the end, looked at again after they left
    last_cover = np.full(occ.shape, -np.inf)
    for m in scene.movers:
        for t in np.arange(0.0, min(m.leaves_at, t_end) + 1e-9, 0.2):
            alone = Scene(*m.placed(t), name=m.name)
            cover = _truth(alone, grid, **kw)
            last_cover[cover] = t
    static = _truth(scene.static(), grid, **kw)
    beside_static = ndimage.binary_dilation(static, structure=np.ones((3, 3), dtype=bool))
    candidates = np.isfinite(last_cover) & ~any_part & ~beside_static
    if candidates.any():
        # the last time each cell was seen, from the visibility of the final (static) truth
        seen_time = np.where(seen_by >= 0, seen_times[np.maximum(seen_by, 0)], -np.inf)
        looked_again = candidates & (seen_time > last_cover + 1.0)
        n = int(looked_again.sum())
        out["ghost_fraction"] = round(float((mapped & looked_again).sum() / n), 4) if n \
            else float("nan")
        out["ghost_cells_looked_at"] = n
        out["ghost_cells_beside_static"] = int((np.isfinite(last_cover) & ~any_part
                                                & beside_static).sum())
    return out
