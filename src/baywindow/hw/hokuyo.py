"""The Hokuyo URG-04LX over SCIP 2.0, on any pyserial URL (``/dev/ttyACM0``,
``socket://host:10940``, ``loop://``).

Start-up does what the real drivers do: a line feed and a flush (a unit may be streaming or
holding garbage), ``QT`` with its reply drained, the switch to ``SCIP2.0`` (the URG-04LX boots in
SCIP 1.1), ``VV``, ``PP`` and ``II`` into :attr:`Hokuyo.info`, then ``BM`` (status 02, already on,
is fine). The scan geometry comes from ``PP``, never from constants, and is checked before use.

The reader's guarantees (docs/hardware.md):

* **Replies are matched by their full echo.** A command's reply is the one whose echo is the
  command itself and whose status is not the stream status ``99``; stale stream replies are
  skipped and counted (``stale``). Leaving :meth:`Hokuyo.scans` sends ``QT`` and drains the
  scans still in flight up to the ``QT`` reply (``discarded``); a stream left open is stopped by
  the next command.
* **Bounded waits.** Every line has a total deadline of ``timeout`` seconds from when its
  reading began, however many bytes keep arriving; a line longer than ``max_line`` bytes is
  discarded as garbage. A stream gives up after ten line timeouts in a row.
* **Timestamps.** The 24-bit millisecond counter is unwrapped and mapped to host time; the
  mapping is reset by :meth:`Hokuyo.open`/:meth:`Hokuyo.reopen`. A stamp that is not a plausible
  step forward (more than the host time elapsed since the previous stamp plus 5 s) is a clock
  jump: the scan gets an estimated stamp, and if the next stamp confirms the new clock, the
  mapping continues from it (a sensor clock restart); otherwise the old mapping stays (one bad
  stamp). Counted in ``clock_jumps``. After an idle of more than half a wrap the wraps are
  counted from the host's elapsed time. The sensor clock's drift against the host is followed:
  once the stamps are more than :data:`DRIFT_DEADBAND` off host time they are slewed back
  (:meth:`Hokuyo._follow_host`), unless the clock runs more than :data:`MAX_DRIFT` off the
  host's rate (an emulator off real time).
* **Books that add up.** In a stream, every scan the sensor sent is delivered (``scans``) or
  counted in ``dropped`` = ``bad_checksum`` + ``short`` (a damaged reply: bad checksum or
  characters, cut short, missing lines) + ``lost`` (scans of which nothing usable arrived,
  inferred from the gap between the stamps of consecutive replies).
* **Typed errors only.** A vanished device raises :class:`HokuyoDisconnected`
  (:meth:`Hokuyo.reopen` recovers); no exception but this module's escapes.

:class:`Hokuyo` is a :class:`~baywindow.hw.contracts.ScanSource`; :class:`HokuyoError` is a
:class:`~baywindow.hw.contracts.HardwareError`. pyserial (the ``hw`` extra) is imported when
a port is opened; without it :meth:`Hokuyo.open` raises :class:`HokuyoMissingDependency` with
the install hint.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

from ..scan import LaserScan
from .contracts import HardwareError, MissingDependencyError, require_module
from .scip import ScipError, checksum, decode, decode_block  # checksum, decode: public helpers

__all__ = ["Hokuyo", "HokuyoDisconnected", "HokuyoError", "HokuyoMissingDependency",
           "HokuyoProtocolError", "HokuyoTimeout", "checksum", "decode"]

#: a stamp more than this beyond the host time elapsed since the previous one is a clock jump
STAMP_SLACK_MS = 5000
#: Scans over which the sensor clock's drift against the host is judged: the least delayed
#: of them (the smallest arrival − stamp) against the least delayed of the first as many.
DRIFT_SCANS = 25
#: Seconds the stamps may drift from host time before they are slewed back (0.02: below it
#: they keep the sensor's own spacing, exactly).
DRIFT_DEADBAND = 0.02
#: Most seconds a stamp is moved per scan while slewing back (2 % of a 0.1 s scan).
DRIFT_SLEW = 0.002
#: A sensor clock that runs faster or slower than the host by more than this (a fraction) is
#: no drifting resonator but a clock off real time (an emulator run faster than real time):
#: its stamps keep its own spacing, unslewed.
MAX_DRIFT = 0.02
#: most lines in one reply (a GD/MD of all 1081 steps of any URG is 53 data lines)
MAX_REPLY_LINES = 200
_WRAP = 1 << 24


class HokuyoError(HardwareError):
    """Something went wrong talking to the sensor."""

    role = "scan source"


class HokuyoTimeout(HokuyoError):
    """The sensor did not answer in time."""


class HokuyoDisconnected(HokuyoError):
    """The device vanished (unplugged, connection closed)."""


class HokuyoProtocolError(HokuyoError):
    """The sensor answered something the protocol does not allow, or an error status."""


class HokuyoMissingDependency(HokuyoError, MissingDependencyError):
    """pyserial (the ``hw`` extra) is not installed; the message gives the install command."""


class Hokuyo:
    """A URG-04LX (or any SCIP 2.0 URG) on a pyserial URL.

    Parameters
    ----------
    url : str
        pyserial URL or device path.
    timeout : float
        Seconds allowed for one line, from when its reading begins [0.5].
    connect : bool
        Open and start the sensor now.
    max_line : int
        Longest line accepted, bytes [256]; longer runs are discarded as garbage.

    Attributes
    ----------
    stats : dict
        ``scans`` delivered; ``dropped`` = ``bad_checksum`` + ``short`` + ``lost`` (scans the
        sensor sent in a stream that were not delivered); ``discarded`` (scans in flight when a
        stream was stopped); ``garbage`` lines, ``stale`` replies, line ``timeouts``,
        ``clock_jumps``.

    Examples
    --------
    >>> with Hokuyo("socket://127.0.0.1:10940") as urg:   # doctest: +SKIP
    ...     for scan in urg.scans(count=10):
    ...         print(scan.stamp, len(scan))
    """

    def __init__(self, url: str, *, timeout: float = 0.5, connect: bool = True,
                 max_line: int = 256) -> None:
        if not (isinstance(timeout, int | float) and math.isfinite(timeout) and timeout > 0):
            raise ValueError(f"timeout = {timeout!r}: need a positive number of seconds")
        self.url = url
        self.timeout = float(timeout)
        self.max_line = int(max_line)
        self._port: Any = None  # a pyserial port (pyserial ships no types) while open
        self._buf = bytearray()
        self._skipping = False  # inside an overlong line: discard up to its LF
        self._pushback: bytes | None = None
        self._reply_open = False  # inside a reply (its echo read, not its end)
        self._garbage_run = 0     # garbage lines since the last empty line
        self._orphans = 0         # garbage runs ended by an empty line (replies sans echo)
        self.info: dict[str, str | int] = {}
        self.stats = {"scans": 0, "dropped": 0, "bad_checksum": 0, "short": 0, "lost": 0,
                      "discarded": 0, "garbage": 0, "stale": 0, "timeouts": 0,
                      "clock_jumps": 0}
        # time sources (tests put them on a virtual clock)
        self._clock: Callable[[], float] = time.monotonic
        self._wallclock: Callable[[], float] = time.time
        self._sleep: Callable[[float], None] = time.sleep
        self._stream: object | None = None  # the running stream's token
        self._stream_cmd = b""
        self._reset_clock()
        if connect:
            self.open()

    # ------------------------------------------------------------------ connection
    def open(self) -> None:
        """Open the port and run the start-up sequence (the timestamp mapping starts anew).

        Raises
        ------
        HokuyoMissingDependency
            pyserial is not installed.
        HokuyoDisconnected
            The port cannot be opened.
        HokuyoError
            The start-up failed (no answer, a protocol error, implausible parameters).
        """
        try:
            serial = require_module("serial", "the Hokuyo driver (pyserial)")
        except MissingDependencyError as exc:
            raise HokuyoMissingDependency(str(exc), name=exc.name) from exc.__cause__
        self._buf = bytearray()
        self._skipping = False
        self._pushback = None
        self._stream = None
        self._reset_clock()
        try:
            self._port = serial.serial_for_url(self.url, timeout=self.timeout)
        except Exception as exc:  # SerialException, OSError, ValueError: a bad or absent port
            raise HokuyoDisconnected(f"{self.url}: cannot open: {exc}") from None
        try:
            self._startup()
        except HokuyoError:
            self._close_port()
            raise
        except Exception as exc:  # a net under the checks: nothing but HokuyoError escapes
            self._close_port()
            raise HokuyoProtocolError(f"{self.url}: start-up failed: {exc!r}") from None

    def _close_port(self) -> None:
        try:
            self._port.close()
        except Exception:
            pass
        self._port = None

    def close(self) -> None:
        """Stop the laser (``QT``) and close the port; safe to call twice."""
        if self._port is None:
            return
        try:
            self._write(b"QT")
        except HokuyoError:
            pass
        self._stream = None
        self._close_port()

    def reopen(self) -> None:
        """Close and open again (after :class:`HokuyoDisconnected`)."""
        self.close()
        self.open()

    def __enter__(self) -> Hokuyo:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ framing
    def _write(self, cmd: bytes) -> None:
        if self._port is None:
            raise HokuyoDisconnected(f"{self.url}: not open")
        try:
            self._port.write(cmd + b"\n")
            self._port.flush()
        except Exception as exc:  # SerialException, OSError, a closed port's AttributeError
            raise HokuyoDisconnected(f"{self.url}: write failed: {exc}") from None

    def _readline(self, deadline: float | None = None) -> bytes:
        """The next line without its LF, within ``deadline`` (``timeout`` from now by
        default) however many bytes arrive; overlong lines are dropped as garbage. Waits for
        a byte, then takes what else has arrived (``in_waiting`` is not trusted: pyserial's
        ``socket://`` says 0 or 1)."""
        if self._pushback is not None:
            ln, self._pushback = self._pushback, None
            return ln
        if deadline is None:
            deadline = self._clock() + self.timeout
        buf = self._buf
        while True:
            k = buf.find(b"\n")
            if k >= 0:
                ln = bytes(buf[:k])
                del buf[:k + 1]
                if self._skipping:  # the tail of an overlong line
                    self._skipping = False
                    continue
                if len(ln) > self.max_line:
                    self.stats["garbage"] += 1
                    continue
                return ln
            if len(buf) > self.max_line:
                if not self._skipping:
                    self.stats["garbage"] += 1
                buf.clear()
                self._skipping = True
            remaining = deadline - self._clock()
            if remaining <= 0:
                self.stats["timeouts"] += 1
                raise HokuyoTimeout(f"{self.url}: no complete line within {self.timeout} s "
                                    f"(got {bytes(buf[:20])!r})")
            port = self._port
            if port is None:
                raise HokuyoDisconnected(f"{self.url}: not open")
            try:
                port.timeout = remaining
                chunk = port.read(1)  # waits up to the remaining time
                if chunk:  # then take whatever else has arrived, without waiting
                    port.timeout = 0
                    chunk += port.read(4096)
            except Exception as exc:  # SerialException, OSError, TypeError of a closed port
                detail = str(exc) or type(exc).__name__
                if not detail.startswith("read failed"):  # (pyserial's own words, often)
                    detail = f"read failed: {detail}"
                raise HokuyoDisconnected(f"{self.url}: {detail}") from None
            if chunk:
                buf += chunk

    def _read_reply(self, match: Callable[[bytes], bool],
                    deadline: float) -> tuple[bytes, list[bytes], str]:
        """Read one reply whose echo satisfies ``match``: ``(echo, lines, how)``, where
        ``lines[0]`` is the status and ``how`` is ``"ok"`` (ended by its empty line),
        ``"cut"`` (another echo or too many lines came first) or ``"timeout"`` (a line timed
        out after the echo). Lines before the echo are garbage (counted); the echo must come
        by ``deadline``."""
        while True:
            ln = self._readline(deadline)
            if match(ln):
                self._garbage_run = 0
                break
            if ln:
                self.stats["garbage"] += 1
                self._garbage_run += 1
            elif self._garbage_run:  # garbage lines ended like a reply: one whose echo died
                self._orphans += 1
                self._garbage_run = 0
        echo, lines = ln, list[bytes]()
        self._reply_open = True  # stays so if the device vanishes inside the reply
        while True:
            try:
                ln = self._readline()
            except HokuyoTimeout:
                self._reply_open = False
                return echo, lines, "timeout"
            if not ln or match(ln) or len(lines) >= MAX_REPLY_LINES:
                self._reply_open = False
                if not ln:
                    return echo, lines, "ok"
                if match(ln):
                    self._pushback = ln
                else:
                    lines.append(ln)
                return echo, lines, "cut"
            lines.append(ln)

    @staticmethod
    def _status(status: bytes) -> bytes:
        if len(status) == 1:  # SCIP 1.1-style one-character status (the SCIP2.0 switch)
            return status
        if len(status) != 3 or checksum(status[:2]) != status[2:]:
            raise ScipError(f"status line {status!r} has a bad checksum")
        return status[:2]

    def _command(self, cmd: bytes, ok: tuple[bytes, ...] = (b"00",)) -> list[bytes]:
        """Send ``cmd`` and return its reply's data lines. The reply is the one whose echo is
        ``cmd`` exactly and whose status is not ``99`` (a stale stream reply)."""
        self._stop_stream()
        self._write(cmd)
        t_end = self._clock() + max(4 * self.timeout, 2.0)
        while True:
            deadline = min(self._clock() + self.timeout, t_end)
            _, lines, how = self._read_reply(lambda ln: ln == cmd, deadline)
            try:
                if not lines:
                    raise ScipError("reply without a status line")
                st = self._status(lines[0])
            except ScipError as exc:
                raise HokuyoProtocolError(f"{self.url}: {_show(cmd)}: {exc}") from None
            if st == b"99":
                self.stats["stale"] += 1
                if self._clock() >= t_end:
                    raise HokuyoProtocolError(f"{self.url}: {_show(cmd)}: a stream is still "
                                              "running")
                continue
            break
        if how == "timeout":
            raise HokuyoTimeout(f"{self.url}: {_show(cmd)}: the reply stopped half-way")
        if how != "ok":
            raise HokuyoProtocolError(f"{self.url}: {_show(cmd)}: the reply was cut short")
        if st not in ok:
            raise HokuyoProtocolError(f"{self.url}: {_show(cmd)} answered status "
                                      f"{st.decode(errors='replace')}")
        return lines[1:]

    def _is_stream_echo(self, ln: bytes) -> bool:
        """A stream reply's echo: the MD command with the remaining count (always ``00`` in
        an endless stream) in place of the scan count."""
        cmd = self._stream_cmd
        if cmd[13:15] == b"00":
            return ln == cmd
        return (len(ln) == len(cmd) and ln[:13] == cmd[:13]
                and ln[13:15].isdigit() and ln[15:] == cmd[15:])

    def _stop_stream(self) -> None:
        """If a stream is running, send ``QT`` and drain what is in flight up to its reply."""
        if self._stream is None:
            return
        self._stream = None
        self._write(b"QT")
        t_end = self._clock() + max(4 * self.timeout, 2.0)
        while True:
            deadline = min(self._clock() + self.timeout, t_end)
            try:
                echo, lines, _ = self._read_reply(
                    lambda ln: ln == b"QT" or self._is_stream_echo(ln), deadline)
            except HokuyoTimeout:
                return  # the next command skips whatever stale replies still come
            if echo == b"QT" and lines and lines[0] == b"00P":
                return
            if echo != b"QT":
                self.stats["discarded"] += 1

    @staticmethod
    def _pairs(lines: list[bytes]) -> dict[str, str | int]:
        out: dict[str, str | int] = {}
        for ln in lines:
            # "KEY:value;c": the checksum is the last character (it may itself be ';') and
            # covers what stands before the ';' just ahead of it
            body, sep, csum = ln[:-2], ln[-2:-1], ln[-1:]
            if sep != b";" or checksum(body) != csum:
                raise ScipError(f"information line {ln!r} has a bad checksum")
            key, colon, value = body.partition(b":")
            if not colon or not key or not key.isascii() or not key.isalnum():
                raise ScipError(f"information line {ln!r} has no KEY:")
            text = value.decode("utf-8", errors="replace")
            out[key.decode("ascii")] = int(text) if text.isascii() and text.isdigit() else text
        return out

    def _startup(self) -> None:
        self._write(b"")
        self._flush_input()
        for attempt in range(3):  # a stream may still be running: stop it, drain what it sent
            try:
                self._command(b"QT", ok=(b"00", b"E"))
                break
            except (HokuyoTimeout, HokuyoProtocolError):
                if attempt == 2:
                    raise
                self._sleep(0.05)
                self._flush_input()
        self._command(b"SCIP2.0", ok=(b"0", b"0E", b"E", b"00"))
        try:
            info: dict[str, str | int] = {}
            for cmd in (b"VV", b"PP", b"II"):
                info.update(self._pairs(self._command(cmd)))
        except ScipError as exc:
            raise HokuyoProtocolError(f"{self.url}: {exc}") from None
        self._check_pp(info)
        self.info = info
        self._command(b"BM", ok=(b"00", b"02"))

    def _flush_input(self) -> None:
        try:
            self._port.reset_input_buffer()
        except Exception as exc:
            raise HokuyoDisconnected(f"{self.url}: {exc}") from None
        self._buf.clear()
        self._skipping = False
        self._pushback = None

    def _check_pp(self, info: dict) -> None:
        for key in ("DMIN", "DMAX", "ARES", "AMIN", "AMAX", "AFRT", "SCAN"):
            if key not in info:
                raise HokuyoProtocolError(f"{self.url}: PP did not report {key}")
            if not isinstance(info[key], int):
                raise HokuyoProtocolError(f"{self.url}: PP {key} = {info[key]!r} is not a "
                                          "number")
        if not (0 < info["ARES"] and 0 <= info["AMIN"] <= info["AMAX"] <= 9999
                and 0 < info["SCAN"] and 0 <= info["DMIN"] < info["DMAX"]):
            raise HokuyoProtocolError(
                f"{self.url}: implausible PP geometry (ARES {info['ARES']}, AMIN "
                f"{info['AMIN']}, AMAX {info['AMAX']}, SCAN {info['SCAN']}, DMIN "
                f"{info['DMIN']}, DMAX {info['DMAX']})")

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

    # ------------------------------------------------------------------ timestamps
    def _reset_clock(self) -> None:
        self._last_ms: int | None = None   # raw 24-bit stamp last accepted
        self._last_u = 0                   # its unwrapped value, ms
        self._last_host = 0.0              # host monotonic time it arrived
        self._offset = 0.0                 # host seconds = unwrapped ms / 1000 + offset
        self._cand: tuple[int, float, float] | None = None  # a jump awaiting confirmation
        self._gaps: list[float] = []       # arrival − stamp of the last DRIFT_SCANS scans, s
        self._gap_ref: float | None = None  # the least of the first DRIFT_SCANS
        self._ref_u = 0                    # the unwrapped ms when it was taken
        self._off_real_time = False        # a clock far off the host's rate: not followed

    def _stamp(self, ms: int) -> tuple[float, int | None, str]:
        """Map a 24-bit stamp to host time (seconds): ``(t, step_ms, kind)``. ``kind`` is
        ``"first"`` (a new mapping), ``"ok"`` (``step_ms`` after the previous stamp),
        ``"jump"`` (implausible; ``t`` is an estimate) or ``"restart"`` (the jump before was
        confirmed: the sensor's clock restarted, the mapping continues from it)."""
        host = self._clock()
        if self._last_ms is None:
            self._last_ms, self._last_u, self._last_host = ms, 0, host
            self._offset = self._wallclock()
            return self._offset, None, "first"
        delta = (ms - self._last_ms) % _WRAP
        elapsed_ms = (host - self._last_host) * 1000.0
        if elapsed_ms < (1 << 23) - STAMP_SLACK_MS:
            step, plausible = delta, delta <= elapsed_ms + STAMP_SLACK_MS
        else:
            # more than half a wrap since the previous stamp (a stream idle for hours): the
            # host's elapsed time tells how many wraps passed; the sensor must have run on
            # with it (to the slack, and a part in a thousand of drift)
            step = delta + max(0, round((elapsed_ms - delta) / _WRAP)) * _WRAP
            plausible = abs(step - elapsed_ms) <= STAMP_SLACK_MS + 1e-3 * elapsed_ms
        if plausible:
            self._cand = None
            self._last_ms, self._last_host = ms, host
            self._last_u += step
            t = self._last_u / 1000.0 + self._offset
            return t + self._follow_host(t), step, "ok"
        self.stats["clock_jumps"] += 1
        t_last = self._last_u / 1000.0 + self._offset
        t_est = t_last + max(elapsed_ms / 1000.0, self.scan_time)
        if self._cand is not None:
            c_ms, c_host, c_t = self._cand
            d2 = (ms - c_ms) % _WRAP
            if d2 <= (host - c_host) * 1000.0 + STAMP_SLACK_MS:  # the new clock holds
                self._cand = None
                self._last_ms, self._last_u, self._last_host = ms, d2, host
                self._offset = c_t
                # a new clock: its drift judged anew
                self._gaps, self._gap_ref, self._off_real_time = [], None, False
                return d2 / 1000.0 + c_t, None, "restart"
            t_est = max(t_est, c_t + self.scan_time)
        self._cand = (ms, host, t_est)
        return t_est, None, "jump"

    def _follow_host(self, t: float) -> float:
        """Keep the stamps on host time when the sensor's clock runs at another rate (its
        resonator against the host's: tens of ppm make a second in a few hours, past what the
        odometry's hold accepts): ``t`` is a stamp just mapped, at its arrival. The least
        delayed arrival − stamp of the last :data:`DRIFT_SCANS` scans is compared with that
        of the first as many; while they differ by more than :data:`DRIFT_DEADBAND` the offset
        is moved towards it by at most :data:`DRIFT_SLEW` a scan (stamps stay monotonic and
        smooth; within the deadband they keep the sensor's own spacing exactly). A clock
        more than :data:`MAX_DRIFT` off the host's rate is not followed at all (an emulator
        off real time keeps its own spacing). Returns the move, seconds."""
        if self._off_real_time:
            return 0.0
        gaps = self._gaps
        gaps.append(self._wallclock() - t)
        if len(gaps) > DRIFT_SCANS:
            del gaps[0]
        if len(gaps) < DRIFT_SCANS:
            return 0.0
        least = min(gaps)
        if self._gap_ref is None:
            self._gap_ref, self._ref_u = least, self._last_u
            return 0.0
        err = least - self._gap_ref  # > 0: the stamps fall behind host time
        if abs(err) <= DRIFT_DEADBAND:
            return 0.0
        sensor_s = (self._last_u - self._ref_u) / 1000.0
        if abs(err) > MAX_DRIFT * max(sensor_s, 1e-3) + DRIFT_DEADBAND + DRIFT_SLEW:
            # far more than any resonator drifts: a clock off real time, left as it runs
            self._off_real_time = True
            return 0.0
        move = max(-DRIFT_SLEW, min(DRIFT_SLEW, err - math.copysign(DRIFT_DEADBAND, err)))
        self._offset += move
        self._gaps = [g - move for g in gaps]
        return move

    # ------------------------------------------------------------------ scans
    def _values(self, lines: list[bytes], width: int) -> np.ndarray:
        values = decode_block(lines, width)
        n = self.last_step - self.first_step + 1
        if values.size != n:
            raise ScipError(f"{values.size} readings, expected {n}")
        return values

    def _laser_scan(self, values: np.ndarray, stamp: float) -> LaserScan:
        ares = self._pp("ARES")
        return LaserScan(ranges=values.astype(np.float64) / 1000.0,
                         angle_min=(self.first_step - self._pp("AFRT")) * 2 * math.pi / ares,
                         angle_increment=self.angle_increment,
                         time_increment=self.scan_time / ares,
                         range_min=self._pp("DMIN") / 1000.0,
                         range_max=self._pp("DMAX") / 1000.0,
                         stamp=stamp, scan_time=self.scan_time)

    @staticmethod
    def _stamp_ms(lines: list[bytes]) -> int:
        if not lines:
            raise ScipError("no timestamp line")
        ts = lines[0]
        if len(ts) != 5 or checksum(ts[:4]) != ts[4:]:
            raise ScipError(f"timestamp line {ts!r} has a bad checksum")
        return decode(ts[:4])

    def scan(self) -> LaserScan:
        """One scan with ``GD`` (all measurable steps, no clustering); stops a running
        stream first."""
        cmd = f"GD{self.first_step:04d}{self.last_step:04d}00".encode()
        try:
            lines = self._command(cmd)
        except HokuyoProtocolError as exc:
            if "status 10" not in str(exc):  # 10: the laser is off (a QT ended a stream)
                raise
            self._command(b"BM", ok=(b"00", b"02"))
            lines = self._command(cmd)
        try:
            ms = self._stamp_ms(lines)
            values = self._values(lines[1:], 3)
        except ScipError as exc:
            raise HokuyoProtocolError(f"{self.url}: {exc}") from None
        t, _, _ = self._stamp(ms)
        self.stats["scans"] += 1
        return self._laser_scan(values, t)

    def _count(self, key: str, n: int = 1) -> None:
        self.stats[key] += n
        self.stats["dropped"] += n

    def scans(self, count: int = 0) -> Iterator[LaserScan]:
        """Stream scans with ``MD``; ``count`` 0 streams until the caller stops iterating.
        Leaving the loop (or any later command) stops the stream with ``QT`` and drains the
        scans in flight.

        Scans that arrive damaged are dropped, scans that never arrive are inferred from the
        timestamps, and both are counted in :attr:`stats` (``dropped``); the stream
        resynchronises on the next reply.

        Raises
        ------
        HokuyoDisconnected
            The device vanished; call :meth:`reopen`. A reply it cut short is counted first.
        HokuyoTimeout
            Nothing arrived for ten line timeouts in a row.
        HokuyoProtocolError
            The sensor stopped the stream with an error status.
        HokuyoError
            The stream was stopped by a later command and then resumed.
        """
        if not (isinstance(count, int) and 0 <= count <= 99):
            raise ValueError(f"count = {count!r}: the MD command takes 0 (endless) to 99")
        self._stop_stream()
        cmd = f"MD{self.first_step:04d}{self.last_step:04d}000{count:02d}".encode()
        token = object()
        self._stream_cmd = cmd
        self._orphans = self._garbage_run = 0
        self._reply_open = False
        period_ms = self.scan_time * 1000.0
        slots = 0        # scans of this stream delivered or dropped
        pending = 0      # replies seen since the last stamp the gaps are counted from
        started = False  # a stamp of this stream has been seen
        try:
            try:
                self._command(cmd)
            finally:
                self._stream = token  # the sensor may be streaming: stopped in the end
            silent = 0
            while count == 0 or slots < count:
                if self._stream is not token:
                    raise HokuyoError(f"{self.url}: the stream was stopped by a later command")
                try:
                    echo, lines, how = self._read_reply(self._is_stream_echo,
                                                        self._clock() + self.timeout)
                    silent = 0
                except HokuyoTimeout:
                    silent += 1
                    if silent >= 10:
                        raise
                    continue
                except HokuyoDisconnected:
                    if self._reply_open or self._garbage_run or self._buf:
                        self._orphans += 1  # the reply the disconnect cut
                    raise
                finally:
                    n, self._orphans = self._orphans, 0
                    if n:  # replies whose echo was destroyed: damaged, their slots seen
                        self._count("short", n)
                        slots += n
                        pending += n
                # a reply: status, stamp, data
                try:
                    st = self._status(lines[0]) if lines else b""
                except ScipError:
                    st = b"??"
                if st not in (b"99", b"??", b""):
                    if st == b"00":  # a repeated first reply: not a scan
                        continue
                    raise HokuyoProtocolError(f"{self.url}: the stream stopped with status "
                                              f"{st.decode(errors='replace')}")
                ms = None
                try:
                    ms = self._stamp_ms(lines[1:])
                except ScipError:
                    pass
                t = None
                if ms is not None:
                    t, step, kind = self._stamp(ms)
                    if kind == "ok" and started and step is not None:
                        lost = round(step / period_ms) - 1 - pending
                        if lost > 0:
                            self._count("lost", lost)
                            slots += lost
                        pending = 0
                    elif kind == "jump":
                        pending += 1
                    else:
                        pending = 0
                    started = True
                else:
                    pending += 1
                try:
                    if how != "ok":
                        raise ScipError(f"reply cut short ({how})")
                    if st != b"99":
                        raise ScipError(f"status line {lines[0] if lines else b''!r} is bad")
                    if t is None:
                        raise ScipError("bad or missing timestamp")
                    values = self._values(lines[2:], 3)
                except ScipError as exc:
                    self._count("bad_checksum" if "checksum" in str(exc) else "short")
                    slots += 1
                    continue
                self.stats["scans"] += 1
                slots += 1
                yield self._laser_scan(values, t)
                if count and echo[13:15] == b"00":
                    break  # the sensor's last scan of this count
        finally:
            if self._stream is token:
                try:
                    if count == 0 or slots < count:
                        self._stop_stream()
                    else:
                        self._stream = None
                except HokuyoError:
                    self._stream = None


def _show(cmd: bytes) -> str:
    return cmd.decode("ascii", errors="replace")
