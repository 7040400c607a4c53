"""The mapping pipeline: scans + motor angles + odometry → local map → global map.

The same code path serves the simulator, the hardware and recordings: whatever produces a
:class:`~baywindow.LaserScan`, the motor angle at its beams and the odometry pose at its first
and last beam feeds :meth:`Mapper.process`.
"""

from __future__ import annotations

import dataclasses
import math
from typing import cast

import numpy as np

from .config import Config
from .geometry import Pose2D, between_floats, compose_floats
from .grids import GlobalElevationMap, OmniMap, SlidingBayWindowMap
from .grids._common import finite_xyz
from .grids.bay_window import LOCAL_STAMP_TICK, _checked_xyyaw
from .grids.global_map import MAX_POSITION, check_pose
from .motion.planar import deskew as _deskew
from .motion.sweep import sweep_period
from .scan import LaserScan, beam_end_range, scan_points, scan_points_and_ends, scan_to_points

__all__ = ["Mapper"]


class Mapper:
    """Build the local and global maps from a stream of scans.

    For every scan: each beam becomes a point in ``base_link`` with the motor angle at its own
    time; each point is then carried into the ``base_link`` of the scan's last beam with the
    robot's motion during the scan (de-skew, from the odometry at the first and last beam); the
    local map is compensated for the motion since the previous scan and the points inserted;
    every ``integrate_every`` seconds the local map is folded into the global one.

    **Frames and pose corrections** (ROS REP 105). The odometry (``odom``) is continuous: the
    local map, kept in ``base_link``, is moved by its increments. The global map is in
    ``map``: the robot's pose there is ``map_from_odom ∘ odom``. A localisation or SLAM system
    corrects it — an ``map → odom`` jump, a loop closure — with :meth:`correct` or with the
    ``map_pose`` of :meth:`process`; the next scans then go to the corrected place. A jump of
    more than ``reanchor_distance`` or ``reanchor_angle`` re-anchors the local map: what it
    holds is first folded into the global map where it was seen, then forgotten, so nothing
    seen before the jump is drawn a second time, displaced, after it (no smear). A smaller
    correction keeps the local map (its content moves with the robot, as the estimate does).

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
    map_from_odom : Pose2D
        The ``map → odom`` transform: identity until corrected.
    reanchor_distance, reanchor_angle : float
        A correction that moves the robot's ``map`` pose by more than this (metres, default
        two local-map cells) or turns it by more (radians, default 2°) re-anchors the local map.
    reanchors : int
        How many corrections re-anchored the local map.
    window_max_age : float or None
        Seconds: the window's readings the integration folds in are at most this old — one
        sweep there and back of the configured motor
        (:func:`~baywindow.motion.sweep.sweep_period`), no less than two integration
        intervals; None (all of them) for the omni map and ``clearing: window``.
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
        #: The window's readings folded into the global map at each integration: those at
        #: most one sweep there and back old (seconds; :func:`~baywindow.motion.sweep.
        #: sweep_period`, never less than two integration intervals), and all those since the
        #: last integration (:meth:`integrate`); None for all of them (the omni map, or
        #: ``clearing: window``). An older one was not read again where the planes came back
        #: to, and folding it in again would keep what left (a person) in the global map's
        #: obstacle memory.
        self.window_max_age: float | None = (
            max(sweep_period(config), 2.0 * self.integrate_every)
            if self.rays and not self.omni else None)
        self.pose: Pose2D | None = None
        self.map_from_odom = Pose2D()
        self.reanchor_distance = 2.0 * config.local_map.map_resolution
        self.reanchor_angle = math.radians(2.0)
        self.reanchors = 0
        self.last_points = np.empty((0, 3))
        self.scans = 0
        self.points = 0
        self._last_integration: float | None = None
        self._last_stamp: float | None = None
        sensor = config.sensor
        self._mount = (sensor.mount_x, sensor.mount_y, sensor.mount_z)
        self._mount_array = np.array(self._mount, dtype=np.float64)
        self._mount_ok = finite_xyz(self._mount) is not None
        self._horizontal = sensor.mounting == "horizontal"

    @property
    def map_pose(self) -> Pose2D | None:
        """The robot's pose in ``map`` at the last scan: ``map_from_odom ∘ pose``."""
        return None if self.pose is None else self.map_from_odom.compose(self.pose)

    def correct(self, map_pose: Pose2D) -> bool:
        """The robot is at ``map_pose`` in ``map`` now (at the last scan's odometry pose):
        update ``map_from_odom``; return whether the local map was re-anchored (see the class).

        Raises
        ------
        ValueError
            Before the first scan (there is no odometry pose to correct yet), or for a pose
            more than 10⁸ m from the origin; nothing changes then.
        """
        check_pose(map_pose, "map_pose")
        if self.pose is None:
            raise ValueError("correct() before the first scan: pass map_pose to process() "
                             "with the first scan instead")
        return self._set_map_from_odom(map_pose.compose(self.pose.inverse()))

    def _set_map_from_odom(self, transform: Pose2D) -> bool:
        old_t = self.map_from_odom
        if self.pose is None:
            self.map_from_odom = transform
            return False
        jump = Pose2D.between(old_t.compose(self.pose), transform.compose(self.pose))
        if (math.hypot(jump.x, jump.y) <= self.reanchor_distance
                and abs(jump.yaw) <= self.reanchor_angle):
            self.map_from_odom = transform
            return False
        self.integrate()  # what the window holds, where it was seen (at the old transform)
        self.map_from_odom = transform
        self.local.clear()
        self.reanchors += 1
        return True

    def process(self, scan: LaserScan, motor_angles: np.ndarray | tuple[float, float],
                odom_first: Pose2D, odom_last: Pose2D, map_pose: Pose2D | None = None) -> int:
        """Map one scan; return the cells the local map wrote.

        Parameters
        ----------
        scan : LaserScan
        motor_angles : ndarray, shape (beams,), or (start, end)
            Motor angle at every beam, or at the first and last beam (interpolated), radians.
        odom_first, odom_last : Pose2D
            Odometry poses (robot in ``odom``) at the first and the last beam.
        map_pose : Pose2D, optional
            The robot's corrected pose in ``map`` at the last beam, from a localisation or
            SLAM system; it sets ``map_from_odom`` before the scan is mapped (as
            :meth:`correct` does). Without it the last correction stands.

        Raises
        ------
        ValueError
            If the scan's stamp goes backwards, or a pose is more than 10⁸ m from the origin;
            the maps are left as they were.
        """
        check_pose(odom_first, "odom_first")
        check_pose(odom_last, "odom_last")
        if map_pose is not None:
            check_pose(map_pose, "map_pose")
        if self._last_stamp is not None and scan.stamp < self._last_stamp:
            raise ValueError(f"scan stamp {scan.stamp!r} is before the previous one "
                             f"{self._last_stamp!r}")
        # the first beam's frame in the last one's (Pose2D.between's floats, no Pose2D made)
        rel = between_floats(odom_last, odom_first)
        # the beam ends only for the window's clearing by the fan (rays, not omni)
        points, ends = self._convert(scan, motor_angles, rel, self.rays and not self.omni)
        if map_pose is not None:
            self._set_map_from_odom(map_pose.compose(odom_last.inverse()))
        if self.rays:
            if isinstance(motor_angles, tuple):
                mid = 0.5 * (motor_angles[0] + motor_angles[1])
            else:
                ma = np.asarray(motor_angles, dtype=np.float64)
                mid = float(ma[ma.size // 2]) if ma.size else 0.0
            rx, ry, ryaw = compose_floats(self.map_from_odom, odom_last)  # the robot in map
            inc = abs(scan.angle_increment)
            if (self._mount_ok and math.isfinite(mid) and 0.0 < inc < 0.1
                    and abs(rx) <= MAX_POSITION and abs(ry) <= MAX_POSITION):
                # what clear_scan would check holds: straight to its work
                self.global_map._clear_scan(points, rx, ry, ryaw, self._mount, mid, scan.stamp,
                                            float(inc))
            else:  # the public method's checks, and their errors
                self.global_map.clear_scan(points, self.map_from_odom.compose(odom_last),
                                           self._mount, mid, stamp=scan.stamp,
                                           angle_increment=inc)
        if self.omni:
            written = cast(OmniMap, self.local).insert(points,
                                                       self.map_from_odom.compose(odom_last))
        else:
            bay = cast(SlidingBayWindowMap, self.local)
            if self.pose is not None:
                bay._move(*_checked_xyyaw(*between_floats(self.pose, odom_last)))
            if self.rays:
                # forget the window's readings this scan's beams passed (a person who left);
                # beams without an echo passed everything within the sensor's range
                assert ends is not None
                bay.clear_by_scan(ends, self._mount, mid,
                                  angle_increment=abs(scan.angle_increment))
            written = bay.insert(points, stamp=scan.stamp)
        self.pose = odom_last
        self.last_points = points
        self._last_stamp = scan.stamp
        self.scans += 1
        self.points += len(points)
        if (self._last_integration is None
                or scan.stamp - self._last_integration >= self.integrate_every - 1e-9):
            self.integrate(scan.stamp)
        return written

    def _convert(self, scan: LaserScan, motor_angles: np.ndarray | tuple[float, float],
                 rel: tuple[float, float, float], with_ends: bool
                 ) -> tuple[np.ndarray, np.ndarray | None]:
        """The scan's points in base_link, de-skewed by ``rel`` (the first beam's frame in the
        last one's), and with ``with_ends`` its beam ends (:meth:`_beam_ends`), else None.
        One conversion for both where the scan allows it
        (:func:`~baywindow.scan.scan_points_and_ends`), else two."""
        m0: float | np.ndarray
        m1: float | None
        if isinstance(motor_angles, tuple):
            m0, m1 = motor_angles
        else:
            m0, m1 = motor_angles, None
        rx, ry, ryaw = rel
        skew = bool(rx or ry or ryaw)
        if with_ends and beam_end_range(scan) is not None:
            ends, beams, sel = scan_points_and_ends(scan, self._mount_array, self._horizontal,
                                                    m0, m1)
            if skew:
                _deskew(ends, beams, len(scan), rx, ry, ryaw)
            return (ends if sel is None else ends[sel]), ends
        points, beams = scan_points(scan, self._mount_array, self._horizontal, m0, m1)
        if skew:
            _deskew(points, beams, len(scan), rx, ry, ryaw)
        return points, (self._beam_ends(scan, motor_angles, points, rel) if with_ends else None)

    def _points(self, scan: LaserScan, motor_angles: np.ndarray | tuple[float, float]
                ) -> tuple[np.ndarray, np.ndarray]:
        """The scan's points in base_link and their beams, the motor angles per beam or at
        the first and last beam."""
        if isinstance(motor_angles, tuple):
            out = scan_to_points(scan, self.config.sensor, motor_angles[0], motor_angles[1],
                                 return_beams=True)
        else:
            out = scan_to_points(scan, self.config.sensor, motor_angles, return_beams=True)
        return cast(tuple[np.ndarray, np.ndarray], out)

    def _beam_ends(self, scan: LaserScan, motor_angles: np.ndarray | tuple[float, float],
                   points: np.ndarray, rel: tuple[float, float, float]) -> np.ndarray:
        """The scan's points, and for every beam without an echo (range 0, the URG's code, or
        +inf) a point at ``range_max`` along it, in base_link, de-skewed as ``points``: a
        second conversion, for the scans :meth:`_convert` cannot do in one."""
        rr = np.asarray(scan.ranges, dtype=np.float64)
        gone = (rr == 0.0) | (rr == np.inf)
        if not gone.any():
            return points
        rr = rr.copy()
        rr[gone] = scan.range_max * (1.0 - 1e-6)
        far = dataclasses.replace(scan, ranges=rr)
        ends, beams = self._points(far, motor_angles)
        if rel[0] or rel[1] or rel[2]:
            _deskew(ends, beams, len(scan), rel[0], rel[1], rel[2])
        return ends

    def integrate(self, stamp: float | None = None) -> int:
        """Fold the local map into the global map now (at the current pose)."""
        if self.pose is None:
            return 0
        st = self._last_stamp if stamp is None else stamp
        prev, self._last_integration = self._last_integration, st
        # the window's readings of one sweep, and all those since the last integration
        # whatever their age (scans far apart: a reading is folded in at least once); the
        # first integration takes everything
        age = self.window_max_age
        if age is not None:
            age = (None if prev is None or st is None
                   else max(age, st - prev + 2.0 * LOCAL_STAMP_TICK))
        mx, my = self._mount[0], self._mount[1]
        gm = self.global_map
        # the robot in map: map_pose's floats (Pose2D.compose's), no Pose2D made
        x, y, yaw = compose_floats(self.map_from_odom, self.pose)
        c, s = math.cos(yaw), math.sin(yaw)
        sensor = (x + c * mx - s * my, y + s * mx + c * my)
        if (type(self.local) is SlidingBayWindowMap and gm.config.clearing == "rays"
                and self._mount_ok and math.isfinite(yaw)
                and abs(x) <= MAX_POSITION and abs(y) <= MAX_POSITION):
            # what integrate would check holds (a NaN fails the comparisons): straight to it
            return gm._integrate_window(self.local, x, y, yaw, st or 0.0, sensor, age)
        pose = self.map_pose  # the same floats; the public method's checks, and their errors
        assert pose is not None
        # (age is None but for the window)
        return gm.integrate(self.local, pose, stamp=st or 0.0, sensor_xy=sensor, max_age=age)
