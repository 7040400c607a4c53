"""A protocol-level emulator of a Hokuyo URG-04LX speaking SCIP 2.0 on a TCP socket.

Faithful to the SCIP 2.0 specification where a client can tell (docs/hardware.md):

* it boots in SCIP 1.1 (answering SCIP 2.0 commands with status ``E``) until it receives
  ``SCIP2.0``; each new connection finds it so (a USB re-plug);
* ``VV``, ``PP``, ``II`` (with the live ``TIME``), ``BM`` (``02`` if already on), ``QT``,
  ``RS``, ``TM0``/``TM1``/``TM2`` with their status codes (``02``/``03``/``04``), ``GD``/``GS``
  and ``MD``/``MS`` honouring start and end step, cluster count (the minimum of each cluster's
  valid readings) and, for MD/MS, the skip interval and the scan count (the echo carries the
  remaining count; the laser goes off after the last scan);
* a request may end in LF, CR or CR LF and carry a ``;string`` of up to 16 characters, echoed;
* commands sent mid-stream are answered between scans: ``QT``/``RS``/``TM0`` stop the stream,
  ``MD``/``MS`` replace it, the others are answered and the stream goes on;
* protocol errors get the specification's status codes (``01``–``07`` bad parameters, ``0C``
  too few, ``0E`` undefined, ``0G`` string too long, ``0H`` bad characters, ``10`` laser off);
  a failure inside the emulator answers ``0A`` and the server goes on;
* a free-running 24-bit millisecond clock, started at ``clock_start_ms``; scans are stamped at
  their rotation's step 0, every 100 ms. When not real-time, the stream runs as fast as the
  socket takes it and the sensor's clock jumps ahead to each scan's slot.

Faults can be injected into the stream (:class:`Faults`): bad checksums, corrupted lines,
garbage, dropped lines, garbage bursts, disconnects. :attr:`URGEmulator.scans_sent` counts the
scans streamed (whatever befell them), :attr:`URGEmulator.corrupted` those not sent intact.
"""

from __future__ import annotations

import select
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from . import urg04lx as U
from .scip import checksum, encode, encode_block, line

__all__ = ["PP", "VV", "Faults", "URGEmulator"]

PP, VV = U.PP, U.VV
_ERROR_OUTSIDE = 19  # the reading of a step outside AMIN–AMAX: "non-measurable step"


@dataclass
class Faults:
    """Faults to inject into the MD/MS stream (probabilities per scan or line, seeded)."""

    bad_checksum: float = 0.0     # one data line of the scan gets a wrong checksum
    bad_line: float = 0.0         # every data line, independently, gets a wrong checksum
    garbage: float = 0.0          # random bytes before the scan's reply
    drop_line: float = 0.0        # one data line of the scan is left out
    corrupt_line: float = 0.0     # every line of the reply (echo … terminator), independently
    disconnect_after: int | None = None  # close the connection before scan n (all streams)
    disconnect_every: int | None = None  # cut every n-th streamed scan half-way and close
    stop_after: int | None = None        # close the connection after n streamed scans
    burst_at: int | None = None   # a garbage burst in place of the scans from this one on
    burst_scans: int = 20         # … for this many scan periods (20: 2 s)
    seed: int = 0


def _info(pairs: dict[str, str]) -> bytes:
    out = b""
    for k, v in pairs.items():
        body = f"{k}:{v}".encode()
        out += body + b";" + checksum(body) + b"\n"
    return out


def _corrupt(ln: bytes, rng: np.random.Generator) -> bytes:
    """Change one byte of a line so that its checksum (or its echo) no longer holds."""
    if not ln:
        return b"x"  # a reply's empty terminator line gets a character
    k = int(rng.integers(len(ln)))
    c = ln[k]
    c = ((c - 0x30 + 1) & 0x3F) + 0x30 if 0x30 <= c <= 0x6F else (c + 1 if c < 0x7E else 0x21)
    return ln[:k] + bytes([c]) + ln[k + 1:]


class _Stream:
    def __init__(self, req: bytes, cmd: bytes, start: int, end: int, cluster: int, skip: int,
                 count: int, width: int) -> None:
        self.req, self.cmd = req, cmd
        self.start, self.end, self.cluster, self.skip = start, end, cluster, skip
        self.count, self.width = count, width
        self.sent = 0
        self.next_slot: int | None = None


class URGEmulator:
    """Serve one URG-04LX on ``127.0.0.1:port`` (0: any free port) in a background thread.

    Parameters
    ----------
    ranges : callable(scan_index) -> ndarray of int
        The 682 readings (steps 44–725) of each scan, millimetres (values below 20 are error
        codes).
    realtime : bool
        Pace the stream at the scan rate (10 scans/s); otherwise as fast as the socket takes it.
    clock_start_ms : int
        The sensor's millisecond clock when the emulator starts (24-bit).
    faults : Faults
    clock : callable
        Seconds now, for the sensor's free-running clock [``time.monotonic``].
    """

    def __init__(self, ranges: Callable[[int], np.ndarray], *, port: int = 0,
                 realtime: bool = False, clock_start_ms: int = 0,
                 faults: Faults | None = None, clock: Callable[[], float] | None = None) -> None:
        self.ranges = ranges
        self.realtime = realtime
        self.faults = faults or Faults()
        self.rng = np.random.default_rng(self.faults.seed)
        self._clock = clock or time.monotonic
        self._t0 = self._clock()
        self._start_ms = int(clock_start_ms)
        self._skew_ms = 0
        self._last_slot: int | None = None
        self.scip2 = False
        self.laser = False
        self.time_adjust = False
        self.scans_made = 0   # scans generated (GD and MD): the index passed to ``ranges``
        self.scans_sent = 0   # scans streamed, whatever happened to them
        self.corrupted = 0    # streamed scans not sent intact
        self.errors: list[str] = []  # failures inside the emulator (answered 0A)
        self._stream: _Stream | None = None
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._sock.bind(("127.0.0.1", port))
        self._sock.listen(1)
        self._sock.settimeout(0.05)  # so that close() is noticed (accept is not interrupted)
        self.port = self._sock.getsockname()[1]
        self._stop = threading.Event()
        self._conn: socket.socket | None = None
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    @property
    def url(self) -> str:
        """The pyserial URL of the emulator."""
        return f"socket://127.0.0.1:{self.port}"

    @property
    def clock_ms(self) -> int:
        """The sensor's clock now, milliseconds (unwrapped; the sensor reports it mod 2²⁴)."""
        return self._start_ms + round((self._clock() - self._t0) * 1000.0) + self._skew_ms

    def reboot(self, clock_start_ms: int = 0) -> None:
        """Power-cycle the sensor: its clock restarts, it boots in SCIP 1.1, the laser is off,
        and the connection drops."""
        self._start_ms, self._skew_ms, self._t0 = int(clock_start_ms), 0, self._clock()
        self._last_slot = None
        self.scip2 = self.laser = self.time_adjust = False
        self._stream = None
        conn = self._conn
        if conn is not None:
            try:
                conn.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass

    def close(self) -> None:
        """Stop serving."""
        self._stop.set()
        for s in (self._conn, self._sock):
            if s is not None:
                try:
                    s.close()
                except OSError:
                    pass
        self._thread.join(timeout=2.0)

    def __enter__(self) -> URGEmulator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ serving
    def _serve(self) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = self._sock.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            conn.settimeout(None)
            self._conn = conn
            self.scip2 = False  # a new connection finds the sensor as it boots
            self.laser = self.time_adjust = False
            self._stream = None
            try:
                self._session(conn)
            except (OSError, ValueError):  # the connection went (ValueError: closed fd)
                pass
            finally:
                try:
                    conn.shutdown(socket.SHUT_RDWR)
                except OSError:
                    pass
                conn.close()
                self._conn = None

    def _session(self, conn: socket.socket) -> None:
        pending = b""
        while not self._stop.is_set():
            while True:  # every complete request (LF, CR or CR LF), streaming or not
                ks = [i for i in (pending.find(b"\n"), pending.find(b"\r")) if i >= 0]
                if not ks:
                    break
                req, pending = pending[:min(ks)], pending[min(ks) + 1:]
                if req:  # an empty line (the LF of a CR LF) is no request
                    self._answer(conn, req)
            wait = 0.05
            if self._stream is not None:
                wait = self._stream_wait()
                if wait <= 0:
                    if not self._stream_step(conn):
                        return
                    wait = 0.0
            readable, _, _ = select.select([conn], [], [], wait)
            if readable:
                data = conn.recv(4096)
                if not data:
                    return
                pending += data

    def _answer(self, conn: socket.socket, req: bytes) -> None:
        try:
            conn.sendall(self._handle(req))
        except OSError:
            raise
        except Exception as exc:  # never a dead server thread: an internal error, answered
            self.errors.append(f"{req!r}: {exc!r}")
            conn.sendall(req + b"\n0A" + checksum(b"0A") + b"\n\n")

    # ------------------------------------------------------------------ the clock
    def _take_slot(self, not_before: int | None = None) -> int:
        """The stamp (step 0) of the first rotation starting at or after now (and
        ``not_before``), later than any stamp given before; off real time, the sensor's clock
        jumps ahead to it. Off real time, a stream's next scan is the next rotation after the
        previous one even when the client was slow to take it."""
        period = round(U.SCAN_TIME * 1000)
        now = self.clock_ms
        if not_before is None:  # the next rotation to start
            slot = self._start_ms + -(-(now - self._start_ms) // period) * period
        elif not self.realtime:  # off real time a stream's scans follow each other, however
            slot = not_before    # slow the client
        else:                    # the rotation under way, if it started at or after not_before
            slot = max(not_before, self._start_ms + (now - self._start_ms) // period * period)
        while self._last_slot is not None and slot <= self._last_slot:
            slot += period
        self._last_slot = slot
        if not self.realtime and slot > now:
            self._skew_ms += slot - now
        return slot

    # ------------------------------------------------------------------ commands
    @staticmethod
    def _reply(req: bytes, status: bytes, body: bytes = b"") -> bytes:
        return req + b"\n" + status + checksum(status) + b"\n" + body + b"\n"

    def _handle(self, req: bytes) -> bytes:
        body, _, tag = req.partition(b";")
        if req.startswith(b"SCIP2.0"):
            self.scip2 = True
            return req + b"\n0\n\n"
        if not self.scip2:
            return req + b"\nE\n\n"  # SCIP 1.1 does not know SCIP 2.0 commands
        if len(tag) > 16:
            return self._reply(req, b"0G")
        if any(not 0x20 <= c <= 0x7E for c in req):
            return self._reply(req, b"0H")
        cmd = body[:2]
        if self.time_adjust and cmd != b"TM":
            return self._reply(req, b"0A")  # adjust mode accepts nothing but TM
        if cmd == b"QT":
            self.laser = False
            self._stream = None
            return self._reply(req, b"00")
        if cmd == b"RS":
            self.laser = False
            self._stream = None
            self._start_ms, self._skew_ms, self._t0 = 0, 0, self._clock()
            self._last_slot = None
            return self._reply(req, b"00")
        if cmd == b"BM":
            st = b"02" if self.laser else b"00"
            self.laser = True
            return self._reply(req, st)
        if cmd == b"VV":
            return self._reply(req, b"00", _info(VV))
        if cmd == b"PP":
            return self._reply(req, b"00", _info(PP))
        if cmd == b"II":
            state = {"MODL": "URG-04LX", "LASR": "ON" if self.laser else "OFF",
                     "SCSP": str(U.SCAN_RPM), "MESM": "Measuring" if self.laser else "Idle",
                     "SBPS": "USB Full Speed",
                     "TIME": encode(self.clock_ms & 0xFFFFFF, 4).decode(), "STAT": "OK"}
            return self._reply(req, b"00", _info(state))
        if cmd == b"TM":
            return self._tm(req, body[2:])
        if cmd in (b"GD", b"GS"):
            return self._gd(req, body)
        if cmd in (b"MD", b"MS"):
            return self._md(req, body)
        return self._reply(req, b"0E")  # undefined command

    def _tm(self, req: bytes, code: bytes) -> bytes:
        if code == b"0":
            if self.time_adjust:
                return self._reply(req, b"02")
            self.time_adjust, self.laser, self._stream = True, False, None
            return self._reply(req, b"00")
        if code == b"1":
            if not self.time_adjust:
                return self._reply(req, b"04")
            return self._reply(req, b"00", line(encode(self.clock_ms & 0xFFFFFF, 4)))
        if code == b"2":
            if not self.time_adjust:
                return self._reply(req, b"03")
            self.time_adjust = False
            return self._reply(req, b"00")
        return self._reply(req, b"01")  # invalid control code

    @staticmethod
    def _steps(body: bytes) -> tuple[bytes | None, int, int, int]:
        """Start, end, cluster of a GD/MD body, or the status of what is wrong with them."""
        if len(body) < 12:
            return b"0C", 0, 0, 0
        fields = body[2:6], body[6:10], body[10:12]
        for field, st in zip(fields, (b"01", b"02", b"03"), strict=True):
            if not field.isdigit():
                return st, 0, 0, 0
        start, end, cluster = (int(f) for f in fields)
        if end > U.MAX_STEP:
            return b"04", 0, 0, 0
        if end < start:
            return b"05", 0, 0, 0
        return None, start, end, max(cluster, 1)

    def _values(self, start: int, end: int, cluster: int, width: int) -> np.ndarray:
        measured = np.asarray(self.ranges(self.scans_made), dtype=np.int64)
        self.scans_made += 1
        if start == U.AMIN and end == U.AMAX and cluster == 1 and width == 3:
            return measured  # the usual request: the measurable steps as they are
        steps = np.arange(start, end + 1)
        inside = (steps >= U.AMIN) & (steps <= U.AMAX)
        v = np.full(steps.size, _ERROR_OUTSIDE, dtype=np.int64)
        v[inside] = measured[steps[inside] - U.AMIN]
        groups = [v[i:i + cluster] for i in range(0, v.size, cluster)]
        out = np.array([g[g >= U.DMIN].min() if (g >= U.DMIN).any() else g.min()
                        for g in groups], dtype=np.int64) if cluster > 1 else v
        return np.minimum(out, (1 << (6 * width)) - 1)

    def _gd(self, req: bytes, body: bytes) -> bytes:
        if len(body) != 12:
            return self._reply(req, b"0C")
        st, start, end, cluster = self._steps(body)
        if st is not None:
            return self._reply(req, st)
        if not self.laser:
            return self._reply(req, b"10")  # laser off
        width = 3 if body[:2] == b"GD" else 2
        slot = self._take_slot()
        values = self._values(start, end, cluster, width)
        return self._reply(req, b"00", line(encode(slot & 0xFFFFFF, 4))
                           + encode_block(values, width))

    def _md(self, req: bytes, body: bytes) -> bytes:
        if len(body) != 15:
            return self._reply(req, b"0C")
        st, start, end, cluster = self._steps(body)
        if st is None and not body[12:13].isdigit():
            st = b"06"
        if st is None and not body[13:15].isdigit():
            st = b"07"
        if st is not None:
            return self._reply(req, st)
        self.laser = True
        self._stream = _Stream(req, body, start, end, cluster, int(body[12:13]),
                               int(body[13:15]), 3 if body[:2] == b"MD" else 2)
        return self._reply(req, b"00")

    # ------------------------------------------------------------------ streaming
    def _stream_wait(self) -> float:
        """Seconds until the stream's next scan is due (0: now)."""
        s = self._stream
        if s is None or not self.realtime or s.next_slot is None:
            return 0.0
        return max((s.next_slot - self.clock_ms) / 1000.0, 0.0)

    def _stream_step(self, conn: socket.socket) -> bool:
        """Send the stream's next scan (with its faults); ``False``: the connection closes."""
        s = self._stream
        if s is None:  # called only while a stream runs
            raise RuntimeError("no stream to step")
        f = self.faults
        if f.disconnect_after is not None and self.scans_sent >= f.disconnect_after:
            return False
        period = round(U.SCAN_TIME * 1000) * (s.skip + 1)
        if f.burst_at is not None and self.scans_sent == f.burst_at:
            self._burst(conn, f.burst_scans)
        slot = self._take_slot(s.next_slot)
        s.next_slot = slot + period
        s.sent += 1
        left = max(s.count - s.sent, 0) if s.count else 0
        echo = s.req[:13] + f"{left:02d}".encode() + s.req[15:]
        values = self._values(s.start, s.end, s.cluster, s.width)
        lines = [echo, b"99" + checksum(b"99"), encode(slot & 0xFFFFFF, 4)
                 + checksum(encode(slot & 0xFFFFFF, 4))]
        data = encode_block(values, s.width).split(b"\n")[:-1]
        bad = False
        if f.bad_checksum and self.rng.random() < f.bad_checksum:
            k = int(self.rng.integers(len(data)))
            data[k] = data[k][:-1] + bytes([((data[k][-1] - 0x30 + 1) & 0x3F) + 0x30])
            bad = True
        if f.bad_line:
            for j in np.flatnonzero(self.rng.random(len(data)) < f.bad_line):
                data[j] = data[j][:-1] + bytes([((data[j][-1] - 0x30 + 1) & 0x3F) + 0x30])
                bad = True
        if f.drop_line and self.rng.random() < f.drop_line:
            del data[int(self.rng.integers(len(data)))]
            bad = True
        lines += [*data, b""]
        if f.corrupt_line:
            hit = self.rng.random(len(lines)) < f.corrupt_line
            for j in np.flatnonzero(hit):
                lines[j] = _corrupt(lines[j], self.rng)
            bad = bad or bool(hit.any())
        msg = b"".join(ln + b"\n" for ln in lines)
        if f.garbage and self.rng.random() < f.garbage:
            msg = bytes(self.rng.integers(33, 126, 23, dtype=np.uint8)) + b"\n" + msg
        self.scans_sent += 1
        cut = f.disconnect_every is not None and self.scans_sent % f.disconnect_every == 0
        if cut:
            msg = msg[:int(self.rng.integers(1, len(msg)))]
            bad = True
        self.corrupted += bad
        conn.sendall(msg)
        if s.count and s.sent >= s.count:
            self._stream = None
            self.laser = False  # the laser goes off after the last scan of a count
        if cut or (f.stop_after is not None and self.scans_sent >= f.stop_after):
            return False
        return True

    def _burst(self, conn: socket.socket, n: int) -> None:
        """Garbage where ``n`` scans would have been (counted as sent, not intact)."""
        size = 2200 * n
        junk = self.rng.integers(33, 127, size, dtype=np.uint8)
        junk[self.rng.random(size) < 1 / 300] = 0x0A
        conn.sendall(junk.tobytes() + b"\n")
        for _ in range(n):
            self._take_slot()
        self.scans_sent += n
        self.corrupted += n
