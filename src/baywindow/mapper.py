"""The mapping pipeline: scans + motor angles + odometry → local map → global map.

The same code path serves the simulator, the hardware and recordings: whatever produces a
:class:`~baywindow.LaserScan`, the motor angle at its beams and the odometry pose at its first
and last beam feeds :meth:`Mapper.process`.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .config import Config
from .geometry import Pose2D
from .grids import GlobalElevationMap, OmniMap, SlidingBayWindowMap
from .motion.planar import deskew as _deskew
from .scan import LaserScan, scan_to_points

__all__ = ["Mapper"]


class Mapper:
    """Build the local and global maps from a stream of scans.

    For every scan: each beam becomes a point in ``base_link`` with the motor angle at its own
    time; each point is then carried into the ``base_link`` of the scan's last beam with the
    robot's motion during the scan (de-skew, from the odometry at the first and last beam); the
    local map is compensated for the motion since the previous scan and the points inserted;
    every ``integrate_every`` seconds the local map is folded into the global one.

    Parameters
    ----------
    config : Config
        All parameters; ``motor.mode`` OMNI selects the omnidirectional local map, any other
        mode the sliding bay window.
    integrate_every : float, optional
        Seconds of scan time between two integrations into the global map; 0 integrates
        after every scan. Default: ``config.global_map.integrate_every`` (0.5 s unless
        configured; see there for a moving robot).

    Attributes
    ----------
    local : SlidingBayWindowMap or OmniMap
    global_map : GlobalElevationMap
    pose : Pose2D or None
        Odometry pose of the local map's ``base_link`` (the last scan's last beam).
    last_points : ndarray, shape (N, 3)
        The last scan's points in ``base_link`` at ``pose``, de-skewed, in beam order: what
        the maps were given.
    """

    def __init__(self, config: Config, *, integrate_every: float | None = None) -> None:
        if not isinstance(config, Config):
            raise TypeError(f"config is a {type(config).__name__}: expected a Config")
        if integrate_every is None:
            integrate_every = config.global_map.integrate_every
        if not integrate_every >= 0.0:
            raise ValueError(f"integrate_every = {integrate_every!r}: must be ≥ 0 seconds")
        self.config = config
        self.omni = config.motor.mode == "OMNI"
        self.local: SlidingBayWindowMap | OmniMap = (
            OmniMap(config.local_map, config.global_map) if self.omni
            else SlidingBayWindowMap(config.local_map, floor_max_z=(
                config.global_map.obstacle_threshold - config.global_map.base_height)))
        self.global_map = GlobalElevationMap(config.global_map)
        #: Free space from each scan's vertical fan (``global_map.clearing: rays``, vertical
        #: mounting); else from the window's field of view at each integration.
        self.rays = (config.global_map.clearing == "rays"
                     and config.sensor.mounting == "vertical")
        if not self.rays and config.global_map.clearing == "rays":
            # the horizontal mounting's fan is no vertical plane: the window's field of view
            self.global_map = GlobalElevationMap(dataclasses.replace(config.global_map,
                                                                     clearing="window"))
        self.integrate_every = float(integrate_every)
        self.pose: Pose2D | None = None
        self.last_points = np.empty((0, 3))
        self.scans = 0
        self.points = 0
        self._last_integration: float | None = None
        self._last_stamp: float | None = None

    def process(self, scan: LaserScan, motor_angles: np.ndarray | tuple[float, float],
                odom_first: Pose2D, odom_last: Pose2D) -> int:
        """Map one scan; return the cells the local map wrote.

        Parameters
        ----------
        scan : LaserScan
        motor_angles : ndarray, shape (beams,), or (start, end)
            Motor angle at every beam, or at the first and last beam (interpolated), radians.
        odom_first, odom_last : Pose2D
            Odometry poses (robot in ``map``/``odom``) at the first and the last beam.

        Raises
        ------
        ValueError
            If the scan's stamp goes backwards; the maps are left as they were.
        """
        if self._last_stamp is not None and scan.stamp < self._last_stamp:
            raise ValueError(f"scan stamp {scan.stamp!r} is before the previous one "
                             f"{self._last_stamp!r}")
        if isinstance(motor_angles, tuple):
            points, beams = scan_to_points(scan, self.config.sensor, motor_angles[0],
                                           motor_angles[1], return_beams=True)
        else:
            points, beams = scan_to_points(scan, self.config.sensor, motor_angles,
                                           return_beams=True)
        rel = Pose2D.between(odom_last, odom_first)  # first beam's frame in the last one's
        if rel.x or rel.y or rel.yaw:
            _deskew(points, beams, len(scan), rel.x, rel.y, rel.yaw)
        if self.rays:
            if isinstance(motor_angles, tuple):
                mid = 0.5 * (motor_angles[0] + motor_angles[1])
            else:
                ma = np.asarray(motor_angles, dtype=np.float64)
                mid = float(ma[ma.size // 2]) if ma.size else 0.0
            s = self.config.sensor
            self.global_map.clear_scan(points, odom_last, (s.mount_x, s.mount_y, s.mount_z),
                                       mid, stamp=scan.stamp,
                                       angle_increment=abs(scan.angle_increment))
        if self.omni:
            written = self.local.insert(points, odom_last)
        else:
            if self.pose is not None:
                self.local.move(Pose2D.between(self.pose, odom_last))
            written = self.local.insert(points, stamp=scan.stamp)
        self.pose = odom_last
        self.last_points = points
        self._last_stamp = scan.stamp
        self.scans += 1
        self.points += len(points)
        if (self._last_integration is None
                or scan.stamp - self._last_integration >= self.integrate_every - 1e-9):
            self.integrate(scan.stamp)
        return written

    def integrate(self, stamp: float | None = None) -> int:
        """Fold the local map into the global map now (at the current pose)."""
        if self.pose is None:
            return 0
        st = self._last_stamp if stamp is None else stamp
        self._last_integration = st
        return self.global_map.integrate(self.local, self.pose, stamp=st or 0.0)
