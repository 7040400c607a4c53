"""The per-scan pipeline's shortcuts change no map bit: the Mapper's direct integration of the
window against the public ``integrate``, and ``clear_scan``'s box around the wedges against the
wider box it had (the square of the previous reach around both sensor positions)."""

from __future__ import annotations

import numpy as np
import pytest

from baywindow import Mapper, Pose2D
from baywindow.grids.global_map import GlobalElevationMap
from baywindow.sim import URG04LX, Simulation
from baywindow.sim.experiments import office_robot_config
from baywindow.sim.office import office


def _frames(seconds: float, resolution: float = 0.1) -> tuple:
    cfg = office_robot_config(global_map={"map_resolution": resolution})
    world = office(1)
    sim = Simulation(world.scene, cfg, world.path, sensor=URG04LX(noise=0.01), seed=1)
    return cfg, list(sim.frames(seconds))


def _same_state(a: GlobalElevationMap, b: GlobalElevationMap) -> None:
    sa, sb = a.get_state(), b.get_state()
    assert sa.scalars == sb.scalars
    assert set(sa.arrays) == set(sb.arrays)
    for name in sa.arrays:
        assert np.array_equal(sa.arrays[name], sb.arrays[name]), name


class _SquareBox(GlobalElevationMap):
    """clear_scan with the wedges' former box: the square of the previous plane's reach (and a
    cell) around both sensor positions."""

    def _wedge_box(self, prev, o, ca, sa):
        reach_max = float(max(prev[3])) + self.resolution
        px, py = prev[0], prev[1]
        return self._box_of_finite(
            (px - reach_max, px + reach_max, o[0] - reach_max, o[0] + reach_max),
            (py - reach_max, py + reach_max, o[1] - reach_max, o[1] + reach_max), pad=0)


@pytest.mark.parametrize("resolution", [0.1, 0.2])
def test_wedge_box_changes_nothing(resolution):
    cfg, frames = _frames(12.0, resolution)
    tight, square = Mapper(cfg), Mapper(cfg)
    square.global_map = _SquareBox(cfg.global_map)
    boxes = {"tight": [], "square": []}
    for name, m in (("tight", tight), ("square", square)):
        orig = m.global_map._clip_box

        def clip(i0, j0, i1, j1, orig=orig, name=name):
            out = orig(i0, j0, i1, j1)
            boxes[name].append(out)
            return out
        m.global_map._clip_box = clip  # type: ignore[method-assign]
    wedges = 0
    for f in frames:
        for m in (tight, square):
            m.process(f.scan, f.motor_angles, f.odom_first, f.odom_last)
        wedges += tight.global_map._prev_fan is not None
    _same_state(tight.global_map, square.global_map)
    # the wedges were filled, and in boxes smaller than the squares
    assert tight.global_map.tiles > 0 and wedges > len(frames) // 2

    def cells(bs):
        return sum(b[2] * b[3] for b in bs if b is not None)
    assert cells(boxes["tight"]) < 0.5 * cells(boxes["square"])


def test_direct_integration_equals_the_public_one(monkeypatch):
    cfg, frames = _frames(8.0)
    direct = Mapper(cfg)
    public = Mapper(cfg)
    for f in frames[:40]:
        direct.process(f.scan, f.motor_angles, f.odom_first, f.odom_last)
    # the window's buffer holds what to_points gives
    filled = direct.local._filled_points()
    assert np.array_equal(filled, direct.local.to_points(include_derived=True))
    calls = []
    orig = GlobalElevationMap._integrate_window

    def counted(self, *args):
        calls.append(1)
        return orig(self, *args)

    def via_public(self, local_map, x, y, yaw, stamp, sensor, max_age=None):
        return self.integrate(local_map, Pose2D(x, y, yaw), stamp=stamp, sensor_xy=sensor,
                              max_age=max_age)

    direct = Mapper(cfg)
    with monkeypatch.context() as mp:
        mp.setattr(GlobalElevationMap, "_integrate_window", counted)
        for f in frames:
            direct.process(f.scan, f.motor_angles, f.odom_first, f.odom_last)
    assert len(calls) == len(frames)  # integrate_every 0: every scan, straight to it
    with monkeypatch.context() as mp:
        mp.setattr(GlobalElevationMap, "_integrate_window", via_public)
        for f in frames:
            public.process(f.scan, f.motor_angles, f.odom_first, f.odom_last)
    _same_state(direct.global_map, public.global_map)


def test_direct_integration_keeps_the_checks():
    cfg, frames = _frames(1.0)
    m = Mapper(cfg)
    f = frames[0]
    m.process(f.scan, f.motor_angles, f.odom_first, f.odom_last)
    with pytest.raises(ValueError, match="stamp"):
        m.integrate(float("nan"))
    m.map_from_odom = Pose2D(2e8, 0.0, 0.0)  # set past the checks of correct()
    with pytest.raises(ValueError, match="from the map's origin"):
        m.integrate()
