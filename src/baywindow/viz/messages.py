"""Foxglove messages of the mapping state: the scan, the bay window, the grids, the frames.

Each function builds one ``foxglove.messages`` object (``pip install "baywindow[viz]"``) from
baywindow's data, read through the maps' public methods. Frames (ROS REP 105 / 103):

* ``map`` — the global maps; ``map → odom`` is the mapper's ``map_from_odom``;
* ``odom`` — ``odom → base_link`` is the odometry pose of the last scan;
* ``base_link`` — the bay window's cells and panes;
* ``laser`` — the scan; ``base_link → laser`` is ``translation(mount) · Rz(θ) · Rx(−90°)``
  (vertical mounting) or ``translation(mount) · Ry(θ)`` (horizontal), θ the motor angle at
  the scan's middle beam (the sweep turns a few degrees during one scan).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from ..config import SensorConfig
    from ..geometry import Pose2D
    from ..grids import GlobalElevationMap, SlidingBayWindowMap
    from ..grids.tiles import CellBox
    from ..scan import LaserScan

__all__ = ["GRID_LAYERS", "cells_cloud", "frame_transforms", "grid_array", "grid_message",
           "laser_rotation", "panes_scene", "paths_scene", "pose_in_map", "read_layer",
           "scan_cloud", "timestamp"]

#: The global map's layers published as ``foxglove.Grid``, with their field's numeric type.
GRID_LAYERS = {"floor": "float32", "ceiling": "float32", "occupancy": "int8"}


def _fm() -> Any:
    try:
        import foxglove.messages as fm
    except ImportError as exc:
        raise ImportError('the Foxglove view needs foxglove-sdk: pip install "baywindow[viz]"'
                          ) from exc
    return fm


def timestamp(t: float) -> Any:
    """Seconds as a ``foxglove.Timestamp`` (whole seconds and nanoseconds; ≥ 0)."""
    fm = _fm()
    if not (math.isfinite(t) and t >= 0.0):
        raise ValueError(f"stamp {t!r}: expected finite seconds ≥ 0")
    sec = math.floor(t)
    nsec = min(round((t - sec) * 1e9), 999_999_999)
    return fm.Timestamp(sec=int(sec), nsec=int(nsec))


def _quat(q: tuple[float, float, float, float]) -> Any:
    x, y, z, w = q
    return _fm().Quaternion(x=x, y=y, z=z, w=w)


def _qmul(a: tuple[float, float, float, float], b: tuple[float, float, float, float]
          ) -> tuple[float, float, float, float]:
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz)


def _yaw_q(yaw: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw))


def laser_rotation(sensor: SensorConfig, motor_angle: float) -> tuple[float, float, float, float]:
    """The rotation of ``base_link → laser`` at motor angle ``motor_angle`` (radians), as a
    quaternion ``(x, y, z, w)``: ``Rz(θ) · Rx(−90°)`` vertical, ``Ry(θ)`` horizontal (the
    conversion of :mod:`baywindow.scan`)."""
    h = 0.5 * motor_angle
    if sensor.mounting == "horizontal":
        return (0.0, math.sin(h), 0.0, math.cos(h))
    s = math.sqrt(0.5)
    return _qmul((0.0, 0.0, math.sin(h), math.cos(h)), (-s, 0.0, 0.0, s))


def _transform(fm: Any, stamp: Any, parent: str, child: str, xyz: tuple[float, float, float],
               q: tuple[float, float, float, float]) -> Any:
    return fm.FrameTransform(timestamp=stamp, parent_frame_id=parent, child_frame_id=child,
                             translation=fm.Vector3(x=xyz[0], y=xyz[1], z=xyz[2]),
                             rotation=_quat(q))


#: One transform of :func:`frame_chain`: parent, child, translation (metres), rotation
#: quaternion ``(x, y, z, w)``.
Link = tuple[str, str, tuple[float, float, float], tuple[float, float, float, float]]


def frame_chain(map_from_odom: Pose2D, odom_pose: Pose2D, sensor: SensorConfig,
                motor_angle: float, base_height: float = 0.0) -> list[Link]:
    """``map → odom → base_link → laser``, each link ``(parent, child, xyz, quaternion)``.
    ``map`` and ``odom`` lie on the floor, where the grids are; ``base_link`` stands
    ``base_height`` metres above it (``global_map.base_height``), so that the points in
    ``base_link`` and ``laser`` meet the floor layer at its heights; ``laser`` is the mount,
    turned by the motor angle (:func:`laser_rotation`)."""
    m, o = map_from_odom, odom_pose
    return [("map", "odom", (m.x, m.y, 0.0), _yaw_q(m.yaw)),
            ("odom", "base_link", (o.x, o.y, base_height), _yaw_q(o.yaw)),
            ("base_link", "laser", (sensor.mount_x, sensor.mount_y, sensor.mount_z),
             laser_rotation(sensor, motor_angle))]


def frame_transforms(map_from_odom: Pose2D, odom_pose: Pose2D, sensor: SensorConfig,
                     motor_angle: float, stamp: float, base_height: float = 0.0) -> Any:
    """:func:`frame_chain` as one ``foxglove.FrameTransforms``."""
    fm = _fm()
    ts = timestamp(stamp)
    return fm.FrameTransforms(transforms=[
        _transform(fm, ts, parent, child, xyz, q)
        for parent, child, xyz, q in frame_chain(map_from_odom, odom_pose, sensor,
                                                 motor_angle, base_height)])


def pose_in_map(map_pose: Pose2D, stamp: float, base_height: float = 0.0) -> Any:
    """The robot's pose (``base_link``, ``base_height`` metres above the floor) in ``map`` as
    a ``foxglove.PoseInFrame``."""
    fm = _fm()
    return fm.PoseInFrame(timestamp=timestamp(stamp), frame_id="map", pose=fm.Pose(
        position=fm.Vector3(x=map_pose.x, y=map_pose.y, z=base_height),
        orientation=_quat(_yaw_q(map_pose.yaw))))


_IDENTITY: dict[str, Any] = {}


def _identity(fm: Any) -> Any:
    if "pose" not in _IDENTITY:
        _IDENTITY["pose"] = fm.Pose(position=fm.Vector3(x=0.0, y=0.0, z=0.0),
                                    orientation=fm.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0))
    return _IDENTITY["pose"]


def _cloud(fm: Any, stamp: float, frame: str, names: tuple[str, ...],
           columns: np.ndarray) -> Any:
    """A PointCloud of float32 ``columns`` (N, len(names)), one field a column."""
    f32 = fm.PackedElementFieldNumericType.Float32
    return fm.PointCloud(timestamp=timestamp(stamp), frame_id=frame, pose=_identity(fm),
                         point_stride=4 * len(names),
                         fields=[fm.PackedElementField(name=k, offset=4 * i, type=f32)
                                 for i, k in enumerate(names)],
                         data=np.ascontiguousarray(columns, dtype="<f4").tobytes())


def scan_cloud(scan: LaserScan, stamp: float | None = None) -> Any:
    """The scan's valid beams as a ``foxglove.PointCloud`` in ``laser`` (``x = ρ cos β``,
    ``y = ρ sin β``, ``z = 0``; fields ``x, y, z, range`` float32), stamped ``stamp`` (the
    publisher's: the scan's last beam, as its ``/tf``) or at its first beam."""
    fm = _fm()
    ok = scan.valid
    rho = scan.ranges[ok]
    beta = scan.angles[ok]
    cols = np.empty((rho.size, 4), dtype="<f4")
    cols[:, 0] = rho * np.cos(beta)
    cols[:, 1] = rho * np.sin(beta)
    cols[:, 2] = 0.0
    cols[:, 3] = rho
    return _cloud(fm, scan.stamp if stamp is None else stamp, "laser", ("x", "y", "z", "range"),
                  cols)


def cells_cloud(points: np.ndarray, elevation: np.ndarray, stamp: float) -> Any:
    """Bay window cells (points in ``base_link``) as a ``foxglove.PointCloud``, fields
    ``x, y, z, elevation`` float32 (metres; elevation towards the robot)."""
    fm = _fm()
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    cols = np.empty((len(pts), 4), dtype="<f4")
    cols[:, :3] = pts
    cols[:, 3] = elevation
    return _cloud(fm, stamp, "base_link", ("x", "y", "z", "elevation"), cols)


def panes_scene(bay: SlidingBayWindowMap, stamp: float) -> Any:
    """The three panes as ``foxglove.SceneUpdate`` entities in ``base_link`` (``frame_locked``,
    so they move with the robot): one thin translucent box per pane, centred on the pane,
    ``cols · r`` wide and ``rows · r`` high, with its name as a label."""
    fm = _fm()
    ts = timestamp(stamp)
    r = bay.resolution
    rows, _three, cols = bay.shape
    colours = {"right": (0.9, 0.3, 0.3), "front": (0.3, 0.8, 0.3), "left": (0.3, 0.4, 0.9)}
    entities = []
    for name in ("right", "front", "left"):
        pane = bay.pane(name)
        o = np.asarray(pane.origin, dtype=np.float64)
        n = np.asarray(pane.normal, dtype=np.float64)
        yaw = math.atan2(n[1], n[0])  # box x along the normal, y along the columns
        q = _quat(_yaw_q(yaw))
        cr, cg, cb = colours[name]
        box = fm.CubePrimitive(
            pose=fm.Pose(position=fm.Vector3(x=o[0], y=o[1], z=o[2]), orientation=q),
            size=fm.Vector3(x=0.01, y=cols * r, z=rows * r),
            color=fm.Color(r=cr, g=cg, b=cb, a=0.15))
        label = fm.TextPrimitive(
            pose=fm.Pose(position=fm.Vector3(x=o[0], y=o[1], z=o[2] + 0.5 * rows * r + 0.1),
                         orientation=q),
            billboard=True, font_size=14.0, scale_invariant=True,
            color=fm.Color(r=cr, g=cg, b=cb, a=1.0), text=f"{name} pane")
        entities.append(fm.SceneEntity(timestamp=ts, frame_id="base_link", id=f"pane-{name}",
                                       frame_locked=True, cubes=[box], texts=[label]))
    return fm.SceneUpdate(entities=entities)


#: The colours of :func:`paths_scene`, one a path in turn (r, g, b).
PATH_COLOURS = ((0.95, 0.6, 0.1), (0.2, 0.7, 0.95), (0.9, 0.3, 0.7), (0.4, 0.85, 0.3),
                (0.95, 0.9, 0.2), (0.6, 0.5, 0.95))


def paths_scene(paths: dict[str, np.ndarray], stamp: float = 0.0) -> Any:
    """Robots' paths in ``map`` as one ``foxglove.SceneUpdate``: for each named ``(N, 3)``
    array of poses ``x, y`` (metres), ``yaw`` (radians), an entity ``path-NAME`` holding the
    path as a line strip 5 cm above the floor, an arrow at its last pose pointing along
    the robot's heading, and the name as a label there."""
    fm = _fm()
    ts = timestamp(stamp)
    entities = []
    for k, (name, poses) in enumerate(paths.items()):
        p = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
        if not len(p):
            continue
        cr, cg, cb = PATH_COLOURS[k % len(PATH_COLOURS)]
        colour = fm.Color(r=cr, g=cg, b=cb, a=1.0)
        x, y, yaw = (float(v) for v in p[-1])
        end = fm.Pose(position=fm.Vector3(x=x, y=y, z=0.05), orientation=_quat(_yaw_q(yaw)))
        line = fm.LinePrimitive(type=fm.LinePrimitiveLineType.LineStrip,
                                pose=_identity(fm), thickness=3.0, scale_invariant=True,
                                points=[fm.Point3(x=float(a), y=float(b), z=0.05)
                                        for a, b in p[:, :2]], color=colour)
        arrow = fm.ArrowPrimitive(pose=end, shaft_length=0.3, shaft_diameter=0.05,
                                  head_length=0.15, head_diameter=0.15, color=colour)
        label = fm.TextPrimitive(
            pose=fm.Pose(position=fm.Vector3(x=x, y=y, z=0.4), orientation=_quat((0, 0, 0, 1))),
            billboard=True, font_size=14.0, scale_invariant=True, color=colour, text=name)
        entities.append(fm.SceneEntity(timestamp=ts, frame_id="map", id=f"path-{name}",
                                       lines=[line], arrows=[arrow], texts=[label]))
    return fm.SceneUpdate(entities=entities)


def read_layer(global_map: GlobalElevationMap, layer: str, box: CellBox) -> np.ndarray:
    """The values :func:`grid_array` sends for ``layer`` over ``box``: the occupancy as int8,
    ``floor`` or ``ceiling`` as little-endian float32 metres (NaN unknown)."""
    if layer not in GRID_LAYERS:
        raise ValueError(f"layer {layer!r}: expected one of {', '.join(GRID_LAYERS)}")
    if layer == "occupancy":
        return np.ascontiguousarray(global_map.occupancy(box), dtype=np.int8)
    return np.ascontiguousarray(global_map.layer(layer, box), dtype="<f4")


def grid_array(values: np.ndarray, layer: str, box: CellBox, stamp: float = 0.0) -> Any:
    """A ``(box.rows, box.cols)`` array of :func:`read_layer` as a ``foxglove.Grid`` in
    ``map`` (see :func:`grid_message`)."""
    fm = _fm()
    if values.shape != box.shape:
        raise ValueError(f"values have shape {values.shape}: the box is {box.shape}")
    ftype = (fm.PackedElementFieldNumericType.Int8 if values.dtype == np.int8
             else fm.PackedElementFieldNumericType.Float32)
    r = box.resolution
    item = values.dtype.itemsize
    return fm.Grid(timestamp=timestamp(stamp), frame_id="map",
                   pose=fm.Pose(position=fm.Vector3(x=box.x0 - 0.5 * r, y=box.y0 - 0.5 * r,
                                                    z=0.0),
                                orientation=fm.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)),
                   column_count=box.cols, cell_size=fm.Vector2(x=r, y=r),
                   row_stride=box.cols * item, cell_stride=item,
                   fields=[fm.PackedElementField(name=layer, offset=0, type=ftype)],
                   data=np.ascontiguousarray(values).tobytes())


def grid_message(global_map: GlobalElevationMap, layer: str, box: CellBox | None = None,
                 stamp: float = 0.0) -> Any:
    """One layer of the global map over ``box`` (default its extent) as a ``foxglove.Grid``
    in ``map``.

    ``layer``: ``floor`` or ``ceiling`` (one float32 field of that name, metres, NaN unknown)
    or ``occupancy`` (one int8 field ``occupancy``: −1 unknown, 0 free, 100 occupied). The
    grid's ``pose`` is the lower-left corner of the box's first cell, ``(x0 − r/2,
    y0 − r/2)``; ``column_count`` is the box's columns (along +x), rows go along +y from the
    lowest y, row-major (``row_stride = cols · cell_stride``), as
    :meth:`~baywindow.GlobalElevationMap.layer` returns them.
    """
    box = global_map.extent if box is None else box
    return grid_array(read_layer(global_map, layer, box), layer, box, stamp)
