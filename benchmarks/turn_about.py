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

``--paired`` keeps one worker per tree alive and alternates them sample by sample (A B, B A,
...), for a machine whose load changes within seconds; it reports the medians, their
interquartile ranges and the median of the paired ratios::

    python benchmarks/turn_about.py --paired --samples 41 --tree before=... --tree after=src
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


def _suite_class(suite, name: str) -> type:
    """A class of the suite: ``Insert`` from ``benchmarks.py``, ``tiles:IntegrateTiledVsFixed``
    from another module of ``asv_bench/``."""
    if ":" in name:
        import importlib

        module, _, name = name.partition(":")
        return getattr(importlib.import_module(module), name)
    return getattr(suite, name)


def _worker(names: list[str], samples: int, only: list[str]) -> None:
    """Time the named classes' ``time_*`` methods over their params; print JSON."""
    sys.path.insert(0, str(SUITE))
    import benchmarks as suite  # the asv suite module

    out = {}
    for name in names:
        cls = _suite_class(suite, name)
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


def _serve() -> None:
    """Paired mode's worker: ``setup <key>`` sets a benchmark up (answers the calls per
    sample it would take), ``sample <k>`` times one sample of ``k`` calls (answers seconds per
    call), ``quit`` ends."""
    sys.path.insert(0, str(SUITE))
    import benchmarks as suite

    bench = fn = combo = None
    once_setup = False
    for line in sys.stdin:
        cmd, _, arg = line.strip().partition(" ")
        if cmd == "quit":
            return
        if cmd == "setup":
            name, meth, combo = json.loads(arg)
            cls = _suite_class(suite, name)
            bench = cls()
            once_setup = getattr(cls, "number", 0) == 1
            bench.setup(*combo)
            fn = getattr(bench, meth)
            t0 = time.perf_counter()
            fn(*combo)
            once = max(time.perf_counter() - t0, 1e-7)
            print(1 if once_setup else max(1, int(0.005 / once)), flush=True)
        elif cmd == "sample":
            k = int(arg)
            if once_setup:
                bench.setup(*combo)
            t0 = time.perf_counter()
            for _ in range(k):
                fn(*combo)
            print((time.perf_counter() - t0) / k, flush=True)


def _keys(names: list[str], only: list[str]) -> list[tuple[str, str, list]]:
    sys.path.insert(0, str(SUITE))
    import benchmarks as suite

    out = []
    for name in names:
        cls = _suite_class(suite, name)
        params = getattr(cls, "params", [])
        if params and not isinstance(params[0], list):
            params = [params]
        for meth in (m for m in dir(cls) if m.startswith("time_")):
            for combo in itertools.product(*params) if params else [()]:
                key = f"{name}.{meth}({', '.join(map(str, combo))})"
                if not only or any(o in key for o in only):
                    out.append((name, meth, list(combo)))
    return out


def _paired(trees: list[list[str]], names: list[str], samples: int, only: list[str]) -> None:
    """Both trees' workers alive at once, one sample each in turn (A B, B A, ...): a change
    of the machine's load falls on both alike. Prints per benchmark the medians, the
    interquartile range, and the median of the paired ratios."""
    procs = []
    for _label, src in trees:
        env = dict(os.environ, PYTHONPATH=os.path.abspath(src))
        procs.append(subprocess.Popen([sys.executable, __file__, "--serve"], env=env,
                                      stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                      text=True))

    def ask(p, msg):
        p.stdin.write(msg + "\n")
        p.stdin.flush()
        return float(p.stdout.readline())

    labels = [lb for lb, _ in trees]
    print(f"| benchmark | {labels[0]} median (IQR) | {labels[1]} median (IQR) | "
          f"{labels[1]} / {labels[0]} medians | median of paired ratios |")
    print("|---|---|---|---|---|")
    try:
        for name, meth, combo in _keys(names, only):
            ks = [int(ask(p, "setup " + json.dumps([name, meth, combo]))) for p in procs]
            k = min(ks)
            times: list[list[float]] = [[], []]
            for s in range(samples):
                order = (0, 1) if s % 2 == 0 else (1, 0)
                for i in order:
                    times[i].append(ask(procs[i], f"sample {k}"))
            q = [statistics.quantiles(t, n=4) for t in times]
            med = [statistics.median(t) for t in times]
            pr = statistics.median(b / a for a, b in zip(times[0], times[1], strict=True))
            key = f"{name}.{meth}({', '.join(map(str, combo))})"
            print(f"| {key} | {_fmt(med[0])} ({_fmt(q[0][0])}–{_fmt(q[0][2])}) | "
                  f"{_fmt(med[1])} ({_fmt(q[1][0])}–{_fmt(q[1][2])}) | "
                  f"{med[1] / med[0]:.3f} | {pr:.3f} |", flush=True)
    finally:
        for p in procs:
            p.stdin.write("quit\n")
            p.stdin.flush()
            p.wait()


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
    ap.add_argument("--bench", nargs="+", default=["Insert", "Scan", "Move", "MapperPerScan"],
                    help="classes of benchmarks.py, or module:Class of another asv_bench module")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--samples", type=int, default=15)
    ap.add_argument("--only", nargs="*", default=[],
                    help="only the benchmarks whose name (with params) contains one of these")
    ap.add_argument("--paired", action="store_true",
                    help="two trees' workers alive at once, alternating sample by sample")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--serve", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        _worker(args.bench, args.samples, args.only)
        return 0
    if args.serve:
        _serve()
        return 0
    trees = [t.split("=", 1) for t in args.tree]
    if len(trees) < 2 or any(len(t) != 2 for t in trees):
        ap.error("give at least two --tree label=path")
    if args.paired:
        if len(trees) != 2:
            ap.error("--paired takes two trees")
        for _label, src in trees:  # compile into each tree's numba cache, untimed
            _run(src, args.bench, 1, args.only)
        _paired(trees, args.bench, args.samples, args.only)
        return 0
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
