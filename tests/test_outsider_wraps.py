"""Outsider, black-box tests of a robot that runs for hours: every counter and clock of the
pipeline started near its wrap or saturation, checked against the simulator's truth.

Counters (from docs/hardware.md, docs/design.md and the code):
* the URG-04LX's 24-bit millisecond stamp (wraps every 2^24 ms ≈ 4.66 h), unwrapped and mapped
  to host time by ``Hokuyo``; the emulator reports ``clock_ms & 0xFFFFFF``;
* the global map's uint16 stamp, 0.1 s ticks (wraps every 6553.6 s);
* the bay window's uint8 0.25 s ticks after a moving epoch (saturating at 47.75 s);
* float64 Unix seconds (MAX_STAMP 1e12).

Clocks are started near their wraps rather than run for hours. Tests marked ``(was a BUG)``
failed when written; session 15 fixed what they found.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import pytest

from baywindow import Config, Mapper, Pose2D, SlidingBayWindowMap
from baywindow.sim.experiments import _truth_occupancy
from baywindow.sim.scene import Mover, closed_room, person
from baywindow.sim.simulator import URG04LX, Path, Simulation

OFFICE_YAML = __import__("pathlib").Path(__file__).parents[1] / "examples/config/office_robot.yaml"
W24 = 1 << 24          # the URG's counter, ms
WRAP16 = 6553.6        # the global map's stamp wrap, s
LEAVE = 8.0            # the person leaves at this scene time (s)
PERSON_XY = (1.6, 1.0)


# ----------------------------------------------------------------------------- the Hokuyo

def _source(k: int) -> np.ndarray:
    r = (np.arange(682) * 7 + 100 + 13 * k) % 5600
    r[1] = 1000 + k % 4000
    return r


class _ShiftedClock:
    """Real time plus an offset a test can bump (a host and a sensor that were idle)."""

    def __init__(self, rate: float = 1.0) -> None:
        self.off, self.rate = 0.0, rate
        self.m0, self.w0 = time.monotonic(), time.time()

    def mono(self) -> float:
        return self.m0 + (time.monotonic() - self.m0) * self.rate + self.off

    def wall(self) -> float:
        return self.w0 + (time.time() - self.w0) * self.rate + self.off


def _hokuyo(url: str, clock: _ShiftedClock | None):
    from baywindow.hw.hokuyo import Hokuyo

    urg = Hokuyo(url, connect=False)
    if clock is not None:
        # testability gap: Hokuyo has no public way to put it on another clock; the private
        # attributes are the ones its own reader tests use
        urg._clock, urg._wallclock = clock.mono, clock.wall
    urg.open()
    return urg


def test_hokuyo_stamps_continuous_across_the_24_bit_wrap_in_real_time():
    """A real-time stream started 1.5 s before 2^24 ms: stamps monotonic, 0.1 s apart to the
    float's precision, no clock jump, and paced like the host clock (arrival − stamp steady)."""
    pytest.importorskip("serial")
    from baywindow.hw.urg_emulator import URGEmulator

    with URGEmulator(_source, realtime=True, clock_start_ms=W24 - 1500) as emu:
        urg = _hokuyo(emu.url, None)
        got = [(s.stamp, time.time()) for s in urg.scans(count=35)]
        stats = dict(urg.stats)
        urg.close()
    st = np.array([g[0] for g in got])
    arr = np.array([g[1] for g in got])
    assert stats["clock_jumps"] == 0 and stats["lost"] == 0
    assert np.all(np.diff(st) > 0)
    assert np.allclose(np.diff(st), 0.1, atol=1e-6)
    lag = (arr - st)[1:]  # the first scan sets the mapping at its own arrival
    assert np.median(lag[-5:]) - np.median(lag[:5]) < 0.002  # host pacing, not a step


def test_hokuyo_stamps_are_continuous_across_the_wrap_off_real_time():
    """The emulator off real time (as ``run --emulate`` drives it) across two wraps' worth of
    counter positions: no jump, exactly 0.1 s steps."""
    pytest.importorskip("serial")
    from baywindow.hw.urg_emulator import URGEmulator

    with URGEmulator(_source, clock_start_ms=W24 - 250) as emu:
        urg = _hokuyo(emu.url, None)
        st = np.array([s.stamp for s in urg.scans(count=20)])
        jumps = urg.stats["clock_jumps"]
        urg.close()
    assert jumps == 0 and np.allclose(np.diff(st), 0.1, atol=1e-6)


def test_hokuyo_stamps_follow_host_time_when_the_sensor_clock_drifts():
    # (was a BUG) the 24-bit counter was mapped to host time by one offset, fixed at the
    # first scan (Hokuyo._stamp: t = unwrapped_ms / 1000 + offset). A sensor crystal that runs
    # slow or fast against the host (tens of ppm on real units) made the stamps walk away from
    # host time without bound: 50 ppm is 0.84 s per counter wrap (4.66 h), past
    # StreamOdometry's hold = 0.5 s with clock=host. Since session 15 the stamps are slewed
    # back once they drift more than DRIFT_DEADBAND (20 ms) from host time, at most
    # DRIFT_SLEW (2 ms) a scan, and keep the sensor's spacing within it. Here the host runs
    # 1 % faster than the sensor, scaled up so a 10 s stream shows it: uncorrected, arrival −
    # stamp would grow by 100 ms.
    pytest.importorskip("serial")
    from baywindow.hw.hokuyo import DRIFT_DEADBAND, DRIFT_SCANS
    from baywindow.hw.urg_emulator import URGEmulator

    clock = _ShiftedClock(rate=1.01)
    with URGEmulator(_source, realtime=True, clock_start_ms=W24 - 2000) as emu:
        urg = _hokuyo(emu.url, clock)
        got = [(s.stamp, clock.wall()) for s in urg.scans(count=99)]
        urg.close()
    st = np.array([s for s, _ in got])
    lag = np.array([a - s for s, a in got])[1:]
    ref = lag[:DRIFT_SCANS - 1].min()
    assert np.all(np.diff(st) > 0.09)  # monotonic, slewed smoothly
    assert lag[:DRIFT_SCANS - 1].max() - ref > 0.6 * DRIFT_SCANS * 0.001  # the drift, unjudged
    # held near the deadband: the least delayed of the last DRIFT_SCANS judges the drift, so
    # at 1 ms a scan it lags by DRIFT_SCANS ms (at a real sensor's tens of ppm, microseconds)
    assert lag[-10:].min() - ref < DRIFT_DEADBAND + DRIFT_SCANS * 0.001 + 0.01, \
        "stamps left host time"


@pytest.mark.parametrize("ppm", [50.0, -50.0, 1000.0, -5000.0])
def test_hokuyo_stamps_stay_on_host_time_for_hours(ppm):
    """The stamp mapping alone, on synthetic clocks (no device, no waiting): 14 hours of scans
    at 10 Hz (three counter wraps) from a sensor whose clock runs ``ppm`` off the host's, with
    0–8 ms of delivery delay. The stamps stay within the deadband and the window's lag of host
    time, are monotonic, and never step by more than the slew."""
    import random

    from baywindow.hw.hokuyo import DRIFT_DEADBAND, DRIFT_SCANS, DRIFT_SLEW, Hokuyo

    urg = Hokuyo("socket://127.0.0.1:9", connect=False)
    rng = random.Random(int(ppm))
    now = {"t": 0.0}
    urg._clock = lambda: now["t"]
    urg._wallclock = lambda: 1.8e9 + now["t"]
    urg._reset_clock()
    n = 14 * 36000
    stamps = np.empty(n)
    lag = np.empty(n)
    for k in range(n):
        true_t = 0.1 * k
        ms = int(W24 - 3000 + true_t * 1000.0 * (1.0 + ppm * 1e-6)) % W24
        now["t"] = true_t + 0.008 * rng.random()
        t, _step, kind = urg._stamp(ms)
        assert kind in ("first", "ok")
        stamps[k] = t
        lag[k] = 1.8e9 + now["t"] - t
    steps = np.diff(stamps)
    sensor_step = 0.1 * (1.0 + ppm * 1e-6)
    assert steps.min() > 0.0
    assert np.abs(steps - sensor_step).max() <= DRIFT_SLEW + 2e-3  # (+ a ms of rounding)
    bound = DRIFT_DEADBAND + DRIFT_SCANS * abs(sensor_step - 0.1) + 0.01
    assert np.abs(lag - np.median(lag[:DRIFT_SCANS])).max() < bound, (
        f"{ppm} ppm: stamps {np.abs(lag - np.median(lag[:DRIFT_SCANS])).max():.3f} s off")
    assert urg.stats["clock_jumps"] == 0


def test_hokuyo_a_small_drift_keeps_the_sensors_spacing():
    """A drift within the deadband (0.1 % for 6 s: 6 ms) is left alone: the stamps keep the
    sensor's 0.1 s exactly."""
    pytest.importorskip("serial")
    from baywindow.hw.urg_emulator import URGEmulator

    clock = _ShiftedClock(rate=1.001)
    with URGEmulator(_source, realtime=True, clock_start_ms=W24 - 2000) as emu:
        urg = _hokuyo(emu.url, clock)
        st = np.array([s.stamp for s in urg.scans(count=60)])
        urg.close()
    assert np.allclose(np.diff(st), 0.1, atol=1e-6)


@pytest.mark.parametrize("idle", [3 * 3600.0, W24 / 1000.0])
def test_hokuyo_a_long_idle_between_streams_is_no_clock_jump(idle):
    # (was a BUG, fixed in session 15: the wraps are counted from the host's elapsed time)
    # docs/hardware.md: "A stamp is plausible if it lies ahead of the previous one by no
    # more than the host time that has passed since, plus 5 s. Any other stamp is a clock
    # jump". After a stream idle of 3 h (or one whole counter period, 4.66 h) with the sensor
    # powered, its next stamp is exactly that plausible step, yet Hokuyo._stamp refuses any
    # step taken more than 2^23 ms (2.33 h) after the previous one: clock_jumps = 2 for a
    # sensor that never jumped, the first scans after the idle get estimated stamps, and the
    # mapping is re-based on arrival time, a 40–60 ms step in stamp − host (measured
    # 0.050 → 0.108 s lag at 3 h). The host's elapsed time gives the number of wraps
    # (round((elapsed − delta) / 2^24)), so the step could be unwrapped exactly.
    pytest.importorskip("serial")
    from baywindow.hw.urg_emulator import URGEmulator

    clock = _ShiftedClock()
    with URGEmulator(_source, realtime=True, clock_start_ms=W24 - 1000,
                     clock=clock.mono) as emu:
        urg = _hokuyo(emu.url, clock)
        a = [(s.stamp, clock.wall()) for s in urg.scans(count=5)]
        clock.off += idle  # host and sensor both go on for `idle` seconds
        b = [(s.stamp, clock.wall()) for s in urg.scans(count=5)]
        jumps = urg.stats["clock_jumps"]
        urg.close()
    st = np.array([x[0] for x in a + b])
    lag = np.array([x[1] - x[0] for x in a + b])
    assert np.all(np.diff(st) > 0)
    assert abs((st[5] - st[4]) - (b[0][1] - a[-1][1])) < 0.15  # the idle, to a scan
    assert np.allclose(np.diff(st[5:]), 0.1, atol=1e-6)
    assert jumps == 0
    assert abs(np.median(lag[6:]) - np.median(lag[1:5])) < 0.005


# ----------------------------------------------------------------------------- the Mapper

@pytest.fixture(scope="module")
def office_cfg() -> Config:
    return Config.from_yaml(OFFICE_YAML)


@pytest.fixture(scope="module")
def person_frames(office_cfg):
    """24 s in the closed room: the robot stands for 16 s, then drives 1 m; a person stands
    1.9 m ahead-left until 8 s, then leaves the room in 0.2 s."""
    room = closed_room()
    pb, pc = person(0.0, 0.0)
    mover = Mover(pb, pc, np.array([[0.0, *PERSON_XY], [LEAVE, *PERSON_XY],
                                    [LEAVE + 0.2, -30.0, 30.0]]), "person")
    scene = dataclasses.replace(room, movers=(mover,))
    path = Path(segments=[("forward", 1.0)], wait=16.0, speed=0.25)
    sim = Simulation(scene, office_cfg, path, sensor=URG04LX(noise=0.0), seed=0)
    return room, list(sim.frames(24.0))


def _map(cfg, frames, stamp_of, snapshot_at=None):
    m = Mapper(cfg)
    snap = None
    for f in frames:
        m.process(dataclasses.replace(f.scan, stamp=stamp_of(f.scan.stamp)), f.motor_angles,
                  f.odom_first, f.odom_last)
        if snapshot_at is not None and abs(f.scan.stamp - snapshot_at) < 1e-6:
            snap = _person_cells(m.global_map)
    m.integrate()
    return m, snap


def _person_cells(g) -> int:
    occ = g.occupancy()
    xs = g.x0 + np.arange(g.cols) * g.resolution
    ys = g.y0 + np.arange(g.rows) * g.resolution
    X, Y = np.meshgrid(xs, ys)
    return int(((occ == 100) & (np.hypot(X - PERSON_XY[0], Y - PERSON_XY[1]) < 0.35)).sum())


def _summary(m, room) -> dict:
    g = m.global_map
    occ = g.occupancy()
    truth = _truth_occupancy(g, room)
    return {"occ": occ, "origin": (g.x0, g.y0), "person": _person_cells(g),
            "walls": int(((occ == 100) & truth).sum()),
            "ghosts": int(((occ == 100) & ~truth).sum()),
            "false_free": int(((occ == 0) & truth).sum()), "free": int((occ == 0).sum())}


@pytest.fixture(scope="module")
def baseline(office_cfg, person_frames):
    room, frames = person_frames
    m, snap = _map(office_cfg, frames, lambda t: t, snapshot_at=LEAVE - 0.5)
    return _summary(m, room), snap


def test_baseline_sees_the_person_then_clears_it(baseline):
    s, snap = baseline
    assert snap >= 2                    # the person was mapped while standing
    assert s["person"] == 0 and s["ghosts"] == 0 and s["false_free"] == 0
    assert s["walls"] > 80 and s["free"] > 1500


@pytest.mark.parametrize("t0", [WRAP16 - LEAVE - 1.0,          # leaves 1 s before a wrap
                                5 * WRAP16 - LEAVE - 0.05,     # 50 ms before the 5th wrap
                                WRAP16 - 12.0,                 # the wrap while driving
                                (1.8e9 // WRAP16 + 1) * WRAP16 - LEAVE - 0.5,  # Unix, 2027
                                4e9])                          # Unix, 2096
def test_map_is_the_same_whatever_the_clock_reads(office_cfg, person_frames, baseline, t0):
    """Stamps shifted by t0 (across a uint16 tick wrap, or Unix times in float64): the same
    map, cell for cell, as from t = 0; the person who left just before the wrap is cleared."""
    room, frames = person_frames
    m, snap = _map(office_cfg, frames, lambda t: t + t0, snapshot_at=LEAVE - 0.5)
    s = _summary(m, room)
    b, bsnap = baseline
    assert snap == bsnap
    assert s["origin"] == b["origin"] and np.array_equal(s["occ"], b["occ"])
    assert s["person"] == 0 and s["ghosts"] == 0


@pytest.mark.parametrize("gap", [7200.0, WRAP16, WRAP16 - 0.5, 2 * WRAP16 + 0.3])
def test_two_hours_standing_without_scans_then_driving(office_cfg, person_frames, baseline,
                                                       gap):
    """The robot stands, the scans pause for ~2 h (a whole uint16 wrap, or just short of one)
    while the person leaves, then the robot drives: the person is gone from the map, the walls
    are where they are, nothing is kept for ever."""
    room, frames = person_frames
    m, _ = _map(office_cfg, frames, lambda t: t + (gap if t >= LEAVE - 1.0 else 0.0))
    s = _summary(m, room)
    b, _ = baseline
    assert s["person"] == 0 and s["ghosts"] == 0 and s["false_free"] == 0
    assert s["walls"] >= b["walls"] - 2 and s["free"] >= 0.95 * b["free"]


def test_obstacle_unseen_for_a_whole_wrap_is_kept_at_most_obstacle_memory_longer(office_cfg):
    """docs: an obstacle unseen for 6553.6 s may be kept up to obstacle_memory longer. A cell
    hit at t, a ray through it 6553.6 s later (age ≡ 0 ticks) is refused; one obstacle_memory
    (+ a tick) later it clears."""
    from baywindow import GlobalElevationMap

    gcfg = office_cfg.global_map
    mem = gcfg.obstacle_memory
    mount = (0.0, 0.0, office_cfg.sensor.mount_z)
    # beams of one vertical plane (azimuth 0) ending on the floor 0.3–4 m ahead, in scan order

    def fan(_x_end):
        xs = np.linspace(4.0, 0.3, 80)
        return np.column_stack([xs, np.zeros_like(xs), np.full_like(xs, -gcfg.base_height)])
    for t_hit in (100.0, 1.8e9):
        g = GlobalElevationMap(gcfg)
        g.assign_points(np.array([[2.0, 0.0, 0.3]]), stamp=t_hit)  # an obstacle at (2, 0)
        cell = [[2.0, 0.0]]
        assert g.occupancy_at(cell)[0] == 100
        for dt, expect_kept in ((WRAP16, True), (WRAP16 + mem + 0.2, False)):
            h = GlobalElevationMap.from_state(g.get_state())  # a copy of the map
            h.clear_scan(fan(4.0), Pose2D(), mount, 0.0, stamp=t_hit + dt)
            kept = h.occupancy_at(cell)[0] == 100
            assert kept == expect_kept, (t_hit, dt, h.occupancy_at(cell))


def test_integration_cadence_at_unix_times(person_frames):
    """integrate_every = 0.5 s at Unix 4e9 s (float64 steps of 0.48 µs): integrations as often
    as from t = 0."""
    cfg = Config.default()  # integrate_every 0.5 s
    _, frames = person_frames
    counts = []
    for t0 in (0.0, 4e9, 1.8e9 + 0.05):
        m = Mapper(cfg)
        n = 0
        orig = m.integrate

        def counting(stamp=None, _orig=orig):
            nonlocal n
            n += 1
            return _orig(stamp)
        m.integrate = counting
        for f in frames[:100]:
            m.process(dataclasses.replace(f.scan, stamp=f.scan.stamp + t0), f.motor_angles,
                      f.odom_first, f.odom_last)
        counts.append(n)
    assert counts[1] == counts[0] and counts[2] == counts[0], counts


# ----------------------------------------------------------------------------- the window

def test_bay_window_epoch_rebases_after_hours_and_never_wraps(office_cfg):
    """Readings 2 h old are older than any max_age, however the uint8 ticks wrap; a reading
    of now is fresh; Unix-time epochs keep 0.25 s ticks."""
    bay = SlidingBayWindowMap(office_cfg.local_map)
    t0 = 1.8e9 + 0.1
    bay.insert(np.array([[4.0, 0.0, 1.0]]), stamp=t0)
    assert bay.read_count == 1
    t1 = t0 + 7200.0 + 0.25 * 256 * 3  # a whole number of uint8 wraps later, too
    bay.insert(np.array([[4.0, 1.0, 1.2]]), stamp=t1)
    assert bay.read_count == 2
    assert bay.stamp_epoch is not None and t1 - bay.stamp_epoch == pytest.approx(47.75, abs=0.25)
    assert bay.clear_older_than(t1, 10.0) == 1   # the 2 h old one, not the new one
    assert bay.read_count == 1
    assert bay.clear_older_than(t1 + 5.0, 10.0) == 0


# ----------------------------------------------------------------------------- odometry

def test_stream_odometry_at_unix_times_interpolates_and_keeps_60_s():
    from baywindow.live import StreamOdometry

    odo = StreamOdometry(clock="host", wait=0.0, hold=0.5)
    t0 = (4e9 // WRAP16) * WRAP16 - 30.0
    for k in range(1200):  # 120 s at 10 Hz, v = 0.25 m/s
        t = t0 + 0.1 * k
        odo.feed(t, Pose2D(0.25 * 0.1 * k, 0.0, 0.0))
    t_q = t0 + 0.1 * 1150 + 0.037
    p = odo.lookup(t_q)
    assert p is not None and p.x == pytest.approx(0.25 * (t_q - t0), abs=1e-5)
    assert odo.lookup(t0 + 0.1 * 1199 + 0.4) is not None   # within hold
    assert odo.lookup(t0 + 0.1 * 1199 + 0.7) is None       # past hold
    odo.close()


# ----------------------------------------------------------------------------- bags

def test_bag_replay_across_a_stamp_wrap_at_unix_time(office_cfg, tmp_path):
    """A ROS 1 bag whose stamps (Unix, 1.8e9 s) cross a 6553.6 s multiple: stamps come back
    exact and monotonic, the map equals the direct one, and ``baywindow replay`` maps it."""
    pytest.importorskip("rosbags")
    from baywindow.cli import main
    from baywindow.io.bag import BagReport, read_bag, write_bag

    path = Path(segments=[("forward", 1.0)], wait=4.0, speed=0.25)
    sim = Simulation(closed_room(), office_cfg, path, sensor=URG04LX(noise=0.0), seed=0)
    t0 = (1.8e9 // WRAP16 + 1) * WRAP16 - 5.0
    frames = [(dataclasses.replace(f.scan, stamp=f.scan.stamp + t0),
               (float(f.motor_angles[0]), float(f.motor_angles[-1])), f.odom_first, f.odom_last)
              for f in sim.frames(10.0)]
    bag = write_bag(tmp_path / "wrap.bag", frames, ros1=True)
    rep = BagReport(str(bag))
    got = list(read_bag(bag, report=rep))
    assert len(got) == len(frames) and not rep.warnings
    st = np.array([g[0].stamp for g in got])
    assert np.array_equal(st, [f[0].stamp for f in frames]) and np.all(np.diff(st) > 0)

    def mapped(fr):
        m = Mapper(office_cfg)
        for s, a, o1, o2 in fr:
            m.process(s, a, o1, o2)
        m.integrate()
        return m.global_map.occupancy()
    assert np.array_equal(mapped(frames), mapped([g[:4] for g in got]))
    assert main(["replay", str(bag), "--out", str(tmp_path / "out"), "--config",
                 str(OFFICE_YAML), "--no-progress"]) == 0
    assert (tmp_path / "out" / "occupancy.pgm").exists()
