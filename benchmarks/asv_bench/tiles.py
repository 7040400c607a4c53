"""asv benchmarks of the unbounded (tiled) global map (issue 13): integrating a window into the
tiles against the same kernel on one fixed dense grid, and the per-scan cost on a small and on
a big map. Compilation happens in ``setup``.

    asv run --python=same --quick --bench tiles
"""

# ruff: noqa: RUF012
from __future__ import annotations

import numpy as np

from baywindow import GlobalElevationMap, GlobalMapConfig, LocalMapConfig, Mapper, Pose2D
from baywindow import SlidingBayWindowMap as Bay
from baywindow.grids import _kernels as K
from baywindow.synthetic import sequential_cloud


def _window() -> Bay:
    bay = Bay(LocalMapConfig(map_resolution=0.1))
    bay.insert(sequential_cloud(1_000_000))
    return bay


class IntegrateTiledVsFixed:
    """One 10 cm window (10⁶ points inserted) folded into the global map: ``tiled`` is
    :meth:`GlobalElevationMap.integrate` (gather the box from the tiles, assign, scatter);
    ``fixed`` is the same work on one dense 20 m × 20 m grid — the window's points, moved into
    ``map``, through the same assignment kernel — as the fixed map did it."""

    params = [["tiled", "fixed"], [0.05, 0.1, 0.2]]
    param_names = ["map", "global_resolution"]

    def setup(self, kind, gres):
        self.local = _window()
        self.pose = Pose2D(0.3, 0.2, 0.1)
        cfg = GlobalMapConfig(map_resolution=gres, clearing="rays")
        self.cfg = cfg
        self.g = GlobalElevationMap(cfg)
        self.g.integrate(self.local, self.pose)  # compile, and tiles in place
        n = round(20.0 / gres) + 1
        self.floor = np.full((n, n), K.UNKNOWN_MM, dtype=np.int16)
        self.ceiling = self.floor.copy()
        self.stamp = np.zeros((n, n), dtype=np.uint16)
        self.x0 = -0.5 * (n - 1) * gres
        self._fixed()

    def _fixed(self):
        c = self.cfg
        pts = self.pose.transform_points(self.local.to_points(include_derived=True))
        pts[:, 2] += c.base_height
        K.global_assign(pts, pts.shape[0], self.floor, self.ceiling, self.stamp, self.x0,
                        self.x0, c.map_resolution, c.ceiling_threshold, c.ceiling_height, False,
                        np.uint16(1), c.obstacle_threshold, c.drop_threshold)

    def time_integrate(self, kind, gres):
        if kind == "tiled":
            self.g.integrate(self.local, self.pose, stamp=0.1)
        else:
            self._fixed()


class PerScanOnABigMap:
    """:meth:`Mapper.process` of the office robot's scans on a fresh map and on one already
    holding 2 000 tiles (a 180 m × 110 m area at 10 cm): the cost must not grow with the map."""

    params = [["fresh", "2000 tiles"]]
    param_names = ["map"]

    def setup(self, which):
        from baywindow.sim import URG04LX, Simulation
        from baywindow.sim.experiments import office_robot_config
        from baywindow.sim.office import office

        cfg = office_robot_config()
        world = office(0)
        sim = Simulation(world.scene, cfg, world.path, sensor=URG04LX(noise=0.01))
        self.frames = list(sim.frames(8.0))
        self.cfg = cfg
        self.which = which
        self._fresh()

    def _fresh(self):
        self.mapper = Mapper(self.cfg)
        if self.which != "fresh":
            g = self.mapper.global_map
            side = 45  # tiles a side: 45 × 45 ≈ 2 000
            xs = (np.arange(side * 32) - 200) * g.resolution + 30.0
            for row in range(side):
                y = (row * 32 - 600) * g.resolution
                pts = np.column_stack([xs, np.full(xs.size, y), np.full(xs.size, 0.5)])
                g.assign_points(pts)
        for f in self.frames[:5]:
            self.mapper.process(f.scan, f.motor_angles, f.odom_first, f.odom_last)
        self.i = 5

    def time_process(self, which):
        if self.i >= len(self.frames):
            self._fresh()
        f = self.frames[self.i]
        self.mapper.process(f.scan, f.motor_angles, f.odom_first, f.odom_last)
        self.i += 1


def track_long_drive_memory_ratio():
    """Bytes the map holds over the bytes of its tiles' layers after the long drive's first
    120 s (the issue's bound: 1.25 plus a fixed overhead)."""
    from baywindow.sim.longdrive import run_long_drive

    r = run_long_drive(duration=120.0, score=False)
    return r["memory_ratio"]


track_long_drive_memory_ratio.unit = "ratio"
track_long_drive_memory_ratio.timeout = 600
