"""Publishing a run: a live Foxglove server (:class:`LiveView`) and MCAP files
(:class:`McapRecorder`), both fed by a :class:`MapPublisher` after every scan.

``pip install "baywindow[viz]"`` (foxglove-sdk; the ROS 2 messages of an MCAP file also need
``rosbags``). The channels (docs/live-view.md shows them in Foxglove):

======================== ============================ ========================================
topic                    schema                       what
======================== ============================ ========================================
``/scan``                ``foxglove.PointCloud``      the scan's valid beams, in ``laser``
``/bay_window/readings`` ``foxglove.PointCloud``      cells that hold a reading, ``base_link``
``/bay_window/derived``  ``foxglove.PointCloud``      cells the motion compensation filled in
``/bay_window/panes``    ``foxglove.SceneUpdate``     the three panes, ``base_link``
``/map/floor``           ``foxglove.Grid``            floor heights, metres, ``map``
``/map/ceiling``         ``foxglove.Grid``            ``ceiling_height − height``, metres
``/map/occupancy``       ``foxglove.Grid``            −1 unknown / 0 free / 100 occupied
``/tf``                  ``foxglove.FrameTransforms`` ``map → odom → base_link → laser``
``/pose``                ``foxglove.PoseInFrame``     the robot in ``map``
======================== ============================ ========================================

With ``ros2`` (MCAP files) ``/tf`` is a ROS 2 ``tf2_msgs/msg/TFMessage`` instead (Foxglove
reads it as well), and there are also, CDR-encoded with ``ros2msg`` schemas: ``/map``
(``nav_msgs/msg/OccupancyGrid``), ``/grid_map`` (``grid_map_msgs/msg/GridMap``, layers
``floor``, ``ceiling``), ``/scan/points`` and ``/bay_window/points``
(``sensor_msgs/msg/PointCloud2``; the cells with fields ``elevation`` and ``kind``, 1 reading,
2 derived).

**Rates.** Each group of channels is published at most at its rate: the scan, frames and pose
at ``scan_rate``, the bay window at ``window_rate``, the grids (the costliest: the whole known
map is read) at ``map_rate``, and no more than ``map_cells`` grid cells a second
(:data:`MAP_CELLS`): a building's map comes less often. A live view counts in wall-clock
seconds, so its cost per second is bounded however fast the mapping runs; a recorder counts in
scan time, so a file is the same however fast it was made. Only the channels someone listens to
are built. A live view builds and sends the messages on a worker thread that wakes on its own
clock (ten times a second); after a scan the mapping thread only keeps a reference to the
scan's inputs and, when the bay window or the grids are due, copies the few arrays of them that
the listened-to channels need. The SDK's send queue is per client and drops the oldest message
for a client that cannot keep up, so a slow viewer never blocks the mapping. ``batch``'s live
view also has ``/paths`` (``foxglove.SceneUpdate``, :meth:`MapPublisher.publish_paths`).
"""

from __future__ import annotations

import math
import os
import sys
import threading
import time
from collections.abc import Callable
from functools import partial
from typing import Any

import numpy as np

from ..grids import GlobalElevationMap, SlidingBayWindowMap
from ..ros import READING, bay_window_cells
from . import messages as M

__all__ = ["MAP_CELLS", "LiveView", "MapPublisher", "McapRecorder", "Pacer"]

TOPICS = {"scan": "/scan", "readings": "/bay_window/readings", "derived": "/bay_window/derived",
          "panes": "/bay_window/panes", "floor": "/map/floor", "ceiling": "/map/ceiling",
          "occupancy": "/map/occupancy", "tf": "/tf", "pose": "/pose"}
#: the robots' paths (``batch``'s live view)
PATHS_TOPIC = "/paths"
#: the rate group of every channel
GROUPS = {"scan": "scan", "tf": "scan", "pose": "scan", "scan_points": "scan",
          "readings": "window", "derived": "window", "panes": "window",
          "window_points": "window", "floor": "maps", "ceiling": "maps", "occupancy": "maps",
          "map": "maps", "grid_map": "maps"}
SCAN_KEYS = ("tf", "pose", "scan", "scan_points")
#: the channels of each rate group
GROUP_KEYS = {g: frozenset(k for k, v in GROUPS.items() if v == g) for g in ("scan", "window",
                                                                            "maps")}
ROS2_TOPICS = {"tf": ("/tf", "tf2_msgs/msg/TFMessage"),
               "map": ("/map", "nav_msgs/msg/OccupancyGrid"),
               "grid_map": ("/grid_map", "grid_map_msgs/msg/GridMap"),
               "scan_points": ("/scan/points", "sensor_msgs/msg/PointCloud2"),
               "window_points": ("/bay_window/points", "sensor_msgs/msg/PointCloud2")}


#: Grid cells a second the live view and the MCAP files publish at most (the grids of a map
#: whose known extent holds more come less often than ``map_rate``): 250 000, a 50 m × 50 m
#: floor at 10 cm once a second, about 2.3 MB of Foxglove grids.
MAP_CELLS = 250_000.0


def _foxglove() -> Any:
    try:
        import foxglove
    except ImportError as exc:
        raise ImportError('the Foxglove view needs foxglove-sdk: pip install "baywindow[viz]"'
                          ) from exc
    return foxglove


def _mid_angle(motor_angles: Any) -> float:
    if isinstance(motor_angles, tuple):
        return 0.5 * (float(motor_angles[0]) + float(motor_angles[1]))
    a = np.asarray(motor_angles, dtype=np.float64)
    return float(a[a.size // 2]) if a.size else 0.0


def _nanoseconds(stamp: float) -> int:
    """A log time: seconds as whole nanoseconds, ≥ 0."""
    return max(int(round(stamp * 1e9)), 0)


def _check_rate(name: str, value: float | None) -> float:
    if value is None:
        return math.inf
    if not (isinstance(value, int | float) and value > 0.0):
        raise ValueError(f"{name} = {value!r}: expected a rate > 0 per second, or None")
    return float(value)



def _last_beam(scan: Any) -> float:
    """The time of a scan's last beam (its stamp is the first's): the Mapper's pose and
    window after the scan are that beam's."""
    n = len(scan.ranges)
    dt = float(scan.time_increment)
    if n > 1 and dt > 0.0 and math.isfinite(dt):
        return float(scan.stamp) + (n - 1) * dt
    return float(scan.stamp)

class MapPublisher:
    """Publishes the mapping state on Foxglove channels of a ``foxglove.Context``.

    Call :meth:`publish` after every :meth:`baywindow.Mapper.process`, and
    :meth:`publish_maps` at the end (everything, now). The latest message of every channel is
    kept: :meth:`republish` sends it again (a late viewer gets the current maps at once).
    Every method is called from the mapping thread (the maps are read there), except
    :meth:`republish`, which only re-sends kept messages (and marks a channel that has none
    yet, to be built at the next scan).

    Parameters
    ----------
    context : foxglove.Context
        Where the channels go: a live server's, an MCAP writer's.
    clock : {"wall", "stamp"}
        The rates count wall-clock seconds (``time.monotonic``) or scan time.
    scan_rate, window_rate, map_rate : float or None
        Most messages per second of each group (see the module); None publishes every scan.
    map_cells : float or None
        Most grid cells a second (:data:`MAP_CELLS`, the default): a map whose known extent
        holds more is published less often than ``map_rate``, every ``cells / map_cells``
        seconds, so that the grids' cost and bandwidth stay bounded however large the
        building (a 200 m × 100 m floor at 10 cm is 2 million cells, 18 MB of grids: every
        8 s). None: ``map_rate`` alone.
    ros2 : bool
        Also the ROS 2 channels (needs ``rosbags``).
    threaded : bool
        Build and send the messages on a worker thread: :meth:`publish` only reads what is
        due of the maps (a live view: the mapping thread's cost stays small; see
        docs/live-view.md). Without it everything happens in :meth:`publish` (a file: every
        message in order).
    """

    def __init__(self, context: Any, *, clock: str = "wall", scan_rate: float | None = 10.0,
                 window_rate: float | None = 2.0, map_rate: float | None = 1.0,
                 map_cells: float | None = MAP_CELLS, ros2: bool = False,
                 threaded: bool = False) -> None:
        fg = _foxglove()
        from foxglove import channels as C

        if clock not in ("wall", "stamp"):
            raise ValueError(f"clock = {clock!r}: expected 'wall' or 'stamp'")
        if map_cells is not None and not (isinstance(map_cells, int | float)
                                          and not isinstance(map_cells, bool)
                                          and math.isfinite(map_cells) and map_cells > 0):
            raise ValueError(f"map_cells = {map_cells!r}: expected cells a second > 0, or "
                             "None")
        self.map_cells = None if map_cells is None else float(map_cells)
        self.clock = clock
        self._context = context
        self._wall = clock == "wall"
        self.periods = {"scan": 1.0 / _check_rate("scan_rate", scan_rate),
                        "window": 1.0 / _check_rate("window_rate", window_rate),
                        "maps": 1.0 / _check_rate("map_rate", map_rate)}
        self._last = dict.fromkeys(self.periods, -math.inf)
        kinds = {"scan": C.PointCloudChannel, "readings": C.PointCloudChannel,
                 "derived": C.PointCloudChannel, "panes": C.SceneUpdateChannel,
                 "floor": C.GridChannel, "ceiling": C.GridChannel, "occupancy": C.GridChannel,
                 "tf": C.FrameTransformsChannel, "pose": C.PoseInFrameChannel}
        self.ros2 = ros2
        if ros2:  # /tf as ROS 2 has it, which Foxglove reads too (below)
            del kinds["tf"]
        self.channels: dict[str, Any] = {k: kinds[k](TOPICS[k], context=context)
                                         for k in TOPICS if k in kinds}
        if ros2:
            from .. import ros

            for key, (topic, typename) in ROS2_TOPICS.items():
                schema = fg.Schema(name=typename, encoding="ros2msg",
                                   data=ros.msgdef(typename).encode("utf-8"))
                self.channels[key] = fg.Channel(topic, schema=schema, message_encoding="cdr",
                                                context=context)
        #: the latest message of each channel, with its log time (ns)
        self.latest: dict[str, tuple[Any, int]] = {}
        self.published = dict.fromkeys(self.channels, 0)
        self._panes_of: int | None = None
        #: channels a new subscriber waits for (nothing kept yet): built at the next publish
        self._pending: set[str] = set()
        #: stamp of the last scan published, seconds
        self.last_stamp = 0.0
        self._scan_channels = [self.channels[k] for k in SCAN_KEYS if k in self.channels]
        #: the earliest time (clock seconds) a group is due
        self._next_due = -math.inf
        #: the latest scan's inputs for the worker, and the last it sent (threaded)
        self._scan_now: tuple[Any, ...] | None = None
        self._base_height = 0.0
        self._scan_sent: tuple[Any, ...] | None = None
        self._worker = (_Worker(min(max(self.periods["scan"], 0.01), 0.1), self._tick)
                        if threaded else None)
        self._bay_copies: dict[int, Any] = {}

    # ------------------------------------------------------------------ sending
    def _log(self, key: str, msg: Any, stamp: float) -> None:
        t = _nanoseconds(stamp)
        self.latest[key] = (msg, t)
        self.channels[key].log(msg, log_time=t)
        self.published[key] += 1
        self._pending.discard(key)

    def republish(self, topic: str | None = None) -> None:
        """Send the latest message of the channel on ``topic`` again (every channel's without
        it). A channel without one yet is built at the next :meth:`publish`, whatever the
        rates (the server's callback for a new subscriber)."""
        for key, channel in self.channels.items():
            if topic is not None and channel.topic() != topic:
                continue
            kept = self.latest.get(key)
            if kept is None:
                self._pending.add(key)
            else:
                channel.log(kept[0], log_time=kept[1])

    def _due(self, group: str, now: float) -> bool:
        if now - self._last[group] >= self.periods[group] - 1e-9:
            self._last[group] = now
            return True
        return bool(self._pending & GROUP_KEYS[group])

    def _want(self, key: str, force: bool) -> bool:
        """Build ``key``'s message: forced, or someone listens (a subscribed viewer, a file)."""
        return key in self.channels and (force or self.channels[key].has_sinks())

    # ------------------------------------------------------------------ what is sent
    def _run(self, slot: str, job: Callable[[], None], sync: bool = False) -> None:
        """Run ``job`` (it builds and sends messages) now, or leave it for the worker thread,
        replacing the job of ``slot`` it has not started yet."""
        if self._worker is None or sync:
            job()
        else:
            self._worker.put(slot, job)

    def publish(self, mapper: Any, scan: Any, motor_angles: Any) -> None:
        """After ``mapper.process(scan, motor_angles, …)``: what is due of the scan, the
        frames, the pose, the bay window and the grids, for the channels someone listens
        to.

        With a worker thread, this is all the mapping thread does after a scan: it keeps a
        reference to the scan's inputs (immutable: the poses, the scan, the motor angles),
        which the worker takes at the scan rate, and when the bay window or the grids are
        due it reads them (copies of the few arrays the listened-to channels need). The
        worker wakes on its own clock, so handing over costs no wake-up; it builds and
        sends the messages. Without a worker everything is built and sent here."""
        # the Mapper's pose and its window are the scan's last beam's: so is every message
        stamp = self.last_stamp = _last_beam(scan)
        self._base_height = float(mapper.config.global_map.base_height)
        now = time.monotonic() if self._wall else stamp
        latest = self._scan_now = (mapper.map_from_odom, mapper.pose, mapper.config.sensor,
                                   motor_angles, scan, stamp)
        if self._worker is not None:
            if now < self._next_due and not self._pending:
                return
        elif self._due("scan", now):
            self._scan_sent = latest
            if any(c.has_sinks() for c in self._scan_channels):
                self._send_scan(*latest)
        if self._due("window", now):
            self._window(mapper.local, stamp, force=False)
        if self._due("maps", now):
            cells = self._grids(mapper.global_map, stamp, force=False)
            if self.map_cells is not None and cells:
                # a large map's grids come less often: at most map_cells cells a second
                self._last["maps"] = now + max(0.0, cells / self.map_cells
                                               - self.periods["maps"])
        last, periods = self._last, self.periods
        self._next_due = min(last["window"] + periods["window"],
                             last["maps"] + periods["maps"]) - 1e-9

    def _tick(self) -> None:
        """The worker's turn for the scan, the frames and the pose: the latest scan's, at
        most at the scan rate, once each."""
        latest = self._scan_now
        if latest is None or latest is self._scan_sent:
            return
        now = time.monotonic() if self._wall else latest[-1]
        if self._due("scan", now):
            self._scan_sent = latest
            if any(c.has_sinks() for c in self._scan_channels):
                self._send_scan(*latest)

    def publish_maps(self, mapper: Any, stamp: float | None = None) -> None:
        """The bay window and the grids now, whatever the rates and the listeners, and the
        last scan's frames, pose and scan where not sent yet (at the end of a run: kept for
        every viewer that comes later). Waits for the worker first, so nothing older is sent
        after these."""
        if self._worker is not None:
            self._worker.flush()
        if self._scan_now is not None:
            map_from_odom, pose, sensor, motor_angles, scan, st = self._scan_now
            self._send_scan(map_from_odom, pose, sensor, motor_angles, scan, st, final=True)
        st = self.last_stamp if stamp is None else float(stamp)
        self._window(mapper.local, st, force=True, sync=True)
        self._grids(mapper.global_map, st, force=True, sync=True)

    def publish_global_map(self, global_map: Any, stamp: float = 0.0) -> None:
        """Every grid of a :class:`~baywindow.GlobalElevationMap` over its extent (and, with
        ``ros2``, the ``OccupancyGrid`` and ``GridMap``), now."""
        self._grids(global_map, stamp, force=True, sync=True)

    def publish_paths(self, paths: dict[str, np.ndarray], stamp: float = 0.0) -> None:
        """Robots' paths in ``map`` (``(N, 3)`` poses ``x, y, yaw`` by name) on ``/paths``, a
        ``foxglove.SceneUpdate`` (:func:`~baywindow.viz.messages.paths_scene`), now. The
        channel is made at the first call (``batch`` has paths; a single run has
        ``/pose``)."""
        if "paths" not in self.channels:
            from foxglove import channels as C

            self.channels["paths"] = C.SceneUpdateChannel(PATHS_TOPIC, context=self._context)
            self.published["paths"] = 0
        self._log("paths", M.paths_scene(paths, stamp), stamp)

    def publish_local_map(self, local: Any, stamp: float = 0.0) -> None:
        """A bay window's cells and panes (and, with ``ros2``, the cells' cloud), now; nothing
        for another kind of local map."""
        self._window(local, stamp, force=True, sync=True)

    def close(self) -> None:
        """Stop the worker thread (after the jobs it holds)."""
        if self._worker is not None:
            self._worker.close()

    def _send_scan(self, map_from_odom: Any, pose: Any, sensor: Any, motor_angles: Any,
                   scan: Any, stamp: float, final: bool = False) -> None:
        """The scan's channels someone listens to; ``final``: those whose kept message is
        not of this scan, listened to or not."""
        t = _nanoseconds(stamp)

        def want(key: str) -> bool:
            if key not in self.channels:
                return False
            if final:
                kept = self.latest.get(key)
                return kept is None or kept[1] != t
            return bool(self.channels[key].has_sinks())

        if want("tf"):
            angle = _mid_angle(motor_angles)
            if self.ros2:
                from .. import ros

                self._log("tf", ros.serialize(ros.tf_message(M.frame_chain(
                    map_from_odom, pose, sensor, angle, self._base_height), stamp)), stamp)
            else:
                self._log("tf", M.frame_transforms(map_from_odom, pose, sensor, angle, stamp,
                                                   self._base_height), stamp)
        if want("pose"):
            self._log("pose", M.pose_in_map(map_from_odom.compose(pose), stamp,
                                            self._base_height), stamp)
        if want("scan"):
            self._log("scan", M.scan_cloud(scan, stamp), stamp)
        if want("scan_points"):
            from .. import ros

            ok = scan.valid
            rho, beta = scan.ranges[ok], scan.angles[ok]
            pts = np.column_stack([rho * np.cos(beta), rho * np.sin(beta), np.zeros(rho.size)])
            self._log("scan_points", ros.serialize(ros.point_cloud2_msg(
                pts, {"range": rho}, stamp=stamp, frame_id="laser")), stamp)

    def _window(self, local: Any, stamp: float, force: bool, sync: bool = False) -> None:
        # by the map contract's kind (the omni map has no panes), not by its class
        if getattr(local, "kind", None) != SlidingBayWindowMap.kind:
            self._pending -= GROUP_KEYS["window"]  # nothing to wait for
            return
        if self._want("panes", force) and (self._panes_of != id(local)
                                           or "panes" in self._pending or force):
            self._panes_of = id(local)  # the panes stand still in base_link: once a map
            self._run("panes", partial(self._log, "panes", M.panes_scene(local, stamp), stamp),
                      sync)
        want = [k for k in ("readings", "derived", "window_points") if self._want(k, force)]
        if not want:
            return
        if self._worker is None or sync:  # the readings themselves, residuals and all
            self._send_window(bay_window_cells(local), want, stamp)
        else:  # two small copies here; the cells' points (at the cells' centres) in the worker
            self._run("window", partial(self._send_window_copy, local.config,
                                        local.layer("elevation").copy(),
                                        local.layer("flags").copy(), want, stamp))

    def _send_window_copy(self, config: Any, elevation: np.ndarray, flags: np.ndarray,
                          want: list[str], stamp: float) -> None:
        copy = self._bay_copies.get(id(config))
        if copy is None or copy.config is not config:
            copy = self._bay_copies[id(config)] = SlidingBayWindowMap(config)
        # a window of the same geometry holding these cells, its residuals zero: each cell's
        # point is its centre on its pane at its elevation
        np.copyto(copy.layer("elevation"), elevation)
        np.copyto(copy.layer("flags"), flags)
        self._send_window(bay_window_cells(copy), want, stamp)

    def _send_window(self, cells: tuple[np.ndarray, np.ndarray, np.ndarray], want: list[str],
                     stamp: float) -> None:
        pts, elev, kind = cells
        read = kind == READING
        if "readings" in want:
            self._log("readings", M.cells_cloud(pts[read], elev[read], stamp), stamp)
        if "derived" in want:
            self._log("derived", M.cells_cloud(pts[~read], elev[~read], stamp), stamp)
        if "window_points" in want:
            from .. import ros

            self._log("window_points", ros.serialize(ros.point_cloud2_msg(
                pts, {"elevation": elev, "kind": kind.astype(np.float32)}, stamp=stamp,
                frame_id="base_link")), stamp)

    def _grids(self, global_map: Any, stamp: float, force: bool, sync: bool = False) -> int:
        """Read the grids the listened-to channels need over the map's extent, and leave
        their messages to the worker (or build them now); return the cells read (0: nobody
        listens)."""
        want = [k for k in ("floor", "ceiling", "occupancy", "map", "grid_map")
                if self._want(k, force)]
        if not want:
            return 0
        # read here, only what the wanted channels need: the raw floor one cell wider (the
        # occupancy looks at each cell's 3 × 3 block), the raw ceiling; the rest is done on
        # a copy, in the worker
        box = global_map.extent
        floor_mm = ceiling_mm = hits = None
        if any(k in want for k in ("floor", "occupancy", "map", "grid_map")):
            floor_mm = global_map.layer("floor_mm", box.grow(1))
            # the occupancy's edge guard reads where rays crossed the cells
            hits = global_map.layer("hits", box.grow(1))
        if "ceiling" in want or "grid_map" in want:
            ceiling_mm = global_map.layer("ceiling_mm", box)
        self._run("maps", partial(self._send_grids, global_map.config, box, floor_mm,
                                  ceiling_mm, want, stamp, hits), sync)
        return int(box.rows * box.cols)

    def _send_grids(self, config: Any, box: Any, floor_mm: np.ndarray | None,
                    ceiling_mm: np.ndarray | None, want: list[str], stamp: float,
                    hits: np.ndarray | None = None) -> None:
        import dataclasses

        # a copy of the map over the box: the same thresholds, unbounded (what lay beyond a
        # configured bound was read as unknown), the same public reads
        copy = GlobalElevationMap(dataclasses.replace(config, width=None, length=None))
        if floor_mm is not None:
            copy.write_layer("floor_mm", floor_mm, box.grow(1))
        if hits is not None:
            copy.write_layer("hits", hits, box.grow(1))
        if ceiling_mm is not None:
            copy.write_layer("ceiling_mm", ceiling_mm, box)
        for layer in M.GRID_LAYERS:
            if layer in want:
                self._log(layer, M.grid_message(copy, layer, box, stamp), stamp)
        if "map" in want or "grid_map" in want:
            from .. import ros

            if "map" in want:
                self._log("map", ros.serialize(ros.occupancy_grid_msg(copy, box,
                                                                      stamp=stamp)), stamp)
            if "grid_map" in want:
                self._log("grid_map", ros.serialize(ros.grid_map_msg(copy, box, stamp=stamp)),
                          stamp)


class _Worker:
    """A thread that runs the latest job of each slot, and ``poll()``, every ``tick``
    seconds: message building and sending, off the mapping thread. A slot's job not started
    yet is replaced by a newer one (the newer message supersedes it), so the worker never
    falls behind by more than one job a slot.

    Handing a job over is a dict assignment: the worker is not woken (waking a thread costs
    the waker tens of microseconds of a busy machine's time, more in a virtual machine),
    it wakes on its own clock. When the mapping goes at its pace, the worker's turns mostly
    fall while the mapping thread waits for the next scan."""

    def __init__(self, tick: float, poll: Callable[[], None]) -> None:
        import queue

        self._tick = float(tick)
        self._poll = poll
        self._slots: dict[str, Callable[[], None]] = {}
        self._tokens: queue.SimpleQueue[Any] = queue.SimpleQueue()
        #: jobs that raised (the first is printed on stderr); the mapping goes on regardless
        self.errors = 0
        self._thread = threading.Thread(target=self._loop, name="baywindow-foxglove",
                                        daemon=True)
        self._thread.start()

    def put(self, slot: str, job: Callable[[], None]) -> None:
        """Leave ``job`` in ``slot`` for the worker's next turn (no wake-up)."""
        self._slots[slot] = job

    def _loop(self) -> None:
        import queue

        while True:
            try:
                token = self._tokens.get(timeout=self._tick)
            except queue.Empty:
                token = True
            self._call(self._poll)
            for slot in list(self._slots):
                job = self._slots.pop(slot, None)
                if job is not None:  # None: run already
                    self._call(job)
            if token is None:
                return
            if isinstance(token, threading.Event):  # a flush: everything before it is done
                token.set()

    def _call(self, job: Callable[[], None]) -> None:
        try:
            job()
        except Exception as exc:
            self.errors += 1
            if self.errors == 1:
                print(f"baywindow: live view: {type(exc).__name__}: {exc} (the mapping goes "
                      "on)", file=sys.stderr, flush=True)

    def flush(self, timeout: float = 30.0) -> None:
        """Wait until every job handed over has run."""
        done = threading.Event()
        self._tokens.put(done)
        done.wait(timeout)

    def close(self) -> None:
        """Run what is held, then stop."""
        self._tokens.put(None)
        self._thread.join(timeout=30.0)


class _Listener:
    """The server's callbacks: a new subscriber gets the channel's latest message at once."""

    def __init__(self, publisher: MapPublisher) -> None:
        self.publisher = publisher

    def on_subscribe(self, client: Any, channel: Any) -> None:
        self.publisher.republish(channel.topic)

    def __getattr__(self, name: str) -> Callable[..., Any]:
        if not name.startswith("on_"):
            raise AttributeError(name)
        return lambda *args, **kwargs: None  # every other callback: nothing to do


class LiveView:
    """A Foxglove WebSocket server publishing a run (foxglove-sdk; Foxglove connects to
    ``ws://HOST:PORT``).

    Parameters
    ----------
    port : int
        TCP port (0: any free one; :attr:`port` tells which).
    host : str
        Address to listen on: ``127.0.0.1`` this machine only, ``0.0.0.0`` every interface.
    scan_rate, window_rate, map_rate : float
        Messages per second, at most (see :class:`MapPublisher`), wall clock.
    map_cells : float or None
        Grid cells per second, at most (:class:`MapPublisher`): a large map's grids come
        less often.
    backlog : int
        Messages queued per client before the oldest is dropped.

    Raises
    ------
    OSError
        The port cannot be opened (in use, not allowed); the message names it.
    """

    def __init__(self, port: int = 8765, host: str = "127.0.0.1", *, scan_rate: float = 10.0,
                 window_rate: float = 2.0, map_rate: float = 1.0,
                 map_cells: float | None = MAP_CELLS, backlog: int = 64) -> None:
        fg = _foxglove()
        self.context = fg.Context()
        self.publisher = MapPublisher(self.context, clock="wall", scan_rate=scan_rate,
                                      window_rate=window_rate, map_rate=map_rate,
                                      map_cells=map_cells, threaded=True)
        try:
            self.server = fg.start_server(name="baywindow", host=host, port=port,
                                          context=self.context,
                                          server_listener=_Listener(self.publisher),
                                          message_backlog_size=backlog)
        except Exception as exc:  # the SDK raises its own error type
            self.publisher.close()
            raise OSError(f"Foxglove server on {host}:{port}: cannot start it: {exc}") from None
        self.host = host
        _warm_up()

    @property
    def port(self) -> int:
        """The port the server listens on."""
        return int(self.server.port)

    @property
    def url(self) -> str:
        """``ws://host:port`` to give Foxglove."""
        host = "localhost" if self.host in ("127.0.0.1", "0.0.0.0") else self.host
        return f"ws://{host}:{self.port}"

    def publish(self, mapper: Any, scan: Any, motor_angles: Any) -> None:
        """:meth:`MapPublisher.publish`."""
        self.publisher.publish(mapper, scan, motor_angles)

    def publish_maps(self, mapper: Any, stamp: float | None = None) -> None:
        """:meth:`MapPublisher.publish_maps`."""
        self.publisher.publish_maps(mapper, stamp)

    def publish_global_map(self, global_map: Any, stamp: float = 0.0,
                           paths: dict[str, np.ndarray] | None = None) -> None:
        """A global map's grids now (:meth:`MapPublisher.publish_global_map`; a merged map,
        on the calling thread), and with ``paths`` the robots' paths
        (:meth:`MapPublisher.publish_paths`)."""
        self.publisher.publish_global_map(global_map, stamp)
        if paths is not None:
            self.publisher.publish_paths(paths, stamp)

    def close(self) -> None:
        """Stop the worker thread and the server."""
        self.publisher.close()
        self.server.stop()

    def __enter__(self) -> LiveView:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _warm_up() -> None:
    """Load the kernels the mapping thread's reads use (numba's cache: milliseconds at the
    first call), so that the first scan with a viewer does not pay for it."""
    from ..config import GlobalMapConfig
    from ..grids.tiles import CellBox

    g = GlobalElevationMap(GlobalMapConfig())
    box = g.extent
    g.layer("floor_mm", CellBox(box.row0, box.col0, 1, 1, box.resolution))


class McapRecorder:
    """An MCAP file of a run: the live view's channels and the ROS 2 messages
    (:class:`MapPublisher` with ``ros2``), rates counted in scan time.

    Parameters
    ----------
    path : path-like
        The file; it must not exist.
    scan_rate, window_rate, map_rate : float or None
        Messages per second of scan time; ``scan_rate`` None (the default) keeps every scan.
    map_cells : float or None
        Grid cells per second of scan time, at most (:class:`MapPublisher`): a large map's
        grids come less often, so that an hour's file of a building stays bounded.
    ros2 : bool
        Also the ROS 2 messages (needs ``rosbags``).

    Raises
    ------
    FileExistsError
        If ``path`` exists (nothing is written).
    """

    def __init__(self, path: str | os.PathLike[str], *, scan_rate: float | None = None,
                 window_rate: float | None = 2.0, map_rate: float | None = 1.0,
                 map_cells: float | None = MAP_CELLS, ros2: bool = True) -> None:
        fg = _foxglove()
        path = os.fspath(path)
        if os.path.exists(path):
            raise FileExistsError(f"{path}: exists already; remove it or choose another name")
        self.path = path
        self.context = fg.Context()
        self.writer = fg.open_mcap(path, context=self.context)
        try:
            self.publisher = MapPublisher(self.context, clock="stamp", scan_rate=scan_rate,
                                          window_rate=window_rate, map_rate=map_rate,
                                          map_cells=map_cells, ros2=ros2)
        except BaseException:
            self.writer.close()
            raise

    def publish(self, mapper: Any, scan: Any, motor_angles: Any) -> None:
        """:meth:`MapPublisher.publish`."""
        self.publisher.publish(mapper, scan, motor_angles)

    def publish_maps(self, mapper: Any, stamp: float | None = None) -> None:
        """:meth:`MapPublisher.publish_maps`."""
        self.publisher.publish_maps(mapper, stamp)

    def close(self) -> None:
        """Finish the file (its summary and index)."""
        self.writer.close()

    def __enter__(self) -> McapRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class Pacer:
    """Sleeps so that scans go at ``rate`` × their recorded pace (``rate`` 0: no waiting):
    call :meth:`wait` with each scan's stamp before mapping it (or after: the CLI's
    ``on_scan`` hook waits after publishing, so the run goes one scan ahead)."""

    def __init__(self, rate: float) -> None:
        if not (math.isfinite(rate) and rate >= 0.0):
            raise ValueError(f"rate = {rate!r}: expected a factor ≥ 0 (1 the recorded pace, "
                             "0 as fast as possible)")
        self.rate = float(rate)
        self._start: tuple[float, float] | None = None

    def wait(self, stamp: float) -> None:
        """Wait until the scan stamped ``stamp`` is due."""
        if self.rate == 0.0:
            return
        now = time.monotonic()
        if self._start is None:
            self._start = (now, stamp)
            return
        due = self._start[0] + (stamp - self._start[1]) / self.rate
        if due > now:
            time.sleep(due - now)
