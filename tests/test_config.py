"""Configuration: defaults of dissertation 4.2, YAML round trip, and every bad value."""

from pathlib import Path

import pytest
import yaml

from baywindow import Config, ConfigError, GlobalMapConfig, LocalMapConfig, MotorConfig

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "config" / "default.yaml"


def test_defaults_are_the_dissertations():
    c = Config()
    lm, gm, mo = c.local_map, c.global_map, c.motor
    assert (lm.map_distance, lm.map_elevation, lm.map_angle, lm.map_resolution) == (4, 1, 0.75, 0.1)
    assert (lm.width, lm.length, lm.error_compensation, lm.compensation) == (3, 3, True,
                                                                            "transform")
    assert (gm.map_resolution, gm.ceiling_threshold, gm.ceiling_height) == (0.2, 1.0, 2.0)
    # the dissertation's 20 m square is an optional bound now: the global map is unbounded
    assert (gm.width, gm.length) == (None, None)
    bounded = Config.from_dict({"global_map": {"width": 20, "length": 20}}).global_map
    assert (bounded.width, bounded.length) == (20.0, 20.0)
    assert (mo.mode, mo.ang_max, mo.ang_min) == ("V_WINDOW", 90, -90)
    assert c.converter.scan_frame == "base_link"


def test_example_file_loads_and_uses_the_dissertations_names():
    c = Config.from_yaml(EXAMPLE)
    assert c == Config()
    raw = yaml.safe_load(EXAMPLE.read_text())
    for key in ("map_distance", "map_elevation", "map_angle", "map_resolution", "width",
                "length", "error_compensation"):
        assert key in raw["local_map"]
    for key in ("map_resolution", "ceiling_threshold", "ceiling_height", "width", "length"):
        assert key in raw["global_map"]
    assert {"mode", "ang_max", "ang_min"} <= set(raw["motor"])
    assert raw["converter"]["scan_frame"] == "base_link"


def test_yaml_round_trip(tmp_path):
    c = Config.from_dict({"local_map": {"map_resolution": 0.05, "compensation": "shift"},
                          "global_map": {"ceiling_threshold": 0.6, "base_height": 0.1},
                          "motor": {"mode": "SET", "ang_min": -45, "ang_max": 30}})
    c.to_yaml(tmp_path / "c.yaml")
    back = Config.from_yaml(tmp_path / "c.yaml")
    assert back == c
    assert back.local_map.map_resolution == 0.05
    assert isinstance(back.motor.ang_min, float)


def test_int_values_become_floats():
    assert isinstance(LocalMapConfig(map_distance=4).map_distance, float)


BAD = [
    ("local_map", "map_resolution", 0.0, "greater than zero"),
    ("local_map", "map_resolution", -0.1, "greater than zero"),
    ("local_map", "width", 0, "greater than zero"),
    ("local_map", "length", -3.0, "greater than zero"),
    ("local_map", "map_distance", 0.0, "greater than zero"),
    ("local_map", "map_resolution", 5.0, "larger than width"),
    ("local_map", "map_angle", 1.5, "[0, 1]"),
    ("local_map", "map_angle", -0.1, "[0, 1]"),
    ("local_map", "map_distance", "four", "expected a number"),
    ("local_map", "map_distance", True, "expected a number"),
    ("local_map", "map_distance", float("nan"), "finite"),
    ("local_map", "error_compensation", "yes", "true or false"),
    ("local_map", "error_compensation", 1, "true or false"),
    ("local_map", "compensation", "rotate", "transform, shift"),
    ("local_map", "map_resolution", 0.0001, "at most 4001"),
    ("local_map", "max_range", 2.0, "larger than map_distance"),
    ("global_map", "ceiling_threshold", 2.0, "below ceiling_height"),
    ("global_map", "ceiling_threshold", 3.0, "below ceiling_height"),
    ("global_map", "map_resolution", 0.0, "greater than zero"),
    ("global_map", "width", "20", "expected a number or null"),
    ("global_map", "width", -1.0, "greater than zero"),
    ("global_map", "obstacle_threshold", 1.5, "below ceiling_threshold"),
    ("motor", "mode", "V-WINDOW", "V_WINDOW, H_WINDOW, OMNI, SET"),
    ("motor", "mode", 3, "V_WINDOW"),
    ("motor", "ang_min", 120.0, "below ang_max"),
    ("motor", "ang_max", 400.0, "360"),
    ("sensor", "mounting", "sideways", "vertical, horizontal"),
    ("converter", "scan_frame", "laser", "base_link"),
]


@pytest.mark.parametrize(("section", "key", "value", "why"), BAD)
def test_bad_values_name_key_and_value(section, key, value, why):
    with pytest.raises(ConfigError) as err:
        Config.from_dict({section: {key: value}})
    msg = str(err.value)
    assert f"{section}.{key}" in msg
    assert repr(value) in msg or str(value) in msg
    assert why in msg


def test_a_global_bound_finer_than_its_cells_is_refused():
    with pytest.raises(ConfigError, match=r"global_map\.map_resolution = 30\.0: larger than width"):
        Config.from_dict({"global_map": {"map_resolution": 30.0, "width": 20, "length": 20}})


def test_unknown_key_and_section():
    with pytest.raises(ConfigError, match=r"local_map\.map_distnce = 4.*unknown key"):
        Config.from_dict({"local_map": {"map_distnce": 4}})
    with pytest.raises(ConfigError, match=r"lokal_map = .*unknown section"):
        Config.from_dict({"lokal_map": {}})
    with pytest.raises(ConfigError, match="expected a mapping"):
        Config.from_dict({"local_map": [1, 2]})
    with pytest.raises(ConfigError, match="expected a mapping of sections"):
        Config.from_dict([1])


def test_mode_and_mounting_must_agree():
    with pytest.raises(ConfigError, match=r"sensor\.mounting"):
        Config.from_dict({"motor": {"mode": "H_WINDOW"}})
    with pytest.raises(ConfigError, match=r"sensor\.mounting"):
        Config.from_dict({"sensor": {"mounting": "horizontal"}})
    c = Config.from_dict({"motor": {"mode": "H_WINDOW"}, "sensor": {"mounting": "horizontal"}})
    assert c.motor.mode == "H_WINDOW"


def test_bad_files_name_the_file(tmp_path):
    missing = tmp_path / "nope.yaml"
    with pytest.raises(ConfigError, match=r"nope\.yaml.*cannot read"):
        Config.from_yaml(missing)
    broken = tmp_path / "broken.yaml"
    broken.write_text("local_map: [unclosed\n")
    with pytest.raises(ConfigError, match=r"broken\.yaml.*not valid YAML"):
        Config.from_yaml(broken)
    bad = tmp_path / "bad.yaml"
    bad.write_text("global_map:\n  ceiling_threshold: 2.5\n")
    with pytest.raises(ConfigError, match=r"bad.yaml: global_map.ceiling_threshold = 2.5"):
        Config.from_yaml(bad)


def test_sections_are_frozen_and_validate_directly():
    c = GlobalMapConfig()
    with pytest.raises(AttributeError):
        c.width = 5.0  # type: ignore[misc]
    with pytest.raises(ConfigError):
        MotorConfig(ang_min=10.0, ang_max=0.0)
    assert issubclass(ConfigError, ValueError)
