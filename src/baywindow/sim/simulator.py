"""The virtual robot: a URG-04LX on the sweep motor, a path, odometry, and the scans it makes.

Each beam has its own time: the motor angle (from the same :class:`~baywindow.motion.sweep.
SweepPattern` that drives the real motor) and the robot pose are evaluated at it, the ray is
cast in the scene, noise is added, and a beam that hits nothing within range carries the URG's
error code 0 (no echo) — below ``range_min``, so the scan conversion drops it.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from ..config import Config
from ..geometry import Pose2D, wrap_angle
from ..hw import urg04lx as P
from ..motion.sweep import SweepPattern
from ..scan import LaserScan
from .scene import Scene

__all__ = ["URG04LX", "Frame", "Path", "Simulation"]


@dataclass(frozen=True)
class URG04LX:
    """The sensor model: the URG-04LX's PP parameters (ARES 1024, AMIN 44, AMAX 725, AFRT 384,
    SCAN 600 rpm, DMIN 20 mm, DMAX 5600 mm, from :mod:`baywindow.hw.urg04lx`, which the
    emulator uses too) and its range noise."""

    steps_per_turn: int = P.ARES
    first_step: int = P.AMIN
    last_step: int = P.AMAX
    front_step: int = P.AFRT
    scan_time: float = P.SCAN_TIME
    range_min: float = P.DMIN / 1000.0
    range_max: float = P.DMAX / 1000.0
    noise: float = 0.01  # relative range noise, 1σ (the URG-04LX: about 1 % to 3 %)

    @property
    def beams(self) -> int:
        """Beams per scan (682)."""
        return self.last_step - self.first_step + 1

    @property
    def angle_increment(self) -> float:
        """Angle between beams, radians."""
        return 2.0 * math.pi / self.steps_per_turn

    @property
    def angle_min(self) -> float:
        """Angle of the first beam, radians."""
        return (self.first_step - self.front_step) * self.angle_increment

    @property
    def time_increment(self) -> float:
        """Time between beams, seconds (≈ 97.7 µs)."""
        return self.scan_time / self.steps_per_turn


@dataclass(frozen=True)
class Path:
    """A path of straight lines and turns in place, starting at ``start``.

    ``segments`` are ``("forward", metres)`` and ``("turn", radians)`` (positive = left);
    the robot moves at ``speed`` m/s and turns at ``turn_rate`` rad/s, after ``wait`` seconds
    standing still.
    """

    segments: Sequence[tuple[str, float]] = ()
    start: Pose2D = Pose2D()  # noqa: RUF009 - Pose2D is frozen: sharing it is safe
    speed: float = 0.3
    turn_rate: float = 0.5
    wait: float = 0.0

    def __post_init__(self) -> None:
        for kind, amount in self.segments:
            if kind not in ("forward", "turn") or not math.isfinite(amount):
                raise ValueError(f"path segment ({kind!r}, {amount!r}): expected ('forward', "
                                 "metres) or ('turn', radians)")

    @property
    def duration(self) -> float:
        """Time to drive the whole path, seconds."""
        return self.wait + sum(abs(a) / (self.speed if k == "forward" else self.turn_rate)
                               for k, a in self.segments)

    def pose(self, t: np.ndarray) -> np.ndarray:
        """True poses ``(N, 3)`` — x, y, yaw — at times ``t``."""
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        out = np.empty((t.size, 3))
        x, y, yaw = self.start.x, self.start.y, self.start.yaw
        t0 = self.wait
        out[:] = (x, y, yaw)
        for kind, amount in self.segments:
            dur = abs(amount) / (self.speed if kind == "forward" else self.turn_rate)
            sel = t > t0
            frac = np.clip((t[sel] - t0) / dur, 0.0, 1.0) if dur > 0 else np.ones(sel.sum())
            if kind == "forward":
                out[sel, 0] = x + frac * amount * math.cos(yaw)
                out[sel, 1] = y + frac * amount * math.sin(yaw)
                out[sel, 2] = yaw
                x += amount * math.cos(yaw)
                y += amount * math.sin(yaw)
            else:
                out[sel, 0] = x
                out[sel, 1] = y
                out[sel, 2] = yaw + frac * amount
                yaw += amount
            t0 += dur
        return out


@dataclass(frozen=True)
class Frame:
    """One simulated scan with what the robot knows when it arrives.

    Attributes
    ----------
    scan : LaserScan
        The scan, beam times from ``scan.stamp``.
    motor_angles : ndarray, shape (beams,)
        Motor angle at each beam, radians (what the motor driver reports, interpolated).
    odom_first, odom_last : Pose2D
        Odometry poses at the first and the last beam.
    true_last : Pose2D
        The true pose at the last beam (ground truth, for scoring).
    """

    scan: LaserScan
    motor_angles: np.ndarray
    odom_first: Pose2D
    odom_last: Pose2D
    true_last: Pose2D


class Simulation:
    """A rotating URG-04LX on a robot driving a path through a scene.

    Parameters
    ----------
    scene : Scene
    config : Config
        Mode, limits and speed of the sweep; sensor mount and mounting; ``base_height``.
    path : Path
        The robot's path (default: standing still).
    sensor : URG04LX
        The sensor model (noise, range).
    odometry_noise : tuple of float
        ``(per metre, per radian)`` 1σ drift of odometry: translation error per metre driven and
        yaw error per radian turned; ``(0, 0)`` is perfect odometry.
    seed : int
        Seed of the noise.
    sweep_start : float, optional
        The motor's angle at ``t = 0``, radians, within the sweep's limits (default: the low
        limit). Where the sweep stands when the first scan starts sets which azimuths its scan
        planes take, sweep after sweep (a sweep at the dissertation's speed lasts close to a
        whole number of scans, so they barely move): vary it to vary what falls between them.
    """

    def __init__(self, scene: Scene, config: Config, path: Path | None = None,
                 sensor: URG04LX | None = None, odometry_noise: tuple[float, float] = (0.0, 0.0),
                 seed: int = 0, sweep_start: float | None = None) -> None:
        self.scene = scene
        self.config = config
        self.path = path or Path()
        self.sensor = sensor or URG04LX()
        self.sweep = SweepPattern(config, start_angle=sweep_start)
        self.odometry_noise = odometry_noise
        self.rng = np.random.default_rng(seed)
        s = config.sensor
        self.mount = np.array([s.mount_x, s.mount_y, s.mount_z])
        self.horizontal = s.mounting == "horizontal"
        self._odom = np.array([self.path.start.x, self.path.start.y, self.path.start.yaw])
        self._last_true = self._odom.copy()

    def _odometry(self, true_poses: np.ndarray) -> np.ndarray:
        """Odometry along the true poses, drifting by the configured noise."""
        sig_t, sig_r = self.odometry_noise
        out = np.empty_like(true_poses)
        prev = self._last_true
        odom = self._odom
        for n, p in enumerate(true_poses):
            step = Pose2D.between(Pose2D(*prev), Pose2D(*p))
            dist = math.hypot(step.x, step.y)
            if sig_t or sig_r:
                step = Pose2D(step.x * (1 + sig_t * self.rng.standard_normal()),
                              step.y * (1 + sig_t * self.rng.standard_normal()),
                              step.yaw + sig_r * abs(step.yaw) * self.rng.standard_normal()
                              + sig_t * dist * self.rng.standard_normal())
            o = Pose2D(*odom).compose(step)
            odom = np.array([o.x, o.y, o.yaw])
            out[n] = odom
            prev = p
        self._odom = odom
        self._last_true = true_poses[-1].copy()
        return out

    def cast_scan(self, theta: np.ndarray, poses: np.ndarray, scene: Scene | None = None
                  ) -> np.ndarray:
        """Ranges of one scan (metres, 0 for no echo, noise added) for per-beam motor angles
        ``theta`` (radians) and per-beam robot poses ``(beams, 3)`` in ``map``, in ``scene``
        (default: the simulation's scene; its movers are placed per scan by :meth:`frames`)."""
        sen = self.sensor
        beta = sen.angle_min + sen.angle_increment * np.arange(sen.beams)
        cb, sb = np.cos(beta), np.sin(beta)
        ct, st = np.cos(theta), np.sin(theta)
        if self.horizontal:
            d = np.column_stack([cb * ct, sb, -cb * st])
        else:
            d = np.column_stack([cb * ct, cb * st, -sb])
        cy, sy = np.cos(poses[:, 2]), np.sin(poses[:, 2])
        dirs = np.column_stack([cy * d[:, 0] - sy * d[:, 1], sy * d[:, 0] + cy * d[:, 1],
                                d[:, 2]])
        origins = np.column_stack([
            poses[:, 0] + cy * self.mount[0] - sy * self.mount[1],
            poses[:, 1] + sy * self.mount[0] + cy * self.mount[1],
            np.full(sen.beams, self.mount[2] + self.config.global_map.base_height)])
        rho = (self.scene if scene is None else scene).cast(origins, dirs, sen.range_max)
        if sen.noise > 0.0:
            rho = rho * (1.0 + sen.noise * self.rng.standard_normal(sen.beams))
        rho[~np.isfinite(rho) | (rho > sen.range_max)] = 0.0  # error code 0: no echo
        rho[(rho > 0.0) & (rho < sen.range_min)] = 0.001      # too close: code 1
        return rho

    def frames(self, duration: float | None = None) -> Iterator[Frame]:
        """The scans of ``duration`` seconds (default: the path's duration plus one second)."""
        sen = self.sensor
        if duration is None:
            duration = self.path.duration + 1.0
        n_scans = int(math.floor(duration / sen.scan_time + 1e-9))
        beams = np.arange(sen.beams)
        for k in range(n_scans):
            stamp = k * sen.scan_time
            t = stamp + beams * sen.time_increment
            theta = self.sweep.angle(t)
            poses = self.path.pose(t)
            # movers stand where they are at the scan's middle (a person moves ~1 cm per scan)
            rho = self.cast_scan(theta, poses, self.scene.at(stamp + 0.5 * sen.scan_time))
            scan = LaserScan(ranges=rho, angle_min=sen.angle_min,
                             angle_increment=sen.angle_increment,
                             time_increment=sen.time_increment, range_min=sen.range_min,
                             range_max=sen.range_max, stamp=stamp, scan_time=sen.scan_time)
            odom = self._odometry(poses[[0, -1]])
            yield Frame(scan, theta, Pose2D(*odom[0]), Pose2D(*odom[1]),
                        Pose2D(poses[-1, 0], poses[-1, 1], wrap_angle(poses[-1, 2])))
