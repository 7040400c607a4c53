"""Issue 18, item 1: replay never maps with the wrong joint or invented odometry. A joint that
is not in the bag is an error listing the bag's joints; missing odometry is an error unless
the robot is declared standing."""

import subprocess
import sys

import pytest

from baywindow import Config, Mapper, Pose2D
from baywindow.io import load_map, maps_equal
from baywindow.io.bag import BagError, read_bag, ros_roundtrip, write_bag
from baywindow.sim import URG04LX, Path, Simulation, closed_room

CFG = Config.from_dict({"sensor": {"mount_z": 0.4}})


def frames(seconds=2.0, path=None):
    path = path or Path([("forward", 0.3)], speed=0.3, wait=0.3)
    sim = Simulation(closed_room(), CFG, path, sensor=URG04LX(noise=0.01), seed=5)
    return [(f.scan, f.motor_angles, f.odom_first, f.odom_last) for f in sim.frames(seconds)]


def cli(*args):
    return subprocess.run([sys.executable, "-m", "baywindow.cli", *args], capture_output=True,
                          text=True, check=False, timeout=300)


def direct(frs, standing=False):
    m = Mapper(CFG)
    for scan, motor, o0, o1 in frs:
        s, _, _, p0, p1 = ros_roundtrip(scan, o0, o1)
        if standing:
            p0 = p1 = Pose2D()
        m.process(s, (float(motor[0]), float(motor[-1])), p0, p1)
    m.integrate()
    return m


def test_a_joint_name_that_is_not_in_the_bag_is_an_error_listing_the_joints(tmp_path):
    bag = write_bag(tmp_path / "run", frames(1.0))
    cfg = tmp_path / "c.yaml"
    CFG.to_yaml(cfg)
    res = cli("replay", str(bag), "--joint-name", "tilt_motor", "--config", str(cfg),
              "--out", str(tmp_path / "out"), "--no-progress")
    assert res.returncode == 2, res.stdout  # it mapped the first joint, exit 0
    line = res.stderr.strip()
    assert "\n" not in line and "'tilt_motor'" in line and "joints in the bag: sweep_motor" in line
    assert "--joint-name" in line and not (tmp_path / "out" / "global_map.npz").exists()


def test_wheels_listed_first_never_become_the_motor(tmp_path):
    frs = frames()
    wheels = ("wheel_left_joint", "wheel_right_joint")
    only_wheels = write_bag(tmp_path / "wheels", frs, joint_name="caster_joint",
                            other_joints=wheels)
    with pytest.raises(BagError, match=r"no joint 'sweep_motor' on /joint_states \(joints in "
                                       r"the bag: wheel_left_joint, wheel_right_joint, "
                                       r"caster_joint\)"):
        list(read_bag(only_wheels))
    both = write_bag(tmp_path / "both", frs, other_joints=wheels)
    m = Mapper(CFG)
    for scan, motor, o0, o1 in read_bag(both):
        m.process(scan, motor, o0, o1)
    m.integrate()
    ref = direct(frs)
    assert maps_equal(m.global_map, ref.global_map) and maps_equal(m.local, ref.local)
    assert (m.global_map.occupancy() == 100).sum() > 20


def test_missing_odometry_is_an_error_unless_standing(tmp_path):
    frs = frames(1.5, path=Path())  # the robot really stands
    bag = write_bag(tmp_path / "still", frs, odometry=False)
    with pytest.raises(BagError, match=r"no odometry.*--odom-topic, or --standing"):
        list(read_bag(bag))
    cfg = tmp_path / "c.yaml"
    CFG.to_yaml(cfg)
    res = cli("replay", str(bag), "--config", str(cfg), "--out", str(tmp_path / "o1"),
              "--no-progress")
    assert res.returncode == 2 and "--standing" in res.stderr and "\n" not in res.stderr.strip()
    res = cli("replay", str(bag), "--standing", "--config", str(cfg), "--out",
              str(tmp_path / "o2"), "--no-progress")
    assert res.returncode == 0, res.stderr
    assert "standing still (--standing)" in res.stdout
    got = load_map(tmp_path / "o2" / "global_map.npz")
    assert maps_equal(got, direct(frs, standing=True).global_map)


def test_a_missing_joint_topic_lists_the_topics(tmp_path):
    bag = write_bag(tmp_path / "run", frames(0.5), joint_topic="/motor")
    with pytest.raises(BagError, match=r"topic /joint_states is not in the bag \(topics: "
                                       r"/motor, /odom, /scan\)"):
        list(read_bag(bag))
