"""Sweep patterns of the motor, and the profile-position motion that follows them.

One source of motor targets for the simulator and the real motor alike: the sweep
always goes back and forth between two limits (the cables must not wind up), computed from the
local map's parameters:

* ``V_WINDOW`` — sensor vertical, sweeping left/right between the azimuths of the bay window's
  outer edges;
* ``H_WINDOW`` — sensor horizontal, tilting between the angles under which the front pane's top
  and bottom edges are seen (positive tilt looks down);
* ``OMNI`` — 0 ↔ 2π;
* ``SET`` — ``ang_min`` ↔ ``ang_max`` of the configuration.

Angles are radians here; the configuration's degrees are converted at this edge.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..config import Config
from ..geometry import bay_window_panes

__all__ = ["ProfileMotion", "SweepPattern", "sweep_limits", "sweep_period"]


def sweep_limits(config: Config) -> tuple[float, float]:
    """The ``(low, high)`` motor angles of the configured mode, radians."""
    mode = config.motor.mode
    lm = config.local_map
    if mode == "V_WINDOW":
        right, _, left = bay_window_panes(lm)
        return right.azimuth_lo, left.azimuth_hi
    if mode == "H_WINDOW":
        rows = round(lm.length / lm.map_resolution) + 1
        half = 0.5 * rows * lm.map_resolution
        dz_top = lm.map_elevation + half - config.sensor.mount_z
        dz_bottom = lm.map_elevation - half - config.sensor.mount_z
        ahead = lm.map_distance - config.sensor.mount_x
        return -math.atan2(dz_top, ahead), -math.atan2(dz_bottom, ahead)
    if mode == "OMNI":
        return 0.0, 2.0 * math.pi
    return math.radians(config.motor.ang_min), math.radians(config.motor.ang_max)


def sweep_period(config: Config) -> float:
    """Seconds of one sweep there and back between the limits (:func:`sweep_limits`), at the
    configured speed and acceleration (:attr:`SweepPattern.period`): the longest the sweep
    takes to come back to a plane's azimuth.

    Examples
    --------
    >>> from baywindow import Config
    >>> round(sweep_period(Config()), 2)  # V_WINDOW's ±66°, 6.67 s a turn, 180°/s²
    5.5
    """
    return SweepPattern(config).period


@dataclass
class ProfileMotion:
    """Trapezoidal profile-position motion from one target to the next (as an EPOS2 in
    profile position mode): accelerate at ``acceleration``, cruise at ``velocity``, decelerate
    to stop on the target. Radians, rad/s, rad/s².

    ``position(t)`` gives the angle ``t`` seconds after the move started at ``start``.
    """

    start: float
    target: float
    velocity: float
    acceleration: float

    def __post_init__(self) -> None:
        if not (self.velocity > 0 and self.acceleration > 0):
            raise ValueError(f"velocity {self.velocity!r} and acceleration "
                             f"{self.acceleration!r} must be positive")
        dist = abs(self.target - self.start)
        t_acc = self.velocity / self.acceleration
        if self.acceleration * t_acc * t_acc >= dist:  # never reaches cruise: a triangle
            t_acc = math.sqrt(dist / self.acceleration)
            self.peak = self.acceleration * t_acc
            self.t_cruise = 0.0
        else:
            self.peak = self.velocity
            self.t_cruise = (dist - self.acceleration * t_acc * t_acc) / self.velocity
        self.t_acc = t_acc
        self.duration = 2.0 * t_acc + self.t_cruise
        self.sign = 1.0 if self.target >= self.start else -1.0

    def position(self, t: np.ndarray | float) -> np.ndarray:
        """Angle at time(s) ``t`` after the start of the move (clamped to the move)."""
        t = np.clip(np.asarray(t, dtype=np.float64), 0.0, self.duration)
        a, ta, tc = self.acceleration, self.t_acc, self.t_cruise
        d = np.where(t < ta, 0.5 * a * t * t,
                     np.where(t < ta + tc, 0.5 * a * ta * ta + self.peak * (t - ta),
                              0.5 * a * ta * ta + self.peak * tc
                              + self.peak * (t - ta - tc) - 0.5 * a * (t - ta - tc) ** 2))
        return self.start + self.sign * d


class SweepPattern:
    """The back-and-forth sweep of the configured mode, as a function of time.

    Parameters
    ----------
    config : Config
        Mode and limits (:func:`sweep_limits`); speed from ``motor.turn_time`` (seconds per
        output turn: the dissertation's 6.67 s) and ``motor.acceleration`` (deg/s²).
    start_angle : float, optional
        Where the motor is at ``t = 0``, radians (default: the low limit).

    Examples
    --------
    >>> from baywindow import Config
    >>> sweep = SweepPattern(Config())
    >>> lo, hi = sweep.limits
    >>> bool(abs(sweep.angle(0.0) - lo) < 1e-12)
    True
    """

    def __init__(self, config: Config, start_angle: float | None = None) -> None:
        self.limits = sweep_limits(config)
        self.velocity = 2.0 * math.pi / config.motor.turn_time
        self.acceleration = math.radians(config.motor.acceleration)
        lo, hi = self.limits
        start = lo if start_angle is None else float(start_angle)
        if not lo - 1e-9 <= start <= hi + 1e-9:
            raise ValueError(f"start_angle {start!r} outside the sweep limits ({lo}, {hi})")
        self._moves: list[tuple[float, ProfileMotion]] = []
        self._t_end = 0.0
        self._pos = start
        self._next = hi if start < hi else lo

    def targets(self):
        """The targets the motor is sent, in order: alternately the high and low limits."""
        nxt = self._next
        lo, hi = self.limits
        while True:
            yield nxt
            nxt = lo if nxt == hi else hi

    def _extend(self, t: float) -> None:
        lo, hi = self.limits
        while self._t_end <= t:
            move = ProfileMotion(self._pos, self._next, self.velocity, self.acceleration)
            self._moves.append((self._t_end, move))
            self._t_end += max(move.duration, 1e-6)
            self._pos = self._next
            self._next = lo if self._next == hi else hi

    def angle(self, t: np.ndarray | float) -> np.ndarray | float:
        """Motor angle at time(s) ``t`` ≥ 0, seconds → radians (a float for a scalar ``t``)."""
        t = np.asarray(t, dtype=np.float64)
        if np.any(t < 0):
            raise ValueError("sweep time must be ≥ 0")
        self._extend(float(np.max(t)) if t.size else 0.0)
        starts = np.array([s for s, _ in self._moves])
        idx = np.searchsorted(starts, t, side="right") - 1
        out = np.empty(t.shape)
        for k in np.unique(idx):
            sel = idx == k
            s, move = self._moves[k]
            out[sel] = move.position(t[sel] - s)
        return out if out.ndim else float(out)

    @property
    def period(self) -> float:
        """Time of one sweep there and back between the limits, seconds."""
        lo, hi = self.limits
        return 2.0 * ProfileMotion(lo, hi, self.velocity, self.acceleration).duration
