"""A protocol-level emulator of a Hokuyo URG-04LX speaking SCIP 2.0 on a TCP socket.

It boots in SCIP 1.1 (answering SCIP 2.0 commands with status ``E`` until it receives
``SCIP2.0``), answers ``VV``, ``PP``, ``II``, ``BM``, ``QT``, ``RS``, ``TM``, ``GD``/``GS`` and
streams ``MD``/``MS`` byte for byte as the protocol says, from ranges a callable supplies (the
simulator's, say). Faults can be injected: bad checksums, garbage between replies, dropped
lines, and a disconnect after a number of scans. The sensor's 24-bit millisecond clock starts at
a chosen value, so its wrap can be tested.
"""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .scip import checksum, encode, encode_block, line

__all__ = ["Faults", "URGEmulator"]

PP = {"MODL": "URG-04LX", "DMIN": "20", "DMAX": "5600", "ARES": "1024", "AMIN": "44",
      "AMAX": "725", "AFRT": "384", "SCAN": "600"}
VV = {"VEND": "Hokuyo Automatic Co., Ltd.", "PROD": "SOKUIKI Sensor URG-04LX",
      "FIRM": "3.4.03(17/Dec./2012)", "PROT": "SCIP 2.0", "SERI": "H0000000"}


@dataclass
class Faults:
    """Faults to inject into the MD stream (probabilities per scan, seeded)."""

    bad_checksum: float = 0.0     # one data line of the scan gets a wrong checksum
    bad_line: float = 0.0         # every data line, independently, gets a wrong checksum
    garbage: float = 0.0          # random bytes before the scan's reply
    drop_line: float = 0.0        # one data line of the scan is left out
    disconnect_after: int | None = None  # close the connection after this many scans
    seed: int = 0


def _info(pairs: dict[str, str]) -> bytes:
    out = b""
    for k, v in pairs.items():
        body = f"{k}:{v}".encode()
        out += body + b";" + checksum(body) + b"\n"
    return out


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
        The sensor's millisecond clock at the first scan (24-bit).
    faults : Faults
    """

    def __init__(self, ranges: Callable[[int], np.ndarray], *, port: int = 0,
                 realtime: bool = False, clock_start_ms: int = 0,
                 faults: Faults | None = None) -> None:
        self.ranges = ranges
        self.realtime = realtime
        self.clock_ms = clock_start_ms
        self.faults = faults or Faults()
        self.rng = np.random.default_rng(self.faults.seed)
        self.scip2 = False
        self.laser = False
        self.scans_sent = 0
        self.corrupted = 0  # scans sent with at least one fault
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

    def __exit__(self, *exc) -> None:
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
            self.laser = False
            try:
                self._session(conn)
            except OSError:
                pass
            finally:
                conn.close()

    def _session(self, conn: socket.socket) -> None:
        self._pending = b""
        conn.settimeout(0.05)
        while not self._stop.is_set():
            while b"\n" in self._pending:
                req, self._pending = self._pending.split(b"\n", 1)
                if req and not self._handle(conn, req):
                    return
            try:
                data = conn.recv(4096)
            except TimeoutError:
                continue
            if not data:
                return
            self._pending += data.replace(b"\r\n", b"\n").replace(b"\r", b"\n")

    def _reply(self, conn, req: bytes, status: bytes, body: bytes = b"") -> None:
        conn.sendall(req + b"\n" + status + checksum(status) + b"\n" + body + b"\n")

    def _handle(self, conn: socket.socket, req: bytes) -> bool:
        cmd = req[:2]
        if req.startswith(b"SCIP2.0"):
            self.scip2 = True
            conn.sendall(req + b"\n0\n\n")
            return True
        if not self.scip2:
            conn.sendall(req + b"\nE\n\n")  # SCIP 1.1 does not know SCIP 2.0 commands
            return True
        if cmd == b"QT":
            self.laser = False
            self._reply(conn, req, b"00")
        elif cmd == b"RS":
            self.laser = False
            self.clock_ms = 0
            self._reply(conn, req, b"00")
        elif cmd == b"BM":
            self._reply(conn, req, b"02" if self.laser else b"00")
            self.laser = True
        elif cmd == b"VV":
            self._reply(conn, req, b"00", _info(VV))
        elif cmd == b"PP":
            self._reply(conn, req, b"00", _info(PP))
        elif cmd == b"II":
            state = {"MODL": "URG-04LX", "LASR": "ON" if self.laser else "OFF",
                     "SCSP": "600", "MESM": "Measuring", "SBPS": "USB Full Speed",
                     "TIME": encode(self.clock_ms & 0xFFFFFF, 4).decode(), "STAT": "OK"}
            self._reply(conn, req, b"00", _info(state))
        elif cmd == b"TM":
            if req[2:3] == b"1":
                self._reply(conn, req, b"00", line(encode(self.clock_ms & 0xFFFFFF, 4)))
            else:
                self._reply(conn, req, b"00")
        elif cmd in (b"GD", b"GS"):
            if not self.laser:
                self._reply(conn, req, b"10")  # laser off
                return True
            width = 3 if cmd == b"GD" else 2
            self._reply(conn, req, b"00", self._scan_body(width, fault=False))
        elif cmd in (b"MD", b"MS"):
            return self._stream(conn, req, 3 if cmd == b"MD" else 2)
        else:
            self._reply(conn, req, b"0E")  # undefined command
        return True

    def _scan_body(self, width: int, *, fault: bool) -> bytes:
        values = np.asarray(self.ranges(self.scans_sent), dtype=np.int64)
        if width == 2:
            values = np.minimum(values, 4095)
        stamp = line(encode(self.clock_ms & 0xFFFFFF, 4))
        data = encode_block(values, width)
        self.clock_ms += 100
        if fault:
            lines = data.split(b"\n")[:-1]
            f = self.faults
            bad = set()
            if f.bad_checksum and self.rng.random() < f.bad_checksum:
                bad.add(int(self.rng.integers(len(lines))))
            if f.bad_line:
                bad.update(np.flatnonzero(self.rng.random(len(lines)) < f.bad_line).tolist())
            for k in bad:
                lines[k] = lines[k][:-1] + bytes([((lines[k][-1] - 0x30 + 1) & 0x3F) + 0x30])
            dropped = f.drop_line and self.rng.random() < f.drop_line
            if dropped:
                del lines[int(self.rng.integers(len(lines)))]
            if bad or dropped:
                self.corrupted += 1
            data = b"".join(ln + b"\n" for ln in lines)
        return stamp + data

    def _stream(self, conn: socket.socket, req: bytes, width: int) -> bool:
        if len(req) != 15:
            self._reply(conn, req, b"0C")  # too few parameters
            return True
        count = int(req[13:15])
        self.laser = True
        self._reply(conn, req, b"00")
        conn.setblocking(False)
        try:
            sent = 0
            t_next = time.perf_counter()
            while not self._stop.is_set() and (count == 0 or sent < count):
                try:  # a QT ends the stream; what follows it is kept for the session
                    extra = conn.recv(4096)
                    if extra == b"":
                        return False
                    self._pending += extra.replace(b"\r\n", b"\n")
                except BlockingIOError:
                    pass
                if b"\n" in self._pending:
                    req2, rest = self._pending.split(b"\n", 1)
                    if req2.startswith(b"QT"):
                        self._pending = rest
                        conn.setblocking(True)
                        self.laser = False
                        self._reply(conn, req2, b"00")
                        return True
                f = self.faults
                if f.disconnect_after is not None and self.scans_sent >= f.disconnect_after:
                    return False
                left = max(count - sent - 1, 0) if count else 0
                echo = req[:13] + f"{left:02d}".encode()
                body = self._scan_body(width, fault=True)
                msg = echo + b"\n99" + checksum(b"99") + b"\n" + body + b"\n"
                if f.garbage and self.rng.random() < f.garbage:
                    msg = bytes(self.rng.integers(33, 126, 23, dtype=np.uint8)) + b"\n" + msg
                conn.setblocking(True)
                conn.sendall(msg)
                conn.setblocking(False)
                sent += 1
                self.scans_sent += 1
                if self.realtime:
                    t_next += 0.1
                    time.sleep(max(0.0, t_next - time.perf_counter()))
        finally:
            conn.settimeout(0.05)
        return True
