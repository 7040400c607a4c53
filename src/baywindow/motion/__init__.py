"""Robot motion: odometry deltas for the local map's compensation, poses and values on a
stamped track, the planar-motion kernels (:mod:`baywindow.motion.planar`) and the sweep
motor's angle (:mod:`baywindow.motion.sweep`).

The compensation itself lives with the map it moves (:meth:`baywindow.SlidingBayWindowMap.move`,
which moves the points with :func:`~baywindow.motion.planar.rigid_inverse_2d`); this package
turns what odometry delivers into what it takes.
"""

from __future__ import annotations

from .planar import (
    deskew,
    interpolate_pose,
    odometry_delta,
    pose_on_track,
    rigid_inverse_2d,
    value_on_track,
)

__all__ = ["deskew", "interpolate_pose", "odometry_delta", "pose_on_track", "rigid_inverse_2d",
           "value_on_track"]
