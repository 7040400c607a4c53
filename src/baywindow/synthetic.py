"""A small synthetic scene for examples and tests: a closed room of axis-aligned boxes.

This is a stand-in until :mod:`baywindow.sim` (the simulator with its numba ray caster, sweep
patterns and ground truth) exists: a plain numpy ray caster against boxes, and a URG-04LX-like
sensor swept back and forth across the bay window. The scans it makes go through the real
:func:`baywindow.scan_to_points`, so the example exercises the library's own conversion.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np

from .config import Config
from .geometry import bay_window_panes
from .scan import LaserScan, scan_to_points

__all__ = ["Box", "Room", "closed_room", "default_room", "sequential_cloud", "sweep_scans",
           "synthetic_cloud"]

#: URG-04LX geometry (from its PP reply: ARES 1024, AMIN 44, AMAX 725, AFRT 384).
URG_STEP = 2.0 * math.pi / 1024.0
URG_ANGLE_MIN = (44 - 384) * URG_STEP
URG_BEAMS = 725 - 44 + 1
URG_SCAN_TIME = 0.1


@dataclass(frozen=True)
class Box:
    """An axis-aligned box ``[lo, hi]`` in ``base_link`` coordinates, metres."""

    lo: tuple[float, float, float]
    hi: tuple[float, float, float]


@dataclass(frozen=True)
class Room:
    """A closed room (its inside is the ``walls`` box) holding solid boxes."""

    walls: Box
    obstacles: tuple[Box, ...] = field(default_factory=tuple)

    def cast(self, origin: np.ndarray, dirs: np.ndarray, max_range: float) -> np.ndarray:
        """Distance along each unit direction ``dirs (N, 3)`` from ``origin`` to the first
        surface; ``inf`` where nothing is hit within ``max_range``."""
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / dirs
            lo = (np.asarray(self.walls.lo) - origin) * inv
            hi = (np.asarray(self.walls.hi) - origin) * inv
            best = np.min(np.maximum(lo, hi), axis=1)  # exit of the room box
            for box in self.obstacles:
                t0 = (np.asarray(box.lo) - origin) * inv
                t1 = (np.asarray(box.hi) - origin) * inv
                t_near = np.max(np.minimum(t0, t1), axis=1)
                t_far = np.min(np.maximum(t0, t1), axis=1)
                hit = (t_near <= t_far) & (t_near > 0.0)
                best = np.where(hit & (t_near < best), t_near, best)
        best[~np.isfinite(best) | (best > max_range)] = np.inf
        return best


def default_room(base_height: float = 0.0) -> Room:
    """An 8 m × 8 m room, 2.6 m high, with a crate, a pillar and a low step in front.

    ``base_height`` is the height of ``base_link`` above the floor.
    """
    z0 = -base_height
    return Room(
        walls=Box((-3.0, -4.0, z0), (5.0, 4.0, z0 + 2.6)),
        obstacles=(
            Box((3.0, 0.3, z0), (3.6, 0.9, z0 + 0.8)),     # crate
            Box((2.4, -1.8, z0), (2.7, -1.5, z0 + 2.6)),   # pillar
            Box((1.8, -0.4, z0), (2.2, 0.2, z0 + 0.25)),   # low step
        ),
    )


def closed_room(base_height: float = 0.0, half_size: float = 3.8) -> Room:
    """A square room centred on the robot, walls ``half_size`` metres away (just inside the
    default bay window's 4 m), 2.6 m high, with a crate, a pillar and a cabinet: the
    dissertation's first scene (figure 29a), sized so that its walls stand in front of the
    panes and stay in the window while the robot turns."""
    z0 = -base_height
    h = half_size
    return Room(
        walls=Box((-h, -h, z0), (h, h, z0 + 2.6)),
        obstacles=(
            Box((2.6, 0.4, z0), (3.2, 1.0, z0 + 0.8)),      # crate
            Box((2.2, -1.8, z0), (2.5, -1.5, z0 + 2.6)),    # pillar
            Box((0.8, 2.9, z0), (1.6, 3.8, z0 + 1.9)),      # cabinet against the left wall
        ),
    )


def sweep_scans(config: Config, room: Room, *, sweeps: int = 1, noise: float = 0.0,
                seed: int = 0) -> Iterator[tuple[LaserScan, float, float]]:
    """Scans of a vertically mounted URG-04LX swept across the bay window's sector.

    The motor turns at the dissertation's 6.67 s per output turn between the azimuths of the
    window's outer edges (the V_WINDOW limits). Yields ``(scan, motor_start, motor_end)``,
    motor angles in radians at the scan's first and last beam.
    """
    panes = bay_window_panes(config.local_map)
    lim = max(abs(panes[0].azimuth_lo), abs(panes[2].azimuth_hi))
    speed = 2.0 * math.pi / 6.67
    per_scan = speed * URG_SCAN_TIME
    rng = np.random.default_rng(seed)
    s = config.sensor
    mount = np.array([s.mount_x, s.mount_y, s.mount_z])
    beta = URG_ANGLE_MIN + URG_STEP * np.arange(URG_BEAMS)
    theta, direction, t = -lim, 1.0, 0.0
    n_scans = int(math.ceil(2.0 * lim / per_scan)) * sweeps
    for _ in range(n_scans):
        start = theta
        end = float(np.clip(theta + direction * per_scan, -lim, lim))
        motor = np.linspace(start, end, URG_BEAMS)
        cb = np.cos(beta)
        dirs = np.column_stack([cb * np.cos(motor), cb * np.sin(motor), -np.sin(beta)])
        ranges = room.cast(mount, dirs, 5.6)
        if noise > 0.0:
            ranges = ranges * (1.0 + noise * rng.standard_normal(URG_BEAMS))
        scan = LaserScan(ranges=ranges, angle_min=URG_ANGLE_MIN, angle_increment=URG_STEP,
                         time_increment=URG_SCAN_TIME / 1024.0, range_min=0.02, range_max=5.6,
                         stamp=t, scan_time=URG_SCAN_TIME)
        yield scan, start, end
        theta = end
        if abs(theta) >= lim:
            direction = -direction
        t += URG_SCAN_TIME


def synthetic_cloud(config: Config | None = None, *, sweeps: int = 1, noise: float = 0.0,
                    seed: int = 0) -> np.ndarray:
    """All points of :func:`sweep_scans` in ``base_link``, in scan order, ``(N, 3)``."""
    config = config or Config()
    room = default_room(config.global_map.base_height)
    clouds = [scan_to_points(scan, config.sensor, a, b)
              for scan, a, b in sweep_scans(config, room, sweeps=sweeps, noise=noise, seed=seed)]
    return np.concatenate(clouds)


def sequential_cloud(n_points: int, config: Config | None = None, *, noise: float = 0.01,
                     seed: int = 0, room: Room | None = None) -> np.ndarray:
    """About ``n_points`` points of the default room in scan order, as a fast sensor makes them.

    Whole 682-beam scans of a vertically mounted sensor whose azimuth steps evenly across the
    bay window's sector (back and forth), cast all at once; misses are dropped and the cloud cut
    at ``n_points``. For benchmarks: a realistic sequential cloud of any size, quickly.
    """
    config = config or Config()
    room = room or default_room(config.global_map.base_height)
    panes = bay_window_panes(config.local_map)
    lim = max(abs(panes[0].azimuth_lo), abs(panes[2].azimuth_hi))
    n_scans = max(1, int(math.ceil(1.15 * n_points / URG_BEAMS)))  # margin for misses
    phase = np.linspace(0.0, 2.0, n_scans, endpoint=False) if n_scans > 1 else np.zeros(1)
    motor = lim * (1.0 - 2.0 * np.abs(1.0 - phase))  # a triangle wave over the sector
    beta = URG_ANGLE_MIN + URG_STEP * np.arange(URG_BEAMS)
    th = np.repeat(motor, URG_BEAMS)
    b = np.tile(beta, n_scans)
    cb = np.cos(b)
    dirs = np.column_stack([cb * np.cos(th), cb * np.sin(th), -np.sin(b)])
    s = config.sensor
    mount = np.array([s.mount_x, s.mount_y, s.mount_z])
    rho = room.cast(mount, dirs, 5.6)
    if noise > 0.0:
        rho = rho * (1.0 + noise * np.random.default_rng(seed).standard_normal(rho.shape))
    ok = np.isfinite(rho)
    pts = mount + dirs[ok] * rho[ok, None]
    return np.ascontiguousarray(pts[:n_points])
