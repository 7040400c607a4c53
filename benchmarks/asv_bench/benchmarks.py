"""asv benchmarks. JIT compilation happens in ``setup``, never inside a timed body. (asv reads
``params`` and ``param_names`` from the classes, hence RUF012 off.)

Run on the working tree (after ``pip install -e ".[bench]"``)::

    asv run --python=same --quick
"""

# ruff: noqa: RUF012
from __future__ import annotations

import math

import numpy as np

from baywindow import (
    Config,
    GlobalElevationMap,
    GlobalMapConfig,
    LocalMapConfig,
    Mapper,
    OmniMap,
    Pose2D,
    SlidingBayWindowMap,
)
from baywindow.bench import full_window
from baywindow.synthetic import sequential_cloud

RESOLUTIONS = [0.025, 0.05, 0.1, 0.2]
_CLOUDS: dict[int, np.ndarray] = {}


def cloud(n: int) -> np.ndarray:
    if n not in _CLOUDS:
        _CLOUDS[n] = sequential_cloud(n)[:n]
    return _CLOUDS[n]


class Insert:
    """Filter + assign into the bay window: one URG scan, 10⁵ and 10⁶ points."""

    params = ([682, 100_000, 1_000_000], RESOLUTIONS)
    param_names = ["points", "resolution"]

    def setup(self, n, res):
        self.pts = cloud(n)
        self.bay = SlidingBayWindowMap(LocalMapConfig(map_resolution=res))
        self.bay.insert(self.pts)  # compile

    def time_insert(self, n, res):
        self.bay.insert(self.pts)


class Scan:
    """One URG-04LX scan (682 beams) to points in base_link, de-skewed for a robot driving and
    turning during the scan: what the Mapper does with every scan before the maps see it."""

    def setup(self):
        from baywindow import LaserScan
        from baywindow.mapper import _deskew  # the Mapper's own de-skew, under its name there
        from baywindow.scan import scan_to_points

        n = 682
        rng = np.random.default_rng(0)
        self.scan = LaserScan(ranges=rng.uniform(0.5, 5.0, n), angle_min=-2.0862,
                              angle_increment=0.00613592, time_increment=1e-4,
                              stamp=1.0, scan_time=0.1)
        self.sensor = Config().sensor
        self.convert, self.deskew = scan_to_points, _deskew
        self.time_convert_and_deskew()  # compile

    def time_convert_and_deskew(self):
        pts, beams = self.convert(self.scan, self.sensor, 0.1, 0.3, return_beams=True)
        self.deskew(pts, beams, len(self.scan), 0.03, 0.01, 0.02)


class Move:
    """Motion compensation of a full window, each method."""

    params = (["transform", "shift"], RESOLUTIONS)
    param_names = ["method", "resolution"]
    number = 1  # every call starts from the full window (setup runs before each repeat)
    repeat = 10

    def setup(self, method, res):
        self.bay = full_window(LocalMapConfig(map_resolution=res, compensation=method))
        self.delta = (Pose2D(0.0, 0.0, self.bay.step_angle) if method == "shift"
                      else Pose2D(0.02, 0.01, 0.02))
        # one move first (compiling, and making the working arrays a window keeps from move to
        # move), then back to the full window: the timed move is a running robot's, not the
        # first of a new window
        layers = ("elevation_layer", "res_col", "res_row", "flags", "stamp")
        saved = [getattr(self.bay, n).copy() for n in layers]
        self.bay.move(self.delta)
        for n, a in zip(layers, saved, strict=True):
            getattr(self.bay, n)[...] = a

    def time_move(self, method, res):
        self.bay.move(self.delta)


class Integrate:
    """A 10 cm window into the 20 m × 20 m global map."""

    params = [[0.05, 0.1, 0.2]]
    param_names = ["global_resolution"]

    def setup(self, gres):
        self.local = SlidingBayWindowMap(LocalMapConfig(map_resolution=0.1))
        self.local.insert(cloud(1_000_000))
        self.g = GlobalElevationMap(GlobalMapConfig(map_resolution=gres))
        self.g.integrate(self.local, Pose2D())  # compile

    def time_integrate(self, gres):
        self.g.integrate(self.local, Pose2D(0.3, 0.2, 0.1))


class Omni:
    """The omnidirectional map: insert and whole-cell shifting."""

    params = [RESOLUTIONS]
    param_names = ["resolution"]

    def setup(self, res):
        self.omni = OmniMap(LocalMapConfig(map_resolution=res), GlobalMapConfig())
        self.pts = cloud(100_000)
        self.omni.insert(self.pts, Pose2D())
        self.k = 0

    def time_insert(self, res):
        self.omni.insert(self.pts, Pose2D(0.01, 0.0, 0.0))

    def time_shift(self, res):
        self.k += 1
        self.omni.move_to(Pose2D(0.037 * self.k, 0.0, 0.0))


class MapperPerScan:
    """The whole pipeline for one simulated scan (de-skew, move, insert, integrate)."""

    def setup(self):
        from baywindow.sim import URG04LX, Path, Simulation, closed_room

        cfg = Config.from_dict({"sensor": {"mount_z": 0.4}})
        path = Path([("forward", 2.0), ("turn", math.pi / 2)], speed=0.3)
        sim = Simulation(closed_room(), cfg, path, sensor=URG04LX())
        self.frames = list(sim.frames(6.0))
        self.mapper = Mapper(cfg, integrate_every=0.0)
        for f in self.frames[:5]:
            self.mapper.process(f.scan, f.motor_angles, f.odom_first, f.odom_last)
        self.i = 5

    def time_process(self):
        f = self.frames[self.i % len(self.frames)]
        if self.i >= len(self.frames):  # stamps must not go backwards: restart the mapper
            self.mapper = Mapper(self.mapper.config, integrate_every=0.0)
            self.i = 0
            f = self.frames[0]
        self.mapper.process(f.scan, f.motor_angles, f.odom_first, f.odom_last)
        self.i += 1


def track_nbytes_local(res):
    """Bytes of the bay window (dissertation table 4)."""
    return SlidingBayWindowMap(LocalMapConfig(map_resolution=res)).nbytes


track_nbytes_local.params = RESOLUTIONS
track_nbytes_local.param_names = ["resolution"]
track_nbytes_local.unit = "bytes"


def track_move_workspace_nbytes(res):
    """Capacity of the working arrays a bay window keeps between transform moves (not part of
    its ``nbytes``: they hold nothing of the map between moves; a move touches about 80 bytes
    of them per reading)."""
    bay = SlidingBayWindowMap(LocalMapConfig(map_resolution=res))
    bay.insert(cloud(100_000))
    bay.move(Pose2D(0.02, 0.0, 0.01))
    return bay.workspace_nbytes


track_move_workspace_nbytes.params = RESOLUTIONS
track_move_workspace_nbytes.param_names = ["resolution"]
track_move_workspace_nbytes.unit = "bytes"


def track_nbytes_global(res):
    """Bytes of the 20 m × 20 m global map (dissertation table 5)."""
    return GlobalElevationMap(GlobalMapConfig(map_resolution=res)).nbytes


track_nbytes_global.params = [0.05, 0.1, 0.2, 0.4]
track_nbytes_global.param_names = ["resolution"]
track_nbytes_global.unit = "bytes"


def track_nbytes_omni(res):
    """Bytes of the omnidirectional local map."""
    return OmniMap(LocalMapConfig(map_resolution=res), GlobalMapConfig()).nbytes


track_nbytes_omni.params = RESOLUTIONS
track_nbytes_omni.param_names = ["resolution"]
track_nbytes_omni.unit = "bytes"


def peakmem_demo_run():
    """Peak memory of the navigation experiment, simulation included."""
    from baywindow.sim.experiments import run_setting, scenario_settings

    run_setting(scenario_settings("navigation", quick=True)[0])
