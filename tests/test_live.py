"""The live loop against the emulators: `baywindow run --emulate` for 30 s of emulated time
maps the emulated scene as the simulator does."""

import subprocess
import sys

from baywindow import Config, Mapper
from baywindow.grids.tiles import CellBox
from baywindow.io import load_map
from baywindow.sim import URG04LX, Simulation, closed_room


def test_run_emulate_maps_the_scene_like_the_simulator(tmp_path):
    res = subprocess.run([sys.executable, "-m", "baywindow.cli", "run", "--emulate",
                          "--duration", "30", "--out", str(tmp_path)],
                         capture_output=True, text=True, check=False, timeout=300)
    assert res.returncode == 0, res.stderr
    assert "301 scans" in res.stdout
    live_map = load_map(tmp_path / "global_map.npz")
    box = CellBox.around(-4.0, -5.0, 6.0, 5.0, live_map.resolution)  # the room, and around
    live = live_map.occupancy(box)
    cfg = Config.from_dict({"sensor": {"mount_z": 0.4}})
    sim = Simulation(closed_room(), cfg, sensor=URG04LX(noise=0.01))
    m = Mapper(cfg)
    for f in sim.frames(30.0):
        m.process(f.scan, (f.motor_angles[0], f.motor_angles[-1]), f.odom_first, f.odom_last)
    m.integrate()
    own = m.global_map.occupancy(box)
    both = (own >= 0) & (live >= 0)
    assert both.sum() > 150  # the field of view only clears between samples the window holds
    assert (own[both] == live[both]).mean() >= 0.9
    a, b = (own == 100) & both, (live == 100) & both
    assert (a & b).sum() / (a | b).sum() >= 0.7
    for name in ("occupancy.pgm", "local_map.npz", "local.pcd"):
        assert (tmp_path / name).stat().st_size > 0


def test_run_without_devices_says_what_it_needs(tmp_path):
    res = subprocess.run([sys.executable, "-m", "baywindow.cli", "run", "--out", str(tmp_path)],
                         capture_output=True, text=True, check=False)
    assert res.returncode == 2 and "--hokuyo" in res.stderr


def test_examples_run_against_the_emulators(tmp_path):
    from pathlib import Path

    ex = Path(__file__).resolve().parents[1] / "examples"
    res = subprocess.run([sys.executable, str(ex / "sweep_motor.py"), "--emulate", "--seconds",
                          "2"], capture_output=True, text=True, check=False, timeout=120)
    assert res.returncode == 0 and "target" in res.stdout, res.stderr
    res = subprocess.run([sys.executable, str(ex / "live_mapping.py"), "--emulate", "--seconds",
                          "3", "--out", str(tmp_path)], capture_output=True, text=True,
                         check=False, timeout=120)
    assert res.returncode == 0, res.stderr
    assert "occupied cells" in res.stdout and (tmp_path / "global_map.npz").exists()
