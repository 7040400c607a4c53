"""The live loop: a scan source, a sweep motor, and the Mapper.

:func:`run_live` and :class:`SweepController` take any
:class:`~baywindow.hw.contracts.ScanSource` and :class:`~baywindow.hw.contracts.SweepMotor`
(the Hokuyo and EPOS2 drivers are one each; docs/hardware-contracts.md says how to add
another). The :class:`SweepController` drives the motor back and forth between the limits of the
configured mode (the same :func:`~baywindow.motion.sweep.sweep_limits` the simulator uses) and
tags each scan with the motor angle at its first and last beam. :class:`EmulatedRig` puts the
URG emulator and a virtual EPOS2 on a simulated scene, in lockstep on one emulated clock, so
the whole live path runs with no device attached and faster than real time; given a
trajectory, the emulated robot drives it.

Odometry reaches :func:`run_live` as a callable ``odometry(t) → Pose2D | None`` (None: no pose
for that time, the scan is not mapped). :class:`StreamOdometry` is such a callable fed with
stamped poses from any transport; :class:`UdpOdometry` receives
them as ``t x y yaw`` text lines over UDP (:func:`open_odometry` opens ``udp://HOST:PORT``).
The pose at each scan's first and last beam is interpolated between the samples around it
(:func:`baywindow.motion.pose_on_track`).
"""

from __future__ import annotations

import bisect
import math
import socket
import threading
import time
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any
from urllib.parse import parse_qs, urlsplit

import numpy as np

from .config import Config
from .geometry import Pose2D, wrap_angle
from .hw.contracts import MotorFault, ScanSource, SweepMotor, require_members, require_module
from .mapper import Mapper
from .motion import pose_on_track
from .motion.sweep import sweep_limits
from .scan import LaserScan

if TYPE_CHECKING:
    from .io.bag import BagRecorder
    from .sim.scene import Scene

__all__ = ["EmulatedRig", "OdometryError", "OdometryWarning", "StreamOdometry",
           "SweepController", "UdpOdometry", "open_odometry", "run_live"]


class SweepController:
    """Send the motor to the sweep limits of ``config``'s mode, back and forth.

    Parameters
    ----------
    motor : SweepMotor
        Any :class:`~baywindow.hw.contracts.SweepMotor` (degrees at this edge only).
    config : Config
        The sweep mode, whose :func:`~baywindow.motion.sweep.sweep_limits` are the targets.

    Raises
    ------
    TypeError
        ``motor`` lacks a member of :class:`~baywindow.hw.contracts.SweepMotor`.
    ValueError
        The sweep limits lie outside the motor's ``limits_deg`` (nothing is sent).
    """

    def __init__(self, motor: SweepMotor, config: Config) -> None:
        require_members(motor, SweepMotor, "motor")
        lo, hi = (math.degrees(v) for v in sweep_limits(config))
        m_lo, m_hi = motor.limits_deg
        if not (m_lo - 1e-9 <= lo and hi <= m_hi + 1e-9):
            raise ValueError(f"the sweep from {lo:g}° to {hi:g}° ({config.motor.mode}) leaves "
                             f"the motor's limits [{m_lo:g}°, {m_hi:g}°]")
        self.motor = motor
        self.low, self.high = lo, hi
        self._next = hi

    def start(self) -> None:
        """Send the first target."""
        self.motor.move_to(self._next)

    def update(self) -> bool:
        """Send the next target when the current one is reached; return whether it did.

        Raises
        ------
        MotorFault
            The motor reports a fault (it has stopped: the scans would all lie in one
            plane). A driver's own error (e.g. the EPOS2's) may come first.
        """
        fault = self.motor.fault
        if fault is not None:
            raise MotorFault(f"the sweep motor is in fault (error code 0x{fault:04X}) at "
                             f"target {self._next:g}°: it no longer sweeps")
        if self.motor.target_reached:
            self._next = self.low if self._next == self.high else self.high
            self.motor.move_to(self._next)
            return True
        return False

    @property
    def angle(self) -> float:
        """The motor angle now, radians."""
        return math.radians(self.motor.position_deg)


class EmulatedRig:
    """The URG emulator and a virtual EPOS2 on one emulated clock, over a simulated scene.

    Scan ``k`` starts at ``k · 0.1`` s; its ranges are ray-cast with the virtual drive's angle
    at every beam's time. The emulator waits for the live loop to finish a scan before it makes
    the next one (:meth:`scan_done`), so the loop reads the motor angle of the scan it has.

    Parameters
    ----------
    scene : Scene
        The simulated world (``map`` frame).
    config : Config
        Sweep and sensor mount.
    trajectory : callable, optional
        ``trajectory(t) → Pose2D``: the robot's true pose in ``map`` at emulated time ``t``
        (seconds from the first scan), evaluated at each scan's first and last beam (linear in
        between). Default: standing at the origin. With a :class:`StreamOdometry`'s
        :meth:`~StreamOdometry.pose`, the emulated robot drives what the odometry says.
    """

    def __init__(self, scene: Scene, config: Config, *, noise: float = 0.01,
                 channel: str = "baywindow", node_id: int = 1, seed: int = 0,
                 trajectory: Callable[[float], Pose2D] | None = None) -> None:
        canopen = require_module("canopen", "the emulated rig's virtual EPOS2")

        from .hw.epos2_emulator import EmulatedClock, VirtualEpos2
        from .hw.urg_emulator import URGEmulator
        from .sim.simulator import URG04LX, Simulation

        self.clock = EmulatedClock()
        self.sim = Simulation(scene, config, sensor=URG04LX(noise=noise), seed=seed)
        self.drive_network = canopen.Network()
        self.drive_network.connect(interface="virtual", channel=channel)
        self.drive = VirtualEpos2(self.drive_network, node_id, clock=self.clock)
        self._ready = threading.Semaphore(1)
        self.trajectory = trajectory
        self.urg = URGEmulator(self._ranges)
        self.channel, self.node_id = channel, node_id

    @property
    def url(self) -> str:
        """The URG emulator's pyserial URL."""
        return self.urg.url

    def _ranges(self, k: int) -> np.ndarray:
        self._ready.acquire(timeout=5.0)
        sen = self.sim.sensor
        t = k * sen.scan_time + np.arange(sen.beams) * sen.time_increment
        theta = np.radians(np.broadcast_to(self.drive.angle_deg(t), t.shape))
        rho = self.sim.cast_scan(theta, self._poses(t))
        self.clock.t = float(t[-1])  # the loop reads the motor as the last beam is taken
        return np.round(rho * 1000.0).astype(np.int64)

    def _poses(self, t: np.ndarray) -> np.ndarray:
        """The robot's poses ``(beams, 3)`` at the beam times ``t``."""
        if self.trajectory is None:
            return np.zeros((t.size, 3))
        p0, p1 = self.trajectory(float(t[0])), self.trajectory(float(t[-1]))
        f = (t - t[0]) / (t[-1] - t[0]) if t[-1] > t[0] else np.zeros(t.size)
        return np.column_stack([p0.x + f * (p1.x - p0.x), p0.y + f * (p1.y - p0.y),
                                p0.yaw + f * wrap_angle(p1.yaw - p0.yaw)])

    def scan_done(self) -> None:
        """The loop has processed a scan: let the emulator make the next."""
        self._ready.release()

    def close(self) -> None:
        """Stop the emulators."""
        self._ready.release()
        self.urg.close()
        self.drive_network.disconnect()

    def __enter__(self) -> EmulatedRig:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class OdometryError(ValueError):
    """An odometry source cannot be opened; the message names the URL and the problem."""


class OdometryWarning(UserWarning):
    """The odometry stream cannot be trusted as it comes: no sample yet, a stream gone
    silent, or samples stamped on another clock than the one configured. Each cause is said
    once per stream (:class:`StreamOdometry`)."""


#: Seconds: samples whose stamps lie farther than this from their arrival on the host clock
#: (``clock=host``; the least delayed of the last :data:`CLOCK_SAMPLES`) come from a clock
#: that is not the host's: they are re-timed by that offset, with a warning.
CLOCK_TOLERANCE = 0.25
#: Seconds: on the run clock only an offset this large is a clock mix-up (host time sent as
#: run seconds); the run clock's start is the first scan's, which a sender can only guess.
RUN_CLOCK_TOLERANCE = 1e5
#: Samples whose median stamp-to-arrival offset decides the clock checks.
CLOCK_SAMPLES = 25


class StreamOdometry:
    """Odometry from a stream of stamped poses, as the callable :func:`run_live` takes.

    A transport (:class:`UdpOdometry`, or your own thread) calls :meth:`feed` with each sample;
    ``source(t)`` gives the pose at the loop's time ``t`` (a scan's first or last beam),
    interpolated between the samples around it, or None when the stream has no pose for it:
    before its first sample, or more than ``hold`` seconds after its newest one (a stream
    gone silent while the robot may drive on). :func:`run_live` does not map a scan without
    a pose at both its beams, and each such cause is said once, as an
    :class:`OdometryWarning`. Samples may arrive out of order; a repeated time is dropped.

    **Clocks.** With ``clock=host`` each sample's stamp is compared with its arrival (when
    :meth:`feed` is given it, as :class:`UdpOdometry` does): when the least delayed of the
    last :data:`CLOCK_SAMPLES` samples is stamped more than :data:`CLOCK_TOLERANCE` ahead of
    its arrival, or more than ``max(wait, hold)`` behind (a sender's clock not synchronised,
    or run seconds sent as host time; a synchronised stream merely delayed is left as it
    is), the samples are re-timed by that offset, keeping their spacing, with a warning
    naming it. With ``clock=run`` (whose start, the first scan, a sender can only guess, and
    which an emulator may run faster than real time) only a query more than
    :data:`RUN_CLOCK_TOLERANCE` from the newest sample (host time sent as run seconds) re-times
    the samples, as if the newest had just come.

    Parameters
    ----------
    clock : {"host", "run"}
        The samples' time base. ``host``: seconds of the host clock (``time.time()``), the
        clock the Hokuyo's scans are stamped with. ``run``: seconds since the first scan (the
        first time ``source(t)`` is asked for is 0), as with ``baywindow run --emulate``.
    wait : float
        Seconds to wait for a sample at or after the time asked for, when one may still come
        in that time (the newest sample is at most ``wait`` older), before holding the latest
        pose [0.5]. Once a wait ran out, the next queries do not wait until a new sample
        arrives.
    hold : float
        Seconds past the newest sample up to which its pose is held (counted in
        :attr:`late`); later queries get None (counted in :attr:`stale`) [0.5].
    keep : float
        Seconds of samples kept before the newest [60].

    Attributes
    ----------
    samples : int
        Samples received.
    late : int
        Queries answered by holding the newest pose, no sample at or after their time having
        come within ``wait``.
    stale : int
        Queries more than ``hold`` after the newest sample (None: their scans not mapped).
    early : int
        Queries before the first sample, or with no sample at all (None: not mapped).
    shift : float
        Seconds subtracted from every sample's stamp (the clock checks above; 0 unless).
    warnings : list of str
        What the stream warned about, in order (each cause once), also given as
        :class:`OdometryWarning`.
    """

    def __init__(self, *, clock: str = "host", wait: float = 0.5, hold: float = 0.5,
                 keep: float = 60.0) -> None:
        if clock not in ("host", "run"):
            raise OdometryError(f"clock = {clock!r}: expected host or run")
        if not (math.isfinite(wait) and wait >= 0.0):
            raise OdometryError(f"wait = {wait!r}: must be ≥ 0 seconds")
        if not (math.isfinite(hold) and hold >= 0.0):
            raise OdometryError(f"hold = {hold!r}: must be ≥ 0 seconds")
        self.clock, self.wait, self.hold, self.keep = clock, float(wait), float(hold), float(keep)
        self._times: list[float] = []
        self._poses: list[Pose2D] = []
        self._cond = threading.Condition()
        self._origin: float | None = None
        self._fed = 0
        self._fed_at_timeout = -1
        self._offsets: list[float] = []  # stamp − arrival (host seconds) of the last samples
        self._said: set[str] = set()
        self.warnings: list[str] = []
        self._unsaid: list[str] = []
        self.closed = False
        self.shift = 0.0
        self.samples = self.late = self.early = self.stale = 0

    def _warn(self, cause: str, message: str) -> None:
        """Note ``message`` once per ``cause`` for this stream; it is warned about by
        :meth:`_say` on the thread that asks for poses (a warning raised on the transport's
        thread, turned into an error by a warnings filter, would end the receiver). Nothing
        is noted while the host clock's check has too few samples to judge the stream (one
        that looks silent may be on another clock): the cause is said at a later query.
        Under the lock."""
        if self._clock_unsure():
            return
        if cause not in self._said:
            self._said.add(cause)
            self.warnings.append(message)
            self._unsaid.append(message)

    def _say(self) -> None:
        """Warn about what :meth:`_warn` noted (outside the lock)."""
        while self._unsaid:
            warnings.warn(self._unsaid.pop(0), OdometryWarning, stacklevel=4)

    def feed(self, t: float, pose: Pose2D, received: float | None = None) -> None:
        """Add the sample ``pose`` at stream time ``t`` (seconds). With ``received``, the host
        time (``time.time()``) it arrived at, as :class:`UdpOdometry` gives it, a
        ``clock=host`` stream's stamps are checked against their arrival (see the class);
        without, they are taken as they are (a track fed from a log, a simulation)."""
        if not math.isfinite(t):
            raise ValueError(f"odometry time {t!r}: must be finite")
        with self._cond:
            if received is not None and self.clock == "host":
                self._check_clock(t - float(received))
            t -= self.shift
            i = bisect.bisect_left(self._times, t)
            if i < len(self._times) and self._times[i] == t:
                return
            self._times.insert(i, t)
            self._poses.insert(i, pose)
            cut = bisect.bisect_left(self._times, self._times[-1] - self.keep)
            if cut:
                del self._times[:cut], self._poses[:cut]
            self.samples += 1
            self._fed += 1
            self._cond.notify_all()

    def _check_clock(self, offset: float) -> None:
        """The host clock's check with one more sample's stamp − arrival (see the class):
        that offset is the sender's clock error less the sample's delay, so the largest of
        the last :data:`CLOCK_SAMPLES` (the least delayed) estimates the error. Ahead by
        more than :data:`CLOCK_TOLERANCE` is another clock; behind, only by more than
        ``max(wait, hold)`` (a delayed stream of a synchronised sender is behind by its delay
        and is right as it is). Once re-timed, the shift stays until the error falls below
        half those bounds (no flicker at the threshold). Under the lock."""
        self._offsets.append(offset)
        if len(self._offsets) > CLOCK_SAMPLES:
            del self._offsets[0]
        if len(self._offsets) < 5:
            return
        err = max(self._offsets)
        behind = max(self.wait, self.hold, CLOCK_TOLERANCE)
        if err > CLOCK_TOLERANCE or (self.shift > 0.0 and err > 0.5 * CLOCK_TOLERANCE):
            target = err
        elif err < -behind or (self.shift < 0.0 and err < -0.5 * behind):
            target = err
        else:
            target = 0.0
        if (target == 0.0) != (self.shift == 0.0) or abs(target - self.shift) > CLOCK_TOLERANCE:
            self._retime(target, err)

    def _retime(self, new: float, off: float) -> None:
        """Make ``new`` the shift, re-timing the kept samples (all by the same amount: their
        order stays); note the first time it is not 0, naming the offset ``off``. Under the
        lock."""
        delta = new - self.shift
        self._times = [x - delta for x in self._times]
        self.shift = new
        if new == 0.0:
            return
        if self.clock == "host" and off < -RUN_CLOCK_TOLERANCE:
            why = ("they look like seconds since the sender started: send time.time(), or "
                   "use ?clock=run")
        elif self.clock == "run":
            why = ("they look like host time (seconds since 1970): use ?clock=host, or send "
                   "seconds since the first scan")
        else:
            why = "is the sender's clock synchronised with this computer's (chrony, NTP)?"
        self._warn("clock", f"odometry samples are stamped {abs(off):.3f} s "
                            f"{'ahead of' if off > 0 else 'behind'} the {self.clock} clock "
                            f"({why}); they are re-timed by that offset, keeping their "
                            "spacing")

    def _clock_unsure(self) -> bool:
        """Whether the host clock's check has too few samples yet to say (a stream that looks
        silent may be one on another clock). Under the lock."""
        return self.clock == "host" and 0 < len(self._offsets) < 5

    def _wait_for(self, t: float) -> None:
        """Wait up to ``wait`` for a sample at or after ``t`` if one may come in that time.
        Under the lock."""
        if (self._times and self._times[-1] >= t) or self._fed == self._fed_at_timeout:
            return
        if self._times and t - self._times[-1] > self.wait:
            return  # the newest is older than a wait: no sample for t comes in time
        deadline = time.monotonic() + self.wait
        while not (self._times and self._times[-1] >= t) and not self.closed:
            left = deadline - time.monotonic()
            if left <= 0.0:
                self._fed_at_timeout = self._fed
                break
            self._cond.wait(left)

    def pose(self, t: float) -> Pose2D:
        """The pose at stream time ``t``, always one (for a driver that needs one, as the
        emulated robot does): waits as :meth:`lookup` does, then interpolates, or holds the
        nearest end of the stream (the origin before any sample). Not counted; what it
        notes is warned about by the next :meth:`lookup` (the caller may be a driver's thread,
        which a warning turned into an error would end)."""
        with self._cond:
            self._wait_for(t)
            if not self._times:
                return Pose2D()
            self._check_run(t)
            return pose_on_track(t, self._times, self._poses)

    def _check_run(self, t: float) -> None:
        """With ``clock=run``, a query ``t`` more than :data:`RUN_CLOCK_TOLERANCE` from the
        newest sample (host time sent as run seconds, or the other way round) re-times the
        samples as if the newest had just come. Under the lock, with samples."""
        newest = self._times[-1]
        if self.clock == "run" and abs(t - newest) > RUN_CLOCK_TOLERANCE:
            self._retime(self.shift + newest - t, newest - t)

    def lookup(self, t: float) -> Pose2D | None:
        """The pose at stream time ``t``, or None where the stream has none: before its first
        sample, or more than ``hold`` after its newest (see the class). Counted in
        :attr:`early`, :attr:`late` and :attr:`stale`; the first None of each cause is
        warned about."""
        try:
            with self._cond:
                return self._lookup(t)
        finally:
            self._say()

    def _lookup(self, t: float) -> Pose2D | None:
        self._wait_for(t)
        if self._times:
            self._check_run(t)
        if not self._times or t < self._times[0]:
            self.early += 1
            self._warn("early", f"odometry: no sample yet at t = {t:.3f} s ({self.clock} "
                       "clock): scans are not mapped until the stream has a pose for them")
            return None
        newest = self._times[-1]
        if t > newest + self.hold:
            self.stale += 1
            self._warn("stale", f"odometry: the stream's newest sample is {t - newest:.2f} s "
                       f"old at t = {t:.3f} s (more than hold = {self.hold:g} s): scans are "
                       "not mapped while it is silent")
            return None
        if t > newest:
            self.late += 1
        return pose_on_track(t, self._times, self._poses)

    def __call__(self, t: float) -> Pose2D | None:
        """The pose at the loop's time ``t`` (a scan stamp, host clock), or None
        (:meth:`lookup`)."""
        if self.clock == "run":
            if self._origin is None:
                with self._cond:
                    self._origin = t
            t = t - self._origin
        return self.lookup(t)

    def close(self) -> None:
        """Stop waiting for samples."""
        with self._cond:
            self.closed = True
            self._cond.notify_all()

    def summary(self) -> str:
        """One line: what the stream delivered."""
        out = f"odometry: {self.samples} samples"
        if self.shift:
            out += f", re-timed by {-self.shift:+.3f} s (another clock)"
        if self.late:
            out += f", {self.late} queries after the newest sample (pose held)"
        if self.stale:
            out += (f", {self.stale} more than {self.hold:g} s after it (stream silent: not "
                    "mapped)")
        if self.early:
            out += f", {self.early} before the first (not mapped)"
        return out

    def __enter__(self) -> StreamOdometry:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class UdpOdometry(StreamOdometry):
    """Odometry as UDP datagrams of text lines ``t x y yaw`` (seconds, metres, metres,
    radians; the robot's ``base_link`` in its odometry frame), one sample per line, any number
    of lines per datagram. Lines starting with ``#`` and blank lines are skipped; other lines
    that are not four numbers are counted in :attr:`bad` and skipped.

    Parameters
    ----------
    host, port : str, int
        Address to listen on (port 0: any free port, see :attr:`address`).
    **kwargs
        ``clock``, ``wait``, ``hold``, ``keep`` of :class:`StreamOdometry`.

    Raises
    ------
    OdometryError
        If the address cannot be bound.
    """

    def __init__(self, host: str = "127.0.0.1", port: int = 0, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.bad = 0
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.bind((host, port))
        except OSError as exc:
            self._sock.close()
            raise OdometryError(f"udp://{host}:{port}: cannot listen: {exc.strerror or exc}"
                                ) from None
        self._sock.settimeout(0.1)
        self._thread = threading.Thread(target=self._receive, daemon=True,
                                        name="baywindow-udp-odometry")
        self._thread.start()

    @property
    def address(self) -> tuple[str, int]:
        """The ``(host, port)`` listened on."""
        return self._sock.getsockname()[:2]

    @property
    def url(self) -> str:
        """``udp://HOST:PORT`` listened on."""
        host, port = self.address
        return f"udp://{host}:{port}"

    def _receive(self) -> None:
        while not self.closed:
            try:
                data = self._sock.recv(65536)
                arrival = time.time()
            except TimeoutError:
                continue
            except OSError:
                return
            for line in data.decode("utf-8", "replace").splitlines():
                line = line.strip()
                if not line or line.startswith("#"):
                    continue
                try:
                    t, x, y, yaw = (float(v) for v in line.replace(",", " ").split())
                    self.feed(t, Pose2D(x, y, yaw), arrival)
                except Exception:  # a bad line (or a warnings filter) must not end it
                    self.bad += 1

    def summary(self) -> str:
        out = super().summary()
        return out + (f", {self.bad} lines that were not 't x y yaw' skipped" if self.bad else "")

    def close(self) -> None:
        """Stop receiving and close the socket."""
        super().close()
        self._thread.join(timeout=1.0)
        self._sock.close()


def open_odometry(url: str, *, clock: str | None = None) -> StreamOdometry:
    """An odometry source from a URL: ``udp://HOST:PORT`` (:class:`UdpOdometry`), with the
    options ``?clock=host|run&wait=SECONDS&hold=SECONDS`` (:class:`StreamOdometry`).
    ``clock`` sets the default time base.

    Raises
    ------
    OdometryError
        On an unknown scheme, a bad option or an address that cannot be bound.
    """
    parts = urlsplit(url)
    if parts.scheme != "udp":
        raise OdometryError(f"{url}: unknown odometry source; expected udp://HOST:PORT")
    try:
        port = parts.port
    except ValueError:
        raise OdometryError(f"{url}: the port must be a number from 0 to 65535, e.g. "
                            "udp://127.0.0.1:5601") from None
    if port is None or not parts.hostname:
        raise OdometryError(f"{url}: expected udp://HOST:PORT, e.g. udp://127.0.0.1:5601")
    given = parse_qs(parts.query)
    twice = sorted(k for k, v in given.items() if len(v) > 1)
    if twice:
        raise OdometryError(f"{url}: option {', '.join(twice)} given more than once")
    opts = {k: v[-1] for k, v in given.items()}
    unknown = set(opts) - {"clock", "wait", "hold"}
    if unknown:
        raise OdometryError(f"{url}: unknown option {', '.join(sorted(unknown))} (options: "
                            "clock, wait, hold)")
    secs = {}
    for key in ("wait", "hold"):
        try:
            secs[key] = float(opts.get(key, 0.5))
        except ValueError:
            secs[key] = math.nan
        if not (math.isfinite(secs[key]) and secs[key] >= 0.0):
            raise OdometryError(f"{url}: {key} = {opts[key]!r}: expected seconds ≥ 0")
    clock = opts.get("clock", clock or "host")
    if clock not in ("host", "run"):
        raise OdometryError(f"{url}: clock = {clock!r}: expected host or run")
    return UdpOdometry(parts.hostname, port, clock=clock, wait=secs["wait"], hold=secs["hold"])


@dataclass
class LiveStats:
    """What a live run did.

    Attributes
    ----------
    scans : int
        Scans received.
    targets : int
        Motor targets sent.
    skipped : int
        Scans not mapped: the odometry had no pose at their first or last beam.
    """

    scans: int = 0
    targets: int = 0
    skipped: int = 0


def run_live(scanner: ScanSource, motor: SweepMotor, config: Config, *, duration: float,
             odometry: Callable[[float], Pose2D | None] | None = None,
             after_scan: Callable[[], None] | None = None,
             progress: Callable[[int], None] | None = None,
             on_scan: Callable[[Mapper, LaserScan, tuple[float, float]], None] | None = None,
             mapper: Mapper | None = None, stats: LiveStats | None = None,
             should_stop: Callable[[], bool] | None = None,
             recorder: BagRecorder | None = None) -> tuple[Mapper, LiveStats]:
    """Map live for ``duration`` seconds of sensor time.

    ``scanner`` is any :class:`~baywindow.hw.contracts.ScanSource` and ``motor`` any
    :class:`~baywindow.hw.contracts.SweepMotor` (:class:`SweepController` sweeps it); the
    scans' stream is closed when the run ends.

    ``odometry(t)`` gives the robot's pose in its odometry frame at time ``t`` (host clock,
    the scans' stamps), e.g. a :class:`StreamOdometry`; it is asked at each scan's first and
    last beam. It may answer None where it has no pose: that scan is not mapped (counted in
    :attr:`LiveStats.skipped`; ``on_scan`` is not called for it). Without it the robot is
    taken as standing at the origin. The motor angle at a
    scan's last beam is read as the scan arrives; its first beam takes the previous reading
    (linear in between). ``on_scan(mapper, scan, motor_angles)`` is called right after each
    scan is mapped, with the :class:`~baywindow.Mapper`, the scan and the motor angles it
    was given (radians at the first and last beam): how a live view watches the run.
    ``progress(scans)`` is called after every scan, ``after_scan()`` too (the emulated rig's
    hook). The global map integrates every
    ``config.global_map.integrate_every`` seconds.

    **What survives a run that ends early.** ``should_stop()`` is asked after every scan; when
    it returns True the run ends there as if its duration were up (the last integration
    included): a signal handler that sets a flag stops a run this way with nothing lost. Pass
    your own ``mapper`` (a :class:`~baywindow.Mapper` of ``config``) and ``stats`` to keep
    what was mapped when the run raises (a device that fails mid-run): the exception leaves
    them as they were after the last whole scan, and the maps then need one
    :meth:`~baywindow.Mapper.integrate` to hold the window's last readings.

    **Recording.** With a ``recorder`` (a :class:`~baywindow.io.bag.BagRecorder`) every mapped
    scan is recorded with its motor angles and odometry, and mapped as the bag holds it
    (float32 ranges, nanosecond stamps, the yaw through a quaternion:
    :func:`~baywindow.io.bag.ros_roundtrip`), so ``baywindow replay`` of the bag makes the
    same maps, bit for bit. The caller closes the recorder.

    Raises
    ------
    TypeError
        ``scanner`` or ``motor`` lacks a member of its Protocol.
    MotorFault
        The motor reports a fault during the run.
    HardwareError
        A driver's error (the sensor vanished, the drive stopped answering, …).
    """
    require_members(scanner, ScanSource, "scanner")
    ctrl = SweepController(motor, config)
    if mapper is None:
        mapper = Mapper(config)
    elif mapper.config != config:
        raise ValueError("mapper: its configuration is not the run's config; make it with "
                         "Mapper(config)")
    stats = LiveStats() if stats is None else stats
    ctrl.start()
    stats.targets += 1
    prev = ctrl.angle
    t0 = None
    odom: Callable[[float], Pose2D | None] = odometry or (lambda _t: Pose2D())
    if recorder is not None:
        from .io.bag import ros_roundtrip
    scans: Iterator[LaserScan] = scanner.scans()
    try:
        for scan in scans:
            angle = ctrl.angle
            t0 = scan.stamp if t0 is None else t0
            t_last = scan.stamp + (len(scan) - 1) * scan.time_increment
            motor_angles = (prev, angle)
            first, last = odom(scan.stamp), odom(t_last)
            if first is None or last is None:
                stats.skipped += 1  # no pose for it: a map from a guessed pose would smear
            else:
                if recorder is not None:
                    # mapped as the bag holds it, so a replay of the bag maps the same
                    recorder.write(scan, motor_angles, first, last)
                    scan, _t0, _t1, first, last = ros_roundtrip(scan, first, last)
                mapper.process(scan, motor_angles, first, last)
                if on_scan is not None:
                    on_scan(mapper, scan, motor_angles)
            prev = angle
            stats.scans += 1
            if ctrl.update():
                stats.targets += 1
            if progress is not None:
                progress(stats.scans)
            if after_scan is not None:
                after_scan()
            if scan.stamp - t0 >= duration - 1e-9:
                break
            if should_stop is not None and should_stop():
                break
    finally:
        close = getattr(scans, "close", None)
        if close is not None:  # a generator: the driver stops its stream
            close()
    mapper.integrate()
    return mapper, stats
