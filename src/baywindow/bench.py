"""``baywindow bench``: a quick run (a few seconds, plus the kernels' first compilation) of the
headline measurements in one table.

Operation, resolution, time per call, points (or cells) per second, speed-up over the plain-numpy
reference (``tests/reference.py`` of the source tree: measured when run in a clone, left out
with a one-line note otherwise), ratio against OctoMap
(``octomap-python``, the ``bench`` extra) and memory beside the dissertation's tables 4 and 5,
and the machine it ran on. The asv suite in ``benchmarks/asv_bench`` measures the same
operations more carefully; timings are never asserted in tests.
"""

from __future__ import annotations

import importlib.util
import math
import os
import platform
import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .config import Config, GlobalMapConfig, LocalMapConfig
from .geometry import Pose2D
from .grids import GlobalElevationMap, OmniMap, SlidingBayWindowMap
from .scan import scan_to_points

# dissertation tables 4 (local, transform method) and 5 (global), KB read as 1000 bytes
TABLE4 = {0.2: 10.2, 0.1: 35.58, 0.05: 135.18, 0.025: 540.66}
TABLE5 = {0.4: 21.18, 0.2: 81.98, 0.1: 356.36, 0.05: 1310.72}


@dataclass
class Row:
    operation: str
    resolution: float
    seconds: float | None = None
    rate: float | None = None
    speedup: float | None = None
    octomap: str = ""
    memory: str = ""
    note: str = ""


def load_reference():
    """``tests/reference.py`` of the source tree (beside an editable install) or of the
    current directory (a clone), or ``None`` when neither has it."""
    for folder in (Path(__file__).resolve().parents[2], Path.cwd()):
        path = folder / "tests" / "reference.py"
        if path.exists():
            break
    else:
        return None
    spec = importlib.util.spec_from_file_location("baywindow_reference", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def median_time(fn, repeat: int = 5, number: int = 1) -> float:
    """Median seconds per call, after one warm-up call."""
    fn()
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        out.append((time.perf_counter() - t0) / number)
    return statistics.median(out)


def full_window(config: LocalMapConfig) -> SlidingBayWindowMap:
    """A window with every cell read: one point per cell, 30 cm in front of its pane."""
    bay = SlidingBayWindowMap(config)
    for pane in bay.panes:
        dist = -pane.normal @ pane.origin
        for i in range(bay.rows):
            for j in range(bay.cols):
                q = bay.position_of(pane.name, i, j)
                p = np.array([q[0], q[1], 0.0]) * (dist - 0.3) / dist + [0.0, 0.0, q[2]]
                bay.insert(p[None, :])
    return bay


def time_move(bay: SlidingBayWindowMap, delta: Pose2D, repeat: int) -> float:
    """Median seconds of ``bay.move(delta)`` from the same full state each time."""
    names = ("elevation_layer", "res_col", "res_row", "flags", "stamp")
    saved = [getattr(bay, n).copy() for n in names]
    times = []
    for _ in range(repeat + 1):
        for n, a in zip(names, saved, strict=True):
            getattr(bay, n)[...] = a
        t0 = time.perf_counter()
        bay.move(delta)
        times.append(time.perf_counter() - t0)
    return statistics.median(times[1:])


def scene_stream(scene, cfg: Config, path, seconds: float):
    """Scans of the simulated robot on ``path`` in ``scene`` for ``seconds``: per scan the frame,
    the points in ``base_link``, the same points in ``map`` and the sensor's position in
    ``map``."""
    from .sim import URG04LX, Simulation

    sim = Simulation(scene, cfg, path, sensor=URG04LX(noise=0.01))
    out = []
    for f in sim.frames(seconds):
        pts = scan_to_points(f.scan, cfg.sensor, f.motor_angles)
        pose = f.odom_last
        pm = pose.transform_points(pts)
        origin = np.array([*pose.transform_points(np.array([[0.0, 0.0, 0.0]]))[0, :2],
                           cfg.sensor.mount_z])
        out.append((f, pts, pm, origin))
    return out


def building_stream(seconds: float):
    """The robot driving through the building (:func:`scene_stream`); returns its config too."""
    from .sim import Path as RobotPath
    from .sim import building

    cfg = Config.from_dict({"sensor": {"mount_z": 0.4}})
    path = RobotPath([("forward", 14.0), ("turn", math.pi / 2), ("forward", 14.0)],
                     start=Pose2D(-7.5, -7.5, 0.0), speed=0.5, turn_rate=0.5)
    return cfg, scene_stream(building(), cfg, path, seconds)


def reconstruction_stream():
    """The reconstruction experiment's sweep of the closed room at 10 cm (the robot stands):
    :func:`scene_stream` of that setting, for its whole duration."""
    from .sim.experiments import scenario_settings

    setting = next(s for s in scenario_settings("reconstruction") if s.name == "10 cm")
    return scene_stream(setting.scene, setting.config, setting.path, setting.duration)


def _stream_row(octomap, label: str, stream, res: float) -> tuple[Row, float, int]:
    """baywindow's and OctoMap's insert of a scan stream, a call per scan, at ``res``. Returns
    the row, OctoMap's time and its tree's memory, bytes."""
    n_points = sum(len(p) for _, p, _, _ in stream)
    tree = octomap.OcTree(res)
    t0 = time.perf_counter()
    for _, _, pm, origin in stream:
        tree.insertPointCloud(np.ascontiguousarray(pm), origin)
    t_oct = time.perf_counter() - t0
    bay = SlidingBayWindowMap(LocalMapConfig(map_resolution=res))
    bay.insert(stream[0][1])  # compiled
    bay = SlidingBayWindowMap(LocalMapConfig(map_resolution=res))
    t_ins = 0.0
    for _, pts, _, _ in stream:
        t0 = time.perf_counter()
        bay.insert(pts)
        t_ins += time.perf_counter() - t0
    row = Row(f"insert the {label} ({n_points} points, {len(stream)} scans)", res, t_ins,
              n_points / t_ins, octomap=f"{t_oct / t_ins:.0f}× faster (OctoMap {t_oct:.2f} s)")
    return row, t_oct, tree.memoryUsage()


def octomap_rows(quick: bool) -> list[Row]:
    """baywindow against OctoMap on the same points: the 10⁶-point sequential cloud in one call,
    and a call per scan on the reconstruction experiment's sweep and on the building drive."""
    try:
        import octomap
    except ImportError:
        return [Row("OctoMap comparison", math.nan,
                    note="skipped: pip install 'baywindow[bench]' (octomap-python)")]
    from .mapper import Mapper
    from .synthetic import sequential_cloud

    base_cfg, stream = building_stream(40.0)  # 20 m of the building, 400 scans
    n_points = sum(len(p) for _, p, _, _ in stream)
    recon = reconstruction_stream()  # the closed room, swept from where the robot stands
    rows = []
    big = sequential_cloud(1_000_000)
    for res in (0.1, 0.05):
        # both timed alike, turn about, so that a slow spell of the machine falls on both: a
        # first insert each, then three rounds of one OctoMap insert and five of ours, into
        # the same maps; the medians
        tree = octomap.OcTree(res)
        bay = SlidingBayWindowMap(LocalMapConfig(map_resolution=res))
        tree.insertPointCloud(big, np.zeros(3))
        bay.insert(big)
        t_octs, ts = [], []
        for _ in range(3):
            t0 = time.perf_counter()
            tree.insertPointCloud(big, np.zeros(3))
            t_octs.append(time.perf_counter() - t0)
            ts.append(median_time(lambda bay=bay: bay.insert(big), 5))
        t_oct, t = statistics.median(t_octs), statistics.median(ts)
        rows.append(Row("insert the 1,000,000-point sequential cloud, one call", res, t,
                        len(big) / t, octomap=f"{t_oct / t:.0f}× faster (OctoMap "
                        f"{t_oct:.2f} s)"))
        rows.append(_stream_row(octomap, "reconstruction stream", recon, res)[0])
        row, t_oct, mem_o = _stream_row(octomap, "building stream", stream, res)
        cfg = Config.from_dict({**base_cfg.to_dict(),
                                "local_map": {**base_cfg.local_map.to_dict(),
                                              "map_resolution": res},
                                "global_map": {**base_cfg.global_map.to_dict(),
                                               "map_resolution": res}})
        mapper = Mapper(cfg)
        f0 = stream[0][0]
        mapper.process(f0.scan, f0.motor_angles, f0.odom_first, f0.odom_last)  # compile
        mapper = Mapper(cfg)
        t0 = time.perf_counter()
        for f, _, _, _ in stream:
            mapper.process(f.scan, f.motor_angles, f.odom_first, f.odom_last)
        t_map = time.perf_counter() - t0
        mem_b = mapper.local.nbytes + mapper.global_map.nbytes
        rows.append(row)
        rows.append(Row("Mapper on the building stream (de-skew, move, insert, integrate)",
                        res, t_map, n_points / t_map,
                        octomap=f"{t_oct / t_map:.0f}× faster"))
        rows.append(Row("memory, local + global (the tiles seen) vs OctoMap of the building", res,
                        octomap=f"{mem_o / mem_b:.1f}× smaller",
                        memory=f"{mem_b / 1e3:.0f} KB vs {mem_o / 1e3:.0f} KB"))
    return rows


def run(quick: bool = True) -> list[Row]:
    """All the measurements of ``baywindow bench``."""
    from .synthetic import sequential_cloud

    ref = load_reference()
    rep = 3 if quick else 9
    rows: list[Row] = []
    big = sequential_cloud(1_000_000)
    small = sequential_cloud(100_000)
    scan = big[:682]
    for res in (0.2, 0.1, 0.05, 0.025):
        bay = SlidingBayWindowMap(LocalMapConfig(map_resolution=res))
        t = median_time(lambda bay=bay: bay.insert(big), rep)
        speed = None
        if ref is not None:
            # the numpy reference keeps the closest reading (no averaging): time that rule
            lean = SlidingBayWindowMap(LocalMapConfig(map_resolution=res, merge_within=0.0))
            t_small = median_time(lambda lean=lean: lean.insert(small), rep)
            t_ref = median_time(lambda lean=lean: ref.bay_insert_vectorised(lean, small), 1)
            speed = t_ref / t_small
        nb = bay.nbytes
        rows.append(Row("insert, 1,000,000-point sequential cloud", res, t, len(big) / t, speed,
                        memory=f"{nb / 1e3:.1f} KB = {nb / (TABLE4[res] * 1e3):.1%} of table 4",
                        note="speed-up: closest-wins insert against numpy"
                        if speed else ""))
        t = median_time(lambda bay=bay: bay.insert(scan), rep, 500)
        rows.append(Row("insert, one 682-point scan", res, t, 682 / t))
    for res in (0.1, 0.025):
        for method in ("transform", "shift"):
            bay = full_window(LocalMapConfig(map_resolution=res, compensation=method))
            delta = (Pose2D(0.0, 0.0, bay.step_angle) if method == "shift"
                     else Pose2D(0.02, 0.01, 0.02))
            t = time_move(bay, delta, 3 * rep)
            speed = None
            if ref is not None and method == "transform":
                plain = full_window(LocalMapConfig(map_resolution=res, gap_repair=False))
                t_plain = time_move(plain, delta, rep)
                t_ref = median_time(lambda p=plain: ref.bay_move_plain(p, 0.02, 0.01, 0.02), 1)
                speed = t_ref / t_plain
            rows.append(Row(f"move, {method}, full window", res, t, bay.read_count / t, speed,
                            note="speed-up: plain transform (no gap repair) against numpy"
                            if speed else ""))
    local = SlidingBayWindowMap(LocalMapConfig(map_resolution=0.1))
    local.insert(big)
    for gres in (0.2, 0.05):
        # the dissertation's 20 m square, as a bound (table 5), in tiles
        g = GlobalElevationMap(GlobalMapConfig(map_resolution=gres, width=20.0, length=20.0))
        t = median_time(lambda g=g: g.integrate(local, Pose2D(0.3, 0.2, 0.1)), rep, 20)
        # the whole square, once seen, in tiles of 32 × 32 cells, 10 bytes a cell
        span = g.bound.tile_span
        nb = span[0] * span[1] * 32 * 32 * 10
        mem = (f"{g.nbytes / 1e3:.0f} KB touched; the square seen whole {nb / 1e3:.0f} KB = "
               f"{nb / (TABLE5[gres] * 1e3):.1%} of table 5")
        speed = None
        if ref is not None:
            polys = g.field_of_view(local, Pose2D(0.3, 0.2, 0.1))
            t_ref = median_time(lambda g=g, polys=polys, gres=gres: [ref.fill_polygon(
                g.shape, p, g.x0, g.y0, gres) for p in polys], 1)
            from .grids import _kernels as K
            floor, stamp = g.layer("floor_mm"), g.layer("stamp")  # a dense copy
            t_fill = median_time(lambda g=g, polys=polys, gres=gres, floor=floor, stamp=stamp: [
                K.fill_polygon(floor, stamp, p, p.shape[0], g.x0, g.y0, gres, np.int16(0),
                np.uint16(0)) for p in polys], rep, 20)
            speed = t_ref / t_fill
        rows.append(Row("integrate a 10 cm window into the 20 m global map", gres, t,
                        local.read_count / t, speed, memory=mem,
                        note="speed-up: field-of-view fill against numpy" if speed else ""))
    omni = OmniMap(LocalMapConfig(map_resolution=0.1), GlobalMapConfig())
    t = median_time(lambda: omni.insert(big, Pose2D(0.05, 0.0, 0.0)), rep)
    rows.append(Row("omni insert, 1,000,000-point cloud", 0.1, t, len(big) / t))
    rows.extend(octomap_rows(quick))
    return rows


def navigation_table(seed: int = 0) -> str:
    """The office run of ``seed`` at 10 cm (perfect odometry): what a planner gets wrong,
    baywindow beside OctoMap's per-scan ``insertPointCloud`` on the same scans, projected as
    octomap_server does (:func:`baywindow.sim.experiments.run_office`)."""
    from .sim.experiments import run_office, scenario_settings
    from .sim.navscore import FIGURES as keys

    setting = next(s for s in scenario_settings("office") if s.name == "10 cm")
    m = run_office(setting, seed=seed).metrics
    lines = [f"navigation, office loop of seed {seed} at 10 cm (the same scans)",
             "| map | " + " | ".join(keys) + " |", "|" + "---|" * (len(keys) + 1)]
    lines.append("| baywindow | " + " | ".join(f"{m[k]:.4f}" for k in keys) + " |")
    if "octomap_false_free" in m:
        lines.append("| OctoMap | " + " | ".join(f"{m['octomap_' + k]:.4f}" for k in keys)
                     + " |")
    else:
        lines.append("| OctoMap | skipped: pip install 'baywindow[bench]' (octomap-python) |")
    return "\n".join(lines)


def _fmt_time(t: float | None) -> str:
    if t is None:
        return ""
    return f"{t * 1e6:.1f} µs" if t < 1e-3 else (f"{t * 1e3:.2f} ms" if t < 1 else f"{t:.2f} s")


def table(rows: list[Row]) -> str:
    """The rows as one markdown table."""
    lines = ["| operation | resolution | time per call | points or cells/s | speed-up over "
             "numpy | against OctoMap | memory |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        res = "" if r.resolution != r.resolution else f"{r.resolution * 100:g} cm"
        rate = "" if r.rate is None else f"{r.rate / 1e6:.1f} M/s"
        sp = "" if r.speedup is None else f"{r.speedup:.0f}×"
        lines.append(f"| {r.operation}{' (' + r.note + ')' if r.note else ''} | {res} | "
                     f"{_fmt_time(r.seconds)} | {rate} | {sp} | {r.octomap} | {r.memory} |")
    return "\n".join(lines)


def machine() -> str:
    """One line about the machine."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return (f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, numpy "
            f"{np.__version__}, one thread")


def main(quick: bool = True) -> int:
    """Run and print the bench table."""
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")
    t0 = time.perf_counter()
    rows = run(quick)
    print(f"machine: {machine()}")
    print(table(rows))
    if not quick:
        print("\n" + navigation_table())
    if load_reference() is None:
        print("(no speed-ups over numpy: the numpy reference is part of the source tree's "
              "tests, not of the installed package; run baywindow bench in a clone for them)",
              file=sys.stderr)
    print(f"\n{time.perf_counter() - t0:.0f} s in all, compilation included")
    return 0
