"""Planar motion in one place: the robot's motion between poses, poses and values on a
stamped track, and the two kernels that move points by such a motion.

Frames follow ROS REP-103 (x forward, y left, z up, metres, radians; docs/design.md). A motion
``delta = (dx, dy, dyaw)`` is ``prev⁻¹ ∘ curr``, expressed in the previous ``base_link``; a
static point ``p`` of the old ``base_link`` is at ``R(−dyaw)·(p − (dx, dy))`` in the new one
(:func:`rigid_inverse_2d`; :meth:`~baywindow.Pose2D.inverse_transform_points` is its numpy
form). The kernels work in place on ``(N, 3)`` float64 points and leave ``z`` alone; their
numpy twins are in ``tests/reference.py``.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence

from numba import njit

from ..geometry import Pose2D, _derived, wrap_angle

__all__ = ["deskew", "interpolate_pose", "odometry_delta", "pose_on_track", "rigid_inverse_2d",
           "value_on_track"]


def odometry_delta(pose_prev: Pose2D, pose_curr: Pose2D) -> Pose2D:
    """The robot's motion between two odometry poses, expressed in the previous ``base_link``:
    ``prev⁻¹ ∘ curr`` — what :meth:`SlidingBayWindowMap.move` takes.

    Examples
    --------
    >>> d = odometry_delta(Pose2D(1.0, 1.0, math.pi / 2), Pose2D(1.0, 2.0, math.pi / 2))
    >>> round(d.x, 12), round(d.y, 12), d.yaw   # 1 m straight ahead
    (1.0, 0.0, 0.0)
    """
    if not isinstance(pose_prev, Pose2D) or not isinstance(pose_curr, Pose2D):
        raise TypeError("odometry_delta takes two Pose2D")
    return Pose2D.between(pose_prev, pose_curr)


def _check_times(**times: float) -> None:
    for name, v in times.items():
        if not math.isfinite(v):
            raise ValueError(f"{name} = {v!r}: must be finite")


def interpolate_pose(t: float, t0: float, pose0: Pose2D, t1: float, pose1: Pose2D) -> Pose2D:
    """The pose at time ``t`` (seconds) between two stamped poses: linear in position, along
    the shorter arc in yaw (so a turn through ±π goes through ±π, not back through 0); ``t``
    outside ``[t0, t1]`` extrapolates.

    Raises
    ------
    ValueError
        If ``t1 == t0`` while the poses differ, or a time is not finite.
    """
    _check_times(t=t, t0=t0, t1=t1)
    if t1 == t0:
        if pose0 != pose1:
            raise ValueError(f"t0 = t1 = {t0!r} with two different poses")
        return pose0
    a = (t - t0) / (t1 - t0)
    # a wrapped yaw needs no degrees warning: only the finiteness check of the constructor
    return _derived(pose0.x + a * (pose1.x - pose0.x), pose0.y + a * (pose1.y - pose0.y),
                    wrap_angle(pose0.yaw + a * wrap_angle(pose1.yaw - pose0.yaw)))


def _bracket(t: float, times: Sequence[float], exact_within: float) -> tuple[int, int]:
    """Where ``t`` falls on an ascending track: ``(k, -1)`` for a sample within
    ``exact_within`` seconds of it, else ``(i - 1, i)``, the samples around it (``(0, 0)``
    before the first, ``(n - 1, n - 1)`` after the last)."""
    n = len(times)
    if n == 0:
        raise ValueError("an empty track has no value")
    i = bisect.bisect_left(times, t)
    for k in (i - 1, i):
        if 0 <= k < n and abs(times[k] - t) < exact_within:
            return k, -1
    if i == 0:
        return 0, -1
    if i >= n:
        return n - 1, -1
    return i - 1, i


def pose_on_track(t: float, times: Sequence[float], poses: Sequence[Pose2D], *,
                  exact_within: float = 1e-6) -> Pose2D:
    """The pose at time ``t`` on a track of stamped poses (``times`` ascending, seconds), by
    :func:`interpolate_pose` between the two samples around ``t``.

    A sample within ``exact_within`` seconds of ``t`` is returned as it is (so a pose recorded
    at a scan's beam comes back bit for bit); before the first or after the last sample the
    track holds its end pose (no extrapolation).

    Raises
    ------
    ValueError
        If the track is empty, or ``times`` and ``poses`` differ in length.
    """
    if len(times) != len(poses):
        raise ValueError(f"{len(times)} times and {len(poses)} poses")
    if not len(times):
        raise ValueError("an empty track has no pose")
    a, b = _bracket(t, times, exact_within)
    if b < 0:
        return poses[a]
    return interpolate_pose(t, times[a], poses[a], times[b], poses[b])


def value_on_track(t: float, times: Sequence[float], values: Sequence[float], *,
                   exact_within: float = 1e-6) -> float:
    """A scalar (a joint position, radians) at time ``t`` on a track of stamped samples, as
    :func:`pose_on_track` finds a pose: a sample within ``exact_within`` seconds is returned
    as it is, the ends are held, and between two samples the value is linear in time, by the
    same formula as :func:`interpolate_pose`'s position (not wrapped: a joint may turn past
    ±π).

    Raises
    ------
    ValueError
        If the track is empty, ``times`` and ``values`` differ in length, or ``t`` is not
        finite.
    """
    if len(times) != len(values):
        raise ValueError(f"{len(times)} times and {len(values)} values")
    _check_times(t=t)
    a, b = _bracket(t, times, exact_within)
    if b < 0:
        return float(values[a])
    t0, t1 = float(times[a]), float(times[b])
    v0, v1 = float(values[a]), float(values[b])
    return v0 + (t - t0) / (t1 - t0) * (v1 - v0)


@njit(cache=True)
def rigid_inverse_2d(points, n, dx, dy, dyaw):
    """In place on the first ``n`` rows of ``points`` ``(N, 3)``, metres:
    ``p ← R(−dyaw)·(p − (dx, dy))`` (xy only) — where a static point of the old ``base_link``
    stands after the robot moved by ``(dx, dy, dyaw)`` (metres, radians, in the old frame)."""
    c = math.cos(dyaw)
    s = math.sin(dyaw)
    for m in range(n):
        x = points[m, 0] - dx
        y = points[m, 1] - dy
        points[m, 0] = c * x + s * y
        points[m, 1] = -s * x + c * y


@njit(cache=True)
def deskew(points, beams, n_beams, dx0, dy0, dyaw0):
    """In place: move each beam's point from the ``base_link`` of its own time into the one of
    the last beam. Beam ``b`` of ``n_beams`` sits at the fraction ``1 − b/(n_beams − 1)`` of the
    relative pose ``(dx0, dy0, dyaw0)`` (metres, radians) of the first beam in the last beam's
    frame (linear over one scan): ``p ← R(f·dyaw0)·p + f·(dx0, dy0)``, xy only."""
    last = max(n_beams - 1, 1)
    for m in range(points.shape[0]):
        f = 1.0 - beams[m] / last
        yaw = f * dyaw0
        c = math.cos(yaw)
        s = math.sin(yaw)
        x = points[m, 0]
        y = points[m, 1]
        points[m, 0] = c * x - s * y + f * dx0
        points[m, 1] = s * x + c * y + f * dy0
