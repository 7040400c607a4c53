"""Conversions between baywindow's data and ROS 2 messages, on ``rosbags``' message types.

``pip install "baywindow[ros]"``. Every function works on the message classes of a ``rosbags``
typestore (:func:`typestore`: ROS 2 Humble's types plus ``grid_map_msgs``), so the same code
serves a bag, an MCAP file and an ``rclpy`` node (``examples/ros2_node.py`` serialises the
messages with :func:`serialize` and hands the bytes to ``rclpy``'s serialized publishers).

* ``sensor_msgs/LaserScan`` ↔ :class:`~baywindow.LaserScan`: :func:`laser_scan_from_msg`,
  :func:`laser_scan_to_msg`.
* the global map's occupancy → ``nav_msgs/OccupancyGrid``: :func:`occupancy_grid_msg`
  (row-major, row 0 at the lowest y, ``info.origin`` the lower-left corner of the first cell,
  as :func:`baywindow.io.export_map_server` writes it).
* the floor and ceiling layers → ``grid_map_msgs/GridMap`` (ROS 2 definition):
  :func:`grid_map_msg`, in grid_map's conventions (see there), and back with
  :func:`grid_map_layers`.
* points with per-point values (a scan, the bay window's cells) → ``sensor_msgs/PointCloud2``:
  :func:`point_cloud2_msg`, :func:`bay_window_cells`.
* frames → ``tf2_msgs/TFMessage``: :func:`tf_message`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from .scan import LaserScan

if TYPE_CHECKING:
    from .grids import GlobalElevationMap, SlidingBayWindowMap
    from .grids.tiles import CellBox

__all__ = ["DERIVED", "GRID_MAP_MSGS", "READING", "bay_window_cells", "grid_map_layers",
           "grid_map_msg", "laser_scan_from_msg", "laser_scan_to_msg", "msgdef",
           "occupancy_grid_msg", "point_cloud2_msg", "serialize", "split_stamp", "tf_message",
           "typestore"]

#: ``grid_map_msgs`` of grid_map's ``ros2`` branch (ANYbotics/grid_map): the ROS 2 definitions,
#: with the header in ``GridMap`` (the ROS 1 ones keep it in ``GridMapInfo``).
GRID_MAP_MSGS = {
    "grid_map_msgs/msg/GridMapInfo": (
        "float64 resolution\n"
        "float64 length_x\n"
        "float64 length_y\n"
        "geometry_msgs/Pose pose\n"),
    "grid_map_msgs/msg/GridMap": (
        "std_msgs/Header header\n"
        "grid_map_msgs/GridMapInfo info\n"
        "string[] layers\n"
        "string[] basic_layers\n"
        "std_msgs/Float32MultiArray[] data\n"
        "uint16 outer_start_index\n"
        "uint16 inner_start_index\n"),
}

#: ``kind`` field values of :func:`bay_window_cells`: a cell that holds a reading, and one the
#: motion compensation filled in (interpolated, never read).
READING = 1
DERIVED = 2

_STORE: Any = None


def typestore() -> Any:
    """The ``rosbags`` typestore of ROS 2 Humble with ``grid_map_msgs/msg/GridMap`` and
    ``GridMapInfo`` registered (:data:`GRID_MAP_MSGS`); one per process.

    Raises
    ------
    ImportError
        Without ``rosbags`` (``pip install "baywindow[ros]"``).
    """
    global _STORE
    if _STORE is None:
        try:
            from rosbags.typesys import Stores, get_types_from_msg, get_typestore
        except ImportError as exc:
            raise ImportError('ROS messages need rosbags: pip install "baywindow[ros]"'
                              ) from exc
        store = get_typestore(Stores.ROS2_HUMBLE)
        types: dict[str, Any] = {}
        for name, text in GRID_MAP_MSGS.items():
            types.update(get_types_from_msg(text, name))
        store.register(types)
        _STORE = store
    return _STORE


def serialize(msg: Any, typename: str | None = None) -> bytes:
    """A message as ROS 2 CDR bytes (what a bag, an MCAP ``cdr`` channel or ``rclpy`` holds).
    ``typename`` defaults to the message's own (``msg.__msgtype__``)."""
    store = typestore()
    return bytes(store.serialize_cdr(msg, typename or msg.__msgtype__))


def msgdef(typename: str) -> str:
    """The ``ros2msg`` schema text of ``typename`` (its definition, then every type it uses
    after a ``MSG:`` separator line), as an MCAP channel of ROS 2 messages carries it."""
    text, _digest = typestore().generate_msgdef(typename, ros_version=2)
    return str(text)


def split_stamp(t: float) -> tuple[int, int]:
    """A time in seconds as ROS's ``(sec, nanosec)``, ``0 <= nanosec < 10⁹``; ValueError
    unless it is finite."""
    if not math.isfinite(t):
        raise ValueError(f"stamp {t!r}: expected finite seconds")
    sec = math.floor(t)
    nsec = round((t - sec) * 1e9)
    if nsec >= 1_000_000_000:
        sec, nsec = sec + 1, nsec - 1_000_000_000
    return int(sec), int(nsec)


def _header(stamp: float, frame_id: str) -> Any:
    T = typestore().types
    sec, nsec = split_stamp(stamp)
    return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=sec,
                                                                          nanosec=nsec),
                                    frame_id=frame_id)


def _pose(x: float, y: float, z: float = 0.0, yaw: float = 0.0) -> Any:
    T = typestore().types
    return T["geometry_msgs/msg/Pose"](
        position=T["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=float(z)),
        orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(0.5 * yaw),
                                                      w=math.cos(0.5 * yaw)))


def tf_message(transforms: Sequence[tuple[str, str, Sequence[float], Sequence[float]]],
               stamp: float) -> Any:
    """A ``tf2_msgs/msg/TFMessage`` of ``transforms``, each ``(parent, child, (x, y, z),
    (qx, qy, qz, qw))`` (metres; a unit quaternion), all stamped ``stamp`` (seconds): what
    ROS 2 publishes on ``/tf``, for RViz 2 and ``ros2 bag play``."""
    T = typestore().types
    out = []
    for parent, child, xyz, q in transforms:
        out.append(T["geometry_msgs/msg/TransformStamped"](
            header=_header(stamp, parent), child_frame_id=child,
            transform=T["geometry_msgs/msg/Transform"](
                translation=T["geometry_msgs/msg/Vector3"](
                    x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2])),
                rotation=T["geometry_msgs/msg/Quaternion"](
                    x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])))))
    return T["tf2_msgs/msg/TFMessage"](transforms=out)


def _stamp_of(msg: Any) -> float:
    st = msg.header.stamp
    return int(st.sec) + int(st.nanosec) * 1e-9


# ---------------------------------------------------------------------------- LaserScan
def laser_scan_from_msg(msg: Any) -> LaserScan:
    """A ``sensor_msgs/LaserScan`` message as a :class:`~baywindow.LaserScan` (ranges as
    float64 metres, the stamp in seconds; the intensities kept when there is one per beam).

    Raises
    ------
    ValueError
        If the message's fields make no valid scan (as :class:`~baywindow.LaserScan` checks).
    """
    ranges = np.asarray(msg.ranges, dtype=np.float64)
    inten = np.asarray(msg.intensities, dtype=np.float64)
    return LaserScan(ranges=ranges, angle_min=float(msg.angle_min),
                     angle_increment=float(msg.angle_increment),
                     time_increment=float(msg.time_increment), range_min=float(msg.range_min),
                     range_max=float(msg.range_max), stamp=_stamp_of(msg),
                     scan_time=float(msg.scan_time),
                     intensities=inten if inten.shape == ranges.shape and inten.size else None)


def laser_scan_to_msg(scan: LaserScan, frame_id: str = "laser") -> Any:
    """A :class:`~baywindow.LaserScan` as a ``sensor_msgs/LaserScan`` message in ``frame_id``
    (float32 fields, the stamp to the nanosecond; ``angle_max`` is the last beam's angle)."""
    T = typestore().types
    n = len(scan)
    inten = (np.zeros(0, np.float32) if scan.intensities is None
             else np.asarray(scan.intensities, dtype=np.float32))
    return T["sensor_msgs/msg/LaserScan"](
        header=_header(scan.stamp, frame_id), angle_min=float(scan.angle_min),
        angle_max=float(scan.angle_min + max(n - 1, 0) * scan.angle_increment),
        angle_increment=float(scan.angle_increment), time_increment=float(scan.time_increment),
        scan_time=float(scan.scan_time), range_min=float(scan.range_min),
        range_max=float(scan.range_max), ranges=np.asarray(scan.ranges, dtype=np.float32),
        intensities=inten)


# ---------------------------------------------------------------------------- OccupancyGrid
def occupancy_grid_msg(global_map: GlobalElevationMap, box: CellBox | None = None, *,
                       stamp: float = 0.0, frame_id: str = "map") -> Any:
    """The global map's occupancy over ``box`` (default its
    :attr:`~baywindow.GlobalElevationMap.extent`) as a ``nav_msgs/OccupancyGrid`` in
    ``frame_id``.

    ``data`` is :meth:`~baywindow.GlobalElevationMap.occupancy` row-major (−1 unknown, 0 free,
    100 occupied), row 0 at the box's lowest y; ``info.width`` is the box's columns (along
    +x), ``info.height`` its rows (along +y), ``info.origin`` the lower-left corner of its
    first cell, ``(x0 − r/2, y0 − r/2)``, unrotated.
    """
    T = typestore().types
    box = global_map.extent if box is None else box
    occ = global_map.occupancy(box)
    r = box.resolution
    header = _header(stamp, frame_id)
    info = T["nav_msgs/msg/MapMetaData"](
        map_load_time=header.stamp, resolution=float(r), width=box.cols, height=box.rows,
        origin=_pose(box.x0 - 0.5 * r, box.y0 - 0.5 * r))
    return T["nav_msgs/msg/OccupancyGrid"](header=header, info=info,
                                           data=np.ascontiguousarray(occ, dtype=np.int8).ravel())


# ---------------------------------------------------------------------------- GridMap
def grid_map_msg(global_map: GlobalElevationMap, box: CellBox | None = None, *,
                 layers: Sequence[str] = ("floor", "ceiling"), stamp: float = 0.0,
                 frame_id: str = "map") -> Any:
    """Layers of the global map over ``box`` (default its extent) as a
    ``grid_map_msgs/msg/GridMap`` (ROS 2) in ``frame_id``, in grid_map's conventions:

    * ``info.pose`` is the centre of the box, unrotated; ``info.length_x`` = columns · r,
      ``info.length_y`` = rows · r.
    * grid_map's index ``(i, j)`` starts at the cell of **largest** x and y: ``i`` grows
      along −x (``size_x`` = the box's columns), ``j`` along −y (``size_y`` = its rows); cell
      ``(i, j)`` is centred at ``pose + (length_x/2 − r/2 − i·r, length_y/2 − r/2 − j·r)``.
    * each layer is one ``std_msgs/Float32MultiArray``, the ``size_x × size_y`` matrix stored
      **column-major** (Eigen's default): element ``i + j·size_x`` is cell ``(i, j)``;
      ``layout.dim[0]`` is ``column_index`` (size ``size_y``, stride ``size_x·size_y``),
      ``dim[1]`` is ``row_index`` (size and stride ``size_x``).
    * the circular buffer starts at ``(0, 0)`` (``outer_start_index``, ``inner_start_index``);
      the layers go in the order given, float32 metres, NaN where unknown; no basic layers.

    Parameters
    ----------
    global_map : GlobalElevationMap
    box : CellBox, optional
    layers : sequence of str
        Float layer names of :meth:`~baywindow.GlobalElevationMap.layer`: ``floor`` (height
        above the floor, metres), ``ceiling`` (``ceiling_height − height``, metres).
    stamp : float
        Seconds.
    frame_id : str
    """
    T = typestore().types
    box = global_map.extent if box is None else box
    r = box.resolution
    size_x, size_y = box.cols, box.rows
    data = []
    for name in layers:
        if name not in ("floor", "ceiling"):
            raise ValueError(f"layer {name!r}: a GridMap carries the float layers floor, "
                             "ceiling")
        a = global_map.layer(name, box).astype(np.float32)  # rows along +y, cols along +x
        # grid_map's matrix M[i, j] = a[rows−1−j, cols−1−i]; column-major M is a reversed
        # row-major a
        flat = np.ascontiguousarray(a[::-1, ::-1]).ravel()
        dims = [T["std_msgs/msg/MultiArrayDimension"](label="column_index", size=size_y,
                                                      stride=size_x * size_y),
                T["std_msgs/msg/MultiArrayDimension"](label="row_index", size=size_x,
                                                      stride=size_x)]
        data.append(T["std_msgs/msg/Float32MultiArray"](
            layout=T["std_msgs/msg/MultiArrayLayout"](dim=dims, data_offset=0), data=flat))
    cx = box.x0 + 0.5 * (size_x - 1) * r
    cy = box.y0 + 0.5 * (size_y - 1) * r
    info = T["grid_map_msgs/msg/GridMapInfo"](resolution=float(r), length_x=size_x * r,
                                              length_y=size_y * r, pose=_pose(cx, cy))
    return T["grid_map_msgs/msg/GridMap"](header=_header(stamp, frame_id), info=info,
                                          layers=list(layers), basic_layers=[], data=data,
                                          outer_start_index=0, inner_start_index=0)


def grid_map_layers(msg: Any) -> dict[str, np.ndarray]:
    """The layers of a ``grid_map_msgs/msg/GridMap`` as baywindow arrays: ``(rows, cols)``
    float32, row along +y from the lowest y, column along +x (the inverse of
    :func:`grid_map_msg`; any circular-buffer start index is unwound).

    Raises
    ------
    ValueError
        On a layout that is not grid_map's column-major one, or data of the wrong size.
    """
    out = {}
    for name, arr in zip(msg.layers, msg.data, strict=True):
        dims = arr.layout.dim
        if len(dims) != 2 or dims[0].label != "column_index" or dims[1].label != "row_index":
            raise ValueError(f"layer {name!r}: layout {[d.label for d in dims]}: expected "
                             "['column_index', 'row_index'] (column-major)")
        size_y, size_x = int(dims[0].size), int(dims[1].size)
        flat = np.asarray(arr.data, dtype=np.float32)[int(arr.layout.data_offset):]
        if flat.size != size_x * size_y:
            raise ValueError(f"layer {name!r}: {flat.size} values for {size_x} × {size_y}")
        m = flat.reshape(size_y, size_x).T  # M[i, j], buffer order
        m = np.roll(m, (-int(msg.outer_start_index), -int(msg.inner_start_index)), axis=(0, 1))
        out[str(name)] = np.ascontiguousarray(m.T[::-1, ::-1])
    return out


# ---------------------------------------------------------------------------- PointCloud2
def point_cloud2_msg(points: np.ndarray, fields: dict[str, np.ndarray] | None = None, *,
                     stamp: float = 0.0, frame_id: str = "map") -> Any:
    """Points ``(N, 3)`` (metres, in ``frame_id``) and optional per-point value fields as an
    unordered ``sensor_msgs/PointCloud2`` (``height`` 1, little-endian float32 ``x, y, z`` then
    each field in order, ``point_step`` 4 bytes a field)."""
    T = typestore().types
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points have shape {pts.shape}: expected (N, 3)")
    extra = dict(fields or {})
    names = ["x", "y", "z", *extra]
    for k, v in extra.items():
        if np.shape(v) != (len(pts),):
            raise ValueError(f"field {k!r} has shape {np.shape(v)}: expected ({len(pts)},)")
    rec = np.empty(len(pts), dtype=[(n, "<f4") for n in names])
    rec["x"], rec["y"], rec["z"] = pts[:, 0], pts[:, 1], pts[:, 2]
    for k, v in extra.items():
        rec[k] = v
    PF = T["sensor_msgs/msg/PointField"]
    pf = [PF(name=n, offset=4 * k, datatype=PF.FLOAT32, count=1) for k, n in enumerate(names)]
    return T["sensor_msgs/msg/PointCloud2"](
        header=_header(stamp, frame_id), height=1, width=len(pts), fields=pf,
        is_bigendian=False, point_step=4 * len(names), row_step=4 * len(names) * len(pts),
        data=np.frombuffer(rec.tobytes(), dtype=np.uint8), is_dense=True)


def bay_window_cells(bay: SlidingBayWindowMap) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The bay window's filled cells as points in ``base_link``: ``(points (N, 3) metres,
    elevation (N,) metres towards the robot, kind (N,) uint8)``, ``kind`` :data:`READING` for a
    cell that holds a reading, :data:`DERIVED` for one the motion compensation filled in."""
    pts = np.asarray(bay.to_points(include_derived=True), dtype=np.float64)
    filled = bay.filled_mask().ravel()  # C order: the order to_points walks (row, pane, col)
    read = bay.read_mask().ravel()[filled]
    elevation = bay.layer("elevation").ravel()[filled].astype(np.float64)
    kind = np.where(read, READING, DERIVED).astype(np.uint8)
    if len(pts) != len(kind):  # pragma: no cover - the two walks are the same by contract
        raise RuntimeError("bay window cells and their points disagree")
    return pts, elevation, kind
