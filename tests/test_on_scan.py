"""The run functions' per-scan hook, ``on_scan(mapper, scan, motor_angles)``: how ``demo`` and
``run --foxglove`` watch the Mappers that ``run_setting``, ``run_office`` and ``run_live`` make,
without reaching into :class:`~baywindow.Mapper`. The hook sees each scan once, in order, right
after it is mapped, and a hook that reads the maps changes nothing of the run."""

import math

import numpy as np
import pytest

from baywindow import Config
from baywindow.live import run_live
from baywindow.sim.experiments import run_office, run_setting, scenario_settings
from test_hw_contracts import Clock, FakeMotor, FakeScanner


class Watcher:
    """Records what a live view would read after each scan (with ``read``, the occupancy)."""

    def __init__(self, read: bool = True) -> None:
        self.calls: list[tuple] = []
        self.read = read

    def __call__(self, mapper, scan, motor_angles) -> None:
        g = mapper.global_map  # the map as it is now
        known = int((g.occupancy() != -1).sum()) if self.read else g.tiles
        self.calls.append((mapper, mapper.scans, scan, motor_angles, known,
                           mapper.last_points.copy()))


def check_calls(w: Watcher, mapper, scans: list) -> None:
    assert len(w.calls) == len(scans) == mapper.scans > 0
    assert all(c[0] is mapper for c in w.calls)  # the run's own mapper
    # right after each scan is mapped: the mapper counts it already
    assert [c[1] for c in w.calls] == list(range(1, len(scans) + 1))
    assert [c[2] for c in w.calls] == scans  # each scan once, in order
    np.testing.assert_array_equal(w.calls[-1][5], mapper.last_points)
    assert w.calls[-1][4] > 0  # the map it saw had grown


@pytest.mark.parametrize("t0", [500.0, 1234.5])
def test_run_live_calls_on_scan_after_every_scan_with_the_motor_angles_it_mapped(t0):
    clock = Clock()
    scanner, motor = FakeScanner(clock, t0=t0), FakeMotor(clock)
    mapped = []
    original = scanner.scans

    def scans():
        for scan in original():
            mapped.append(scan)
            yield scan

    scanner.scans = scans
    w = Watcher()
    mapper, stats = run_live(scanner, motor, Config(), duration=3.0, on_scan=w)
    check_calls(w, mapper, mapped)
    assert stats.scans == len(w.calls) == 31
    assert [c[2].stamp for c in w.calls] == pytest.approx(t0 + 0.1 * np.arange(31))
    # the motor angles at the first and last beam: each scan's first is the last one's last
    angles = [c[3] for c in w.calls]
    assert all(isinstance(a, tuple) and len(a) == 2 for a in angles)
    assert all(a[0] == b[1] for a, b in zip(angles[1:], angles[:-1], strict=True))
    assert all(math.isfinite(v) for a in angles for v in a)
    assert len({a[1] for a in angles}) > 10  # the sweep turned


@pytest.mark.parametrize("seed", [1, 4])
def test_run_office_calls_on_scan_and_a_hook_that_reads_the_maps_changes_nothing(seed):
    setting = scenario_settings("office", quick=True)[0]
    plain = run_office(setting, seed=seed, octomap=False, duration=1.5)
    w = Watcher()
    watched = run_office(setting, seed=seed, octomap=False, duration=1.5, on_scan=w)
    check_calls(w, watched.mapper, [c[2] for c in w.calls])
    assert len({id(c[2]) for c in w.calls}) == len(w.calls)
    assert watched.metrics == plain.metrics
    np.testing.assert_array_equal(watched.mapper.global_map.occupancy(),
                                  plain.mapper.global_map.occupancy())


def test_run_setting_passes_on_scan_to_its_loop():
    setting = scenario_settings("navigation", quick=True)[0]
    w = Watcher(read=False)
    result = run_setting(setting, on_scan=w)
    check_calls(w, result.mapper, [c[2] for c in w.calls])
    stamps = np.array([c[2].stamp for c in w.calls])
    np.testing.assert_allclose(np.diff(stamps), 0.1, atol=1e-6)  # every scan, none twice
