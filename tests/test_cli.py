"""The `baywindow` command: the demo runs end to end and bad configurations exit with 2."""

import subprocess
import sys

import numpy as np
import yaml

from baywindow import Config, GlobalElevationMap, Pose2D, SlidingBayWindowMap
from baywindow.cli import main
from baywindow.synthetic import default_room, synthetic_cloud


def test_demo_prints_a_summary(capsys):
    assert main(["demo", "--noise", "0"]) == 0
    out = capsys.readouterr().out
    assert "bay window       3 × 31 × 31 cells at 0.1 m" in out
    assert "occupied" in out and "R" in out


def test_demo_map_matches_the_room():
    """The synthetic room seen through the real scan conversion: the crate in front of the
    robot (x 3.0–3.6, y 0.3–0.9, 0.8 m high) is occupied, the way to it free."""
    cfg = Config()
    bay = SlidingBayWindowMap(cfg.local_map)
    bay.insert(synthetic_cloud(cfg, noise=0.0))
    g = GlobalElevationMap(cfg.global_map)
    g.integrate(bay, Pose2D())
    occ = g.occupancy()
    assert occ[g.cell_of(3.0, 0.6)] == 100
    assert 0.7 < g.floor[g.cell_of(3.0, 0.6)] <= 0.8 + 1e-3
    assert occ[g.cell_of(1.0, 0.0)] == 0
    room = default_room()
    pts = bay.to_points()
    # every mapped point lies on a surface of the room (walls, floor, ceiling or a box face)
    lo, hi = np.array(room.walls.lo), np.array(room.walls.hi)
    on_wall = np.any(np.isclose(pts, lo, atol=1e-6) | np.isclose(pts, hi, atol=1e-6), axis=1)
    on_box = np.zeros(len(pts), dtype=bool)
    for b in room.obstacles:
        blo, bhi = np.array(b.lo) - 1e-6, np.array(b.hi) + 1e-6
        inside = np.all((pts >= blo) & (pts <= bhi), axis=1)
        on_face = np.any(np.isclose(pts, blo + 1e-6, atol=1e-5)
                         | np.isclose(pts, bhi - 1e-6, atol=1e-5), axis=1)
        on_box |= inside & on_face
    assert np.all(on_wall | on_box)


def test_config_verb_round_trips(capsys, tmp_path):
    assert main(["config"]) == 0
    assert Config.from_dict(yaml.safe_load(capsys.readouterr().out)) == Config()


def test_bad_config_exits_2_with_a_one_line_message(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("local_map:\n  map_angle: 2\n")
    res = subprocess.run([sys.executable, "-m", "baywindow.cli", "demo", "--config", str(bad)],
                         capture_output=True, text=True, check=False)
    assert res.returncode == 2
    assert res.stderr.strip().count("\n") == 0
    assert "local_map.map_angle = 2.0" in res.stderr and "bad.yaml" in res.stderr
