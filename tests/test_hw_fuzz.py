"""Fuzzing the hardware adapters with hypothesis (issue 17): byte streams into the reader and
SDO writes into the virtual drive. Never a hang past the configured timeouts, never an
exception that is not the adapter's own, the counters always adding up."""

import itertools

import canopen
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from baywindow.hw.epos2_emulator import TYPICAL, EmulatedClock, VirtualEpos2
from baywindow.hw.hokuyo import HokuyoError
from conftest import virtual_can_pair
from test_hw_reader import PP, ScriptedURG, index_of, ranges, reply, scan_reply

TIMEOUT = 0.2

# one piece of a stream: what arrives, and after how long
piece = st.one_of(
    st.tuples(st.just("scan"), st.integers(1, 40)),            # a good scan, stamp step ×10 ms
    st.tuples(st.just("cut"), st.integers(1, 2000)),           # a scan cut after n bytes
    st.tuples(st.just("flip"), st.integers(0, 2100)),          # a scan with one byte changed
    st.tuples(st.just("bytes"), st.binary(min_size=1, max_size=400)),
    st.tuples(st.just("lines"), st.lists(st.binary(max_size=80), max_size=5)),
    st.tuples(st.just("silence"), st.floats(0.0, 1.0)),
    st.tuples(st.just("status"), st.sampled_from([b"00", b"21", b"99", b"5X"])),
)


def script(pieces):
    """The bytes and arrival times of a stream; which scans were sent intact."""
    t, ms, out, good = 0.0, 1000, [], []
    for k, (kind, arg) in enumerate(pieces):
        if kind == "silence":
            t += arg
            continue
        t += 0.01
        if kind == "scan":
            ms += 10 * arg
            out.append((t, scan_reply(k, ms)))
            good.append(k)
        elif kind == "cut":
            ms += 100
            out.append((t, scan_reply(k, ms)[:arg]))
        elif kind == "flip":
            ms += 100
            b = bytearray(scan_reply(k, ms))
            i = arg % len(b)
            b[i] = (b[i] + 1) % 256
            out.append((t, bytes(b)))
        elif kind == "bytes":
            out.append((t, arg))
        elif kind == "lines":
            out.append((t, b"".join(ln.replace(b"\n", b"") + b"\n" for ln in arg)))
        elif kind == "status":
            out.append((t, reply(b"MD0044072500000", arg)))
    return out, good, t


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(piece, max_size=25))
def test_byte_streams_into_the_reader(monkeypatch_once, pieces):
    make = monkeypatch_once
    urg, port = make()
    events, good, t_script = script(pieces)
    t0 = port.clock.t

    def md(p, cmd):
        for t, data in events:
            p.at(p.clock.t + t, data)

    port.on_md = md
    delivered = []
    try:
        for s in urg.scans():
            delivered.append(s)
    except HokuyoError:
        pass  # the reader's own errors are allowed; anything else fails the test
    # never a hang: the script, then one line timeout for a reply it left open, ten silent
    # ones, and one for the QT's drain
    assert port.clock.t - t0 <= t_script + 0.01 + 12 * TIMEOUT + 1e-6
    s = urg.stats
    assert s["scans"] == len(delivered)
    assert s["dropped"] == s["bad_checksum"] + s["short"] + s["lost"]
    assert min(s.values()) >= 0
    for scan in delivered:  # nothing damaged gets through
        k = index_of(scan)
        assert k in good and np.array_equal(np.round(scan.ranges * 1000), ranges(k))


info_line = st.tuples(st.binary(min_size=0, max_size=6), st.binary(max_size=12))


@settings(max_examples=100, deadline=None)
@given(st.lists(info_line, max_size=4), st.booleans())
def test_information_lines_at_start_up(monkeypatch_once, extra, keep_pp):
    """Checksum-valid PP lines with any bytes: a working sensor or a HokuyoError."""
    make = monkeypatch_once
    pp = (list(PP) if keep_pp else []) + [(k.replace(b"\n", b""), v.replace(b"\n", b""))
                                          for k, v in extra]
    try:
        urg, _ = make(pp=pp)
    except HokuyoError:
        return
    assert 0 <= urg.first_step <= urg.last_step and urg.scan_time > 0


@pytest.fixture(scope="module")
def monkeypatch_once():
    """The scripted-port factory of test_hw_reader, once for the module (hypothesis runs
    many examples in one test call)."""
    import serial

    from baywindow.hw.hokuyo import Hokuyo
    from test_hw_reader import Clock

    mp = pytest.MonkeyPatch()
    ports = []
    mp.setattr(serial, "serial_for_url", lambda url, timeout=None: ports.pop(0))

    def make(**kw):
        clock = Clock()
        port = ScriptedURG(clock, **kw)
        ports.append(port)
        urg = Hokuyo("scripted://", timeout=TIMEOUT, connect=False)
        urg._clock = clock
        urg._wallclock = lambda: 1e9 + clock.t
        urg._sleep = lambda dt: setattr(clock, "t", clock.t + dt)
        try:
            urg.open()
        finally:
            ports.clear()
        return urg, port

    yield make
    mp.undo()


# ---------------------------------------------------------------- SDO writes into the drive
_ids = itertools.count(1)


@pytest.fixture(scope="module")
def drive_bus():
    with virtual_can_pair("fuzz-sdo") as pair:
        yield pair


INDEXES = [0x1000, 0x1001, 0x1003, 0x1017, 0x1018, 0x2001, 0x2210, 0x6040, 0x6041, 0x6060,
           0x6061, 0x6064, 0x6065, 0x6067, 0x606C, 0x607A, 0x607D, 0x607F, 0x6081, 0x6083,
           0x6084, 0x6085, 0x6086, 0x6502, 0x1234]
write = st.one_of(
    st.tuples(st.sampled_from(INDEXES), st.integers(0, 5), st.binary(min_size=1, max_size=4)),
    st.tuples(st.just(0x6040), st.just(0), st.sampled_from(
        [bytes([c, h]) for c in (0x00, 0x02, 0x06, 0x07, 0x0B, 0x0F, 0x1F, 0x3F, 0x5F, 0x80)
         for h in (0, 1)])),
    st.tuples(st.just(0x607A), st.just(0), st.binary(min_size=4, max_size=4)),
)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(write, st.floats(0.0, 3.0)), max_size=25))
def test_sdo_writes_into_the_virtual_drive(drive_bus, writes):
    drive_net, host_net = drive_bus
    nid = next(_ids) % 127 + 1  # ids come back: each example leaves the bus
    clock = EmulatedClock()
    drive = VirtualEpos2(drive_net, nid, clock=clock)
    node = host_net.add_node(nid, canopen.ObjectDictionary())
    node.sdo.RESPONSE_TIMEOUT = 1.0
    try:
        run_writes(drive, node, clock, writes)
    finally:
        drive.close()
        del host_net[nid]


def run_writes(drive, node, clock, writes):
    for (index, sub, data), dt in writes:
        try:
            node.sdo.download(index, sub, data)
        except canopen.SdoAbortedError as exc:
            assert exc.code != 0x08000000, f"0x{index:04X}:{sub} {data!r}: general error"
        clock.advance(dt)
        sw = int.from_bytes(node.sdo.upload(0x6041, 0), "little")
        assert drive.state in TYPICAL and sw & 0x6F == TYPICAL[drive.state] & 0x6F
        assert sw & ~0x1D7F == 0  # only the bits the emulator defines
        lo = int.from_bytes(node.sdo.upload(0x607D, 1), "little", signed=True)
        hi = int.from_bytes(node.sdo.upload(0x607D, 2), "little", signed=True)
        assert lo <= hi and np.isfinite(drive.angle_deg())
        assert int.from_bytes(node.sdo.upload(0x1001, 0), "little") == (
            1 if drive.state == "fault" else 0)
