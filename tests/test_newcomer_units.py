"""Issue 18, items 2, 4 and 5: unit mistakes draw a UnitWarning naming the likely mistake, the
default configuration ships with the package, and the default file documents every key."""

import math
import warnings
from pathlib import Path

import numpy as np
import pytest
import yaml

import baywindow
from baywindow import Config, LaserScan, Mapper, Pose2D, SensorConfig, scan_to_points

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(autouse=True)
def fresh_warnings():
    """Once-per-cause warnings show again in every test."""
    from baywindow import config

    reset = getattr(config, "reset_unit_warnings", None)
    if reset is not None:
        reset()
    yield


def unit_warnings(record):
    cls = getattr(baywindow, "UnitWarning", None)
    assert cls is not None, "baywindow.UnitWarning is missing"
    return [str(w.message) for w in record if issubclass(w.category, cls)]


def scan(ranges, stamp=0.0):
    return LaserScan(ranges=np.asarray(ranges, dtype=float), angle_min=-2.0,
                     angle_increment=0.01, time_increment=1e-4, range_min=0.02,
                     range_max=5.6, stamp=stamp)


def test_limits_in_radians_in_the_degree_section_warn():
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        Config.from_dict({"motor": {"mode": "SET", "ang_max": 1.57, "ang_min": -1.57}})
    msgs = unit_warnings(rec)
    assert len(msgs) == 2 and "motor.ang_max = 1.57" in msgs[0] and "radians" in msgs[0]
    assert "90.0°" in msgs[0] and "motor.ang_min = -1.57" in msgs[1]


def test_limits_outside_mode_set_say_they_are_ignored():
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        Config.from_dict({"motor": {"ang_max": 1.57}})  # V_WINDOW
    msgs = unit_warnings(rec)
    assert len(msgs) == 1 and "mode SET only" in msgs[0]


def test_mount_in_centimetres_warns():
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        Config.from_dict({"sensor": {"mount_z": 40}})
        SensorConfig(mount_x=-250.0)
    msgs = unit_warnings(rec)
    assert len(msgs) == 2
    assert "sensor.mount_z = 40.0" in msgs[0] and "centimetres (0.4 m)" in msgs[0]
    assert "sensor.mount_x = -250.0" in msgs[1]


def test_pose_yaw_in_degrees_warns_once():
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        Pose2D(0, 0, 90)
        Pose2D(0, 0, 45)  # the same cause: not again
    msgs = unit_warnings(rec)
    assert len(msgs) == 1 and "Pose2D.yaw = 90.0" in msgs[0] and "degrees" in msgs[0]


def test_motor_angles_in_degrees_warn_once():
    s = scan(np.full(50, 2.0))
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        scan_to_points(s, SensorConfig(), 30.0, 35.0)
        scan_to_points(s, SensorConfig(), np.full(50, 40.0))
    msgs = unit_warnings(rec)
    assert len(msgs) == 1 and "motor angle" in msgs[0] and "degrees" in msgs[0]


def test_ranges_in_millimetres_warn_once_per_run():
    cfg = Config()
    m = Mapper(cfg)
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        for k in range(3):
            m.process(scan(np.full(50, 3000.0), stamp=0.1 * k), (0.0, 0.1), Pose2D(), Pose2D())
    msgs = unit_warnings(rec)
    assert len(msgs) == 1 and "range_max = 5.6 m" in msgs[0] and "millimetres" in msgs[0]


def test_sane_values_draw_no_warning():
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        cfg = Config.from_dict({"sensor": {"mount_z": 0.4, "mount_x": 0.1},
                                "motor": {"mode": "OMNI"}})
        Pose2D(1.0, 2.0, -math.pi)
        s = scan(np.concatenate([np.full(25, 3.0), np.zeros(25)]))
        scan_to_points(s, cfg.sensor, 0.0, 2 * math.pi)  # OMNI reaches 2π
        scan_to_points(scan(np.zeros(50)), cfg.sensor, 0.0)  # no echo at all
    assert unit_warnings(rec) == []


def test_the_default_configuration_ships_with_the_package(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # no examples/ here
    cfg = Config.default()
    assert cfg == Config()
    shipped = Path(baywindow.__file__).parent / "data" / "default.yaml"
    assert shipped.read_text() == (ROOT / "examples" / "config" / "default.yaml").read_text()


def test_the_default_file_has_every_key_and_the_notes():
    text = (ROOT / "examples" / "config" / "default.yaml").read_text()
    raw = yaml.safe_load(text)
    for section, keys in Config().to_dict().items():
        assert set(raw[section]) == set(keys), section  # gap_repair was missing
    lines = {ln.split(":")[0].strip(): ln for ln in text.splitlines() if ":" in ln}
    assert "FRACTION" in lines["map_angle"] and "metres" not in lines["map_angle"].split("#")[0]
    assert "SET ONLY" in lines["ang_max"] and "SET ONLY" in lines["ang_min"]
    assert "±66.1°" in text  # V_WINDOW's real sweep
    assert "MEASURE YOUR ROBOT" in text and "integrate_every" in text


def test_the_documented_sweep_ranges_are_the_computed_ones():
    from baywindow.motion.sweep import sweep_limits

    lo, hi = (math.degrees(v) for v in sweep_limits(Config()))
    assert f"±{hi:.1f}°" == "±66.1°" and lo == pytest.approx(-hi)
    h = Config.from_dict({"motor": {"mode": "H_WINDOW"}, "sensor": {"mounting": "horizontal"}})
    lo, hi = (math.degrees(v) for v in sweep_limits(h))
    doc = baywindow.MotorConfig.__doc__
    assert f"{lo:.1f}°".replace("-", "−") in doc and f"+{hi:.1f}°" in doc
    assert "±66.1°" in doc and "SET only" in doc


def test_integrate_every_is_configured_and_used_by_the_mapper():
    cfg = Config.from_dict({"global_map": {"integrate_every": 0.0}})
    assert Mapper(cfg).integrate_every == 0.0
    assert Mapper(Config()).integrate_every == 0.5
    assert Mapper(cfg, integrate_every=2.0).integrate_every == 2.0
    assert "moving robot" in baywindow.GlobalMapConfig.__doc__.lower() or \
        "On a moving robot" in baywindow.GlobalMapConfig.__doc__
