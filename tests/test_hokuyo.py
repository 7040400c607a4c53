"""The Hokuyo SCIP 2.0 reader against the protocol-level emulator, through a real TCP socket
(pyserial's socket:// URL): start-up, scans, streaming, each fault, reconnect, the clock wrap."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from baywindow import Config, SensorConfig, scan_to_points
from baywindow.hw.hokuyo import Hokuyo, HokuyoDisconnected, HokuyoError
from baywindow.hw.scip import ScipError, checksum, decode, decode_block, encode, encode_block
from baywindow.hw.urg_emulator import Faults, URGEmulator


def source(k: int) -> np.ndarray:
    """Scan k of the emulated world: a ramp that changes every scan, with error codes."""
    r = (np.arange(682) * 7 + 100 + 13 * k) % 5600
    r[::50] = 0  # error code 0: no echo
    r[1] = 1000 + k % 4000  # reading 1 says which scan this is
    return r


def index_of(scan) -> int:
    return round(scan.ranges[1] * 1000) - 1000


def test_scip_helpers_by_hand():
    assert checksum(b"00") == b"P" and checksum(b"99") == b"b"   # PROTOCOLS.md
    assert decode("1Dh") == 5432                                # the SCIP 2.0 manual's example
    assert decode(b"CB") == (0x43 - 0x30) << 6 | (0x42 - 0x30)
    assert encode(5600, 3) == b"1GP" and decode(encode(5600, 3)) == 5600
    with pytest.raises(ScipError, match="outside"):
        decode(b"0\x7f")


@given(st.lists(st.integers(0, 2**18 - 1), min_size=1, max_size=700), st.sampled_from([2, 3]))
def test_blocks_round_trip_across_line_breaks(values, width):
    values = np.array(values) % (1 << (6 * width))
    block = encode_block(values, width)
    lines = block.split(b"\n")[:-1]
    assert all(len(ln) <= 65 for ln in lines)  # 64 data characters and the checksum
    assert np.array_equal(decode_block(lines, width), values)
    if len(lines) > 1:
        bad = [*lines]
        bad[0] = bad[0][:-1] + bytes([((bad[0][-1] - 0x30 + 1) & 0x3F) + 0x30])
        with pytest.raises(ScipError, match="checksum"):
            decode_block(bad, width)


@pytest.fixture
def emulator():
    with URGEmulator(source) as emu:
        yield emu


def test_start_up_and_information(emulator):
    assert not emulator.scip2  # it boots in SCIP 1.1
    with Hokuyo(emulator.url) as urg:
        assert emulator.scip2 and emulator.laser
        assert urg.info["DMAX"] == 5600 and urg.info["MODL"] == "URG-04LX"
        assert urg.info["PROT"] == "SCIP 2.0" and urg.info["LASR"] in ("ON", "OFF")
        assert (urg.first_step, urg.last_step) == (44, 725)
        assert urg.angle_increment == pytest.approx(2 * math.pi / 1024)
        assert urg.scan_time == pytest.approx(0.1)


def test_one_scan_with_gd(emulator):
    with Hokuyo(emulator.url) as urg:
        s = urg.scan()
    assert len(s) == 682
    assert np.array_equal(np.round(s.ranges * 1000).astype(int), source(0))
    assert s.angle_min == pytest.approx((44 - 384) * 2 * math.pi / 1024)
    assert s.time_increment == pytest.approx(0.1 / 1024) and s.range_min == 0.02
    pts = scan_to_points(s, SensorConfig(), 0.0)
    assert len(pts) == 682 - len(range(0, 682, 50))  # the error codes never become points


def stream(urg, n):
    out = []
    for scan in urg.scans():
        out.append(scan)
        if len(out) == n:
            break
    return out


def test_md_stream_and_its_stamps(emulator):
    with Hokuyo(emulator.url) as urg:
        scans = list(urg.scans(count=20))
        assert len(scans) == 20 and urg.stats["dropped"] == 0
        for k, s in enumerate(scans):
            assert np.array_equal(np.round(s.ranges * 1000).astype(int), source(k))
        assert np.allclose(np.diff([s.stamp for s in scans]), 0.1)
        more = stream(urg, 5)  # endless stream, stopped with QT by leaving the loop
        assert len(more) == 5
        assert urg.scan() is not None  # the sensor answers again after the stream


def test_clock_wrap_is_unwrapped():
    with URGEmulator(source, clock_start_ms=(1 << 24) - 450) as emu, Hokuyo(emu.url) as urg:
        stamps = [s.stamp for s in urg.scans(count=12)]
    assert np.allclose(np.diff(stamps), 0.1)  # through the 24-bit wrap after 4 scans


@pytest.mark.parametrize("faults", [Faults(bad_checksum=0.3, seed=1), Faults(garbage=0.5, seed=2),
                                    Faults(drop_line=0.3, seed=3),
                                    Faults(bad_line=0.01, seed=4)])
def test_faults_drop_scans_and_nothing_corrupt_gets_through(faults):
    with URGEmulator(source, faults=faults) as emu, Hokuyo(emu.url) as urg:
        delivered = 0
        for s in urg.scans(count=99):
            k = index_of(s)
            assert np.array_equal(np.round(s.ranges * 1000).astype(int), source(k)), k
            delivered += 1
        assert urg.stats["scans"] == delivered
        assert urg.stats["dropped"] == emu.corrupted and delivered + emu.corrupted == 99
        if faults.garbage:
            assert urg.stats["garbage"] > 0 and urg.stats["dropped"] == 0


def test_one_percent_of_lines_corrupted():
    """1 % of the data lines corrupted: every clean scan arrives, no corrupt one does."""
    with URGEmulator(source, faults=Faults(bad_line=0.01, seed=5)) as emu, \
            Hokuyo(emu.url) as urg:
        got = [s for _ in range(5) for s in urg.scans(count=99)]
        assert len(got) + emu.corrupted == 5 * 99
        for s in got:
            assert np.array_equal(np.round(s.ranges * 1000).astype(int), source(index_of(s)))
        assert 0 < emu.corrupted < 0.5 * 5 * 99


def test_ten_minutes_of_clean_stream():
    with URGEmulator(source) as emu, Hokuyo(emu.url) as urg:
        scans = stream(urg, 6000)  # 10 min at 10 scans/s, faster than real time
        assert len(scans) == 6000 and urg.stats["dropped"] == 0
        assert np.allclose(np.diff([s.stamp for s in scans]), 0.1)


def test_disconnect_and_reopen():
    with URGEmulator(source, faults=Faults(disconnect_after=30)) as emu:
        urg = Hokuyo(emu.url)
        with pytest.raises(HokuyoDisconnected):
            for _ in urg.scans():
                pass
        emu.faults.disconnect_after = None
        urg.reopen()
        assert len(list(urg.scans(count=3))) == 3
        urg.close()
        urg.close()  # twice is fine


def test_nothing_but_hokuyo_errors_escape():
    with pytest.raises(HokuyoError):
        Hokuyo("socket://127.0.0.1:1", timeout=0.2)  # nobody listening
    with pytest.raises(HokuyoError):
        Hokuyo("/dev/does-not-exist", timeout=0.2)


def test_scans_feed_the_mapper(emulator):
    from baywindow import Mapper, Pose2D

    cfg = Config.from_dict({"sensor": {"mount_z": 0.4}})
    m = Mapper(cfg)
    with Hokuyo(emulator.url) as urg:
        for s in urg.scans(count=5):
            m.process(s, (0.0, 0.05), Pose2D(), Pose2D())
    assert m.scans == 5 and m.points > 0


def test_example_prints_scans_from_the_emulator():
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "examples" / "print_scans.py"
    res = subprocess.run([sys.executable, str(script), "--emulate", "--count", "3"],
                         capture_output=True, text=True, check=False, timeout=60)
    assert res.returncode == 0, res.stderr
    assert res.stdout.count("of 682 beams") == 3 and "'dropped': 0" in res.stdout


def test_ten_minutes_with_corrupt_lines_a_garbage_burst_and_a_disconnect_every_minute():
    """Issue 17: 6000 scans (10 min of sensor time, streamed as fast as the socket goes) with
    1 % of all lines corrupted, a 2 s garbage burst in place of 20 scans, and the connection
    cut half-way through a reply every minute. Every clean scan is delivered, every other one
    is counted, and delivered + dropped equals the number sent."""
    faults = Faults(corrupt_line=0.01, burst_at=2050, burst_scans=20, disconnect_every=600,
                    stop_after=6000, seed=11)
    with URGEmulator(source, faults=faults) as emu:
        urg = Hokuyo(emu.url)
        delivered, disconnects = 0, 0
        while True:
            try:
                for s in urg.scans():
                    got = np.round(s.ranges * 1000).astype(int)
                    k = index_of(s)
                    assert np.array_equal(got, source(k)) or np.array_equal(got, source(k + 4000))
                    delivered += 1
            except HokuyoDisconnected:
                disconnects += 1
                if emu.scans_sent >= 6000:
                    break
                urg.reopen()
        urg.close()
        st = urg.stats
        assert emu.scans_sent == 6000 and disconnects == 10
        assert 0.2 * 6000 < emu.corrupted < 0.5 * 6000  # ≈ 36 lines a scan, 1 % each
        assert delivered == st["scans"] == emu.scans_sent - emu.corrupted  # every clean one
        assert st["dropped"] == emu.corrupted == st["bad_checksum"] + st["short"] + st["lost"]
        assert delivered + st["dropped"] == emu.scans_sent
        assert st["garbage"] > 0 and st["lost"] >= 20 - 5  # the burst's scans, by their stamps


def test_a_slow_consumer_leaves_a_stream_and_the_sensor_answers_at_once():
    """Issue 17.1 against the real-time emulator: a consumer taking 0.25 s a scan leaves the
    stream; the scans in flight are drained and the next GD is answered."""
    import time

    with URGEmulator(source, realtime=True) as emu, Hokuyo(emu.url) as urg:
        for n, _ in enumerate(urg.scans(), 1):
            time.sleep(0.25)
            if n == 3:
                break
        s = urg.scan()
        assert len(s) == 682 and urg.stats["discarded"] >= 1
        assert len(list(urg.scans(count=2))) == 2


def test_reopen_after_the_sensor_rebooted():
    with URGEmulator(source, clock_start_ms=7_776_800) as emu:
        urg = Hokuyo(emu.url)
        before = list(urg.scans(count=3))
        emu.reboot(clock_start_ms=0)  # power cycle: the connection drops, the clock restarts
        with pytest.raises(HokuyoDisconnected):
            list(urg.scans(count=3))
        urg.reopen()
        after = list(urg.scans(count=3))
        urg.close()
    assert 0.0 < after[0].stamp - before[-1].stamp < 10.0  # host time, not the sensor's
    assert np.allclose(np.diff([s.stamp for s in after]), 0.1)
