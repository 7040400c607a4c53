"""Issue 18, item 3: odometry in `baywindow run`. A sender streams `t x y yaw` lines over UDP
that drive the emulated robot 5 m through the simulated room; the global map `run` writes
shows the walls where the simulator's own run of the same drive has them."""

import math
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from baywindow import Config, Mapper, Pose2D
from baywindow.grids.tiles import CellBox
from baywindow.io import load_map
from baywindow.live import StreamOdometry, UdpOdometry, open_odometry
from baywindow.sim import URG04LX, Path, Simulation, closed_room

CFG = Config.from_dict({"sensor": {"mount_z": 0.4}})
# a moving robot integrates after every scan (global_map.integrate_every's guidance)
MOVING = Config.from_dict({"sensor": {"mount_z": 0.4}, "global_map": {"integrate_every": 0.0}})
# 5 m along the room's south side, after a second standing, at 0.5 m/s
DRIVE = Path([("forward", 5.0)], start=Pose2D(-2.0, -1.0, 0.0), speed=0.5, wait=1.0)
DURATION = 12.0


def send_drive(port: int, path: Path, until: float, rate: float = 50.0) -> int:
    """The sender of docs/odometry.md, with the simulated path as the robot's odometry and
    the run's clock (seconds since the first scan): a few lines per datagram."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    times = np.arange(0.0, until + 1.0, 1.0 / rate)
    poses = path.pose(times)
    lines = [f"{t:.4f} {x:.6f} {y:.6f} {yaw:.6f}" for t, (x, y, yaw) in zip(times, poses,
                                                                           strict=True)]
    for k in range(0, len(lines), 5):
        sock.sendto(("\n".join(lines[k:k + 5]) + "\n").encode(), ("127.0.0.1", port))
        time.sleep(0.001)
    sock.close()
    return len(lines)


def free_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def test_run_emulate_with_udp_odometry_maps_a_5_m_drive_like_the_simulator(tmp_path):
    port = free_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "baywindow.cli", "run", "--emulate", "--odometry",
         f"udp://127.0.0.1:{port}?wait=5", "--duration", str(DURATION),
         "--integrate-every", "0", "--no-progress", "--out", str(tmp_path)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    err_lines = []
    for line in proc.stderr:  # the sender starts once `run` listens
        err_lines.append(line)
        if "listening on" in line:
            break
    drain = threading.Thread(target=lambda: err_lines.extend(proc.stderr), daemon=True)
    drain.start()
    sent = send_drive(port, DRIVE, DURATION)
    out, _ = proc.communicate(timeout=600)
    drain.join(timeout=5)
    err = "".join(err_lines)
    assert proc.returncode == 0, err
    assert "Traceback" not in err
    assert f"odometry: {sent} samples" in out  # every line arrived and was used
    assert f"{int(DURATION * 10) + 1} scans" in out

    live_map = load_map(tmp_path / "global_map.npz")
    box = CellBox.around(-4.0, -5.0, 6.0, 5.0, live_map.resolution)  # the room, and around
    live = live_map.occupancy(box)
    sim = Simulation(closed_room(), MOVING, DRIVE, sensor=URG04LX(noise=0.01))
    m = Mapper(MOVING)
    for f in sim.frames(DURATION + 0.1):
        m.process(f.scan, (f.motor_angles[0], f.motor_angles[-1]), f.odom_first, f.odom_last)
    m.integrate()
    own = m.global_map.occupancy(box)
    both = (own >= 0) & (live >= 0)
    assert both.sum() > 300
    assert (own[both] == live[both]).mean() >= 0.9
    a, b = (own == 100) & both, (live == 100) & both
    assert (a & b).sum() / (a | b).sum() >= 0.7
    # the east wall (x 5.0–5.1) is 7 m from the start, out of the URG's 5.6 m: only a robot
    # that really drove sees it
    east = np.array([(5.05, y) for y in np.arange(-2.5, 0.6, 0.2)])
    assert (live_map.occupancy_at(east) == 100).sum() >= 6
    standing = Simulation(closed_room(), CFG, Path(start=DRIVE.start),
                          sensor=URG04LX(noise=0.01))
    ms = Mapper(CFG)
    for f in standing.frames(3.0):
        ms.process(f.scan, (f.motor_angles[0], f.motor_angles[-1]), f.odom_first, f.odom_last)
    ms.integrate()
    assert (ms.global_map.occupancy_at(east) == 100).sum() == 0


def test_stream_odometry_interpolates_at_the_beams_and_holds_the_ends():
    src = StreamOdometry(clock="run", wait=0.0)
    for t, p in [(0.2, Pose2D(1.0, 0.0, 0.5)), (0.0, Pose2D(0.0, 0.0, 0.0)),
                 (0.1, Pose2D(0.5, 0.2, 0.25)), (0.1, Pose2D(9.0, 9.0, 0.0))]:
        src.feed(t, p)  # out of order; the repeated time is dropped
    assert src.samples == 3
    assert src(1000.0) == Pose2D(0.0, 0.0, 0.0)  # the first query is t = 0 of the run clock
    p = src(1000.05)
    assert p.x == pytest.approx(0.25) and p.y == pytest.approx(0.1) and p.yaw == pytest.approx(
        0.125)
    assert src(1000.1) == Pose2D(0.5, 0.2, 0.25)  # a sample comes back exactly
    assert src(1000.6) == Pose2D(1.0, 0.0, 0.5) and src.late == 1  # held, 0.4 s past
    with pytest.warns(UserWarning, match="newest sample is 0.80 s old"):
        assert src(1001.0) is None  # more than hold = 0.5 s past: no pose
    assert src.stale == 1
    src.feed(0.3, Pose2D(1.0, 0.0, math.pi - 0.1))
    src.feed(0.4, Pose2D(1.0, 0.0, -math.pi + 0.1))
    assert abs(abs(src.pose(0.35).yaw) - math.pi) < 1e-9  # the shorter arc across ±π


def test_udp_odometry_receives_lines_and_counts_bad_ones():
    src = open_odometry("udp://127.0.0.1:0?clock=host&wait=2")
    assert isinstance(src, UdpOdometry) and src.clock == "host"
    with src:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.sendto(b"# a comment\n10.0 1 2 0.1\n10.5 2 2 0.1\nnot numbers\n", src.address)
        p = src(10.25)  # waits for the datagram
        assert p.x == pytest.approx(1.5) and p.y == pytest.approx(2.0)
        s.close()
        assert src.bad == 1 and src.samples == 2 and "1 lines" in src.summary()


@pytest.mark.parametrize(("url", "why"), [("tcp://h:1", "expected udp"),
                                          ("udp://127.0.0.1", "udp://HOST:PORT"),
                                          ("udp://127.0.0.1:1?speed=2", "unknown option"),
                                          ("udp://127.0.0.1:1?wait=-1", "wait")])
def test_bad_odometry_urls_say_what_is_wrong(url, why):
    from baywindow.live import OdometryError

    with pytest.raises(OdometryError, match=why):
        open_odometry(url)
