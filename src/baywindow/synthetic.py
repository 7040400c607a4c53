"""Synthetic point clouds for examples, benchmarks and tests: rooms of the simulator's
:class:`~baywindow.sim.Scene` (its numba ray caster), seen by a vertically mounted URG-04LX
whose azimuth steps evenly across the bay window's sector.
"""

from __future__ import annotations

import math

import numpy as np

from .config import Config
from .geometry import bay_window_panes
from .sim.scene import Scene, _walls
from .sim.simulator import URG04LX

__all__ = ["compact_room", "default_room", "sequential_cloud"]

_URG = URG04LX()


def default_room() -> Scene:
    """An 8 m × 8 m room, 2.6 m high, with a crate, a pillar and a low step in front
    (``map`` coordinates, floor at z = 0; the robot at the origin facing +x)."""
    return Scene(np.array([
        *_walls(-3.0, -4.0, 5.0, 4.0, 2.6),
        (3.0, 0.3, 0.0, 3.6, 0.9, 0.8),      # crate
        (2.4, -1.8, 0.0, 2.7, -1.5, 2.6),    # pillar
        (1.8, -0.4, 0.0, 2.2, 0.2, 0.25),    # low step
    ]), ceiling=2.6, name="default room")


def compact_room(half_size: float = 3.8) -> Scene:
    """A square room centred on the robot, walls ``half_size`` metres away (just inside the
    default bay window's 4 m), 2.6 m high, with a crate, a pillar and a cabinet: sized so that
    its walls stand in front of the panes and stay in the window while the robot turns."""
    h = half_size
    return Scene(np.array([
        *_walls(-h, -h, h, h, 2.6),
        (2.6, 0.4, 0.0, 3.2, 1.0, 0.8),      # crate
        (2.2, -1.8, 0.0, 2.5, -1.5, 2.6),    # pillar
        (0.8, 2.9, 0.0, 1.6, h, 1.9),        # cabinet against the left wall
    ]), ceiling=2.6, name="compact room")


def sequential_cloud(n_points: int, config: Config | None = None, *, noise: float = 0.01,
                     seed: int = 0, room: Scene | None = None) -> np.ndarray:
    """About ``n_points`` points of a room in scan order, in ``base_link``, as a fast sensor
    makes them.

    Whole 682-beam scans of a vertically mounted sensor whose azimuth steps evenly across the
    bay window's sector (back and forth), cast all at once; misses are dropped and the cloud cut
    at ``n_points`` (more scans are cast when too many miss). For benchmarks: a realistic
    sequential cloud of any size, quickly.
    """
    config = config or Config()
    room = room or default_room()
    panes = bay_window_panes(config.local_map)
    lim = max(abs(panes[0].azimuth_lo), abs(panes[2].azimuth_hi))
    beta = _URG.angle_min + _URG.angle_increment * np.arange(_URG.beams)
    s = config.sensor
    mount = np.array([s.mount_x, s.mount_y, s.mount_z])
    origin = mount.copy()
    origin[2] += config.global_map.base_height  # the scene's floor is at z = 0
    rng = np.random.default_rng(seed)
    n_scans = max(1, int(math.ceil(1.15 * n_points / _URG.beams)))  # margin for misses
    while True:
        phase = np.linspace(0.0, 2.0, n_scans, endpoint=False) if n_scans > 1 else np.zeros(1)
        motor = lim * (1.0 - 2.0 * np.abs(1.0 - phase))  # a triangle wave over the sector
        th = np.repeat(motor, _URG.beams)
        b = np.tile(beta, n_scans)
        cb = np.cos(b)
        dirs = np.column_stack([cb * np.cos(th), cb * np.sin(th), -np.sin(b)])
        rho = room.cast(origin, dirs, _URG.range_max)
        ok = np.isfinite(rho)
        if ok.sum() >= n_points or ok.sum() == 0:
            break
        n_scans = int(math.ceil(n_scans * 1.05 * n_points / ok.sum()))  # more scans, denser
    if noise > 0.0:
        rho = rho * (1.0 + noise * rng.standard_normal(rho.shape))
    pts = mount + dirs[ok] * rho[ok, None]
    return np.ascontiguousarray(pts[:n_points])
