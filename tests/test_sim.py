"""The simulator (ray caster, sweep, sensor, robot, odometry), the Mapper and short runs of
every scenario scored against ground truth."""

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import reference as ref
from baywindow import Config, Mapper
from baywindow.motion.sweep import ProfileMotion, SweepPattern, sweep_limits
from baywindow.sim import URG04LX, Path, Scene, Simulation, closed_room, open_place
from baywindow.sim.experiments import SCENARIOS, run_setting, scenario_settings


@given(st.integers(0, 2**32 - 1), st.sampled_from(["room", "place"]))
def test_ray_caster_matches_reference(seed, which):
    scene = closed_room() if which == "room" else open_place()
    rng = np.random.default_rng(seed)
    n = 500
    origins = np.column_stack([rng.uniform(-2, 4, n), rng.uniform(-3, 3, n),
                               rng.uniform(0.05, 2.5, n)])
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    got = scene.cast(origins, d, 5.6)
    exp = ref.cast_rays(origins, d, scene.boxes, scene.cylinders, scene.ceiling, 5.6)
    assert np.array_equal(np.isinf(got), np.isinf(exp))
    fin = np.isfinite(got)
    assert np.allclose(got[fin], exp[fin], rtol=0, atol=1e-9)
    # every hit lies on a surface
    hits = origins[fin] + d[fin] * got[fin, None]
    assert np.all(scene.distance_to_surface(hits) < 1e-9)


def test_ray_caster_by_hand():
    scene = Scene(boxes=[(2.0, -1.0, 0.0, 3.0, 1.0, 1.0)], cylinders=[(0.0, 3.0, 0.5, 0.0, 2.0)],
                  ceiling=2.5)
    o = np.array([0.0, 0.0, 0.5])
    d = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [0, 0, -1], [-1, 0, 0.0]])
    assert scene.cast(o, d, 10.0).tolist() == pytest.approx([2.0, 2.5, 2.0, 0.5, math.inf])
    assert scene.distance_to_surface(np.array([[2.5, 0.0, 0.5]]))[0] == pytest.approx(0.5)


def test_truth_floor_and_occupancy_by_hand():
    place = open_place()
    x0, y0, x1, y1, top = place.table_top
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    assert place.floor_height(cx, cy, 1.0) == pytest.approx(top)   # the tabletop: floor
    assert place.floor_height(cx, cy, 0.6) == pytest.approx(0.0)   # above 0.6: ceiling
    occ = place.occupancy(np.array([cx]), np.array([cy]), 0.2, 1.0, 0.1)
    assert occ[0, 0]
    assert not place.occupancy(np.array([cx]), np.array([cy]), 0.2, 0.6, 0.1)[0, 0]


def test_sweep_limits_of_every_mode():
    cfg = Config()
    lo, hi = sweep_limits(cfg)
    assert math.degrees(hi) == pytest.approx(66.0958, abs=1e-3) and lo == pytest.approx(-hi)
    assert sweep_limits(Config.from_dict({"motor": {"mode": "OMNI"}})) == (0.0, 2 * math.pi)
    s = sweep_limits(Config.from_dict({"motor": {"mode": "SET", "ang_min": -30,
                                                 "ang_max": 45}}))
    assert s == pytest.approx((math.radians(-30), math.radians(45)))
    h = Config.from_dict({"motor": {"mode": "H_WINDOW"}, "sensor": {"mounting": "horizontal",
                                                                    "mount_z": 0.4}})
    up, down = sweep_limits(h)
    # the front pane's rows span z = 1 ± 1.55 m, seen from 0.4 m at 4 m
    assert up == pytest.approx(-math.atan2(2.15, 4.0)) and down == pytest.approx(
        -math.atan2(-0.95, 4.0))


def test_profile_motion_and_sweep():
    m = ProfileMotion(0.0, 1.0, velocity=0.5, acceleration=1.0)
    assert m.duration == pytest.approx(2.5)            # 0.5 s up, 1.5 s cruise, 0.5 s down
    assert m.position(m.duration) == pytest.approx(1.0)
    t = np.linspace(0, m.duration, 200)
    v = np.diff(m.position(t)) / np.diff(t)
    assert v.max() <= 0.5 + 1e-9 and v.min() >= 0
    sweep = SweepPattern(Config())
    lo, hi = sweep.limits
    a = sweep.angle(np.linspace(0, 3 * sweep.period, 2000))
    assert a.min() >= lo - 1e-9 and a.max() <= hi + 1e-9   # never beyond the limits
    assert a.max() == pytest.approx(hi, abs=1e-4) and a.min() == pytest.approx(lo, abs=1e-4)


def test_where_the_sweep_starts_sets_the_scan_planes_of_every_later_sweep():
    """The simulated motor starts at ``sweep_start``; a sweep at the dissertation's speed lasts
    almost a whole number of scans, so two starts half a plane's step apart give scan planes
    that stay about half a step apart sweep after sweep (what falls between them differs); the
    office draws its start per seed and its run starts the motor there."""
    from baywindow.sim.experiments import office_robot_config, run_office
    from baywindow.sim.office import office

    cfg = office_robot_config()
    lo, hi = sweep_limits(cfg)
    step = 0.1 * 2.0 * math.pi / cfg.motor.turn_time  # the plane step while cruising
    mids = []
    for start in (lo + 0.3, lo + 0.3 + 0.5 * step):
        sim = Simulation(open_place(), cfg, sweep_start=start)
        frames = list(sim.frames(20.0))
        assert frames[0].motor_angles[0] == pytest.approx(start, abs=1e-9)
        mids.append(np.array([f.motor_angles[f.motor_angles.size // 2] for f in frames]))
    cruise = np.abs(mids[0]) < 0.8 * hi
    # the planes near the middle of a late sweep, each start's nearest to the other's
    late = np.flatnonzero(cruise[120:])[:5] + 120
    for k in late:
        off = np.abs(mids[1][120:190, None] - mids[0][k]).min()
        assert 0.3 * step < off <= 0.5 * step + 1e-6
    with pytest.raises(ValueError, match="start_angle"):
        Simulation(open_place(), cfg, sweep_start=hi + 0.1)
    phases = {office(s).sweep_phase for s in range(5)}
    assert len(phases) == 5 and all(0.0 <= p < 1.0 for p in phases)
    setting = next(s for s in scenario_settings("office") if s.name == "10 cm")
    seen = []
    run_office(setting, seed=2, octomap=False, duration=1.0,
               on_scan=lambda m, scan, ang: seen.append(ang[0]))
    assert seen[0] == pytest.approx(lo + office(2).sweep_phase * (hi - lo), abs=1e-9)


def test_an_office_run_drives_the_path_it_is_given(monkeypatch):
    """run_office(path=) drives that path and scores against it: twice as fast, the robot is
    twice as far along the office's first leg after 6 s (2 s standing, then 4 s driving),
    and the scoring's planes are placed along the path driven."""
    from baywindow.sim import navscore
    from baywindow.sim.experiments import run_office
    from baywindow.sim.office import office

    setting = next(s for s in scenario_settings("office") if s.name == "10 cm")
    own = office(3).path
    fast = dataclasses.replace(own, speed=2.0 * own.speed)
    slow_run = run_office(setting, seed=3, octomap=False, duration=6.0)
    scored = []
    real = navscore.planes_along
    monkeypatch.setattr(navscore, "planes_along",
                        lambda path, *a, **k: scored.append(path) or real(path, *a, **k))
    fast_run = run_office(setting, seed=3, octomap=False, duration=6.0, path=fast)
    assert scored == [fast]
    start = own.start
    assert slow_run.true_pose.x - start.x == pytest.approx(4.0 * own.speed, abs=0.03)
    assert fast_run.true_pose.x - start.x == pytest.approx(8.0 * own.speed, abs=0.03)
    assert fast_run.true_pose.y == pytest.approx(start.y, abs=1e-9)


def test_path_by_hand():
    p = Path([("forward", 1.0), ("turn", math.pi / 2), ("forward", 1.0)], speed=0.5,
             turn_rate=1.0, wait=1.0)
    assert p.duration == pytest.approx(1 + 2 + math.pi / 2 + 2)
    x, y, yaw = p.pose(np.array([0.5, 2.0, 3.0, p.duration])).T
    assert (x[0], y[0], yaw[0]) == (0.0, 0.0, 0.0)
    assert x[1] == pytest.approx(0.5)
    assert x[2] == pytest.approx(1.0)
    assert (x[3], y[3], yaw[3]) == pytest.approx((1.0, 1.0, math.pi / 2))


def test_sensor_reports_error_codes_for_misses():
    cfg = Config.from_dict({"sensor": {"mount_z": 0.4}})
    sim = Simulation(open_place(), cfg, sensor=URG04LX(noise=0.0))
    frame = next(sim.frames(0.1))
    r = frame.scan.ranges
    assert len(r) == 682
    assert np.any(r == 0.0)                     # upward beams in the open: no echo, code 0
    assert np.all((r == 0.0) | ((r >= 0.02) & (r <= 5.6)))
    assert frame.motor_angles.shape == (682,)


def test_mapper_deskews_a_moving_robot():
    """Driving at 0.5 m/s and turning at 1 rad/s: with perfect odometry and no noise, every
    reading of the window lies on a true surface (within a few mm)."""
    cfg = Config.from_dict({"sensor": {"mount_z": 0.4}})
    path = Path([("forward", 0.8), ("turn", 0.8)], speed=0.5, turn_rate=1.0)
    sim = Simulation(closed_room(), cfg, path, sensor=URG04LX(noise=0.0))
    mapper = Mapper(cfg)
    for f in sim.frames():
        mapper.process(f.scan, f.motor_angles, f.odom_first, f.odom_last)
    pts = mapper.pose.transform_points(mapper.local.to_points())
    d = closed_room().distance_to_surface(pts)
    assert np.sqrt(np.mean(d**2)) < 0.05 * cfg.local_map.map_resolution
    assert mapper.scans == int(path.duration / 0.1 + 10)


def test_mapper_rejects_stamps_going_backwards():
    cfg = Config.from_dict({"sensor": {"mount_z": 0.4}})
    sim = Simulation(closed_room(), cfg)
    frames = list(sim.frames(0.3))
    m = Mapper(cfg)
    m.process(frames[1].scan, frames[1].motor_angles, frames[1].odom_first, frames[1].odom_last)
    with pytest.raises(ValueError, match="before the previous"):
        m.process(frames[0].scan, frames[0].motor_angles, frames[0].odom_first,
                  frames[0].odom_last)
    assert m.scans == 1


@pytest.fixture(scope="module")
def quick_results():
    return {(s.scenario, s.name): run_setting(s) for sc in SCENARIOS
            for s in scenario_settings(sc, quick=True)}


def test_every_scenario_runs_and_is_scored(quick_results):
    for (scenario, name), r in quick_results.items():
        rec = r.record()
        keys = (("false_free", "free_recall", "unknown_fraction", "ghost_fraction")
                if scenario == "office" else ("surface_rms_res", "coverage"))
        for key in (*keys, "occupancy_iou", "false_occupied"):
            assert key in rec, (scenario, name, key)
        assert 0.0 <= rec["false_occupied"] <= 1.0
        if scenario == "rotation":
            assert 0.0 <= rec["rotation_iou"] <= 1.0


def test_every_target_is_met_on_the_short_runs(quick_results):
    """Every target of the issue, on the short run of its scenario (the README quotes the
    full runs): reconstruction RMS ≤ 0.35 res and coverage ≥ 0.95 at 10 cm; rotation IoU
    ≥ 0.97 with transform + correction; navigation IoU ≥ 0.90 and false-occupied ≤ 2 %; the
    floor under the tabletop free at a 0.6 m ceiling threshold and occupied at 1.0 m."""
    expected = {("reconstruction", "10 cm"): {"surface_rms_res", "coverage"},
                ("ceiling", "ceiling_threshold 0.6 m"): {"under_table_free",
                                                         "under_table_occupied"},
                ("ceiling", "ceiling_threshold 1 m"): {"under_table_occupied"},
                ("rotation", "transform + correction"): {"rotation_iou"},
                ("navigation", "1 m forward, 90° left"): {"occupancy_iou", "false_occupied"}}
    for key, names in expected.items():
        targets = quick_results[key].record()["targets"]
        assert set(targets) == names, key
        for name, t in targets.items():
            assert t["met"], (key, name, quick_results[key].metrics[name], t)
    free = quick_results[("ceiling", "ceiling_threshold 0.6 m")].metrics
    solid = quick_results[("ceiling", "ceiling_threshold 1 m")].metrics
    assert free["under_table_free"] >= 0.5 and free["under_table_occupied"] == 0.0
    assert solid["under_table_occupied"] >= 0.5 and solid["under_table_free"] == 0.0


def test_compensation_methods_rank_as_in_the_dissertation(quick_results):
    best = quick_results[("rotation", "transform + correction")].metrics
    plain = quick_results[("rotation", "transform, no correction")].metrics
    shift = quick_results[("rotation", "shift")].metrics
    assert best["rotation_iou"] >= plain["rotation_iou"] >= shift["rotation_iou"]
    assert best["surface_rms_res"] < plain["surface_rms_res"] < shift["surface_rms_res"]
