"""Robot motion: odometry deltas for the local map's compensation, and pose interpolation.

The compensation kernels themselves live with the map they move
(:meth:`baywindow.SlidingBayWindowMap.move`); this module turns what odometry delivers into what
they take.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence

from ..geometry import Pose2D, wrap_angle

__all__ = ["interpolate_pose", "odometry_delta", "pose_on_track"]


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


def interpolate_pose(t: float, t0: float, pose0: Pose2D, t1: float, pose1: Pose2D) -> Pose2D:
    """The pose at time ``t`` (seconds) between two stamped poses: linear in position, along
    the shorter arc in yaw; ``t`` outside ``[t0, t1]`` extrapolates.

    Raises
    ------
    ValueError
        If ``t1 == t0`` while the poses differ, or a time is not finite.
    """
    for name, v in (("t", t), ("t0", t0), ("t1", t1)):
        if not math.isfinite(v):
            raise ValueError(f"{name} = {v!r}: must be finite")
    if t1 == t0:
        if pose0 != pose1:
            raise ValueError(f"t0 = t1 = {t0!r} with two different poses")
        return pose0
    a = (t - t0) / (t1 - t0)
    return Pose2D(pose0.x + a * (pose1.x - pose0.x), pose0.y + a * (pose1.y - pose0.y),
                  wrap_angle(pose0.yaw + a * wrap_angle(pose1.yaw - pose0.yaw)))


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
    i = bisect.bisect_left(times, t)
    for k in (i - 1, i):
        if 0 <= k < len(times) and abs(times[k] - t) < exact_within:
            return poses[k]
    if i == 0:
        return poses[0]
    if i >= len(times):
        return poses[-1]
    return interpolate_pose(t, times[i - 1], poses[i - 1], times[i], poses[i])
