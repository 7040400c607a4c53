"""An outsider's round on ``baywindow batch``: a fleet engineer's own recordings.

The recordings are written here with rosbags' writers directly (not baywindow's ``write_bag``),
from a scene ray-cast by hand in numpy: a rectangular room (walls, floor, ceiling) with a box
in it, swept by a URG-04LX tipped on its side on a motor joint, as docs/batch.md,
docs/getting-started.md and docs/files.md describe a robot (scans on ``/scan`` stamped at the
first beam, the motor as joint ``sweep_motor`` of ``/joint_states`` among the wheels, odometry
on ``/odom`` or as ``odom → base_footprint → base_link`` on ``/tf``, a SLAM system's or AMCL's
``map → odom`` on ``/tf`` with corrections). Tests follow what the docs promise.
"""

from __future__ import annotations

import math
import os
import shutil
import struct
import subprocess
import sys
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

dd = pytest.importorskip("dask.distributed")
pytest.importorskip("rosbags")

from rosbags.rosbag1 import Writer as Writer1  # noqa: E402
from rosbags.rosbag2 import StoragePlugin  # noqa: E402
from rosbags.rosbag2 import Writer as Writer2  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from baywindow import Config, GlobalElevationMap, Pose2D  # noqa: E402
from baywindow.batch import (  # noqa: E402
    ManifestError,
    Recording,
    load_manifest,
    map_recording,
    map_recordings,
    merge_results,
)

# ----------------------------------------------------------------------------------------------
# The robot and the scene
# ----------------------------------------------------------------------------------------------

T0 = 1_767_225_600.0  # 2026-01-01 00:00 UTC, seconds
CONFIG_YAML = """\
local_map:
  map_resolution: 0.1
  map_distance: 4.0
  map_elevation: 1.0
  width: 3.0
  length: 3.0
global_map:
  map_resolution: 0.1
  base_height: 0.10
  obstacle_threshold: 0.1
  ceiling_threshold: 1.0
  drop_threshold: 0.1
  clearing: rays
  integrate_every: 0.0
  obstacle_memory: 1.0
motor:
  mode: V_WINDOW
  turn_time: 6.67
sensor:
  mount_x: 0.0
  mount_y: 0.0
  mount_z: 0.35
  mounting: vertical
"""
BASE_HEIGHT = 0.10  # base_link above the floor, m
MOUNT_Z = 0.35  # laser above base_link, m
# URG-04LX: 1024 steps a turn, steps 44..725 measured, 10 scans a second
N_BEAMS = 682
ANG_INC = 2 * math.pi / 1024
ANG_MIN = -(384 - 44) * ANG_INC
SCAN_TIME = 0.1
TIME_INC = SCAN_TIME / 1024
RANGE_MIN, RANGE_MAX = 0.02, 5.6
SWEEP = math.radians(66.0)  # the motor sweeps ±66° (V_WINDOW)
SWEEP_RATE = 2 * math.pi / 6.67  # rad/s


@dataclass
class Room:
    """An axis-aligned room in ``map`` (metres), floor at z = 0, with one box on the floor."""

    x0: float  # room origin in map
    y0: float
    xmin: float = -2.03
    xmax: float = 3.37  # the front wall
    ymin: float = -2.59
    ymax: float = 2.41
    ceil: float = 2.4
    box: tuple = (1.60, 2.00, -1.30, -0.90, 0.0, 0.50)  # x0 x1 y0 y1 z0 z1, room frame

    def cast(self, o: np.ndarray, d: np.ndarray) -> np.ndarray:
        """Ranges along unit rays d (N, 3) from points o (N, 3) in map."""
        lo = np.array([self.x0 + self.xmin, self.y0 + self.ymin, 0.0])
        hi = np.array([self.x0 + self.xmax, self.y0 + self.ymax, self.ceil])
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / d
            t_hi = (hi - o) * inv
            t_lo = (lo - o) * inv
            t_exit = np.where(d > 0, t_hi, np.where(d < 0, t_lo, np.inf)).min(axis=1)
            b = self.box
            blo = np.array([self.x0 + b[0], self.y0 + b[2], b[4]])
            bhi = np.array([self.x0 + b[1], self.y0 + b[3], b[5]])
            t1 = (blo - o) * inv
            t2 = (bhi - o) * inv
            tmin = np.nan_to_num(np.minimum(t1, t2), nan=-np.inf).max(axis=1)
            tmax = np.nan_to_num(np.maximum(t1, t2), nan=np.inf).min(axis=1)
        hit_box = (tmax >= tmin) & (tmin > 0)
        return np.where(hit_box, np.minimum(tmin, t_exit), t_exit)


def compose(a, b):
    """a ∘ b for 2D poses (x, y, yaw) given as arrays (..., 3)."""
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    return np.stack(
        [
            a[..., 0] + c * b[..., 0] - s * b[..., 1],
            a[..., 1] + s * b[..., 0] + c * b[..., 1],
            a[..., 2] + b[..., 2],
        ],
        axis=-1,
    )


def inverse(a):
    a = np.asarray(a, float)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    return np.stack(
        [-(c * a[..., 0] + s * a[..., 1]), s * a[..., 0] - c * a[..., 1], -a[..., 2]], axis=-1
    )


def motor_angle(t):
    """A triangle sweep between ±SWEEP at SWEEP_RATE, t in seconds since the motor started."""
    period = 4 * SWEEP / SWEEP_RATE
    ph = np.mod(np.asarray(t) + SWEEP / SWEEP_RATE, period) / period  # 0..1
    return np.where(ph < 0.5, -SWEEP + 4 * SWEEP * ph, 3 * SWEEP - 4 * SWEEP * ph)


@dataclass
class Drive:
    """A robot's drive: true map poses, and what its odometry and its SLAM system say."""

    room: Room
    start: float  # absolute time of the first scan, s
    duration: float
    pose0: tuple  # true map pose at start, relative to the room origin
    v: float = 0.10
    odom0: tuple = (2.0, -1.0, 0.7)  # the odometry's reading at the first scan
    odom_scale: float = 1.0  # wheel odometry errors (1.0, 0.0: perfect)
    odom_bias: float = 0.0  # rad/s
    slip: tuple | None = None  # (time since start, metres of phantom forward motion)
    slam_period: float = 0.5  # SLAM updates map → odom every this, s
    seed: int = 0
    dt: float = 0.002
    grid_t: np.ndarray = field(init=False)
    truth: np.ndarray = field(init=False)
    odom: np.ndarray = field(init=False)

    def __post_init__(self):
        n = int(round((self.duration + 1.0) / self.dt)) + 1
        self.grid_t = self.start - 0.5 + self.dt * np.arange(n)
        ts = self.grid_t - self.start
        w = 0.15 * np.sin(0.4 * ts)
        p0 = np.array([self.room.x0 + self.pose0[0], self.room.y0 + self.pose0[1], self.pose0[2]])
        yaw = p0[2] + np.concatenate([[0], np.cumsum(w[:-1] * self.dt)])
        yaw -= np.interp(0.0, ts, yaw) - p0[2]
        x = np.concatenate([[0], np.cumsum(self.v * np.cos(yaw[:-1]) * self.dt)])
        y = np.concatenate([[0], np.cumsum(self.v * np.sin(yaw[:-1]) * self.dt)])
        x += p0[0] - np.interp(0.0, ts, x)
        y += p0[1] - np.interp(0.0, ts, y)
        self.truth = np.stack([x, y, yaw], axis=1)
        # the wheel odometry: integrated with a scale error, a yaw bias and a slip
        w_o = w * self.odom_scale + self.odom_bias
        v_o = np.full_like(ts, self.v * self.odom_scale)
        if self.slip is not None:
            t_s, d_s = self.slip
            v_o = v_o + np.where((ts >= t_s) & (ts < t_s + 0.2), d_s / 0.2, 0.0)
        yo = np.concatenate([[0], np.cumsum(w_o[:-1] * self.dt)])
        xo = np.concatenate([[0], np.cumsum(v_o[:-1] * np.cos(yo[:-1]) * self.dt)])
        yy = np.concatenate([[0], np.cumsum(v_o[:-1] * np.sin(yo[:-1]) * self.dt)])
        q = np.stack([xo, yy, yo], axis=1)
        q0 = np.array([np.interp(0.0, ts, q[:, k]) for k in range(3)])
        # odom pose = odom0 ∘ (q0⁻¹ ∘ q): reads odom0 at the first scan
        self.odom = compose(np.asarray(self.odom0, float), compose(inverse(q0), q))

    def at(self, arr, t):
        t = np.asarray(t, float)
        return np.stack([np.interp(t, self.grid_t, arr[:, k]) for k in range(3)], axis=-1)

    def map_from_odom(self, t):
        """What the SLAM system says at t: exact at its last update, held until the next."""
        u = (
            self.start
            + np.floor((np.asarray(t) - self.start) / self.slam_period) * self.slam_period
        )
        return compose(self.at(self.truth, u), inverse(self.at(self.odom, u)))

    @property
    def initial_pose(self):
        return tuple(float(v) for v in self.at(self.truth, self.start))

    def scans(self):
        """(stamp of the first beam, ranges float32) for every scan."""
        rng = np.random.default_rng(self.seed)
        n = int(round(self.duration / SCAN_TIME))
        a = ANG_MIN + ANG_INC * np.arange(N_BEAMS)
        for k in range(n):
            t0 = self.start + k * SCAN_TIME
            tb = t0 + TIME_INC * np.arange(N_BEAMS)
            p = self.at(self.truth, tb)
            m = motor_angle(tb - self.start + 3.0)
            az = p[:, 2] + m
            d = np.stack([np.cos(a) * np.cos(az), np.cos(a) * np.sin(az), -np.sin(a)], axis=1)
            o = np.stack([p[:, 0], p[:, 1], np.full(N_BEAMS, BASE_HEIGHT + MOUNT_Z)], axis=1)
            r = self.room.cast(o, d) + rng.normal(0.0, 0.003, N_BEAMS)
            r = np.where((r > RANGE_MAX) | (r < RANGE_MIN), np.inf, r).astype(np.float32)
            yield t0, r

    def motor(self, t):
        return motor_angle(np.asarray(t) - self.start + 3.0)


# ----------------------------------------------------------------------------------------------
# Writing the bags with rosbags' writers
# ----------------------------------------------------------------------------------------------


def _quat_z(yaw):
    return 0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)


def _qmul(a, b):
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    )


class Msgs:
    """Message builders for one typestore (ROS 2 Humble or ROS 1 Noetic)."""

    def __init__(self, ros1: bool):
        self.ros1 = ros1
        self.ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
        if "tf2_msgs/msg/TFMessage" not in self.ts.types:  # Noetic's store lacks tf2_msgs
            from rosbags.typesys import get_types_from_msg

            self.ts.register(
                get_types_from_msg(
                    "geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"
                )
            )
        t = self.ts.types
        self.T = {
            k: t[v]
            for k, v in dict(
                Header="std_msgs/msg/Header",
                Time="builtin_interfaces/msg/Time",
                Scan="sensor_msgs/msg/LaserScan",
                Joint="sensor_msgs/msg/JointState",
                Odom="nav_msgs/msg/Odometry",
                TF="tf2_msgs/msg/TFMessage",
                TS="geometry_msgs/msg/TransformStamped",
                Tr="geometry_msgs/msg/Transform",
                V3="geometry_msgs/msg/Vector3",
                Q="geometry_msgs/msg/Quaternion",
                Pose="geometry_msgs/msg/Pose",
                P="geometry_msgs/msg/Point",
                PWC="geometry_msgs/msg/PoseWithCovariance",
                TWC="geometry_msgs/msg/TwistWithCovariance",
                Twist="geometry_msgs/msg/Twist",
            ).items()
        }
        self.seq = 0

    def ser(self, msg):
        if self.ros1:
            return self.ts.serialize_ros1(msg, msg.__msgtype__)
        return self.ts.serialize_cdr(msg, msg.__msgtype__)

    def header(self, stamp, frame):
        ns = int(round(stamp * 1e9))
        tm = self.T["Time"](sec=ns // 10**9, nanosec=ns % 10**9)
        self.seq += 1
        if self.ros1:
            return self.T["Header"](seq=self.seq, stamp=tm, frame_id=frame)
        return self.T["Header"](stamp=tm, frame_id=frame)

    def scan(self, stamp, ranges, frame="laser", time_inc=TIME_INC):
        return self.T["Scan"](
            header=self.header(stamp, frame),
            angle_min=ANG_MIN,
            angle_max=ANG_MIN + ANG_INC * (N_BEAMS - 1),
            angle_increment=ANG_INC,
            time_increment=time_inc,
            scan_time=SCAN_TIME,
            range_min=RANGE_MIN,
            range_max=RANGE_MAX,
            ranges=ranges,
            intensities=np.zeros(0, np.float32),
        )

    def joints(self, stamp, names, pos):
        n = len(names)
        return self.T["Joint"](
            header=self.header(stamp, ""),
            name=list(names),
            position=np.asarray(pos, float),
            velocity=np.zeros(n),
            effort=np.zeros(n),
        )

    def _tr(self, x, y, z, q):
        return self.T["Tr"](
            translation=self.T["V3"](x=x, y=y, z=z),
            rotation=self.T["Q"](x=q[0], y=q[1], z=q[2], w=q[3]),
        )

    def tfs(self, stamp, parent, child, x, y, z, q):
        return self.T["TS"](
            header=self.header(stamp, parent), child_frame_id=child, transform=self._tr(x, y, z, q)
        )

    def tf(self, items):
        return self.T["TF"](transforms=list(items))

    def odom(self, stamp, pose, child="base_link"):
        q = _quat_z(pose[2])
        p = self.T["Pose"](
            position=self.T["P"](x=pose[0], y=pose[1], z=0.0),
            orientation=self.T["Q"](x=q[0], y=q[1], z=q[2], w=q[3]),
        )
        z3 = self.T["V3"](x=0.0, y=0.0, z=0.0)
        return self.T["Odom"](
            header=self.header(stamp, "odom"),
            child_frame_id=child,
            pose=self.T["PWC"](pose=p, covariance=np.zeros(36)),
            twist=self.T["TWC"](
                twist=self.T["Twist"](linear=z3, angular=z3), covariance=np.zeros(36)
            ),
        )


TYPES = {
    "Scan": "sensor_msgs/msg/LaserScan",
    "Joint": "sensor_msgs/msg/JointState",
    "Odom": "nav_msgs/msg/Odometry",
    "TF": "tf2_msgs/msg/TFMessage",
}


def write_recording(
    path: Path,
    drive: Drive,
    *,
    fmt: str,
    odom: str = "topic",
    slam: str | None = None,
    scan_topic: str = "/scan",
    joint_name: str = "sweep_motor",
    with_joints: bool = True,
    with_scans: bool = True,
    time_inc: float = TIME_INC,
) -> Path:
    """Write ``drive`` as a robot records it.

    fmt: ``ros1`` (a .bag), ``sqlite3`` or ``mcap`` (a ROS 2 bag folder).
    odom: ``topic`` (nav_msgs/Odometry on /odom, 50 Hz) or ``tf``
    (odom → base_footprint on /tf at 50 Hz, base_footprint → base_link on /tf_static).
    slam: None, ``slam`` (map → odom on /tf at 20 Hz, stamped when computed, logged 0.15 s
    later) or ``amcl`` (future-dated by 0.1 s, as AMCL's transform_tolerance does).
    """
    m = Msgs(fmt == "ros1")
    msgs = []  # (log time s, topic, msg)
    if with_scans:
        for t0, r in drive.scans():
            # logged the rest of the mirror's turn after the last beam, plus 4 ms: as a URG's
            # scan reaches a recorder (it was 10 ms here while replay took 37.5 ms for a
            # motor clock off the laser's)
            msgs.append((t0 + 0.1 + 0.004, scan_topic, "Scan", m.scan(t0, r, time_inc=time_inc)))
    # joint states at 50 Hz: wheels first, then the motor, then a caster
    tj = drive.start - 0.3 + 0.02 * np.arange(int((drive.duration + 0.6) / 0.02))
    for t in tj:
        if not with_joints:
            break
        mot = float(drive.motor(t))
        names = ["wheel_left_joint", "wheel_right_joint", joint_name, "caster_joint"]
        msgs.append(
            (
                t + 0.0012,
                "/joint_states",
                "Joint",
                m.joints(t, names, [3.0 * (t - drive.start), 3.1 * (t - drive.start), mot, 0.0]),
            )
        )
        # the laser's frame through the joint, as robot_state_publisher sends it
        q = _qmul(_quat_z(mot), (math.sin(-math.pi / 4), 0.0, 0.0, math.cos(-math.pi / 4)))
        msgs.append((t + 0.0015, "/tf", "TF", m.tf([m.tfs(t, "laser_mount", "laser", 0, 0, 0, q)])))
    # odometry at 50 Hz
    to = drive.start - 0.4 + 0.02 * np.arange(int((drive.duration + 0.8) / 0.02))
    for t in to:
        pose = drive.at(drive.odom, t)
        if odom == "topic":
            msgs.append((t + 0.002, "/odom", "Odom", m.odom(t, pose)))
        else:
            msgs.append(
                (
                    t + 0.002,
                    "/tf",
                    "TF",
                    m.tf(
                        [
                            m.tfs(
                                t, "odom", "base_footprint", pose[0], pose[1], 0.0, _quat_z(pose[2])
                            )
                        ]
                    ),
                )
            )
    # static frames, latched once at the start
    statics = [
        m.tfs(
            drive.start - 0.5, "base_link", "laser_mount", 0.0, 0.0, MOUNT_Z, (0.0, 0.0, 0.0, 1.0)
        )
    ]
    if odom == "tf":
        statics.append(
            m.tfs(
                drive.start - 0.5,
                "base_footprint",
                "base_link",
                0.0,
                0.0,
                BASE_HEIGHT,
                (0.0, 0.0, 0.0, 1.0),
            )
        )
    msgs.append((drive.start - 0.5, "/tf_static", "TF", m.tf(statics)))
    if slam:
        ts_ = drive.start - 0.45 + 0.05 * np.arange(int((drive.duration + 0.9) / 0.05))
        for t in ts_:
            mo = drive.map_from_odom(t)
            if slam == "amcl":
                stamp, log = t + 0.1, t + 0.01
            else:
                stamp, log = t, t + 0.15
            msgs.append(
                (
                    log,
                    "/tf",
                    "TF",
                    m.tf([m.tfs(stamp, "map", "odom", mo[0], mo[1], 0.0, _quat_z(mo[2]))]),
                )
            )
    msgs.sort(key=lambda e: e[0])
    path.parent.mkdir(parents=True, exist_ok=True)
    topics = {}
    for _, topic, kind, _ in msgs:
        topics.setdefault(topic, kind)
    if fmt == "ros1":
        path = path.with_suffix(".bag")
        with Writer1(path) as w:
            conns = {
                tp: w.add_connection(
                    tp, TYPES[k], typestore=m.ts, latching=1 if tp == "/tf_static" else None
                )
                for tp, k in topics.items()
            }
            for log, tp, _, msg in msgs:
                w.write(conns[tp], int(round(log * 1e9)), m.ser(msg))
    else:
        plugin = StoragePlugin.MCAP if fmt == "mcap" else StoragePlugin.SQLITE3
        with Writer2(path, version=9, storage_plugin=plugin) as w:
            conns = {tp: w.add_connection(tp, TYPES[k], typestore=m.ts) for tp, k in topics.items()}
            for log, tp, _, msg in msgs:
                w.write(conns[tp], int(round(log * 1e9)), m.ser(msg))
    return path


# ----------------------------------------------------------------------------------------------
# The fleet
# ----------------------------------------------------------------------------------------------

BAYWINDOW = str(Path(sys.executable).with_name("baywindow"))
ROOMS = {"alpha": Room(0.0, 0.0), "bravo": Room(40.0, -15.0), "charlie": Room(-30.0, 25.0)}


def _drives():
    return {
        # ROS 2 MCAP, wheel odometry on /odom only: placed by its initial pose
        "alpha": Drive(ROOMS["alpha"], T0, 15.0, (-1.0, 0.3, 0.1), seed=1),
        # ROS 2 sqlite3, odometry as odom → base_footprint on /tf, a SLAM system's map → odom
        # updated every 0.5 s; the wheel odometry has scale and yaw-rate errors that it corrects
        # (no wheel slip: a slip of 0.15 m, below the re-anchor distance, is carried by the
        # local map and smears the walls by design, see the report)
        "bravo": Drive(
            ROOMS["bravo"],
            T0 + 4000.0,
            15.0,
            (-1.2, -0.2, -0.05),
            odom0=(5.0, 3.0, -2.0),
            odom_scale=1.02,
            odom_bias=0.004,
            seed=2,
        ),
        # ROS 1, /odom plus AMCL's map → odom on /tf (future-dated by 0.1 s)
        "charlie": Drive(
            ROOMS["charlie"],
            T0 + 9000.0,
            15.0,
            (-0.8, 0.5, 0.2),
            odom0=(-3.0, 7.0, 2.5),
            odom_scale=0.99,
            seed=3,
        ),
        # the same room as alpha, at the same time (another robot): overlaps alpha in time
        "delta": Drive(
            ROOMS["alpha"], T0 + 5.0, 15.0, (0.3, -1.5, 1.3), odom0=(0.0, 0.0, 0.0), seed=4
        ),
    }


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    root = tmp_path_factory.mktemp("fleet")
    drives = _drives()
    bags = {
        "alpha": write_recording(root / "robot1" / "alpha", drives["alpha"], fmt="mcap"),
        "bravo": write_recording(
            root / "robot2" / "bravo", drives["bravo"], fmt="sqlite3", odom="tf", slam="slam"
        ),
        "charlie": write_recording(
            root / "robot3" / "charlie", drives["charlie"], fmt="ros1", slam="amcl"
        ),
        "delta": write_recording(root / "robot4" / "delta", drives["delta"], fmt="mcap"),
    }
    (root / "office.yaml").write_text(CONFIG_YAML)
    config = Config.from_yaml(root / "office.yaml")
    return dict(root=root, drives=drives, bags=bags, config=config)


def _rec(fleet, name, **kw):
    d = fleet["drives"][name]
    if name in ("alpha", "delta") and "initial_pose" not in kw:
        kw["initial_pose"] = Pose2D(*d.initial_pose)
    return Recording(str(fleet["bags"][name]), **kw)


@pytest.fixture(scope="module")
def singles(fleet):
    """Each recording mapped on its own, in this process (what a worker runs)."""
    return {n: map_recording(_rec(fleet, n), fleet["config"]) for n in fleet["bags"]}


@pytest.fixture(scope="module")
def batch_2w(fleet):
    recs = [_rec(fleet, n) for n in ("alpha", "bravo", "charlie")]
    return map_recordings(recs, fleet["config"], workers=2)


def _state_eq(a, b) -> bool:
    return a.get_state() == b.get_state()


def _wall_ok(gmap, room, ys=None):
    """The front wall (room.x0 + 3.37) occupied on its cells, the floor 0.2 m before it free,
    nothing free 0.2 m behind it."""
    ys = np.arange(-0.8, 1.35, 0.1) if ys is None else ys
    x = room.x0 + room.xmax
    y = room.y0 + ys
    at = gmap.occupancy_at(np.c_[np.full_like(y, x), y])
    before = gmap.occupancy_at(np.c_[np.full_like(y, x - 0.2), y])
    behind = gmap.occupancy_at(np.c_[np.full_like(y, x + 0.2), y])
    return at.tolist(), before.tolist(), behind.tolist()


# ----------------------------------------------------------------------------------------------
# Placement and ground truth
# ----------------------------------------------------------------------------------------------


def test_singles_map_without_error(singles):
    for name, r in singles.items():
        assert r.error is None, (name, r.error)
        assert r.scans == 150, (name, r.scans)
        assert not [ln for ln in r.report if "clock" in ln], (name, r.report)
    assert "initial pose" in singles["alpha"].placed_by
    assert "/tf" in singles["bravo"].placed_by and "map" in singles["bravo"].placed_by
    assert "/tf" in singles["charlie"].placed_by


@pytest.mark.parametrize("name", ["alpha", "bravo", "charlie"])
def test_merged_map_has_each_front_wall_where_it_stands(batch_2w, name):
    assert all(r.error is None for r in batch_2w.results), [r.error for r in batch_2w.results]
    at, before, behind = _wall_ok(batch_2w.global_map, ROOMS[name])
    n = len(at)
    assert at.count(100) >= 0.8 * n and 0 not in at, at
    assert before.count(0) >= 0.8 * n and 100 not in before, before
    assert 0 not in behind and 100 not in behind, behind


@pytest.mark.parametrize("name", ["alpha", "bravo", "charlie"])
def test_path_starts_at_the_true_pose(batch_2w, fleet, name):
    res = {Path(r.recording.path).stem: r for r in batch_2w.results}[name]
    d = fleet["drives"][name]
    true_first = d.at(d.truth, d.start + TIME_INC * (N_BEAMS - 1))
    p0 = res.path[0]
    assert math.hypot(p0[0] - true_first[0], p0[1] - true_first[1]) < 0.05, (p0, true_first)
    assert abs(math.remainder(p0[2] - true_first[2], 2 * math.pi)) < math.radians(2), (
        p0,
        true_first,
    )
    last = res.path[-1]
    true_last = d.at(d.truth, d.start + d.duration - SCAN_TIME + TIME_INC * (N_BEAMS - 1))
    assert math.hypot(last[0] - true_last[0], last[1] - true_last[1]) < 0.05, (last, true_last)


def test_tf_overrides_a_wrong_initial_pose(fleet):
    """docs: a map → odom on /tf overrides the initial pose from its time on (AMCL's runs from
    before the first scan)."""
    r = map_recording(_rec(fleet, "charlie", initial_pose=Pose2D(0.0, 0.0, 0.0)), fleet["config"])
    assert r.error is None, r.error
    at, before, _ = _wall_ok(GlobalElevationMap.from_state(r.state), ROOMS["charlie"])
    assert at.count(100) >= 0.8 * len(at) and 0 not in at, at
    assert before.count(0) >= 0.8 * len(at) and 100 not in before, before


# ----------------------------------------------------------------------------------------------
# The merge promises
# ----------------------------------------------------------------------------------------------


def test_one_and_two_workers_any_order_bit_identical(fleet, batch_2w):
    recs = [_rec(fleet, n) for n in ("charlie", "alpha", "bravo")]
    one = map_recordings(recs, fleet["config"], workers=1)
    assert one.global_map is not None and batch_2w.global_map is not None
    assert _state_eq(one.global_map, batch_2w.global_map)
    # results are in the order given
    assert [Path(r.recording.path).stem for r in one.results] == ["charlie", "alpha", "bravo"]


def test_merge_results_equals_cluster(batch_2w, singles):
    m = merge_results([singles[n] for n in ("bravo", "charlie", "alpha")])
    assert _state_eq(m, batch_2w.global_map)


def test_disjoint_recordings_merge_to_each_own_map(batch_2w, singles):
    """Recordings far apart: the merged map is each recording's own map, cell for cell (what
    mapping them one after another gives where only one touched a cell)."""
    merged = batch_2w.global_map
    for name in ("alpha", "bravo", "charlie"):
        own = GlobalElevationMap.from_state(singles[name].state)
        box = own.extent
        for layer in ("floor_mm", "ceiling_mm", "stamp", "occupancy"):
            a = own.layer(layer, box)
            b = merged.layer(layer, box)
            assert np.array_equal(a, b), (name, layer, int((a != b).sum()))


def test_path_given_twice_is_the_same_map(fleet, singles):
    """Merging is idempotent (docs): a recording listed twice changes nothing."""
    m1 = merge_results([singles["alpha"], singles["bravo"]])
    m2 = merge_results([singles["alpha"], singles["bravo"], singles["alpha"]])
    assert _state_eq(m1, m2)


def _abs_ticks(stamp, end):
    end_tick = int(math.floor(end * 10.0 + 1e-6))
    return end_tick - ((end_tick - stamp.astype(np.int64)) % 65536)


def test_overlapping_in_time_newest_floor_wins(fleet, singles):
    """alpha and delta map one room at the same time; docs: for each cell the newest
    observation wins, whichever robot made it; merged the same in any order and worker count."""
    a, d = singles["alpha"], singles["delta"]
    ga, gd = GlobalElevationMap.from_state(a.state), GlobalElevationMap.from_state(d.state)
    m = merge_results([a, d])
    assert _state_eq(m, merge_results([d, a]))
    box = m.extent
    fa, fd, fm = (g.layer("floor_mm", box) for g in (ga, gd, m))
    ta = _abs_ticks(ga.layer("stamp", box), a.end)
    td = _abs_ticks(gd.layer("stamp", box), d.end)
    both = (fa != -32768) & (fd != -32768)
    assert both.sum() > 200
    newer_a = both & (ta > td + 1)
    newer_d = both & (td > ta + 1)
    assert newer_a.sum() > 20 and newer_d.sum() > 20
    assert np.array_equal(fm[newer_a], fa[newer_a])
    assert np.array_equal(fm[newer_d], fd[newer_d])
    only_a = (fa != -32768) & (fd == -32768)
    assert np.array_equal(fm[only_a], fa[only_a])


# ----------------------------------------------------------------------------------------------
# Manifests
# ----------------------------------------------------------------------------------------------


def _manifest(folder: Path, text: str, name="fleet.yaml") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    p = folder / name
    p.write_text(text)
    return p


def test_manifest_relative_paths_from_its_folder(fleet, tmp_path, monkeypatch):
    root = fleet["root"]
    p = _manifest(
        root / "manifests",
        """\
recordings:
  - path: ../robot1/alpha
    initial_pose: [-1.0, 0.3, 0.1]
    topics: {scan: /scan, joints: /joint_states, odom: /odom}
    joint: sweep_motor
    base_frame: base_link
  - path: ../robot3/charlie.bag
""",
    )
    monkeypatch.chdir(tmp_path)  # somewhere else
    recs = load_manifest(p)
    assert [Path(r.path).resolve() for r in recs] == [
        (root / "robot1" / "alpha").resolve(),
        (root / "robot3" / "charlie.bag").resolve(),
    ]
    assert recs[0].initial_pose is not None
    ip = recs[0].initial_pose
    assert (ip.x, ip.y, ip.yaw) == pytest.approx((-1.0, 0.3, 0.1))
    assert recs[1].initial_pose is None
    assert recs[0].scan_topic == "/scan" and recs[0].odom_topic == "/odom"


@pytest.mark.parametrize(
    "entry, key",
    [
        ("  - path: a.bag\n    intial_pose: [0, 0, 0]\n", "intial_pose"),
        ("  - path: a.bag\n    initial_pose: ['1', '2', '3']\n", "initial_pose"),
        ("  - path: a.bag\n    initial_pose: [.nan, 0, 0]\n", "initial_pose"),
        ("  - path: a.bag\n    initial_pose: [1.0, 2.0]\n", "initial_pose"),
        ("  - path: a.bag\n    initial_pose: 'x'\n", "initial_pose"),
        ("  - path: a.bag\n    initial_pose: [1, 2, .inf]\n", "initial_pose"),
        ("  - path: a.bag\n    initial_pose: [true, 0, 0]\n", "initial_pose"),
        ("  - initial_pose: [0, 0, 0]\n", "path"),
        ("  - path: a.bag\n    topics: {scan: 5}\n", "scan"),
        ("  - path: a.bag\n    topics: {lidar: /scan}\n", "lidar"),
    ],
)
def test_manifest_bad_entry_names_file_entry_and_key(tmp_path, entry, key):
    p = _manifest(tmp_path, "recordings:\n  - path: ok.bag\n" + entry)
    with pytest.raises(ManifestError) as e:
        load_manifest(p)
    msg = str(e.value)
    assert "fleet.yaml" in msg and key in msg, msg
    assert "1" in msg or "second" in msg or "2" in msg, msg  # the entry (0- or 1-based)


@pytest.mark.parametrize(
    "text",
    [
        "- path: a.bag\n",  # a list, not a mapping
        "just a string\n",
        "recordings: {path: a.bag}\n",
        "recordings: [a.bag\n",  # not YAML
        "",  # empty file
        "robots:\n  - path: a.bag\n",  # unknown top-level key
        "recordings:\n  - 42\n",  # an entry that is not a mapping
    ],
)
def test_manifest_not_a_manifest(tmp_path, text):
    p = _manifest(tmp_path, text)
    with pytest.raises(ManifestError) as e:
        load_manifest(p)
    assert "fleet.yaml" in str(e.value)


def test_manifest_missing_file(tmp_path):
    with pytest.raises(ManifestError) as e:
        load_manifest(tmp_path / "nope.yaml")
    assert "nope.yaml" in str(e.value)


def test_manifest_empty_list(tmp_path):
    """An empty recordings list: either an error naming the file, or no recordings."""
    p = _manifest(tmp_path, "recordings: []\n")
    try:
        recs = load_manifest(p)
    except ManifestError as e:
        assert "fleet.yaml" in str(e)
    else:
        assert recs == []


def test_topic_not_in_bag_and_wrong_joint_are_named(fleet):
    r = map_recording(_rec(fleet, "alpha", scan_topic="/front/scan"), fleet["config"])
    assert r.error is not None and "/front/scan" in r.error, r.error
    assert r.state is None
    r = map_recording(_rec(fleet, "alpha", joint_name="tilt_motor"), fleet["config"])
    assert r.error is not None and "tilt_motor" in r.error, r.error
    assert "sweep_motor" in r.error, r.error  # lists the joints it has
    r = map_recording(_rec(fleet, "alpha", odom_topic="/wheel/odom"), fleet["config"])
    # no such odometry topic and no odom chain on /tf: not mapped, said why
    assert r.error is not None and "odom" in r.error, r.error


def test_odometry_only_without_initial_pose_is_refused(fleet):
    r = map_recording(Recording(str(fleet["bags"]["alpha"])), fleet["config"])
    assert r.error is not None and "initial_pose" in r.error, r.error
    assert r.state is None


# ----------------------------------------------------------------------------------------------
# Damaged inputs
# ----------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def damaged(fleet, tmp_path_factory):
    root = tmp_path_factory.mktemp("damaged")
    d = fleet["drives"]["alpha"]
    out = {}
    # a bare .mcap cut in half, as a robot's power cut leaves it
    src = next(Path(fleet["bags"]["alpha"]).glob("*.mcap"))
    data = src.read_bytes()
    (root / "cut.mcap").write_bytes(data[: len(data) // 2])
    out["cut"] = root / "cut.mcap"
    # zero bytes
    (root / "zero.bag").write_bytes(b"")
    out["zero"] = root / "zero.bag"
    # a ROS 2 folder without metadata.yaml
    nometa = root / "nometa"
    shutil.copytree(fleet["bags"]["alpha"], nometa)
    (nometa / "metadata.yaml").unlink()
    out["nometa"] = nometa
    # no scans at all
    out["noscans"] = write_recording(root / "noscans", d, fmt="mcap", with_scans=False)
    # scans but no joint states
    out["nojoints"] = write_recording(root / "nojoints", d, fmt="sqlite3", with_joints=False)
    # corrupt chunks in a bare .mcap. rosbags writes chunk CRCs of 0 (not computed), so
    # flipped bytes in a message's data cannot be seen; ros2 bag's MCAP plugin writes the CRC:
    # (1) the CRCs filled in as that plugin would, then bytes flipped inside the first chunk;
    # (2) a message record's length field inside a chunk overwritten (a structural damage).
    chunks = _mcap_chunks(data)
    withcrc = bytearray(data)
    for pos, recs_off, recs_len in chunks:
        crc = zlib.crc32(data[recs_off : recs_off + recs_len])
        struct.pack_into("<I", withcrc, pos + 9 + 24, crc)
    (root / "withcrc.mcap").write_bytes(bytes(withcrc))
    out["withcrc"] = root / "withcrc.mcap"
    bad = bytearray(withcrc)
    pos, recs_off, recs_len = chunks[0]
    mid = recs_off + recs_len // 2
    for k in range(mid, mid + 64):
        bad[k] ^= 0x5A
    (root / "corrupt.mcap").write_bytes(bytes(bad))
    out["corrupt"] = root / "corrupt.mcap"
    bad = bytearray(data)
    r = recs_off
    for _ in range(200):  # the 200th record of the first chunk
        r += 9 + struct.unpack_from("<Q", data, r + 1)[0]
    struct.pack_into("<Q", bad, r + 1, 0x7FFF_FFFF_0000)
    (root / "badrecord.mcap").write_bytes(bytes(bad))
    out["badrecord"] = root / "badrecord.mcap"
    # a ROS 1 bag cut short
    b1 = Path(fleet["bags"]["charlie"]).read_bytes()
    (root / "cut1.bag").write_bytes(b1[: int(len(b1) * 0.6)])
    out["cut1"] = root / "cut1.bag"
    # does not exist
    out["missing"] = root / "missing.mcap"
    return out


@pytest.mark.parametrize(
    "name",
    ["cut", "zero", "nometa", "noscans", "nojoints", "corrupt", "badrecord", "cut1", "missing"],
)
def test_damaged_recording_reports_not_raises(fleet, damaged, name):
    rec = Recording(str(damaged[name]), initial_pose=Pose2D(*fleet["drives"]["alpha"].initial_pose))
    r = map_recording(rec, fleet["config"])
    # a truncated file (cut, cut1) is reported too, not mapped in part: corrupt data must not
    # be taken as good data silently (the round first skipped a truncated file that mapped;
    # neither does)
    assert r.error is not None, (name, r.scans, r.report)
    assert "\n" not in r.error and "Traceback" not in r.error, r.error
    assert r.state is None


def _mcap_chunks(data: bytes):
    """(record position, records offset, records length) of every MCAP chunk record."""
    pos, out = 8, []
    while pos < len(data) - 8:
        op = data[pos]
        ln = struct.unpack_from("<Q", data, pos + 1)[0]
        if op == 0x06:
            cl = struct.unpack_from("<I", data, pos + 9 + 28)[0]
            rl = struct.unpack_from("<Q", data, pos + 9 + 32 + cl)[0]
            out.append((pos, pos + 9 + 40 + cl, rl))
        if op == 0x0F:
            break
        pos += 9 + ln
    return out


def _run(args, cwd=None, timeout=240):
    env = dict(os.environ)
    env.pop("BAYWINDOW_TRACEBACK", None)
    return subprocess.run(
        [BAYWINDOW, "batch", "--no-progress", *map(str, args)],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def test_cli_damaged_and_good_exit_3_names_each(fleet, damaged, tmp_path):
    root = fleet["root"]
    (tmp_path / "fleet.yaml").write_text(
        "recordings:\n"
        f"  - path: {fleet['bags']['alpha']}\n    initial_pose: "
        f"[{', '.join(map(str, fleet['drives']['alpha'].initial_pose))}]\n"
        + "".join(
            f"  - path: {damaged[n]}\n    initial_pose: [0, 0, 0]\n"
            for n in ("zero", "nometa", "noscans", "nojoints", "corrupt", "missing")
        )
    )
    out = tmp_path / "out"
    p = _run(
        [
            "--manifest",
            tmp_path / "fleet.yaml",
            fleet["bags"]["charlie"],
            "--out",
            out,
            "--config",
            root / "office.yaml",
            "--workers",
            "2",
        ]
    )
    text = p.stdout + p.stderr
    assert "Traceback" not in text, text
    assert p.returncode == 3, (p.returncode, text)
    for n in ("zero", "nometa", "noscans", "nojoints", "corrupt", "missing"):
        line = [
            ln for ln in text.splitlines() if ln.startswith("skipped") and damaged[n].name in ln
        ]
        assert len(line) == 1, (n, text)
    assert "merged 2 of 8" in text, text
    for f in (
        "global_map.npz",
        "occupancy.pgm",
        "occupancy.yaml",
        "global_floor.pcd",
        "global.png",
    ):
        assert (out / f).is_file(), f
    from baywindow.io import load_map

    g = load_map(out / "global_map.npz")
    at, _before, _ = _wall_ok(g, ROOMS["alpha"])
    assert at.count(100) >= 0.8 * len(at)
    at, _before, _ = _wall_ok(g, ROOMS["charlie"])
    assert at.count(100) >= 0.8 * len(at)


def test_cli_all_bad_exit_2(fleet, damaged, tmp_path):
    p = _run(
        [
            damaged["zero"],
            damaged["nometa"],
            damaged["alpha_missing"] if "alpha_missing" in damaged else damaged["missing"],
            "--out",
            tmp_path / "out",
        ]
    )
    text = p.stdout + p.stderr
    assert "Traceback" not in text, text
    assert p.returncode == 2, (p.returncode, text)
    assert text.count("skipped") >= 3 or "zero.bag" in text, text


# ----------------------------------------------------------------------------------------------
# The command line: manifests, output folders, the scheduler
# ----------------------------------------------------------------------------------------------


def test_cli_bag_on_command_line_and_in_manifest_uses_manifest(fleet, tmp_path):
    """alpha has odometry only: on the command line alone it cannot be placed; the manifest's
    entry (with its initial pose, relative path) is the one used, and it is mapped once."""
    root = fleet["root"]
    man = _manifest(
        root / "m2",
        "recordings:\n  - path: ../robot1/alpha\n"
        f"    initial_pose: [{', '.join(map(str, fleet['drives']['alpha'].initial_pose))}]\n",
    )
    out = tmp_path / "out"
    out.mkdir()
    (out / "old.txt").write_text("keep me")  # an existing --out folder
    p = _run(
        [fleet["bags"]["alpha"], "--manifest", man, "--out", out, "--config", root / "office.yaml"],
        cwd=tmp_path,
    )
    text = p.stdout + p.stderr
    assert p.returncode == 0, (p.returncode, text)
    assert "skipped" not in text, text
    assert "merged 1 of 1" in text, text
    assert (out / "old.txt").read_text() == "keep me"
    assert (out / "global_map.npz").is_file()


def test_cli_manifest_unknown_key_one_line_exit_2(fleet, tmp_path):
    man = _manifest(tmp_path, "recordings:\n  - path: x.bag\n    initial_pose: [0, 0]\n")
    p = _run(["--manifest", man, "--out", tmp_path / "out"])
    assert p.returncode == 2, (p.returncode, p.stdout, p.stderr)
    assert "Traceback" not in p.stderr
    err = [ln for ln in p.stderr.strip().splitlines() if ln.strip()]
    assert len(err) == 1 and "initial_pose" in err[0], p.stderr


def test_cli_out_is_a_file(fleet, tmp_path):
    f = tmp_path / "out.txt"
    f.write_text("a file")
    p = _run([fleet["bags"]["charlie"], "--out", f, "--config", fleet["root"] / "office.yaml"])
    text = p.stdout + p.stderr
    assert p.returncode == 2, (p.returncode, text)
    assert "Traceback" not in text, text
    assert str(f) in text or "out.txt" in text, text
    assert f.read_text() == "a file"


def test_cli_out_unwritable(fleet, tmp_path):
    # root can write anywhere a chmod forbids; /proc refuses everyone
    p = _run(
        [
            fleet["bags"]["charlie"],
            "--out",
            "/proc/baywindow-out",
            "--config",
            fleet["root"] / "office.yaml",
        ]
    )
    text = p.stdout + p.stderr
    assert p.returncode == 2, (p.returncode, text)
    assert "Traceback" not in text, text
    assert "/proc/baywindow-out" in text, text


def test_cli_bad_scheduler_clear_error(fleet, tmp_path):
    p = _run(
        [fleet["bags"]["charlie"], "--scheduler", "tcp://127.0.0.1:9", "--out", tmp_path / "out"],
        timeout=120,
    )
    text = p.stdout + p.stderr
    assert p.returncode == 2, (p.returncode, text)
    assert "Traceback" not in text, text
    assert "127.0.0.1:9" in text, text
    p = _run(
        [fleet["bags"]["charlie"], "--scheduler", "not-an-address::", "--out", tmp_path / "out"],
        timeout=120,
    )
    text = p.stdout + p.stderr
    assert p.returncode == 2, (p.returncode, text)
    assert "Traceback" not in text, text


def test_library_bad_scheduler_raises_quickly(fleet):
    with pytest.raises(Exception) as e:
        map_recordings([_rec(fleet, "charlie")], fleet["config"], scheduler="tcp://127.0.0.1:9")
    assert "127.0.0.1:9" in str(e.value), repr(e.value)


def test_workers_and_scheduler_together_is_value_error(fleet):
    with pytest.raises(ValueError):
        map_recordings(
            [_rec(fleet, "charlie")], fleet["config"], workers=1, scheduler="tcp://127.0.0.1:9"
        )
    with pytest.raises(ValueError):
        map_recordings([_rec(fleet, "charlie")], fleet["config"], workers=0)


def test_mcap_with_chunk_crcs_still_reads(fleet, damaged):
    """The control for the corrupt file: the CRCs as filled in are right, the file maps."""
    rec = Recording(
        str(damaged["withcrc"]), initial_pose=Pose2D(*fleet["drives"]["alpha"].initial_pose)
    )
    r = map_recording(rec, fleet["config"])
    assert r.error is None, r.error
    assert r.scans == 150


# ----------------------------------------------------------------------------------------------
# Weeks apart, the room changed; SLAM starting late; unstamped joint states
# ----------------------------------------------------------------------------------------------

LOW_BOX_A = (2.20, 2.60, 0.30, 0.70, 0.0, 0.30)  # a low box: its top below the sensor
LOW_BOX_B = (2.20, 2.60, -1.00, -0.60, 0.0, 0.30)


@pytest.fixture(scope="module")
def moved_box(fleet, tmp_path_factory):
    """One room, mapped twice 3 weeks and 5000 s apart (so that the older one's 0.1 s ticks
    modulo 65 536 look newer): the box moved between the two."""
    root = tmp_path_factory.mktemp("moved")
    gap = 21 * 86400.0 + 5000.0
    assert (gap * 10) % 65536 > 32768  # the naive tick order is the wrong way round
    before = Drive(Room(100.0, 0.0, box=LOW_BOX_A), T0, 15.0, (-1.0, 0.3, 0.1), seed=5)
    after = Drive(Room(100.0, 0.0, box=LOW_BOX_B), T0 + gap, 15.0, (-1.0, 0.3, 0.1), seed=6)
    b1 = write_recording(root / "before", before, fmt="mcap")
    b2 = write_recording(root / "after", after, fmt="ros1")
    r1 = map_recording(
        Recording(str(b1), initial_pose=Pose2D(*before.initial_pose)), fleet["config"]
    )
    r2 = map_recording(
        Recording(str(b2), initial_pose=Pose2D(*after.initial_pose)), fleet["config"]
    )
    return r1, r2


def _box_cells(box, x0):
    xs = np.arange(box[0] + 0.1, box[1] - 0.05, 0.1) + x0
    ys = np.arange(box[2] + 0.1, box[3] - 0.05, 0.1)
    return np.array([(x, y) for x in xs for y in ys])


def test_moved_box_weeks_apart_newest_wins(moved_box):
    """docs: recordings made weeks apart (or either side of a wrap) compare correctly; the
    newest known floor wins, and with it the occupancy where the box was and where it went."""
    r1, r2 = moved_box
    assert r1.error is None and r2.error is None, (r1.error, r2.error)
    g1, g2 = (GlobalElevationMap.from_state(r.state) for r in moved_box)
    m = merge_results([r1, r2])
    assert _state_eq(m, merge_results([r2, r1]))
    box = m.extent
    f1, f2, fm = (g.layer("floor_mm", box) for g in (g1, g2, m))
    known2 = f2 != -32768
    assert known2.sum() > 500
    assert np.array_equal(fm[known2], f2[known2]), int((fm[known2] != f2[known2]).sum())
    only1 = (f1 != -32768) & ~known2
    assert np.array_equal(fm[only1], f1[only1])
    # the box's old and new faces: seen occupied by one recording, free by the other
    o1, o2, om = (g.layer("occupancy", box) for g in (g1, g2, m))
    gone = (o1 == 100) & (o2 == 0)
    came = (o1 == 0) & (o2 == 100)
    assert gone.sum() >= 2 and came.sum() >= 2, (int(gone.sum()), int(came.sum()))
    assert (om[gone] == 0).all() and (om[came] == 100).all()


def test_slam_starting_late_places_early_scans_with_its_first_transform(fleet, tmp_path):
    """docs: scans before the first map → odom are placed with that first transform. The SLAM
    system here starts 4 s into the recording (its map → odom is constant: perfect odometry)."""
    d = Drive(
        Room(-60.0, -40.0), T0 + 20000.0, 15.0, (-1.0, 0.0, 0.0), odom0=(1.0, 2.0, 0.5), seed=7
    )
    bag = write_recording(tmp_path / "late", d, fmt="mcap", odom="tf", slam="slam")
    # drop the map → odom messages of the first 4 s
    from rosbags.rosbag2 import Reader

    keep = tmp_path / "late2"
    m = Msgs(False)
    with Reader(bag) as rd, Writer2(keep, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {
            c.topic: w.add_connection(c.topic, c.msgtype, typestore=m.ts) for c in rd.connections
        }
        for c, t, raw in rd.messages():
            if c.topic == "/tf":
                msg = m.ts.deserialize_cdr(raw, c.msgtype)
                if (
                    any(tf.header.frame_id == "map" for tf in msg.transforms)
                    and t < (d.start + 4.0) * 1e9
                ):
                    continue
            w.write(conns[c.topic], t, raw)
    r = map_recording(Recording(str(keep)), fleet["config"])
    assert r.error is None, r.error
    g = GlobalElevationMap.from_state(r.state)
    at, before, behind = _wall_ok(g, d.room)
    assert at.count(100) >= 0.8 * len(at) and 0 not in at, at
    assert 100 not in before and 100 not in behind, (before, behind)
    p0 = r.path[0]
    t0 = d.at(d.truth, d.start + TIME_INC * (N_BEAMS - 1))
    assert math.hypot(p0[0] - t0[0], p0[1] - t0[1]) < 0.05, (p0, t0)


def test_joint_states_stamped_zero_still_map_right(fleet, tmp_path):
    """docs/files.md: JointState stamps of 0 are mended from the receive times."""
    d = Drive(Room(0.0, 60.0), T0 + 30000.0, 15.0, (-1.0, 0.3, 0.1), seed=8)
    bag = write_recording(tmp_path / "zj", d, fmt="sqlite3")
    from rosbags.rosbag2 import Reader

    out = tmp_path / "zj2"
    m = Msgs(False)
    with Reader(bag) as rd, Writer2(out, version=9, storage_plugin=StoragePlugin.SQLITE3) as w:
        conns = {
            c.topic: w.add_connection(c.topic, c.msgtype, typestore=m.ts) for c in rd.connections
        }
        for c, t, raw in rd.messages():
            if c.topic == "/joint_states":
                msg = m.ts.deserialize_cdr(raw, c.msgtype)
                msg.header.stamp = m.T["Time"](sec=0, nanosec=0)
                raw = m.ts.serialize_cdr(msg, c.msgtype)
            w.write(conns[c.topic], t, raw)
    r = map_recording(Recording(str(out), initial_pose=Pose2D(*d.initial_pose)), fleet["config"])
    assert r.error is None, r.error
    assert any("warning" in ln for ln in r.report), r.report
    at, before, _behind = _wall_ok(GlobalElevationMap.from_state(r.state), d.room)
    assert at.count(100) >= 0.8 * len(at) and 0 not in at, at
    assert before.count(0) >= 0.8 * len(at) and 100 not in before, before
