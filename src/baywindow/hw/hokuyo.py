"""The Hokuyo URG-04LX over SCIP 2.0, on any pyserial URL (``/dev/ttyACM0``,
``socket://host:10940``, ``loop://``).

Start-up does what the real drivers do: a line feed and a flush (a unit may be streaming or
holding garbage), ``QT``, the switch to ``SCIP2.0`` (the URG-04LX boots in SCIP 1.1), ``VV``,
``PP`` and ``II`` into :attr:`Hokuyo.info`, then ``BM`` (status 02, already on, is fine). The scan
geometry comes from ``PP``, never from constants. Replies are read up to their terminator
(an empty line), never by ``in_waiting``. Every line's checksum is verified; a scan with a bad
line, a missing line, garbage or a short read is dropped, counted in :attr:`Hokuyo.stats`, and
the stream resynchronises on the next reply. A vanished device raises
:class:`HokuyoDisconnected`; :meth:`Hokuyo.reopen` recovers. No exception but this module's
escapes.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator

import numpy as np

from ..scan import LaserScan
from .scip import ScipError, checksum, decode, decode_block  # checksum, decode: public helpers

__all__ = ["Hokuyo", "HokuyoDisconnected", "HokuyoError", "HokuyoProtocolError",
           "HokuyoTimeout", "checksum", "decode"]


class HokuyoError(Exception):
    """Something went wrong talking to the sensor."""


class HokuyoTimeout(HokuyoError):
    """The sensor did not answer in time."""


class HokuyoDisconnected(HokuyoError):
    """The device vanished (unplugged, connection closed)."""


class HokuyoProtocolError(HokuyoError):
    """The sensor answered something the protocol does not allow, or an error status."""


class Hokuyo:
    """A URG-04LX (or any SCIP 2.0 URG) on a pyserial URL.

    Parameters
    ----------
    url : str
        pyserial URL or device path.
    timeout : float
        Seconds to wait for a line.
    connect : bool
        Open and start the sensor now.

    Examples
    --------
    >>> with Hokuyo("socket://127.0.0.1:10940") as urg:   # doctest: +SKIP
    ...     for scan in urg.scans(count=10):
    ...         print(scan.stamp, len(scan))
    """

    def __init__(self, url: str, *, timeout: float = 0.5, connect: bool = True) -> None:
        self.url = url
        self.timeout = timeout
        self._port = None
        self._buf = bytearray()
        self.info: dict[str, str | int] = {}
        self.stats = {"scans": 0, "dropped": 0, "bad_checksum": 0, "short": 0, "garbage": 0,
                      "timeouts": 0}
        self._wrap = 0
        self._last_ms: int | None = None
        self._offset: float | None = None
        if connect:
            self.open()

    # ------------------------------------------------------------------ connection
    def open(self) -> None:
        """Open the port and run the start-up sequence."""
        try:
            import serial
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise HokuyoError("the Hokuyo needs pyserial: pip install 'baywindow[hw]'") from exc
        self._buf = bytearray()
        try:
            self._port = serial.serial_for_url(self.url, timeout=self.timeout)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise HokuyoDisconnected(f"{self.url}: cannot open: {exc}") from None
        self._startup()

    def close(self) -> None:
        """Stop the laser (``QT``) and close the port; safe to call twice."""
        if self._port is None:
            return
        try:
            self._write(b"QT")
        except HokuyoError:
            pass
        try:
            self._port.close()
        except Exception:
            pass
        self._port = None

    def reopen(self) -> None:
        """Close and open again (after :class:`HokuyoDisconnected`)."""
        self.close()
        self.open()

    def __enter__(self) -> Hokuyo:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------------ framing
    def _write(self, cmd: bytes) -> None:
        import serial

        try:
            self._port.write(cmd + b"\n")
            self._port.flush()
        except (serial.SerialException, OSError, AttributeError) as exc:
            raise HokuyoDisconnected(f"{self.url}: write failed: {exc}") from None

    def _readline(self) -> bytes:
        """The next line without its LF. Waits for a byte, then takes what else has arrived
        into a buffer (``in_waiting`` is not trusted: pyserial's ``socket://`` says 0 or 1); a
        reply ends at its terminator, never at a byte count."""
        import serial

        buf = self._buf
        deadline = None
        while True:
            k = buf.find(b"\n")
            if k >= 0:
                ln = bytes(buf[:k])
                del buf[:k + 1]
                return ln
            try:
                chunk = self._port.read(1)  # waits up to the timeout
                if chunk:  # then take whatever else has arrived, without waiting
                    self._port.timeout = 0
                    try:
                        chunk += self._port.read(65536)
                    finally:
                        self._port.timeout = self.timeout
            except (serial.SerialException, OSError, AttributeError, TypeError) as exc:
                raise HokuyoDisconnected(f"{self.url}: read failed: {exc}") from None
            if chunk:
                buf += chunk
                deadline = None
                continue
            now = time.monotonic()
            if deadline is None:
                deadline = now  # read() already waited one timeout
            if now >= deadline:
                self.stats["timeouts"] += 1
                raise HokuyoTimeout(f"{self.url}: no complete line within {self.timeout} s "
                                    f"(got {bytes(buf[:20])!r})")

    def _read_reply(self, echo_prefix: bytes) -> tuple[bytes, bytes, list[bytes]]:
        """Read one reply whose echo starts with ``echo_prefix``: ``(echo, status, lines)``.
        Lines before the echo are garbage and are skipped (and counted)."""
        while True:
            ln = self._readline()
            if ln.startswith(echo_prefix):
                echo = ln
                break
            if ln:
                self.stats["garbage"] += 1
        status = self._readline()
        lines = []
        while True:
            ln = self._readline()
            if not ln:
                break
            lines.append(ln)
        return echo, status, lines

    @staticmethod
    def _status(status: bytes) -> bytes:
        if len(status) == 1:  # SCIP 1.1-style one-character status (the SCIP2.0 switch)
            return status
        if len(status) != 3 or checksum(status[:2]) != status[2:]:
            raise ScipError(f"status line {status!r} has a bad checksum")
        return status[:2]

    def _command(self, cmd: bytes, ok: tuple[bytes, ...] = (b"00",)) -> list[bytes]:
        self._write(cmd)
        try:
            _, status, lines = self._read_reply(cmd[:2])
            st = self._status(status)
        except ScipError as exc:
            raise HokuyoProtocolError(f"{self.url}: {cmd.decode()}: {exc}") from None
        if st not in ok:
            raise HokuyoProtocolError(f"{self.url}: {cmd.decode()} answered status "
                                      f"{st.decode(errors='replace')}")
        return lines

    @staticmethod
    def _pairs(lines: list[bytes]) -> dict[str, str]:
        out = {}
        for ln in lines:
            # "KEY:value;c": the checksum is the last character (it may itself be ';') and
            # covers what stands before the ';' just ahead of it
            body, sep, csum = ln[:-2], ln[-2:-1], ln[-1:]
            if sep != b";" or checksum(body) != csum:
                raise ScipError(f"information line {ln!r} has a bad checksum")
            key, _, value = body.partition(b":")
            text = value.decode(errors="replace")
            out[key.decode()] = int(text) if text.isdigit() else text  # DMAX → 5600
        return out

    def _startup(self) -> None:
        import serial

        self._write(b"")
        try:
            self._port.reset_input_buffer()
            self._buf.clear()
        except (serial.SerialException, OSError) as exc:
            raise HokuyoDisconnected(f"{self.url}: {exc}") from None
        for _ in range(3):  # a stream may still be running: stop it, flush what it sent
            try:
                self._command(b"QT", ok=(b"00", b"E"))
                break
            except (HokuyoTimeout, HokuyoProtocolError):
                time.sleep(0.05)
                self._port.reset_input_buffer()
                self._buf.clear()
        self._command(b"SCIP2.0", ok=(b"0", b"0E", b"E", b"00"))
        try:
            self.info = {}
            for cmd in (b"VV", b"PP", b"II"):
                self.info.update(self._pairs(self._command(cmd)))
        except ScipError as exc:
            raise HokuyoProtocolError(f"{self.url}: {exc}") from None
        self._command(b"BM", ok=(b"00", b"02"))
        for key in ("DMIN", "DMAX", "ARES", "AMIN", "AMAX", "AFRT", "SCAN"):
            if key not in self.info:
                raise HokuyoProtocolError(f"{self.url}: PP did not report {key}")

    # ------------------------------------------------------------------ geometry
    def _pp(self, key: str) -> int:
        return int(self.info[key])

    @property
    def first_step(self) -> int:
        """First measurable step (AMIN)."""
        return self._pp("AMIN")

    @property
    def last_step(self) -> int:
        """Last measurable step (AMAX)."""
        return self._pp("AMAX")

    @property
    def angle_increment(self) -> float:
        """Angle between steps, radians (2π / ARES)."""
        return 2.0 * math.pi / self._pp("ARES")

    @property
    def scan_time(self) -> float:
        """Seconds per scan (60 / SCAN rpm)."""
        return 60.0 / self._pp("SCAN")

    # ------------------------------------------------------------------ scans
    def _stamp(self, ms: int) -> float:
        """The 24-bit millisecond counter, unwrapped, mapped to host time (seconds)."""
        if self._last_ms is not None and ms < self._last_ms - (1 << 23):
            self._wrap += 1 << 24
        self._last_ms = ms
        t = (ms + self._wrap) / 1000.0
        if self._offset is None:
            self._offset = time.time() - t
        return t + self._offset

    def _to_scan(self, lines: list[bytes], width: int) -> LaserScan:
        if not lines:
            raise ScipError("no timestamp line")
        ts = lines[0]
        if len(ts) != 5 or checksum(ts[:4]) != ts[4:]:
            raise ScipError(f"timestamp line {ts!r} has a bad checksum")
        values = decode_block(lines[1:], width)
        n = self.last_step - self.first_step + 1
        if values.size != n:
            raise ScipError(f"{values.size} readings, expected {n}")
        ares = self._pp("ARES")
        return LaserScan(ranges=values.astype(np.float64) / 1000.0,
                         angle_min=(self.first_step - self._pp("AFRT")) * 2 * math.pi / ares,
                         angle_increment=self.angle_increment,
                         time_increment=self.scan_time / ares,
                         range_min=self._pp("DMIN") / 1000.0,
                         range_max=self._pp("DMAX") / 1000.0,
                         stamp=self._stamp(decode(ts[:4])), scan_time=self.scan_time)

    def scan(self) -> LaserScan:
        """One scan with ``GD`` (all measurable steps, no clustering)."""
        cmd = f"GD{self.first_step:04d}{self.last_step:04d}00".encode()
        try:
            lines = self._command(cmd)
        except HokuyoProtocolError as exc:
            if "status 10" not in str(exc):  # 10: the laser is off (a QT ended a stream)
                raise
            self._command(b"BM", ok=(b"00", b"02"))
            lines = self._command(cmd)
        try:
            return self._to_scan(lines, 3)
        except ScipError as exc:
            raise HokuyoProtocolError(f"{self.url}: {exc}") from None

    def scans(self, count: int = 0) -> Iterator[LaserScan]:
        """Stream scans with ``MD``; ``count`` 0 streams until the caller stops iterating
        (the stream is then stopped with ``QT``).

        Scans that arrive damaged are dropped and counted in :attr:`stats`; the stream
        resynchronises on the next reply.

        Raises
        ------
        HokuyoDisconnected
            The device vanished; call :meth:`reopen`.
        HokuyoTimeout
            Nothing arrived for ten line timeouts in a row.
        """
        if not 0 <= count <= 99:
            raise ValueError(f"count = {count!r}: the MD command takes 0 (endless) to 99")
        cmd = f"MD{self.first_step:04d}{self.last_step:04d}000{count:02d}".encode()
        self._command(cmd)
        got = 0
        silent = 0
        try:
            while count == 0 or got < count:
                try:
                    _, status, lines = self._read_reply(b"MD")
                    silent = 0
                except HokuyoTimeout:
                    silent += 1
                    if silent >= 10:
                        raise
                    continue
                try:
                    if self._status(status) != b"99":
                        raise ScipError(f"stream status {status!r}")
                    scan = self._to_scan(lines, 3)
                except ScipError as exc:
                    self.stats["dropped"] += 1
                    key = "bad_checksum" if "checksum" in str(exc) else "short"
                    self.stats[key] += 1
                    got += 1
                    continue
                self.stats["scans"] += 1
                got += 1
                yield scan
        finally:
            if count == 0 or got < count:
                try:
                    self._write(b"QT")
                except HokuyoError:
                    pass
