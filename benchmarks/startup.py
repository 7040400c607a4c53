"""Start-up cost: ``import baywindow`` and the first insert, with a cold and a warm numba cache.

Run: ``python benchmarks/startup.py``. Each case runs in a fresh interpreter; the cold case uses
an empty ``NUMBA_CACHE_DIR`` so every kernel it touches is compiled, the warm case reuses it.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile

PROBE = r"""
import json, time
t0 = time.perf_counter()
import numpy as np
import baywindow as bw
t1 = time.perf_counter()
bay = bw.SlidingBayWindowMap(bw.Config().local_map)
bay.insert(np.array([[3.0, 0.0, 1.0]]))
t2 = time.perf_counter()
g = bw.GlobalElevationMap(bw.Config().global_map)
g.integrate(bay, bw.Pose2D())
t3 = time.perf_counter()
print(json.dumps({"import": t1 - t0, "first_insert": t2 - t1, "first_integrate": t3 - t2}))
"""


def run(cache_dir: str) -> dict[str, float]:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    out = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True,
                         text=True, check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main() -> None:
    with tempfile.TemporaryDirectory() as cache:
        cold = run(cache)
        warm = run(cache)
    print("| numba cache | import baywindow | first insert | first integrate | total |")
    print("|---|---|---|---|---|")
    for name, r in (("cold (empty)", cold), ("warm", warm)):
        print(f"| {name} | {r['import']:.2f} s | {r['first_insert']:.2f} s "
              f"| {r['first_integrate']:.2f} s | {sum(r.values()):.2f} s |")


if __name__ == "__main__":
    main()
