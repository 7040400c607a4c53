"""An outsider's second round of black-box tests of ``baywindow replay`` (and ``batch``):
the quirks tests/test_outsider_replay.py did not try, each scored against the truth of the
same scene (a wall at x = 3 m, a box at x = 1.6 m, the office robot).

This file builds its own scans (``Simulation.cast_scan`` with any motor angle and any path,
so the motor can stop, wrap or report degrees, and the robot can turn or drive an arc) and
writes them with rosbags' writers, reusing the first file's message builders, replay call
and scoring (``score``/``assert_right``).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path as FPath

import numpy as np
import pytest

pytest.importorskip("rosbags")

from baywindow import Config, Pose2D
from baywindow.cli import main
from baywindow.sim import Path, Scene, Simulation
from test_outsider_replay import BOX, CONFIG_YAML, T0, WALL, _Msgs, assert_right, replay, score

DURATION = 6.0


# ------------------------------------------------------------------------------ the robot

@dataclass(frozen=True)
class Arc:
    """A robot driving an arc at ``v`` m/s and ``w`` rad/s from ``start``, after ``wait`` s."""

    start: Pose2D
    v: float
    w: float
    wait: float = 0.0
    duration: float = DURATION

    def pose(self, t):
        t = np.clip(np.asarray(t, float) - self.wait, 0.0, None)
        x0, y0, th0 = self.start.x, self.start.y, self.start.yaw
        th = th0 + self.w * t
        if abs(self.w) < 1e-12:
            x, y = x0 + self.v * t * math.cos(th0), y0 + self.v * t * math.sin(th0)
        else:
            r = self.v / self.w
            x = x0 + r * (np.sin(th) - math.sin(th0))
            y = y0 - r * (np.cos(th) - math.cos(th0))
        return np.column_stack([x, y, th])


@dataclass
class Robot:
    """Scans (ranges, first-beam stamp) of a simulated run, the true motor angle and pose as
    functions of time."""

    sim: Simulation
    path: object
    theta: object  # t → motor angle, radians
    scans: list    # (stamp of the first beam, ranges with 0 = no echo)

    @property
    def sensor(self):
        return self.sim.sensor


def make_robot(path=None, theta=None, duration=DURATION, config=CONFIG_YAML):
    cfg = Config.from_yaml(config)
    path = path or Path()
    scene = Scene(boxes=np.array([WALL, BOX], float), name="wall+box")
    sim = Simulation(scene, cfg, path=path, seed=0)
    theta = theta or sim.sweep.angle
    sen = sim.sensor
    beams = np.arange(sen.beams)
    scans = []
    for k in range(int(math.floor(duration / sen.scan_time + 1e-9))):
        stamp = k * sen.scan_time
        t = stamp + beams * sen.time_increment
        scans.append((stamp, np.asarray(sim.cast_scan(np.asarray(theta(t), float),
                                                      path.pose(t)), float)))
    return Robot(sim, path, theta, scans)


def stop_motor(theta, t0, t1):
    """The motor standing at its angle of ``t0`` from ``t0`` to ``t1``, then sweeping on (as
    from ``t0``)."""
    def f(t):
        t = np.asarray(t, float)
        late = theta(np.clip(t - (t1 - t0), 0.0, None))
        return np.where(t < t0, theta(t), np.where(t < t1, theta(np.full_like(t, t0)), late))
    return f


# ------------------------------------------------------------------------------ the bag

def write_bag2(out, robot, *, ros=2, storage="sqlite3", stamp_at="first", joint_offset=0.0,
               joint_rate=10.0, joint_map=None, odom_rate=50.0, odom=True, crop=None,
               compression=None, receipt=False, scan_delay=0.005):
    """Write ``robot``'s run as a bag at ``out`` and return its path.

    stamp_at : "first" or "last"
        The scans' header stamp (and receive time) at the first beam (ROS's rule) or the last.
    joint_offset : float
        Seconds added to every JointState's header stamp and receive time (the motor driver's
        clock ahead of the laser's).
    joint_map : callable, optional
        True motor angle (radians) → the position the JointState carries (degrees, wrapped).
    crop : callable, optional
        Scan index k → (first, last) beam kept: a driver that crops its scans; the stamp is
        the first kept beam's.
    compression : str, optional
        ROS 1: "bz2" or "lz4"; ROS 2: "file" or "message" (zstd).
    receipt : bool
        The bag's receive times as on a robot (a scan ``scan_delay`` after its last beam, the
        others 1 ms after they happened, whatever their stamps say); else the header stamps.
    scan_delay : float
        Seconds from a scan's last beam to its receipt (with ``receipt``).
    """
    M = _Msgs(ros)
    sen = robot.sensor
    inc, tinc = float(sen.angle_increment), float(sen.time_increment)
    msgs = []
    t_end = robot.scans[-1][0] + sen.beams * tinc
    for k, (stamp, rho) in enumerate(robot.scans):
        i0, i1 = crop(k) if crop else (0, sen.beams - 1)
        ranges = rho[i0:i1 + 1].copy()
        ranges[ranges == 0.0] = np.inf
        t_first = stamp + i0 * tinc
        t_last = t_first + (len(ranges) - 1) * tinc
        t = T0 + (t_first if stamp_at == "first" else t_last)
        recv = T0 + t_last + scan_delay if receipt else t
        amin = float(sen.angle_min) + i0 * inc
        msgs.append((recv, "/scan", "sensor_msgs/msg/LaserScan", M.T["sensor_msgs/msg/LaserScan"](
            header=M.header(t, "laser"), angle_min=amin,
            angle_max=amin + (len(ranges) - 1) * inc, angle_increment=inc, time_increment=tinc,
            scan_time=float(sen.scan_time), range_min=float(sen.range_min),
            range_max=float(sen.range_max), ranges=ranges.astype(np.float32),
            intensities=np.zeros(0, np.float32))))
    for t in np.arange(0.0, t_end + 1e-9, 1.0 / joint_rate):
        pos = float(robot.theta(np.array([t]))[0])
        if joint_map is not None:
            pos = float(joint_map(pos))
        ts = T0 + t + joint_offset
        msgs.append((T0 + t + 0.001 if receipt else ts, "/joint_states",
                     "sensor_msgs/msg/JointState",
                     M.T["sensor_msgs/msg/JointState"](
                         header=M.header(ts, ""), name=["sweep_motor"], position=np.array([pos]),
                         velocity=np.zeros(1), effort=np.zeros(1))))
    if odom:
        times = np.arange(0.0, t_end + 0.05, 1.0 / odom_rate)
        for t, p in zip(times, robot.path.pose(times), strict=True):
            msgs.append((T0 + t + (0.001 if receipt else 0.0), "/odom", "nav_msgs/msg/Odometry",
                         M.odometry(T0 + t, *map(float, p))))

    types = {}
    for m in msgs:
        types.setdefault(m[1], m[2])
    order = np.argsort([m[0] for m in msgs], kind="stable")
    out = FPath(out)
    if ros == 1:
        from rosbags.rosbag1 import Writer

        writer = Writer(out)
        if compression:
            writer.set_compression(getattr(Writer.CompressionFormat, compression.upper()))
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.rosbag2.writer import CompressionFormat, CompressionMode

        writer = Writer(out, version=8, storage_plugin=StoragePlugin.MCAP if storage == "mcap"
                        else StoragePlugin.SQLITE3)
        if compression:
            writer.set_compression(getattr(CompressionMode, compression.upper()),
                                   CompressionFormat.ZSTD)
    writer.open()
    conns = {topic: writer.add_connection(topic, ty, typestore=M.ts) for topic, ty in types.items()}
    for i in order:
        t, topic, ty, msg = msgs[i]
        writer.write(conns[topic], int(round(t * 1e9)), M.serialize(msg, ty))
    writer.close()
    return out


def recompress_mcap(src, dst, compression="zstd", chunk_size=64 * 1024):
    """Rewrite the MCAP file ``src`` as ``dst`` with its chunks compressed (``zstd``/``lz4``),
    as ``ros2 bag record -s mcap`` writes them, through the ``mcap`` package."""
    from mcap.reader import make_reader
    from mcap.writer import CompressionType, Writer

    with open(src, "rb") as fi, open(dst, "wb") as fo:
        r = make_reader(fi)
        head, summary = r.get_header(), r.get_summary()
        w = Writer(fo, chunk_size=chunk_size,
                   compression=getattr(CompressionType, compression.upper()))
        w.start(profile=head.profile, library=head.library)
        for s in summary.schemas.values():
            w.register_schema(s.name, s.encoding, s.data)  # ids are given in order from 1
        chans = {cid: w.register_channel(c.topic, c.message_encoding, c.schema_id, c.metadata)
                 for cid, c in summary.channels.items()}
        for m in r.iter_metadata():
            w.add_metadata(m.name, m.metadata)
        for _schema, ch, msg in r.iter_messages(log_time_order=True):
            w.add_message(chans[ch.id], msg.log_time, msg.data, msg.publish_time, msg.sequence)
        w.finish()
    return dst


# ------------------------------------------------------------------------------ fixtures

DRIVE = Path(segments=[("forward", 0.5)], start=Pose2D(-0.5, 0.0, 0.0), speed=0.1)
OMNI_YAML = "omni.yaml"


@pytest.fixture(scope="module")
def standing():
    return make_robot()


@pytest.fixture(scope="module")
def driving():
    return make_robot(DRIVE)


@pytest.fixture(scope="module")
def omni_config(tmp_path_factory):
    """The office robot with its motor in OMNI: continuous rotation, 0 → 2π and on."""
    import yaml

    c = yaml.safe_load(FPath(CONFIG_YAML).read_text())
    c["motor"]["mode"] = "OMNI"
    p = tmp_path_factory.mktemp("omni") / OMNI_YAML
    p.write_text(yaml.safe_dump(c))
    return str(p)


def _quiet_replay(bag, out, config=CONFIG_YAML):
    import contextlib
    import io

    e = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(e):
        rc = main(["replay", str(bag), "--config", config, "--out", str(out), "--no-progress"])
    assert rc == 0, e.getvalue()
    return score(out)


@pytest.fixture(scope="module")
def baselines(standing, driving, tmp_path_factory):
    """The clean bags' maps (ROS 2 sqlite3, /odom at 50 Hz, JointState at 10 Hz, receive
    times = header stamps)."""
    d = tmp_path_factory.mktemp("baseline2")
    return {name: _quiet_replay(write_bag2(d / f"{name}_bag", robot), d / name)
            for name, robot in (("standing", standing), ("driving", driving))}


def replay_alone(bag, out, config=CONFIG_YAML):
    """``baywindow replay`` in a process of its own (a warning replay gives once a process
    is then not hidden by an earlier test's): (exit code, stderr)."""
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-c", "import sys; from baywindow.cli import main; "
                        "sys.exit(main(sys.argv[1:]))", "replay", str(bag), "--config", config,
                        "--out", str(out), "--no-progress"], capture_output=True, text=True,
                       timeout=300)
    return r.returncode, r.stderr


def right_or_warned(s, err, note):
    """What a bag replay cannot map right must at least be said: the map is right, or
    stderr has a warning."""
    if "warning" in err:
        return
    assert_right(s, f"{note} (and no warning)")


# ------------------------------------------------------------------------------ tests

def test_clean_bags_map_the_truth(baselines):
    assert_right(baselines["standing"], "standing")
    assert_right(baselines["driving"], "driving")


@pytest.mark.parametrize("rate", [50.0, 10.0])
@pytest.mark.parametrize("kind", ["turn-in-place", "arc-left", "arc-right"])
def test_turning_and_arcs_at_two_odometry_rates(kind, rate, tmp_path, capsys):
    """Turning in place (+0.5, −1.0, +0.5 rad at 0.5 rad/s) and driving an arc (0.15 m/s,
    ±0.15 rad/s) with /odom at 50 Hz or 10 Hz: the maps are right and the same at both rates.
    (arc-right's box face is 3 of 5 cells occupied, the rest unknown, never free: the views
    it gets, at both rates alike; it is held to no ghost and no free cell on the faces.)"""
    path = {"turn-in-place": Path(segments=[("turn", 0.5), ("turn", -1.0), ("turn", 0.5)],
                                  turn_rate=0.5),
            "arc-left": Arc(Pose2D(-0.6, 0.3, -0.4), v=0.15, w=0.15),
            "arc-right": Arc(Pose2D(-0.6, -0.3, 0.4), v=0.15, w=-0.15)}[kind]
    robot = make_robot(path)
    rc, _out, err = replay(write_bag2(tmp_path / "bag", robot, odom_rate=rate), tmp_path / "o",
                           capsys)
    assert rc == 0, err
    s = score(tmp_path / "o")
    if kind == "arc-right":
        assert s["ghosts"] == 0 and s["wall"] >= 0.55 and s["free"] >= 0.9, s
    else:
        assert_right(s, f"{kind} odom {rate} Hz")
    if rate != 50.0:
        rc, _out, err = replay(write_bag2(tmp_path / "bag50", robot), tmp_path / "o50", capsys)
        assert np.array_equal(score(tmp_path / "o50")["occ"], s["occ"])


def test_cropped_scans_of_varying_length(driving, tmp_path, capsys):
    """A driver cropping 0–59 beams off each end, differently every scan (angle_min not
    symmetric, the beam count varying, the stamp the first kept beam's): the map is right."""
    n = driving.sensor.beams
    cuts = [(int(a), n - 1 - int(b))
            for a, b in np.random.default_rng(3).integers(0, 60, (len(driving.scans), 2))]
    bag = write_bag2(tmp_path / "bag", driving, crop=lambda k: cuts[k], receipt=True)
    rc, _out, err = replay(bag, tmp_path / "o", capsys)
    assert rc == 0, err
    assert_right(score(tmp_path / "o"), "cropped")


def test_motor_standing_still_for_two_seconds(tmp_path, capsys):
    """The motor stops 2 s mid-sweep (constant JointState position), then sweeps on: replay
    maps it, no ghost, the box and the floor right (the wall has fewer planes on it: 0.47 of
    its face, against 0.53 for 4 s of unbroken sweep; 0.79 for 6 s)."""
    robot = make_robot(theta=stop_motor(make_robot(duration=0.1).theta, 1.5, 3.5))
    rc, _out, err = replay(write_bag2(tmp_path / "bag", robot), tmp_path / "o", capsys)
    assert rc == 0, err
    s = score(tmp_path / "o")
    assert s["ghosts"] == 0 and s["box"] >= 0.7 and s["free"] >= 0.9 and s["wall"] >= 0.4, s


def test_standing_six_seconds_then_driving(tmp_path, capsys):
    robot = make_robot(Path(segments=[("forward", 0.5)], start=Pose2D(-0.5, 0.0, 0.0),
                            speed=0.25, wait=6.0), duration=10.0)
    rc, _out, err = replay(write_bag2(tmp_path / "bag", robot, odom_rate=10.0), tmp_path / "o",
                           capsys)
    assert rc == 0, err
    assert_right(score(tmp_path / "o"), "stand, then drive")


@pytest.mark.parametrize("fmt", ["ros1-bz2", "ros1-lz4", "sqlite3-file", "sqlite3-message",
                                 "mcap-file", "mcap-chunks-zstd", "mcap-chunks-lz4",
                                 "bare-mcap-chunks-zstd"])
def test_compressed_bags(fmt, standing, baselines, tmp_path, capsys):
    """Compressed recordings map as the uncompressed one, cell for cell: ROS 1 chunks in
    bz2/lz4, rosbag2's zstd per file or per message (sqlite3), per file (MCAP), and MCAP's own
    chunk compression (zstd, lz4; what ``ros2 bag record -s mcap`` writes)."""
    if fmt.startswith("ros1"):
        bag = write_bag2(tmp_path / "bag.bag", standing, ros=1, compression=fmt[5:])
    elif "chunks" in fmt:
        bag = write_bag2(tmp_path / "bag", standing, storage="mcap")
        recompress_mcap(bag / "bag.mcap", tmp_path / "x.mcap", fmt.rsplit("-", 1)[1])
        (tmp_path / "x.mcap").replace(bag / "bag.mcap")
        if fmt.startswith("bare"):
            bag = bag / "bag.mcap"
    else:
        storage, mode = fmt.split("-")
        bag = write_bag2(tmp_path / "bag", standing, storage=storage, compression=mode)
    rc, _out, err = replay(bag, tmp_path / "o", capsys)
    assert rc == 0, err
    assert np.array_equal(score(tmp_path / "o")["occ"], baselines["standing"]["occ"])


def test_mcap_with_per_message_compression(standing, baselines, tmp_path, capsys):
    bag = write_bag2(tmp_path / "bag", standing, storage="mcap", compression="message")
    rc, _out, err = replay(bag, tmp_path / "o", capsys)
    assert rc == 0, err
    assert np.array_equal(score(tmp_path / "o")["occ"], baselines["standing"]["occ"])


def test_motor_in_degrees_is_a_warning_naming_the_value(standing, tmp_path, capsys):
    """JointState positions in degrees (±66.1): a warning that names the value and says
    degrees (the map is wrong, as warned: exit 0)."""
    bag = write_bag2(tmp_path / "bag", standing, joint_map=math.degrees)
    rc, err = replay_alone(bag, tmp_path / "o")
    assert rc == 0, err
    assert "warning" in err and "degrees" in err and "66.0" in err, err


def test_motor_in_degrees_warns_for_every_bag(standing, tmp_path, capsys):
    import warnings

    bag = write_bag2(tmp_path / "bag", standing, joint_map=math.degrees)
    with warnings.catch_warnings():  # not Python's once-a-location registry either
        warnings.simplefilter("always")
        errs = [replay(bag, tmp_path / f"o{i}", capsys)[2] for i in range(2)]
    assert all("degrees" in e for e in errs), errs


@pytest.mark.parametrize("shift", [2 * math.pi, -2 * math.pi])
def test_motor_positions_a_turn_off(shift, standing, baselines, tmp_path, capsys):
    """The joint reporting the sweep a whole turn off (±66° + 360°): the same map."""
    bag = write_bag2(tmp_path / "bag", standing, joint_map=lambda a: a + shift)
    rc, _out, err = replay(bag, tmp_path / "o", capsys)
    assert rc == 0, err
    assert np.array_equal(score(tmp_path / "o")["occ"], baselines["standing"]["occ"])


@pytest.mark.parametrize("rate", [10.0, 50.0])
def test_motor_positions_wrapped_to_0_2pi(rate, standing, tmp_path, capsys):
    """A sweep joint reported in [0, 2π) (−0.5 rad as 5.78) maps as the same bag with the
    positions unwrapped, cell for cell (it was interpolated across the wrap through π: the
    box face 1.00 → 0.60, 3 ghosts at 10 Hz, 11 at 50 Hz, silently)."""
    ref = _quiet_replay(write_bag2(tmp_path / "ref", standing, joint_rate=rate),
                        tmp_path / "o_ref")
    bag = write_bag2(tmp_path / "bag", standing, joint_map=lambda a: a % (2 * math.pi),
                     joint_rate=rate)
    rc, _out, err = replay(bag, tmp_path / "o", capsys)
    assert rc == 0, err
    s = score(tmp_path / "o")
    assert "warning" not in err, err
    assert_right(s, "wrapped to [0, 2π)")
    assert np.array_equal(s["occ"], ref["occ"])


@pytest.mark.parametrize("wrap", [
    "(-pi,pi]", "[0,2pi)"])
def test_continuous_motor_wrapped(wrap, omni_config, tmp_path, capsys):
    """OMNI (continuous rotation, 7 s: a turn and a bit): positions wrapped to (−π, π] or
    [0, 2π) map as the unbounded ones, cell for cell. (The [0, 2π) wrap comes at 6.67 s:
    only the last 3 scans are after it.)"""
    robot = make_robot(duration=7.0, config=omni_config)
    f = ((lambda a: (a + math.pi) % (2 * math.pi) - math.pi) if wrap == "(-pi,pi]"
         else (lambda a: a % (2 * math.pi)))
    s0 = _quiet_replay(write_bag2(tmp_path / "b0", robot), tmp_path / "o0", omni_config)
    s = _quiet_replay(write_bag2(tmp_path / "b1", robot, joint_map=f), tmp_path / "o1",
                      omni_config)
    assert np.array_equal(s["occ"], s0["occ"])
    assert s["ghosts"] == 0


def test_continuous_motor_after_two_turns_is_not_called_degrees(omni_config, tmp_path, capsys):
    robot = make_robot(duration=7.0, config=omni_config)
    bag = write_bag2(tmp_path / "bag", robot, joint_map=lambda a: a + 4 * math.pi)
    rc, err = replay_alone(bag, tmp_path / "o", omni_config)
    assert rc == 0, err
    assert "degrees" not in err, err


def test_scans_stamped_at_the_last_beam(driving, tmp_path, capsys):
    """Scans stamped at their last beam (some drivers), received 5 ms after it: a warning
    (the map was wrong unsaid: every beam's motor angle 67 ms late, 13 ghost cells)."""
    bag = write_bag2(tmp_path / "bag", driving, stamp_at="last", receipt=True)
    rc, _out, err = replay(bag, tmp_path / "o", capsys)
    assert rc == 0, err
    assert "warning" in err and "stamped at their last beam" in err, err
    # the same robot stamped at the first beam, received as a recorder does: nothing said
    clean = write_bag2(tmp_path / "clean", driving, receipt=True)
    rc, _out, err = replay(clean, tmp_path / "o2", capsys)
    assert rc == 0 and "warning" not in err, err
    assert_right(score(tmp_path / "o2"), "first-beam stamps, true receive times")


@pytest.mark.parametrize("offset", [0.05, 1.0, -0.2])
def test_joint_clock_offset_from_the_laser(offset, driving, tmp_path, capsys):
    """JointState stamps on a clock 0.05–1 s off the laser's, the receive times true: a
    warning (the motor angles were taken at the wrong time unsaid: +1 s, 68 ghost cells)."""
    bag = write_bag2(tmp_path / "bag", driving, joint_offset=offset, receipt=True)
    rc, _out, err = replay(bag, tmp_path / "o", capsys)
    assert rc == 0, err
    assert "warning" in err and "clock looks off the laser's" in err, err
    said = float(re.search(r"by about ([+-][0-9.]+) s", err).group(1))
    assert said == pytest.approx(offset, abs=0.01), err  # (less the 4 ms transport gap)


@pytest.mark.parametrize("scan_delay", [0.0375, 0.15])
def test_a_laser_whose_scans_arrive_late_is_no_motor_clock_offset(scan_delay, driving,
                                                                  tmp_path, capsys):
    """A URG's scan reaches the bag the rest of its mirror's turn after its last beam, and more
    over a slow serial line (37.5 ms, 150 ms), while the motor's samples arrive within a
    millisecond: the clocks agree, so nothing is said (37.5 ms was said to be a motor clock
    0.036 s off, from a round of outsider tests on batch)."""
    bag = write_bag2(tmp_path / "bag", driving, receipt=True, scan_delay=scan_delay)
    rc, _out, err = replay(bag, tmp_path / "o", capsys)
    assert rc == 0 and "warning" not in err, err
    # a motor clock 50 ms ahead is still said, and by about as much, behind such a laser
    bag = write_bag2(tmp_path / "off", driving, receipt=True, scan_delay=scan_delay,
                     joint_offset=0.05)
    rc, _out, err = replay(bag, tmp_path / "o2", capsys)
    assert rc == 0 and "clock looks off the laser's" in err, err
    said = float(re.search(r"by about ([+-][0-9.]+) s", err).group(1))
    assert said == pytest.approx(0.05, abs=0.01), err


def test_joint_clock_far_off_with_true_receive_times(driving, tmp_path, capsys):
    bag = write_bag2(tmp_path / "bag", driving, joint_offset=100.0, receipt=True)
    rc, _out, err = replay(bag, tmp_path / "o", capsys)
    assert rc == 0, err
    assert "warning" in err and "/joint_states" in err, err
    assert_right(score(tmp_path / "o"), "joint clock 100 s off, timed by receipt")


def test_batch_manifest_two_bags_and_a_bad_one(standing, driving, tmp_path, capsys):
    """``baywindow batch --manifest``: a standing ROS 2 MCAP bag and a driving ROS 1 bag
    (odometry starting at x = −0.5 m), both placed by their initial pose in a map frame where
    the scene's origin is at (1, 2, 0.5 rad), and a truncated bag: exit 3, one line per
    recording, the bad one skipped with its reason, the merged map right where the poses put
    it."""
    pytest.importorskip("distributed")
    tx, ty, th = 1.0, 2.0, 0.5
    start = (tx - 0.5 * math.cos(th), ty - 0.5 * math.sin(th), th)  # (−0.5, 0, 0) in map
    write_bag2(tmp_path / "stand", standing, storage="mcap")
    write_bag2(tmp_path / "drive.bag", driving, ros=1)
    (tmp_path / "cut.bag").write_bytes((tmp_path / "drive.bag").read_bytes()[:5000])
    (tmp_path / "fleet.yaml").write_text(
        "recordings:\n"
        f"  - path: stand\n    initial_pose: [{tx}, {ty}, {th}]\n"
        f"  - path: drive.bag\n    initial_pose: [{start[0]!r}, {start[1]!r}, {th}]\n"
        "  - path: cut.bag\n    initial_pose: [0, 0, 0]\n")
    capsys.readouterr()
    rc = main(["batch", "--manifest", str(tmp_path / "fleet.yaml"), "--config", CONFIG_YAML,
               "--out", str(tmp_path / "o"), "--no-progress", "--workers", "1"])
    cap = capsys.readouterr()
    text = cap.out + cap.err
    assert rc == 3, text
    assert "merged 2 of 3 recordings" in text, text
    assert "skipped cut.bag" in text and "cannot open the bag" in text, text
    assert "stand: 60 scans" in text and "drive.bag: 60 scans" in text, text
    assert_right(score(tmp_path / "o", map_odom=(tx, ty, th)), "batch, merged")
