"""The ``baywindow`` command.

Verbs:

* ``baywindow demo [SCENARIO …] [--out DIR] [--quick]`` — run the dissertation's experiments
  in the simulator, scored against ground truth: pictures, map-server occupancy maps and
  ``metrics.json`` in the output folder, and the metrics table at the end. Scenarios:
  reconstruction (the default), ceiling, rotation, navigation, hwindow, omni, or ``all``.
* ``baywindow record BAG [--scenario NAME] [--ros1]`` — record a simulated run into a ROS 2
  (or ROS 1) bag: scans, motor angle, odometry. Recording a live run needs the hardware
  adapters, which are not there yet.
* ``baywindow replay BAG [--config FILE] [--out DIR] [topics…]`` — run the Mapper on a ROS 1
  or ROS 2 bag and write the same outputs as the demo, plus the maps as map files and point
  clouds.
* ``baywindow run --hokuyo URL --can INTERFACE:CHANNEL [--node-id N] --config FILE
  [--duration S] [--emulate]`` — map live with a Hokuyo and the EPOS2 sweep motor (a
  stationary robot), and write the same outputs as the demo; ``--emulate`` runs it against the
  URG emulator and a virtual EPOS2 over the simulated closed room, faster than real time.
* ``baywindow export MAPFILE [--pcd F] [--ply F] [--map-server STEM]`` — a saved map as point
  clouds, and a global map's occupancy as a map-server pair.
* ``baywindow bench [--full]`` — speed and memory in one table, against the numpy reference,
  OctoMap and the dissertation's tables 4 and 5.
* ``baywindow config`` — print the default (or a given) configuration as YAML.

Bad files end with a one-line message naming the file and the problem, and exit code 2.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from .config import Config, ConfigError

DEFAULT_SCENARIO = "reconstruction"


def _slug(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")


def _fmt(v) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        return "nan" if v != v else f"{v:.3f}"
    return str(v)


METRIC_COLUMNS = ("surface_rms_res", "coverage", "occupancy_iou", "false_occupied",
                  "rotation_iou", "under_table_occupied", "under_table_free")


def _table(records: list[dict]) -> str:
    head = "| scenario | setting | " + " | ".join(METRIC_COLUMNS) + " | targets |"
    lines = [head, "|" + "---|" * (len(METRIC_COLUMNS) + 3)]
    for r in records:
        targets = ", ".join(f"{k} {t['op']} {t['value']:g}: {'met' if t['met'] else 'MISSED'}"
                            for k, t in r["targets"].items()) or "–"
        lines.append(f"| {r['scenario']} | {r['setting']} | "
                     + " | ".join(_fmt(r.get(c)) for c in METRIC_COLUMNS) + f" | {targets} |")
    return "\n".join(lines)


def _demo(args: argparse.Namespace) -> int:
    from .sim.experiments import SCENARIOS, run_setting, scenario_settings

    names = list(args.scenario) or [DEFAULT_SCENARIO]
    if "all" in names:
        names = list(SCENARIOS)
    for n in names:
        if n not in SCENARIOS:
            print(f"baywindow: scenario {n!r} is not one of {', '.join(SCENARIOS)}, all",
                  file=sys.stderr)
            return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    from tqdm import tqdm

    metrics_path = out / "metrics.json"
    records = []
    t_all = time.perf_counter()
    for name in names:
        for setting in scenario_settings(name, quick=args.quick):
            folder = out / name / _slug(setting.name)
            folder.mkdir(parents=True, exist_ok=True)
            total = int(round((setting.duration or 0.0) / 0.1))
            with tqdm(total=total, desc=f"{name}: {setting.name}", unit="scan",
                      leave=False, file=sys.stderr, disable=args.no_progress) as bar:
                result = run_setting(setting, progress=lambda done, _t, b=bar: b.update(
                    done - b.n))
            rec = result.record()
            records.append(rec)
            _write_outputs(result.mapper, folder, f"{name}: {setting.name}",
                           truth=result.truth_occupancy)
            (folder / "metrics.json").write_text(json.dumps(rec, indent=2))
    metrics_path.write_text(json.dumps(records, indent=2))
    print(_table(records))
    print(f"\nwrote {out}/ (pictures, occupancy.pgm/.yaml, map files, point clouds and "
          f"metrics.json per setting) in "
          f"{time.perf_counter() - t_all:.1f} s")
    return 0


def _write_outputs(mapper, folder: Path, title: str, truth=None) -> list[Path]:
    """The outputs of a run: pictures (with matplotlib), the occupancy map as a map-server
    pair, the maps as map files, the local map and the global floor as point clouds."""
    from .io import map_points, save_map, write_map_server, write_pcd, write_ply

    g = mapper.global_map
    out = list(write_map_server(g.occupancy(), g.resolution,
                                (g.x0 - g.resolution / 2, g.y0 - g.resolution / 2),
                                folder / "occupancy"))
    out.append(save_map(g, folder / "global_map.npz"))
    out.append(save_map(mapper.local, folder / "local_map.npz"))
    pts, vals = map_points(mapper.local)
    out.append(write_pcd(folder / "local.pcd", pts, vals))
    out.append(write_ply(folder / "local.ply", pts, vals))
    pts, vals = map_points(g, "floor")
    out.append(write_pcd(folder / "global_floor.pcd", pts, vals, field="height"))
    try:
        from .io import plot
        out.append(plot.plot_local(mapper.local, folder / "local.png", title=f"{title} — local"))
        out.append(plot.plot_global(g, folder / "global.png", truth=truth, pose=mapper.pose,
                                    window=6.0, title=f"{title} — global"))
    except ImportError as exc:
        print(f"baywindow: no pictures: {exc}", file=sys.stderr)
    return out


def _record(args: argparse.Namespace) -> int:
    from .io.bag import write_bag
    from .sim.experiments import SCENARIOS, scenario_settings
    from .sim.simulator import URG04LX, Simulation

    if args.scenario not in SCENARIOS:
        print(f"baywindow: scenario {args.scenario!r} is not one of {', '.join(SCENARIOS)}",
              file=sys.stderr)
        return 2
    st = scenario_settings(args.scenario, quick=args.quick)[0]
    sim = Simulation(st.scene, st.config, st.path, sensor=URG04LX(noise=st.noise))
    frames = ((f.scan, f.motor_angles, f.odom_first, f.odom_last)
              for f in sim.frames(st.duration))
    path = write_bag(args.bag, frames, ros1=args.ros1)
    print(f"recorded {args.scenario}: {st.name} into {path}")
    return 0


def _replay(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from .io.bag import BagError, BagReport, read_bag
    from .mapper import Mapper

    config = Config.from_yaml(args.config) if args.config else Config()
    report = BagReport(str(args.bag))
    mapper = Mapper(config, integrate_every=args.integrate_every)
    try:
        frames = read_bag(args.bag, scan_topic=args.scan_topic, joint_topic=args.joint_topic,
                          joint_name=args.joint_name, odom_topic=args.odom_topic, report=report)
        for scan, motor, o0, o1 in tqdm(frames, desc="replay", unit="scan", file=sys.stderr,
                                        disable=args.no_progress):
            mapper.process(scan, motor, o0, o1)
    except BagError as exc:
        print(f"baywindow: {exc}", file=sys.stderr)
        return 2
    mapper.integrate()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    written = _write_outputs(mapper, out, f"replay of {Path(args.bag).name}")
    print("\n".join(report.lines()))
    print(f"wrote {len(written)} files to {out}/")
    return 0


def _export(args: argparse.Namespace) -> int:
    from .grids import GlobalElevationMap
    from .io import MapFileError, load_map, map_points, write_map_server, write_pcd, write_ply

    try:
        m = load_map(args.mapfile)
    except MapFileError as exc:
        print(f"baywindow: {exc}", file=sys.stderr)
        return 2
    pts, vals = map_points(m)
    done = []
    if args.pcd:
        done.append(write_pcd(args.pcd, pts, vals))
    if args.ply:
        done.append(write_ply(args.ply, pts, vals))
    if args.map_server:
        if not isinstance(m, GlobalElevationMap):
            print(f"baywindow: {args.mapfile}: a {type(m).__name__} has no occupancy grid; "
                  "--map-server needs a global map", file=sys.stderr)
            return 2
        done.extend(write_map_server(m.occupancy(), m.resolution,
                                     (m.x0 - m.resolution / 2, m.y0 - m.resolution / 2),
                                     args.map_server))
    print(f"{args.mapfile}: {type(m).__name__}, {len(pts)} points"
          + "".join(f"\n  wrote {p}" for p in done))
    return 0


def _bench(args: argparse.Namespace) -> int:
    from .bench import main as bench_main

    return bench_main(quick=not args.full)


def _run(args: argparse.Namespace) -> int:
    import math

    import canopen

    from .hw.epos2 import Epos2, Epos2Error
    from .hw.hokuyo import Hokuyo, HokuyoError
    from .live import EmulatedRig, run_live
    from .motion.sweep import sweep_limits

    config = Config.from_yaml(args.config) if args.config else Config()
    rig = None
    if args.emulate:
        from .sim.scene import closed_room

        if not args.config:  # the rig's sensor sits 40 cm up, as in the demo
            config = Config.from_dict({**config.to_dict(), "sensor": {
                **config.sensor.to_dict(), "mount_z": 0.4}})
        rig = EmulatedRig(closed_room(), config, channel="baywindow-run")
        url, interface, channel, node_id = rig.url, "virtual", rig.channel, rig.node_id
    else:
        if not (args.hokuyo and args.can):
            print("baywindow: run needs --hokuyo URL and --can INTERFACE:CHANNEL (or --emulate)",
                  file=sys.stderr)
            return 2
        url, node_id = args.hokuyo, args.node_id
        interface, _, channel = args.can.partition(":")
    network = canopen.Network()
    try:
        network.connect(interface=interface, channel=channel)
        lo, hi = (math.degrees(v) for v in sweep_limits(config))
        motor = Epos2(network, node_id, limits_deg=(lo, hi), turn_time=config.motor.turn_time,
                      acceleration_deg=config.motor.acceleration)
        motor.enable()
        with Hokuyo(url) as urg:
            mapper, stats = run_live(urg, motor, config, duration=args.duration,
                                     after_scan=rig.scan_done if rig else None)
        motor.disable()
    except (HokuyoError, Epos2Error, OSError) as exc:
        print(f"baywindow: {exc}", file=sys.stderr)
        return 2
    finally:
        network.disconnect()
        if rig is not None:
            rig.close()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    written = _write_outputs(mapper, out, "live run" + (" (emulated)" if rig else ""))
    print(f"{stats.scans} scans, {stats.targets} motor targets, {mapper.points} points; "
          f"wrote {len(written)} files to {out}/")
    return 0


def _config(args: argparse.Namespace) -> int:
    import yaml

    config = Config.from_yaml(args.config) if args.config else Config()
    sys.stdout.write(yaml.safe_dump(config.to_dict(), sort_keys=False))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``baywindow`` console script."""
    parser = argparse.ArgumentParser(prog="baywindow", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="verb", required=True)
    p = sub.add_parser("demo", help="run the dissertation's experiments in the simulator")
    p.add_argument("scenario", nargs="*",
                   help="reconstruction (default), ceiling, rotation, navigation, hwindow, "
                        "omni, or all")
    p.add_argument("--out", default="out", help="output folder [out]")
    p.add_argument("--quick", action="store_true", help="shorter runs")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_demo)
    p = sub.add_parser("record", help="record a simulated run into a ROS bag")
    p.add_argument("bag", help="output: a ROS 2 bag folder, or a .bag file with --ros1")
    p.add_argument("--scenario", default="navigation", help="scenario to simulate [navigation]")
    p.add_argument("--ros1", action="store_true", help="write a ROS 1 .bag file")
    p.add_argument("--quick", action="store_true", help="the scenario's short version")
    p.set_defaults(func=_record)
    p = sub.add_parser("replay", help="map a ROS 1 or ROS 2 bag")
    p.add_argument("bag", help="a ROS 2 bag folder or a ROS 1 .bag file")
    p.add_argument("--config", help="YAML configuration (default: built-in defaults)")
    p.add_argument("--out", default="out/replay", help="output folder [out/replay]")
    p.add_argument("--scan-topic", default="/scan")
    p.add_argument("--joint-topic", default="/joint_states")
    p.add_argument("--joint-name", default="sweep_motor", help="the motor's joint [sweep_motor]")
    p.add_argument("--odom-topic", default="/odom", help="odometry; /tf is used without it")
    p.add_argument("--integrate-every", type=float, default=0.5, help="seconds [0.5]")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_replay)
    p = sub.add_parser("run", help="map live with a Hokuyo and the EPOS2 sweep motor")
    p.add_argument("--hokuyo", help="pyserial URL of the sensor (/dev/ttyACM0, socket://…)")
    p.add_argument("--can", help="python-can INTERFACE:CHANNEL of the EPOS2 (socketcan:can0)")
    p.add_argument("--node-id", type=int, default=1, help="the EPOS2's node id [1]")
    p.add_argument("--config", help="YAML configuration (default: built-in defaults)")
    p.add_argument("--duration", type=float, default=30.0, help="seconds of scans [30]")
    p.add_argument("--emulate", action="store_true", help="against the emulators")
    p.add_argument("--out", default="out/run", help="output folder [out/run]")
    p.set_defaults(func=_run)
    p = sub.add_parser("export", help="a saved map as point clouds or a map-server pair")
    p.add_argument("mapfile", help="a map file (.npz) written by baywindow")
    p.add_argument("--pcd", help="write a binary PCD file")
    p.add_argument("--ply", help="write a binary PLY file")
    p.add_argument("--map-server", help="write STEM.pgm + STEM.yaml (global maps)")
    p.set_defaults(func=_export)
    p = sub.add_parser("bench", help="measure speed and memory (about a minute)")
    p.add_argument("--full", action="store_true", help="more repetitions, a longer drive")
    p.set_defaults(func=_bench)
    p = sub.add_parser("config", help="print the (default or given) configuration as YAML")
    p.add_argument("--config", help="YAML configuration to validate and print")
    p.set_defaults(func=_config)
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except BrokenPipeError:  # e.g. piped into `head`
        return 0
    except (ConfigError, OSError, ValueError) as exc:
        print(f"baywindow: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
