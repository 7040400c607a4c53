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
