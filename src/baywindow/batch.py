"""Batch mapping: a fleet's recordings into one global map, each recording on a Dask worker.

``pip install "baywindow[batch]"`` (``dask[distributed]``). :func:`map_recordings` sends one
task per recording to a ``dask.distributed`` cluster — a :class:`~distributed.LocalCluster`
of ``workers`` single-threaded processes, or a running scheduler at ``scheduler`` (a
dask-jobqueue, Kubernetes or cloud deployment) — never a scheduler of its own. A worker reads
its bag, maps it with a :class:`~baywindow.Mapper` and returns the recording's global map
state (:meth:`~baywindow.GlobalElevationMap.get_state`: a few kilobytes a tile), not its
scans; the client merges the maps as they arrive (:mod:`baywindow.grids.merge`: the result
does not depend on the order in which they arrive).

**The shared map frame.** A recording is placed in ``map`` by its ``/tf`` ``map → odom``
(a localiser's or SLAM system's), or, for one with odometry only, by the robot's initial pose
in ``map`` at its first scan, given per recording (:class:`Recording`, a manifest:
:func:`load_manifest`). Scans before the first ``map → odom`` are placed with that first
transform when there is no initial pose. A recording with neither is not mapped: it fails
with a message saying so, never stacked at the origin.

**Watching it.** ``on_merge`` (``baywindow batch --foxglove``: the live view) is called with
the merged map so far each time a recording's map arrives and merges; every
:class:`RecordingResult` carries the robot's path in ``map``.

**Failures.** A recording that is missing, truncated, corrupt or cannot be placed is reported
by name with the reason (:attr:`RecordingResult.error`); the others still merge.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .config import Config
from .geometry import Pose2D
from .grids.contract import MapState
from .grids.global_map import GlobalElevationMap
from .grids.merge import StampedMap
from .io.bag import MOTOR_JOINT

__all__ = ["BatchResult", "ManifestError", "Recording", "RecordingResult", "load_manifest",
           "map_recording", "map_recordings", "merge_results"]


class ManifestError(ValueError):
    """A manifest that cannot be used; the message names the file, the entry and the key."""


@dataclass(frozen=True)
class Recording:
    """One recording to map, and how to read and place it.

    Attributes
    ----------
    path : str
        A ROS 1 ``.bag`` file, a ROS 2 bag folder (sqlite3 or MCAP storage) or a bare
        ``.mcap``/``.db3`` file.
    initial_pose : Pose2D or None
        The robot's pose in ``map`` at the first scan (metres, radians), for a recording with
        odometry only; a ``map → odom`` on ``/tf`` overrides it from its time on.
    scan_topic, joint_topic, odom_topic : str
        ``sensor_msgs/LaserScan``, ``sensor_msgs/JointState``, ``nav_msgs/Odometry`` topics
        (where the odometry topic holds none, the chain ``odom → … → base_frame`` on
        ``/tf`` and ``/tf_static``).
    joint_name : str
        The sweep motor's joint in the ``JointState`` messages.
    base_frame : str
        The robot's frame on ``/tf`` (``base_footprint`` on a tree without ``base_link``).
    standing : bool
        The robot stood still: map a recording without odometry.
    """

    path: str
    initial_pose: Pose2D | None = None
    scan_topic: str = "/scan"
    joint_topic: str = "/joint_states"
    odom_topic: str = "/odom"
    joint_name: str = MOTOR_JOINT
    base_frame: str = "base_link"
    standing: bool = False

    @property
    def name(self) -> str:
        """The file or folder name, as the summary lists it."""
        return Path(self.path).name or str(self.path)


#: The keys a manifest entry may have, and ``topics``' keys.
MANIFEST_KEYS = ("path", "initial_pose", "topics", "joint", "base_frame", "standing")
TOPIC_KEYS = {"scan": "scan_topic", "joints": "joint_topic", "odom": "odom_topic"}


def load_manifest(path: str | os.PathLike[str]) -> list[Recording]:
    """The recordings of a YAML manifest; relative paths are taken from the manifest's folder.

    ::

        recordings:
          - path: robot1/2026-12-01.mcap
            initial_pose: [12.5, -3.0, 1.5708]   # x, y metres, yaw radians: the robot in map
                                                  # at the first scan (odometry-only bags)
            topics: {scan: /scan, joints: /joint_states, odom: /odom}   # each optional
            joint: sweep_motor                                          # optional
            base_frame: base_link                                       # optional
          - path: robot2/amcl-run.bag             # placed by map → odom on /tf

    Raises
    ------
    ManifestError
        The file cannot be read or is not YAML, or an entry has an unknown key, no path, a
        pose that is not three finite numbers, or a topic that is not a string — naming the
        entry and the key.
    """
    import yaml

    p = Path(path)
    try:
        data = yaml.safe_load(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise ManifestError(f"manifest {p}: cannot read it: {str(exc).splitlines()[0]}"
                            ) from None
    if not isinstance(data, dict) or set(data) != {"recordings"} or not isinstance(
            data["recordings"], list):
        raise ManifestError(f"manifest {p}: expected one key 'recordings' holding a list of "
                            "entries (path, initial_pose, topics, joint, base_frame, standing)")
    out = []
    seen: dict[tuple, int] = {}  # a recording (its real path, topics, …) → its entry
    for k, entry in enumerate(data["recordings"]):
        where = f"manifest {p}, recording {k + 1}"
        if isinstance(entry, str):
            entry = {"path": entry}
        if not isinstance(entry, dict):
            raise ManifestError(f"{where}: expected a mapping with a path, got {entry!r}")
        bad = sorted(set(entry) - set(MANIFEST_KEYS))
        if bad:
            raise ManifestError(f"{where}: unknown key {bad[0]!r} (keys: "
                                f"{', '.join(MANIFEST_KEYS)})")
        if not isinstance(entry.get("path"), str) or not entry["path"]:
            raise ManifestError(f"{where}: 'path' is missing or not a string")
        kw: dict[str, Any] = {}
        rec_path = Path(entry["path"]).expanduser()
        kw["path"] = str(rec_path if rec_path.is_absolute() else p.parent / rec_path)
        pose = entry.get("initial_pose")
        if pose is not None:
            if (not isinstance(pose, list | tuple) or len(pose) != 3
                    or not all(isinstance(v, int | float) and not isinstance(v, bool)
                               and math.isfinite(v) for v in pose)):
                raise ManifestError(f"{where}: initial_pose = {pose!r}: expected [x, y, yaw] "
                                    "(metres, radians)")
            kw["initial_pose"] = Pose2D(*(float(v) for v in pose))
        topics = entry.get("topics") or {}
        if not isinstance(topics, dict):
            raise ManifestError(f"{where}: topics = {topics!r}: expected a mapping")
        for key, value in topics.items():
            if key not in TOPIC_KEYS:
                raise ManifestError(f"{where}: topics: unknown key {key!r} (keys: "
                                    f"{', '.join(TOPIC_KEYS)})")
            if not isinstance(value, str) or not value:
                raise ManifestError(f"{where}: topics.{key} = {value!r}: expected a topic name")
            kw[TOPIC_KEYS[key]] = value
        if "joint" in entry:
            if not isinstance(entry["joint"], str) or not entry["joint"]:
                raise ManifestError(f"{where}: joint = {entry['joint']!r}: expected a joint "
                                    "name")
            kw["joint_name"] = entry["joint"]
        if "base_frame" in entry:
            if not isinstance(entry["base_frame"], str) or not entry["base_frame"]:
                raise ManifestError(f"{where}: base_frame = {entry['base_frame']!r}: expected "
                                    "a frame name")
            kw["base_frame"] = entry["base_frame"]
        if "standing" in entry:
            if not isinstance(entry["standing"], bool):
                raise ManifestError(f"{where}: standing = {entry['standing']!r}: expected "
                                    "true or false")
            kw["standing"] = entry["standing"]
        rec = Recording(**kw)
        # the same bag with the same topics, joint and frame (another laser of the same
        # robot, on its own topics, is another recording)
        key = (os.path.normcase(os.path.realpath(rec.path)),
               *(v for f, v in vars(rec).items() if f not in ("path", "initial_pose")))
        if key in seen:
            raise ManifestError(f"{where}: {entry['path']!r} is recording {seen[key] + 1} "
                                "again, with the same topics: list each recording once")
        seen[key] = k
        out.append(rec)
    return out


@dataclass
class RecordingResult:
    """What a worker sends back for one recording: its map, not its scans.

    Attributes
    ----------
    recording : Recording
    state : MapState or None
        The recording's global map (:meth:`GlobalElevationMap.get_state`); None if it failed.
    start, end : float
        Stamps of its first and last scan, seconds (``end`` puts its map's stamps on the
        absolute time base of the merge).
    scans : int
        Scans mapped.
    placed_by : str
        ``"/tf map → odom"``, ``"initial pose"`` or both.
    report : list of str
        What the bag reader found (:class:`~baywindow.io.bag.BagReport`).
    error : str or None
        Why the recording was skipped (one line), or None.
    decode_seconds, map_seconds : float
        Time reading and decoding the bag, and mapping its scans.
    path : ndarray, shape (N, 3)
        The robot's path in ``map``: ``x, y`` (metres), ``yaw`` (radians) after the first
        scan, then each time it has moved :data:`PATH_STEP` metres or turned
        :data:`PATH_TURN` radians since the last pose kept, and after the last scan (empty
        if nothing was mapped).
    """

    recording: Recording
    state: MapState | None = None
    start: float = math.nan
    end: float = math.nan
    scans: int = 0
    placed_by: str = ""
    report: list[str] = field(default_factory=list)
    error: str | None = None
    decode_seconds: float = 0.0
    map_seconds: float = 0.0
    path: np.ndarray = field(default_factory=lambda: np.empty((0, 3)))

    @property
    def ok(self) -> bool:
        """Whether the recording was mapped."""
        return self.error is None and self.state is not None


#: The path of a :class:`RecordingResult` keeps a pose every this many metres …
PATH_STEP = 0.1
#: … or radians of turn.
PATH_TURN = math.radians(5.0)


class _Path:
    """The robot's map poses after each scan, thinned to :data:`PATH_STEP` / :data:`PATH_TURN`."""

    def __init__(self) -> None:
        self.poses: list[tuple[float, float, float]] = []
        self.last: tuple[float, float, float] | None = None

    def add(self, pose: Pose2D | None) -> None:
        if pose is None:
            return
        p = (pose.x, pose.y, pose.yaw)
        self.last = p
        if self.poses:
            x, y, yaw = self.poses[-1]
            turn = abs(math.remainder(p[2] - yaw, math.tau))
            if math.hypot(p[0] - x, p[1] - y) < PATH_STEP and turn < PATH_TURN:
                return
        self.poses.append(p)

    def array(self) -> np.ndarray:
        out = list(self.poses)
        if self.last is not None and (not out or out[-1] != self.last):
            out.append(self.last)
        return np.array(out, dtype=np.float64).reshape(-1, 3)


def map_recording(recording: Recording, config: Config | None = None, *,
                  integrate_every: float | None = None) -> RecordingResult:
    """Map one recording into its own global map (what a batch worker runs).

    The scans go through :meth:`Mapper.process` as ``baywindow replay`` sends them, placed
    in ``map`` as the module describes; the local map is integrated once more after the last
    scan. Never raises for a bad recording: the result's :attr:`~RecordingResult.error` says
    what was wrong.
    """
    from .io.bag import BagError, BagReport, read_bag
    from .mapper import Mapper

    res = RecordingResult(recording)
    cfg = config if config is not None else Config()
    report = BagReport(recording.path)
    t_decode = t_map = 0.0
    path = _Path()
    try:
        mapper = Mapper(cfg, integrate_every=integrate_every)
        frames = read_bag(recording.path, scan_topic=recording.scan_topic,
                          joint_topic=recording.joint_topic, joint_name=recording.joint_name,
                          odom_topic=recording.odom_topic, standing=recording.standing,
                          report=report, map_poses=True,
                          mount=(cfg.sensor.mount_x, cfg.sensor.mount_y, cfg.sensor.mount_z),
                          base_frame=recording.base_frame)
        held: list[tuple[Any, ...]] = []  # scans before the first map → odom (no initial pose)
        placed_tf = placed_pose = False
        first = last = None
        it = iter(frames)
        while True:
            t0 = time.perf_counter()
            try:
                scan, motor, o0, o1, map_pose = next(it)
            except StopIteration:
                t_decode += time.perf_counter() - t0
                break
            t1 = time.perf_counter()
            t_decode += t1 - t0
            placed_tf = placed_tf or map_pose is not None
            if first is None:
                first = scan.stamp
                if map_pose is None and recording.initial_pose is not None:
                    map_pose = recording.initial_pose
                    placed_pose = True
            if mapper.scans == 0 and map_pose is None:
                held.append((scan, motor, o0, o1))
                continue
            if held:  # the first map → odom, held backwards over the scans before it
                transform = map_pose.compose(o1.inverse())
                for h_scan, h_motor, h0, h1 in held:
                    mapper.process(h_scan, h_motor, h0, h1, map_pose=transform.compose(h1))
                    path.add(mapper.map_pose)
                last = held[-1][0].stamp
                held = []
            mapper.process(scan, motor, o0, o1, map_pose=map_pose)
            path.add(mapper.map_pose)
            last = scan.stamp
            t_map += time.perf_counter() - t1
        if held:
            raise BagError(f"{recording.path}: cannot place it in map: no map → odom on /tf "
                           "and no initial pose; give its initial_pose in the manifest "
                           "(--manifest)")
        t1 = time.perf_counter()
        mapper.integrate()
        res.state = mapper.global_map.get_state()
        t_map += time.perf_counter() - t1
        res.start, res.end, res.scans = float(first), float(last), mapper.scans  # type: ignore[arg-type]
        res.placed_by = " and ".join(n for n, on in (("initial pose", placed_pose),
                                                     ("/tf map → odom", placed_tf)) if on)
    except BagError as exc:
        res.error = str(exc)
    except Exception as exc:  # any bad input ends as a line in the summary, not a traceback
        text = str(exc).splitlines()[0] if str(exc) else ""
        res.error = f"{recording.path}: {type(exc).__name__}: {text}"
    res.report = report.lines()
    res.decode_seconds, res.map_seconds = t_decode, t_map
    if res.error is not None:
        res.state = None
    else:
        res.path = path.array()
    return res


@dataclass
class BatchResult:
    """The merged map and what happened to every recording.

    Attributes
    ----------
    global_map : GlobalElevationMap or None
        The merged map (None when no recording could be mapped).
    results : list of RecordingResult
        One per recording, in the order given.
    merge_seconds : float
        Time spent merging on the client.
    wall_seconds : float
        Time from the first submission to the merged map.
    """

    global_map: GlobalElevationMap | None
    results: list[RecordingResult]
    merge_seconds: float = 0.0
    wall_seconds: float = 0.0

    @property
    def skipped(self) -> list[RecordingResult]:
        """The recordings that failed."""
        return [r for r in self.results if not r.ok]

    def lines(self) -> list[str]:
        """The summary: one line per recording, then the skipped ones with their reasons."""
        out = []
        for r in self.results:
            if r.ok:
                out.append(f"{r.recording.name}: {r.scans} scans, {r.end - r.start:.1f} s, "
                           f"placed by {r.placed_by}; decoding {r.decode_seconds:.2f} s, "
                           f"mapping {r.map_seconds:.2f} s")
        n_ok = len(self.results) - len(self.skipped)
        out.append(f"merged {n_ok} of {len(self.results)} recordings in "
                   f"{self.merge_seconds:.2f} s ({self.wall_seconds:.1f} s in all)")
        for r in self.skipped:
            out.append(f"skipped {r.recording.name}: {r.error}")
        return out


def _refused(address: str) -> None:
    """Raise ``ConnectionRefusedError`` at once where a ``tcp://HOST:PORT`` scheduler address
    refuses a connection (Dask would retry it for its 30 s connect timeout, then say "timed
    out"). Any other answer, and other schemes, are left to Dask."""
    import socket
    from urllib.parse import urlsplit

    parts = urlsplit(address if "://" in address else f"tcp://{address}")
    try:
        host, port = parts.hostname, parts.port
    except ValueError:
        return
    if parts.scheme != "tcp" or not host or port is None:
        return
    try:
        socket.create_connection((host, port), timeout=5.0).close()
    except ConnectionRefusedError:
        raise ConnectionRefusedError(f"{host}:{port} refused the connection") from None
    except OSError:
        return  # unreachable, a timeout: Dask says it


def _client(workers: int | None, scheduler: str | None) -> tuple[Any, Any]:
    """A dask.distributed client: of a running scheduler, or of a new local cluster (closed
    by the caller with the client)."""
    try:
        from distributed import Client, LocalCluster
    except ImportError as exc:
        raise ImportError('batch mapping needs dask.distributed: pip install '
                          '"baywindow[batch]"') from exc
    if scheduler is not None:
        if workers is not None:
            raise ValueError("give workers or scheduler, not both: a running cluster has "
                             "its own workers")
        _refused(scheduler)
        return Client(scheduler), None
    n = 1 if workers is None else workers
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"workers = {n!r}: expected a whole number ≥ 1")
    # no dashboard; the scheduler's HTTP routes on a free port (8787 may be taken); the
    # cluster's own logs silenced: at its close a worker's heartbeat can race the scheduler's
    # end and log a traceback (seen in CI) — what fails is said per recording, not logged
    import logging

    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                           dashboard_address=None, scheduler_kwargs={"dashboard_address": ":0"},
                           silence_logs=logging.CRITICAL)
    return Client(cluster), cluster


def map_recordings(recordings: Sequence[Recording | str], config: Config | None = None, *,
                   workers: int | None = None, scheduler: str | None = None, client: Any = None,
                   integrate_every: float | None = None,
                   progress: Callable[[int, int, RecordingResult], None] | None = None,
                   on_merge: Callable[[GlobalElevationMap, list[RecordingResult]], None]
                   | None = None) -> BatchResult:
    """Map recordings on a Dask cluster and merge their global maps into one.

    Parameters
    ----------
    recordings : sequence of Recording or str
        The recordings (a path stands for a recording placed by its ``/tf``).
    config : Config, optional
        One configuration for every recording (the maps must agree to merge).
    workers : int, optional
        Start a :class:`~distributed.LocalCluster` of this many single-threaded worker
        processes (default 1), closed afterwards.
    scheduler : str, optional
        The address of a running scheduler (``tcp://host:8786``) to use instead.
    client : distributed.Client, optional
        A client to use as it is (left open), instead of either.
    integrate_every : float, optional
        Seconds between integrations (:class:`~baywindow.Mapper`).
    progress : callable, optional
        Called ``progress(done, total, result)`` as each recording comes back.
    on_merge : callable, optional
        Called ``on_merge(global_map, merged)`` each time a recording's map has merged: the
        merged map so far (a :class:`~baywindow.GlobalElevationMap` of its own) and the
        results merged into it, in the order they arrived. Its time counts in
        ``merge_seconds``; what it raises ends the run.

    Returns
    -------
    BatchResult
        The merged map and every recording's result; the map is the same bit for bit for
        any worker count and order of ``recordings``.

    Raises
    ------
    ValueError
        If both ``workers`` and ``scheduler`` are given, or ``workers`` < 1.
    ImportError
        Without ``dask.distributed``.
    """
    recs = [r if isinstance(r, Recording) else Recording(str(r)) for r in recordings]
    cfg = config if config is not None else Config()
    own = made = None
    if client is None:
        client, own = _client(workers, scheduler)
        made = client
    try:
        import uuid

        from distributed import as_completed

        t_start = time.perf_counter()
        run = uuid.uuid4().hex[:8]  # keys of this call only: a scheduler keeps finished ones
        futures = {client.submit(map_recording, rec, cfg, integrate_every=integrate_every,
                                 pure=False, key=f"baywindow-map-{run}-{k}-{rec.name}"): k
                   for k, rec in enumerate(recs)}
        results: list[RecordingResult | None] = [None] * len(recs)
        merged: StampedMap | None = None
        merge_s = 0.0
        done = 0
        arrived: list[RecordingResult] = []
        for fut in as_completed(list(futures)):
            k = futures[fut]
            try:
                res = fut.result()
            except Exception as exc:  # a worker died or the task could not run
                res = RecordingResult(recs[k], error=f"{recs[k].path}: the task failed: "
                                      f"{type(exc).__name__}: {exc}")
            results[k] = res
            if res.ok:
                t0 = time.perf_counter()
                assert res.state is not None
                piece = StampedMap.of(res.state, res.end, source=res.recording.path)
                merged = piece if merged is None else merged.merge(piece)
                if on_merge is not None:
                    arrived.append(res)
                    on_merge(merged.to_map(), list(arrived))
                merge_s += time.perf_counter() - t0
            done += 1
            if progress is not None:
                progress(done, len(recs), res)
        t0 = time.perf_counter()
        gmap = merged.to_map() if merged is not None else None
        merge_s += time.perf_counter() - t0
        return BatchResult(gmap, [r for r in results if r is not None], merge_s,
                           time.perf_counter() - t_start)
    finally:
        if made is not None:
            made.close()
        if own is not None:
            own.close()


def merge_results(results: Iterable[RecordingResult]) -> GlobalElevationMap | None:
    """The merged map of results mapped elsewhere (e.g. with :func:`map_recording` in a loop):
    the same as :func:`map_recordings` gives for them."""
    merged: StampedMap | None = None
    for res in results:
        if res.ok and res.state is not None:
            piece = StampedMap.of(res.state, res.end, source=res.recording.path)
            merged = piece if merged is None else merged.merge(piece)
    return merged.to_map() if merged is not None else None
