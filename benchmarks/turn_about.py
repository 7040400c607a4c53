"""Turn-about timing of asv benchmarks on two source trees: A, B, A, B, ...

asv's own ``continuous`` builds each commit in a fresh environment, minutes per round on a
shared two-core machine. This runs the suite's classes (``benchmarks/asv_bench/benchmarks.py``
of this tree, the same code for both trees) directly, in a fresh process per tree and round,
with the tree's ``src`` first on ``PYTHONPATH``, so that the two trees alternate within a few
seconds and share the machine's load alike. Per round and benchmark it takes the median of
the samples; over the rounds it reports the median and the spread (min–max) of those medians,
the ratio of the medians to the first tree's, and the ratio of the fastest samples (the least
disturbed by the machine's other load).

Run::

    python benchmarks/turn_about.py --tree before=/path/to/old/src --tree after=src \\
        --bench Insert Scan Move MapperPerScan --rounds 5 [--only "Insert.time_insert(682"]

Each sample is one call for a class with ``number = 1`` (``setup`` before each, as asv does),
else enough calls for about 5 ms. The first round's numba caches are written by a warm-up
process per tree, never timed.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
SUITE = HERE / "asv_bench"


def _worker(names: list[str], samples: int, only: list[str]) -> None:
    """Time the named classes' ``time_*`` methods over their params; print JSON."""
    sys.path.insert(0, str(SUITE))
    import benchmarks as suite  # the asv suite module

    out = {}
    for name in names:
        cls = getattr(suite, name)
        params = getattr(cls, "params", [])
        if params and not isinstance(params[0], list):
            params = [params]
        number = getattr(cls, "number", 0)
        for meth in (m for m in dir(cls) if m.startswith("time_")):
            for combo in itertools.product(*params) if params else [()]:
                key = f"{name}.{meth}({', '.join(map(str, combo))})"
                if only and not any(o in key for o in only):
                    continue
                bench = cls()
                times = []
                if number == 1:
                    for _ in range(samples):
                        bench.setup(*combo)
                        t0 = time.perf_counter()
                        getattr(bench, meth)(*combo)
                        times.append(time.perf_counter() - t0)
                else:
                    bench.setup(*combo)
                    fn = getattr(bench, meth)
                    t0 = time.perf_counter()
                    fn(*combo)
                    once = max(time.perf_counter() - t0, 1e-7)
                    k = max(1, int(0.005 / once))
                    for _ in range(samples):
                        t0 = time.perf_counter()
                        for _ in range(k):
                            fn(*combo)
                        times.append((time.perf_counter() - t0) / k)
                out[key] = [statistics.median(times), min(times)]
    print(json.dumps(out))


def _run(src: str, names: list[str], samples: int, only: list[str]
         ) -> dict[str, list[float]]:
    env = dict(os.environ, PYTHONPATH=os.path.abspath(src))
    res = subprocess.run([sys.executable, __file__, "--worker", "--samples", str(samples),
                          "--bench", *names, "--only", *only], env=env, capture_output=True,
                         text=True, check=True)
    return json.loads(res.stdout.strip().splitlines()[-1])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tree", action="append", default=[],
                    help="label=path to a tree's src directory (two or more)")
    ap.add_argument("--bench", nargs="+", default=["Insert", "Scan", "Move", "MapperPerScan"])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--samples", type=int, default=15)
    ap.add_argument("--only", nargs="*", default=[],
                    help="only the benchmarks whose name (with params) contains one of these")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        _worker(args.bench, args.samples, args.only)
        return 0
    trees = [t.split("=", 1) for t in args.tree]
    if len(trees) < 2 or any(len(t) != 2 for t in trees):
        ap.error("give at least two --tree label=path")
    for _label, src in trees:  # compile into each tree's numba cache, untimed
        _run(src, args.bench, 1, args.only)
    results: dict[str, dict[str, list[list[float]]]] = {label: {} for label, _ in trees}
    for r in range(args.rounds):
        order = trees if r % 2 == 0 else trees[::-1]
        for label, src in order:
            for key, t in _run(src, args.bench, args.samples, args.only).items():
                results[label].setdefault(key, []).append(t)
        print(f"round {r + 1}/{args.rounds} done", file=sys.stderr)
    labels = [label for label, _ in trees]
    base = labels[0]
    head = ("| benchmark | " + " | ".join(f"{lb}: median (min–max) of round medians"
                                          for lb in labels)
            + " | " + " | ".join(f"{lb} / {base} medians" for lb in labels[1:])
            + " | " + " | ".join(f"{lb} / {base} fastest samples" for lb in labels[1:]) + " |")
    print(head)
    print("|" + "---|" * (1 + len(labels) + 2 * (len(labels) - 1)))
    for key in results[base]:
        cells, meds, fastest = [], [], []
        for lb in labels:
            ts = [m for m, _ in results[lb][key]]
            m = statistics.median(ts)
            meds.append(m)
            fastest.append(min(f for _, f in results[lb][key]))
            cells.append(f"{_fmt(m)} ({_fmt(min(ts))}–{_fmt(max(ts))})")
        ratios = [f"{m / meds[0]:.3f}" for m in meds[1:]]
        fr = [f"{f / fastest[0]:.3f}" for f in fastest[1:]]
        print(f"| {key} | " + " | ".join(cells) + " | " + " | ".join(ratios) + " | "
              + " | ".join(fr) + " |")
    return 0


def _fmt(t: float) -> str:
    if t < 1e-3:
        return f"{t * 1e6:.1f} µs"
    return f"{t * 1e3:.3f} ms"


if __name__ == "__main__":
    sys.exit(main())
