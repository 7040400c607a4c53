"""An outsider's round on a live run that lasts hours, and on what survives when it ends badly.

Written by a helper playing a robotics engineer who runs ``baywindow run`` for hours (a Hokuyo
URG-04LX on pyserial SCIP 2.0, swept by an EPOS2 over CANopen, odometry over UDP), from the
user documentation only (README.md, docs/hardware.md, docs/odometry.md, docs/troubleshooting.md,
docs/getting-started.md, ``baywindow run --help``), not from the implementation.

Several tests are for behaviour the lead engineer is building now (a run stopped by a signal or
a failing device keeps its maps, checkpoints, ``--record``); they fail on main (37c041f) as
expected. The SCIP 2.0 peer here is written from /work/shared/PROTOCOLS.md, not from
baywindow's emulator.
"""

from __future__ import annotations

import itertools
import math
import os
import re
import resource
import signal
import socket
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest

from baywindow import Config
from baywindow.io import load_map, maps_equal
from baywindow.io.mapfile import MapFileError

BAYWINDOW = str(Path(sys.executable).parent / "baywindow")
MAP_FILES = ("global_map.npz", "local_map.npz", "occupancy.pgm", "occupancy.yaml")


# --------------------------------------------------------------------------------------------
# the CLI, as a user starts it


def _env() -> dict:
    env = dict(os.environ)
    env.setdefault("PYTHONPATH", str(Path(__file__).resolve().parents[1] / "src"))
    return env


def _default_signals() -> None:
    # A shell's background job (or a CI runner) may start us with SIGINT ignored; a user's
    # terminal does not. Give the child the terminal's dispositions.
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


class Run:
    """``baywindow run`` in a subprocess, its stderr read as it comes."""

    def __init__(self, args, *, preexec=None):
        self.proc = subprocess.Popen([BAYWINDOW, "run", *args], stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, env=_env(),
                                     preexec_fn=preexec or _default_signals)
        self.err = bytearray()
        self.out = bytearray()
        self._t = [threading.Thread(target=self._pump, args=(self.proc.stderr, self.err),
                                    daemon=True),
                   threading.Thread(target=self._pump, args=(self.proc.stdout, self.out),
                                    daemon=True)]
        for t in self._t:
            t.start()

    @staticmethod
    def _pump(stream, buf):
        while True:
            b = stream.read1(4096) if hasattr(stream, "read1") else stream.read(4096)
            if not b:
                return
            buf.extend(b)

    def progress(self) -> int:
        """The newest scan count the progress bar showed (0 before any)."""
        # "433/1000001 [" with a total, "433scan [" without one (--duration inf)
        found = re.findall(rb"(\d+)(?:/\d+|scan) \[", bytes(self.err))
        return int(found[-1]) if found else 0

    def wait_scans(self, n: int, limit: float = 90.0) -> int:
        end = time.monotonic() + limit
        while time.monotonic() < end:
            if self.proc.poll() is not None:
                raise AssertionError(f"run ended early ({self.proc.returncode}): {self.text()}")
            if self.progress() >= n:
                return self.progress()
            time.sleep(0.1)
        raise AssertionError(f"no {n} scans within {limit} s: {self.text()[-500:]}")

    def finish(self, limit: float = 60.0) -> int:
        try:
            rc = self.proc.wait(limit)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            raise AssertionError(
                f"run did not end within {limit} s: {self.text()[-800:]}") from None
        for t in self._t:
            t.join(5)
        return rc

    def text(self) -> str:
        return (bytes(self.out) + b"\n" + bytes(self.err)).decode(errors="replace")

    def lines(self) -> list[str]:
        """stdout and stderr lines, the progress bar's carriage-return frames left out."""
        txt = self.text().replace("\r", "\n")
        return [ln for ln in txt.splitlines() if ln.strip() and "scan/s" not in ln
                and not re.match(r"run:\s+\d+%", ln)]

    def kill(self):
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


def _run_cli(args, timeout=120):
    return subprocess.run([BAYWINDOW, *args], capture_output=True, text=True, env=_env(),
                          timeout=timeout, preexec_fn=_default_signals)


def _assert_maps_written(out: Path):
    missing = [f for f in MAP_FILES if not (out / f).is_file()]
    assert not missing, f"not written to {out}: {missing} (there: {sorted(os.listdir(out))})"
    g = load_map(out / "global_map.npz")
    known = int((g.occupancy() >= 0).sum())
    assert known > 0, "the global map written knows no cell"
    return g


@pytest.fixture(scope="module")
def warm(tmp_path_factory):
    """Compile the kernels once (numba's cache), so later runs start at once."""
    out = tmp_path_factory.mktemp("warm")
    r = _run_cli(["run", "--emulate", "--duration", "2", "--out", str(out), "--no-progress"],
                 timeout=300)
    assert r.returncode == 0, r.stderr
    return out


# --------------------------------------------------------------------------------------------
# 1. Ctrl-C and SIGTERM during a long run


@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 0), (signal.SIGTERM, 0)],
                         ids=["SIGINT", "SIGTERM"])
def test_signal_mid_run_writes_the_maps_so_far(warm, tmp_path, sig, code):
    """A long run stopped by Ctrl-C or SIGTERM writes the same map files as a finished run,
    says it stopped early, and exits 0 (on main: SIGINT was a traceback-less KeyboardInterrupt
    or nothing, SIGTERM killed it with nothing written). This round expected 128 + the signal;
    the lead chose 0 (docs/hardware.md): the signal is how a run of hours ends, as asked,
    with nothing lost, and systemd's stop (SIGTERM) counts 0 as a clean end."""
    out = tmp_path / "run"
    run = Run(["--emulate", "--duration", "100000", "--out", str(out)])
    try:
        seen = run.wait_scans(600)
        run.proc.send_signal(sig)
        rc = run.finish()
    finally:
        run.kill()
    text = run.text()
    assert rc == code, f"exit code {rc}, expected {code}: {text[-600:]}"
    _assert_maps_written(out)
    lines = " ".join(run.lines()).lower()
    assert re.search(r"stop|interrupt|signal|sigterm|sigint", lines), \
        f"nothing says the run stopped early: {run.lines()}"
    m = re.search(r"(\d+) scans", " ".join(run.lines()))
    assert m and int(m.group(1)) >= seen, f"the summary does not count the scans: {run.lines()}"
    assert "Traceback" not in text


def test_second_ctrl_c_while_writing_still_leaves_loadable_files(warm, tmp_path):
    """Fails on main, expected after the change. An impatient user presses Ctrl-C twice:
    whatever is written must load (the writes are atomic), and the process must end."""
    out = tmp_path / "run"
    run = Run(["--emulate", "--duration", "100000", "--out", str(out)])
    try:
        run.wait_scans(600)
        run.proc.send_signal(signal.SIGINT)
        time.sleep(0.05)
        run.proc.send_signal(signal.SIGINT)
        rc = run.finish()
    finally:
        run.kill()
    assert rc != 0
    for f in ("global_map.npz", "local_map.npz"):
        if (out / f).exists():
            load_map(out / f)          # never half-written
    assert (out / "global_map.npz").exists(), \
        f"a second Ctrl-C lost the map: {sorted(os.listdir(out))}; {run.lines()}"


# --------------------------------------------------------------------------------------------
# 2. checkpoints: atomic, and what a kill -9 leaves


def test_checkpoint_during_run_is_atomic_and_survives_kill_9(warm, tmp_path):
    """Fails on main, expected after the change. While a long run maps, a checkpoint of the
    map appears in --out; a reader polling it never sees a half-written file; after
    ``kill -9`` the last checkpoint loads."""
    out = tmp_path / "run"
    run = Run(["--emulate", "--duration", "100000", "--out", str(out)])
    loads, bad = 0, []
    try:
        run.wait_scans(100)
        end = time.monotonic() + 30.0
        while time.monotonic() < end and loads < 3:
            p = out / "global_map.npz"
            if p.exists():
                try:
                    load_map(p)
                    loads += 1
                except FileNotFoundError:
                    pass                      # renamed away between exists() and open
                except MapFileError as e:     # half-written
                    bad.append(str(e))
            time.sleep(0.05)
        scans_at_kill = run.progress()
        run.proc.send_signal(signal.SIGKILL)
        run.finish()
    finally:
        run.kill()
    assert not bad, f"a reader saw a half-written checkpoint: {bad[:3]}"
    assert loads > 0, (f"no checkpoint in {out} after {scans_at_kill} scans "
                       f"({sorted(os.listdir(out)) if out.exists() else 'no folder'})")
    g = load_map(out / "global_map.npz")
    assert int((g.occupancy() >= 0).sum()) > 0
    leftovers = [f for f in os.listdir(out) if not any(f == m for m in MAP_FILES)
                 and f.endswith((".tmp", ".part"))]
    # temporary files a kill -9 left are tolerable, but they must not be taken for maps
    for f in leftovers:
        assert not f.endswith(".npz")


# --------------------------------------------------------------------------------------------
# 3. --record DIR and replay


def test_record_live_run_replays_to_the_same_map(warm, tmp_path):
    """Fails on main (no --record), expected after the change. ``run --record DIR`` writes the
    raw inputs as a ROS 2 bag; ``baywindow replay DIR`` maps it to the live run's map."""
    pytest.importorskip("rosbags")
    cfg = Path(__file__).resolve().parents[1] / "examples" / "config" / "office_robot.yaml"
    live, bag, rep = tmp_path / "live", tmp_path / "bag", tmp_path / "rep"
    r = _run_cli(["run", "--emulate", "--duration", "8", "--config", str(cfg),
                  "--integrate-every", "0", "--out", str(live), "--no-progress",
                  "--record", str(bag)])
    assert r.returncode == 0, r.stderr[-800:]
    assert bag.exists()
    r2 = _run_cli(["replay", str(bag), "--config", str(cfg), "--integrate-every", "0",
                   "--standing", "--out", str(rep), "--no-progress"])
    assert r2.returncode == 0, r2.stderr[-800:]
    a, b = load_map(live / "global_map.npz"), load_map(rep / "global_map.npz")
    assert maps_equal(a, b), "the replayed bag does not give the live run's global map"


# --------------------------------------------------------------------------------------------
# 4. --duration


@pytest.mark.parametrize("value", ["nan", "-5", "0"])
def test_duration_that_is_no_duration_is_one_line_naming_it(warm, tmp_path, value):
    """A --duration that is not a positive number is refused before anything starts,
    with the usual one line that names the option, exit 2 (troubleshooting.md: every command
    ends a failure with one line saying what failed, exit 2; 1 only for a bug). On main: NaN
    said 'cannot convert float NaN to integer', -5 mapped one scan and exited 0, and inf was
    an 'unexpected OverflowError' with exit 1 (inf is now a run until stopped: the lead's
    choice, below)."""
    r = _run_cli(["run", "--emulate", "--duration", value, "--out", str(tmp_path / "o"),
                  "--no-progress"], timeout=60)
    assert r.returncode == 2, f"--duration {value}: exit {r.returncode}: {r.stdout}{r.stderr}"
    assert "duration" in r.stderr.lower(), f"--duration {value}: {r.stderr!r}"
    assert "unexpected" not in r.stderr


@pytest.mark.parametrize("value", ["1e9", "inf"])
def test_very_long_duration_runs_and_shows_progress(warm, tmp_path, value):
    """--duration 1e9 (years), or inf, is a run until stopped: it starts, maps and its
    progress bar moves (a run of hours must show it is alive)."""
    out = tmp_path / "run"
    run = Run(["--emulate", "--duration", value, "--out", str(out)])
    try:
        a = run.wait_scans(50)
        b = run.wait_scans(a + 200)
        assert b > a
    finally:
        run.kill()


# --------------------------------------------------------------------------------------------
# 5. the output folder at the END of a long run


def _fsize_limit():
    _default_signals()
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)   # writes then fail with EFBIG, as on a
    resource.setrlimit(resource.RLIMIT_FSIZE, (2048, 2048))   # full disk (ENOSPC)


def test_disk_full_at_the_end_is_one_line_and_no_half_files(warm, tmp_path):
    """The disk fills during a run: writing the maps at the end fails. The user must get one
    line naming the output (not a traceback, not 'unexpected'), exit 2, and no half-written
    map file left that would later load as a wrong map (docs/files.md: saving writes a
    temporary file and renames it)."""
    out = tmp_path / "run"
    out.mkdir()
    r = subprocess.run([BAYWINDOW, "run", "--emulate", "--duration", "20", "--out", str(out),
                        "--no-progress"], capture_output=True, text=True, env=_env(),
                       timeout=120, preexec_fn=_fsize_limit)
    assert r.returncode == 2, f"exit {r.returncode}: {r.stderr[-800:]}"
    err = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert "Traceback" not in r.stderr and "unexpected" not in r.stderr, r.stderr[-800:]
    assert any(str(out) in ln or any(f in ln for f in MAP_FILES) for ln in err), \
        f"the error names neither the folder nor the file: {err}"
    for f in ("global_map.npz", "local_map.npz"):
        p = out / f
        if p.exists():
            load_map(p)      # a file that is there is whole


@pytest.mark.parametrize("checkpoint", ["60", "0"])  # (the checkpoints make it again too)
def test_output_folder_removed_during_run(warm, tmp_path, checkpoint):
    """Someone cleans up ``out/`` while a long run maps (or the USB stick it was on is
    re-plugged). ``run --help`` says of --out "output folder (created if missing)": at the end
    the maps must still be written, the folder made again. On main the run ends with exit 2
    and "…/occupancy.pgm: folder …/run does not exist": the whole run's map is lost."""
    out = tmp_path / "run"
    run = Run(["--emulate", "--duration", "90", "--out", str(out), "--checkpoint", checkpoint])
    try:
        run.wait_scans(100)
        if out.exists():
            for p in out.iterdir():
                p.unlink()
            out.rmdir()
        rc = run.finish(120)
    finally:
        run.kill()
    assert "Traceback" not in run.text()
    assert rc == 0, f"exit {rc}: {run.lines()}"
    _assert_maps_written(out)


# --------------------------------------------------------------------------------------------
# 6. a SCIP 2.0 peer of our own: stops answering, sends garbage, vanishes


def _cs(b: bytes) -> bytes:
    return bytes([(sum(b) & 0x3F) + 0x30])


def _enc(v: int, n: int) -> bytes:
    return bytes(((v >> (6 * (n - 1 - i))) & 0x3F) + 0x30 for i in range(n))


class ScipPeer:
    """A URG-04LX as PROTOCOLS.md describes it, on a TCP socket, streaming in real time.

    ``fail`` = ("silent", n): after n streamed scans it answers nothing more (socket open);
    ("close", n): it closes the connection after n scans; ("garbage", n, k): after n scans it
    sends k lines of garbage in place of scans, then streams on. ``ranges_mm(k)`` gives scan
    k's 682 readings (steps 44..725).
    """

    PP: ClassVar = [("MODL", "URG-04LX"), ("DMIN", "20"), ("DMAX", "5600"), ("ARES", "1024"),
          ("AMIN", "44"), ("AMAX", "725"), ("AFRT", "384"), ("SCAN", "600")]
    VV: ClassVar = [("VEND", "Outsider"), ("PROD", "URG-04LX"), ("FIRM", "3.4.03"),
          ("PROT", "SCIP 2.0"), ("SERI", "H0000000")]

    def __init__(self, fail=None, ranges_mm=None, period=0.1):
        self.fail = fail
        self.period = period
        self.ranges_mm = ranges_mm or (lambda k: [1500 + (i % 50) * 10 for i in range(682)])
        self.srv = socket.socket()
        self.srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.srv.bind(("127.0.0.1", 0))
        self.srv.listen(1)
        self.url = f"socket://127.0.0.1:{self.srv.getsockname()[1]}"
        self.sent = 0
        self.t0 = time.monotonic()
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def close(self):
        self.stop.set()
        try:
            self.srv.close()
        except OSError:
            pass

    def _stamp(self) -> int:
        return int((time.monotonic() - self.t0) * 1000) & 0xFFFFFF

    def _reply(self, echo: bytes, status: bytes, data: list[bytes]) -> bytes:
        out = echo + b"\n" + status + _cs(status) + b"\n"
        for d in data:
            out += d + _cs(d) + b"\n"
        return out + b"\n"

    def _info_reply(self, echo, pairs):
        out = echo + b"\n" + b"00" + _cs(b"00") + b"\n"
        for k, v in pairs:
            kv = f"{k}:{v}".encode()
            out += kv + b";" + _cs(kv) + b"\n"
        return out + b"\n"

    def _scan(self, echo: bytes, k: int) -> bytes:
        body = b"".join(_enc(int(r), 3) for r in self.ranges_mm(k))
        lines = [body[i:i + 64] for i in range(0, len(body), 64)]
        return self._reply(echo, b"99", [_enc(self._stamp(), 4), *lines])

    def _serve(self):
        while not self.stop.is_set():
            try:
                conn, _ = self.srv.accept()
            except OSError:
                return
            self._session(conn)

    def _session(self, conn):
        conn.settimeout(0.01)
        buf = b""
        scip2 = False
        laser = False
        stream = None                      # the MD echo while streaming
        next_t = time.monotonic()
        silent = False
        garbage_left = 0
        try:
            while not self.stop.is_set():
                try:
                    chunk = conn.recv(4096)
                    if not chunk:
                        return
                    buf += chunk
                except TimeoutError:
                    pass
                while True:
                    m = re.search(rb"\r\n|\n|\r", buf)
                    if not m:
                        break
                    req, buf = buf[:m.start()], buf[m.end():]
                    if silent or not req:
                        continue
                    cmd = req.split(b";")[0]
                    if cmd == b"SCIP2.0":
                        scip2 = True
                        conn.sendall(b"SCIP2.0\n0\n\n")
                    elif not scip2:
                        conn.sendall(req + b"\nE\n\n")
                    elif cmd == b"QT":
                        stream, laser = None, False
                        conn.sendall(self._reply(req, b"00", []))
                    elif cmd == b"RS":
                        stream, laser = None, False
                        conn.sendall(self._reply(req, b"00", []))
                    elif cmd == b"BM":
                        conn.sendall(self._reply(req, b"02" if laser else b"00", []))
                        laser = True
                    elif cmd == b"VV":
                        conn.sendall(self._info_reply(req, self.VV))
                    elif cmd == b"PP":
                        conn.sendall(self._info_reply(req, self.PP))
                    elif cmd == b"II":
                        conn.sendall(self._info_reply(req, [
                            ("MODL", "URG-04LX"), ("LASR", "ON" if laser else "OFF"),
                            ("SCSP", "600"), ("MESM", "Measuring"), ("SBPS", "115200"),
                            ("TIME", _enc(self._stamp(), 4).decode()), ("STAT", "OK")]))
                    elif cmd[:2] == b"MD" and len(cmd) == 15:
                        s, e = int(cmd[2:6]), int(cmd[6:10])
                        if (s, e) != (44, 725) or cmd[10:12] not in (b"00", b"01"):
                            conn.sendall(self._reply(req, b"01", []))
                            continue
                        laser = True
                        stream = req
                        conn.sendall(self._reply(req, b"00", []))
                        next_t = time.monotonic() + self.period
                    else:
                        conn.sendall(self._reply(req, b"0E", []))
                if stream is not None and not silent and time.monotonic() >= next_t:
                    next_t += self.period
                    if garbage_left > 0:
                        garbage_left -= 1
                        conn.sendall(b"\x07#!garbage" + bytes(range(0x30, 0x70)) + b"\n")
                        continue
                    f = self.fail
                    if f and self.sent == f[1]:
                        if f[0] == "silent":
                            silent = True
                            continue
                        if f[0] == "close":
                            # cut a reply half-way, as a pulled cable does
                            conn.sendall(self._scan(stream, self.sent)[:100])
                            return
                        if f[0] == "garbage" and garbage_left == 0 and f[2] > 0:
                            garbage_left = f[2]
                            self.fail = None
                            continue
                    conn.sendall(self._scan(stream, self.sent))
                    self.sent += 1
        except OSError:
            return
        finally:
            conn.close()


hw = pytest.importorskip  # the hardware extras are optional


def _hokuyo():
    hw("serial")
    from baywindow.hw.hokuyo import Hokuyo
    return Hokuyo


def _collect(it, box, limit):
    try:
        for s in it:
            box["scans"].append(s)
            if len(box["scans"]) >= limit:
                break
    except Exception as e:           # what the stream ended with
        box["error"] = e


def _stream_until_it_ends(Hokuyo, peer):
    """The driver on ``peer``, streaming on a thread until the stream ends (at most 30 s):
    ``(urg, {"scans", "error"}, thread)``."""
    box = {"scans": [], "error": None}
    urg = Hokuyo(peer.url, timeout=0.2)
    t = threading.Thread(target=_collect, args=(urg.scans(), box, 10 ** 6), daemon=True)
    t.start()
    t.join(30)
    return urg, box, t


def test_own_peer_starts_and_streams():
    """Our peer is a valid SCIP 2.0 device: the driver opens it (PP into info) and streams."""
    Hokuyo = _hokuyo()
    peer = ScipPeer()
    try:
        with Hokuyo(peer.url) as urg:
            assert urg.info["DMAX"] == 5600
            scans = []
            for s in urg.scans():
                scans.append(s)
                if len(scans) == 5:
                    break
        assert len(scans) == 5
        r = np.asarray(scans[0].ranges)
        assert r.shape == (682,)
        assert np.allclose(r[:3], [1.5, 1.51, 1.52])
        st = [s.stamp for s in scans]
        assert all(b > a for a, b in itertools.pairwise(st))
    finally:
        peer.close()


def test_sensor_goes_silent_mid_stream_is_a_typed_bounded_error():
    """The sensor stops answering after 20 scans (socket still open): the stream must end with
    a ``HokuyoTimeout`` (a ``HardwareError`` with role 'scan source') after about ten line
    timeouts, not hang; the 20 scans were delivered (docs/hardware.md, 'Bounded waits')."""
    Hokuyo = _hokuyo()
    from baywindow.hw import HardwareError
    from baywindow.hw.hokuyo import HokuyoTimeout
    peer = ScipPeer(fail=("silent", 20))
    try:
        _urg, box, t = _stream_until_it_ends(Hokuyo, peer)
        assert not t.is_alive(), "the stream hung on a silent sensor"
        assert isinstance(box["error"], HokuyoTimeout), repr(box["error"])
        assert isinstance(box["error"], HardwareError)
        assert box["error"].role == "scan source"
        assert len(box["scans"]) == 20
    finally:
        peer.close()


def test_sensor_vanishes_mid_reply_is_disconnected_and_reopen_recovers():
    """The peer cuts a reply half-way and closes the connection after 15 scans (a pulled USB
    cable): ``HokuyoDisconnected``; the 15 whole scans were delivered; ``reopen()`` gets a
    stream again from the (re-plugged) device."""
    Hokuyo = _hokuyo()
    from baywindow.hw.hokuyo import HokuyoDisconnected
    peer = ScipPeer(fail=("close", 15))
    try:
        urg, box, t = _stream_until_it_ends(Hokuyo, peer)
        assert not t.is_alive()
        assert isinstance(box["error"], HokuyoDisconnected), repr(box["error"])
        assert len(box["scans"]) == 15
        peer.fail = None
        urg.reopen()
        again = []
        for s in urg.scans():
            again.append(s)
            if len(again) == 3:
                break
        assert len(again) == 3
        assert again[0].stamp > box["scans"][-1].stamp, "stamps went backwards after reopen"
        urg.close()
    finally:
        peer.close()


def test_garbage_mid_stream_resyncs_and_books_add_up():
    """Ten lines of garbage in place of ten scans after scan 10, then the stream goes on: the
    reader resyncs, delivers every clean scan, and ``scans + dropped`` covers what the sensor
    sent (the garbage slots are no scans it sent: they show as a stamp gap, counted lost)."""
    Hokuyo = _hokuyo()
    peer = ScipPeer(fail=("garbage", 10, 10))
    try:
        urg = Hokuyo(peer.url, timeout=0.3)
        got = []
        for s in urg.scans():
            got.append(s)
            if len(got) == 30:
                break
        st = urg.stats
        urg.close()
        assert len(got) == 30
        assert st["garbage"] > 0, st
        stamps = [s.stamp for s in got]
        assert all(b > a for a, b in itertools.pairwise(stamps))
        gap = stamps[10] - stamps[9]
        assert gap > 0.5, f"the garbage's gap does not show in the stamps: {gap}"
        assert st["dropped"] >= 9, f"the ten slots of garbage were not counted lost: {st}"
    finally:
        peer.close()


# --------------------------------------------------------------------------------------------
# 7. the library route: run_live with faults of our own


class FakeMotor:
    """A SweepMotor that is wherever it was sent, and faults when told to."""

    limits_deg = (-90.0, 90.0)

    def __init__(self):
        self.pos = 0.0
        self.fault = None
        self.moves = 0

    def move_to(self, degrees):
        if not (self.limits_deg[0] <= degrees <= self.limits_deg[1]):
            raise ValueError(degrees)
        self.pos = degrees
        self.moves += 1

    @property
    def target_reached(self):
        return self.fault is None

    @property
    def position_deg(self):
        return self.pos


def _scan(k, t0=1000.0):
    from baywindow.scan import LaserScan
    n = 682
    inc = 2 * math.pi / 1024
    return LaserScan(angle_min=-340 * inc, angle_increment=inc,
                     time_increment=0.1 / 1024, scan_time=0.1, range_min=0.02,
                     range_max=5.6, ranges=np.full(n, 2.0, np.float32), stamp=t0 + 0.1 * k)


class FailingSource:
    """A ScanSource whose stream raises ``exc`` after ``n`` scans; records ``close()``."""

    def __init__(self, n, exc):
        self.n, self.exc, self.closed = n, exc, False

    def scans(self):
        try:
            for k in range(10 ** 7):
                if k == self.n:
                    raise self.exc
                yield _scan(k)
        finally:
            self.closed = True


def _config():
    return Config.from_dict({"sensor": {"mount_z": 0.4}})


def test_run_live_source_error_is_typed_and_the_map_so_far_is_reachable():
    """A scan source that raises a HardwareError after 50 scans: run_live raises it (typed,
    role 'scan source'), and the caller can still save what was mapped: the Mapper handed to
    ``on_scan`` holds the 50 scans (so a program of one's own can keep the map)."""
    from baywindow.hw import HardwareError
    from baywindow.live import run_live

    class SensorGone(HardwareError):
        role = "scan source"

    src, motor, box = FailingSource(50, SensorGone("unplugged")), FakeMotor(), {}
    with pytest.raises(HardwareError) as ei:
        run_live(src, motor, _config(), duration=1000.0,
                 on_scan=lambda m, s, a: box.__setitem__("m", m))
    assert ei.value.role == "scan source"
    assert src.closed
    assert box["m"].scans == 50


def test_run_live_motor_fault_mid_run_closes_the_scan_stream():
    """The drive faults after 30 scans: run_live ends with MotorFault naming the code, and
    closes the scan stream ('the scans' stream is closed when the run ends'), so a real
    sensor is not left streaming."""
    from baywindow.live import MotorFault, run_live

    class Src(FailingSource):
        pass

    src, motor = Src(10 ** 6, RuntimeError("never")), FakeMotor()
    count = {"n": 0}

    def progress(n):
        count["n"] = n
        if n == 30:
            motor.fault = 0x8611

    with pytest.raises(MotorFault) as ei:
        run_live(src, motor, _config(), duration=1000.0, progress=progress)
    assert src.closed, "the scan stream was left open after the motor fault"
    assert "8611" in str(ei.value).lower() or "following" in str(ei.value).lower(), \
        str(ei.value)
    assert count["n"] <= 32


def test_run_live_keyboard_interrupt_closes_the_stream():
    """Ctrl-C inside a library run (KeyboardInterrupt from a callback): the scan stream is
    closed (the sensor stops streaming) and the interrupt reaches the caller."""
    from baywindow.live import run_live
    src, motor = FailingSource(10 ** 6, RuntimeError("never")), FakeMotor()

    def progress(n):
        if n == 40:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_live(src, motor, _config(), duration=1000.0, progress=progress)
    assert src.closed


# --------------------------------------------------------------------------------------------
# 8. the CLI against our own devices: a device that fails mid-run

DEVICE_SCRIPT = textwrap.dedent(r"""
    import sys, threading, time, importlib.util
    spec = importlib.util.spec_from_file_location("olt", sys.argv[1])
    olt = importlib.util.module_from_spec(spec); spec.loader.exec_module(olt)
    import canopen
    from baywindow.hw.epos2_emulator import VirtualEpos2
    from baywindow.cli import main
    mode, after, out, cfg = sys.argv[2], float(sys.argv[3]), sys.argv[4], sys.argv[5]
    peer = olt.ScipPeer(fail=("close", int(after * 10)) if mode == "sensor" else None)
    net = canopen.Network(); net.connect(interface="virtual", channel="olt")
    drive = VirtualEpos2(net, 1)
    def later():
        time.sleep(after)
        if mode == "fault":
            drive.inject_fault(0x8611)
        elif mode == "silent":
            net.disconnect()
    if mode in ("fault", "silent"):
        threading.Thread(target=later, daemon=True).start()
    rc = main(["run", "--hokuyo", peer.url, "--can", "virtual:olt", "--node-id", "1",
               "--config", cfg, "--duration", "60", "--out", out, "--no-progress"])
    print("RC", rc, flush=True)
    import os; os._exit(rc or 0)
""")


_DEVICE_RUNS: dict = {}


def _device_run(tmp_path_factory, mode):
    """The CLI against our own devices, failing in ``mode`` after 3 s (run once per mode)."""
    if mode in _DEVICE_RUNS:
        return _DEVICE_RUNS[mode]
    hw("serial")
    hw("canopen")
    tmp = tmp_path_factory.mktemp(f"dev-{mode}")
    cfg = tmp / "robot.yaml"
    cfg.write_text("sensor:\n  mount_z: 0.4\n")
    out = tmp / "out"
    script = tmp / "devices.py"
    script.write_text(DEVICE_SCRIPT)
    r = subprocess.run([sys.executable, str(script), __file__, mode, "3", str(out), str(cfg)],
                       capture_output=True, text=True, env=_env(), timeout=90,
                       preexec_fn=_default_signals)
    _DEVICE_RUNS[mode] = (r, out)
    return r, out


@pytest.mark.parametrize("mode,device", [("sensor", "hokuyo"), ("fault", "epos2"),
                                         ("silent", "epos2")])
def test_device_failing_mid_run_names_it_and_keeps_the_maps(tmp_path_factory, mode, device):
    """Fails on main for the maps, expected after the change. The CLI against our own SCIP
    peer and a virtual EPOS2 (in one process: the virtual CAN bus is in-process): after ~3 s
    the sensor vanishes / the drive faults (0x8611) / the drive goes silent. The run ends
    with one line naming the device and the reason, exit non-zero, and the maps mapped until
    then are written."""
    r, out = _device_run(tmp_path_factory, mode)
    text = r.stdout + r.stderr
    assert r.returncode not in (0, None), f"exit {r.returncode}: {text[-800:]}"
    assert "Traceback" not in text, text[-1500:]
    err = [ln for ln in r.stderr.splitlines() if ln.startswith("baywindow")
           and "warning" not in ln]
    assert len(err) == 1, f"not one line: {err} / {r.stderr[-800:]}"
    assert re.search(device if device != "epos2" else r"epos2|motor|drive", err[0], re.I), err
    _assert_maps_written(out)


@pytest.mark.parametrize("mode", ["sensor", "silent"])
def test_device_failure_line_says_each_thing_once(tmp_path_factory, mode):
    """The one line a failed device gets should not stutter. On main the vanished sensor reads
    "Hokuyo socket://…: socket://…: read failed: read failed: socket disconnected" and the
    silent drive "EPOS2 node 1 on virtual:olt: EPOS2 node 1 did not answer …"."""
    r, _ = _device_run(tmp_path_factory, mode)
    line = next((ln for ln in r.stderr.splitlines() if ln.startswith("baywindow:")), "")
    assert line, r.stderr[-800:]
    pieces = [p for p in line.split(": ") if p]
    repeated = sorted({p for p in pieces if pieces.count(p) > 1})
    assert not repeated, f"said twice: {repeated} in {line!r}"
    m = re.match(r"baywindow: (?:Hokuyo (socket://[^\s:]+:\d+)|EPOS2 (node \d+))", line)
    assert m, line
    address = m.group(1) or "EPOS2 " + m.group(2)
    assert line.count(address) == 1, f"{address!r} is named {line.count(address)} times: {line!r}"


# --------------------------------------------------------------------------------------------
# 9. hours in one room: memory, stamps, odometry that stops and comes back


def _rss_mb() -> float:
    with open("/proc/self/status") as f:
        for ln in f:
            if ln.startswith("VmRSS:"):
                return int(ln.split()[1]) / 1024.0
    return float("nan")


def _emulated_run(seconds, *, odometry=None, trajectory=None, on_progress=None, on_scan=None,
                  config=None):
    hw("canopen")
    hw("serial")
    import canopen

    from baywindow.hw.epos2 import Epos2
    from baywindow.hw.hokuyo import Hokuyo
    from baywindow.live import EmulatedRig, run_live
    from baywindow.motion.sweep import sweep_limits
    from baywindow.sim import closed_room
    config = config or _config()
    ch = f"olt-{os.getpid()}-{time.monotonic_ns()}"
    rig = EmulatedRig(closed_room(), config, channel=ch, trajectory=trajectory)
    net = canopen.Network()
    net.connect(interface="virtual", channel=ch)
    try:
        lo, hi = (math.degrees(v) for v in sweep_limits(config))
        motor = Epos2(net, rig.node_id, limits_deg=(lo, hi))
        motor.enable()
        with Hokuyo(rig.url) as urg:
            mapper, stats = run_live(urg, motor, config, duration=seconds, odometry=odometry,
                                     after_scan=rig.scan_done, progress=on_progress,
                                     on_scan=on_scan)
        motor.disable()
    finally:
        net.disconnect()
        rig.close()
    return mapper, stats


def test_memory_while_standing_in_one_room_for_six_minutes_of_scans():
    """Six minutes of scans (3600, emulated faster than real time) standing in one room: the
    resident memory must not grow with time. RSS is sampled every 500 scans; the growth from
    scan 1000 to the end must stay below 5 MB (2600 682-beam float32 scans kept would be
    7 MB, as float64 points 42 MB). The measured numbers (runs of 20 minutes and 3 hours:
    0.1 MB, and 42 B a scan, the emulator's) are in the round's report, not asserted on.
    (The round ran 20 minutes of scans here, 75 s: cut to keep CI's time.)"""
    samples = []

    def prog(n):
        if n % 500 == 0:
            samples.append((n, _rss_mb()))

    _mapper, stats = _emulated_run(360.0, on_progress=prog)
    assert stats.scans >= 3600 - 2
    print("RSS MB by scans:", [(n, round(m, 1)) for n, m in samples])
    base = dict(samples)[1000]
    growth = samples[-1][1] - base
    assert growth < 5.0, f"RSS grew by {growth:.1f} MB from scan 1000 to {samples[-1][0]}"


def test_stamps_over_a_long_run_are_increasing_and_evenly_spaced():
    """1000 emulated scans: every scan's stamp is later than the previous one, and their
    spacing is the sensor's 0.1 s (the odometry is looked up at these times for hours)."""
    stamps = []
    _emulated_run(100.0, on_scan=lambda m, s, a: stamps.append(s.stamp))
    d = np.diff(np.asarray(stamps))
    assert len(stamps) >= 990
    assert (d > 0).all(), f"stamps went backwards or repeated at {np.flatnonzero(d <= 0)[:5]}"
    assert np.allclose(d, 0.1, atol=0.01), (d.min(), d.max())


def test_odometry_stream_that_stops_and_comes_back_maps_again():
    """The odometry sender stops for 5 s of a 30 s run and comes back (a restarted node): the
    scans in the gap are not mapped (counted in LiveStats.skipped, a warning), and mapping
    resumes when the stream does — not silent for the rest of the run. Fed live: each scan's
    samples reach the stream only when the emulated clock gets there."""
    from baywindow import Pose2D
    from baywindow.live import OdometryWarning, StreamOdometry
    odo = StreamOdometry(clock="run", wait=0.0, hold=0.5)
    state = {"t": -0.2}
    gap = (10.0, 15.0)

    def feed_until(t_end):
        while state["t"] <= t_end:
            t = state["t"]
            if not (gap[0] <= t < gap[1]):
                odo.feed(t, Pose2D(0.0, 0.0, 0.0))
            state["t"] = round(t + 0.02, 6)

    feed_until(0.3)
    mapped = []

    def prog(n):
        feed_until(n * 0.1 + 0.3)

    with pytest.warns(OdometryWarning):
        _mapper, stats = _emulated_run(30.0, odometry=odo, on_progress=prog,
                                      on_scan=lambda m, s, a: mapped.append(s.stamp))
    odo.close()
    print("skipped", stats.skipped, "of", stats.scans, "mapped", len(mapped), odo.summary())
    assert stats.skipped > 0, "scans in the odometry's gap were mapped at a guessed pose"
    assert stats.skipped <= 60, f"{stats.skipped} scans skipped for a 5 s gap"
    t0 = mapped[0]
    after = [t - t0 for t in mapped if t - t0 > gap[1] + 1.0]
    assert len(after) > 100, f"mapping did not resume after the stream came back: {len(after)}"
    summary = odo.summary()
    assert "not mapped" in summary, summary
