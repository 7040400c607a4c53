"""The `baywindow` command: the demo runs end to end and bad configurations exit with 2."""

import json
import subprocess
import sys

import numpy as np
import yaml

from baywindow import Config, GlobalElevationMap, Pose2D, SlidingBayWindowMap
from baywindow.cli import main
from baywindow.synthetic import default_room, sequential_cloud
from maphelpers import layer_at, occ_at


def test_demo_writes_pictures_maps_and_metrics(capsys, tmp_path):
    assert main(["demo", "ceiling", "--quick", "--no-progress", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "| ceiling | ceiling_threshold 0.6 m |" in out and "under_table_occupied" in out
    records = json.loads((tmp_path / "metrics.json").read_text())
    assert [r["setting"] for r in records] == ["ceiling_threshold 0.6 m",
                                               "ceiling_threshold 1 m"]
    for r in records:
        for key in ("surface_rms_res", "coverage", "occupancy_iou", "false_occupied"):
            assert key in r
    folder = tmp_path / "ceiling" / "ceiling-threshold-0-6-m"
    for name in ("local.png", "global.png", "occupancy.pgm", "occupancy.yaml", "metrics.json"):
        assert (folder / name).stat().st_size > 0, name
    assert (folder / "local.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    meta = yaml.safe_load((folder / "occupancy.yaml").read_text())
    assert meta["image"] == "occupancy.pgm" and meta["free_thresh"] < 50 / 255
    pgm = (folder / "occupancy.pgm").read_bytes()
    _, w, h, _, _ = pgm.split(maxsplit=4)
    header = b"P5\n%d %d\n255\n" % (int(w), int(h))
    assert pgm.startswith(header)
    pixels = np.frombuffer(pgm[len(header):], dtype=np.uint8)
    assert set(np.unique(pixels)) <= {0, 205, 254} and len(pixels) == int(w) * int(h)
    # the image covers what the run mapped: the open place's table and people, a few metres
    assert int(w) >= 20 and int(h) >= 20


def test_demo_rejects_an_unknown_scenario(capsys, tmp_path):
    assert main(["demo", "parking", "--out", str(tmp_path)]) == 2
    assert "parking" in capsys.readouterr().err


def test_sequential_cloud_maps_the_room():
    """The synthetic room seen by a swept scanner: the crate in front of the robot
    (x 3.0–3.6, y 0.3–0.9, 0.8 m high) is occupied, the way to it free (the window's field of
    view: a cloud without its scans cannot clear by the fans' rays)."""
    cfg = Config.from_dict({"sensor": {"mount_z": 0.4}, "global_map": {"clearing": "window"}})
    bay = SlidingBayWindowMap(cfg.local_map)
    bay.insert(sequential_cloud(100_000, cfg, noise=0.0))
    g = GlobalElevationMap(cfg.global_map)
    g.integrate(bay, Pose2D())
    assert occ_at(g, 3.0, 0.6) == 100
    assert 0.7 < layer_at(g, "floor", 3.0, 0.6) <= 0.8 + 1e-3
    assert occ_at(g, 1.0, 0.0) == 0
    # every mapped point lies on a surface of the room (walls, floor, ceiling or a box face);
    # the layers keep positions to about 1e-5 r (1 + range) across the pane, 0.1 mm is ample,
    # and heights to one step of the int8 row residual, r/254 (0.39 mm at 10 cm)
    assert np.all(default_room().distance_to_surface(bay.to_points())
                  < 1e-4 + bay.resolution / 254)


def test_config_verb_round_trips(capsys, tmp_path):
    assert main(["config"]) == 0
    assert Config.from_dict(yaml.safe_load(capsys.readouterr().out)) == Config()


def test_bad_config_exits_2_with_a_one_line_message(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("local_map:\n  map_angle: 2\n")
    res = subprocess.run([sys.executable, "-m", "baywindow.cli", "config", "--config", str(bad)],
                         capture_output=True, text=True, check=False)
    assert res.returncode == 2
    assert res.stderr.strip().count("\n") == 0
    assert "local_map.map_angle = 2.0" in res.stderr and "bad.yaml" in res.stderr
