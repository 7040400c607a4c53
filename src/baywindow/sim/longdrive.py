"""The long drive (issue 13): the building of :mod:`.large_building` mapped at the URG-04LX's
real rate by the real :class:`~baywindow.Mapper`, with the per-scan time at the start and at
the end, the memory against the area seen, and the navigation figures."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from ..config import Config
from ..mapper import Mapper
from .simulator import URG04LX, Simulation

__all__ = ["run_long_drive"]


def run_long_drive(config: Config | None = None, seed: int = 0, *, duration: float | None = None,
                   score: bool = True, progress: Callable[[int, int], None] | None = None
                   ) -> dict[str, Any]:
    """Drive the building of ``seed`` (:func:`~baywindow.sim.large_building.long_drive`) and report.

    Parameters
    ----------
    config : Config, optional
        Default: the office robot's (sensor 35 cm up, 10 cm maps, integration every scan).
    seed : int
        The building's sub-cell offset and the range noise.
    duration : float, optional
        Seconds to simulate (default the whole drive, about 550 s: 5 500 scans).
    score : bool
        Compute the navigation figures (:func:`~baywindow.sim.navscore.nav_score`) on the known
        extent, against what the scan planes swept (as the office is scored: every scan's
        plane, from the true path); a sensor pose every tenth scan marks the path.
    progress : callable, optional
        Called as ``progress(done, total)`` after each scan.

    Returns
    -------
    dict
        ``scans``, ``metres`` (driven), ``process_us_first_tenth`` / ``_last_tenth`` (median
        of :meth:`Mapper.process`, µs) and their ``ratio``; ``tiles``, ``tile_nbytes`` (the
        layers of the tiles: tiles × 32² × 8 B), ``held_nbytes`` (the arrays with spare
        capacity, plus the tile index), ``known_cells`` and ``area_seen_m2``; ``memory_ratio``
        = held / tile bytes; the navigation figures when ``score``.
    """
    from .experiments import office_robot_config, sweep_limits
    from .large_building import long_drive
    from .navscore import mid_plane

    cfg = office_robot_config() if config is None else config
    world = long_drive(seed)
    sim = Simulation(world.scene, cfg, world.path, sensor=URG04LX(noise=0.01), seed=seed)
    mapper = Mapper(cfg)
    dur = world.path.duration + 1.0 if duration is None else duration
    total = int(math.floor(dur / URG04LX().scan_time + 1e-9))
    mount = np.array([cfg.sensor.mount_x, cfg.sensor.mount_y, 0.0])
    times: list[float] = []
    poses, stamps = [], []
    planes = []
    last = None
    for k, f in enumerate(sim.frames(dur)):
        t0 = time.perf_counter()
        mapper.process(f.scan, f.motor_angles, f.odom_first, f.odom_last)
        times.append(time.perf_counter() - t0)
        planes.append(mid_plane(f.scan, f.motor_angles))  # the scoring's reference
        if k % 10 == 9:
            sx, sy = f.true_last.transform_points(mount[None, :])[0, :2]
            poses.append((sx, sy, f.true_last.yaw))
            stamps.append(f.scan.stamp + 0.1)
        last = f
        if progress is not None:
            progress(k + 1, total)
    mapper.integrate()
    g = mapper.global_map
    t = np.array(times) * 1e6
    tenth = max(len(t) // 10, 1)
    start = world.path.pose(np.array([0.0]))[0]
    end = last.true_last if last is not None else None
    pts = world.path.pose(np.arange(0.0, dur, 0.5))
    metres = float(np.hypot(*np.diff(pts[:, :2], axis=0).T).sum())
    known = int(np.count_nonzero((g.layer("floor_mm") != -32768)
                                 | (g.layer("ceiling_mm") != -32768)))
    held = g.held_nbytes
    out: dict[str, Any] = {
        "seed": seed, "scans": len(t), "metres": round(metres, 1),
        "farthest_m": round(float(np.hypot(pts[:, 0] - start[0], pts[:, 1] - start[1]).max()), 1),
        "end": None if end is None else (round(end.x, 2), round(end.y, 2)),
        "process_us_first_tenth": round(float(np.median(t[:tenth])), 1),
        "process_us_last_tenth": round(float(np.median(t[-tenth:])), 1),
        "tiles": g.tiles, "tile_nbytes": g.nbytes, "held_nbytes": held,
        "known_cells": known,
        "area_seen_m2": round(known * g.resolution ** 2, 1),
        "extent_m": (round(g.extent.cols * g.resolution, 1),
                     round(g.extent.rows * g.resolution, 1)),
    }
    out["ratio"] = round(out["process_us_last_tenth"] / out["process_us_first_tenth"], 3)
    out["memory_ratio"] = round(held / max(g.nbytes, 1), 3)
    if score:
        from .navscore import Grid, nav_score, planes_along

        box = g.extent
        grid = Grid(box.x0 + np.arange(box.cols) * box.resolution,
                    box.y0 + np.arange(box.rows) * box.resolution, box.resolution)
        lo, hi = sweep_limits(cfg)
        gc = cfg.global_map
        pt, paz = np.array(planes).reshape(-1, 2).T
        out.update(nav_score(g.occupancy(box), grid, world.scene, t_end=dur,
                             sensor_poses=np.array(poses), sensor_times=np.array(stamps),
                             max_range=URG04LX().range_max, half_fov=max(abs(lo), abs(hi)),
                             ceiling_threshold=gc.ceiling_threshold,
                             obstacle_threshold=gc.obstacle_threshold, named=world.named,
                             planes=planes_along(world.path, mount, pt, paz)))
    return out
