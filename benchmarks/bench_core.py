"""Speed of the core kernels, once compiled, on one thread.

Run: ``python benchmarks/bench_core.py [--quick]``. Prints one markdown table: operation,
resolution, median time per call, points per second. Targets (issue "core library"):
insert of a 1,000,000-point sequential cloud at 10 cm ≥ 20 M points/s; one 682-point scan
in < 100 µs. Timings are measured here, never asserted in tests.
"""

from __future__ import annotations

import argparse
import os
import platform

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np

from baywindow import (
    Config,
    GlobalElevationMap,
    GlobalMapConfig,
    LocalMapConfig,
    OmniMap,
    Pose2D,
    SlidingBayWindowMap,
)
from baywindow.bench import full_window, median_time
from baywindow.bench import time_move as _time_move
from baywindow.synthetic import sequential_cloud


def timeit(fn, repeat: int, number: int = 1) -> float:
    """Median seconds per call over ``repeat`` rounds of ``number`` calls (after a warm-up)."""
    return median_time(fn, repeat, number)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer repetitions")
    args = ap.parse_args()
    rep = 5 if args.quick else 15
    cfg = Config()
    big = sequential_cloud(1_000_000, cfg)
    scan = sequential_cloud(682, cfg)
    scan = scan[:682]
    rows = []
    for res in (0.2, 0.1, 0.05, 0.025):
        lc = LocalMapConfig(map_resolution=res)
        bay = SlidingBayWindowMap(lc)
        t = timeit(lambda bay=bay: bay.insert(big), rep)
        rows.append(("insert, 1,000,000-point sequential cloud", res, t, len(big) / t))
        t = timeit(lambda bay=bay: bay.insert(scan), rep, 2000)
        rows.append((f"insert, one {len(scan)}-point scan", res, t, len(scan) / t))
        bay.insert(big)
        t = timeit(lambda bay=bay: bay.to_points(), rep, 50)
        rows.append((f"to_points ({bay.read_count} read cells)", res, t, bay.read_count / t))
    for res in (0.1, 0.025):
        for method in ("transform", "shift"):
            bay = full_window(LocalMapConfig(map_resolution=res, compensation=method))
            n = bay.read_count
            delta = Pose2D(0.0, 0.0, bay.step_angle) if method == "shift" \
                else Pose2D(0.02, 0.01, 0.02)
            t = _time_move(bay, delta, 3 * rep)
            rows.append((f"move, {method}, full window ({n} read cells)", res, t, n / t))
    for gres in (0.2, 0.05):
        bay = SlidingBayWindowMap(LocalMapConfig(map_resolution=0.1))
        bay.insert(big)
        g = GlobalElevationMap(GlobalMapConfig(map_resolution=gres))
        t = timeit(lambda g=g, bay=bay: g.integrate(bay, Pose2D(0.3, 0.2, 0.1)), rep, 50)
        rows.append((f"integrate 10 cm bay window into 20 m global at {gres * 100:g} cm",
                     gres, t, bay.read_count / t))
    omni = OmniMap(LocalMapConfig(map_resolution=0.1), GlobalMapConfig())
    t = timeit(lambda: omni.insert(big, Pose2D(0.05, 0.0, 0.0)), rep)
    rows.append(("omni insert, 1,000,000-point cloud", 0.1, t, len(big) / t))
    poses = iter(Pose2D(0.037 * k, 0.0, 0.0) for k in range(10**7))
    t = timeit(lambda: omni.move_to(next(poses)), rep, 200)
    rows.append(("omni move_to (a 3.7 cm step)", 0.1, t, float("nan")))

    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, {platform.processor() or '?'}"
          f", Python {platform.python_version()}, numpy {np.__version__}, one thread")
    print("| operation | resolution | time per call | points or cells per second |")
    print("|---|---|---|---|")
    for name, res, t, rate in rows:
        tt = f"{t * 1e6:.1f} µs" if t < 1e-3 else f"{t * 1e3:.2f} ms"
        rr = "" if rate != rate else f"{rate / 1e6:.1f} M/s"
        print(f"| {name} | {res * 100:g} cm | {tt} | {rr} |")


if __name__ == "__main__":
    main()
