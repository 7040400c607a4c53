"""What the Foxglove live view costs the mapping, per scan.

Run: ``python benchmarks/live_view.py [--scenario office] [--seconds 30] [--rate 1]
[--rounds 2] [--scan-rate 10] [--window-rate 2] [--map-rate 1]`` (the last three: the live
view's rates, LiveView's defaults).

The scans of a simulated run are made first; then the same scans are mapped three times:
without a view, with the live server on and no viewer, and with the server on and one viewer
connected (a Foxglove WebSocket client in another process, subscribed to every channel and
reading everything, as Foxglove would). The scans go at ``--rate`` × their recorded pace (1:
the sensor's 10 scans a second, the live use; 0: as fast as possible); the time measured is
what each scan costs the mapping thread — ``Mapper.process`` plus the view's ``publish`` —
not the pacing's sleep — in wall-clock time and in the mapping thread's CPU time (which
leaves out the other processes of a shared machine). Prints a markdown table: mean and median
milliseconds per scan, the overhead against no view, the CPU overhead with and without
publish()'s own CPU time (what is left is the view's effect on ``Mapper.process``: other
threads and processes sharing the caches and cores, or noise), and what the viewer received.
Target (issue 15): the server on with one viewer costs ≤ 10 % more time per scan.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import multiprocessing as mp
import os
import platform
import statistics
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np

from baywindow import Mapper
from baywindow.sim import URG04LX, Simulation
from baywindow.sim.experiments import scenario_settings
from baywindow.viz import LiveView, Pacer


def viewer(port: int, ready, stop, result) -> None:
    """A Foxglove client: subscribe to every channel, read until told to stop."""
    import websockets

    async def run() -> None:
        counts: dict[str, int] = {}
        nbytes = 0
        topics: dict[int, str] = {}
        async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"],
                                      max_size=None) as ws:
            ready.set()
            while not stop.is_set():
                try:
                    frame = await asyncio.wait_for(ws.recv(), 0.1)
                except TimeoutError:
                    continue
                if isinstance(frame, str):
                    op = json.loads(frame)
                    if op["op"] == "advertise":
                        subs = []
                        for c in op["channels"]:
                            sid = len(topics) + 1
                            topics[sid] = c["topic"]
                            subs.append({"id": sid, "channelId": c["id"]})
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                    continue
                sid = int.from_bytes(frame[1:5], "little")
                counts[topics.get(sid, "?")] = counts.get(topics.get(sid, "?"), 0) + 1
                nbytes += len(frame)
        result.put((counts, nbytes))

    asyncio.run(run())


def map_scans(frames, config, rate: float, view: LiveView | None,
              publish_times: list[float] | None = None,
              cpu_times: list[float] | None = None,
              publish_cpu: list[float] | None = None) -> list[float]:
    """Map the frames; return each scan's wall time in the mapping thread (process and
    publish); append publish()'s alone, each scan's CPU time of the mapping thread, and
    publish()'s CPU time."""
    mapper = Mapper(config)
    pace = Pacer(rate)
    times = []
    for scan, motor, o0, o1 in frames:
        pace.wait(scan.stamp)
        c = time.thread_time()
        t = time.perf_counter()
        mapper.process(scan, motor, o0, o1)
        if view is not None:
            c1 = time.thread_time()
            t1 = time.perf_counter()
            view.publish(mapper, scan, motor)
            if publish_times is not None:
                publish_times.append(time.perf_counter() - t1)
            if publish_cpu is not None:
                publish_cpu.append(time.thread_time() - c1)
        times.append(time.perf_counter() - t)
        if cpu_times is not None:
            cpu_times.append(time.thread_time() - c)
    return times


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="office")
    ap.add_argument("--seconds", type=float, default=30.0, help="seconds of scans")
    ap.add_argument("--rate", type=float, default=1.0,
                    help="pace: × the recorded rate (0: as fast as possible)")
    ap.add_argument("--rounds", type=int, default=2, help="rounds of the three modes")
    for group, default in (("scan", 10.0), ("window", 2.0), ("map", 1.0)):
        ap.add_argument(f"--{group}-rate", type=float, default=default,
                        help=f"the live view's {group}_rate (LiveView's default: {default:g})")
    args = ap.parse_args()
    rates = {"scan_rate": args.scan_rate, "window_rate": args.window_rate,
             "map_rate": args.map_rate}
    st = scenario_settings(args.scenario)[0]
    sim = Simulation(st.scene, st.config, st.path, sensor=URG04LX(noise=st.noise))
    frames = [(f.scan, f.motor_angles, f.odom_first, f.odom_last)
              for f in sim.frames(min(args.seconds, st.duration or args.seconds))]
    map_scans(frames[:50], st.config, 0.0, None)  # compile, warm up
    modes = ("no view", "server on, no viewer", "server on, one viewer")
    times: dict[str, list[float]] = {m: [] for m in modes}
    publish: dict[str, list[float]] = {m: [] for m in modes}
    cpu: dict[str, list[float]] = {m: [] for m in modes}
    pub_cpu: dict[str, list[float]] = {m: [] for m in modes}
    got: dict[str, str] = {}
    for _round in range(args.rounds):  # the modes interleaved: the machine's load drifts
        for label in modes:
            times[label] += one_mode(label, frames, st.config, args.rate, got, publish[label],
                                     cpu[label], pub_cpu[label], rates)
    print(f"{args.scenario}: {len(frames)} scans at {args.rate:g}× the recorded rate, "
          f"{args.rounds} rounds; {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} cores, Python {platform.python_version()}, numpy {np.__version__}; "
          f"live view rates: scan {args.scan_rate:g}, window {args.window_rate:g}, "
          f"maps {args.map_rate:g} a second")
    print("| mode | mean ms/scan | median ms/scan | median vs no view | trimmed mean vs no view "
          "| publish(), mean / median | CPU ms/scan, mean | CPU vs no view "
          "| CPU of process() alone vs no view | publish()'s CPU, mean "
          "| the viewer received (last round) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    med_base = statistics.median(times["no view"])
    trim_base = trimmed(times["no view"])
    cpu_base = statistics.fmean(cpu["no view"])
    for label in modes:
        mean, med = statistics.fmean(times[label]), statistics.median(times[label])
        pub = (f"{1e3 * statistics.fmean(publish[label]):.3f} / "
               f"{1e3 * statistics.median(publish[label]):.3f}" if publish[label] else "–")
        c = statistics.fmean(cpu[label])
        pc = statistics.fmean(pub_cpu[label]) if pub_cpu[label] else 0.0
        print(f"| {label} | {1e3 * mean:.3f} | {1e3 * med:.3f} | "
              f"{100 * (med / med_base - 1):+.1f} % | "
              f"{100 * (trimmed(times[label]) / trim_base - 1):+.1f} % | {pub} | "
              f"{1e3 * c:.3f} | {100 * (c / cpu_base - 1):+.1f} % | "
              f"{100 * ((c - pc) / cpu_base - 1):+.1f} % | "
              f"{1e3 * pc:.3f} ms ({100 * pc / cpu_base:.1f} %) | {got.get(label, '–')} |")


def trimmed(values: list[float], cut: float = 0.05) -> float:
    """The mean without the slowest ``cut`` of the scans (a shared machine's preemptions)."""
    v = sorted(values)
    return statistics.fmean(v[:max(1, int(len(v) * (1.0 - cut)))])


def one_mode(label: str, frames, config, rate: float, got: dict[str, str],
             publish_times: list[float], cpu_times: list[float], publish_cpu: list[float],
             rates: dict[str, float]) -> list[float]:
    view = None if label == "no view" else LiveView(port=0, **rates)
    proc = None
    try:
        if label.endswith("one viewer"):
            assert view is not None
            ctx = mp.get_context("spawn")
            ready, stop, result = ctx.Event(), ctx.Event(), ctx.Queue()
            proc = ctx.Process(target=viewer, args=(view.port, ready, stop, result))
            proc.start()
            ready.wait(60)
            time.sleep(1.0)  # subscribed to every channel
        times = map_scans(frames, config, rate, view, publish_times, cpu_times, publish_cpu)
        if proc is not None:
            time.sleep(0.5)
            stop.set()
            counts, nbytes = result.get(timeout=30)
            proc.join(30)
            got[label] = (f"{sum(counts.values())} messages, {nbytes / 1e6:.1f} MB "
                          f"({', '.join(f'{k} {v}' for k, v in sorted(counts.items()))})")
    finally:
        if view is not None:
            view.close()
    return times


if __name__ == "__main__":
    main()
