"""Publishing a run: a live Foxglove server (:class:`LiveView`) and MCAP files
(:class:`McapRecorder`), both fed by a :class:`MapPublisher` after every scan.

``pip install "baywindow[viz]"`` (foxglove-sdk; the ROS 2 messages of an MCAP file also need
``rosbags``). The channels (docs/live-view.md shows them in Foxglove):

====================== ========================= ==========================================
topic                  schema                    what
====================== ========================= ==========================================
``/scan``              ``foxglove.PointCloud``   the scan's valid beams, in ``laser``
``/bay_window/readings`` ``foxglove.PointCloud`` bay window cells that hold a reading,
                                                 ``base_link``
``/bay_window/derived`` ``foxglove.PointCloud``  cells the motion compensation filled in
``/bay_window/panes``  ``foxglove.SceneUpdate``  the three panes, ``base_link``
``/map/floor``         ``foxglove.Grid``         floor heights, metres, ``map``
``/map/ceiling``       ``foxglove.Grid``         ``ceiling_height − height``, metres
``/map/occupancy``     ``foxglove.Grid``         −1 unknown / 0 free / 100 occupied
``/tf``                ``foxglove.FrameTransforms`` ``map → odom → base_link → laser``
``/pose``              ``foxglove.PoseInFrame``  the robot in ``map``
====================== ========================= ==========================================

With ``ros2`` (MCAP files) also, CDR-encoded with ``ros2msg`` schemas: ``/map``
(``nav_msgs/msg/OccupancyGrid``), ``/grid_map`` (``grid_map_msgs/msg/GridMap``, layers
``floor``, ``ceiling``), ``/scan/points`` and ``/bay_window/points``
(``sensor_msgs/msg/PointCloud2``; the cells with fields ``elevation`` and ``kind``, 1 reading,
2 derived).

**Rates.** Each group of channels is published at most at its rate: the scan, frames and pose
at ``scan_rate``, the bay window at ``window_rate``, the grids (the costliest: the whole known
map is read) at ``map_rate``. A live view counts in wall-clock seconds, so its cost per second
is bounded however fast the mapping runs; a recorder counts in scan time, so a file is the
same however fast it was made. The SDK's send queue is per client and drops the oldest
message for a client that cannot keep up, so a slow viewer never blocks the mapping.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np

from . import messages as M

__all__ = ["LiveView", "MapPublisher", "McapRecorder", "Pacer", "observe_mappers"]

TOPICS = {"scan": "/scan", "readings": "/bay_window/readings", "derived": "/bay_window/derived",
          "panes": "/bay_window/panes", "floor": "/map/floor", "ceiling": "/map/ceiling",
          "occupancy": "/map/occupancy", "tf": "/tf", "pose": "/pose"}
ROS2_TOPICS = {"map": ("/map", "nav_msgs/msg/OccupancyGrid"),
               "grid_map": ("/grid_map", "grid_map_msgs/msg/GridMap"),
               "scan_points": ("/scan/points", "sensor_msgs/msg/PointCloud2"),
               "window_points": ("/bay_window/points", "sensor_msgs/msg/PointCloud2")}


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


def _check_rate(name: str, value: float | None) -> float:
    if value is None:
        return math.inf
    if not (isinstance(value, int | float) and value > 0.0):
        raise ValueError(f"{name} = {value!r}: expected a rate > 0 per second, or None")
    return float(value)


class MapPublisher:
    """Publishes the mapping state on Foxglove channels of a ``foxglove.Context``.

    Call :meth:`publish` after every :meth:`baywindow.Mapper.process`, and
    :meth:`publish_maps` at the end (everything, now). The latest message of every channel is
    kept: :meth:`republish` sends it again (a late viewer gets the current maps at once).
    Every method is called from the mapping thread (the maps are read there), except
    :meth:`republish`, which only re-sends kept messages.

    Parameters
    ----------
    context : foxglove.Context
        Where the channels go: a live server's, an MCAP writer's.
    clock : {"wall", "stamp"}
        The rates count wall-clock seconds (``time.monotonic``) or scan time.
    scan_rate, window_rate, map_rate : float or None
        Most messages per second of each group (see the module); None publishes every scan.
    ros2 : bool
        Also the ROS 2 channels (needs ``rosbags``).
    """

    def __init__(self, context: Any, *, clock: str = "wall", scan_rate: float | None = 10.0,
                 window_rate: float | None = 5.0, map_rate: float | None = 1.0,
                 ros2: bool = False) -> None:
        fg = _foxglove()
        from foxglove import channels as C

        if clock not in ("wall", "stamp"):
            raise ValueError(f"clock = {clock!r}: expected 'wall' or 'stamp'")
        self.clock = clock
        self.periods = {"scan": 1.0 / _check_rate("scan_rate", scan_rate),
                        "window": 1.0 / _check_rate("window_rate", window_rate),
                        "maps": 1.0 / _check_rate("map_rate", map_rate)}
        self._last = dict.fromkeys(self.periods, -math.inf)
        kinds = {"scan": C.PointCloudChannel, "readings": C.PointCloudChannel,
                 "derived": C.PointCloudChannel, "panes": C.SceneUpdateChannel,
                 "floor": C.GridChannel, "ceiling": C.GridChannel, "occupancy": C.GridChannel,
                 "tf": C.FrameTransformsChannel, "pose": C.PoseInFrameChannel}
        self.channels: dict[str, Any] = {k: kinds[k](TOPICS[k], context=context)
                                         for k in TOPICS}
        self.ros2 = ros2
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
        #: stamp of the last scan published, seconds
        self.last_stamp = 0.0

    # ------------------------------------------------------------------ sending
    def _log(self, key: str, msg: Any, stamp: float) -> None:
        t = max(int(round(stamp * 1e9)), 0)
        self.latest[key] = (msg, t)
        self.channels[key].log(msg, log_time=t)
        self.published[key] += 1

    def republish(self, topic: str | None = None) -> None:
        """Send the latest message of the channel on ``topic`` again (every channel's without
        it)."""
        for key, (msg, t) in list(self.latest.items()):
            if topic is None or self.channels[key].topic() == topic:
                self.channels[key].log(msg, log_time=t)

    def _due(self, group: str, now: float) -> bool:
        if now - self._last[group] >= self.periods[group] - 1e-9:
            self._last[group] = now
            return True
        return False

    # ------------------------------------------------------------------ what is sent
    def publish(self, mapper: Any, scan: Any, motor_angles: Any) -> None:
        """After ``mapper.process(scan, motor_angles, …)``: what is due of the scan, the
        frames, the pose, the bay window and the grids."""
        now = time.monotonic() if self.clock == "wall" else scan.stamp
        stamp = self.last_stamp = scan.stamp
        if self._due("scan", now):
            self._publish_scan(mapper, scan, motor_angles, stamp)
        if self._due("window", now):
            self._publish_window(mapper.local, stamp)
        if self._due("maps", now):
            self.publish_global_map(mapper.global_map, stamp)

    def publish_maps(self, mapper: Any, stamp: float | None = None) -> None:
        """The bay window and the grids now, whatever the rates (at the end of a run)."""
        st = self.last_stamp if stamp is None else float(stamp)
        self._publish_window(mapper.local, st)
        self.publish_global_map(mapper.global_map, st)

    def _publish_scan(self, mapper: Any, scan: Any, motor_angles: Any, stamp: float) -> None:
        angle = _mid_angle(motor_angles)
        self._log("tf", M.frame_transforms(mapper.map_from_odom, mapper.pose,
                                           mapper.config.sensor, angle, stamp), stamp)
        self._log("pose", M.pose_in_map(mapper.map_pose, stamp), stamp)
        cloud = M.scan_cloud(scan)
        self._log("scan", cloud, stamp)
        if self.ros2:
            from .. import ros

            ok = scan.valid
            rho, beta = scan.ranges[ok], scan.angles[ok]
            pts = np.column_stack([rho * np.cos(beta), rho * np.sin(beta), np.zeros(rho.size)])
            self._log("scan_points", ros.serialize(ros.point_cloud2_msg(
                pts, {"range": rho}, stamp=stamp, frame_id="laser")), stamp)

    def _publish_window(self, local: Any, stamp: float) -> None:
        from ..grids import SlidingBayWindowMap
        from ..ros import READING, bay_window_cells

        if not isinstance(local, SlidingBayWindowMap):  # the omni map has no panes
            return
        pts, elev, kind = bay_window_cells(local)
        read = kind == READING
        self._log("readings", M.cells_cloud(pts[read], elev[read], stamp), stamp)
        self._log("derived", M.cells_cloud(pts[~read], elev[~read], stamp), stamp)
        if self._panes_of != id(local):  # the panes stand still in base_link: once a map
            self._panes_of = id(local)
            self._log("panes", M.panes_scene(local, stamp), stamp)
        if self.ros2:
            from .. import ros

            self._log("window_points", ros.serialize(ros.point_cloud2_msg(
                pts, {"elevation": elev, "kind": kind.astype(np.float32)}, stamp=stamp,
                frame_id="base_link")), stamp)

    def publish_global_map(self, global_map: Any, stamp: float = 0.0) -> None:
        """The grids of a :class:`~baywindow.GlobalElevationMap` over its extent (and, with
        ``ros2``, the ``OccupancyGrid`` and ``GridMap``)."""
        box = global_map.extent
        for layer in M.GRID_LAYERS:
            self._log(layer, M.grid_message(global_map, layer, box, stamp), stamp)
        if self.ros2:
            from .. import ros

            self._log("map", ros.serialize(ros.occupancy_grid_msg(global_map, box,
                                                                  stamp=stamp)), stamp)
            self._log("grid_map", ros.serialize(ros.grid_map_msg(global_map, box,
                                                                 stamp=stamp)), stamp)

    def publish_local_map(self, local: Any, stamp: float = 0.0) -> None:
        """A bay window's cells and panes (and, with ``ros2``, the cells' cloud); nothing for
        another kind of local map."""
        self._publish_window(local, stamp)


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
    backlog : int
        Messages queued per client before the oldest is dropped.

    Raises
    ------
    OSError
        The port cannot be opened (in use, not allowed); the message names it.
    """

    def __init__(self, port: int = 8765, host: str = "127.0.0.1", *, scan_rate: float = 10.0,
                 window_rate: float = 5.0, map_rate: float = 1.0, backlog: int = 64) -> None:
        fg = _foxglove()
        self.context = fg.Context()
        self.publisher = MapPublisher(self.context, clock="wall", scan_rate=scan_rate,
                                      window_rate=window_rate, map_rate=map_rate)
        try:
            self.server = fg.start_server(name="baywindow", host=host, port=port,
                                          context=self.context,
                                          server_listener=_Listener(self.publisher),
                                          message_backlog_size=backlog)
        except Exception as exc:  # the SDK raises its own error type
            raise OSError(f"Foxglove server on {host}:{port}: cannot start it: {exc}") from None
        self.host = host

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

    def close(self) -> None:
        """Stop the server."""
        self.server.stop()

    def __enter__(self) -> LiveView:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class McapRecorder:
    """An MCAP file of a run: the live view's channels and the ROS 2 messages
    (:class:`MapPublisher` with ``ros2``), rates counted in scan time.

    Parameters
    ----------
    path : path-like
        The file; it must not exist.
    scan_rate, window_rate, map_rate : float or None
        Messages per second of scan time; ``scan_rate`` None (the default) keeps every scan.
    ros2 : bool
        Also the ROS 2 messages (needs ``rosbags``).

    Raises
    ------
    FileExistsError
        If ``path`` exists (nothing is written).
    """

    def __init__(self, path: str | os.PathLike[str], *, scan_rate: float | None = None,
                 window_rate: float | None = 2.0, map_rate: float | None = 1.0,
                 ros2: bool = True) -> None:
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
                                          ros2=ros2)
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
    call :meth:`wait` with each scan's stamp before mapping it."""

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


@contextmanager
def observe_mappers(callback: Callable[[Any, Any, Any], None],
                    before: Callable[[Any], None] | None = None) -> Iterator[None]:
    """While inside, every :meth:`baywindow.Mapper.process` call is followed by
    ``callback(mapper, scan, motor_angles)`` (and preceded by ``before(scan)``): how the
    ``demo`` and ``run`` verbs, whose loops make their own mappers, reach them. Restored on
    leaving."""
    from ..mapper import Mapper

    original = Mapper.process

    def process(self: Any, scan: Any, motor_angles: Any, *args: Any, **kwargs: Any) -> int:
        if before is not None:
            before(scan)
        written = original(self, scan, motor_angles, *args, **kwargs)
        callback(self, scan, motor_angles)
        return written

    Mapper.process = process  # type: ignore[method-assign]
    try:
        yield
    finally:
        Mapper.process = original  # type: ignore[method-assign]
