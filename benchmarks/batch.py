"""Batch mapping on Dask (issue 14): eight 60 s recordings on 1 worker against 2, with the merge
time; and a one-hour recording (36 000 URG-04LX scans) replayed, split into bag decoding and
mapping.

    python benchmarks/batch.py [--quick] [--data DIR] [--json FILE] [--only fleet|hour|overlap]
                                [--repeat N]

The recordings are simulated once (closed room, the office robot's configuration: URG-04LX
45 cm above the floor, 10 cm local and global cells), written by rosbags' writers (ROS 2
MCAP) and kept in ``--data`` (default ``/tmp/baywindow-bench-batch``). The one-hour
recording repeats one simulated minute (the robot drives a loop back to its start and
waits), stamps shifted by a minute each time. CPU times are printed beside the wall-clock
ones: on a shared machine the wall clock shows the others' load too.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import statistics
import time
from pathlib import Path as FsPath

from baywindow import Mapper, Pose2D
from baywindow.batch import Recording, map_recording, map_recordings, merge_results
from baywindow.io.bag import read_bag, write_bag
from baywindow.sim.experiments import office_robot_config
from baywindow.sim.scene import closed_room
from baywindow.sim.simulator import URG04LX, Path, Simulation

#: the realistic robot of the per-scan benchmark: URG-04LX 45 cm up, 10 cm local and global cells
CFG = office_robot_config()
T0 = 1.7e9


def _loop(seed: int) -> Path:
    side = 1.5 + 0.1 * (seed % 4)
    return Path([("forward", side), ("turn", math.pi), ("forward", side), ("turn", math.pi)],
                speed=0.3, turn_rate=0.5, wait=1.0)


def _minute(seed: int, seconds: float) -> list:
    sim = Simulation(closed_room(), CFG, _loop(seed), sensor=URG04LX(noise=0.01), seed=seed)
    return [(f.scan, f.motor_angles, f.odom_first, f.odom_last) for f in sim.frames(seconds)]


def fleet_bags(data: FsPath, n: int, seconds: float) -> list[Recording]:
    """``n`` recordings of ``seconds`` each, 40 m apart in map, an hour apart in time."""
    recs = []
    for k in range(n):
        bag = data / f"office-fleet-{k}-{seconds:g}s"
        place = Pose2D(40.0 * (k % 4), 40.0 * (k // 4), 0.3 * k)
        if not bag.exists():
            start = T0 + 3600.0 * k
            frames = [(dataclasses.replace(s, stamp=s.stamp + start), m, a, b)
                      for s, m, a, b in _minute(k, seconds)]
            write_bag(bag, frames, storage="mcap")
        recs.append(Recording(str(bag), initial_pose=place))
    return recs


def hour_bag(data: FsPath, seconds: float) -> FsPath:
    """A recording of ``seconds`` made of one simulated minute repeated."""
    bag = data / f"office-hour-{seconds:g}s"
    if bag.exists():
        return bag
    minute = _minute(0, 60.0)
    assert _loop(0).duration < 60.0  # back at the start and standing at the minute's end

    def frames():
        for k in range(int(round(seconds / 60.0))):
            for s, m, a, b in minute:
                yield dataclasses.replace(s, stamp=s.stamp + T0 + 60.0 * k), m, a, b

    write_bag(bag, frames(), storage="mcap")
    return bag


#: Seconds of each of the two short recordings the fleet benchmark's warm-up maps.
WARM_SECONDS = 5.0


def _warm(client, recs: list[Recording]) -> None:
    """Every worker maps ``recs`` (short real recordings) as :func:`map_recordings` has it
    map one — bag decoding, the scans, the integrations, the state it sends back — and this
    process merges what they sent back and runs a whole :func:`map_recordings` of them: on a
    cold numba cache every kernel a timed run uses is compiled here, not inside it (one blank
    scan left the integration and the state to the first timed run: 20 s instead of 2.3)."""
    def warm(recs: list[Recording]) -> list:
        out = [map_recording(rec, CFG) for rec in recs]
        assert all(r.ok for r in out), [r.error for r in out]
        return out

    for results in client.run(warm, recs).values():
        assert merge_results(results) is not None
    res = map_recordings(recs, CFG, client=client)
    assert not res.skipped, res.lines()


def bench_fleet(data: FsPath, n: int, seconds: float, repeat: int = 3) -> dict:
    """Both clusters started (and their workers warmed) first, then ``repeat`` runs on each,
    alternating 1 and 2 workers; the best of each (the run least disturbed by the machine's
    other load) makes the speed-up, the median of the run-by-run speed-ups beside it, and
    every run is printed with the load average before it.

    Why it varies on a shared 2-core machine: 2 workers need both cores, so any other
    process running takes a core's share from one of them and the slower one sets the wall
    clock; 1 worker finds a free core as long as the others use fewer than one. Another
    engineer's load therefore lowers the 2-worker runs far more than the 1-worker ones: the
    run-by-run figure follows the load average, the best-of figure is the machine's own."""
    import contextlib

    from distributed import Client, LocalCluster

    recs = fleet_bags(data, n, seconds)
    warm = fleet_bags(data, 2, WARM_SECONDS)
    out: dict = {"recordings": n, "seconds_each": seconds, "repeat": repeat}
    maps = {}
    with contextlib.ExitStack() as stack:
        clients = {}
        for workers in (1, 2):
            t0 = time.perf_counter()
            lc = stack.enter_context(LocalCluster(
                n_workers=workers, threads_per_worker=1, processes=True,
                dashboard_address=None, scheduler_kwargs={"dashboard_address": ":0"}))
            clients[workers] = stack.enter_context(Client(lc))
            out[f"cluster_start_{workers}_s"] = round(time.perf_counter() - t0, 2)
            _warm(clients[workers], warm)
        runs: dict[int, list] = {1: [], 2: []}
        loads: list[float] = []
        for rep in range(repeat):
            for workers in (1, 2):
                load = os.getloadavg()[0]  # the machine's other load shows in the speed-up
                loads.append(round(load, 2))
                res = map_recordings(recs, CFG, client=clients[workers])
                assert not res.skipped, res.lines()
                maps.setdefault(workers, res.global_map.get_state())
                assert res.global_map.get_state() == maps[workers]
                runs[workers].append(res)
                dec = sum(r.decode_seconds for r in res.results) / n
                mp = sum(r.map_seconds for r in res.results) / n
                print(f"run {rep + 1}, {workers} worker(s): {res.wall_seconds:.2f} s for {n} × "
                      f"{seconds:g} s, merge {res.merge_seconds * 1e3:.1f} ms; per recording "
                      f"decoding {dec:.2f} s, mapping {mp:.2f} s; load average before "
                      f"{load:.2f}", flush=True)
    assert maps[1] == maps[2], "the merged maps differ between 1 and 2 workers"
    for workers in (1, 2):
        walls = [r.wall_seconds for r in runs[workers]]
        out[f"workers_{workers}"] = {
            "wall_s": [round(w, 2) for w in walls], "best_wall_s": round(min(walls), 2),
            "merge_s": [round(r.merge_seconds, 3) for r in runs[workers]]}
    out["speedup_best"] = round(out["workers_1"]["best_wall_s"]
                                / out["workers_2"]["best_wall_s"], 2)
    out["speedup_per_run"] = [round(a.wall_seconds / b.wall_seconds, 2)
                              for a, b in zip(runs[1], runs[2], strict=True)]
    out["speedup_median"] = round(statistics.median(
        a.wall_seconds / b.wall_seconds for a, b in zip(runs[1], runs[2], strict=True)), 2)
    out["load_before_runs"] = loads
    res = runs[2][-1]
    g = res.global_map
    out["merged_tiles"] = g.tiles
    sizes = [sum(a.nbytes for a in r.state.arrays.values()) for r in res.results]
    out["state_bytes_per_recording"] = round(sum(sizes) / n)  # what a worker sends back
    print(f"speed-up 2 workers / 1, best of {repeat} each: {out['speedup_best']}× (target ≥ "
          f"1.7×; median of the runs {out['speedup_median']}×, run by run "
          f"{out['speedup_per_run']}); cluster start 1 worker "
          f"{out['cluster_start_1_s']} s, 2 workers {out['cluster_start_2_s']} s (not counted); "
          f"merged map {g.tiles} tiles, identical for 1 and 2 workers; a recording's map state "
          f"{out['state_bytes_per_recording'] / 1e3:.0f} kB on average", flush=True)
    return out


def bench_hour(data: FsPath, seconds: float) -> dict:
    """The recording replayed as a batch worker replays it (:func:`map_recording`: the bag's
    frames streamed into the Mapper, the time inside the bag reader counted as decoding, the
    rest as mapping), after a pass that only decodes."""
    bag = hour_bag(data, seconds)
    n = 0
    for _ in read_bag(bag, map_poses=True):  # the page cache and the imports warm
        n += 1
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in read_bag(bag, map_poses=True):
        pass
    decode_only = time.perf_counter() - t0
    cpu_decode = time.process_time() - c0
    m = Mapper(CFG)
    m.process(*next(iter(read_bag(bag)))[:4])  # the compiled kernels loaded
    c0 = time.process_time()
    res = map_recording(Recording(str(bag), initial_pose=Pose2D()), CFG)
    cpu_total = time.process_time() - c0
    assert res.ok, res.error
    total = res.decode_seconds + res.map_seconds
    out = {"scans": n, "recorded_s": seconds, "bag_mb": round(sum(
        f.stat().st_size for f in FsPath(bag).iterdir()) / 1e6, 1),
        "decode_only_s": round(decode_only, 2), "decode_s": round(res.decode_seconds, 2),
        "map_s": round(res.map_seconds, 2), "total_s": round(total, 2),
        "decode_us_per_scan": round(res.decode_seconds / n * 1e6, 1),
        "map_us_per_scan": round(res.map_seconds / n * 1e6, 1),
        "realtime_factor": round(seconds / total, 1),
        # CPU time (what this process got of a shared machine): decoding alone, and the
        # whole replay; mapping is their difference
        "cpu_decode_s": round(cpu_decode, 2), "cpu_total_s": round(cpu_total, 2),
        "cpu_map_s": round(cpu_total - cpu_decode, 2),
        "cpu_realtime_factor": round(seconds / cpu_total, 1)}
    print(f"{n} scans ({seconds:g} s recorded, {out['bag_mb']} MB MCAP), replayed as a batch "
          f"worker does: decoding {res.decode_seconds:.2f} s ({out['decode_us_per_scan']} "
          f"µs/scan), mapping {res.map_seconds:.2f} s ({out['map_us_per_scan']} µs/scan), "
          f"total {total:.2f} s = {out['realtime_factor']}× real time (target ≥ 300×: ≤ 12 s "
          f"for an hour); decoding alone, no mapping: {decode_only:.2f} s. CPU time: "
          f"decoding {cpu_decode:.2f} s, the whole replay {cpu_total:.2f} s "
          f"({out['cpu_realtime_factor']}× real time)", flush=True)
    return out


def bench_overlap(data: FsPath, seconds: float) -> dict:
    """Two recordings of the same room at the same place, an hour apart: the merged map
    against mapping them one after another, where both saw the same cells."""
    import numpy as np

    from baywindow.batch import merge_results

    recs = fleet_bags(data, 2, seconds)
    recs = [dataclasses.replace(r, initial_pose=Pose2D()) for r in recs]
    results = [map_recording(r, CFG) for r in recs]
    merged = merge_results(results)
    seq = None
    for r in recs:
        m = Mapper(CFG)
        if seq is not None:
            m.global_map = seq
        for k, (scan, motor, o0, o1, _mp) in enumerate(read_bag(r.path, map_poses=True)):
            m.process(scan, motor, o0, o1, map_pose=r.initial_pose if k == 0 else None)
        m.integrate()
        seq = m.global_map
    assert merged is not None and seq is not None
    from baywindow.grids import CellBox, GlobalElevationMap

    alone = [GlobalElevationMap.from_state(r.state) for r in results]
    ext = [g.extent for g in (seq, merged, *alone)]
    r0, c0 = min(e.row0 for e in ext), min(e.col0 for e in ext)
    box = CellBox(r0, c0, max(e.row0 + e.rows for e in ext) - r0,
                  max(e.col0 + e.cols for e in ext) - c0, seq.resolution)
    known = [g.layer("floor_mm", box) != -32768 for g in alone]
    both = known[0] & known[1]
    either = known[0] | known[1]
    f_m, f_s = merged.layer("floor_mm", box), seq.layer("floor_mm", box)
    o_m, o_s = merged.occupancy(box), seq.occupancy(box)
    out = {"cells_known": int(either.sum()), "cells_seen_by_both": int(both.sum()),
           "floor_equal_where_one": float(np.mean(f_m[either & ~both] == f_s[either & ~both])),
           "floor_equal_where_both": float(np.mean(f_m[both] == f_s[both])),
           "occupancy_equal_where_both": float(np.mean(o_m[both] == o_s[both])),
           "occupancy_equal_all": float(np.mean(o_m[either] == o_s[either]))}
    print(f"overlap: two {seconds:g} s recordings of one room an hour apart: {out['cells_known']}"
          f" floor cells known, {out['cells_seen_by_both']} by both; merged = one after another"
          f" on {out['floor_equal_where_one']:.1%} of the cells one saw, on "
          f"{out['floor_equal_where_both']:.1%} of those both saw (occupancy "
          f"{out['occupancy_equal_where_both']:.1%}; {out['occupancy_equal_all']:.1%} of all "
          "known)", flush=True)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="eight 10 s recordings and a 5-minute one (a check, not the figure)")
    ap.add_argument("--data", default=os.environ.get("BAYWINDOW_BENCH_DATA",
                                                     "/tmp/baywindow-bench-batch"))
    ap.add_argument("--only", choices=("fleet", "hour", "overlap"))
    ap.add_argument("--repeat", type=int, default=3, help="fleet runs on each cluster")
    ap.add_argument("--json", help="write the figures to this file")
    args = ap.parse_args()
    data = FsPath(args.data)
    data.mkdir(parents=True, exist_ok=True)
    out = {"cpus": os.cpu_count()}
    if args.only in (None, "fleet"):
        out["fleet"] = bench_fleet(data, 8, 10.0 if args.quick else 60.0, args.repeat)
    if args.only in (None, "overlap"):
        out["overlap"] = bench_overlap(data, 10.0 if args.quick else 60.0)
    if args.only in (None, "hour"):
        out["hour"] = bench_hour(data, 300.0 if args.quick else 3600.0)
    if args.json:
        FsPath(args.json).write_text(json.dumps(out, indent=1), encoding="utf-8")


if __name__ == "__main__":
    main()
