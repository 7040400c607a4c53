"""The ``baywindow`` command: map with a rotating 2D LIDAR, in the simulator, from a ROS bag or
live.

Verbs:

* ``baywindow demo [SCENARIO …] [--out DIR] [--quick]`` — run the dissertation's experiments
  in the simulator, scored against ground truth: pictures, map-server occupancy maps and
  ``metrics.json`` in the output folder, and the metrics table at the end. Scenarios:
  reconstruction (the default), ceiling, rotation, navigation, hwindow, omni, or ``all``.
* ``baywindow record BAG [--scenario NAME] [--ros1] [--force]`` — record a simulated run into a
  ROS 2 (or ROS 1) bag: scans, motor angle, odometry.
* ``baywindow replay BAG [--config FILE] [--out DIR] [topics…] [--standing]`` — run the Mapper
  on a ROS 1 or ROS 2 bag and write the same outputs as the demo, plus the maps as map files
  and point clouds.
* ``baywindow run --hokuyo URL --can INTERFACE:CHANNEL [--node-id N] [--config FILE]
  [--odometry udp://HOST:PORT] [--duration S] [--emulate]`` — map live with a Hokuyo and the
  EPOS2 sweep motor, the robot's odometry from a UDP stream (standing still without it), and
  write the same outputs as the demo; ``--emulate`` runs it against the URG emulator and a
  virtual EPOS2 in the simulated closed room, faster than real time.
* ``baywindow batch BAG… --out DIR [--workers N | --scheduler ADDRESS] [--manifest FILE]`` —
  map many recordings on a Dask cluster (a local one of N worker processes, or a running
  scheduler) and merge them into one global map: a map file, a map-server pair and the
  pictures; exit code 3 when a recording was skipped (the summary says which and why).
* ``baywindow export MAPFILE [--pcd F] [--ply F] [--map-server STEM]`` — a saved map as point
  clouds, and a global map's occupancy as a map-server pair.
* ``baywindow bench [--full]`` — speed and memory in one table, against OctoMap and the
  dissertation's tables 4 and 5.
* ``baywindow config [--config FILE] [--write FILE]`` — print the default (or a given)
  configuration as YAML, or write the commented default file to edit.

``--foxglove [--port N] [--host H]`` on ``demo``, ``replay`` (and ``--rate R``, the pace),
``run`` and ``batch`` (the merged map as recordings merge) serves the run to Foxglove while it
maps, and the final maps after it until interrupted (or ``--serve-seconds S``);
``--mcap PATH`` on ``record`` and ``export`` writes an MCAP file (docs/live-view.md).

Every everyday failure (a bad file, a missing device, a missing optional extra, an output that
exists) ends with a one-line message that says what to do, and exit code 2.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import re
import shutil
import sys
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from . import __version__
from .config import Config, ConfigError
from .hw.contracts import HardwareError, ScanSource, SweepMotor, require_module
from .hw.urg04lx import SCAN_TIME

if TYPE_CHECKING:
    import canopen

DEFAULT_SCENARIO = "reconstruction"
#: the optional extra that provides each module the command may import
EXTRAS = {"canopen": "hw", "can": "hw", "serial": "hw", "rosbags": "ros",
          "matplotlib": "plot", "octomap": "bench", "distributed": "batch", "dask": "batch",
          "foxglove": "viz", "mcap": "viz"}


class CliError(Exception):
    """An everyday failure: printed as one line (with a hint), exit code 2."""

    def __init__(self, message: str, hint: str = "") -> None:
        super().__init__(message)
        self.hint = hint

    def line(self) -> str:
        return str(self) + (f" ({self.hint})" if self.hint else "")


def _kernels_cached() -> bool:
    """Whether numba's cache holds kernels of the scan conversion and of both map modules
    (a run that has mapped once compiled them), so that the first scan will not compile."""
    try:
        from numba.core.registry import CPUDispatcher

        from . import scan
        from .grids import _bay_kernels, _kernels

        for mod in (scan, _bay_kernels, _kernels):
            indexes = [getattr(getattr(obj._cache, "_cache_file", None), "_index_path", None)
                       for obj in vars(mod).values()
                       if isinstance(obj, CPUDispatcher) and obj._cache is not None]
            if not any(i is not None and Path(i).exists() for i in indexes):
                return False
        return True
    except Exception:  # numba's cache layout is not public: say nothing rather than fail
        return True


def _compile_note() -> None:
    if not _kernels_cached():
        print("baywindow: compiling kernels (first run only, about 15 s)", file=sys.stderr,
              flush=True)


class _Progress:
    """A progress bar that starts at the first completed scan, so that its rate and ETA leave
    out the first scan's kernel compilation."""

    def __init__(self, total: int | None, desc: str, disable: bool) -> None:
        self.total, self.desc, self.disable = total, desc, disable
        self.bar = None

    def __call__(self, done: int, *_ignored) -> None:
        if self.disable:
            return
        try:
            if self.bar is None:
                from tqdm import tqdm

                self.bar = tqdm(total=self.total, initial=done, desc=self.desc, unit="scan",
                                leave=False, file=sys.stderr)
            else:
                self.bar.update(done - self.bar.n)
        except (OSError, ValueError):  # stderr gone (a closed pipe): no bar, the work goes on
            self.disable = True

    def close(self) -> None:
        if self.bar is not None:
            with contextlib.suppress(OSError, ValueError):
                self.bar.close()


def _require_rosbags() -> None:
    """Before a verb writes a ROS bag: without rosbags, the error :func:`main` names the
    ``ros`` extra for (checked before anything is started or written)."""
    import importlib.util

    if importlib.util.find_spec("rosbags") is None:
        raise ModuleNotFoundError("No module named 'rosbags'", name="rosbags")


def _out_folder(path: str) -> Path:
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise CliError(f"--out {out}: is a file, not a folder", "give a folder")
    out.mkdir(parents=True, exist_ok=True)
    return out


def _load_config(path: str | None) -> Config:
    return Config.from_yaml(path) if path else Config()


def _positive_int(text: str) -> int:
    """An argparse type: a whole number ≥ 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} must be 1 or more")
    return value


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


def _nav_table(records: list[dict]) -> str:
    """The office runs' navigation figures: per setting the mean and, over several seeds, the
    range, baywindow's beside OctoMap's on the same scans where OctoMap was installed."""
    import math

    from .sim.navscore import FIGURES as NAV_COLUMNS

    def cell(values: list) -> str:
        vals = [v for v in values if v is not None and not (isinstance(v, float)
                                                            and math.isnan(v))]
        if not vals:
            return "–"
        mean = sum(vals) / len(vals)
        if len(vals) == 1:
            return f"{mean:.4f}"
        return f"{mean:.4f} ({min(vals):.4f}–{max(vals):.4f})"

    settings: dict[str, list[dict]] = {}
    for r in records:
        settings.setdefault(r["setting"], []).append(r)
    has_octo = any("octomap_false_free" in r for r in records)
    head = ["setting", "seeds", "map", *NAV_COLUMNS, "targets"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, rs in settings.items():
        met = {k: [r["targets"][k]["met"] for r in rs
                   if k in r["targets"] and r["targets"][k]["met"] is not None]
               for k in rs[0]["targets"]}
        verdict = ", ".join(f"{k} {rs[0]['targets'][k]['op']} {rs[0]['targets'][k]['value']:g}:"
                            + (f" {sum(bool(m) for m in v)}/{len(v)} met" if v else " n/a")
                            for k, v in met.items()) or "–"
        lines.append(f"| {name} | {len(rs)} | baywindow | "
                     + " | ".join(cell([r.get(c) for r in rs]) for c in NAV_COLUMNS)
                     + f" | {verdict} |")
        if has_octo:
            lines.append(f"| {name} | {len(rs)} | OctoMap | "
                         + " | ".join(cell([r.get(f"octomap_{c}") for r in rs])
                                      for c in NAV_COLUMNS) + " | – |")
    return "\n".join(lines)


def _demo(args: argparse.Namespace) -> int:
    from .sim.experiments import SCENARIOS

    names = list(args.scenario) or [DEFAULT_SCENARIO]
    if "all" in names:
        names = list(SCENARIOS)
    for n in names:
        if n not in SCENARIOS:
            raise CliError(f"scenario {n!r} is not one of {', '.join(SCENARIOS)}, all")
    out = _out_folder(args.out)
    records: list[dict] = []
    t_all = time.perf_counter()
    _compile_note()
    with _live_view(args) as view:
        last = _demo_settings(args, names, out, records, view)
        _demo_report(records, out, t_all)
        _serve_final(view, last, args)
    return 0


def _demo_report(records: list, out: Path, t_all: float) -> None:
    chapter5 = [r for r in records if r["scenario"] != "office"]
    office = [r for r in records if r["scenario"] == "office"]
    if chapter5:
        print(_table(chapter5))
    if office:
        print(("\n" if chapter5 else "") + _nav_table(office))
    print(f"\nwrote {out}/ (pictures, occupancy.pgm/.yaml, map files, point clouds and "
          f"metrics.json per setting) in "
          f"{time.perf_counter() - t_all:.1f} s")


def _demo_settings(args: argparse.Namespace, names: list[str], out: Path, records: list,
                   view) -> object:
    """Run the demo's settings (each published on ``view``, if any); return the last one's
    mapper."""
    from .sim.experiments import run_setting, scenario_settings

    metrics_path = out / "metrics.json"
    last = None
    for name in names:
        for setting in scenario_settings(name, quick=args.quick):
            seeds = range(args.seeds) if name == "office" else (0,)
            for seed in seeds:
                folder = out / name / _slug(setting.name)
                if name == "office":
                    folder = folder / f"seed-{seed}"
                folder.mkdir(parents=True, exist_ok=True)
                total = int(round((setting.duration or 0.0) / SCAN_TIME))
                label = f"{name}: {setting.name}" + (f", seed {seed}" if name == "office"
                                                      else "")
                bar = _Progress(total, label, args.no_progress)
                try:
                    result = run_setting(setting, progress=bar, seed=seed,
                                         on_scan=_on_scan(view, args))
                finally:
                    bar.close()
                last = result.mapper
                rec = result.record()
                records.append(rec)
                _write_outputs(result.mapper, folder, label, truth=result.truth_occupancy)
                (folder / "metrics.json").write_text(json.dumps(rec, indent=2))
    metrics_path.write_text(json.dumps(records, indent=2))
    return last


def _write_outputs(mapper, folder: Path, title: str, truth=None) -> list[Path]:
    """The outputs of a run: pictures (with matplotlib), the occupancy map as a map-server
    pair, the maps as map files, the local map and the global floor as point clouds.

    Every file is tried, the global map first: every other file can be made from it
    (``baywindow export``), so a disk that fills up part-way keeps the one that matters, and
    one file that cannot be written (a folder of its name in the way) costs only that file.
    The first failure is raised after the others were tried, as an ``OSError`` whose message
    also counts the files not written (a map-server pair counts two: it is written whole or
    not at all)."""
    from .io import export_map_server, map_points, save_map, write_pcd, write_ply

    g = mapper.global_map
    out: list[Path] = []
    failed: list[OSError] = []
    lost = 0  # files not written (a map-server pair is written whole or not at all)

    def attempt(write, files: int = 1) -> None:
        nonlocal lost
        try:
            made = write()
        except OSError as exc:
            failed.append(exc)
            lost += files
            return
        out.extend(made if isinstance(made, list) else [made])

    attempt(lambda: save_map(g, folder / "global_map.npz"))
    attempt(lambda: list(export_map_server(g, folder / "occupancy")), files=2)
    attempt(lambda: save_map(mapper.local, folder / "local_map.npz"))
    local_pts, local_vals = map_points(mapper.local)
    attempt(lambda: write_pcd(folder / "local.pcd", local_pts, local_vals))
    attempt(lambda: write_ply(folder / "local.ply", local_pts, local_vals))
    floor_pts, floor_vals = map_points(g, "floor")
    attempt(lambda: write_pcd(folder / "global_floor.pcd", floor_pts, floor_vals,
                              field="height"))
    try:
        from .io import plot

        attempt(lambda: plot.plot_local(mapper.local, folder / "local.png",
                                        title=f"{title} — local"))
        attempt(lambda: plot.plot_global(g, folder / "global.png", truth=truth,
                                         pose=mapper.pose, window=6.0,
                                         title=f"{title} — global"))
    except ImportError as exc:  # no matplotlib: the maps without their pictures
        print(f"baywindow: no pictures: {exc}", file=sys.stderr)
    if failed:
        first = failed[0]
        if lost == 1:
            raise first
        more = f" (and {lost - 1} more files not written)"
        if first.errno is None or first.strerror is None:
            raise OSError(f"{first}{more}") from first
        raise OSError(first.errno, first.strerror + more, first.filename) from first
    return out


# ---------------------------------------------------------------- --foxglove and --mcap
@contextlib.contextmanager
def _live_view(args: argparse.Namespace) -> Iterator[object]:
    """A Foxglove live server with ``--foxglove`` (None without), stopped on leaving."""
    if not getattr(args, "foxglove", False):
        yield None
        return
    from .viz import LiveView

    view = LiveView(args.port, args.host)
    print(f"baywindow: Foxglove live view on {view.url} (open Foxglove, 'Open connection', "
          "Foxglove WebSocket; docs/live-view.md)", file=sys.stderr, flush=True)
    try:
        yield view
    finally:
        view.close()


def _on_scan(view, args: argparse.Namespace):
    """The per-scan hook (``on_scan(mapper, scan, motor_angles)``) of one run with
    ``--foxglove``: publish on ``view``, then, when the verb has ``--rate``, wait for the next
    scan's turn at that × the recording's pace (a new pacer: each run's stamps start again).
    None without a view."""
    if view is None:
        return None
    if getattr(args, "rate", None) is None:
        return view.publish
    from .viz import Pacer

    pace = Pacer(args.rate)

    def on_scan(mapper, scan, motor_angles) -> None:
        view.publish(mapper, scan, motor_angles)
        pace.wait(scan.stamp)

    return on_scan


def _serve_final(view, mapper, args: argparse.Namespace, global_map=None) -> None:
    """After a run with ``--foxglove``: publish the final maps (the mapper's, or a merged
    ``global_map``) and keep serving them until interrupted (Ctrl-C, SIGTERM) or for
    ``--serve-seconds``."""
    if view is None or (mapper is None and global_map is None):
        return
    import signal

    if mapper is not None:
        view.publish_maps(mapper)
    # a merged global_map was published as each recording merged: the last is the final one
    seconds = args.serve_seconds
    print(f"baywindow: serving the final maps on {view.url} "
          + (f"for {seconds:g} s" if seconds is not None else "until interrupted (Ctrl-C)"),
          file=sys.stderr, flush=True)

    def stop(_signum, _frame):
        raise KeyboardInterrupt

    # SIGINT too, explicitly: a process started in the background of a shell without job
    # control inherits SIGINT ignored, and Python then never raises KeyboardInterrupt
    old_term = signal.signal(signal.SIGTERM, stop)
    old_int = signal.signal(signal.SIGINT, stop)
    try:
        end = math.inf if seconds is None else time.monotonic() + seconds
        while time.monotonic() < end:
            time.sleep(min(0.2, max(end - time.monotonic(), 0.0)))
    except KeyboardInterrupt:
        pass
    finally:
        signal.signal(signal.SIGTERM, old_term)
        signal.signal(signal.SIGINT, old_int)
    print("baywindow: live view stopped", file=sys.stderr, flush=True)


def _check_mcap_target(path: str | None) -> Path | None:
    """``--mcap PATH`` checked before anything is written: a new file in an existing folder."""
    if not path:
        return None
    target = Path(path)
    if target.exists() or target.is_symlink():
        raise CliError(f"--mcap {target}: exists already", "remove it or choose another name")
    if not target.parent.is_dir():
        raise CliError(f"--mcap {target}: folder {target.parent} does not exist",
                       "create it first")
    import importlib.util

    for mod in ("foxglove", "rosbags"):
        if importlib.util.find_spec(mod) is None:
            raise ModuleNotFoundError(f"No module named {mod!r}", name=mod)
    return target


def _add_live_options(p: argparse.ArgumentParser, pacing: bool) -> None:
    """``--foxglove`` and its options, on run, replay, demo and batch."""
    g = p.add_argument_group("live view in Foxglove (needs the viz extra; docs/live-view.md)")
    g.add_argument("--foxglove", action="store_true",
                   help="serve the scan, the bay window, the maps, the frames and the pose to "
                        "Foxglove while mapping, and the final maps after the run")
    g.add_argument("--port", type=int, default=8765, help="with --foxglove: the server's port")
    g.add_argument("--host", default="127.0.0.1",
                   help="with --foxglove: the address to listen on (0.0.0.0: every interface)")
    if pacing:
        g.add_argument("--rate", type=float, default=1.0,
                       help="with --foxglove: pace the scans at this × the recording's rate "
                            "(0: as fast as possible)")
    g.add_argument("--serve-seconds", type=float, default=None, metavar="S",
                   help="with --foxglove: serve the final maps S seconds after the run "
                        "(default: until interrupted)")


def _record(args: argparse.Namespace) -> int:
    from .io.bag import write_bag
    from .sim.experiments import SCENARIOS, scenario_settings
    from .sim.simulator import URG04LX, Simulation

    if args.scenario not in SCENARIOS:
        raise CliError(f"scenario {args.scenario!r} is not one of {', '.join(SCENARIOS)}")
    bag = Path(args.bag)
    if bag.exists() or bag.is_symlink():
        looks_like_bag = (bag.is_file() and bag.suffix == ".bag") or (
            bag.is_dir() and (bag / "metadata.yaml").exists())
        if not args.force:
            raise CliError(f"{bag}: exists already", "--force overwrites it")
        if not looks_like_bag:
            raise CliError(f"{bag}: exists and is not a ROS bag; not overwriting it even with "
                           "--force", "choose another name")
    if not bag.parent.is_dir():
        raise CliError(f"{bag}: folder {bag.parent} does not exist", "create it first")
    mcap = _check_mcap_target(args.mcap)
    _require_rosbags()
    if bag.exists():
        import shutil

        shutil.rmtree(bag) if bag.is_dir() else bag.unlink()
    st = scenario_settings(args.scenario, quick=args.quick)[0]
    sim = Simulation(st.scene, st.config, st.path, sensor=URG04LX(noise=st.noise))
    frames = ((f.scan, f.motor_angles, f.odom_first, f.odom_last)
              for f in sim.frames(st.duration))
    path = write_bag(bag, frames, ros1=args.ros1, sensor=st.config.sensor)
    print(f"recorded {args.scenario}: {st.name} into {path}")
    if mcap is not None:
        _record_mcap(path, mcap, st.config)
    return 0


def _record_mcap(bag: Path, target: Path, config: Config) -> None:
    """``record --mcap``: map the bag just written, as ``replay`` maps it, into an MCAP file
    of the live view's channels and the ROS 2 messages."""
    from .io.bag import read_bag
    from .mapper import Mapper
    from .viz import McapRecorder

    mapper = Mapper(config)
    with McapRecorder(target) as rec:
        for scan, motor, o0, o1, map_pose in read_bag(bag, map_poses=True):
            mapper.process(scan, motor, o0, o1, map_pose=map_pose)
            rec.publish(mapper, scan, motor)
        mapper.integrate()
        rec.publish_maps(mapper)
    print(f"wrote {target}: {mapper.scans} scans mapped (Foxglove channels and ROS 2 "
          "OccupancyGrid, GridMap, PointCloud2)")


def _replay(args: argparse.Namespace) -> int:
    from .io.bag import BagError, BagReport, read_bag
    from .mapper import Mapper

    config = _load_config(args.config)
    out = _out_folder(args.out)
    report = BagReport(str(args.bag))
    mapper = Mapper(config, integrate_every=args.integrate_every)
    bar = _Progress(None, "replay", args.no_progress)
    with _live_view(args) as view:
        on_scan = _on_scan(view, args)
        try:
            sensor = config.sensor
            frames = read_bag(args.bag, scan_topic=args.scan_topic,
                              joint_topic=args.joint_topic, joint_name=args.joint_name,
                              odom_topic=args.odom_topic, standing=args.standing,
                              report=report, map_poses=True,
                              mount=(sensor.mount_x, sensor.mount_y, sensor.mount_z),
                              base_frame=args.base_frame)
            first = True
            for scan, motor, o0, o1, map_pose in frames:
                if first:
                    for w in report.warnings:  # known before the first frame: say it now
                        print(f"warning: {w}", file=sys.stderr, flush=True)
                    _compile_note()
                    first = False
                mapper.process(scan, motor, o0, o1, map_pose=map_pose)
                if on_scan is not None:
                    on_scan(mapper, scan, motor)
                bar(mapper.scans)
        except BagError as exc:
            raise CliError(str(exc)) from None
        finally:
            bar.close()
        mapper.integrate()
        written = _write_outputs(mapper, out, f"replay of {Path(args.bag).name}")
        print("\n".join(report.lines(warnings=False)))
        print(f"wrote {len(written)} files to {out}/", flush=True)
        _serve_final(view, mapper, args)
    return 0


def _batch(args: argparse.Namespace) -> int:
    """``baywindow batch``: the recordings on Dask workers, their maps merged into one."""
    from .batch import ManifestError, Recording, load_manifest, map_recordings

    config = _load_config(args.config)
    recs: list[Recording] = []
    if args.manifest:
        try:
            recs = load_manifest(args.manifest)
        except ManifestError as exc:
            raise CliError(str(exc)) from None
    listed = {os.path.realpath(r.path) for r in recs}
    for bag in args.bag:  # a bag the manifest lists already is read as the manifest says
        if os.path.realpath(bag) not in listed:
            recs.append(Recording(bag, scan_topic=args.scan_topic, joint_topic=args.joint_topic,
                                  odom_topic=args.odom_topic, joint_name=args.joint_name,
                                  base_frame=args.base_frame))
            listed.add(os.path.realpath(bag))
    if not recs:
        raise CliError("no recordings", "give bags, or --manifest FILE")
    if args.workers is not None and args.scheduler:
        raise CliError("give --workers or --scheduler, not both",
                       "a running scheduler has its own workers")
    import importlib.util

    if importlib.util.find_spec("distributed") is None:
        raise ModuleNotFoundError("No module named 'distributed'", name="distributed")
    out = _out_folder(args.out)
    bar = None
    if not args.no_progress:
        from tqdm import tqdm

        bar = tqdm(total=len(recs), desc="batch", unit="recording", leave=False,
                   file=sys.stderr)

    def progress(done: int, total: int, result) -> None:
        if bar is not None:
            bar.set_postfix_str(result.recording.name + ("" if result.ok else " (skipped)"))
            bar.update(done - bar.n)

    _compile_note()
    with _live_view(args) as view:
        on_merge = None
        if view is not None:
            failed: list[str] = []

            def on_merge(gmap, merged) -> None:  # the merged map so far, and the robots' paths
                try:
                    view.publish_global_map(gmap, max(r.end for r in merged),
                                            paths={r.recording.name: r.path for r in merged})
                except Exception as exc:  # the view is not the batch's: the merge goes on
                    if not failed:
                        print(f"baywindow: live view: {type(exc).__name__}: {exc} (the batch "
                              "goes on)", file=sys.stderr, flush=True)
                    failed.append(str(exc))
        try:
            try:
                res = map_recordings(recs, config, workers=args.workers,
                                     scheduler=args.scheduler,
                                     integrate_every=args.integrate_every, progress=progress,
                                     on_merge=on_merge)
            except OSError as exc:  # no scheduler at that address
                raise CliError(f"--scheduler {args.scheduler}: cannot reach it: "
                               f"{_one_line(exc)}", "is the scheduler running?") from None
        finally:
            if bar is not None:
                bar.close()
        print("\n".join(res.lines()))
        if res.global_map is None:
            raise CliError(f"no recording could be mapped ({len(recs)} skipped); nothing "
                           "written")
        written = _write_map_outputs(res.global_map, out,
                                     f"batch of {len(res.results)} recordings")
        print(f"wrote {len(written)} files to {out}/", flush=True)
        _serve_final(view, None, args, global_map=res.global_map)
    return 3 if res.skipped else 0


def _write_map_outputs(g, folder: Path, title: str) -> list[Path]:
    """A merged global map's outputs: the map file, the occupancy as a map-server pair, the
    floor as a point cloud and (with matplotlib) the picture."""
    from .io import export_map_server, map_points, save_map, write_pcd

    out = list(export_map_server(g, folder / "occupancy"))
    out.append(save_map(g, folder / "global_map.npz"))
    pts, vals = map_points(g, "floor")
    out.append(write_pcd(folder / "global_floor.pcd", pts, vals, field="height"))
    try:
        from .io import plot
        out.append(plot.plot_global(g, folder / "global.png", title=f"{title} — global"))
    except ImportError as exc:
        print(f"baywindow: no pictures: {exc}", file=sys.stderr)
    return out


def _export(args: argparse.Namespace) -> int:
    from .grids.tiles import CellBox
    from .io import MapFileError, export_map_server, load_map, map_points, write_pcd, write_ply
    from .io._atomic import with_suffix_added

    targets = [Path(p) for p in (args.pcd, args.ply) if p]
    if args.map_server:
        stem = Path(args.map_server)
        targets += [with_suffix_added(stem, ".pgm", ".yaml"),
                    with_suffix_added(stem, ".yaml", ".pgm")]
    if not targets and not args.mcap:
        raise CliError(f"{args.mapfile}: nothing to write",
                       "give --pcd, --ply, --map-server or --mcap")
    try:
        m = load_map(args.mapfile)
    except MapFileError as exc:
        raise CliError(str(exc)) from None
    # everything is checked before anything is written
    if args.map_server and m.kind != "global":
        raise CliError(f"{args.mapfile}: a {type(m).__name__} has no occupancy grid; "
                       "--map-server needs a global map (global_map.npz)")
    box = None
    if args.box is not None:
        if not args.map_server:
            raise CliError("--box is the map-server export's box", "give --map-server too")
        x0, y0, x1, y1 = args.box
        try:
            box = CellBox.around(x0, y0, x1, y1, m.resolution)
        except ValueError as exc:
            raise CliError(f"--box {x0} {y0} {x1} {y1}: {exc}") from None
    for t in targets:
        if not t.parent.is_dir():
            raise CliError(f"{t}: folder {t.parent} does not exist", "create it first")
        if t.is_dir():
            raise CliError(f"{t}: is a folder", "give a file name")
    mcap = _check_mcap_target(args.mcap)
    if mcap is not None and m.kind not in ("global", "bay_window"):
        raise CliError(f"{args.mapfile}: a {type(m).__name__}: --mcap writes a global map "
                       "or a bay window")
    pts, vals = map_points(m)
    done = []
    if mcap is not None:
        done.append(_export_mcap(m, mcap))
    if args.pcd:
        done.append(write_pcd(args.pcd, pts, vals))
    if args.ply:
        done.append(write_ply(args.ply, pts, vals))
    if args.map_server:
        done.extend(export_map_server(m, args.map_server, box))
    print(f"{args.mapfile}: {type(m).__name__}, {len(pts)} points"
          + "".join(f"\n  wrote {p}" for p in done))
    return 0


def _export_mcap(m, target: Path) -> Path:
    """``export --mcap``: a saved global map's grids (and ``OccupancyGrid``, ``GridMap``) or a
    bay window's cells and panes (and ``PointCloud2``), one message each, at time 0."""
    from .viz import McapRecorder

    with McapRecorder(target) as rec:
        if m.kind == "global":
            rec.publisher.publish_global_map(m)
        else:
            rec.publisher.publish_local_map(m)
    return target


def _bench(args: argparse.Namespace) -> int:
    from .bench import main as bench_main

    return bench_main(quick=not args.full)


#: the device libraries whose exceptions a driver may let through, by the device they serve
_DEVICE_LIBRARIES = {"serial": "scan source", "canopen": "sweep motor", "can": "sweep motor"}


def _hardware_error(exc: BaseException) -> bool:
    """Whether ``exc`` comes from a device: a :class:`~baywindow.hw.HardwareError`, or an
    exception of canopen, python-can or pyserial that a driver let through."""
    return isinstance(exc, HardwareError) or _library_role(exc) is not None


def _library_role(exc: BaseException) -> str | None:
    """The device (``"scan source"``, ``"sweep motor"``) whose library raised ``exc``."""
    return _DEVICE_LIBRARIES.get((type(exc).__module__ or "").split(".")[0])


def _one_line(exc: BaseException) -> str:
    text = str(exc)
    return text.splitlines()[0] if text.strip() else type(exc).__name__


@contextlib.contextmanager
def _sweep_motor(network: canopen.Network, node_id: int, config: Config) -> Iterator[SweepMotor]:
    """The EPOS2 at ``node_id`` on ``network``, enabled for the sweep of ``config``; disabled
    again on leaving (after a failure too, as far as the drive still answers)."""
    import math

    from .hw.epos2 import Epos2
    from .motion.sweep import sweep_limits

    lo, hi = (math.degrees(v) for v in sweep_limits(config))
    motor = Epos2(network, node_id, limits_deg=(lo, hi), turn_time=config.motor.turn_time,
                  acceleration_deg=config.motor.acceleration)
    motor.enable()
    try:
        yield motor
    except BaseException:
        with contextlib.suppress(HardwareError):
            motor.disable()
        raise
    motor.disable()


def _scan_source(url: str) -> contextlib.AbstractContextManager[ScanSource]:
    """The Hokuyo at the pyserial URL ``url``, started (closed on leaving)."""
    from .hw.hokuyo import Hokuyo

    return Hokuyo(url)


class _StopRequest:
    """SIGINT (Ctrl-C) and SIGTERM during a live run. The first ends the run after the scan
    being mapped, as if its duration were up: the maps are written. A second one aborts
    (``KeyboardInterrupt``) — never inside the Mapper's ``process`` or ``integrate`` (while
    :attr:`busy`, it waits for the call to end), so the global map is whole and is saved
    before the process ends. Installed only in the main thread (where Python runs signal
    handlers)."""

    def __init__(self) -> None:
        #: "Ctrl-C" or "SIGTERM" once a signal asked the run to stop, else None.
        self.signal_name: str | None = None
        #: How deep the run is in calls a signal must not cut (the Mapper's that change the
        #: maps, the devices' and the recorder's clean-up): a second signal then waits.
        self.busy = 0
        #: A second signal came while busy: abort when the call ends.
        self.deferred = False

    def requested(self) -> bool:
        return self.signal_name is not None

    @contextlib.contextmanager
    def holding(self) -> Iterator[None]:
        """A call a second signal must not cut in two: it aborts when the call ends."""
        self.busy += 1
        try:
            yield
        finally:
            self.busy -= 1
        if self.deferred and not self.busy:
            raise KeyboardInterrupt

    @contextlib.contextmanager
    def installed(self) -> Iterator[None]:
        import signal
        import threading

        if threading.current_thread() is not threading.main_thread():
            yield
            return

        def handler(signum: int, _frame: object) -> None:
            if self.signal_name is not None:
                if self.busy:
                    self.deferred = True
                    return
                raise KeyboardInterrupt
            self.signal_name = "Ctrl-C" if signum == signal.SIGINT else "SIGTERM"
            try:  # (stderr may be a pipe the same Ctrl-C closed: `run ... 2>&1 | tee log`)
                print(f"\nbaywindow: {self.signal_name}: stopping after this scan and writing "
                      "the maps (again to abort, with only the global map written)",
                      file=sys.stderr, flush=True)
            except (OSError, ValueError):
                pass

        old = {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)}
        try:
            yield
        finally:
            for sig, h in old.items():
                signal.signal(sig, h)


class _Checkpoints:
    """The global map saved to ``path`` every ``every`` seconds of scan time during a live run
    (none with 0), so that a crash, a ``kill -9`` or a power cut keeps it.

    The mapping thread only copies the map's state (``get_state()``, milliseconds); a thread
    compresses and writes it, so a building-sized map (a fifth of a second to save) does not
    hold up the scans. :func:`save_map` writes a temporary file and renames it over the old
    one: a reader sees the previous checkpoint or the new one, never a part. A checkpoint
    holds the global map as the last integration left it (the window's readings of at most
    ``integrate_every`` seconds are not in it yet); one that is due while the last is still
    being written waits for the next turn. A save that fails (a full disk) is said once and
    the run goes on. :meth:`finish` waits for the last write (before the run's own files)."""

    def __init__(self, path: Path, every: float, save) -> None:
        self.path, self.every, self._save = path, every, save
        self._next: float | None = None
        self._thread = None
        self._error: Exception | None = None
        self.written = 0
        self.failed = 0

    def after_scan(self, mapper, stamp: float) -> None:
        self._report()
        if self.every <= 0.0:
            return
        if self._next is None:
            self._next = stamp + self.every
            return
        if stamp < self._next or (self._thread is not None and self._thread.is_alive()):
            return
        import threading

        self._next = stamp + self.every
        state = mapper.global_map.get_state()  # a copy: the map goes on changing
        # not a daemon: an abort waits for the rename rather than leave a temporary file
        self._thread = threading.Thread(target=self._write, args=(state,),
                                        name="baywindow-checkpoint")
        self._thread.start()

    def _write(self, state) -> None:
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)  # removed while mapping
            self._save(state, self.path)
        except Exception as exc:  # said on the mapping thread (a thread's would be a traceback)
            self._error = exc
        else:
            self.written += 1

    def _report(self) -> None:
        exc, self._error = self._error, None
        if exc is None:
            return
        if not self.failed:
            print(f"baywindow: checkpoint {self.path}: {exc} (mapping goes on; the maps are "
                  "written again at the end)", file=sys.stderr, flush=True)
        self.failed += 1

    def finish(self) -> None:
        if self._thread is not None and self._thread.is_alive():  # (not started: an abort)
            self._thread.join()
        self._report()


def _guarded_mapper(config: Config, stop: _StopRequest):
    """A :class:`~baywindow.Mapper` whose ``process`` and ``integrate`` a second signal does
    not interrupt (:class:`_StopRequest`): it aborts right after the call instead."""
    from .mapper import Mapper

    class _GuardedMapper(Mapper):
        def process(self, *args, **kwargs):  # type: ignore[no-untyped-def]
            return self._guarded(super().process, *args, **kwargs)

        def integrate(self, *args, **kwargs):  # type: ignore[no-untyped-def]
            return self._guarded(super().integrate, *args, **kwargs)

        def _guarded(self, call, *args, **kwargs):  # type: ignore[no-untyped-def]
            with stop.holding():  # (nested: process calls integrate)
                return call(*args, **kwargs)

    return _GuardedMapper(config)


class _Recording:
    """``run --record``'s :class:`~baywindow.io.bag.BagRecorder`, whose failure (a full disk)
    ends the recording, said once, and not the run: the maps matter more than the bag."""

    def __init__(self, recorder) -> None:
        self._rec = recorder
        self.failed: OSError | None = None

    @property
    def frames(self) -> int:
        return int(self._rec.frames)

    def write(self, *args) -> None:
        if self.failed is not None:
            return
        try:
            self._rec.write(*args)
        except OSError as exc:
            self.failed = exc
            print(f"baywindow: --record {self._rec.path}: {_one_line(exc)}; the recording "
                  "stops here, the mapping goes on", file=sys.stderr, flush=True)

    def close(self) -> None:
        try:
            self._rec.close()
        except OSError as exc:
            if self.failed is None:
                self.failed = exc
                print(f"baywindow: --record {self._rec.path}: cannot finish it: "
                      f"{_one_line(exc)}", file=sys.stderr, flush=True)


@contextlib.contextmanager
def _abort_note(out: Path, checkpoints: _Checkpoints, mapper, save) -> Iterator[None]:
    """When a second signal aborts a live run: the global map saved (whole: the abort comes
    between the Mapper's calls) where the checkpoints go, and what is left said."""
    try:
        yield
    except KeyboardInterrupt:
        checkpoints.finish()
        if mapper.scans:
            try:  # a third signal: the old file stays (the write is atomic)
                checkpoints.path.parent.mkdir(parents=True, exist_ok=True)
                save(mapper.global_map, checkpoints.path)
                mapper.config.to_yaml(out / "config.yaml")
                kept = (f"only the global map was written, to {checkpoints.path} (as the "
                        "last integration left it), and config.yaml beside it")
            except OSError as exc:
                kept = f"the global map could not be written either: {_one_line(exc)}"
        else:
            kept = "nothing was mapped"
        with contextlib.suppress(OSError, ValueError):
            print(f"baywindow: aborted: {kept}; the other files were not written to {out}/",
                  file=sys.stderr, flush=True)
        raise


def _run(args: argparse.Namespace) -> int:
    with _live_view(args) as view:
        return _run_mapping(args, view)


def _run_mapping(args: argparse.Namespace, view) -> int:
    canopen = require_module("canopen", "baywindow run")
    for mod in ("can", "serial"):
        require_module(mod, "baywindow run")

    from .live import EmulatedRig, LiveStats, OdometryError, open_odometry, run_live

    config = _load_config(args.config)
    if args.emulate and not args.config:  # the rig's sensor sits 40 cm up, as in the demo
        config = Config.from_dict({**config.to_dict(), "sensor": {
            **config.sensor.to_dict(), "mount_z": 0.4}})
    if args.integrate_every is not None:
        config = Config.from_dict({**config.to_dict(), "global_map": {
            **config.global_map.to_dict(), "integrate_every": args.integrate_every}})
    if not args.emulate and not (args.hokuyo and args.can):
        raise CliError("run needs --hokuyo URL and --can INTERFACE:CHANNEL",
                       "or --emulate to try it against the emulators")
    if not args.emulate:
        interface, sep, channel = args.can.partition(":")
        if not sep or not interface or not channel:
            raise CliError(f"--can {args.can}: expected INTERFACE:CHANNEL",
                           "e.g. socketcan:can0")
    if not args.duration > 0.0:  # (NaN fails it too); inf: until stopped
        raise CliError(f"--duration {args.duration}: expected seconds > 0",
                       "inf maps until Ctrl-C")
    if not (math.isfinite(args.checkpoint) and args.checkpoint >= 0.0):
        raise CliError(f"--checkpoint {args.checkpoint}: expected seconds ≥ 0",
                       "0 writes the maps only at the end")
    record = None
    if args.record:
        _require_rosbags()
        record = Path(args.record)
        if record.exists():
            raise CliError(f"--record {record}: exists already",
                           "remove it or give another folder")
    out = _out_folder(args.out)
    odometry = None
    if args.odometry:
        try:
            odometry = open_odometry(args.odometry, clock="run" if args.emulate else "host")
        except OdometryError as exc:
            raise CliError(str(exc)) from None
        if args.emulate and odometry.clock != "run":
            # the emulated robot drives the stream at run seconds (EmulatedRig's trajectory):
            # host-clock samples would all lie after them and leave it standing at the first
            odometry.close()
            raise CliError(f"{args.odometry}: --emulate drives the emulated robot on the run "
                           "clock (t in seconds since the first scan); clock=host is for "
                           "hardware", "drop ?clock=host, see docs/odometry.md")
        print(f"baywindow: odometry: listening on {odometry.url} ({odometry.clock} clock)",
              file=sys.stderr, flush=True)
    import logging

    for name in ("canopen", "can"):  # their warnings would be a second line; the error says it
        logging.getLogger(name).setLevel(logging.CRITICAL)
    from .io import save_map
    from .mapper import Mapper

    rig = network = recorder = None
    url, node_id = args.hokuyo, args.node_id
    interface, _, channel = (args.can or "virtual:").partition(":")
    bar = _Progress(int(args.duration / SCAN_TIME) + 1 if math.isfinite(args.duration)
                    else None, "run", args.no_progress)
    # the run's maps belong to this function: what was mapped before a failure is kept
    stop = _StopRequest()
    mapper, stats = _guarded_mapper(config, stop), LiveStats()
    view_hook = _on_scan(view, args)
    checkpoints = _Checkpoints(out / "global_map.npz", args.checkpoint, save_map)

    def on_scan(m: Mapper, scan, motor_angles) -> None:
        if view_hook is not None:
            view_hook(m, scan, motor_angles)
        checkpoints.after_scan(m, scan.stamp)

    # signals end the run, or abort it, from here to the last file written
    with stop.installed(), _abort_note(out, checkpoints, mapper, save_map):
        failure: Exception | None = None
        try:
            if args.emulate:
                from .sim.scene import closed_room

                rig = EmulatedRig(closed_room(), config,
                                  channel=f"baywindow-run-{os.getpid()}",
                                  trajectory=odometry.pose if odometry else None)
                url, interface, channel, node_id = (rig.url, "virtual", rig.channel,
                                                    rig.node_id)
            network = canopen.Network()
            try:
                network.connect(interface=interface, channel=channel)
            except Exception as exc:
                raise CliError(f"CAN bus {interface}:{channel}: cannot open it: {exc}",
                               "is the adapter plugged in and the interface up? e.g. ip link "
                               "set can0 up type can bitrate 1000000") from None
            with _sweep_motor(network, node_id, config) as motor:
                _compile_note()
                with _scan_source(url) as scanner:
                    if record is not None:
                        from .io.bag import BagRecorder

                        recorder = _Recording(BagRecorder(record, storage="mcap",
                                                          sensor=config.sensor))
                    run_live(scanner, motor, config, duration=args.duration,
                             odometry=odometry, progress=bar,
                             after_scan=rig.scan_done if rig else None, on_scan=on_scan,
                             mapper=mapper, stats=stats, should_stop=stop.requested,
                             recorder=recorder)
        except Exception as exc:
            if isinstance(exc, ModuleNotFoundError) or not _hardware_error(exc):
                raise  # a missing extra is main's to say
            role = getattr(exc, "role", None) or _library_role(exc)
            where = {"scan source": f"Hokuyo {url}",
                     "sweep motor": f"EPOS2 node {node_id} on {interface}:{channel}"}.get(
                         role or "", "hardware")
            # the driver's message often names the device itself: say it once
            said = _one_line(exc)
            for prefix in (f"{url}: ", f"EPOS2 node {node_id} "):
                if said.startswith(prefix):
                    said = said[len(prefix):]
            failure = CliError(f"{where}: {said}", "check the device's cable and power"
                               if mapper.scans else "check the device's cable, power and "
                               "settings; --emulate tries the same run without devices")
        finally:
            with stop.holding():  # a second signal waits for the clean-up: a finished bag
                bar.close()
                if recorder is not None:
                    recorder.close()  # a complete bag, however the run ended
                    if recorder.frames == 0 and record is not None:
                        shutil.rmtree(record, ignore_errors=True)  # ours, empty: not kept
                for closing in (network.disconnect if network is not None else None,
                                rig.close if rig is not None else None,
                                odometry.close if odometry is not None else None):
                    if closing is not None:
                        with contextlib.suppress(Exception):  # each of them, whatever
                            closing()
        checkpoints.finish()  # its last write, before the run's own files
        if failure is not None and mapper.scans == 0:
            raise failure  # nothing was mapped: nothing to keep
        if failure is not None:
            mapper.integrate()  # run_live's last integration, which the failure skipped
        written = _write_run_outputs(mapper, config, out, checkpoints,
                                     "live run" + (" (emulated)" if rig else ""))
        print(odometry.summary() if odometry is not None
              else "odometry: none (no --odometry): the robot was taken as standing still")
        skipped = (f" ({stats.skipped} not mapped: no odometry pose for them)" if stats.skipped
                   else "")
        ended = (f"stopped by {stop.signal_name} after " if stop.signal_name
                 else "stopped by the failure below after " if failure is not None else "")
        print(f"{ended}{stats.scans} scans{skipped}, {stats.targets} motor targets, "
              f"{mapper.points} points; wrote {len(written)} files to {out}/"
              + (f"; {checkpoints.written} checkpoints" if checkpoints.written else ""),
              flush=True)
        if recorder is not None and recorder.failed is None and recorder.frames:
            print(f"recorded {recorder.frames} scans into {record}/ (baywindow replay "
                  f"{record} --config {out / 'config.yaml'} maps them to the same maps)",
                  flush=True)
        elif recorder is not None and recorder.failed is not None:
            print(f"recorded {recorder.frames} scans into {record}/ before the recording "
                  f"failed: {_one_line(recorder.failed)}", flush=True)
        if failure is not None:
            raise CliError(f"{failure}; the maps of the {mapper.scans} scans mapped before it "
                           f"are in {out}/", failure.hint)
        if recorder is not None and recorder.failed is not None:  # asked for, not done
            raise CliError(f"--record {record}: the recording stopped after {recorder.frames} "
                           f"scans ({_one_line(recorder.failed)}); the maps of all "
                           f"{mapper.scans} are in {out}/")
    if stop.signal_name == "SIGTERM":  # a service stopped: nobody is left to stop the server
        if view is not None:
            print("baywindow: not serving the final maps: the run was stopped by SIGTERM",
                  file=sys.stderr, flush=True)
        return 0
    _serve_final(view, mapper, args)
    return 0


def _write_run_outputs(mapper, config: Config, out: Path, checkpoints: _Checkpoints,
                       title: str) -> list[Path]:
    """A live run's files: the outputs, and the configuration it mapped with (with
    ``--emulate``'s mount and ``--integrate-every``: what ``baywindow replay --config`` of a
    ``--record`` bag needs to map it the same); the folder made again if it went while
    mapping; a failed write one line naming the file."""
    if not out.is_dir():  # removed while mapping (a clean-up, a re-plugged stick)
        with contextlib.suppress(OSError, ValueError):  # (stderr a closed pipe: the maps first)
            print(f"baywindow: {out}/ is gone: made again for the maps", file=sys.stderr)
    failure: OSError | None = None
    written: list[Path] = []
    try:
        out.mkdir(parents=True, exist_ok=True)
        written = _write_outputs(mapper, out, title)
    except OSError as exc:
        failure = exc
    try:  # also when a map failed: a --record bag's replay needs it
        config.to_yaml(out / "config.yaml")
        written.append(out / "config.yaml")
    except OSError as exc:
        failure = failure or exc
    if failure is not None:
        kept = (f"the last checkpoint, {checkpoints.written} written, is {checkpoints.path} "
                "if it is still there" if checkpoints.written else "no checkpoint was written")
        raise CliError(f"the maps of {mapper.scans} scans could not all be written to "
                       f"{out}/: {_one_line(failure)}", kept) from None
    return written


def _config(args: argparse.Namespace) -> int:
    from .config import default_yaml_text

    if args.write:
        if args.config:
            raise CliError("--write writes the commented default file; give --config or "
                           "--write, not both", "copy your own file instead")
        target = Path(args.write)
        if target.exists() and not args.force:
            raise CliError(f"{target}: exists already", "--force overwrites it")
        if not target.parent.is_dir():
            raise CliError(f"{target}: folder {target.parent} does not exist",
                           "create it first")
        target.write_text(default_yaml_text(), encoding="utf-8")
        print(f"wrote the default configuration to {target}: set the sensor mount "
              "(sensor.mount_x/y/z) for your robot, then pass it with --config")
        return 0
    import yaml

    config = _load_config(args.config)
    sys.stdout.write(yaml.safe_dump(config.to_dict(), sort_keys=False))
    return 0


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Keeps the descriptions' line breaks and shows every option's default (leaving out the
    defaults that say nothing: none, false, empty); for the examples' scripts too."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if ("%(default)" not in text and action.default not in (None, False, [],
                                                                 argparse.SUPPRESS)
                and (action.option_strings or action.nargs in ("?", "*"))):
            text += " (default: %(default)s)"
        return text


class _Parser(argparse.ArgumentParser):
    """Usage errors as one line, exit code 2."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="baywindow", formatter_class=HelpFormatter,
                     description="Sliding bay window 3D mapping for rotating 2D LIDARs: in the "
                                 "simulator, from ROS bags, or live.",
                     epilog="Run 'baywindow VERB --help' for a verb's options. Start with "
                            "'baywindow demo --quick'.")
    parser.add_argument("--version", action="version", version=f"baywindow {__version__}")
    sub = parser.add_subparsers(dest="verb", metavar="VERB", title="verbs",
                                parser_class=_Parser)

    def verb(name: str, text: str, description: str = "") -> argparse.ArgumentParser:
        return sub.add_parser(name, help=text, description=description or text[0].upper()
                              + text[1:] + ".", formatter_class=HelpFormatter)

    p = verb("demo", "run the dissertation's experiments in the simulator, scored against "
             "ground truth")
    p.add_argument("scenario", nargs="*",
                   help="reconstruction (default), ceiling, rotation, navigation, hwindow, "
                        "omni, office (a realistic robot driving through an office, scored "
                        "for navigation beside OctoMap), or all")
    p.add_argument("--out", default="out", help="output folder (created if missing)")
    p.add_argument("--quick", action="store_true", help="shorter runs")
    p.add_argument("--seeds", type=_positive_int, default=1,
                   help="office scenario: run seeds 0 … N−1 (scene offsets, noise) "
                        "(default: %(default)s)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    _add_live_options(p, pacing=True)
    p.set_defaults(func=_demo)
    p = verb("record", "record a simulated run into a ROS bag")
    p.add_argument("bag", help="output: a ROS 2 bag folder, or a .bag file with --ros1")
    p.add_argument("--scenario", default="navigation", help="scenario to simulate")
    p.add_argument("--ros1", action="store_true", help="write a ROS 1 .bag file")
    p.add_argument("--quick", action="store_true", help="the scenario's short version")
    p.add_argument("--force", action="store_true", help="overwrite an existing bag")
    p.add_argument("--mcap", metavar="PATH",
                   help="also map the recording into an MCAP file: the live view's channels "
                        "and ROS 2 OccupancyGrid, GridMap, PointCloud2 (viz and ros extras)")
    p.set_defaults(func=_record)
    p = verb("replay", "map a ROS 1 or ROS 2 bag: scans, the motor's joint and odometry")
    p.add_argument("bag", help="a ROS 2 bag folder (or its .mcap or .db3 file) or a ROS 1 "
                               ".bag file")
    p.add_argument("--config", help="YAML configuration (default: the built-in defaults, "
                                    "see 'baywindow config')")
    p.add_argument("--out", default="out/replay", help="output folder (created if missing)")
    p.add_argument("--scan-topic", default="/scan", help="sensor_msgs/LaserScan topic")
    p.add_argument("--joint-topic", default="/joint_states",
                   help="sensor_msgs/JointState topic with the sweep motor's angle")
    p.add_argument("--joint-name", default="sweep_motor",
                   help="the sweep motor's joint in those messages (an error lists the bag's "
                        "joints when it is not there)")
    p.add_argument("--odom-topic", default="/odom",
                   help="nav_msgs/Odometry topic; without it, odom → … → base_link on /tf")
    p.add_argument("--base-frame", default="base_link",
                   help="the robot's frame on /tf (base_footprint on a tree without "
                        "base_link)")
    p.add_argument("--standing", action="store_true",
                   help="the robot stood still: map a bag that has no odometry")
    p.add_argument("--integrate-every", type=float, default=None,
                   help="seconds between integrations into the global map (default: "
                        "global_map.integrate_every of the configuration, 0.5; with "
                        "clearing: window, 0 on a moving robot clears more floor)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    _add_live_options(p, pacing=True)
    p.set_defaults(func=_replay)
    p = verb("batch", "map many recordings on a Dask cluster and merge them into one map",
             "Map ROS 1 and ROS 2 (sqlite3, MCAP) recordings on Dask workers — a local cluster "
             "of --workers processes, or a running one at --scheduler — and merge their global "
             "maps into one (docs/batch.md). A recording is placed in map by its /tf "
             "map → odom, or by its initial pose from --manifest. Exit code 0, 3 when some "
             "recording was skipped (listed with the reason), 2 when none could be mapped. "
             "Needs the batch extra: pip install \"baywindow[batch]\".")
    p.add_argument("bag", nargs="*", help="ROS 2 bag folders, .mcap/.db3 files or ROS 1 .bag "
                                          "files (placed by their /tf map → odom)")
    p.add_argument("--manifest", metavar="FILE",
                   help="YAML list of recordings: path, initial_pose [x, y, yaw], topics, "
                        "joint (docs/batch.md)")
    p.add_argument("--out", default="out/batch", help="output folder (created if missing)")
    p.add_argument("--workers", type=_positive_int, default=None,
                   help="start a local Dask cluster of N single-threaded worker processes "
                        "(default: 1)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="use the running Dask scheduler at ADDRESS (tcp://host:8786); its "
                        "workers need baywindow installed")
    p.add_argument("--config", help="YAML configuration, one for every recording")
    p.add_argument("--scan-topic", default="/scan", help="sensor_msgs/LaserScan topic")
    p.add_argument("--joint-topic", default="/joint_states",
                   help="sensor_msgs/JointState topic with the sweep motor's angle")
    p.add_argument("--joint-name", default="sweep_motor", help="the sweep motor's joint")
    p.add_argument("--odom-topic", default="/odom",
                   help="nav_msgs/Odometry topic; without it, odom → … → base_link on /tf")
    p.add_argument("--base-frame", default="base_link",
                   help="the robot's frame on /tf (base_footprint on a tree without "
                        "base_link)")
    p.add_argument("--integrate-every", type=float, default=None,
                   help="seconds between integrations into the global map (default: the "
                        "configuration's, 0.5)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    _add_live_options(p, pacing=False)
    p.set_defaults(func=_batch)
    p = verb("run", "map live with a Hokuyo and the EPOS2 sweep motor (or --emulate)",
             "Map live with a Hokuyo URG and the EPOS2 sweep motor, the robot's odometry from "
             "a UDP stream of 't x y yaw' lines (the robot standing still without it), and "
             "write the maps to --out. Needs the hw extra: pip install \"baywindow[hw]\".")
    p.add_argument("--hokuyo", help="pyserial URL of the sensor (/dev/ttyACM0, socket://…)")
    p.add_argument("--can", help="python-can INTERFACE:CHANNEL of the EPOS2 (socketcan:can0)")
    p.add_argument("--node-id", type=int, default=1, help="the EPOS2's CANopen node id")
    p.add_argument("--config", help="YAML configuration (default: the built-in defaults; "
                                    "set your sensor mount)")
    p.add_argument("--odometry", metavar="URL",
                   help="odometry source: udp://HOST:PORT receiving 't x y yaw' lines "
                        "(options ?clock=host|run&wait=S&hold=S; docs/odometry.md)")
    p.add_argument("--integrate-every", type=float, default=None,
                   help="seconds between integrations into the global map (default: "
                        "global_map.integrate_every of the configuration, 0.5)")
    p.add_argument("--duration", type=float, default=30.0,
                   help="seconds of scans (inf: until Ctrl-C or SIGTERM, which end the run "
                        "and write the maps)")
    p.add_argument("--emulate", action="store_true",
                   help="against the URG emulator and a virtual EPOS2 in a simulated room "
                        "(odometry then drives the emulated robot, clock=run)")
    p.add_argument("--out", default="out/run", help="output folder (created if missing)")
    p.add_argument("--checkpoint", type=float, default=60.0, metavar="S",
                   help="write the global map to OUT/global_map.npz every S seconds of scans "
                        "while mapping, so that a crash or a power cut keeps it (0: only at "
                        "the end)")
    p.add_argument("--record", metavar="BAG",
                   help="also record the run's scans, motor angles and odometry into a ROS 2 "
                        "bag folder (MCAP storage; ros extra) that 'baywindow replay' maps to "
                        "the same maps")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    _add_live_options(p, pacing=False)
    p.set_defaults(func=_run)
    p = verb("export", "a saved map as point clouds or a map-server pair")
    p.add_argument("mapfile", help="a map file (.npz) written by baywindow")
    p.add_argument("--pcd", help="write a binary PCD file")
    p.add_argument("--ply", help="write a binary PLY file")
    p.add_argument("--map-server", metavar="STEM",
                   help="write STEM.pgm + STEM.yaml (global maps only): the known extent, or "
                        "--box")
    p.add_argument("--box", nargs=4, type=float, metavar=("XMIN", "YMIN", "XMAX", "YMAX"),
                   help="the map-server export's box in map metres (default: every known "
                        "cell)")
    p.add_argument("--mcap", metavar="PATH",
                   help="write an MCAP file: a global map's grids and ROS 2 OccupancyGrid and "
                        "GridMap, or a bay window's cells, panes and PointCloud2 (viz and ros "
                        "extras)")
    p.set_defaults(func=_export)
    p = verb("bench", "measure speed and memory (a few seconds; --full for longer)",
             "Measure speed and memory of the main operations in one table: a few seconds "
             "quick (plus the kernels' first compilation), a minute or more with --full and "
             "the bench extra's OctoMap comparison.")
    p.add_argument("--full", action="store_true", help="more repetitions, a longer drive")
    p.set_defaults(func=_bench)
    p = verb("config", "print the configuration as YAML, or write the commented default file")
    p.add_argument("--config", help="YAML configuration to validate and print")
    p.add_argument("--write", metavar="FILE",
                   help="write the commented default configuration to FILE, to edit")
    p.add_argument("--force", action="store_true", help="with --write: overwrite FILE")
    p.set_defaults(func=_config)
    return parser


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    print(f"baywindow: warning: {message}", file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``baywindow`` console script.

    Returns the exit code: 0 on success, 2 on an everyday failure (one line on stderr), 1 on
    an unexpected error (one line; ``BAYWINDOW_TRACEBACK=1`` shows the traceback).
    """
    import warnings

    parser = _parser()
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv:
        parser.print_help()
        return 0
    args = parser.parse_args(argv)
    if args.verb is None:
        parser.print_help()
        return 0
    show = warnings.showwarning
    warnings.showwarning = _show_warning
    try:
        return int(args.func(args))
    except BrokenPipeError:  # e.g. piped into `head`
        return 0
    except KeyboardInterrupt:
        print("baywindow: interrupted", file=sys.stderr)
        return 130
    except CliError as exc:
        print(f"baywindow: {exc.line()}", file=sys.stderr)
        return 2
    except ModuleNotFoundError as exc:
        extra = EXTRAS.get((exc.name or "").split(".")[0])
        hint = f'pip install "baywindow[{extra}]"' if extra else "reinstall baywindow"
        print(f"baywindow {args.verb}: needs {exc.name or exc}: {hint}", file=sys.stderr)
        return 2
    except ImportError as exc:
        print(f"baywindow {args.verb}: {exc}", file=sys.stderr)
        return 2
    except HardwareError as exc:  # every driver's errors: one line, as the everyday failures
        print(f"baywindow: {type(exc).__name__}: {_one_line(exc)}", file=sys.stderr)
        return 2
    except (ConfigError, OSError, ValueError) as exc:
        print(f"baywindow: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}",
              file=sys.stderr)
        return 2
    except Exception as exc:
        if os.environ.get("BAYWINDOW_TRACEBACK"):
            raise
        if _hardware_error(exc):  # a device library's exception a driver let through
            print(f"baywindow: {type(exc).__name__}: {_one_line(exc)}", file=sys.stderr)
            return 2
        print(f"baywindow: unexpected {type(exc).__name__}: {exc} (BAYWINDOW_TRACEBACK=1 "
              "shows where; please report it)", file=sys.stderr)
        return 1
    finally:
        warnings.showwarning = show


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
