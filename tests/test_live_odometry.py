"""StreamOdometry's clock checks, holds and warnings on synthetic streams (no sockets, no
sleeping): what the session-15 review found untested. The outsider's real-time runs are in
tests/test_outsider_live.py."""

from __future__ import annotations

import itertools
import math
import random
import warnings

import pytest

from baywindow.geometry import Pose2D
from baywindow.live import OdometryWarning, StreamOdometry

T0 = 1.8e9  # a host clock's seconds


def drive(t: float) -> Pose2D:
    return Pose2D(0.25 * t, 0.0, 0.0)


def feed_stream(src: StreamOdometry, *, error: float, delay, rate: float = 50.0,
                seconds: float = 5.0, start: float = T0) -> None:
    """Samples of a robot at 0.25 m/s from host time ``start``, stamped by a clock
    ``error`` seconds off, each arriving ``delay(k)`` seconds after it was taken."""
    for k in range(int(seconds * rate)):
        true_t = start + k / rate
        src.feed(true_t + error, drive(true_t - start), received=true_t + delay(k))


def test_a_synchronised_but_delayed_stream_is_not_re_timed():
    """Stamps right, every sample 0.4 s late (an EKF, WiFi): the stamps are the truth and
    must be kept; re-timing them by their arrival would lag the map by the delay."""
    src = StreamOdometry(clock="host", wait=0.5, hold=0.5)
    with warnings.catch_warnings():
        warnings.simplefilter("error", OdometryWarning)
        feed_stream(src, error=0.0, delay=lambda k: 0.4)
        p = src(T0 + 2.0)
    assert src.shift == 0.0 and src.warnings == []
    assert p is not None and p.x == pytest.approx(0.5)


def test_a_clock_ahead_is_re_timed_by_its_error_not_by_the_delay():
    src = StreamOdometry(clock="host")
    rng = random.Random(1)
    feed_stream(src, error=5.0, delay=lambda k: 0.005 + 0.05 * rng.random())
    # the least delayed of the first samples: within the 5–55 ms of delay, never by it all
    assert 5.0 - 0.055 <= src.shift <= 5.0 - 0.005
    with pytest.warns(OdometryWarning, match=r"[45]\.\d+ s ahead of the host clock"):
        p = src(T0 + 2.0)
    assert p is not None and p.x == pytest.approx(0.5, abs=0.055 * 0.25)


def test_a_clock_behind_by_more_than_a_hold_is_re_timed():
    src = StreamOdometry(clock="host", wait=0.5, hold=0.5)
    feed_stream(src, error=-5.0, delay=lambda k: 0.01)
    assert src.shift == pytest.approx(-5.01, abs=0.01)
    with pytest.warns(OdometryWarning, match="behind the host clock"):
        p = src(T0 + 2.0)
    assert p is not None and p.x == pytest.approx(0.5, abs=0.01)


def test_the_shift_does_not_flicker_at_the_threshold():
    """A clock 0.28 s ahead with 0–60 ms of jitter: re-timed once, then left alone (the
    review saw 223 flips in 60 s)."""
    src = StreamOdometry(clock="host")
    rng = random.Random(2)
    shifts = []
    for k in range(50 * 60):
        true_t = T0 + k / 50.0
        src.feed(true_t + 0.28, drive(true_t - T0), received=true_t + 0.06 * rng.random())
        shifts.append(src.shift)
    changes = sum(1 for a, b in itertools.pairwise(shifts) if a != b)
    assert changes == 1 and src.shift == pytest.approx(0.28, abs=0.01)
    # a clock right at the threshold: its least delayed sample 5 ms over it for half a second,
    # then 5 ms under it, and so on: still one re-timing, kept
    src = StreamOdometry(clock="host")
    shifts = []
    for k in range(50 * 20):
        true_t = T0 + k / 50.0
        delay = 0.0 if (k // 25) % 2 == 0 else 0.01
        src.feed(true_t + 0.255, drive(true_t - T0), received=true_t + delay)
        shifts.append(src.shift)
    assert sum(1 for a, b in itertools.pairwise(shifts) if a != b) == 1


def test_run_seconds_sent_as_host_time_are_re_timed_and_named():
    src = StreamOdometry(clock="host")
    feed_stream(src, error=-T0, delay=lambda k: 0.01)  # t = seconds since the start
    with pytest.warns(OdometryWarning, match="seconds since the sender started"):
        p = src(T0 + 1.0)
    assert p is not None and p.x == pytest.approx(0.25, abs=0.01)


def test_host_time_sent_on_the_run_clock_is_re_timed_from_the_mapping_loop():
    """The review's first finding: the loop's queries (not the emulated rig's pose calls)
    must re-time host-time samples on clock=run; they were all 'early' before."""
    src = StreamOdometry(clock="run", wait=0.0)
    for k in range(30):
        src.feed(T0 + 0.1 * k, drive(0.1 * k))  # host time, where run seconds belong
    with pytest.warns(OdometryWarning, match="look like host time"):
        poses = [src(100.0 + 0.1 * k) for k in range(5)]  # the loop: scan stamps
    assert all(p is not None for p in poses) and src.early == 0
    assert src.shift == pytest.approx(T0 + 2.9, abs=1e-6)


def test_a_track_fed_without_arrival_times_is_taken_as_it_is():
    """Samples from a log or a simulation (no ``received``) are not checked against the
    host clock: stamps in the past stay."""
    src = StreamOdometry(clock="host", wait=0.0)
    for k in range(30):
        src.feed(1000.0 + 0.1 * k, drive(0.1 * k))
    p = src(1000.35)
    assert p is not None and src.shift == 0.0 and p.x == pytest.approx(0.25 * 0.35)


def test_a_warning_turned_into_an_error_does_not_end_the_receiver(monkeypatch):
    """Warnings are raised on the thread that asks for poses, never inside feed (the UDP
    receiver's thread): an error filter there stops the query, not the stream."""
    src = StreamOdometry(clock="host")
    with warnings.catch_warnings():
        warnings.simplefilter("error", OdometryWarning)
        feed_stream(src, error=5.0, delay=lambda k: 0.01)  # re-timed in feed: no raise
        assert src.samples == 250
        with pytest.raises(OdometryWarning):
            src(T0 + 1.0)


def test_silence_and_start_are_said_once_each_and_not_spent_on_a_clock_check():
    src = StreamOdometry(clock="host", wait=0.0, hold=0.5)
    with pytest.warns(OdometryWarning, match="no sample yet"):
        assert src(T0) is None
    # two samples of a stream 5 s behind: too few to judge its clock, so no 'silent' yet
    for k in range(2):
        src.feed(T0 - 5.0 + 0.02 * k, drive(0.02 * k), received=T0 + 0.02 * k)
    assert src(T0 + 0.1) is None and src.warnings == [src.warnings[0]]
    for k in range(2, 10):  # enough samples: re-timed, and mapped
        src.feed(T0 - 5.0 + 0.02 * k, drive(0.02 * k), received=T0 + 0.02 * k)
    with pytest.warns(OdometryWarning, match="behind"):
        assert src(T0 + 0.15) is not None
    # the stream stops: more than hold past its newest sample, said once
    with pytest.warns(OdometryWarning, match="newest sample is"):
        assert src(T0 + 1.0) is None
    assert src(T0 + 2.0) is None
    assert sum("newest sample" in w for w in src.warnings) == 1
    assert src.stale == 3 and not math.isnan(src.shift)  # (the first while the clock was
    # unsure: not mapped, not said)


@pytest.mark.parametrize("url, words", [
    ("udp://127.0.0.1:99999", "port must be a number from 0 to 65535"),
    ("udp://127.0.0.1:0?clock=host&clock=run", "clock given more than once"),
    ("udp://127.0.0.1:0?hold=-1", "hold = '-1'"),
])
def test_odometry_url_mistakes_are_named(url, words):
    from baywindow.live import OdometryError, open_odometry

    with pytest.raises(OdometryError, match=words):
        open_odometry(url)


def test_open_odometry_takes_hold():
    from baywindow.live import open_odometry

    with open_odometry("udp://127.0.0.1:0?hold=1.5&wait=0.2") as src:
        assert (src.hold, src.wait, src.clock) == (1.5, 0.2, "host")


def test_two_motor_angles_as_an_array_say_to_pass_a_tuple():
    """(The wraps round's side note.) ``Mapper.process`` takes per-beam angles as an array and
    the first and last beam's as a tuple; an array of two says so."""
    import numpy as np

    from baywindow import Config, Mapper
    from baywindow.scan import LaserScan

    scan = LaserScan(ranges=np.full(10, 2.0), angle_min=-1.0, angle_increment=0.2,
                     time_increment=1e-4, range_min=0.02, range_max=5.6, stamp=0.0,
                     scan_time=0.1)
    with pytest.raises(ValueError, match=r"shape \(2,\): expected \(10,\).*tuple"):
        Mapper(Config()).process(scan, np.array([0.0, 0.1]), Pose2D(), Pose2D())
