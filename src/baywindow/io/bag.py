"""Recording and replay as ROS bags, through the pure-Python ``rosbags`` package.

``pip install 'baywindow[ros]'``. What a run receives is written as the messages a ROS robot
publishes: the scans as ``sensor_msgs/LaserScan`` on ``/scan``, the sweep motor's angle as
``sensor_msgs/JointState`` on ``/joint_states`` (joint ``sweep_motor``, at the first and the last
beam of every scan) and the odometry as ``nav_msgs/Odometry`` on ``/odom`` (same instants).
Replay reads ROS 1 (``.bag``) and ROS 2 bags (sqlite3 or MCAP storage, a bag folder or a bare
``.mcap``/``.db3`` file) alike, with configurable topic names, and takes
the odometry from ``/tf`` and ``/tf_static`` (the chain ``odom → … → base_link``) when the
odometry topic holds none. A motor joint
that is not in the bag is an error that lists the joints the bag has (a robot's
``/joint_states`` usually lists its wheels first), and so is missing odometry unless the robot
is declared standing. Stamps that go backwards and gaps are reported, not fatal.
"""

from __future__ import annotations

import bisect
import functools
import gc
import math
import os
import struct
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..geometry import Pose2D, _derived, wrap_angle
from ..motion import interpolate_pose, value_on_track
from ..ros import split_stamp
from ..scan import LaserScan

if TYPE_CHECKING:
    from ..config import SensorConfig

__all__ = ["MOTOR_JOINT", "BagError", "BagRecorder", "BagReport", "decode_message", "read_bag",
           "ros_roundtrip", "write_bag"]

MOTOR_JOINT = "sweep_motor"


class BagError(ValueError):
    """A bag cannot be replayed; the message names the file and the problem."""


def _rosbags():
    try:
        import rosbags  # noqa: F401
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("ROS bags need rosbags: pip install 'baywindow[ros]'") from exc


def _join(sec: int, nsec: int) -> float:
    return sec + nsec * 1e-9


def _t(t: float) -> float:
    """A time as it comes back from a message stamp."""
    return _join(*split_stamp(t))


def _quat_yaw(yaw: float) -> tuple[float, float]:
    return math.sin(yaw / 2.0), math.cos(yaw / 2.0)


def _yaw(z: float, w: float) -> float:
    return 2.0 * math.atan2(z, w)


def ros_roundtrip(scan: LaserScan, odom_first: Pose2D, odom_last: Pose2D
                  ) -> tuple[LaserScan, float, float, Pose2D, Pose2D]:
    """A scan and its poses as they come back from the messages: float32 scan fields, stamps
    to the nanosecond, yaw through a quaternion. Returns ``(scan, t_first, t_last, odom_first,
    odom_last)``; a direct run fed with these maps exactly as a replay of the bag does."""
    f32 = np.float32
    stamp = _t(scan.stamp)
    ranges = scan.ranges.astype(np.float32).astype(np.float64)
    s = LaserScan(ranges=ranges, angle_min=float(f32(scan.angle_min)),
                  angle_increment=float(f32(scan.angle_increment)),
                  time_increment=float(f32(scan.time_increment)),
                  range_min=float(f32(scan.range_min)), range_max=float(f32(scan.range_max)),
                  stamp=stamp, scan_time=float(f32(scan.scan_time)))
    t_last = _t(stamp + (len(s) - 1) * s.time_increment)

    def pose(p: Pose2D) -> Pose2D:
        return Pose2D(p.x, p.y, _yaw(*_quat_yaw(p.yaw)))

    return s, stamp, t_last, pose(odom_first), pose(odom_last)


class BagRecorder:
    """Record ``(scan, motor_angles, odom_first, odom_last)`` frames, one at a time, into a ROS 2
    bag (a folder) or, with ``ros1``, a ROS 1 ``.bag`` file: what :func:`write_bag` writes, for
    a run that records as it goes (``baywindow run --record``). Use it as a context manager,
    or call :meth:`close`: the bag is complete (a ROS 2 bag's ``metadata.yaml`` is written)
    only then.

    The motor angle and the odometry are recorded at the first and the last beam of every
    scan, the odometry on ``odom_topic`` or, with ``odometry_on_tf``, as ``odom → base_link``
    on ``/tf``. A scan is recorded as the messages hold it: float32 fields, nanosecond stamps,
    each pose's yaw through a quaternion (:func:`ros_roundtrip` gives the same values back, so
    a run that maps those maps exactly as a replay of the bag does).

    Parameters
    ----------
    path : path-like
        The bag folder (ROS 2) or ``.bag`` file (ROS 1); it must not exist.
    ros1 : bool
        A ROS 1 bag.
    scan_topic, joint_topic, odom_topic : str
        The topics.
    odometry_on_tf : bool
        The odometry as ``odom → base_link`` on ``/tf`` instead of ``nav_msgs/Odometry``.
    joint_name : str
        The motor's joint.
    other_joints : tuple of str
        Joints listed before the motor's in every ``JointState`` (at position 0), as a robot's
        wheels are.
    odometry : bool
        False records no odometry.
    map_from_odom : sequence of (float, Pose2D)
        ``(time, transform)`` pairs, a localiser's corrections: to ``/tf`` as ``map → odom``,
        each before the first scan at or after its time.
    storage : str
        A ROS 2 bag's storage: ``"sqlite3"`` or ``"mcap"`` (the default of ROS 2 since Iron); a
        ROS 1 bag has its own.
    sensor : SensorConfig, optional
        The sensor's mount, recorded as a robot's ``robot_state_publisher`` would: on
        ``/tf_static`` ``base_link → laser_mount`` (the mount's translation), and on ``/tf``
        ``laser_mount → laser`` at every motor sample (``Rz(motor) · Rx(−90°)``, or
        ``Ry(motor)`` for the horizontal mounting), so that ROS tools can place the scans and
        :func:`read_bag` can warn when a replay's configuration puts the sensor elsewhere.
        Without it the bag holds no transform of the sensor.

    Raises
    ------
    FileExistsError
        If ``path`` exists already (nothing is written).
    ValueError
        An unknown ``storage``.
    ImportError
        Without rosbags (the ``ros`` extra).
    """

    def __init__(self, path: str | os.PathLike[str], *, ros1: bool = False,
                 scan_topic: str = "/scan", joint_topic: str = "/joint_states",
                 odom_topic: str = "/odom", odometry_on_tf: bool = False,
                 joint_name: str = MOTOR_JOINT, other_joints: tuple[str, ...] = (),
                 odometry: bool = True, map_from_odom: Sequence[tuple[float, Pose2D]] = (),
                 storage: str = "sqlite3", sensor: SensorConfig | None = None) -> None:
        _rosbags()
        from rosbags.typesys import Stores, get_typestore

        if storage not in ("sqlite3", "mcap"):
            raise ValueError(f"storage = {storage!r}: expected 'sqlite3' or 'mcap'")
        path = Path(path)
        if path.exists():
            raise FileExistsError(f"{path}: exists already; remove it or choose another name")
        self.path = path
        self.ros1 = ros1
        self.joint_name = joint_name
        self.other_joints = tuple(other_joints)
        self.odometry_on_tf = odometry_on_tf
        #: Frames recorded so far.
        self.frames = 0
        store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
        if "tf2_msgs/msg/TFMessage" not in store.types:  # the ROS 1 store lacks it
            from rosbags.typesys import get_types_from_msg
            store.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms",
                                              "tf2_msgs/msg/TFMessage"))
        self._types = store.types
        writer: Any  # rosbag1's or rosbag2's Writer: the same calls
        if ros1:
            from rosbags.rosbag1 import Writer as Writer1
            writer = Writer1(path)
            self._serialize = store.serialize_ros1
        else:
            from rosbags.rosbag2 import StoragePlugin
            from rosbags.rosbag2 import Writer as Writer2
            writer = Writer2(path, version=9, storage_plugin=StoragePlugin.MCAP
                             if storage == "mcap" else StoragePlugin.SQLITE3)
            self._serialize = store.serialize_cdr
        writer.open()
        self._writer: Any = writer
        try:
            self._c_scan = writer.add_connection(scan_topic, "sensor_msgs/msg/LaserScan",
                                                 typestore=store)
            self._c_joint = writer.add_connection(joint_topic, "sensor_msgs/msg/JointState",
                                                  typestore=store)
            self._c_tf = None
            if odometry_on_tf or map_from_odom or sensor is not None:
                self._c_tf = writer.add_connection("/tf", "tf2_msgs/msg/TFMessage",
                                                   typestore=store)
            self._sensor = sensor
            self._c_tf_static = None
            if sensor is not None:
                # latched, as tf2's static broadcaster publishes it: a listener that starts
                # after the first message (RViz on `ros2 bag play`) still gets it
                self._c_tf_static = writer.add_connection(
                    "/tf_static", "tf2_msgs/msg/TFMessage", typestore=store,
                    **({"latching": 1} if ros1 else {"offered_qos_profiles": _latched_qos()}))
            if not odometry:
                self._c_odom = None
            elif odometry_on_tf:
                self._c_odom = self._c_tf
            else:
                self._c_odom = writer.add_connection(odom_topic, "nav_msgs/msg/Odometry",
                                                     typestore=store)
        except BaseException:
            writer.close()
            raise
        self._corrections = sorted(map_from_odom, key=lambda c: c[0])
        self._last_ns = -1

    def _header(self, t: float, frame: str) -> Any:
        T = self._types
        sec, nsec = split_stamp(t)
        if self.ros1:
            return T["std_msgs/msg/Header"](seq=0, stamp=T["builtin_interfaces/msg/Time"](
                sec=sec, nanosec=nsec), frame_id=frame)
        return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](
            sec=sec, nanosec=nsec), frame_id=frame)

    def _odom_msg(self, t: float, p: Pose2D) -> Any:
        g = self._types
        z, w = _quat_yaw(p.yaw)
        pose = g["geometry_msgs/msg/Pose"](
            position=g["geometry_msgs/msg/Point"](x=p.x, y=p.y, z=0.0),
            orientation=g["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=z, w=w))
        zero = g["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
        return g["nav_msgs/msg/Odometry"](
            header=self._header(t, "odom"), child_frame_id="base_link",
            pose=g["geometry_msgs/msg/PoseWithCovariance"](pose=pose,
                                                           covariance=np.zeros(36)),
            twist=g["geometry_msgs/msg/TwistWithCovariance"](
                twist=g["geometry_msgs/msg/Twist"](linear=zero, angular=zero),
                covariance=np.zeros(36)))

    def _transform(self, t: float, parent: str, child: str, o: Pose2D) -> Any:
        z, w = _quat_yaw(o.yaw)
        return self._tf3(t, parent, child, (o.x, o.y, 0.0), (0.0, 0.0, z, w))

    def _tf3(self, t: float, parent: str, child: str, xyz: tuple[float, float, float],
             q: tuple[float, float, float, float]) -> Any:
        T = self._types
        return T["geometry_msgs/msg/TransformStamped"](
            header=self._header(t, parent), child_frame_id=child,
            transform=T["geometry_msgs/msg/Transform"](
                translation=T["geometry_msgs/msg/Vector3"](x=xyz[0], y=xyz[1], z=xyz[2]),
                rotation=T["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3])))

    def _laser_rotation(self, motor: float) -> tuple[float, float, float, float]:
        """``laser_mount → laser`` at motor angle ``motor`` (radians), as ``(x, y, z, w)``."""
        h = 0.5 * float(motor)
        assert self._sensor is not None
        if self._sensor.mounting == "horizontal":
            return (0.0, math.sin(h), 0.0, math.cos(h))  # Ry(motor)
        r = math.sqrt(0.5)  # Rz(motor) · Rx(−90°)
        return _qmul((0.0, 0.0, math.sin(h), math.cos(h)), (-r, 0.0, 0.0, r))

    def _log_time(self, t: float) -> int:
        # logged in the order received, as a live recorder does: never before the last
        self._last_ns = max(int(round(t * 1e9)), self._last_ns + 1)
        return self._last_ns

    def write(self, scan: LaserScan, motor_angles: np.ndarray | tuple[float, float],
              odom_first: Pose2D, odom_last: Pose2D) -> None:
        """Record one scan, the motor angle at its first and last beam (``motor_angles`` per
        beam or ``(first, last)``, radians) and the odometry there.

        Raises
        ------
        ValueError
            After :meth:`close`.
        """
        if self._writer is None:
            raise ValueError(f"{self.path}: the recorder is closed")
        T = self._types
        w, ser = self._writer, self._serialize
        # the poses go into the messages as given: their yaw makes one trip through a
        # quaternion, as in ros_roundtrip (the round-tripped poses would make two)
        s, t0, t1, _o0, _o1 = ros_roundtrip(scan, odom_first, odom_last)
        if self._c_tf_static is not None and self.frames == 0:
            sensor = self._sensor
            assert sensor is not None
            mount = (sensor.mount_x, sensor.mount_y, sensor.mount_z)
            w.write(self._c_tf_static, self._log_time(t0), ser(
                T["tf2_msgs/msg/TFMessage"](transforms=[self._tf3(
                    t0, "base_link", "laser_mount", mount, (0.0, 0.0, 0.0, 1.0))]),
                "tf2_msgs/msg/TFMessage"))
        while self._corrections and self._corrections[0][0] <= t1:
            tc, corr = self._corrections.pop(0)
            w.write(self._c_tf, self._log_time(tc), ser(
                T["tf2_msgs/msg/TFMessage"](transforms=[self._transform(tc, "map", "odom",
                                                                         corr)]),
                "tf2_msgs/msg/TFMessage"))
        motor = motor_angles
        m0, m1 = (motor[0], motor[-1]) if not isinstance(motor, tuple) else motor
        n = len(s)
        msg = T["sensor_msgs/msg/LaserScan"](
            header=self._header(t0, "laser"), angle_min=s.angle_min,
            angle_max=s.angle_min + (n - 1) * s.angle_increment,
            angle_increment=s.angle_increment, time_increment=s.time_increment,
            scan_time=s.scan_time, range_min=s.range_min, range_max=s.range_max,
            ranges=s.ranges.astype(np.float32), intensities=np.zeros(0, np.float32))
        w.write(self._c_scan, self._log_time(t0), ser(msg, "sensor_msgs/msg/LaserScan"))
        for t, ang, o in ((t0, m0, odom_first), (t1, m1, odom_last)):
            js = T["sensor_msgs/msg/JointState"](
                header=self._header(t, "base_link"), name=[*self.other_joints, self.joint_name],
                position=np.array([0.0] * len(self.other_joints) + [float(ang)]),
                velocity=np.zeros(0), effort=np.zeros(0))
            w.write(self._c_joint, self._log_time(t), ser(js, "sensor_msgs/msg/JointState"))
            if self._sensor is not None:
                w.write(self._c_tf, self._log_time(t), ser(
                    T["tf2_msgs/msg/TFMessage"](transforms=[self._tf3(
                        t, "laser_mount", "laser", (0.0, 0.0, 0.0),
                        self._laser_rotation(ang))]), "tf2_msgs/msg/TFMessage"))
            if self._c_odom is None:
                pass
            elif self.odometry_on_tf:
                w.write(self._c_odom, self._log_time(t), ser(
                    T["tf2_msgs/msg/TFMessage"](transforms=[self._transform(
                        t, "odom", "base_link", o)]), "tf2_msgs/msg/TFMessage"))
            else:
                w.write(self._c_odom, self._log_time(t),
                        ser(self._odom_msg(t, o), "nav_msgs/msg/Odometry"))
        self.frames += 1

    def close(self) -> None:
        """Finish the bag (a ROS 2 bag's ``metadata.yaml``); a second call does nothing."""
        if self._writer is not None:
            writer, self._writer = self._writer, None
            writer.close()

    def __enter__(self) -> BagRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _latched_qos() -> list[Any]:
    """The QoS a ROS 2 bag records for a latched topic (``/tf_static``): reliable,
    transient-local, as tf2's static broadcaster offers it (what rosbags' own converter gives a
    ROS 1 latched topic)."""
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    never = QosTime(2147483647, 4294967295)
    return [Qos(QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL,
                never, never, QosLiveliness.AUTOMATIC, never,
                avoid_ros_namespace_conventions=False)]


def write_bag(path: str | os.PathLike[str],
              frames: Iterable[tuple[LaserScan, np.ndarray | tuple[float, float], Pose2D,
                                     Pose2D]],
              *, ros1: bool = False, scan_topic: str = "/scan",
              joint_topic: str = "/joint_states", odom_topic: str = "/odom",
              odometry_on_tf: bool = False, joint_name: str = MOTOR_JOINT,
              other_joints: tuple[str, ...] = (), odometry: bool = True,
              map_from_odom: Sequence[tuple[float, Pose2D]] = (),
              storage: str = "sqlite3", sensor: SensorConfig | None = None) -> Path:
    """Record ``(scan, motor_angles, odom_first, odom_last)`` frames into a ROS 2 bag (a folder)
    or, with ``ros1``, a ROS 1 ``.bag`` file (:class:`BagRecorder`, whose parameters these
    are); return the path.

    Raises
    ------
    FileExistsError
        If ``path`` exists already (nothing is written).
    """
    with BagRecorder(path, ros1=ros1, scan_topic=scan_topic, joint_topic=joint_topic,
                     odom_topic=odom_topic, odometry_on_tf=odometry_on_tf,
                     joint_name=joint_name, other_joints=other_joints, odometry=odometry,
                     map_from_odom=map_from_odom, storage=storage, sensor=sensor) as rec:
        for scan, motor, odom_first, odom_last in frames:
            rec.write(scan, motor, odom_first, odom_last)
    return rec.path


# ------------------------------------------------------------------ fast message decoding
# The four message types replay reads, decoded straight from their bytes (ROS 2 CDR, little
# endian, and ROS 1 serialisation) into what replay keeps: about 20 times faster than building
# rosbags' message objects. Every decoder walks the whole message and checks that it ends
# where the bytes do; anything else (a big-endian CDR message, another layout, a short
# buffer) goes to rosbags' own deserialiser, which decides. (The layouts are those of ROS 1
# Noetic and ROS 2 Humble onwards; these four messages have not changed in either.)
_U32 = struct.Struct("<I")
_I32U32 = struct.Struct("<iI")
_U32X3 = struct.Struct("<III")
_F32X7 = struct.Struct("<7f")
_F64X7 = struct.Struct("<7d")


class _Mismatch(Exception):
    """The bytes are not the layout a fast decoder expects."""


_u32 = _U32.unpack_from


def _start(buf: bytes, ros1: bool) -> int:
    """Where the message's fields begin: after a CDR message's encapsulation header (little
    endian only), at 0 for ROS 1."""
    if ros1:
        return 0
    if len(buf) < 4 or buf[0] != 0 or buf[1] != 1:
        raise _Mismatch
    return 4


def _al(pos: int, n: int, ros1: bool) -> int:
    """``pos`` aligned for a primitive of ``n`` bytes (CDR: from the byte after the 4-byte
    encapsulation header; ROS 1: no alignment)."""
    return pos if ros1 else pos + ((4 - pos) % n)


def _string(buf: bytes, pos: int, ros1: bool) -> tuple[str, int]:
    """A string at ``pos`` (its length aligned first) and the position after it."""
    pos = _al(pos, 4, ros1)
    (n,) = _u32(buf, pos)
    pos += 4
    end = pos + n
    if end > len(buf):
        raise _Mismatch
    if ros1:
        return buf[pos:end].decode("utf-8"), end
    if not n or buf[end - 1] != 0:  # CDR strings carry their NUL
        raise _Mismatch
    return buf[pos:end - 1].decode("utf-8"), end


def _skip_string(buf: bytes, pos: int, ros1: bool) -> int:
    pos = _al(pos, 4, ros1)
    return pos + 4 + _u32(buf, pos)[0]


def _header(buf: bytes, pos: int, ros1: bool) -> tuple[float, int]:
    """A header's stamp (seconds; a ROS 1 header starts with its seq) and the position after
    its frame id."""
    if ros1:
        _seq, sec, nsec = _U32X3.unpack_from(buf, pos)
        return _join(sec, nsec), _skip_string(buf, pos + 12, ros1)
    sec, nsec = _I32U32.unpack_from(buf, pos)
    return _join(sec, nsec), _skip_string(buf, pos + 8, ros1)


def _array(buf: bytes, pos: int, ros1: bool, dtype: str, size: int
           ) -> tuple[np.ndarray, int]:
    """A sequence of numbers at ``pos`` and the position after it; an empty sequence has no
    padding (as Fast-CDR and rosbags write it)."""
    pos = _al(pos, 4, ros1)
    (n,) = _u32(buf, pos)
    pos += 4
    if n:
        pos = _al(pos, size, ros1)
    end = pos + n * size
    if end > len(buf):
        raise _Mismatch
    return np.frombuffer(buf, dtype=dtype, count=n, offset=pos), end


def _end(buf: bytes, pos: int, ros1: bool) -> None:
    """The message must end here (a CDR message may be padded to a multiple of 4 bytes)."""
    if pos > len(buf) or len(buf) - pos > (0 if ros1 else 3):
        raise _Mismatch


def _fast_scan(raw: bytes, ros1: bool) -> tuple[Any, ...]:
    stamp, pos = _header(raw, _start(raw, ros1), ros1)
    pos = _al(pos, 4, ros1)
    # angle_min, angle_max, angle_increment, time_increment, scan_time, range_min, range_max
    f = _F32X7.unpack_from(raw, pos)
    ranges, pos = _array(raw, pos + 28, ros1, "<f4", 4)
    pos = _skip_array(raw, pos, ros1, 4)  # intensities
    _end(raw, pos, ros1)
    return stamp, ranges, f[0], f[2], f[3], f[4], f[5], f[6]


def _skip_array(buf: bytes, pos: int, ros1: bool, size: int) -> int:
    """The position after a sequence of numbers of ``size`` bytes at ``pos``."""
    pos = _al(pos, 4, ros1)
    (n,) = _u32(buf, pos)
    pos += 4
    return (_al(pos, size, ros1) if n else pos) + n * size


_DOUBLES: dict[int, struct.Struct] = {}


def _fast_joints(raw: bytes, ros1: bool) -> tuple[float, list[str], tuple[float, ...]]:
    stamp, pos = _header(raw, _start(raw, ros1), ros1)
    pos = _al(pos, 4, ros1)
    (count,) = _u32(raw, pos)
    pos += 4
    names = []
    for _ in range(count):
        name, pos = _string(raw, pos, ros1)
        names.append(name)
    pos = _al(pos, 4, ros1)
    (n,) = _u32(raw, pos)
    pos += 4
    if n:
        pos = _al(pos, 8, ros1)
    st = _DOUBLES.get(n)
    if st is None:
        st = _DOUBLES.setdefault(n, struct.Struct(f"<{n}d"))
    position = st.unpack_from(raw, pos)
    pos = _skip_array(raw, pos + 8 * n, ros1, 8)  # velocity
    pos = _skip_array(raw, pos, ros1, 8)  # effort
    _end(raw, pos, ros1)
    return stamp, names, position


#: An Odometry's pose covariance, twist and twist covariance: 78 float64 after its pose.
_ODOM_TAIL = (36 + 6 + 36) * 8


def _fast_odom(raw: bytes, ros1: bool) -> tuple[float, float, float, float, float]:
    stamp, pos = _header(raw, _start(raw, ros1), ros1)
    pos = _al(_skip_string(raw, pos, ros1), 8, ros1)  # after child_frame_id
    px, py, _pz, _qx, _qy, qz, qw = _F64X7.unpack_from(raw, pos)
    _end(raw, pos + 56 + _ODOM_TAIL, ros1)
    return stamp, px, py, qz, qw


def _fast_tf(raw: bytes, ros1: bool) -> list[tuple[Any, ...]]:
    """``(parent, child, stamp, tx, ty, tz, qx, qy, qz, qw)`` per transform of a TFMessage."""
    pos = _al(_start(raw, ros1), 4, ros1)
    (count,) = _u32(raw, pos)
    pos += 4
    out = []
    for _ in range(count):
        if ros1:
            _seq, sec, nsec = _U32X3.unpack_from(raw, pos)
            pos += 12
        else:
            pos = _al(pos, 4, ros1)
            sec, nsec = _I32U32.unpack_from(raw, pos)
            pos += 8
        parent, pos = _string(raw, pos, ros1)
        child, pos = _string(raw, pos, ros1)
        pos = _al(pos, 8, ros1)
        tx, ty, tz, qx, qy, qz, qw = _F64X7.unpack_from(raw, pos)
        pos += 56
        out.append((parent, child, _join(sec, nsec), tx, ty, tz, qx, qy, qz, qw))
    _end(raw, pos, ros1)
    return out


def _slow(msg: Any, topic_kind: str) -> Any:
    """What the fast decoders return, from a message rosbags built."""
    if topic_kind == "scan":
        return (_join(msg.header.stamp.sec, msg.header.stamp.nanosec),
                np.asarray(msg.ranges), float(msg.angle_min), float(msg.angle_increment),
                float(msg.time_increment), float(msg.scan_time), float(msg.range_min),
                float(msg.range_max))
    if topic_kind == "joints":
        return (_join(msg.header.stamp.sec, msg.header.stamp.nanosec), list(msg.name),
                tuple(float(v) for v in msg.position))
    if topic_kind == "odom":
        q = msg.pose.pose.orientation
        return (_join(msg.header.stamp.sec, msg.header.stamp.nanosec),
                msg.pose.pose.position.x, msg.pose.pose.position.y, q.z, q.w)
    return [(tf.header.frame_id, tf.child_frame_id,
             _join(tf.header.stamp.sec, tf.header.stamp.nanosec), tf.transform.translation.x,
             tf.transform.translation.y, tf.transform.translation.z, tf.transform.rotation.x,
             tf.transform.rotation.y, tf.transform.rotation.z, tf.transform.rotation.w)
            for tf in msg.transforms]


_FAST = {"scan": _fast_scan, "joints": _fast_joints, "odom": _fast_odom, "tf": _fast_tf}

# The CDR (ROS 2) decoders of scan, joints and odometry written out, without the helpers'
# calls (a long replay decodes five messages a scan): the same checks and results as
# _fast_scan, _fast_joints and _fast_odom with ros1 False. CDR aligns a primitive of n bytes
# at an offset from byte 4 (after the encapsulation header) that is a multiple of n.
_I32U32U32 = struct.Struct("<iII")
_F32X7U32 = struct.Struct("<7fI")


def _cdr_head(raw: bytes) -> tuple[float, int]:
    """A CDR message's header stamp and the position after its frame id."""
    if len(raw) < 4 or raw[0] != 0 or raw[1] != 1:
        raise _Mismatch
    sec, nsec, n = _I32U32U32.unpack_from(raw, 4)
    return _join(sec, nsec), 16 + n


def _cdr_scan(raw: bytes) -> tuple[Any, ...]:
    stamp, pos = _cdr_head(raw)
    pos += (4 - pos) % 4
    # angle_min, angle_max, angle_increment, time_increment, scan_time, range_min,
    # range_max, then the ranges' count (4-aligned: so are the float32 ranges)
    f = _F32X7U32.unpack_from(raw, pos)
    n = f[7]
    pos += 32
    end = pos + 4 * n
    if end > len(raw):
        raise _Mismatch
    ranges = np.frombuffer(raw, dtype="<f4", count=n, offset=pos)
    (m,) = _u32(raw, end)  # intensities
    pos = end + 4 + 4 * m
    if pos > len(raw) or len(raw) - pos > 3:
        raise _Mismatch
    return stamp, ranges, f[0], f[2], f[3], f[4], f[5], f[6]


def _cdr_joints(raw: bytes) -> tuple[float, list[str], tuple[float, ...]]:
    stamp, pos = _cdr_head(raw)
    pos += (4 - pos) % 4
    (count,) = _u32(raw, pos)
    pos += 4
    names = []
    size = len(raw)
    for _ in range(count):
        pos += (4 - pos) % 4
        (n,) = _u32(raw, pos)
        pos += 4
        end = pos + n
        if end > size or not n or raw[end - 1] != 0:  # CDR strings carry their NUL
            raise _Mismatch
        names.append(raw[pos:end - 1].decode("utf-8"))
        pos = end
    pos += (4 - pos) % 4
    (n,) = _u32(raw, pos)
    pos += 4
    if n:
        pos += (4 - pos) % 8
    st = _DOUBLES.get(n)
    if st is None:
        st = _DOUBLES.setdefault(n, struct.Struct(f"<{n}d"))
    position = st.unpack_from(raw, pos)
    pos += 8 * n
    for _ in range(2):  # velocity, effort
        pos += (4 - pos) % 4
        (m,) = _u32(raw, pos)
        pos += 4
        if m:
            pos += (4 - pos) % 8
        pos += 8 * m
    if pos > size or size - pos > 3:
        raise _Mismatch
    return stamp, names, position


def _cdr_odom(raw: bytes) -> tuple[float, float, float, float, float]:
    stamp, pos = _cdr_head(raw)
    pos += (4 - pos) % 4
    (n,) = _u32(raw, pos)  # child_frame_id
    pos += 4 + n
    pos += (4 - pos) % 8
    px, py, _pz, _qx, _qy, qz, qw = _F64X7.unpack_from(raw, pos)
    pos += 56 + _ODOM_TAIL
    if pos > len(raw) or len(raw) - pos > 3:
        raise _Mismatch
    return stamp, px, py, qz, qw


_FAST_CDR: dict[str, Callable[[bytes], Any]] = {
    "scan": _cdr_scan, "joints": _cdr_joints, "odom": _cdr_odom,
    "tf": functools.partial(_fast_tf, ros1=False)}


def decode_message(raw: bytes, kind: str, ros1: bool,
                   deserialize: Callable[[bytes], Any] | None = None) -> Any:
    """One message of replay's kinds (``"scan"``, ``"joints"``, ``"odom"``, ``"tf"``) as the
    tuples replay keeps, decoded from its bytes; ``deserialize(raw)`` (rosbags') when the
    bytes are not the layout expected (it raises if they are bad)."""
    try:
        return _FAST[kind](raw, ros1)
    except (_Mismatch, struct.error, ValueError, UnicodeDecodeError):
        if deserialize is None:
            raise ValueError(f"a {kind} message does not decode") from None
        return _slow(deserialize(raw), kind)


@dataclass
class BagReport:
    """What a replay found in the bag."""

    path: str
    scans: int = 0
    backwards: int = 0
    gaps: list[tuple[float, float]] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)
    odometry_from: str = ""
    #: how many ``map → odom`` transforms were found on ``/tf`` (localiser corrections)
    corrections: int = 0
    #: what in the bag may make the map wrong, each a sentence (stamps replaced, beams
    #: untimed, a sensor mount that disagrees with ``/tf``)
    warnings: list[str] = field(default_factory=list)
    #: the scans' frame's origin in ``base_link`` by ``/tf_static`` and ``/tf`` (metres), or
    #: None where the bag does not say
    laser_in_base: tuple[float, float, float] | None = None

    def lines(self, warnings: bool = True) -> list[str]:
        """The report as lines of text; with ``warnings`` the warnings too (``baywindow
        replay`` prints them on stderr instead)."""
        out = [f"{self.path}: {self.scans} scans, odometry from {self.odometry_from}"]
        if self.corrections:
            out.append(f"  {self.corrections} map → odom transforms on /tf: the maps are in map")
        if self.backwards:
            out.append(f"  {self.backwards} scans whose stamps went backwards were skipped")
        for t, dt in self.gaps[:5]:
            out.append(f"  gap of {dt:.2f} s between scans at t = {t:.2f} s")
        if len(self.gaps) > 5:
            out.append(f"  … and {len(self.gaps) - 5} more gaps")
        for m in self.missing:
            out.append(f"  {m}")
        if warnings:
            out.extend(f"  warning: {w}" for w in self.warnings)
        return out


#: The decoder each topic kind of :func:`read_bag` takes (``/tf_static`` is a TFMessage).
_DECODER = {"scan": "scan", "joints": "joints", "odom": "odom", "tf": "tf", "tf_static": "tf"}
#: How far (metres, on any axis) the laser frame of a bag's ``/tf`` may lie from the
#: configuration's sensor mount before :func:`read_bag` warns.
MOUNT_TOLERANCE = 0.03


def _yaw3(qx: float, qy: float, qz: float, qw: float) -> float:
    """The yaw of a unit quaternion (the rotation about z of its z-y-x angles); a rotation
    about z alone as :func:`_yaw` gives it, to the bit."""
    if qx == 0.0 and qy == 0.0:
        return _yaw(qz, qw)
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def _rotate(q: tuple[float, float, float, float], v: tuple[float, float, float]
            ) -> tuple[float, float, float]:
    """``v`` rotated by the unit quaternion ``q = (x, y, z, w)``."""
    x, y, z, w = q
    # v + 2w(u × v) + 2u × (u × v), u = (x, y, z)
    cx = y * v[2] - z * v[1]
    cy = z * v[0] - x * v[2]
    cz = x * v[1] - y * v[0]
    return (v[0] + 2.0 * (w * cx + y * cz - z * cy),
            v[1] + 2.0 * (w * cy + z * cx - x * cz),
            v[2] + 2.0 * (w * cz + x * cy - y * cx))


def _qmul(a: tuple[float, float, float, float], b: tuple[float, float, float, float]
          ) -> tuple[float, float, float, float]:
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz)


def _scan_frame(raw: bytes, deserialize: Callable[[bytes], Any]) -> str:
    """The frame_id of a scan message ('' where it does not decode)."""
    try:
        return str(deserialize(raw).header.frame_id).lstrip("/")
    except Exception:
        return ""


class _TfTree:
    """The transforms of a bag's ``/tf`` and ``/tf_static``, by child frame: a static one's
    value, and a moving one's samples — all of them where the edge may carry the odometry
    (its parent ``odom`` or its child the robot's ``base`` frame), else its first and whether
    it ever changed (a robot's joints publish at 50 Hz; an hour of them is not kept)."""

    def __init__(self, base: str = "base_link") -> None:
        self.base = base
        self.parent: dict[str, str] = {}
        self.static: dict[str, tuple[float, ...]] = {}
        self.samples: dict[str, list[tuple[float, tuple[float, ...]]]] = {}
        self.moves: dict[str, bool] = {}

    def add(self, parent: str, child: str, stamp: float, value: tuple[float, ...],
            static: bool) -> None:
        if self.parent.setdefault(child, parent) != parent:
            return  # a second parent: TF has one per frame, the first stands
        if static:
            self.static[child] = value
            return
        got = self.samples.get(child)
        if got is None:
            self.samples[child] = [(stamp, value)]
            self.moves[child] = False
        elif parent == "odom" or child == self.base:
            got.append((stamp, value))
        elif not self.moves[child] and value != got[0][1]:
            self.moves[child] = True

    def frames(self) -> str:
        return ", ".join(f"{p} → {c}" for c, p in sorted(self.parent.items(),
                                                         key=lambda e: (e[1], e[0])))

    def chain(self, top: str, frame: str) -> list[tuple[str, str]] | None:
        """The edges ``(parent, child)`` from ``top`` down to ``frame``, or None."""
        edges: list[tuple[str, str]] = []
        f = frame
        while f != top:
            p = self.parent.get(f)
            if p is None or len(edges) > 64:
                return None
            edges.append((p, f))
            f = p
        return edges[::-1]

    def _value(self, child: str) -> tuple[float, ...]:
        if child in self.static:
            return self.static[child]
        return self.samples[child][0][1]

    def _moving(self, child: str) -> bool:
        if child in self.static:
            return False
        got = self.samples[child]
        return self.moves.get(child, False) or any(v != got[0][1] for _t, v in got[1:])

    def planar_track(self, chain: list[tuple[str, str]]
                     ) -> tuple[list[float], list[tuple[float, float, float]]]:
        """The pose of the chain's last frame in its first, ``(x, y, yaw)``, at every sample
        of the chain's one moving edge (the others composed as they stand). ValueError if
        more than one edge moves, or one moves that was not kept."""
        moving = [c for _p, c in chain if self._moving(c)]
        if len(moving) > 1:
            raise ValueError(f"odom → {self.base} on /tf passes {len(moving)} moving "
                             f"transforms ({', '.join(moving)}); replay composes one")
        if moving and len(self.samples[moving[0]]) < 2:
            raise ValueError(f"the transform to {moving[0]} on /tf moves but is not on the "
                             f"odometry's ends; replay takes odom → … → {self.base} with the "
                             f"moving transform next to odom or to {self.base}")
        first = chain[0][1]
        track = (self.samples[moving[0]] if moving
                 else [(self.samples[first][0][0] if first in self.samples else 0.0, ())])
        out_t, out_v = [], []
        for t, moved in track:
            x = y = yaw = 0.0
            for k, (_p, c) in enumerate(chain):
                tx, ty, _tz, qx, qy, qz, qw = moved if moving and c == moving[0] \
                    else self._value(c)
                if k == 0:  # (one edge: its values as they are, as replay always took them)
                    x, y, yaw = tx, ty, _yaw3(qx, qy, qz, qw)
                    continue
                cy, sy = math.cos(yaw), math.sin(yaw)
                x, y = x + cy * tx - sy * ty, y + sy * tx + cy * ty
                yaw = wrap_angle(yaw + _yaw3(qx, qy, qz, qw))
            out_t.append(t)
            out_v.append((x, y, yaw))
        return out_t, out_v

    def position(self, chain: list[tuple[str, str]]) -> tuple[float, float, float]:
        """The origin of the chain's last frame in its first (3-D, each edge as it first
        stood)."""
        q = (0.0, 0.0, 0.0, 1.0)
        p = (0.0, 0.0, 0.0)
        for _parent, c in chain:
            tx, ty, tz, qx, qy, qz, qw = self._value(c)
            r = _rotate(q, (tx, ty, tz))
            p = (p[0] + r[0], p[1] + r[1], p[2] + r[2])
            q = _qmul(q, (qx, qy, qz, qw))
        return p


def _check_mount(rep: BagReport, tf: _TfTree, frame: str,
                 mount: tuple[float, float, float]) -> None:
    """Warn where the bag's ``/tf`` puts the scans' frame away from the configured mount."""
    chain = tf.chain(tf.base, frame)
    if not chain:
        return
    pos = tf.position(chain)
    rep.laser_in_base = pos
    if max(abs(a - b) for a, b in zip(pos, mount, strict=True)) > MOUNT_TOLERANCE:
        f = ", ".join(f"{v:.3f}" for v in pos)
        c = ", ".join(f"{v:.3f}" for v in mount)
        rep.warnings.append(
            f"/tf puts the scans' frame {frame!r} at ({f}) m in {tf.base}, the "
            f"configuration's sensor mount is ({c}) m: every point is off by the difference "
            "(a wrong mount_z makes the floor an obstacle); set sensor.mount_x/y/z")


#: A sweep motor turns slower than this (rad/s): a faster joint's positions are degrees.
MAX_MOTOR_RATE = 2.0 * math.pi


def _check_degrees(rep: BagReport, topic: str, joint: str, times: np.ndarray,
                   values: np.ndarray) -> None:
    """Warn, for this bag, where the motor joint turns faster than :data:`MAX_MOTOR_RATE`
    between samples less than a second apart: a sweep's positions in degrees."""
    dt = np.diff(times)
    ok = (dt > 1e-4) & (dt < 1.0)
    if not ok.any():
        return
    rate = float(np.max(np.abs(np.diff(values))[ok] / dt[ok]))
    if rate > MAX_MOTOR_RATE:
        span = float(np.max(np.abs(values)))
        rep.warnings.append(
            f"the joint {joint!r} on {topic} turns at up to {rate:.3g} a second and reaches "
            f"±{span:.6g}: as radians that is {rate / (2.0 * math.pi):.3g} turns a second; its "
            "positions look like degrees (radians are expected), and the map is wrong")


#: A step between two motor samples this close to a whole turn (radians) is the joint's
#: wrap, not a motion: a sweep motor turns far less between two samples.
WRAP_SLACK = 0.5


def _unwrap_turns(values: np.ndarray) -> np.ndarray:
    """Motor positions with the whole turns taken out of the steps that are a wrap (within
    :data:`WRAP_SLACK` of ±2π: a joint reported within [0, 2π) or (−π, π]); other steps, a
    degrees track's among them, as they are. The same array where nothing wraps."""
    d = np.diff(values)
    wrap = np.abs(np.abs(d) - 2.0 * math.pi) < WRAP_SLACK
    if not wrap.any():
        return values
    fix = np.concatenate([[0.0], np.cumsum(np.where(wrap, -2.0 * math.pi * np.sign(d), 0.0))])
    return values + fix


def _beam_step(ainc: float, t_inc: float, scan_time: float) -> float:
    """A scan's time from beam to beam: its ``time_increment``, or where a driver left that 0
    a spinning mirror's, which turns 2π in ``scan_time`` (0 where that is 0 too)."""
    t_inc = float(t_inc)
    scan_time = float(scan_time)
    if t_inc == 0.0 and scan_time > 0.0 and math.isfinite(scan_time):
        return scan_time * abs(float(ainc)) / (2.0 * math.pi)
    return t_inc


def _last_beam(rec: Sequence[Any]) -> float:
    """A decoded scan's last beam's time: its stamp (the first beam's) and its beams' span
    (:func:`_beam_step`)."""
    stamp, ranges, _amin, ainc, t_inc, scan_time = rec[:6]
    return float(stamp) + max(len(ranges) - 1, 0) * _beam_step(ainc, t_inc, scan_time)


#: Seconds: a motor sample received this much before its stamp, or this much later after its
#: stamp than the scans after their last beam, makes :func:`read_bag` say the motor's clock
#: is off the laser's (a scan received later than the motor's samples is its transport).
CLOCK_TOLERANCE = 0.03


def _check_clocks(rep: BagReport, topic: str, stamps: list[float], received: list[float],
                  scan_stamps: list[float], scan_ends: list[float],
                  scan_received: list[float]) -> None:
    """Warn where a recorder's receive times show the stamps wrong: scans received sooner
    after their stamp than their beams take (stamped at the last beam, not the first), or the
    motor samples received before their stamps or later after them than the scans after
    their last beam (the motor's clock off the laser's, :data:`CLOCK_TOLERANCE`). Nothing to
    say where the receive times are the stamps (a synthetic bag's)."""
    ss, se, sr = (np.asarray(v, dtype=np.float64) for v in (scan_stamps, scan_ends,
                                                             scan_received))
    if not ss.size or float(np.median(np.abs(sr - ss))) < 1e-6:
        return
    span = float(np.median(se - ss))
    early = float(np.median(sr - ss))
    if span > 0.0 and 0.0 <= early < 0.5 * span:
        rep.warnings.append(
            f"the scans arrive {1e3 * early:.1f} ms after their stamps, sooner than their "
            f"beams take ({1e3 * span:.1f} ms): they look stamped at their last beam, not the "
            "first (ROS's rule); every beam's motor angle and pose are then taken late")
        return
    js, jr = np.asarray(stamps, dtype=np.float64), np.asarray(received, dtype=np.float64)
    if not js.size or float(np.median(np.abs(jr - js))) < 1e-6:
        return
    # A scan reaches the bag some time after its last beam (the rest of the mirror's turn,
    # the serial line: 5 to 200 ms), a motor sample within milliseconds of its stamp. So a
    # motor sample received *sooner* after its stamp than a scan after its last beam says
    # nothing; one received before its stamp (the motor's clock ahead), or later than the
    # scans (behind), does.
    jd = float(np.median(jr - js))
    gap = jd - float(np.median(sr - se))
    if jd < -CLOCK_TOLERANCE:
        rep.warnings.append(
            f"the {topic} messages reach the bag {1e3 * -jd:.0f} ms before their stamps: "
            f"the motor's clock looks off the laser's by about {-jd:+.3f} s, and the motor "
            "angles are taken at the wrong time")
    elif gap > CLOCK_TOLERANCE:
        rep.warnings.append(
            f"the {topic} messages reach the bag {1e3 * gap:.0f} ms later after their stamps "
            "than the scans after their last beam: the motor's clock looks off the laser's "
            f"by about {-gap:+.3f} s, and the motor angles are taken at the wrong time")


def _joint_clock(rep: BagReport, topic: str, stamps: list[float], received: list[float],
                 scan_stamps: list[float], scan_ends: list[float],
                 scan_received: list[float]) -> list[float]:
    """The motor samples' times: their header stamps, or where those are 0 or on another clock
    than the scans' (no sample within a second of the scans' span) the bag's receive times,
    less the scans' median delay from their last beam (``scan_ends``) to their receipt — a
    motor sample, like a scan's last beam, is sent when it is measured (with a warning)."""
    if not stamps or not scan_stamps:
        return stamps
    lo, hi = min(scan_stamps), max(scan_stamps)
    zero = all(t == 0.0 for t in stamps)
    if not zero and max(stamps) >= lo - 1.0 and min(stamps) <= hi + 1.0:
        return stamps
    # (no less than 0: a recorder receives a scan after its last beam; a bag whose receive
    # times are the stamps themselves, a synthetic one's, gives less)
    delay = max(float(np.median(np.asarray(scan_received) - np.asarray(scan_ends))), 0.0)
    why = ("are 0 (unstamped)" if zero else
           f"lie outside the scans' times ({min(stamps):.3f}–{max(stamps):.3f} s against "
           f"{lo:.3f}–{hi:.3f} s)")
    rep.warnings.append(
        f"the {topic} messages' header stamps {why}: the motor angles are timed by when the "
        f"bag received them, less the scans' median delay ({delay:.3f} s); the motor "
        "driver's jitter is in the map")
    return [t - delay for t in received]


def read_bag(path: str | os.PathLike[str], *, scan_topic: str = "/scan",
             joint_topic: str = "/joint_states", joint_name: str = MOTOR_JOINT,
             odom_topic: str = "/odom", standing: bool = False,
             report: BagReport | None = None, map_poses: bool = False,
             mount: tuple[float, float, float] | None = None, base_frame: str = "base_link"
             ) -> Iterator[tuple[Any, ...]]:
    """The frames of a ROS 1 or ROS 2 bag, ready for :meth:`baywindow.Mapper.process`:
    ``(scan, (motor_first, motor_last), odom_first, odom_last)``, the motor angle and the
    odometry interpolated at the first and the last beam
    (:func:`baywindow.motion.value_on_track`, :func:`baywindow.motion.pose_on_track`: a sample
    within 1 µs is taken as it is, the ends are held, the yaw goes along the shorter arc).
    ``report`` collects what was found.

    The motor angle is the position of the joint ``joint_name`` in the ``JointState``
    messages on ``joint_topic`` that list it (other messages, a wheel publisher's, are skipped).
    The odometry comes from ``odom_topic``, or, where that holds no messages, from the chain of
    transforms ``odom → … → base_link`` on ``/tf`` and ``/tf_static`` (``odom → base_footprint
    → base_link``, one of them moving); with ``standing`` a bag without odometry is mapped as a
    robot standing still. Messages a real stack records that would map silently wrong are
    mended where the bag holds what it takes, each with a line in ``report.warnings``: motor
    angles whose ``JointState`` stamps are 0 or on another clock than the scans' are timed by
    when the bag received them (less the scans' median delay from their last beam); a scan
    with ``time_increment`` 0 has its beams timed as a spinning mirror's, ``scan_time ·
    angle_increment / 2π``; a joint reported within [0, 2π) or (−π, π] is unwrapped
    (:func:`_unwrap_turns`), and one that turns faster than :data:`MAX_MOTOR_RATE` is a
    warning (degrees). With
    ``mount`` (the configuration's sensor position in ``base_link``, metres) a laser frame that
    ``/tf`` puts more than :data:`MOUNT_TOLERANCE` away from it is a warning too.
    ``base_frame`` names the robot's frame in the bag's ``/tf`` (the Mapper's base_link:
    ``base_footprint`` on a robot whose tree has no ``base_link``). With
    ``map_poses`` every frame has a fifth item, the robot's pose in ``map`` at the last beam
    for :meth:`~baywindow.Mapper.process`'s ``map_pose``: the latest ``map → odom`` on ``/tf``
    at or before it composed with the odometry (a localiser's correction holds until the
    next), or None before the first one or in a bag without any.

    Raises
    ------
    BagError
        The bag cannot be opened (missing, truncated, not a bag), holds no scans, a topic has
        the wrong type, no message on ``joint_topic`` has the joint ``joint_name`` (the message
        lists the joints it has), or there is no odometry and ``standing`` is not given.
        Raised before the first frame is yielded.
    """
    _rosbags()
    from rosbags.highlevel import AnyReader

    path = Path(path)
    rep = report if report is not None else BagReport(str(path))
    rep.path = str(path)
    try:
        reader = AnyReader([path])
        reader.open()
    except Exception as exc:  # rosbags raises its own error types for every bad file
        raise BagError(f"{path}: cannot open the bag: {exc}") from None
    # the decoding makes a few small objects per message and no cycles: the cyclic garbage
    # collector, run again and again over the growing lists, cost a sixth of it
    collecting = gc.isenabled()
    gc.disable()
    try:
        conns = {c.topic: c for c in reader.connections}
        expected = {scan_topic: "sensor_msgs/msg/LaserScan",
                    joint_topic: "sensor_msgs/msg/JointState",
                    odom_topic: "nav_msgs/msg/Odometry", "/tf": "tf2_msgs/msg/TFMessage",
                    "/tf_static": "tf2_msgs/msg/TFMessage"}
        for topic, msgtype in expected.items():
            if topic in conns and conns[topic].msgtype != msgtype:
                raise BagError(f"{path}: topic {topic} is {conns[topic].msgtype}, expected "
                               f"{msgtype}")
        if scan_topic not in conns:
            raise BagError(f"{path}: no scans: topic {scan_topic} is not in the bag "
                           f"(topics: {', '.join(sorted(conns)) or 'none'})")
        if joint_topic not in conns:
            raise BagError(f"{path}: no motor angles: topic {joint_topic} is not in the bag "
                           f"(topics: {', '.join(sorted(conns)) or 'none'}); give "
                           "--joint-topic")
        joints_t, joints_v, odom_t, odom_v, scans = [], [], [], [], []
        joints_r: list[float] = []  # the JointStates' receive times
        scans_r: list[float] = []  # and the scans'
        frame_id: str | None = None
        tf = _TfTree(base_frame)
        corr_t: list[float] = []
        corr_v: list[Pose2D] = []
        joints_seen: dict[str, None] = {}
        want = [conns[t] for t in (scan_topic, joint_topic, odom_topic, "/tf", "/tf_static")
                if t in conns]
        ros1 = not reader.is2
        # (a topic named twice is read as the first of scan, joints, odom, /tf)
        kinds = {"/tf_static": "tf_static", "/tf": "tf", odom_topic: "odom",
                 joint_topic: "joints", scan_topic: "scan"}
        # per topic: its kind, its fast decoder and rosbags' deserializer (made once, not per
        # message: the per-message Python work is what a long replay's decoding costs)
        # a decoder of the bytes alone, per kind
        fast_of = ({k: functools.partial(f, ros1=True) for k, f in _FAST.items()} if ros1
                   else _FAST_CDR)
        how = {c.topic: (kinds[c.topic], fast_of[_DECODER[kinds[c.topic]]],
                         functools.partial(reader.deserialize, typ=c.msgtype)) for c in want}
        last_names: list[str] | None = None
        k_joint = -1
        direct = _mcap_messages(path, {c.topic for c in want}) if reader.is2 else None
        # not one plain MCAP file: rosbags reads the messages
        source: Iterable[tuple[str, int, bytes]] = (
            direct if direct is not None
            else ((c.topic, ns, raw) for c, ns, raw in reader.messages(connections=want)))
        for topic, recv_ns, raw in source:
            kind, fast, deserialize = how[topic]
            try:
                try:
                    msg = fast(raw)
                except (_Mismatch, struct.error, ValueError, UnicodeDecodeError):
                    msg = decode_message(raw, _DECODER[kind], ros1, deserialize)
            except Exception as exc:
                raise BagError(f"{path}: a {topic} message does not decode: {exc}") from None
            if kind == "scan":
                scans.append(msg)
                scans_r.append(recv_ns * 1e-9)
                if frame_id is None:
                    frame_id = _scan_frame(raw, deserialize)
            elif kind == "joints":
                stamp, names, position = msg
                if names != last_names:  # most publishers name the same joints every time
                    joints_seen.update(dict.fromkeys(names))
                    k_joint = names.index(joint_name) if joint_name in names else -1
                    last_names = names
                if k_joint >= 0 and len(position) > k_joint:
                    joints_t.append(stamp)
                    joints_r.append(recv_ns * 1e-9)
                    joints_v.append(float(position[k_joint]))
            elif kind == "odom":
                stamp, px, py, qz, qw = msg
                odom_t.append(stamp)
                odom_v.append((px, py, _yaw(qz, qw)))
            else:
                for parent, child, stamp, tx, ty, tz, qx, qy, qz, qw in msg:
                    parent = parent.lstrip("/")
                    child = child.lstrip("/")
                    if kind == "tf" and parent == "map" and child == "odom":
                        corr_t.append(stamp)
                        corr_v.append(Pose2D(float(tx), float(ty),
                                             wrap_angle(_yaw3(qx, qy, qz, qw))))
                    else:
                        tf.add(parent, child, stamp, (tx, ty, tz, qx, qy, qz, qw),
                               kind == "tf_static")
    finally:
        if collecting:
            gc.enable()
        reader.close()
    if not scans:
        raise BagError(f"{path}: the bag holds no scans on {scan_topic}")
    if not joints_t:
        have = ", ".join(joints_seen) or "none"
        raise BagError(f"{path}: no joint {joint_name!r} on {joint_topic} (joints in the bag: "
                       f"{have}); give the sweep motor's joint with --joint-name")
    if odom_t:
        rep.odometry_from = odom_topic
    else:
        chain = tf.chain("odom", base_frame)
        if chain is not None:
            try:
                odom_t, odom_v = tf.planar_track(chain)
            except ValueError as exc:
                raise BagError(f"{path}: {exc}; give --odom-topic") from None
            rep.odometry_from = "/tf (" + " → ".join(["odom", *(c for _p, c in chain)]) + ")"
    if not odom_t:
        if standing:
            rep.odometry_from = "nowhere: the robot is taken as standing still (--standing)"
        else:
            held = "holds no messages" if odom_topic in conns else "is not in the bag"
            raise BagError(f"{path}: no odometry: {odom_topic} {held}, and /tf has no chain "
                           f"odom → … → {base_frame} (frames on /tf: {tf.frames() or 'none'}; "
                           f"topics: {', '.join(sorted(conns))}); give --odom-topic, or "
                           "--standing if the robot stood still (--base-frame: a robot frame "
                           "other than base_link)")
    if mount is not None and frame_id:
        _check_mount(rep, tf, frame_id, mount)
    scan_stamps = [rec[0] for rec in scans]
    scan_ends = [_last_beam(rec) for rec in scans]
    n_warned = len(rep.warnings)
    joints_t = _joint_clock(rep, joint_topic, joints_t, joints_r, scan_stamps, scan_ends,
                            scans_r)
    if len(rep.warnings) == n_warned:  # the stamps stand: do the receive times agree?
        _check_clocks(rep, joint_topic, joints_t, joints_r, scan_stamps, scan_ends, scans_r)
    jt, jv = _sorted(joints_t, joints_v)
    if jv.size > 1:
        # a joint reported within [0, 2π) or (−π, π] jumps by a turn at the wrap: unwrapped,
        # the motor angle is interpolated across it the short way (positions as they are
        # where no step passes π)
        jv = _unwrap_turns(jv)
        _check_degrees(rep, joint_topic, joint_name, jt, jv)
    ot, ov = _sorted(odom_t, odom_v)
    order = sorted(range(len(corr_t)), key=lambda k: corr_t[k])
    corr_t = [corr_t[k] for k in order]
    corr_v = [corr_v[k] for k in order]
    rep.corrections = len(corr_t)
    kept = []  # the scans in order, with the first and last beam's times and time increment
    last = None
    derived = untimed = 0
    for rec in scans:
        stamp, ranges, _amin, ainc, t_inc, scan_time = rec[:6]
        if last is not None and stamp < last:
            rep.backwards += 1
            continue
        scan_time = float(scan_time)
        given = float(t_inc)
        t_inc = _beam_step(ainc, given, scan_time)
        if given == 0.0 and len(ranges) > 1:  # a driver that leaves it 0
            if t_inc > 0.0:
                derived += 1
            else:
                untimed += 1
        if last is not None and scan_time > 0 and stamp - last > 2.5 * scan_time:
            rep.gaps.append((last, stamp - last))
        last = stamp
        kept.append((rec, stamp, _t(stamp + (len(ranges) - 1) * t_inc), t_inc))
    if derived:
        rep.warnings.append(
            f"time_increment is 0 in {derived} scans: their beams are timed as a spinning "
            "mirror's, scan_time · angle_increment / 2π")
    if untimed:
        rep.warnings.append(
            f"time_increment and scan_time are 0 in {untimed} scans: each of them is mapped as "
            "taken at one instant, with one motor angle (a sweeping sensor's scan is smeared); "
            "fill time_increment in the driver")
    t0s = np.array([k[1] for k in kept], dtype=np.float64)
    t1s = np.array([k[2] for k in kept], dtype=np.float64)
    times = np.concatenate([t0s, t1s])
    # the motor angle and the pose at every scan's first and last beam, as value_on_track and
    # pose_on_track find them (the bracket search for all at once)
    if len(jt):
        ja, jb = _brackets(times, jt)
        motors = [float(jv[a]) if b < 0 else value_on_track(float(t), jt, jv)
                  for t, a, b in zip(times.tolist(), ja.tolist(), jb.tolist(), strict=True)]
    else:
        motors = [0.0] * times.size
    n_scans = len(kept)
    for n in range(n_scans):
        # each scan's two angles taken within a turn of (−π, π], together: an unwrapped
        # continuous joint turns on past 2π, which is no degrees (trigonometry takes both)
        k = round(motors[n] / (2.0 * math.pi))
        if k:
            motors[n] -= 2.0 * math.pi * k
            motors[n_scans + n] -= 2.0 * math.pi * k
    track_t = [float(t) for t in ot]
    if len(ot):
        oa, ob = _brackets(times, ot)
        rows = ov.tolist()
        # the track's poses made once each (their yaws from _yaw, within ±π: no degrees
        # warning to give, only the finiteness check)
        track = [_derived(x, y, yaw) for x, y, yaw in rows]
        poses = [track[a] if b < 0 else interpolate_pose(
                     float(t), track_t[a], track[a], track_t[b], track[b])
                 for t, a, b in zip(times.tolist(), oa.tolist(), ob.tolist(), strict=True)]
    else:
        poses = [Pose2D()] * times.size
    m = len(kept)
    for n, (rec, stamp, t1, t_inc) in enumerate(kept):
        _stamp, ranges, angle_min, angle_inc, _t_inc, scan_time, range_min, range_max = rec
        scan = LaserScan(ranges=np.asarray(ranges, dtype=np.float64), angle_min=float(angle_min),
                         angle_increment=float(angle_inc), time_increment=t_inc,
                         range_min=float(range_min), range_max=float(range_max), stamp=stamp,
                         scan_time=float(scan_time))
        motor = (motors[n], motors[m + n])
        p0, p1 = poses[n], poses[m + n]
        rep.scans += 1
        if not map_poses:
            yield scan, motor, p0, p1
            continue
        k = bisect.bisect_right(corr_t, t1 + 1e-9) - 1  # the latest correction at or before
        yield scan, motor, p0, p1, corr_v[k].compose(p1) if k >= 0 else None


_MCAP_MAGIC = b"\x89MCAP0\r\n"
_Q = struct.Struct("<Q")
_BQ = struct.Struct("<BQ")
_HH = struct.Struct("<HH")
_HIQ = struct.Struct("<HIQ")
_CHUNK_HEAD = struct.Struct("<QQQI")


def _mcap_messages(path: Path, topics: set[str]) -> list[tuple[str, int, bytes]] | None:
    """The messages on ``topics`` of a ROS 2 bag stored as one MCAP file with uncompressed
    chunks (rosbags' writers' default), read straight from the file's bytes: ``(topic,
    log time in ns, raw)`` in the order rosbags' reader yields them (by log time; a tie in
    the order of the file). rosbags' reader costs about 40 µs a URG scan's messages in
    Python objects per message; this, a few. None for anything else (a ROS 1 bag or
    sqlite3, compressed or unchunked MCAP, a topic on two channels, a chunk whose CRC does
    not match, a record that does not parse): rosbags then reads the bag as before, and
    reports what is wrong."""
    import mmap
    import zlib

    files = (sorted(path.glob("*.mcap")) if path.is_dir()
             else [path] if path.suffix == ".mcap" else [])
    if len(files) != 1:
        return None
    meta = path / "metadata.yaml"
    if path.is_dir() and meta.is_file() and "compression_mode: message" in meta.read_text(
            encoding="utf-8", errors="replace").lower():
        return None  # rosbag2 compressed every message: rosbags decompresses them
    try:
        with open(files[0], "rb") as fh, mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as mm:
            return _mcap_parse(mm, topics, zlib.crc32)
    except (OSError, ValueError, struct.error, UnicodeDecodeError, _Mismatch):
        return None


def _mcap_parse(mm: Any, topics: set[str], crc32: Callable[[Any], int]
                ) -> list[tuple[str, int, bytes]] | None:
    """:func:`_mcap_messages` on the mapped file."""
    size = len(mm)
    if mm[:8] != _MCAP_MAGIC:
        return None
    channels: dict[int, str] = {}
    msgs: list[tuple[int, str, bytes]] = []  # (log time, topic, raw), file order
    chunks = 0

    def channel(pos: int) -> None:
        cid, _schema = _HH.unpack_from(mm, pos)
        (n,) = _U32.unpack_from(mm, pos + 4)
        topic = mm[pos + 8:pos + 8 + n].decode("utf-8")
        if channels.get(cid, topic) != topic:
            raise _Mismatch
        channels[cid] = topic

    def records(pos: int, end: int, chunked: bool) -> None:
        while pos < end:
            op, length = _BQ.unpack_from(mm, pos)
            body = pos + 9
            pos = body + length
            if pos > end:
                raise _Mismatch
            if op == 0x05:  # message: channel, sequence, log time, publish time, data
                cid, _seq, log_time = _HIQ.unpack_from(mm, body)
                topic = channels.get(cid)
                if topic is None:
                    raise _Mismatch  # a message before its channel
                if topic in topics:
                    msgs.append((log_time, topic, mm[body + 22:pos]))
            elif op == 0x04:
                channel(body)
            elif op == 0x06 and not chunked:
                chunk(body, pos)
            elif op == 0x0F:  # data end
                return

    def chunk(body: int, end: int) -> None:
        nonlocal chunks
        _t0, _t1, usize, crc = _CHUNK_HEAD.unpack_from(mm, body)
        (n,) = _U32.unpack_from(mm, body + 28)
        if n:  # compressed
            raise _Mismatch
        start = body + 32 + n
        (rlen,) = _Q.unpack_from(mm, start)
        start += 8
        if rlen != usize or start + rlen != end:
            raise _Mismatch
        if crc and crc32(mm[start:start + rlen]) != crc:
            raise _Mismatch  # rosbags names the corruption
        chunks += 1
        records(start, start + rlen, True)

    records(8, size, False)
    if not chunks:
        return None  # unchunked: rosbags checks the order
    if any(list(channels.values()).count(t) > 1 for t in topics):
        return None
    msgs.sort(key=lambda m: m[0])  # stable: ties keep the file's order, as rosbags'
    return [(t, lt, raw) for lt, t, raw in msgs]


def _brackets(t: np.ndarray, times: np.ndarray, exact_within: float = 1e-6
              ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`baywindow.motion.planar._bracket` for every time of ``t`` at once: ``(a, b)``,
    ``b`` −1 where the sample ``a`` is taken as it is."""
    n = times.size
    i = np.searchsorted(times, t, side="left")
    a = i - 1
    b = i.copy()
    lo = np.clip(i - 1, 0, n - 1)
    hi = np.clip(i, 0, n - 1)
    exact_lo = (i - 1 >= 0) & (np.abs(times[lo] - t) < exact_within)
    exact_hi = ~exact_lo & (i < n) & (np.abs(times[hi] - t) < exact_within)
    a = np.where(exact_lo, i - 1, np.where(exact_hi, i, a))
    b = np.where(exact_lo | exact_hi, -1, b)
    first = ~(exact_lo | exact_hi) & (i == 0)
    after = ~(exact_lo | exact_hi) & (i >= n)
    a = np.where(first, 0, np.where(after, n - 1, a))
    b = np.where(first | after, -1, b)
    return a, b


def _sorted(ts, vs):
    if not ts:
        return np.zeros(0), np.zeros((0, 3))
    order = np.argsort(np.asarray(ts), kind="stable")
    return np.asarray(ts)[order], np.asarray(vs)[order]
