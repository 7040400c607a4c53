"""Scan → points in base_link, against the numpy reference and by hand."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import reference as ref
from baywindow import LaserScan, SensorConfig, scan_to_points

STEP = 2 * math.pi / 1024


def urg_scan(ranges, **kw):
    return LaserScan(ranges=np.asarray(ranges, dtype=np.float64), angle_min=-340 * STEP,
                     angle_increment=STEP, time_increment=0.1 / 1024, **kw)


def test_vertical_by_hand():
    s = SensorConfig(mount_x=0.1, mount_z=0.3)
    scan = LaserScan(ranges=np.array([2.0, 2.0, 2.0]), angle_min=-math.pi / 2,
                     angle_increment=math.pi / 2)
    p = scan_to_points(scan, s, 0.0)
    # β = −90°: straight up; β = 0: forward; β = +90°: straight down
    assert np.allclose(p, [[0.1, 0, 2.3], [2.1, 0, 0.3], [0.1, 0, -1.7]])
    p = scan_to_points(scan, s, math.pi / 2)  # motor turned left by 90°
    assert np.allclose(p[1], [0.1, 2.0, 0.3])


def test_horizontal_by_hand():
    s = SensorConfig(mounting="horizontal")
    scan = LaserScan(ranges=np.array([1.0, 1.0]), angle_min=0.0, angle_increment=math.pi / 2)
    p = scan_to_points(scan, s, math.pi / 6)  # tilted down by 30°
    assert np.allclose(p, [[math.cos(math.pi / 6), 0, -0.5], [0, 1, 0]], atol=1e-12)


def test_invalid_beams_are_dropped():
    ranges = np.full(682, 1.0)
    ranges[[0, 5, 9, 20, 30, 40]] = [np.nan, np.inf, 0.0, 0.019, 5.7, -1.0]  # 0.019 = code 19
    pts, beams = scan_to_points(urg_scan(ranges), SensorConfig(), 0.0, return_beams=True)
    assert len(pts) == 676
    assert not set(beams) & {0, 5, 9, 20, 30, 40}
    assert np.all(np.isfinite(pts))


def test_motor_angle_is_interpolated_per_beam():
    ranges = np.full(682, 3.0)
    pts, _beams = scan_to_points(urg_scan(ranges), SensorConfig(), 0.0, 0.1, return_beams=True)
    motor = np.linspace(0.0, 0.1, 682)
    exp, _ = ref.scan_to_points(ranges, -340 * STEP, STEP, 0.02, 5.6, motor, np.zeros(3), False)
    assert np.allclose(pts, exp, atol=1e-12)
    per_beam = scan_to_points(urg_scan(ranges), SensorConfig(), motor)
    assert np.allclose(per_beam, pts)


@pytest.mark.filterwarnings("ignore::baywindow.UnitWarning")  # all beyond range_max: on purpose
@given(arrays(np.float64, st.integers(1, 800),
              elements=st.one_of(st.floats(0, 6), st.just(np.nan), st.just(np.inf))),
       st.floats(-3, 3), st.floats(-3, 3), st.booleans())
def test_kernel_matches_reference(ranges, a0, a1, horizontal):
    s = SensorConfig(mount_x=0.05, mount_y=-0.02, mount_z=0.3,
                     mounting="horizontal" if horizontal else "vertical")
    scan = urg_scan(ranges)
    pts, beams = scan_to_points(scan, s, a0, a1, return_beams=True)
    motor = np.linspace(a0, a1, len(ranges)) if len(ranges) > 1 else np.full(1, a0)
    exp, exp_beams = ref.scan_to_points(ranges, scan.angle_min, STEP, 0.02, 5.6, motor,
                                        np.array([0.05, -0.02, 0.3]), horizontal)
    assert np.array_equal(beams, exp_beams)
    assert np.allclose(pts, exp, atol=1e-12)


def test_bad_scans():
    with pytest.raises(ValueError, match="shape"):
        LaserScan(ranges=np.zeros((2, 2)), angle_min=0, angle_increment=0.1)
    with pytest.raises(ValueError, match="angle_increment"):
        LaserScan(ranges=np.zeros(2), angle_min=0, angle_increment=float("nan"))
    with pytest.raises(ValueError, match="range_min"):
        LaserScan(ranges=np.zeros(2), angle_min=0, angle_increment=0.1, range_min=6.0)
    scan = urg_scan(np.ones(682))
    with pytest.raises(ValueError, match="shape"):
        scan_to_points(scan, SensorConfig(), np.zeros(5))
    with pytest.raises(ValueError, match="finite"):
        scan_to_points(scan, SensorConfig(), float("nan"))
