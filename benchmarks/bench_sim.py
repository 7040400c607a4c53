"""Simulation speed: a 60 s scenario (ray casting + mapping) against real time.

Run: ``python benchmarks/bench_sim.py``. The robot drives a 60 s path (straight lines and turns
in place) in the closed room with the URG-04LX sweeping the bay window; the timed part is the
simulator's ray casting plus the Mapper, after a short warm-up run that compiles the kernels.
Target (issue "simulator"): at least 50 × real time, i.e. ≤ 1.2 s for the 60 s scenario.
"""

from __future__ import annotations

import math
import os
import platform
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

from baywindow import Config, Mapper
from baywindow.sim import URG04LX, Path, Simulation, closed_room


def run(duration: float) -> tuple[float, float, int]:
    cfg = Config.from_dict({"sensor": {"mount_z": 0.4}})
    legs = [("forward", 1.0), ("turn", math.pi / 2), ("forward", 0.8), ("turn", -math.pi),
            ("forward", 0.8), ("turn", math.pi / 2)]
    path = Path(legs * 4, speed=0.2, turn_rate=0.5, wait=2.0)
    sim = Simulation(closed_room(), cfg, path, sensor=URG04LX(noise=0.01))
    mapper = Mapper(cfg, integrate_every=0.5)
    t_sim = t_map = 0.0
    n = 0
    frames = sim.frames(duration)
    while True:
        t0 = time.perf_counter()
        f = next(frames, None)
        t1 = time.perf_counter()
        if f is None:
            break
        mapper.process(f.scan, f.motor_angles, f.odom_first, f.odom_last)
        t2 = time.perf_counter()
        t_sim += t1 - t0
        t_map += t2 - t1
        n += 1
    return t_sim, t_map, n


def main() -> None:
    run(2.0)  # compile
    t_sim, t_map, n = run(60.0)
    total = t_sim + t_map
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}, one thread")
    print("| 60 s scenario | seconds | per scan |")
    print("|---|---|---|")
    print(f"| ray casting ({n} scans of 682 beams) | {t_sim:.3f} | {t_sim / n * 1e3:.2f} ms |")
    print(f"| mapping (Mapper.process) | {t_map:.3f} | {t_map / n * 1e3:.2f} ms |")
    print(f"| total | {total:.3f} | {total / n * 1e3:.2f} ms |")
    print(f"\n{60.0 / total:.0f} × real time (target ≥ 50 ×, i.e. ≤ 1.2 s)")


if __name__ == "__main__":
    main()
