"""Replay's reading of /tf and /tf_static and of motor stamps (io/bag.py), by hand: the chain
odom → … → base_link composed, the laser's position through rotated frames, stamps on
another clock."""

import math

import pytest

from baywindow.io.bag import BagReport, _joint_clock, _TfTree


def _q(yaw=0.0, roll=0.0):
    """A quaternion (x, y, z, w): roll about x, then yaw about z (R = Rz · Rx)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (cy * sr, sy * sr, sy * cr, cy * cr)


def test_the_odometry_is_the_chain_through_base_footprint():
    """odom → base_footprint moving, base_footprint → base_link fixed 0.1 m ahead and turned
    by 0.3 rad: each pose is the moving one composed with the fixed one."""
    tf = _TfTree()
    tf.add("base_footprint", "base_link", 0.0, (0.1, 0.0, 0.2, *_q(0.3)), True)
    for k in range(5):
        t = 0.1 * k
        tf.add("odom", "base_footprint", t, (0.5 * t, 0.2 * t, 0.0, *_q(0.4 * t)), False)
    chain = tf.chain("odom", "base_link")
    assert chain == [("odom", "base_footprint"), ("base_footprint", "base_link")]
    ts, poses = tf.planar_track(chain)
    assert ts == pytest.approx([0.0, 0.1, 0.2, 0.3, 0.4])
    for t, (x, y, yaw) in zip(ts, poses, strict=True):
        a = 0.4 * t
        assert x == pytest.approx(0.5 * t + 0.1 * math.cos(a), abs=1e-12)
        assert y == pytest.approx(0.2 * t + 0.1 * math.sin(a), abs=1e-12)
        assert yaw == pytest.approx(a + 0.3, abs=1e-12)


def test_two_moving_transforms_in_the_chain_are_an_error_naming_them():
    tf = _TfTree()
    for k in range(3):
        tf.add("odom", "base_footprint", 0.1 * k, (0.1 * k, 0, 0, *_q()), False)
        tf.add("base_footprint", "base_link", 0.1 * k, (0, 0, 0, *_q(0.1 * k)), False)
    with pytest.raises(ValueError, match=r"2 moving transforms.*base_footprint, base_link"):
        tf.planar_track(tf.chain("odom", "base_link"))


def test_a_second_parent_does_not_replace_the_first():
    tf = _TfTree()
    tf.add("odom", "base_link", 0.0, (1.0, 0, 0, *_q()), False)
    tf.add("base_footprint", "base_link", 0.0, (0.0, 0, 0, *_q()), True)
    assert tf.chain("odom", "base_link") == [("odom", "base_link")]
    assert tf.planar_track(tf.chain("odom", "base_link"))[1] == [(1.0, 0.0, 0.0)]


def test_the_lasers_position_goes_through_rotated_frames():
    """base_link → motor_base 0.3 m up and turned 90° about z; motor_base → laser 0.05 m
    along motor_base's x and tipped on its side (about x): the laser's origin in base_link is
    (0, 0.05, 0.3), whatever the laser's own rotation."""
    tf = _TfTree()
    tf.add("base_link", "motor_base", 0.0, (0.0, 0.0, 0.3, *_q(math.pi / 2)), True)
    tf.add("motor_base", "laser", 0.0, (0.05, 0.0, 0.0, *_q(0.7, roll=-math.pi / 2)), False)
    x, y, z = tf.position(tf.chain("base_link", "laser"))
    assert (x, y, z) == pytest.approx((0.0, 0.05, 0.3), abs=1e-12)


@pytest.mark.parametrize("offset", [0.0, 1.7e9])
def test_motor_stamps_on_another_clock_are_timed_by_receipt(offset):
    """Motor stamps 0 (unstamped), or on a clock 1.7e9 s away from the scans': the receive
    times less the scans' median delay from their last beam to their receipt (5 ms here:
    a scan's 66.5 ms of beams are not a motor sample's delay); stamps on the scans' clock
    stay as they are."""
    scans = [100.0 + 0.1 * k for k in range(20)]
    ends = [t + 0.0665 for t in scans]
    scans_r = [t + 0.005 for t in ends]
    true = [100.0 + 0.02 * k for k in range(100)]
    joints_r = [t + 0.005 for t in true]
    joints = [0.0] * 100 if offset == 0.0 else [t + offset for t in true]
    rep = BagReport("b")
    got = _joint_clock(rep, "/joint_states", joints, joints_r, scans, ends, scans_r)
    assert got == pytest.approx(true, abs=1e-9)
    assert len(rep.warnings) == 1 and "/joint_states" in rep.warnings[0]
    # a bag whose receive times are its stamps (a synthetic one's): no negative delay
    rep = BagReport("b")
    got = _joint_clock(rep, "/joint_states", [0.0] * 100, true, scans, ends, scans)
    assert got == pytest.approx(true, abs=1e-9)
    rep = BagReport("b")
    assert _joint_clock(rep, "/joint_states", true, joints_r, scans, ends, scans_r) == true
    assert rep.warnings == []


@pytest.mark.parametrize("mounting", ["vertical", "horizontal"])
def test_a_recorded_bag_places_its_scans_through_tf_as_the_mapper_does(tmp_path, mounting):
    """With ``sensor``, write_bag records the mount as a robot's robot_state_publisher would
    (``base_link → laser_mount`` static, ``laser_mount → laser`` at each motor sample): a ROS
    tool that composes those transforms (by hand here, read with rosbags' own reader) puts
    each scan's first and last beams where :func:`baywindow.scan.scan_to_points` does; and a
    replay whose configuration says another mount is warned."""
    import numpy as np

    pytest.importorskip("rosbags")
    from rosbags.highlevel import AnyReader

    from baywindow import LaserScan, Pose2D, SensorConfig
    from baywindow.io.bag import read_bag, write_bag
    from baywindow.scan import scan_to_points

    sensor = SensorConfig(mount_x=0.12, mount_y=-0.05, mount_z=0.41, mounting=mounting)
    rng = np.random.default_rng(7)
    frames = []
    for k in range(4):
        ranges = rng.uniform(0.5, 4.0, 682)
        scan = LaserScan(ranges=ranges, angle_min=-2.0862, angle_increment=0.00613592,
                         time_increment=0.1 / 1024, scan_time=0.1, range_min=0.02,
                         range_max=5.6, stamp=10.0 + 0.1 * k)
        m0, m1 = -0.9 + 0.3 * k, -0.9 + 0.3 * k + 0.05
        frames.append((scan, (m0, m1), Pose2D(0.1 * k, 0, 0), Pose2D(0.1 * k + 0.01, 0, 0)))
    bag = write_bag(tmp_path / "b", frames, sensor=sensor)

    static, moving = {}, {}
    scans = []
    with AnyReader([bag]) as reader:
        for conn, _t, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic in ("/tf", "/tf_static"):
                for tr in msg.transforms:
                    stamp = tr.header.stamp.sec + 1e-9 * tr.header.stamp.nanosec
                    key = (tr.header.frame_id, tr.child_frame_id)
                    v, q = tr.transform.translation, tr.transform.rotation
                    value = ((v.x, v.y, v.z), (q.x, q.y, q.z, q.w))
                    if conn.topic == "/tf_static":
                        static[key] = value
                    else:
                        moving.setdefault(key, []).append((stamp, value))
            elif conn.topic == "/scan":
                scans.append(msg)
    assert set(static) == {("base_link", "laser_mount")}
    assert set(moving) == {("laser_mount", "laser")}
    mount_t, mount_q = static[("base_link", "laser_mount")]
    assert mount_t == pytest.approx((0.12, -0.05, 0.41)) and mount_q == (0, 0, 0, 1)

    def rotate(q, v):
        x, y, z, w = q
        u = np.array([x, y, z])
        v = np.asarray(v, float)
        return v + 2 * w * np.cross(u, v) + 2 * np.cross(u, np.cross(u, v))

    samples = moving[("laser_mount", "laser")]
    assert len(samples) == 2 * len(frames)
    for k, ((scan, (m0, m1), _o0, _o1), msg) in enumerate(zip(frames, scans, strict=True)):
        ours = scan_to_points(scan, sensor, m0, m1)  # every beam valid: one point a beam
        for beam, (_stamp, (_t, q)) in ((0, samples[2 * k]), (681, samples[2 * k + 1])):
            a = msg.angle_min + beam * msg.angle_increment
            r = float(msg.ranges[beam])
            in_laser = (r * math.cos(a), r * math.sin(a), 0.0)
            by_tf = np.asarray(mount_t) + rotate(q, in_laser)
            assert by_tf == pytest.approx(ours[beam], abs=1e-4), (k, beam)

    report = BagReport(str(bag))
    assert len(list(read_bag(bag, mount=(0.0, 0.0, 0.0), report=report))) == len(frames)
    assert any("'laser'" in w and "0.410" in w for w in report.warnings), report.warnings
    report = BagReport(str(bag))
    assert len(list(read_bag(bag, mount=(0.12, -0.05, 0.41), report=report))) == len(frames)
    assert not any("mount" in w for w in report.warnings), report.warnings
