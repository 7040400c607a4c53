"""An outsider's black-box tests of ``baywindow replay`` on bags written the way a ROS driver
stack publishes them, each scored against the truth of a known scene.

The scene: a flat wall whose face is at x = 3.0 m (|y| ≤ 4 m, 2 m tall) and a 0.4 m box whose
front face is at x = 1.6 m (|y| ≤ 0.3 m), the office robot (examples/config/office_robot.yaml)
standing at the origin, or driving from x = −0.5 m to 0 at 0.1 m/s. ``baywindow.sim`` gives
the scans and the motor's angles; this file writes them with rosbags' own writers as urg_node
(``sensor_msgs/LaserScan``), a motor driver (``sensor_msgs/JointState``), a base controller
(``nav_msgs/Odometry`` and/or ``/tf``) would, with one quirk of real bags at a time, runs
``baywindow replay`` (the CLI's entry point, in-process) and reads back the map-server pair it
wrote, as ROS's map_server would (trinary thresholds from the YAML), to check that the wall and
the box are where they are and that the floor in front of the wall is free.

The last five tests are real bugs this file found (session 14), now fixed; their docstrings
say what replay did before.
"""

from __future__ import annotations

import math
from pathlib import Path as FPath

import numpy as np
import pytest

pytest.importorskip("rosbags")

from baywindow import Config, Pose2D
from baywindow.cli import main
from baywindow.sim import Path, Scene, Simulation

CONFIG_YAML = str(FPath(__file__).resolve().parents[1] / "examples" / "config"
                  / "office_robot.yaml")
T0 = 1_700_000_000.0  # stamps at a real epoch, as a robot's clock gives them
WALL = (3.0, -4.0, 0.0, 3.3, 4.0, 2.0)
BOX = (1.6, -0.3, 0.0, 2.0, 0.3, 0.4)
DURATION = 6.0  # s: two sweeps of the motor (±66° at 6.67 s per turn)
DRIVE = dict(segments=[("forward", 0.5)], start=Pose2D(-0.5, 0.0, 0.0), speed=0.1)


# ------------------------------------------------------------------------------ the robot

def _sim(drive: bool) -> tuple[Simulation, Path]:
    path = Path(**DRIVE) if drive else Path()
    scene = Scene(boxes=np.array([WALL, BOX], float), name="wall+box")
    return Simulation(scene, Config.from_yaml(CONFIG_YAML), path=path, seed=0), path


@pytest.fixture(scope="module")
def standing():
    sim, path = _sim(False)
    return sim, list(sim.frames(DURATION)), path


@pytest.fixture(scope="module")
def driving():
    sim, path = _sim(True)
    return sim, list(sim.frames(DURATION)), path


# ------------------------------------------------------------------------------ the bags

def _typestore(ros: int):
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    if ros == 1:
        ts = get_typestore(Stores.ROS1_NOETIC)
        if "tf2_msgs/msg/TFMessage" not in ts.types:
            ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms",
                                           "tf2_msgs/msg/TFMessage"))
        return ts
    return get_typestore(Stores.ROS2_HUMBLE)


class _Msgs:
    """Message builders for one typestore (ROS 1 headers carry a seq)."""

    def __init__(self, ros: int):
        self.ros, self.ts = ros, _typestore(ros)
        self.T, self.seq = self.ts.types, 0

    def time(self, t):
        ns = int(round(t * 1e9))
        return self.T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)

    def header(self, t, frame):
        if self.ros == 1:
            self.seq += 1
            return self.T["std_msgs/msg/Header"](seq=self.seq, stamp=self.time(t), frame_id=frame)
        return self.T["std_msgs/msg/Header"](stamp=self.time(t), frame_id=frame)

    def serialize(self, msg, msgtype):
        if self.ros == 1:
            return self.ts.serialize_ros1(msg, msgtype)
        return self.ts.serialize_cdr(msg, msgtype)

    def quat(self, yaw):
        return self.T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2),
                                                     w=math.cos(yaw / 2))

    def transform(self, t, parent, child, x, y, yaw, z=0.0):
        V = self.T["geometry_msgs/msg/Vector3"]
        tr = self.T["geometry_msgs/msg/Transform"](translation=V(x=x, y=y, z=z),
                                                   rotation=self.quat(yaw))
        return self.T["geometry_msgs/msg/TransformStamped"](
            header=self.header(t, parent), child_frame_id=child, transform=tr)

    def tf(self, transforms):
        return self.T["tf2_msgs/msg/TFMessage"](transforms=list(transforms))

    def odometry(self, t, x, y, yaw):
        T = self.T
        V = T["geometry_msgs/msg/Vector3"]
        pose = T["geometry_msgs/msg/PoseWithCovariance"](
            pose=T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
                                             orientation=self.quat(yaw)),
            covariance=np.zeros(36))
        twist = T["geometry_msgs/msg/TwistWithCovariance"](
            twist=T["geometry_msgs/msg/Twist"](linear=V(x=0.0, y=0.0, z=0.0),
                                               angular=V(x=0.0, y=0.0, z=0.0)),
            covariance=np.zeros(36))
        return T["nav_msgs/msg/Odometry"](header=self.header(t, "odom"),
                                           child_frame_id="base_link", pose=pose, twist=twist)


def write_bag(out, robot, *, ros=2, storage="sqlite3", scan=None, laser_frame="laser",
              clockwise=False, joint_rate=10.0, joint_name="sweep_motor", wheels_first=False,
              joint_stamp_zero=False, odom=True, tf=False, tf_static_z=None, tf_extra=False,
              tf_slash=False, footprint=False, map_odom=None, recv_offset=0.0, jitter=0.0,
              swap_scans=0, empty=(), skip=()):
    """Write ``robot``'s run as a bag at ``out``; return its path.

    scan : dict, optional
        Changes to every LaserScan: ``invalid`` (what the no-echo beams hold: ``inf``, ``nan``,
        ``0.0``, ``60.0``), ``intensities`` (bool), ``time_increment``, ``scan_time``,
        ``angle_max_off`` (added to angle_max, radians).
    clockwise : bool
        A laser spinning the other way: ``ranges[0]`` at +angle, a negative increment (the
        ranges cast for that beam order, so every field is true).
    recv_offset, jitter : float
        The bag's receive time = header stamp + recv_offset + U(0, jitter), seconds.
    swap_scans : int
        Pairs of adjacent scans whose receive times are swapped (recorded out of order).
    """
    sim, frames, path = robot
    scan = dict(scan or {})
    rng = np.random.default_rng(1)
    M = _Msgs(ros)
    sl = "/" if tf_slash else ""
    msgs = []  # (stamp, topic, type, message)
    beam_t = np.concatenate([f.scan.beam_times for f in frames])
    beam_a = np.concatenate([f.motor_angles for f in frames])
    t_end = float(beam_t[-1])

    for f in frames:
        s = f.scan
        n = len(s.ranges)
        amin, inc = float(s.angle_min), float(s.angle_increment)
        amax = amin + (n - 1) * inc
        ranges = np.asarray(s.ranges, float).copy()
        if clockwise:  # published beam i is at amax − i·inc, measured at stamp + i·tinc
            t_std = s.beam_times[::-1]
            ranges = np.asarray(sim.cast_scan(np.interp(t_std, beam_t, beam_a),
                                              path.pose(t_std)), float)[::-1].copy()
            amin, amax, inc = amax, amin, -inc
        ranges[ranges == 0.0] = scan.get("invalid", np.inf)  # the sim's 0 is "no echo"
        intens = np.full(n, 900.0) if scan.get("intensities") else np.zeros(0)
        t = T0 + s.stamp
        msgs.append((t, "/scan", "sensor_msgs/msg/LaserScan", M.T["sensor_msgs/msg/LaserScan"](
            header=M.header(t, laser_frame), angle_min=amin,
            angle_max=amax + scan.get("angle_max_off", 0.0), angle_increment=inc,
            time_increment=scan.get("time_increment", float(s.time_increment)),
            scan_time=scan.get("scan_time", 0.1), range_min=float(s.range_min),
            range_max=float(s.range_max), ranges=ranges.astype(np.float32),
            intensities=intens.astype(np.float32))))

    for t in np.arange(0.0, t_end + 1e-9, 1.0 / joint_rate):
        names = [joint_name]
        if wheels_first:
            names = ["wheel_left_joint", "wheel_right_joint", joint_name]
        pos = [0.7, -0.7, 0.0][-len(names):]
        pos[-1] = float(np.interp(t, beam_t, beam_a))
        stamp = 0.0 if joint_stamp_zero else T0 + t
        msgs.append((T0 + t, "/joint_states", "sensor_msgs/msg/JointState",
                     M.T["sensor_msgs/msg/JointState"](
                         header=M.header(stamp, ""), name=names, position=np.array(pos),
                         velocity=np.zeros(len(names)), effort=np.zeros(len(names)))))

    times = np.arange(0.0, t_end + 0.05, 1.0 / 50.0)  # a base controller's 50 Hz
    for t, p in zip(times, path.pose(times), strict=False):
        x, y, yaw = map(float, p)
        if odom:
            msgs.append((T0 + t, "/odom", "nav_msgs/msg/Odometry", M.odometry(T0 + t, x, y, yaw)))
        if tf:
            if footprint:  # odom → base_footprint → base_link, as on many ROS robots
                trs = [M.transform(T0 + t, sl + "odom", sl + "base_footprint", x, y, yaw),
                       M.transform(T0 + t, sl + "base_footprint", sl + "base_link", 0.0, 0.0, 0.0)]
            else:
                trs = [M.transform(T0 + t, sl + "odom", sl + "base_link", x, y, yaw)]
            if map_odom is not None:
                trs.append(M.transform(T0 + t, sl + "map", sl + "odom", *map_odom))
            if tf_extra:  # frames replay has no business with
                trs.append(M.transform(T0 + t, "base_link", "wheel_left", 0.0, 0.2, 3.0 * t))
                trs.append(M.transform(T0 + t, "world", "map", 5.0, 5.0, 1.0))
            msgs.append((T0 + t, "/tf", "tf2_msgs/msg/TFMessage", M.tf(trs)))
    if tf_static_z is not None:  # robot_state_publisher's latched mount
        msgs.append((T0 - 0.5, "/tf_static", "tf2_msgs/msg/TFMessage", M.tf([
            M.transform(T0, "base_link", laser_frame.lstrip("/"), 0.0, 0.0, 0.0, z=tf_static_z),
            M.transform(T0, "base_link", "imu_link", 0.1, 0.0, 0.0, z=0.1)])))

    types = {}
    for m in msgs:
        types.setdefault(m[1], m[2])
    msgs = [m for m in msgs if m[1] not in empty and m[1] not in skip]
    for topic in skip:
        types.pop(topic, None)
    recv = np.array([m[0] for m in msgs]) + recv_offset
    if jitter:
        recv = recv + rng.uniform(0.0, jitter, len(recv))
    if swap_scans:
        idx = [i for i, m in enumerate(msgs) if m[1] == "/scan"]
        for k in rng.choice(len(idx) - 1, swap_scans, replace=False):
            recv[idx[k]], recv[idx[k + 1]] = recv[idx[k + 1]], recv[idx[k]]
    order = np.argsort(recv, kind="stable")

    out = FPath(out)
    if ros == 1:
        from rosbags.rosbag1 import Writer

        writer = Writer(out)
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer

        writer = Writer(out, version=8, storage_plugin=StoragePlugin.MCAP if storage == "mcap"
                        else StoragePlugin.SQLITE3)
    writer.open()
    conns = {topic: writer.add_connection(topic, ty, typestore=M.ts) for topic, ty in types.items()}
    for i in order:
        _, topic, ty, msg = msgs[i]
        writer.write(conns[topic], int(round(recv[i] * 1e9)), M.serialize(msg, ty))
    writer.close()
    return out


# ------------------------------------------------------------------------------ replay and truth

def replay(bag, out, capsys, *args):
    """``baywindow replay BAG`` with the office robot's configuration: (exit code, stdout,
    stderr)."""
    capsys.readouterr()
    rc = main(["replay", str(bag), "--config", CONFIG_YAML, "--out", str(out), "--no-progress",
               *map(str, args)])
    cap = capsys.readouterr()
    here = str(FPath(bag).parent)  # the test's folder holds the test's name: not a message
    return rc, cap.out.replace(here, "<tmp>"), cap.err.replace(here, "<tmp>")


def read_map_server_pair(yaml_path):
    """(occupancy with row 0 at y = origin, cell-centre xs, ys, resolution), read as ROS's
    map_server reads a trinary pair."""
    import yaml

    yaml_path = FPath(yaml_path)
    meta = yaml.safe_load(yaml_path.read_text())
    data = (yaml_path.parent / meta["image"]).read_bytes()
    fields, i = [], 0
    while len(fields) < 4:  # P5 header: magic, width, height, maxval (comments skipped)
        while data[i:i + 1].isspace():
            i += 1
        if data[i:i + 1] == b"#":
            i = data.index(b"\n", i)
            continue
        j = i
        while not data[j:j + 1].isspace():
            j += 1
        fields.append(data[i:j])
        i = j
    assert fields[0] == b"P5"
    w, h = int(fields[1]), int(fields[2])
    img = np.frombuffer(data[i + 1:i + 1 + w * h], np.uint8).reshape(h, w)
    p = (255.0 - img) / 255.0 if not meta.get("negate") else img / 255.0
    occ = np.full(img.shape, -1, np.int8)
    occ[p > meta["occupied_thresh"]] = 100
    occ[p < meta["free_thresh"]] = 0
    res = float(meta["resolution"])
    ox, oy = float(meta["origin"][0]), float(meta["origin"][1])
    return occ[::-1], ox + (np.arange(w) + 0.5) * res, oy + (np.arange(h) + 0.5) * res, res


def score(out, map_odom=None):
    """The map against the truth. ``map_odom``: odom's pose in map, when the bag places the
    map by a ``map → odom``.

    wall, box: fractions of the cells on the wall's face (|y| < 1 m) and the box's face
    (|y| < 0.25 m) that are occupied; free: fraction of the floor between the robot and the
    wall (x 0.3 … 2.8 m, |y| < 1 m, off the box and its shadow) that is free; ghosts:
    occupied cells more than a cell from the wall and the box.
    """
    occ, xs, ys, res = read_map_server_pair(FPath(out) / "occupancy.yaml")
    X, Y = np.meshgrid(xs, ys)
    if map_odom is not None:  # cell centres into odom, where the scene is
        tx, ty, th = map_odom
        dx, dy = X - tx, Y - ty
        X, Y = math.cos(th) * dx + math.sin(th) * dy, -math.sin(th) * dx + math.cos(th) * dy

    def inside(b, m):
        return (X > b[0] - m) & (X < b[3] + m) & (Y > b[1] - m) & (Y < b[4] + m)

    h = res / 2 + 1e-6
    wall_face = (np.abs(X - WALL[0]) <= h) & (np.abs(Y) < 1.0)
    box_face = (np.abs(X - BOX[0]) <= h) & (np.abs(Y) < 0.25)
    corridor = ((X > 0.3) & (X < WALL[0] - 0.2) & (np.abs(Y) < 1.0) & ~inside(BOX, 0.15)
                & ~((X > BOX[0]) & (np.abs(Y) < 0.45)))
    occupied, free = occ == 100, occ == 0
    truth = inside(WALL, res + 0.01) | inside(BOX, res + 0.01)
    return dict(wall=float((occupied & wall_face).sum() / wall_face.sum()),
                box=float((occupied & box_face).sum() / box_face.sum()),
                free=float((free & corridor).sum() / corridor.sum()),
                ghosts=int((occupied & ~truth).sum()), occ=occ)


def assert_right(s, note=""):
    """The wall and the box where they are, the floor before the wall free, no ghosts. The
    thresholds sit below what the good bags here give (wall 0.63–0.79, box 0.8–1.0, free
    ≥ 0.95, ghosts ≤ 2) and above what the broken ones do (wall ≤ 0.42 or box ≤ 0.6, or
    hundreds of ghosts)."""
    msg = (f"{note}: wall {s['wall']:.2f} box {s['box']:.2f} free {s['free']:.2f} "
           f"ghosts {s['ghosts']}")
    assert s["wall"] >= 0.55, msg
    assert s["box"] >= 0.7, msg
    assert s["free"] >= 0.9, msg
    assert s["ghosts"] <= 2, msg


@pytest.fixture(scope="module")
def baselines(standing, driving, tmp_path_factory):
    """The occupancy of the clean standing and driving bags (ROS 2, sqlite3, /odom)."""
    import contextlib
    import io

    d = tmp_path_factory.mktemp("baseline")
    out = {}
    for name, robot in (("standing", standing), ("driving", driving)):
        bag = write_bag(d / f"{name}_bag", robot)
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
            rc = main(["replay", str(bag), "--config", CONFIG_YAML, "--out", str(d / name),
                       "--no-progress"])
        assert rc == 0
        out[name] = score(d / name)
    return out


# ------------------------------------------------------------------------------ the tests

def test_clean_bags_map_the_truth(baselines):
    assert_right(baselines["standing"], "standing")
    assert_right(baselines["driving"], "driving")


@pytest.mark.parametrize("quirk", [
    dict(invalid=np.nan), dict(invalid=0.0), dict(invalid=60.0), dict(intensities=True),
    dict(scan_time=0.0), dict(angle_max_off=0.5 * 0.0061359), dict(angle_max_off=2.0),
], ids=["nan", "zero", "above-range_max", "intensities", "scan_time-0", "angle_max-rounded",
        "angle_max-wrong"])
def test_scan_fields_that_must_not_change_the_map(quirk, standing, baselines, tmp_path, capsys):
    """No-echo beams as NaN, 0 or beyond range_max, intensities, no scan_time, and an
    angle_max that disagrees with angle_min + (n − 1)·increment: the same map, cell for cell
    (the beams' angles come from angle_min and the increment)."""
    bag = write_bag(tmp_path / "bag", standing, scan=quirk)
    rc, _out, err = replay(bag, tmp_path / "o", capsys)
    assert rc == 0, err
    assert np.array_equal(score(tmp_path / "o")["occ"], baselines["standing"]["occ"])


def test_clockwise_laser_negative_increment(driving, tmp_path, capsys):
    """angle_min > angle_max, a negative increment (ranges[0] measured first, at +120°)."""
    rc, _out, err = replay(write_bag(tmp_path / "bag", driving, clockwise=True), tmp_path / "o",
                          capsys)
    assert rc == 0, err
    assert_right(score(tmp_path / "o"), "clockwise")


@pytest.mark.parametrize("timing", [dict(recv_offset=0.3), dict(jitter=0.03)],
                         ids=["receive-0.3s-late", "receive-jitter-30ms"])
def test_receive_times_do_not_matter(timing, driving, baselines, tmp_path, capsys):
    """The bag's receive times late by a constant 0.3 s, or jittered by 0–30 ms: the header
    stamps rule, so the map is the clean bag's, cell for cell."""
    rc, _out, err = replay(write_bag(tmp_path / "bag", driving, **timing), tmp_path / "o", capsys)
    assert rc == 0, err
    assert np.array_equal(score(tmp_path / "o")["occ"], baselines["driving"]["occ"])


def test_scans_recorded_out_of_order_are_reported(driving, tmp_path, capsys):
    """Three pairs of scans swapped in the bag: replay says how many it left out, and the map
    is still right."""
    rc, out, err = replay(write_bag(tmp_path / "bag", driving, swap_scans=3), tmp_path / "o",
                          capsys)
    assert rc == 0, err
    assert "3 scans whose stamps went backwards were skipped" in out + err
    assert_right(score(tmp_path / "o"), "swapped")


@pytest.mark.parametrize("rate", [50.0])
def test_joint_states_at_their_own_rate_wheels_listed_first(rate, driving, tmp_path, capsys):
    """JointState at 50 Hz against 10 Hz scans, the wheels listed before the motor. (At 5 Hz
    the map has 3 ghost cells: linear interpolation over 0.2 s cuts the sweep's turnarounds
    short; that is the data's, not replay's.)"""
    bag = write_bag(tmp_path / "bag", driving, joint_rate=rate, wheels_first=True)
    rc, _out, err = replay(bag, tmp_path / "o", capsys)
    assert rc == 0, err
    assert_right(score(tmp_path / "o"), f"joints {rate} Hz")


def test_joint_name_is_asked_for_then_used(standing, tmp_path, capsys):
    bag = write_bag(tmp_path / "bag", standing, joint_name="laser_tilt_joint", wheels_first=True)
    rc, _out, err = replay(bag, tmp_path / "o1", capsys)
    assert rc == 2
    line = err.strip()
    assert len(line.splitlines()) == 1
    assert "'sweep_motor'" in line and "laser_tilt_joint" in line and "--joint-name" in line
    rc, _out, err = replay(bag, tmp_path / "o2", capsys, "--joint-name", "laser_tilt_joint")
    assert rc == 0, err
    assert_right(score(tmp_path / "o2"), "--joint-name")


@pytest.mark.parametrize("kind", ["tf", "tf+static+extra+/laser", "ros1-tf-slashes", "mcap-tf"])
def test_odometry_from_tf(kind, driving, tmp_path, capsys):
    """No /odom: odom → base_link on /tf at 50 Hz, with /tf_static, unrelated frames, a
    "/laser" frame_id, ROS 1 frame names with a leading slash, MCAP storage."""
    kw = dict(odom=False, tf=True)
    if kind == "tf+static+extra+/laser":
        kw.update(tf_static_z=0.35, tf_extra=True, laser_frame="/laser")
    if kind == "ros1-tf-slashes":
        kw.update(ros=1, tf_slash=True)
    if kind == "mcap-tf":
        kw.update(storage="mcap", tf_static_z=0.35)
    bag = write_bag(tmp_path / ("bag.bag" if kind.startswith("ros1") else "bag"), driving, **kw)
    rc, out, err = replay(bag, tmp_path / "o", capsys)
    assert rc == 0, err
    assert "odometry from /tf" in out + err
    assert_right(score(tmp_path / "o"), kind)


@pytest.mark.parametrize("ros", [1, 2])
def test_map_odom_on_tf_places_the_map(ros, driving, tmp_path, capsys):
    """map → odom (1 m, 2 m, 0.5 rad) on /tf: the maps are in map, the wall and the box where
    map → odom puts them."""
    bag = write_bag(tmp_path / ("bag.bag" if ros == 1 else "bag"), driving, odom=False, tf=True,
                    map_odom=(1.0, 2.0, 0.5), ros=ros)
    rc, out, err = replay(bag, tmp_path / "o", capsys)
    assert rc == 0, err
    assert "map → odom" in out + err
    assert_right(score(tmp_path / "o", map_odom=(1.0, 2.0, 0.5)), "map → odom")


@pytest.mark.parametrize("fmt", ["ros1", "mcap", "bare-mcap", "bare-db3"])
def test_storages(fmt, driving, tmp_path, capsys):
    bag = write_bag(tmp_path / ("bag.bag" if fmt == "ros1" else "bag"), driving,
                    ros=1 if fmt == "ros1" else 2, storage="mcap" if "mcap" in fmt else "sqlite3")
    if fmt.startswith("bare"):
        bag = next(FPath(bag).glob("*.mcap" if "mcap" in fmt else "*.db3"))
    rc, _out, err = replay(bag, tmp_path / "o", capsys)
    assert rc == 0, err
    assert_right(score(tmp_path / "o"), fmt)


@pytest.mark.parametrize("case, words", [
    (dict(empty=("/scan",)), ["/scan"]),
    (dict(skip=("/scan",)), ["/scan", "/joint_states"]),
    (dict(skip=("/joint_states",)), ["/joint_states", "--joint-topic"]),
    (dict(empty=("/joint_states",)), ["/joint_states"]),
], ids=["empty-scan", "missing-scan", "missing-joints", "empty-joints"])
def test_missing_and_empty_topics_are_one_line_errors(case, words, standing, tmp_path, capsys):
    rc, _out, err = replay(write_bag(tmp_path / "bag", standing, **case), tmp_path / "o", capsys)
    assert rc == 2
    assert len(err.strip().splitlines()) == 1, err
    for w in words:
        assert w in err, err
    assert not (tmp_path / "o" / "occupancy.pgm").exists()


def test_no_odometry_anywhere_asks_for_standing(driving, tmp_path, capsys):
    bag = write_bag(tmp_path / "bag", driving, odom=False)
    rc, _out, err = replay(bag, tmp_path / "o", capsys)
    assert rc == 2 and "--standing" in err


# ----------------------------------------------------- bugs this file found, now fixed

def test_unstamped_joint_states_are_timed_by_receipt(standing, tmp_path, capsys):
    """A motor driver that leaves its JointStates' stamps 0: the motor angles are timed by
    when the bag received them (less the scans' own delay), with a warning, and the map is
    right (it had no wall and no box, silently)."""
    bag = write_bag(tmp_path / "bag", standing, joint_stamp_zero=True)
    rc, _out, err = replay(bag, tmp_path / "o", capsys)
    assert rc == 0, err
    assert "warning" in err and "/joint_states" in err and "are 0" in err, err
    assert_right(score(tmp_path / "o"), "unstamped joints")


def test_tf_chain_through_base_footprint(driving, tmp_path, capsys):
    """odom → base_footprint → base_link on /tf, the usual ROS chain: the odometry is the
    composed chain (it was base_footprint → base_link alone: a driving robot mapped as
    standing, the wall smeared)."""
    bag = write_bag(tmp_path / "bag", driving, odom=False, tf=True, footprint=True)
    rc, out, err = replay(bag, tmp_path / "o", capsys)
    assert rc == 0, err
    assert "odom → base_footprint → base_link" in out, out
    assert_right(score(tmp_path / "o"), "odom → base_footprint → base_link")


def test_empty_odom_topic_with_tf(driving, tmp_path, capsys):
    """An /odom topic with no messages, odom → base_link on /tf: the odometry comes from /tf
    (replay stopped, saying /tf had no odom → base_link)."""
    bag = write_bag(tmp_path / "bag", driving, tf=True, empty=("/odom",))
    rc, out, err = replay(bag, tmp_path / "o", capsys)
    assert rc == 0, err
    assert "odometry from /tf" in out, out
    assert_right(score(tmp_path / "o"), "empty /odom, /tf")


def test_time_increment_zero_is_timed_from_scan_time(driving, tmp_path, capsys):
    """time_increment 0 (drivers that do not fill it): the beams are timed from scan_time as
    a spinning mirror's, with a warning, and the map is right (every beam had taken the motor
    angle at the scan's stamp: the wall's face 0.68 → 0.42 occupied, silently)."""
    bag = write_bag(tmp_path / "bag", driving, scan=dict(time_increment=0.0))
    rc, _out, err = replay(bag, tmp_path / "o", capsys)
    assert rc == 0, err
    assert "time_increment" in err, err
    assert_right(score(tmp_path / "o"), "time_increment 0")


def test_mount_disagreeing_with_tf_static_is_a_warning(standing, tmp_path, capsys):
    """The bag's /tf_static puts the laser 0.35 m above base_link, the configuration's mount
    is 0: replay says so, naming both (it said nothing, and the floor came out all
    obstacle)."""
    cfg = tmp_path / "mount0.yaml"
    cfg.write_text(FPath(CONFIG_YAML).read_text().replace("mount_z: 0.35", "mount_z: 0.0"))
    bag = write_bag(tmp_path / "bag", standing, odom=False, tf=True, tf_static_z=0.35)
    capsys.readouterr()
    rc = main(["replay", str(bag), "--config", str(cfg), "--out", str(tmp_path / "o"),
               "--no-progress"])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    assert "warning" in cap.err and "0.350" in cap.err and "mount" in cap.err, cap.err
    # the right mount: no warning
    rc = main(["replay", str(bag), "--config", CONFIG_YAML, "--out", str(tmp_path / "o2"),
               "--no-progress"])
    cap = capsys.readouterr()
    assert rc == 0 and "mount" not in cap.err, cap.err


def test_the_robots_frame_on_tf_can_be_named(driving, tmp_path, capsys):
    """--base-frame: the chain is taken to the frame named (odom → base_footprint here), and
    a frame the bag does not have is an error that names it and lists the bag's frames."""
    bag = write_bag(tmp_path / "bag", driving, odom=False, tf=True, footprint=True)
    rc, out, err = replay(bag, tmp_path / "o", capsys, "--base-frame", "base_footprint")
    assert rc == 0, err
    assert "odometry from /tf (odom → base_footprint)" in out, out
    assert_right(score(tmp_path / "o"), "--base-frame base_footprint")
    rc, _out, err = replay(bag, tmp_path / "o2", capsys, "--base-frame", "chassis")
    assert rc == 2
    assert "odom → … → chassis" in err and "odom → base_footprint" in err, err
