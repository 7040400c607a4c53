"""The dissertation's experiments (chapter 5), repeatable and scored against ground truth.

Each *scenario* has one or more *settings*; running a setting drives the simulated robot through
its scene, maps with the real :class:`~baywindow.Mapper`, and scores the result:

``surface_rms_res``
    RMS distance of the local map's readings to the true surfaces, in local resolutions.
``coverage``
    Fraction of the window's cells that face a surface (that a perfect, noise-free sensor
    would fill from the final pose) and hold data.
``occupancy_iou``, ``false_occupied``
    The global floor occupancy against the true occupancy, over the cells the map has
    observed. A cell whose centre lies on an obstacle must be occupied; a cell an obstacle only
    grazes (part of its square, not its centre) may be either — a reading on the rim lands in
    it or not. So: IoU = |mapped ∩ may| / |mapped ∪ must|, and false_occupied is the fraction of
    the cells no obstacle touches that the map marks occupied.
``rotation_iou``
    (rotation) Occupied cells of the global map before against after the turn, over the cells
    known in both.
``under_table_occupied``, ``under_table_free``
    (ceiling) Of the floor cells under the tabletop (clear of its legs): the fraction of the
    observed ones that are occupied, and the fraction of all that are free (navigable).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..config import Config
from ..geometry import Pose2D
from ..grids import GlobalElevationMap, OmniMap, SlidingBayWindowMap
from ..grids.tiles import CellBox
from ..mapper import Mapper
from ..motion.sweep import ProfileMotion, sweep_limits
from .office import office
from .scene import Scene, closed_room, open_place
from .simulator import URG04LX, Path, Simulation

__all__ = ["SCENARIOS", "Result", "Setting", "run_setting", "scenario_settings"]

#: The sensor sits 40 cm above base_link (itself on the floor), as on the dissertation's Roomba.
MOUNT_Z = 0.4


def _config(**sections: dict[str, Any]) -> Config:
    base = Config().to_dict()
    base["sensor"]["mount_z"] = MOUNT_Z
    for name, values in sections.items():
        base[name].update(values)
    return Config.from_dict(base)


def _one_column_turn_time(config: Config) -> float:
    """Seconds per motor turn that move the scan plane by 90 % of the narrowest column of the
    window per scan, so that one sweep reads every column."""
    step = 0.9 * float(np.min(SlidingBayWindowMap(config.local_map).phi))
    return 2.0 * math.pi / (step / URG04LX().scan_time)


@dataclass
class Setting:
    """One run of a scenario."""

    scenario: str
    name: str
    config: Config
    scene: Scene
    path: Path = field(default_factory=Path)
    duration: float | None = None
    noise: float = 0.01
    turn_at: float | None = None   # rotation: when the turn starts (map before it)
    odometry_noise: tuple[float, float] = (0.0, 0.0)  # (per metre, per radian), 1σ
    targets: dict[str, tuple[str, float]] = field(default_factory=dict)


@dataclass
class Result:
    """What a run produced: the metrics, the mapper and the truth to draw beside it."""

    setting: Setting
    metrics: dict[str, Any]
    mapper: Mapper
    true_pose: Pose2D
    truth_occupancy: np.ndarray
    ideal: SlidingBayWindowMap | OmniMap | None
    seconds: float
    sim_seconds: float

    def record(self) -> dict[str, Any]:
        """The metrics.json object of this run."""
        s = self.setting
        targets = {k: {"op": op, "value": v, "met": _meets(self.metrics.get(k), op, v)}
                   for k, (op, v) in s.targets.items()}
        return {"scenario": s.scenario, "setting": s.name, **self.metrics,
                "simulated_seconds": round(self.sim_seconds, 3),
                "wall_seconds": round(self.seconds, 3), "targets": targets}


def _meets(value: Any, op: str, target: float) -> bool | None:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return None
    return bool(value <= target) if op == "<=" else bool(value >= target)


def scenario_settings(scenario: str, *, quick: bool = False) -> list[Setting]:
    """The settings of a scenario (``quick``: shorter runs, for the tests)."""
    room, place = closed_room(), open_place()
    if scenario == "reconstruction":
        out = []
        for res in (0.05, 0.1, 0.2):
            if quick and res == 0.05:
                continue
            cfg = _config(local_map={"map_resolution": res})
            cfg = _config(local_map={"map_resolution": res},
                          motor={"turn_time": _one_column_turn_time(cfg)})
            targets = ({"surface_rms_res": ("<=", 0.35), "coverage": (">=", 0.95)}
                       if res == 0.1 else {})
            out.append(Setting("reconstruction", f"{res * 100:g} cm", cfg, room,
                               duration=_sweep_time(cfg), targets=targets))
        if not quick:
            cfg = _config()
            out.append(Setting("reconstruction", "10 cm, 6.67 s per turn", cfg, room,
                               duration=_sweep_time(cfg)))
        return out
    if scenario == "ceiling":
        out = []
        for thr in (0.6, 1.0):
            cfg = _config(global_map={"ceiling_threshold": thr})
            cfg = _config(global_map={"ceiling_threshold": thr},
                          motor={"turn_time": _one_column_turn_time(cfg)})
            # "the floor under the tabletop is free at 0.6 m and occupied at 1.0 m"
            targets = ({"under_table_free": (">=", 0.5), "under_table_occupied": ("<=", 0.0)}
                       if thr < 0.9 else {"under_table_occupied": (">=", 0.5)})
            out.append(Setting("ceiling", f"ceiling_threshold {thr:g} m", cfg, place,
                               duration=_sweep_time(cfg), targets=targets))
        return out
    if scenario == "rotation":
        out = []
        for name, comp, ec in (("transform + correction", "transform", True),
                               ("transform, no correction", "transform", False),
                               ("shift", "shift", True)):
            cfg = _config(local_map={"compensation": comp, "error_compensation": ec,
                                     "gap_repair": ec})
            wait = _sweep_time(cfg)
            path = Path([("turn", math.pi / 2)], wait=wait, turn_rate=0.5)
            targets = {"rotation_iou": (">=", 0.97)} if name.startswith("transform +") else {}
            out.append(Setting("rotation", name, cfg, room, path=path,
                               duration=path.duration + (1.0 if quick else wait),
                               turn_at=wait, targets=targets))
        return out
    if scenario == "navigation":
        cfg = _config()
        wait = _sweep_time(cfg)
        path = Path([("forward", 1.0), ("turn", math.pi / 2)], wait=wait, speed=0.2,
                    turn_rate=0.5)
        return [Setting("navigation", "1 m forward, 90° left", cfg, room, path=path,
                        duration=path.duration + (1.0 if quick else wait),
                        targets={"occupancy_iou": (">=", 0.90),
                                 "false_occupied": ("<=", 0.02)})]
    if scenario == "hwindow":
        cfg = _config(motor={"mode": "H_WINDOW"}, sensor={"mounting": "horizontal"})
        cfg = _config(motor={"mode": "H_WINDOW", "turn_time": 40.0},
                      sensor={"mounting": "horizontal"})
        return [Setting("hwindow", "sensor horizontal, tilting", cfg, room,
                        duration=_sweep_time(cfg))]
    if scenario == "omni":
        # the omni local grids as large as the sensor's reach
        cfg = _config(motor={"mode": "OMNI"}, local_map={"width": 8.0, "length": 8.0})
        dur = 8.0 if quick else _sweep_time(cfg)
        return [Setting("omni", "omnidirectional, 360°", cfg, room, duration=dur)]
    if scenario == "office":
        out = []
        for res in (0.1, 0.2):
            for drift in (False, True):
                if quick and (drift or res == 0.2):
                    continue
                cfg = office_robot_config(global_map={"map_resolution": res})
                targets = {} if drift else dict(OFFICE_TARGETS)
                name = f"{res * 100:g} cm" + (", odometry drift" if drift else "")
                out.append(Setting("office", name, cfg, office(0).scene,
                                   duration=OFFICE_QUICK if quick else None,
                                   odometry_noise=OFFICE_DRIFT if drift else (0.0, 0.0),
                                   targets=targets))
        return out
    raise ValueError(f"scenario = {scenario!r}: expected one of {', '.join(SCENARIOS)}")


#: The office runs' targets (perfect odometry): what a navigation stack needs to trust the map.
OFFICE_TARGETS = {"false_free": ("<=", 0.005), "free_recall": (">=", 0.90),
                  "occupancy_iou": (">=", 0.80), "false_occupied": ("<=", 0.02),
                  "ghost_fraction": ("<=", 0.01)}
#: Seconds of the office's short run (the tests'): past the desks, the step, the pole and the
#: first person.
OFFICE_QUICK = 20.0
#: Odometry drift of the office's drift runs: 1 % per metre, 1° per radian (1σ).
OFFICE_DRIFT = (0.01, math.radians(1.0))


def office_robot_config(**sections: dict[str, Any]) -> Config:
    """A realistic robot: base_link 10 cm above the floor (the wheel axles), the URG 35 cm above
    base_link (45 cm above the floor), sweeping the dissertation's V_WINDOW at its 6.67 s per
    turn; 10 cm local map, the global map at 10 cm, integrated after every scan (a driving
    robot); ``sections`` override any key. This is ``examples/config/office_robot.yaml``."""
    base = Config().to_dict()
    base["sensor"]["mount_z"] = 0.35
    base["global_map"]["base_height"] = 0.10
    base["global_map"]["map_resolution"] = 0.1
    base["global_map"]["integrate_every"] = 0.0
    # the window forgets what the scans show gone and re-asserts what it holds every scan, so
    # an obstacle's cell needs no long memory (5 s kept ghosts: docs/experiments.md)
    base["global_map"]["obstacle_memory"] = 1.0
    for name, values in sections.items():
        base[name].update(values)
    return Config.from_dict(base)


SCENARIOS = ("reconstruction", "ceiling", "rotation", "navigation", "hwindow", "omni",
             "office")


def _sweep_time(config: Config) -> float:
    """Seconds for one sweep from the low limit to the high one (and a scan)."""
    lo, hi = sweep_limits(config)
    return ProfileMotion(lo, hi, 2.0 * math.pi / config.motor.turn_time,
                         math.radians(config.motor.acceleration)).duration + 0.1


# ------------------------------------------------------------------------------------ scoring
def _ideal_local(config: Config, scene: Scene, pose: Pose2D) -> SlidingBayWindowMap | OmniMap:
    """The local map a perfect, noise-free sensor at ``pose`` would fill (dense rays over the
    window's sector, or all round for the omni map)."""
    mount = np.array([config.sensor.mount_x, config.sensor.mount_y,
                      config.sensor.mount_z + config.global_map.base_height])
    if config.motor.mode == "OMNI":
        az = np.radians(np.arange(-180.0, 180.0, 0.25))
    else:
        local = config.local_map
        from ..geometry import bay_window_panes
        right, _, left = bay_window_panes(local)
        az = np.arange(right.azimuth_lo, left.azimuth_hi, math.radians(0.1))
    el = np.radians(np.arange(-89.0, 89.0, 0.25))
    A, E = np.meshgrid(az + pose.yaw, el)
    dirs = np.column_stack([(np.cos(E) * np.cos(A)).ravel(), (np.cos(E) * np.sin(A)).ravel(),
                            np.sin(E).ravel()])
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    origin = np.array([pose.x + c * mount[0] - s * mount[1], pose.y + s * mount[0] + c * mount[1],
                       mount[2]])
    rho = scene.cast(origin, dirs, 5.6)
    ok = np.isfinite(rho)
    pts_map = origin + dirs[ok] * rho[ok, None]
    if config.motor.mode == "OMNI":
        omni = OmniMap(config.local_map, config.global_map)
        base = pose.inverse_transform_points(pts_map)
        base[:, 2] -= config.global_map.base_height
        omni.move_to(pose)
        _insert_unfiltered(omni, base, pose)
        return omni
    bay = SlidingBayWindowMap(config.local_map)
    base = pose.inverse_transform_points(pts_map)
    base[:, 2] -= config.global_map.base_height
    _insert_unfiltered(bay, base, None)
    return bay


def _insert_unfiltered(local, points_base: np.ndarray, pose: Pose2D | None) -> None:
    """Insert a dense fan in random order: consecutive points are then far apart, so the
    neighbour filter (made for scan order) drops next to nothing and every cell any ray reaches
    is filled."""
    pts = points_base[np.random.default_rng(0).permutation(len(points_base))]
    if pose is not None:  # a map in `map` axes takes the robot's pose with the cloud
        local.insert(pts, pose)
    else:
        local.insert(pts)


def _coverage(mapper: Mapper, ideal) -> float:
    if ideal.kind == "omni":
        want = np.isfinite(ideal.layer("floor")) | np.isfinite(ideal.layer("ceiling"))
        have = (np.isfinite(mapper.local.layer("floor"))
                | np.isfinite(mapper.local.layer("ceiling")))
    else:
        want = ideal.read_mask()
        have = mapper.local.filled_mask()
    n = int(want.sum())
    return float((want & have).sum() / n) if n else float("nan")


def _scene_box(resolution: float) -> CellBox:
    """A box holding every chapter-5 scene (they lie within 10 m of the origin)."""
    return CellBox.around(-12.0, -12.0, 12.0, 12.0, resolution)


def _truth_occupancy(g: GlobalElevationMap, scene: Scene, centre_only: bool = False
                     ) -> np.ndarray:
    xs = g.x0 + np.arange(g.cols) * g.resolution
    ys = g.y0 + np.arange(g.rows) * g.resolution
    cfg = g.config
    return scene.occupancy(xs, ys, g.resolution, cfg.ceiling_threshold, cfg.obstacle_threshold,
                           centre_only=centre_only)


def _iou(a: np.ndarray, b: np.ndarray, where: np.ndarray, b_may: np.ndarray | None = None
         ) -> float:
    """IoU of ``a`` against ``b`` over ``where``; with ``b_may`` (⊇ b), cells of ``a`` in
    ``b_may`` count as hits and ``b_may − b`` cells are not required."""
    may = b if b_may is None else b_may
    union = ((a | b) & where).sum()
    return float(((a & may) & where).sum() / union) if union else float("nan")


def score(mapper: Mapper, scene: Scene, true_pose: Pose2D) -> tuple[dict[str, Any], Any,
                                                                    np.ndarray]:
    """The metrics of a finished run (see the module docstring)."""
    cfg = mapper.config
    local = mapper.local
    if local.frame == "map":
        pts_map = local.to_points()
    else:
        pts_map = mapper.pose.transform_points(local.to_points()) if mapper.pose else \
            np.empty((0, 3))
        pts_map[:, 2] += cfg.global_map.base_height
    dist = scene.distance_to_surface(pts_map)
    rms = float(np.sqrt(np.mean(dist**2)) / local.resolution) if len(dist) else float("nan")
    ideal = _ideal_local(cfg, scene, true_pose)
    g = mapper.global_map
    occ = g.occupancy()
    known = occ >= 0
    truth = _truth_occupancy(g, scene)                       # any part of the cell
    must = _truth_occupancy(g, scene, centre_only=True)      # its centre
    mapped = occ == 100
    free_true = ~truth & known
    metrics = {
        "surface_rms_res": round(rms, 4),
        "coverage": round(_coverage(mapper, ideal), 4),
        "occupancy_iou": round(_iou(mapped, must, known, truth), 4),
        "false_occupied": round(float((mapped & free_true).sum() / max(1, free_true.sum())), 4),
        "known_cells": int(known.sum()),
        "readings": int(local.read_count) if local.kind == "bay_window"
        else int(np.isfinite(local.layer("floor")).sum()
                 + np.isfinite(local.layer("ceiling")).sum()),
    }
    if scene.table_top is not None:
        # the tabletop's footprint, clear of its legs (their cells are occupied at any
        # threshold): occupied cells among those observed
        x0, y0, x1, y1, _ = scene.table_top
        xs = g.x0 + np.arange(g.cols) * g.resolution
        ys = g.y0 + np.arange(g.rows) * g.resolution
        X, Y = np.meshgrid(xs, ys)
        half = 0.5 * g.resolution
        under = (X + half > x0) & (X - half < x1) & (Y + half > y0) & (Y - half < y1)
        for cx, cy, rad, _z0, _z1 in scene.cylinders:
            under &= np.hypot(X - cx, Y - cy) > rad + g.resolution
        seen = under & known
        metrics["under_table_occupied"] = (round(float(mapped[seen].sum() / seen.sum()), 4)
                                           if seen.any() else None)
        metrics["under_table_free"] = round(float((occ[under] == 0).sum() / under.sum()), 4)
    return metrics, ideal, truth


def run_setting(setting: Setting, progress: Callable[[int, int], None] | None = None,
                seed: int = 0, *,
                on_scan: Callable[[Mapper, Any, Any], None] | None = None) -> Result:
    """Run one setting of a scenario; ``progress(done, total)`` is called after every scan,
    and ``on_scan(mapper, scan, motor_angles)`` right after the scan is mapped (the
    :class:`~baywindow.Mapper`, the :class:`~baywindow.LaserScan` and the motor angles it was
    given: how a live view watches the run)."""
    if setting.scenario == "office":
        return run_office(setting, progress, seed, on_scan=on_scan)
    sim = Simulation(setting.scene, setting.config, setting.path,
                     sensor=URG04LX(noise=setting.noise), seed=seed)
    mapper = Mapper(setting.config, integrate_every=0.5)
    total = int(math.floor((setting.duration or setting.path.duration + 1.0) / 0.1 + 1e-9))
    before = None
    t0 = time.perf_counter()
    frame = None
    for k, frame in enumerate(sim.frames(setting.duration)):
        if setting.turn_at is not None and before is None and frame.scan.stamp >= setting.turn_at:
            mapper.integrate()
            before = mapper.global_map.occupancy(_scene_box(mapper.global_map.resolution))
        mapper.process(frame.scan, frame.motor_angles, frame.odom_first, frame.odom_last)
        if on_scan is not None:
            on_scan(mapper, frame.scan, frame.motor_angles)
        if progress is not None:
            progress(k + 1, total)
    mapper.integrate()
    seconds = time.perf_counter() - t0
    true_pose = frame.true_last if frame is not None else setting.path.start
    metrics, ideal, truth = score(mapper, setting.scene, true_pose)
    if before is not None:
        after = mapper.global_map.occupancy(_scene_box(mapper.global_map.resolution))
        both = (before >= 0) & (after >= 0)
        metrics["rotation_iou"] = round(_iou(before == 100, after == 100, both), 4)
    return Result(setting, metrics, mapper, true_pose, truth, ideal, seconds,
                  total * 0.1)


# ------------------------------------------------------------------------------- the office
def _octomap_occupancy(tree, grid, cfg) -> np.ndarray:
    """octomap_server's 2D projection of an OcTree onto ``grid``: every leaf whose centre lies in
    the obstacle band (``obstacle_threshold`` to ``ceiling_threshold`` above the floor) marks
    the cells under it: occupied if the leaf is, else free where nothing occupied is."""
    occ = np.full((grid.ys.size, grid.xs.size), -1, dtype=np.int8)
    lo, hi = cfg.obstacle_threshold, cfg.ceiling_threshold
    r = grid.resolution
    occupied_cells = []
    for leaf in tree.begin_leafs():
        x, y, z = leaf.getCoordinate()
        size = leaf.getSize()
        # octomap_server tests the leaf's centre; a voxel whose centre lies on the threshold
        # (the floor's 20 cm voxel, centred at 0.1 m in float32) is the floor's
        if not lo + 1e-4 < z < hi - 1e-4:
            continue
        c0 = int(math.floor((x - 0.5 * size - grid.xs[0]) / r + 0.5 + 1e-9))
        r0 = int(math.floor((y - 0.5 * size - grid.ys[0]) / r + 0.5 + 1e-9))
        n = max(int(round(size / r)), 1)
        rs = slice(max(r0, 0), max(min(r0 + n, occ.shape[0]), 0))
        cs = slice(max(c0, 0), max(min(c0 + n, occ.shape[1]), 0))
        if tree.isNodeOccupied(leaf):
            occupied_cells.append((rs, cs))
        else:
            block = occ[rs, cs]
            block[block < 0] = 0
    for rs, cs in occupied_cells:
        occ[rs, cs] = 100
    return occ


def run_office(setting: Setting, progress: Callable[[int, int], None] | None = None,
               seed: int = 0, *, octomap: bool = True, duration: float | None = None,
               on_scan: Callable[[Mapper, Any, Any], None] | None = None,
               path: Path | None = None) -> Result:
    """Drive the office loop of ``seed`` (:func:`~baywindow.sim.office.office`), map it with the
    real :class:`~baywindow.Mapper` and, when ``octomap-python`` is installed and ``octomap``
    is true, with OctoMap's per-scan ``insertPointCloud`` from the sensor origin on the same
    scans (same points, same odometry), projected as octomap_server does. Both are scored with
    :func:`~baywindow.sim.navscore.nav_score`; OctoMap's figures carry the prefix
    ``octomap_``. ``duration`` shortens the run (the tests' short runs). ``on_scan(mapper,
    scan, motor_angles)`` is called right after each scan is mapped (see
    :func:`run_setting`). ``path`` drives the robot instead of the office's own loop of this
    seed, which starts at the seed's offset: ``dataclasses.replace(office(seed).path,
    speed=0.5)`` drives that loop twice as fast (``benchmarks/envelope.py``)."""
    from .navscore import Grid, mid_plane, nav_score, planes_along
    from .office import office

    world = office(seed)
    if path is not None:
        world = dataclasses.replace(world, path=path)
    cfg = setting.config
    gcfg = cfg.global_map
    lo, hi = sweep_limits(cfg)
    sim = Simulation(world.scene, cfg, world.path, sensor=URG04LX(noise=setting.noise),
                     odometry_noise=setting.odometry_noise, seed=seed,
                     sweep_start=lo + world.sweep_phase * (hi - lo))
    mapper = Mapper(cfg)
    tree = None
    if octomap:
        try:
            import octomap as _octomap
        except ImportError:  # the bench extra is not installed: baywindow alone
            _octomap = None
        if _octomap is not None:
            tree = _octomap.OcTree(gcfg.map_resolution)
    dur = duration if duration is not None else (setting.duration or world.path.duration + 1.0)
    total = int(math.floor(dur / 0.1 + 1e-9))
    mount = np.array([cfg.sensor.mount_x, cfg.sensor.mount_y])
    sensor_poses, sensor_times = [], []
    planes = []
    t0 = time.perf_counter()
    frame = None
    for k, frame in enumerate(sim.frames(dur)):
        mapper.process(frame.scan, frame.motor_angles, frame.odom_first, frame.odom_last)
        if on_scan is not None:
            on_scan(mapper, frame.scan, frame.motor_angles)
        # the scan plane, at its middle beam, from the true path (for the scoring's reference)
        planes.append(mid_plane(frame.scan, frame.motor_angles))
        if tree is not None:  # the very points the Mapper got, in map
            pm = frame.odom_last.transform_points(mapper.last_points)
            pm[:, 2] += gcfg.base_height
            ox, oy = frame.odom_last.transform_points(np.array([[*mount, 0.0]]))[0, :2]
            tree.insertPointCloud(np.ascontiguousarray(pm),
                                  np.array([ox, oy, cfg.sensor.mount_z + gcfg.base_height]))
        if k % 5 == 4:
            tp = frame.true_last
            sx, sy = tp.transform_points(np.array([[*mount, 0.0]]))[0, :2]
            sensor_poses.append((sx, sy, tp.yaw))
            sensor_times.append(frame.scan.stamp + 0.1)
        if progress is not None:
            progress(k + 1, total)
    mapper.integrate()
    seconds = time.perf_counter() - t0
    g = mapper.global_map
    grid = Grid(g.x0 + np.arange(g.cols) * g.resolution, g.y0 + np.arange(g.rows) * g.resolution,
                g.resolution)
    pt, paz = np.array(planes).reshape(-1, 2).T
    common = {"planes": planes_along(world.path, mount, pt, paz),
              "t_end": dur, "sensor_poses": np.array(sensor_poses),
              "sensor_times": np.array(sensor_times), "max_range": URG04LX().range_max,
              "half_fov": max(abs(lo), abs(hi)), "ceiling_threshold": gcfg.ceiling_threshold,
              "obstacle_threshold": gcfg.obstacle_threshold, "named": world.named}
    occ = g.occupancy()
    metrics: dict[str, Any] = {"seed": seed, **nav_score(occ, grid, world.scene, **common)}
    if tree is not None:
        r = gcfg.map_resolution
        # OctoMap's own grid: voxel faces on multiples of the resolution, centres between
        ogrid = Grid(grid.xs - 0.5 * r, grid.ys - 0.5 * r, r)
        o = nav_score(_octomap_occupancy(tree, ogrid, gcfg), ogrid, world.scene, **common)
        metrics.update({f"octomap_{k}": v for k, v in o.items()})
    true_pose = frame.true_last if frame is not None else world.path.start
    truth = _truth_occupancy(g, world.scene.at(dur))
    return Result(setting, metrics, mapper, true_pose, truth, None, seconds, total * 0.1)
