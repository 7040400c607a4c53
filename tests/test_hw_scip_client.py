"""A SCIP 2.0 client written only from the protocol's documentation (the SCIP 2.0
specification and docs/PROTOCOLS.md), sharing no code with ``baywindow.hw.hokuyo`` or
``baywindow.hw.scip``, against the URG emulator: VV/PP/II/GD/MD/TM exchanges, steps, cluster
and skip, commands mid-stream, and protocol errors (issue 17, item 6)."""

import socket
import time

import numpy as np
import pytest

from baywindow.hw.urg_emulator import URGEmulator


# ---------------------------------------------------------------- the client, from the spec
def csum(data: bytes) -> int:
    """SCIP: the sum of the bytes, lower 6 bits, plus 0x30."""
    return (sum(data) & 0x3F) + 0x30


def value(chars: bytes) -> int:
    n = 0
    for c in chars:
        n = n * 64 + (c - 0x30)
    return n


class Client:
    def __init__(self, port: int) -> None:
        self.s = socket.create_connection(("127.0.0.1", port), timeout=5.0)
        self.rx = b""

    def close(self):
        self.s.close()

    def send(self, text: str, end: bytes = b"\n") -> None:
        self.s.sendall(text.encode() + end)

    def line(self) -> bytes:
        while b"\n" not in self.rx:
            chunk = self.s.recv(65536)
            if not chunk:
                raise ConnectionError("closed")
            self.rx += chunk
        ln, _, self.rx = self.rx.partition(b"\n")
        return ln

    def reply(self) -> tuple[bytes, list[bytes]]:
        """One reply: its echo and the lines up to the empty one."""
        echo = self.line()
        lines = []
        while (ln := self.line()) != b"":
            lines.append(ln)
        return echo, lines

    @staticmethod
    def status(ln: bytes) -> str:
        assert len(ln) == 3 and ln[2] == csum(ln[:2]), ln
        return ln[:2].decode()

    def ask(self, text: str) -> tuple[str, list[bytes]]:
        self.send(text)
        echo, lines = self.reply()
        assert echo == text.encode()
        return self.status(lines[0]), lines[1:]

    @staticmethod
    def info(lines: list[bytes]) -> dict[str, str]:
        out = {}
        for ln in lines:
            body, check = ln[:-2], ln[-1]
            assert ln[-2:-1] == b";" and check == csum(body), ln
            k, v = body.decode().split(":", 1)
            out[k] = v
        return out

    @staticmethod
    def data(lines: list[bytes], width: int) -> tuple[int, list[int]]:
        stamp = lines[0]
        assert len(stamp) == 5 and stamp[4] == csum(stamp[:4])
        joined = b""
        for ln in lines[1:]:
            assert len(ln) <= 65 and ln[-1] == csum(ln[:-1]), ln
            joined += ln[:-1]
        assert len(joined) % width == 0
        return value(stamp[:4]), [value(joined[i:i + width])
                                  for i in range(0, len(joined), width)]


def world(k):
    r = (np.arange(682) * 5 + 300 + k) % 4000 + 20
    r[100] = 7       # an error code in the middle of a cluster
    r[200:203] = 1   # a cluster of nothing but errors
    return r


@pytest.fixture
def client():
    emu = URGEmulator(world)
    c = Client(emu.port)
    yield c, emu
    c.close()
    emu.close()


def to_scip2(c):
    c.send("VV")
    echo, lines = c.reply()
    assert echo == b"VV" and lines == [b"E"]  # SCIP 1.1 at boot
    c.send("SCIP2.0")
    assert c.reply() == (b"SCIP2.0", [b"0"])


# ---------------------------------------------------------------- the exchanges
def test_information_commands(client):
    c, _ = client
    to_scip2(c)
    st, lines = c.ask("VV")
    assert st == "00" and c.info(lines)["PROT"].startswith("SCIP 2.0")
    st, lines = c.ask("PP")
    pp = c.info(lines)
    assert (pp["AMIN"], pp["AMAX"], pp["ARES"], pp["AFRT"], pp["SCAN"]) == \
        ("44", "725", "1024", "384", "600")
    st, lines = c.ask("II")
    ii = c.info(lines)
    assert st == "00" and ii["LASR"] == "OFF" and len(ii["TIME"]) == 4
    assert c.ask("BM")[0] == "00" and c.ask("BM")[0] == "02"  # already on
    assert c.info(c.ask("II")[1])["LASR"] == "ON"


def test_gd_honours_steps_and_cluster(client):
    c, _ = client
    to_scip2(c)
    assert c.ask("GD0044072500")[0] == "10"  # laser off
    c.ask("BM")
    st, lines = c.ask("GD0100020000")
    _, v = c.data(lines, 3)
    assert st == "00" and v == list(world(0)[100 - 44:200 - 44 + 1])  # 101 values, not 682
    st, lines = c.ask("GD0240025903")  # steps 240-259 in clusters of 3: the minimum
    _, v = c.data(lines, 3)
    raw = world(1)[240 - 44:259 - 44 + 1]
    want = [min(x for x in g if x >= 20) if any(x >= 20 for x in g) else min(g)
            for g in (raw[i:i + 3] for i in range(0, 20, 3))]
    assert v == want and len(v) == 7
    st, lines = c.ask("GS0000004300")  # outside the measurable steps: error codes
    _, v = c.data(lines, 2)
    assert all(x < 20 for x in v) and len(v) == 44


def test_time_stamps_and_tm(client):
    c, _ = client
    to_scip2(c)
    assert c.ask("TM1")[0] == "04"  # not in adjust mode
    assert c.ask("TM2")[0] == "03"
    assert c.ask("TM0")[0] == "00" and c.ask("TM0")[0] == "02"
    st, lines = c.ask("TM1")
    t1 = value(lines[0][:4])
    assert st == "00" and lines[0][4] == csum(lines[0][:4])
    time.sleep(0.03)
    t2 = value(c.ask("TM1")[1][0][:4])
    assert t2 > t1  # a free-running clock
    assert c.ask("TM9")[0] == "01"
    assert c.ask("TM2")[0] == "00"


def test_md_count_skip_and_tag(client):
    c, _ = client
    to_scip2(c)
    c.send("MD0044072500103;mytag")
    echo, lines = c.reply()
    assert echo == b"MD0044072500103;mytag" and c.status(lines[0]) == "00" and len(lines) == 1
    stamps = []
    for left in (2, 1, 0):
        echo, lines = c.reply()
        assert echo == f"MD00440725001{left:02d};mytag".encode()
        assert c.status(lines[0]) == "99"
        stamp, v = c.data(lines[1:], 3)
        stamps.append(stamp)
        assert len(v) == 682
    assert np.diff(stamps).tolist() == [200, 200]  # skip 1: every other rotation
    assert c.info(c.ask("II")[1])["LASR"] == "OFF"  # off after the last scan


def test_commands_mid_stream(client):
    c, _ = client
    to_scip2(c)
    c.send("MS0044072500000")
    assert c.status(c.reply()[1][0]) == "00"
    echo, lines = c.reply()
    assert echo == b"MS0044072500000" and c.status(lines[0]) == "99"
    c.send("II")  # answered between scans; the stream goes on
    seen_ii = False
    for _ in range(200):
        echo, lines = c.reply()
        if echo == b"II":
            seen_ii = c.status(lines[0]) == "00" and c.info(lines[1:])["LASR"] == "ON"
            break
        assert echo == b"MS0044072500000"
    assert seen_ii
    echo, lines = c.reply()
    assert echo == b"MS0044072500000"  # still streaming
    c.send("QT", end=b"\r")  # CR alone ends a request too
    for _ in range(200):  # scans already sent come first, then the QT reply, then silence
        echo, lines = c.reply()
        if echo == b"QT":
            break
    assert c.status(lines[0]) == "00"
    st, lines = c.ask("GD0044004400")  # quiet again (and the laser is off)
    assert st == "10"


def test_protocol_errors_keep_the_server_alive(client):
    c, emu = client
    to_scip2(c)
    assert c.ask("MD00440725000xx")[0] == "07"   # the bad count
    assert c.ask("MD0044072500x00")[0] == "06"
    assert c.ask("MDxx44072500000")[0] == "01"
    assert c.ask("GD0044099900")[0] == "04"
    assert c.ask("GD0300010000")[0] == "05"
    assert c.ask("GD00440725")[0] == "0C"
    assert c.ask("XY")[0] == "0E"
    assert c.ask("VV;" + "a" * 17)[0] == "0G"
    assert c.ask("VV")[0] == "00"  # still answering
    c.close()
    other = Client(emu.port)  # and the next client is served (one at a time, as over USB)
    try:
        other.send("SCIP2.0")
        assert other.reply() == (b"SCIP2.0", [b"0"])
    finally:
        other.close()
    assert emu.errors == []


def test_rs_mid_stream_stops_it_and_resets_the_clock(client):
    c, _ = client
    to_scip2(c)
    c.ask("TM0")
    time.sleep(0.2)
    before = value(c.ask("TM1")[1][0][:4])  # at least 200 ms since the emulator started
    c.ask("TM2")
    c.send("MD0044072500000")
    assert c.status(c.reply()[1][0]) == "00"
    assert c.reply()[0] == b"MD0044072500000"
    c.send("RS")
    for _ in range(200):
        echo, lines = c.reply()
        if echo == b"RS":
            break
    assert c.status(lines[0]) == "00"
    assert c.info(c.ask("II")[1])["LASR"] == "OFF"
    c.ask("TM0")
    after = value(c.ask("TM1")[1][0][:4])
    assert before >= 200 and after < before  # the timer restarted at RS
