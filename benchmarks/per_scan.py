"""The per-scan pipeline (issue 14): ``Mapper.process`` with integration every 0.5 s on the
office robot's URG-04LX stream (the office loop of seed 0, a driving robot, 10 cm local and
global cells), beside OctoMap's per-scan ``insertPointCloud`` of the same scans (the points the
Mapper got, in ``map``, from the sensor's origin, as ``run_office`` feeds it), and where the
Mapper's time goes, stage by stage.

    python benchmarks/per_scan.py [--seconds 20] [--rounds 5] [--no-stages] [--kernels]
                                  [--json FILE]

Each round maps the whole stream with a fresh Mapper (timing every call) and inserts it into
a fresh OcTree (timing every call), turn about, so that a slow spell of the shared machine
falls on both; the figures are the medians over all scans of all rounds, and the ratio of
the two medians. CPU time (``time.process_time``) of the Mapper's rounds is printed beside.
The stages are timed in a separate pass, each public method wrapped (a wrapper costs about
0.3 µs a call, so the stages add up to a little more than the plain run). ``--kernels`` times,
in another pass, every call into a numba kernel (``@njit`` dispatchers of baywindow's modules):
how much of a scan is compiled code and how much the Python around it.
"""

from __future__ import annotations

import argparse
import collections
import json
import statistics
import time

import numpy as np

from baywindow import Mapper
from baywindow.grids.bay_window import SlidingBayWindowMap
from baywindow.grids.global_map import GlobalElevationMap
from baywindow.sim import URG04LX, Simulation
from baywindow.sim.experiments import office_robot_config
from baywindow.sim.office import office


def stream(seconds: float) -> tuple:
    cfg = office_robot_config()
    world = office(0)
    sim = Simulation(world.scene, cfg, world.path, sensor=URG04LX(noise=0.01))
    return cfg, list(sim.frames(seconds))


def map_round(cfg, frames) -> tuple[list[float], float, Mapper]:
    m = Mapper(cfg, integrate_every=0.5)
    times = []
    c0 = time.process_time()
    for f in frames:
        t0 = time.perf_counter()
        m.process(f.scan, f.motor_angles, f.odom_first, f.odom_last)
        times.append(time.perf_counter() - t0)
    return times, time.process_time() - c0, m


def octomap_clouds(cfg, frames) -> list[tuple[np.ndarray, np.ndarray]]:
    """The points the Mapper got, in map (z above the floor), and the sensor's origin."""
    m = Mapper(cfg, integrate_every=0.5)
    g = cfg.global_map
    mount = np.array([[cfg.sensor.mount_x, cfg.sensor.mount_y, 0.0]])
    out = []
    for f in frames:
        m.process(f.scan, f.motor_angles, f.odom_first, f.odom_last)
        pm = f.odom_last.transform_points(m.last_points)
        pm[:, 2] += g.base_height
        ox, oy = f.odom_last.transform_points(mount)[0, :2]
        out.append((np.ascontiguousarray(pm), np.array([ox, oy, cfg.sensor.mount_z
                                                        + g.base_height])))
    return out


def octomap_round(octomap, res: float, clouds) -> list[float]:
    tree = octomap.OcTree(res)
    times = []
    for pm, origin in clouds:
        t0 = time.perf_counter()
        tree.insertPointCloud(pm, origin)
        times.append(time.perf_counter() - t0)
    return times


def _timer(f, acc: dict, label: str, calls: dict | None = None):
    """``f`` with each call's time added to ``acc[label]`` (and counted in ``calls``)."""
    def w(*a, **k):
        t = time.perf_counter()
        r = f(*a, **k)
        acc[label] += time.perf_counter() - t
        if calls is not None:
            calls[label] += 1
        return r
    return w


def _best_round(cfg, frames, rounds: int, undo: list, acc: dict, calls: dict) -> dict:
    """``rounds`` mapping rounds with the wrappers in place; the round with the least total
    (``acc``'s times, ``"total"`` and ``"calls"``). ``undo`` (owner, name, original) puts every
    wrapped attribute back afterwards, whatever happens."""
    best: dict[str, float] | None = None
    try:
        for _ in range(rounds):
            acc.clear()
            calls.clear()
            times, _, _ = map_round(cfg, frames)
            row = dict(acc)
            row["total"] = sum(times)
            row["calls"] = sum(calls.values())
            if best is None or row["total"] < best["total"]:
                best = row
    finally:
        for owner, name, f in reversed(undo):
            setattr(owner, name, f)
    assert best is not None
    return best


def stages(cfg, frames, rounds: int) -> dict[str, float]:
    """µs per scan in each stage (the round with the least total), by wrapping the methods."""
    import baywindow.mapper as M

    acc: dict[str, float] = collections.defaultdict(float)
    calls: dict[str, int] = collections.defaultdict(int)
    undo = []

    def wrap(owner, name, label):
        f = getattr(owner, name)
        undo.append((owner, name, f))
        setattr(owner, name, _timer(f, acc, label))

    wrap(M, "scan_points_and_ends", "scan conversion + beam ends")
    wrap(M, "scan_points", "scan conversion")
    wrap(M, "_deskew", "de-skew")
    wrap(GlobalElevationMap, "_clear_scan", "global clear_scan (fan + wedges)")
    wrap(GlobalElevationMap, "integrate", "global integrate")
    # the Mapper's own path into it (the public method is not called then)
    wrap(GlobalElevationMap, "_integrate_window", "global integrate")
    wrap(SlidingBayWindowMap, "_move", "window move")
    wrap(SlidingBayWindowMap, "clear_by_scan", "window clear_by_scan")
    wrap(SlidingBayWindowMap, "insert", "window insert")
    best = _best_round(cfg, frames, rounds, undo, acc, calls)
    best.pop("calls")
    n = len(frames)
    inner = sum(v for k, v in best.items() if k != "total")
    best["Mapper.process itself (poses, checks, calls)"] = best["total"] - inner
    return {k: round(v / n * 1e6, 1) for k, v in best.items()}


def kernels(cfg, frames, rounds: int) -> dict[str, float]:
    """µs per scan inside the numba kernels that Python calls (the round with the least total):
    every numba dispatcher in baywindow's modules wrapped, each call timed. What is left of a
    scan's time is Python: the checks, the calls, the numba dispatch (arguments unboxed)."""
    import sys

    from numba.core.registry import CPUDispatcher

    acc: dict[str, float] = collections.defaultdict(float)
    calls: dict[str, int] = collections.defaultdict(int)
    wrapped: dict[int, object] = {}
    undo = []
    for mod in [m for name, m in list(sys.modules.items())
                if name.startswith("baywindow") and m is not None]:
        for name, ob in list(vars(mod).items()):
            if isinstance(ob, CPUDispatcher):
                if id(ob) not in wrapped:  # one wrapper however many modules import it
                    wrapped[id(ob)] = _timer(ob, acc, ob.__name__, calls)
                undo.append((mod, name, ob))
                setattr(mod, name, wrapped[id(ob)])
    best = _best_round(cfg, frames, rounds, undo, acc, calls)
    n = len(frames)
    total, n_calls = best.pop("total"), best.pop("calls")
    out = {k: round(v / n * 1e6, 1) for k, v in sorted(best.items(), key=lambda kv: -kv[1])}
    inside = sum(best.values())
    out["(all kernels)"] = round(inside / n * 1e6, 1)
    out["(the Python around them)"] = round((total - inside) / n * 1e6, 1)
    out["(kernel calls per scan)"] = round(n_calls / n, 2)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="of the office loop")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--no-stages", action="store_true")
    ap.add_argument("--kernels", action="store_true",
                    help="also the time inside the numba kernels, and the Python around them")
    ap.add_argument("--json")
    args = ap.parse_args()
    cfg, frames = stream(args.seconds)
    map_round(cfg, frames)  # the kernels loaded
    try:
        import octomap
    except ImportError:
        octomap = None
    clouds = octomap_clouds(cfg, frames) if octomap is not None else []
    ours: list[float] = []
    theirs: list[float] = []
    cpu = 0.0
    for _ in range(args.rounds):
        t, c, _ = map_round(cfg, frames)
        ours += t
        cpu += c
        if octomap is not None:
            theirs += octomap_round(octomap, cfg.global_map.map_resolution, clouds)
    n = len(frames)
    out: dict = {"scans": n, "rounds": args.rounds,
                 "mapper_median_us": round(statistics.median(ours) * 1e6, 1),
                 "mapper_mean_us": round(statistics.fmean(ours) * 1e6, 1),
                 "mapper_cpu_mean_us": round(cpu / (n * args.rounds) * 1e6, 1)}
    line = (f"{n} scans × {args.rounds} rounds: Mapper.process median "
            f"{out['mapper_median_us']} µs (mean {out['mapper_mean_us']}, CPU "
            f"{out['mapper_cpu_mean_us']} µs/scan; target median ≤ 50 µs)")
    if theirs:
        out["octomap_median_us"] = round(statistics.median(theirs) * 1e6, 1)
        out["ratio"] = round(statistics.median(theirs) / statistics.median(ours), 2)
        line += (f"; OctoMap insertPointCloud median {out['octomap_median_us']} µs: "
                 f"{out['ratio']}× (target ≥ 15×)")
    else:
        line += "; OctoMap skipped: pip install 'baywindow[bench]' (octomap-python)"
    print(line, flush=True)
    if not args.no_stages:
        out["stages_us_per_scan"] = st = stages(cfg, frames, args.rounds)
        for k, v in sorted(st.items(), key=lambda kv: -kv[1]):
            print(f"  {k:48s} {v:7.1f} µs/scan")
    if args.kernels:
        out["kernels_us_per_scan"] = kt = kernels(cfg, frames, args.rounds)
        print("  inside the numba kernels Python calls (each call timed; a wrapper costs "
              "about 0.3 µs):")
        for k, v in kt.items():
            print(f"    {k:46s} {v:7.1f}" + ("" if k.startswith("(kernel calls") else " µs/scan"))
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(out, fh, indent=1)


if __name__ == "__main__":
    main()
