"""Laser scans and their conversion to points in ``base_link``.

``base_link → laser`` is ``translation(mount) · Rz(θ) · Rx(−90°)`` for a vertically mounted
sensor (the URG-04LX on its side, turned about z by the motor angle θ) and
``translation(mount) · Ry(θ)`` for a horizontally mounted one (tilted about y). A beam of range
``ρ`` at angle ``β`` is ``(ρ cos β, ρ sin β, 0)`` in ``laser``, so in ``base_link``:

* vertical:   ``(ρ cos β cos θ, ρ cos β sin θ, −ρ sin β) + mount``
* horizontal: ``(ρ cos β cos θ, ρ sin β, −ρ cos β sin θ) + mount``

The motor turns while the sensor scans (100 ms per URG-04LX scan), so every beam gets its own
motor angle, interpolated linearly in time between the angles at the first and the last beam,
or given per beam.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from .config import SensorConfig, unit_warning

__all__ = ["LaserScan", "scan_to_points"]


_FLOAT_FIELDS = ("angle_min", "angle_increment", "time_increment", "range_min", "range_max",
                 "stamp", "scan_time")


@dataclass(frozen=True)
class LaserScan:
    """One 2D laser scan, with the fields of a ROS ``sensor_msgs/LaserScan``.

    Attributes
    ----------
    ranges : ndarray, shape (N,)
        Ranges, metres. NaN, inf, values outside ``[range_min, range_max]`` and the URG's error
        codes (values below 20 mm, which are below ``range_min``) are invalid beams.
    angle_min : float
        Angle of the first beam in the ``laser`` frame, radians.
    angle_increment : float
        Angle between beams, radians.
    time_increment : float
        Time between beams, seconds (≈ 97.7 µs on a URG-04LX).
    range_min, range_max : float
        Valid range limits, metres.
    stamp : float
        Time of the first beam, seconds.
    scan_time : float
        Time between scans, seconds (0 if unknown).
    """

    ranges: np.ndarray
    angle_min: float
    angle_increment: float
    time_increment: float = 0.0
    range_min: float = 0.02
    range_max: float = 5.6
    stamp: float = 0.0
    scan_time: float = 0.0
    intensities: np.ndarray | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        ranges = self.ranges
        if (type(ranges) is np.ndarray and ranges.ndim == 1
                and (ranges.dtype == np.float64 or ranges.dtype == np.float32)):
            # the usual case (a driver's or a bag's scan), checked without numpy's type tests
            for name in _FLOAT_FIELDS:
                value = getattr(self, name)
                if type(value) is not float or not math.isfinite(value):
                    break
            else:
                if not 0.0 <= self.range_min < self.range_max:
                    raise ValueError(f"LaserScan.range_min = {self.range_min!r}: must be ≥ 0 "
                                     f"and below range_max = {self.range_max!r}")
                return
        ranges = np.asarray(self.ranges)
        if ranges.ndim != 1:
            raise ValueError(f"LaserScan.ranges has shape {ranges.shape}: expected (N,)")
        if not np.issubdtype(ranges.dtype, np.floating):
            if np.issubdtype(ranges.dtype, np.integer):
                ranges = ranges.astype(np.float64)
            else:
                raise ValueError(f"LaserScan.ranges has dtype {ranges.dtype}: expected floats")
        object.__setattr__(self, "ranges", ranges)
        for name in _FLOAT_FIELDS:
            value = getattr(self, name)
            if isinstance(value, bool) or not math.isfinite(float(value)):
                raise ValueError(f"LaserScan.{name} = {value!r}: expected a finite number")
            object.__setattr__(self, name, float(value))
        if not 0.0 <= self.range_min < self.range_max:
            raise ValueError(f"LaserScan.range_min = {self.range_min!r}: must be ≥ 0 and below "
                             f"range_max = {self.range_max!r}")

    def __len__(self) -> int:
        return int(self.ranges.shape[0])

    @property
    def angles(self) -> np.ndarray:
        """Beam angles in the ``laser`` frame, radians."""
        return self.angle_min + self.angle_increment * np.arange(len(self))

    @property
    def beam_times(self) -> np.ndarray:
        """Time of every beam, seconds."""
        return self.stamp + self.time_increment * np.arange(len(self))

    @property
    def valid(self) -> np.ndarray:
        """Boolean mask of the beams that hold a distance."""
        r = self.ranges
        with np.errstate(invalid="ignore"):
            return np.isfinite(r) & (r >= self.range_min) & (r <= self.range_max)


#: Beams between exact sines and cosines in :func:`_scan_to_points` (between them, the angles
#: advance by rotation: the error stays below 10⁻¹⁴).
_RESYNC = 32


@njit(cache=True, inline="always")
def _advance(i, angle_min, angle_increment, cdb, sdb, linear, motor0, motor_step, cdt, sdt,
             cb, sb, ct, st):
    """Beam ``i``'s ``(cos, sin)`` of its scan angle and, for linear motor angles, of its motor
    angle: exact every ``_RESYNC`` beams, else the previous beam's rotated by one step."""
    if i % _RESYNC == 0:
        beta = angle_min + angle_increment * i
        cb, sb = math.cos(beta), math.sin(beta)
        if linear:
            theta = motor0 + motor_step * i
            ct, st = math.cos(theta), math.sin(theta)
    else:
        cb, sb = cb * cdb - sb * sdb, sb * cdb + cb * sdb
        if linear:
            ct, st = ct * cdt - st * sdt, st * cdt + ct * sdt
    return cb, sb, ct, st


@njit(cache=True, inline="always")
def _write_point(out, k, rho, cb, sb, ct, st, mount, horizontal):
    """Row ``k`` of ``out``: the point at range ``rho`` of a beam at scan angle (cos, sin)
    ``(cb, sb)`` and motor angle ``(ct, st)``, in base_link (the sensor's mounting)."""
    if horizontal:
        out[k, 0] = rho * cb * ct + mount[0]
        out[k, 1] = rho * sb + mount[1]
        out[k, 2] = -rho * cb * st + mount[2]
    else:
        out[k, 0] = rho * cb * ct + mount[0]
        out[k, 1] = rho * cb * st + mount[1]
        out[k, 2] = -rho * sb + mount[2]


@njit(cache=True)
def _scan_to_points(ranges, angle_min, angle_increment, range_min, range_max, motor,
                    motor0, motor_step, mount, horizontal, out, beam_out):
    """Kernel: valid beams → points in base_link. Returns the number of points written.

    The motor angle of beam ``i`` is ``motor[i]``, or with an empty ``motor`` it is
    ``motor0 + i·motor_step``. Linear angles advance by a rotation from beam to beam (four
    products instead of a sine and a cosine), exact again every ``_RESYNC`` beams.

    The mounting is a constant in each of the two compiled loops: read as a flag in one loop,
    the loop ran about four times slower (22 against 6 µs for a 682-beam scan with linear
    motor angles, 29 against 11 µs with per-beam ones; session 12)."""
    if horizontal:
        return _points_loop(ranges, angle_min, angle_increment, range_min, range_max, motor,
                            motor0, motor_step, mount, True, out, beam_out)
    return _points_loop(ranges, angle_min, angle_increment, range_min, range_max, motor,
                        motor0, motor_step, mount, False, out, beam_out)


@njit(cache=True, inline="always")
def _points_loop(ranges, angle_min, angle_increment, range_min, range_max, motor, motor0,
                 motor_step, mount, horizontal, out, beam_out):
    """:func:`_scan_to_points`' loop, for one mounting (a literal ``horizontal``)."""
    n = ranges.shape[0]
    linear = motor.shape[0] == 0
    cdb, sdb = math.cos(angle_increment), math.sin(angle_increment)
    cdt, sdt = math.cos(motor_step), math.sin(motor_step)
    cb = sb = ct = st = 0.0
    k = 0
    for i in range(n):
        cb, sb, ct, st = _advance(i, angle_min, angle_increment, cdb, sdb, linear, motor0,
                                  motor_step, cdt, sdt, cb, sb, ct, st)
        rho = ranges[i]
        if not (rho >= range_min and rho <= range_max):  # False for NaN; inf > range_max
            continue
        if not linear:
            theta = motor[i]
            ct, st = math.cos(theta), math.sin(theta)
        _write_point(out, k, rho, cb, sb, ct, st, mount, horizontal)
        beam_out[k] = i
        k += 1
    return k


@njit(cache=True)
def _scan_to_points_ends(ranges, angle_min, angle_increment, range_min, range_max, motor,
                         motor0, motor_step, mount, horizontal, far, out, beam_out, sel):
    """Kernel: :func:`_scan_to_points` and the beam ends of one pass. Every valid beam's point
    and every beam without an echo (range 0 or +inf) at range ``far`` go to ``out`` and
    ``beam_out``, in beam order; ``sel`` gets the rows of ``out`` that are valid beams'
    points. Returns ``(rows of out, rows of sel)``. Each row is bit for bit what
    :func:`_scan_to_points` writes for that beam at that range (the same angle recurrence).
    The caller makes sure ``range_min > 0`` (a range 0 then is never valid) and that ``far``
    itself is valid. The mounting is a
    constant in each compiled loop (as :func:`_scan_to_points`)."""
    if horizontal:
        return _ends_loop(ranges, angle_min, angle_increment, range_min, range_max, motor,
                          motor0, motor_step, mount, True, far, out, beam_out, sel)
    return _ends_loop(ranges, angle_min, angle_increment, range_min, range_max, motor,
                      motor0, motor_step, mount, False, far, out, beam_out, sel)


@njit(cache=True, inline="always")
def _ends_loop(ranges, angle_min, angle_increment, range_min, range_max, motor, motor0,
               motor_step, mount, horizontal, far, out, beam_out, sel):
    """:func:`_scan_to_points_ends`' loop, for one mounting (a literal ``horizontal``)."""
    n = ranges.shape[0]
    linear = motor.shape[0] == 0
    cdb, sdb = math.cos(angle_increment), math.sin(angle_increment)
    cdt, sdt = math.cos(motor_step), math.sin(motor_step)
    cb = sb = ct = st = 0.0
    k = 0
    kv = 0
    for i in range(n):
        cb, sb, ct, st = _advance(i, angle_min, angle_increment, cdb, sdb, linear, motor0,
                                  motor_step, cdt, sdt, cb, sb, ct, st)
        rho = ranges[i]
        if rho >= range_min and rho <= range_max:  # False for NaN; inf > range_max
            sel[kv] = k
            kv += 1
        elif rho == 0.0 or rho == math.inf:
            rho = far
        else:
            continue
        if not linear:
            theta = motor[i]
            ct, st = math.cos(theta), math.sin(theta)
        _write_point(out, k, rho, cb, sb, ct, st, mount, horizontal)
        beam_out[k] = i
        k += 1
    return k, kv


@njit(cache=True)
def _motor_span(motor):
    """``(all finite, lowest, highest)`` of per-beam motor angles, one pass."""
    lo = math.inf
    hi = -math.inf
    for v in motor:
        if not math.isfinite(v):
            return False, 0.0, 0.0
        lo = min(lo, v)
        hi = max(hi, v)
    return True, lo, hi


_LINEAR = np.empty(0, dtype=np.float64)


def _motor_args(n: int, motor_angle: float | np.ndarray, motor_angle_end: float | None
                ) -> tuple[np.ndarray, float, float]:
    """The kernels' ``(motor, start, step)`` of a scalar motor angle (and its end) or of
    per-beam angles, checked (ValueError) and warned about (degrees given?)."""
    if isinstance(motor_angle, (float, int)) or np.ndim(motor_angle) == 0:
        start = float(motor_angle)
        end = start if motor_angle_end is None else float(motor_angle_end)
        if not (math.isfinite(start) and math.isfinite(end)):
            raise ValueError(f"motor angle ({start!r}, {end!r}): must be finite")
        widest = max(abs(start), abs(end))
        motor = _LINEAR  # the kernel steps from start to end
        step = (end - start) / (n - 1) if n > 1 else 0.0
    else:
        if motor_angle_end is not None:
            raise ValueError("motor_angle_end goes with a scalar motor_angle, not a per-beam array")
        motor = np.ascontiguousarray(motor_angle, dtype=np.float64)
        if motor.shape != (n,):
            hint = (": the angles at the first and the last beam go as a tuple (start, end)"
                    if motor.shape == (2,) else "")
            raise ValueError(f"per-beam motor angles have shape {motor.shape}: expected "
                             f"({n},){hint}")
        finite, lo, hi = _motor_span(motor)
        if not finite:
            raise ValueError("per-beam motor angles must be finite")
        widest = max(-lo, hi)
        start = step = 0.0
    if widest > 2.0 * math.pi + 1e-6:
        unit_warning(f"motor angle ±{widest!r}: radians are expected; beyond 2π it looks like "
                     "degrees (math.radians converts)", cause="motor-angle")
    return motor, start, step


def _warn_beyond(scan: LaserScan, ranges: np.ndarray) -> None:
    """The millimetre warning of a scan without a single valid beam (if it has readings)."""
    with np.errstate(invalid="ignore"):
        beyond = np.isfinite(ranges) & (ranges > scan.range_max)
    if beyond.any():
        unit_warning(f"scan at t = {scan.stamp:.3f} s: every beam with a reading is beyond "
                     f"range_max = {scan.range_max:g} m (up to {ranges[beyond].max():g}): "
                     "ranges in millimetres? LaserScan.ranges are metres",
                     cause="ranges-beyond-max")


def scan_points(scan: LaserScan, mount: np.ndarray, horizontal: bool,
                motor_angle: float | np.ndarray, motor_angle_end: float | None = None,
                ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`scan_to_points` with ``return_beams``, the mount given as a float64 array
    ``(3,)`` and ``horizontal`` for the mounting (no config read per scan): for internal use
    (the :class:`~baywindow.Mapper`), no checks of ``mount``."""
    n = len(scan)
    motor, start, step = _motor_args(n, motor_angle, motor_angle_end)
    ranges = scan.ranges
    if ranges.dtype != np.float64 or not ranges.flags.c_contiguous:
        ranges = np.ascontiguousarray(ranges, dtype=np.float64)
    out = np.empty((n, 3), dtype=np.float64)
    beams = np.empty(n, dtype=np.int64)
    k = _scan_to_points(ranges, scan.angle_min, scan.angle_increment, scan.range_min,
                        scan.range_max, motor, start, step, mount, horizontal, out, beams)
    if k == 0 and n:
        _warn_beyond(scan, ranges)
    return out[:k], beams[:k]


def beam_end_range(scan: LaserScan) -> float | None:
    """The range of a beam end without echo, ``range_max·(1 − 10⁻⁶)``; None where
    :func:`scan_points_and_ends` does not apply (``range_min`` 0: a range 0 may be a reading;
    or the end itself would be invalid)."""
    far = scan.range_max * (1.0 - 1e-6)
    return far if 0.0 < scan.range_min <= far else None


def scan_points_and_ends(scan: LaserScan, mount: np.ndarray, horizontal: bool,
                         motor_angle: float | np.ndarray, motor_angle_end: float | None = None,
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """:func:`scan_to_points` with ``return_beams`` (the mount as a float64 array ``(3,)``,
    ``horizontal`` the mounting), and with it in the same pass the *beam ends*: the points
    again with, for every beam without an echo (range 0, the URG's code, or +inf), a point at
    ``range_max·(1 − 10⁻⁶)`` along it, in beam order (what a vertical fan's clearing needs).

    Returns ``(ends, end_beams, sel)``: the beam ends (``(M, 3)``) and their beams; the points
    are ``ends[sel]`` (their beams ``end_beams[sel]``), and ``sel`` is None when every beam
    end is a point (``ends`` then is the points). Bit for bit the points of
    :func:`scan_to_points` and of a second call on the scan with those ranges replaced.
    For internal use (the :class:`~baywindow.Mapper`): no checks of ``mount``; ValueError
    where :func:`beam_end_range` is None."""
    n = len(scan)
    motor, start, step = _motor_args(n, motor_angle, motor_angle_end)
    ranges = scan.ranges
    if ranges.dtype != np.float64 or not ranges.flags.c_contiguous:
        ranges = np.ascontiguousarray(ranges, dtype=np.float64)
    far = beam_end_range(scan)
    if far is None:
        raise ValueError(f"scan with range_min = {scan.range_min!r}: no one-pass beam ends "
                         "(a range 0 may be a reading)")
    out = np.empty((n, 3), dtype=np.float64)
    beams = np.empty(n, dtype=np.int64)
    sel = np.empty(n, dtype=np.int64)
    k, kv = _scan_to_points_ends(ranges, scan.angle_min, scan.angle_increment, scan.range_min,
                                 scan.range_max, motor, start, step, mount, horizontal, far, out,
                                 beams, sel)
    if kv == 0 and n:
        _warn_beyond(scan, ranges)
    return out[:k], beams[:k], (None if k == kv else sel[:kv])


def scan_to_points(
    scan: LaserScan,
    sensor: SensorConfig,
    motor_angle: float | np.ndarray,
    motor_angle_end: float | None = None,
    *,
    return_beams: bool = False,
) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Convert a scan to points in ``base_link``, one per valid beam, in beam order.

    Parameters
    ----------
    scan : LaserScan
        The scan; invalid beams (NaN, inf, outside ``[range_min, range_max]``, error codes) are
        dropped, never mapped.
    sensor : SensorConfig
        Mount position and mounting (vertical or horizontal).
    motor_angle : float or ndarray, shape (N,)
        Motor angle, **radians**: at the first beam (a float), or one per beam (an array).
    motor_angle_end : float, optional
        Motor angle at the last beam, radians; the angle of every beam is interpolated linearly
        between ``motor_angle`` and this. Omitted: the motor is taken as still during the scan
        (or ``motor_angle`` is per beam).
    return_beams : bool
        Also return the index of the beam behind every point.

    Returns
    -------
    points_base : ndarray, shape (M, 3), float64
        Points in ``base_link``, metres, ``M ≤ N``.
    beams : ndarray, shape (M,), int64
        Only with ``return_beams``: the beam index of each point.

    Warns
    -----
    UnitWarning
        Once per process each: a motor angle beyond ±2π (degrees given?), and a scan whose
        every beam with a reading above ``range_min`` lies beyond ``range_max`` (millimetres
        given?).
    """
    n = len(scan)
    motor, start, step = _motor_args(n, motor_angle, motor_angle_end)
    ranges = np.ascontiguousarray(scan.ranges, dtype=np.float64)
    mount = np.array([sensor.mount_x, sensor.mount_y, sensor.mount_z], dtype=np.float64)
    out = np.empty((n, 3), dtype=np.float64)
    beams = np.empty(n, dtype=np.int64)
    k = _scan_to_points(ranges, scan.angle_min, scan.angle_increment, scan.range_min,
                        scan.range_max, motor, start, step, mount,
                        sensor.mounting == "horizontal", out, beams)
    if k == 0 and n:
        _warn_beyond(scan, ranges)
    if return_beams:
        return out[:k], beams[:k]
    return out[:k]
