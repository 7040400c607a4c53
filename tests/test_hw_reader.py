"""The Hokuyo reader against hand-scripted byte streams on a virtual clock (issue 17, items 1-5).

A :class:`ScriptedURG` stands in for the pyserial port: it answers the start-up commands as a
URG-04LX does, and the test schedules what arrives when (scans, garbage, silence, a babbling
port). Time is virtual: a read that waits advances the clock to the next arrival or to the end
of its timeout, so seconds of silence or babble cost nothing and the time the reader spent can
be checked exactly.
"""

import bisect
import math

import numpy as np
import pytest
import serial

from baywindow.hw.hokuyo import Hokuyo, HokuyoError, HokuyoTimeout
from baywindow.hw.scip import checksum, encode, encode_block, line

PERIOD = 0.1
MD_ECHO = b"MD0044072500000"


class Clock:
    def __init__(self, t=100.0):
        self.t = t

    def __call__(self):
        return self.t


def info(pairs):
    out = b""
    for k, v in pairs:
        body = k + b":" + v
        out += body + b";" + checksum(body) + b"\n"
    return out


PP = [(b"MODL", b"URG-04LX"), (b"DMIN", b"20"), (b"DMAX", b"5600"), (b"ARES", b"1024"),
      (b"AMIN", b"44"), (b"AMAX", b"725"), (b"AFRT", b"384"), (b"SCAN", b"600")]


def reply(echo, status, body=b""):
    return echo + b"\n" + status + checksum(status) + b"\n" + body + b"\n"


def ranges(k):
    r = (np.arange(682) * 7 + 100 + 13 * k) % 5600
    r[1] = 1000 + k  # which scan this is
    return r


def scan_reply(k, ms, echo=MD_ECHO, status=b"99"):
    """Scan k of a stream with the sensor's 24-bit stamp ``ms``."""
    return reply(echo, status, line(encode(ms % (1 << 24), 4)) + encode_block(ranges(k), 3))


def index_of(scan):
    return round(scan.ranges[1] * 1000) - 1000


class ScriptedURG:
    """A pyserial-like port in front of a scripted URG-04LX on a virtual clock."""

    def __init__(self, clock, *, pp=PP, clock_ms=0):
        self.clock = clock
        self.timeout = None
        self.rx = bytearray()
        self.events = []  # (time, sequence, bytes), sorted
        self._seq = 0
        self.pp = pp
        self.clock_ms = clock_ms  # the sensor's clock at virtual time 0 of this port
        self.t0 = clock.t
        self.written = []
        self.on_md = None  # callable(port, cmd) scheduling the stream
        self.on_gd = None
        self.on_qt = None
        self.closed = False

    # -- the device side
    def at(self, t, data):
        bisect.insort(self.events, (t, self._seq, bytes(data)))
        self._seq += 1

    def now_ms(self):
        return self.clock_ms + round((self.clock.t - self.t0) * 1000)

    def answer(self, cmd):
        now = self.clock.t
        if cmd == b"":
            return
        if cmd == b"QT":
            if self.on_qt is not None:
                self.on_qt(self, cmd)
                return
            self.at(now, reply(cmd, b"00"))
        elif cmd == b"SCIP2.0":
            self.at(now, cmd + b"\n0\n\n")
        elif cmd == b"VV":
            self.at(now, reply(cmd, b"00", info([(b"VEND", b"Hokuyo"), (b"PROT", b"SCIP 2.0")])))
        elif cmd == b"PP":
            self.at(now, reply(cmd, b"00", info(self.pp)))
        elif cmd == b"II":
            self.at(now, reply(cmd, b"00", info([(b"LASR", b"OFF")])))
        elif cmd == b"BM":
            self.at(now, reply(cmd, b"00"))
        elif cmd.startswith(b"MD"):
            self.at(now, reply(cmd, b"00"))
            if self.on_md is not None:
                self.on_md(self, cmd)
        elif cmd.startswith(b"GD"):
            self.on_gd(self, cmd)
        else:
            self.at(now, reply(cmd, b"0E"))

    # -- the pyserial side
    def _deliver(self):
        k = bisect.bisect_right(self.events, (self.clock.t, math.inf))
        if k:
            self.rx += b"".join(e[2] for e in self.events[:k])
            del self.events[:k]

    def read(self, n=1):
        self._deliver()
        if not self.rx and self.timeout:
            t_next = self.events[0][0] if self.events else math.inf
            self.clock.t = max(self.clock.t, min(t_next, self.clock.t + self.timeout))
            self._deliver()
        out = bytes(self.rx[:n])
        del self.rx[:n]
        return out

    def write(self, data):
        self.written.append(bytes(data))
        for cmd in bytes(data).split(b"\n")[:-1]:
            self.answer(cmd)
        return len(data)

    def flush(self):
        pass

    def reset_input_buffer(self):
        self._deliver()
        self.rx.clear()

    def close(self):
        self.closed = True


@pytest.fixture
def rig(monkeypatch):
    """``make(**kw)`` → (Hokuyo, port, clock); reopening gives the next port of ``ports``."""
    clock = Clock()
    ports = []

    def factory(url, timeout=None):
        return ports.pop(0)

    monkeypatch.setattr(serial, "serial_for_url", factory)

    def make(port=None, timeout=0.5, **kw):
        port = port or ScriptedURG(clock, **kw)
        ports.append(port)
        urg = Hokuyo("scripted://", timeout=timeout, connect=False)
        urg._clock = clock  # the reader's deadlines on the virtual clock
        urg._wallclock = lambda: 1e9 + clock.t
        urg._sleep = lambda dt: setattr(clock, "t", clock.t + dt)
        urg.open()
        return urg, port

    make.clock = clock
    make.ports = ports
    return make


def stream_at(port, k0, ms0, n, t0=None, dt=PERIOD, echo=MD_ECHO):
    """Schedule scans k0 … k0+n−1, one per period, stamps from ms0."""
    t0 = port.clock.t + dt if t0 is None else t0
    for j in range(n):
        port.at(t0 + j * dt, scan_reply(k0 + j, ms0 + round(j * dt * 1000), echo=echo))


def consume(urg, n=None):
    out = []
    for s in urg.scans():
        out.append(s)
        if n is not None and len(out) == n:
            break
    return out


def test_scripted_stream_baseline(rig):
    """The script itself: a clean stream is read in full, stamps 100 ms apart."""
    urg, port = rig()
    port.on_md = lambda p, cmd: stream_at(p, 0, 5000, 10)
    got = consume(urg, 10)
    assert [index_of(s) for s in got] == list(range(10))
    assert np.allclose(np.diff([s.stamp for s in got]), 0.1)


# ---------------------------------------------------------------- 1: wedged after a stream
def qt_with_scans_in_flight(port, cmd, in_flight=0.35):
    """QT stops the stream, but what was already sent (the next ``in_flight`` s) arrives
    first; then the QT reply."""
    now = port.clock.t
    port.events = [e for e in port.events if e[0] <= now + in_flight]
    port.at(now + in_flight + 1e-6, reply(cmd, b"00"))


def test_a_stream_left_early_does_not_wedge_the_next(rig):
    """Issue 17.1: leaving scans() must drain the QT reply and the scans in flight; the next
    stream's reply is matched by its full echo, never a stale MD…99."""
    urg, port = rig()
    port.on_qt = qt_with_scans_in_flight
    starts = iter([0, 100, 200])
    port.on_md = lambda p, cmd: stream_at(p, next(starts), p.now_ms(), 30)
    first = consume(urg, 2)
    assert [index_of(s) for s in first] == [0, 1]
    second = consume(urg, 3)  # on main: HokuyoProtocolError (status 99 taken as the answer)
    assert [index_of(s) for s in second] == [100, 101, 102]
    port.on_gd = lambda p, cmd: p.at(p.clock.t, reply(cmd, b"00", line(encode(7, 4))
                                                      + encode_block(ranges(500), 3)))
    assert index_of(urg.scan()) == 500


def test_a_stream_never_closed_is_stopped_by_the_next_command(rig):
    urg, port = rig()
    port.on_qt = qt_with_scans_in_flight
    port.on_md = lambda p, cmd: stream_at(p, 0, p.now_ms(), 30)
    it = urg.scans()
    assert index_of(next(it)) == 0
    port.on_gd = lambda p, cmd: p.at(p.clock.t, reply(cmd, b"00", line(encode(7, 4))
                                                      + encode_block(ranges(500), 3)))
    assert index_of(urg.scan()) == 500
    with pytest.raises(HokuyoError):
        next(it)  # the old stream was stopped; it says so rather than reading the GD's reply


def test_stale_md_reply_is_not_taken_for_the_answer(rig):
    """A stream whose QT was lost: the same MD command's stale 99 replies are skipped."""
    urg, port = rig()
    orig = port.answer

    def answer(cmd):
        if cmd == MD_ECHO:  # two stale scans of an earlier identical stream come first
            now = port.clock.t
            port.at(now, scan_reply(90, 1) + scan_reply(91, 101))
            port.at(now + 0.001, reply(cmd, b"00"))
            stream_at(port, 0, 1000, 5, t0=now + 0.1)
            return
        orig(cmd)

    port.answer = answer
    got = consume(urg, 3)
    assert [index_of(s) for s in got] == [0, 1, 2]


# ---------------------------------------------------------------- 2: a babbling port
def test_a_babbling_port_times_out_within_the_timeout(rig):
    """Issue 17.2: 8 s of bytes without a line feed must not block the reader past its
    timeout, and must not grow its buffer without bound."""
    urg, port = rig(timeout=0.5)

    def babble(p, cmd):
        t = p.clock.t
        for j in range(800):  # 10 bytes every 10 ms for 8 s, no LF
            p.at(t + j * 0.01, b"ABCDEFGHIJ")
        p.at(t + 8.0, reply(cmd, b"00", line(encode(7, 4)) + encode_block(ranges(1), 3)))

    port.on_gd = babble
    t0 = port.clock.t
    with pytest.raises(HokuyoTimeout):
        urg.scan()
    assert port.clock.t - t0 <= 0.5 + 1e-9  # the configured timeout, not 8 s
    assert urg.stats["timeouts"] >= 1
    assert len(urg._buf) <= urg.max_line


def test_babble_with_line_feeds_inside_a_stream_is_bounded(rig):
    """Garbage lines keep arriving: the stream gives up after its silence limit of timeouts,
    counted, instead of reading garbage for ever."""
    urg, port = rig(timeout=0.2)

    def babble(p, cmd):
        t = p.clock.t
        for j in range(20000):
            p.at(t + j * 0.005, b"xx\n")

    port.on_md = babble
    t0 = port.clock.t
    with pytest.raises(HokuyoTimeout):
        consume(urg)
    assert port.clock.t - t0 <= 10 * 0.2 + 0.2 + 1e-9
    assert urg.stats["garbage"] > 0


# ---------------------------------------------------------------- 3: timestamps
def test_reopen_onto_a_rebooted_sensor_keeps_host_time(rig):
    """Issue 17.3: reopen() resets the unwrap state (main: a step of +7776.8 s)."""
    urg, port = rig(clock_ms=7_776_800)
    port.on_md = lambda p, cmd: stream_at(p, 0, p.now_ms(), 5)
    before = consume(urg, 5)
    clock = rig.clock
    port2 = ScriptedURG(clock, clock_ms=0)  # rebooted: its clock restarted at 0
    port2.on_md = lambda p, cmd: stream_at(p, 10, p.now_ms(), 5)
    rig.ports.append(port2)
    clock.t += 1.0
    urg.reopen()
    after = consume(urg, 5)
    step = after[0].stamp - before[-1].stamp
    assert 0.0 < step < 5.0
    assert np.allclose(np.diff([s.stamp for s in after]), 0.1)


def test_a_clock_restart_mid_stream_is_not_a_step_back(rig):
    """Main: −14.9 s. The restarted clock is taken as a new epoch after one confirming
    stamp; every delivered stamp moves forward."""
    urg, port = rig()

    def md(p, cmd):
        stream_at(p, 0, 15_000, 4)
        stream_at(p, 4, 0, 6, t0=p.clock.t + 0.5)

    port.on_md = md
    got = consume(urg, 10)
    steps = np.diff([s.stamp for s in got])
    assert np.all(steps > 0) and np.all(steps < 1.0), steps
    assert urg.stats["clock_jumps"] >= 1


def test_one_wild_stamp_leaves_no_permanent_offset(rig):
    """Main: one checksum-valid stamp 2²³ ms ahead left a +16777 s offset for ever."""
    urg, port = rig()

    def md(p, cmd):
        t = p.clock.t
        for j, ms in enumerate([1000, 1100, 1200, 1300 + (1 << 23) + 500, 1400, 1500, 1600]):
            p.at(t + 0.1 * (j + 1), scan_reply(j, ms))

    port.on_md = md
    got = consume(urg, 7)
    stamps = np.array([s.stamp for s in got])
    assert np.all(np.diff(stamps) > 0) and np.all(np.diff(stamps) < 1.0), np.diff(stamps)
    assert stamps[-1] - stamps[0] == pytest.approx(0.6)
    assert urg.stats["dropped"] == 0  # the odd scan was delivered and its slot accounted


def test_the_24_bit_wrap_still_unwraps(rig):
    urg, port = rig()
    port.on_md = lambda p, cmd: stream_at(p, 0, (1 << 24) - 250, 8)
    got = consume(urg, 8)
    assert np.allclose(np.diff([s.stamp for s in got]), 0.1)
    assert urg.stats["clock_jumps"] == 0


# ---------------------------------------------------------------- 4: exceptions at start-up
@pytest.mark.parametrize("bad", [
    (b"\xff\xfeKEY", b"1"),   # a non-UTF-8 key with a valid checksum
    (b"AMIN", "²".encode()),  # '²'.isdigit() is True, int('²') raises ValueError
    (b"AMIN", b"abc"),        # a required value that is not a number
    (b"SCAN", b"0"),          # 60 / SCAN
    (b"AMAX", b"10"),         # last step before the first
])
def test_bad_information_lines_raise_hokuyo_errors(rig, bad):
    """Issue 17.4: nothing but a HokuyoError escapes from start-up."""
    pp = [kv for kv in PP if kv[0] != bad[0]] + [bad]
    with pytest.raises(HokuyoError):
        rig(pp=pp)


# ---------------------------------------------------------------- 5: every lost scan counted
def check_books(urg, delivered, sent):
    s = urg.stats
    assert s["scans"] == len(delivered)
    assert s["dropped"] == s["bad_checksum"] + s["short"] + s["lost"]
    assert len(delivered) + s["dropped"] == sent, s


def truncated(k, ms, keep=6):
    lines = scan_reply(k, ms).split(b"\n")
    return b"\n".join(lines[:keep]) + b"\n"  # no terminator


def test_truncated_reply_followed_at_once_by_the_next(rig):
    """Main: 2 lost, 1 counted."""
    urg, port = rig()

    def md(p, cmd):
        t = p.clock.t
        p.at(t + 0.1, scan_reply(0, 1000))
        p.at(t + 0.2, truncated(1, 1100) + scan_reply(2, 1200))
        p.at(t + 0.3, scan_reply(3, 1300))

    port.on_md = md
    got = consume(urg, 3)
    assert [index_of(s) for s in got] == [0, 2, 3]
    check_books(urg, got, 4)


@pytest.mark.parametrize("stamps_jump", [True, False])
def test_truncated_reply_then_three_seconds_of_silence(rig, stamps_jump):
    """Main: 2 lost, 0 counted. If the sensor's stamps say scans went by during the silence
    (what a real sensor does), they are counted lost too."""
    urg, port = rig(timeout=0.5)
    gap_ms = 3100 if stamps_jump else 100

    def md(p, cmd):
        t = p.clock.t
        p.at(t + 0.1, scan_reply(0, 1000))
        p.at(t + 0.2, truncated(1, 1100))
        p.at(t + 3.2, scan_reply(2, 1100 + gap_ms) + scan_reply(3, 1200 + gap_ms))

    port.on_md = md
    got = consume(urg, 3)
    assert [index_of(s) for s in got] == [0, 2, 3]
    check_books(urg, got, 4 + (30 if stamps_jump else 0))


def test_a_two_second_garbage_burst(rig):
    """Main: 1 lost, 0 counted. The burst took the place of 20 scans (the stamps say so)."""
    urg, port = rig()
    rng = np.random.default_rng(1)

    def md(p, cmd):
        t = p.clock.t
        p.at(t + 0.1, scan_reply(0, 1000))
        p.at(t + 0.2, scan_reply(1, 1100)[:40])  # cut inside its first data line
        for j in range(200):  # 2 s of printable garbage, a line feed now and then
            chunk = bytes(rng.integers(33, 127, 220, dtype=np.uint8))
            if j % 3 == 0 or j == 199:  # it ends with a line feed (else it eats an echo)
                chunk += b"\n"
            p.at(t + 0.2 + 0.01 * j, chunk)
        p.at(t + 2.3, scan_reply(22, 3200) + scan_reply(23, 3300))

    port.on_md = md
    got = consume(urg, 3)
    assert [index_of(s) for s in got] == [0, 22, 23]
    check_books(urg, got, 24)
    assert urg.stats["garbage"] > 0
