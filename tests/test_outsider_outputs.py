"""An outsider's black-box check of what baywindow writes for Foxglove, RViz 2 and ROS 2 tools.

baywindow only *produces* the files here: a simulated scene whose truth is known (a wall with
its face at x = 4.0 m, a 0.4 m box at x 2.0–2.4, y 1.0–1.4, 0.8 m high; the office robot's
configuration, 10 cm cells, base_link 10 cm above the floor, the laser 35 cm above base_link),
mapped by ``Mapper`` into ``McapRecorder``, ``baywindow record --mcap`` and ``baywindow export
--mcap``. Everything is read back with independent code only: ``mcap``'s reader, ``rosbags``'
CDR decoder (the ROS 2 Humble typestore, grid_map_msgs registered from the upstream ROS 2
definitions written out below, not from the file), and ``protobuf`` with the descriptors the
file carries. Transforms are composed by hand from the quaternions.

The conventions checked are the tools': REP-103/105 frames, nav_msgs/OccupancyGrid (row-major
from ``info.origin``, x along a row, values −1/0/100), sensor_msgs/PointCloud2 (fields,
point_step, row_step, is_dense), grid_map_msgs/GridMap (index (0, 0) at the largest x and y,
column-major layers labelled ``column_index``, ``row_index``), foxglove.Grid (row-major,
rows along +y of ``pose``, ``row_stride``/``cell_stride``) and the /tf (since session 15 a ROS 2
tf2_msgs/TFMessage in a file).
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from collections import defaultdict
from pathlib import Path as FsPath

import numpy as np
import pytest

mcap_reader = pytest.importorskip("mcap.reader")
pytest.importorskip("foxglove")
rosbags_typesys = pytest.importorskip("rosbags.typesys")
descriptor_pb2 = pytest.importorskip("google.protobuf.descriptor_pb2")
from google.protobuf import descriptor_pool, message_factory  # noqa: E402

ROOT = FsPath(__file__).resolve().parents[1]
OFFICE = ROOT / "examples" / "config" / "office_robot.yaml"

# ------------------------------------------------------------------ the truth
WALL = (4.0, -3.0, 0.0, 4.2, 3.0, 2.0)    # x0 y0 z0 x1 y1 z1, scene metres (z from the floor)
BOX = (2.0, 1.0, 0.0, 2.4, 1.4, 0.8)
BASE_HEIGHT = 0.10                         # office_robot.yaml: base_link above the floor
MOUNT_Z = 0.35                             # office_robot.yaml: laser above base_link
RES = 0.1

# grid_map_msgs (ROS 2, grid_map 2.x), written from the upstream package's msg files
GRID_MAP_INFO = "float64 resolution\nfloat64 length_x\nfloat64 length_y\ngeometry_msgs/Pose pose\n"
GRID_MAP = ("std_msgs/Header header\ngrid_map_msgs/GridMapInfo info\nstring[] layers\n"
            "string[] basic_layers\nstd_msgs/Float32MultiArray[] data\n"
            "uint16 outer_start_index\nuint16 inner_start_index\n")

DOC_TOPICS = {  # docs/live-view.md, "Channels" and "MCAP files"
    "/scan": ("foxglove.PointCloud", "protobuf"),
    "/bay_window/readings": ("foxglove.PointCloud", "protobuf"),
    "/bay_window/derived": ("foxglove.PointCloud", "protobuf"),
    "/bay_window/panes": ("foxglove.SceneUpdate", "protobuf"),
    "/map/floor": ("foxglove.Grid", "protobuf"),
    "/map/ceiling": ("foxglove.Grid", "protobuf"),
    "/map/occupancy": ("foxglove.Grid", "protobuf"),
    "/tf": ("tf2_msgs/msg/TFMessage", "ros2msg"),  # a file's /tf is ROS 2's (session 15)
    "/pose": ("foxglove.PoseInFrame", "protobuf"),
    "/map": ("nav_msgs/msg/OccupancyGrid", "ros2msg"),
    "/grid_map": ("grid_map_msgs/msg/GridMap", "ros2msg"),
    "/scan/points": ("sensor_msgs/msg/PointCloud2", "ros2msg"),
    "/bay_window/points": ("sensor_msgs/msg/PointCloud2", "ros2msg"),
}


def _typestore():
    Stores, get_typestore, get_types_from_msg = (rosbags_typesys.Stores,
                                                 rosbags_typesys.get_typestore,
                                                 rosbags_typesys.get_types_from_msg)
    ts = get_typestore(Stores.ROS2_HUMBLE)
    types = {}
    types.update(get_types_from_msg(GRID_MAP_INFO, "grid_map_msgs/msg/GridMapInfo"))
    types.update(get_types_from_msg(GRID_MAP, "grid_map_msgs/msg/GridMap"))
    ts.register(types)
    return ts


TS = _typestore()


class Mcap:
    """Every message of an MCAP file, decoded without baywindow: ``msgs[topic]`` is a list of
    ``(log_time, publish_time, sequence, decoded)``."""

    def __init__(self, path):
        self.path = path
        self.pool = descriptor_pool.DescriptorPool()
        self.classes = {}
        self.msgs = defaultdict(list)
        with open(path, "rb") as fh:
            reader = mcap_reader.make_reader(fh)
            self.header = reader.get_header()
            self.summary = reader.get_summary()
            for schema, channel, m in reader.iter_messages(log_time_order=False):
                self.msgs[channel.topic].append(
                    (m.log_time, m.publish_time, m.sequence, self._decode(schema, channel, m)))

    def _decode(self, schema, channel, m):
        if channel.message_encoding == "cdr":
            assert schema.encoding == "ros2msg"
            return TS.deserialize_cdr(m.data, schema.name)
        assert channel.message_encoding == "protobuf" and schema.encoding == "protobuf"
        if schema.name not in self.classes:
            for fd in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
                try:
                    self.pool.Add(fd)
                except TypeError:  # already added by another schema (same file)
                    pass
            self.classes[schema.name] = message_factory.GetMessageClass(
                self.pool.FindMessageTypeByName(schema.name))
        return self.classes[schema.name].FromString(m.data)

    def last(self, topic):
        return self.msgs[topic][-1][3]


def ros_ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def quat_matrix(x, y, z, w):
    n = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def tf_table(f: Mcap):
    """``{stamp_ns: {child: (parent, stamp_ns, R, t)}}`` from the file's /tf."""
    table = {}
    for log_time, _, _, msg in f.msgs["/tf"]:
        links = {}
        for tr in msg.transforms:
            if hasattr(tr, "header"):  # tf2_msgs/TransformStamped
                parent, st = tr.header.frame_id, ros_ns(tr.header.stamp)
                t, q = tr.transform.translation, tr.transform.rotation
            else:  # foxglove.FrameTransform
                parent, st = tr.parent_frame_id, tr.timestamp.ToNanoseconds()
                t, q = tr.translation, tr.rotation
            links[tr.child_frame_id] = (parent, st, quat_matrix(q.x, q.y, q.z, q.w),
                                        np.array([t.x, t.y, t.z]))
        table[log_time] = links
    return table


def every_frame_reaches_map(f: Mcap, tfs) -> None:
    """Every frame a message of ``f`` is in reaches ``map`` through ``tfs`` at its stamp."""
    for _topic, ms in f.msgs.items():
        for log_time, _, _, msg in ms:
            frame = (msg.header.frame_id if hasattr(msg, "header") else
                     getattr(msg, "frame_id", None))
            if frame:
                to_frame(tfs, log_time, frame, np.zeros((1, 3)))


def to_frame(tfs, stamp, frame, points, target="map"):
    """``points`` (N, 3) in ``frame`` → ``target`` through the /tf message logged at
    ``stamp``, every transform on the way stamped ``stamp``."""
    links = tfs[stamp]
    seen = set()
    while frame != target:
        assert frame in links, f"no transform to {frame!r} at {stamp} (have {sorted(links)})"
        assert frame not in seen, "a cycle in /tf"
        seen.add(frame)
        parent, st, R, t = links[frame]
        assert st == stamp, f"{frame}: transform stamped {st}, message at {stamp}"
        points = points @ R.T + t
        frame = parent
    return points


def cloud2_xyz(pc) -> np.ndarray:
    """sensor_msgs/PointCloud2 → structured array, from its own fields (no assumption)."""
    types = {7: "<f4", 8: "<f8", 1: "i1", 2: "u1", 3: "<i2", 4: "<u2", 5: "<i4", 6: "<u4"}
    assert not pc.is_bigendian
    dt = np.dtype({"names": [f.name for f in pc.fields],
                   "formats": [types[f.datatype] for f in pc.fields],
                   "offsets": [f.offset for f in pc.fields], "itemsize": pc.point_step})
    return np.frombuffer(bytes(pc.data), dtype=dt, count=pc.width * pc.height)


def distance_to_truth_map(p: np.ndarray) -> np.ndarray:
    """Distance of map-frame points (the floor at z = 0: base_link stands BASE_HEIGHT above
    it on /tf) to the scene's surfaces: the floor, the wall and the box."""
    q = p.copy()
    d = np.abs(q[:, 2])                        # the floor plane
    for x0, y0, z0, x1, y1, z1 in (WALL, BOX):
        lo, hi = np.array([x0, y0, z0]), np.array([x1, y1, z1])
        outside = np.maximum(np.maximum(lo - q, q - hi), 0.0)
        inside = np.minimum(q - lo, hi - q).min(axis=1)
        dbox = np.where((outside == 0).all(axis=1), -inside, np.linalg.norm(outside, axis=1))
        d = np.minimum(d, np.abs(dbox))
    return d


def in_solid(x, y):
    """Cell centres inside the wall or the box (footprints)."""
    out = np.zeros(np.shape(x), dtype=bool)
    for x0, y0, _, x1, y1, _ in (WALL, BOX):
        out |= (x > x0) & (x < x1) & (y > y0) & (y < y1)
    return out


def near_solid(x, y, margin):
    out = np.zeros(np.shape(x), dtype=bool)
    for x0, y0, _, x1, y1, _ in (WALL, BOX):
        out |= ((x > x0 - margin) & (x < x1 + margin) & (y > y0 - margin) & (y < y1 + margin))
    return out


# ------------------------------------------------------------------ the runs
def _simulate(path_mcap, path_spec, save=None):
    from baywindow import Config, Mapper
    from baywindow.sim import Path, Scene, Simulation
    from baywindow.viz.publisher import McapRecorder

    config = Config.from_yaml(OFFICE)
    scene = Scene(np.array([WALL, BOX]), name="outsider: wall and box")
    path = Path(**path_spec)
    sim = Simulation(scene, config, path)
    mapper = Mapper(config)
    with McapRecorder(path_mcap) as rec:
        for frame in sim.frames():
            mapper.process(frame.scan, frame.motor_angles, frame.odom_first, frame.odom_last)
            rec.publish(mapper, frame.scan, frame.motor_angles)
        rec.publish_maps(mapper)
    if save is not None:
        from baywindow.io import save_map
        save_map(mapper.global_map, save / "global_map.npz")
        save_map(mapper.local, save / "local_map.npz")
    return path


@pytest.fixture(scope="module")
def still(tmp_path_factory):
    """The robot standing at the origin facing +x for 7 s (a whole sweep and more)."""
    d = tmp_path_factory.mktemp("still")
    _simulate(d / "still.mcap", {"wait": 7.0}, save=d)
    return Mcap(d / "still.mcap"), d


@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    """1 s still, 1 m forward at 0.25 m/s, a quarter turn left: the TF and pose move."""
    d = tmp_path_factory.mktemp("drive")
    path = _simulate(d / "drive.mcap", {"wait": 1.0, "speed": 0.25, "turn_rate": 0.5,
                                        "segments": [("forward", 1.0), ("turn", math.pi / 2)]})
    return Mcap(d / "drive.mcap"), path


# ------------------------------------------------------------------ the file itself
@pytest.mark.parametrize("which", ["still", "drive"])
def test_channels_schemas_and_counts(which, request):
    f = request.getfixturevalue(which)
    f = f[0]
    s = f.summary
    found = {ch.topic: (s.schemas[ch.schema_id].name, s.schemas[ch.schema_id].encoding,
                        ch.message_encoding) for ch in s.channels.values()}
    for topic, (schema, enc) in DOC_TOPICS.items():
        assert topic in found, topic
        assert found[topic][:2] == (schema, enc), topic
        assert found[topic][2] == ("cdr" if enc == "ros2msg" else "protobuf"), topic
    # the summary's counts are the messages there are
    counts = {s.channels[c].topic: n for c, n in s.statistics.channel_message_counts.items()}
    assert counts == {t: len(v) for t, v in f.msgs.items()}
    assert s.statistics.message_count == sum(counts.values())
    # one scan a message on the scan-rate channels (10 Hz: 7 s + the last → 70-80)
    assert counts["/scan"] == counts["/tf"] == counts["/pose"] == counts["/scan/points"]
    # docs: the bay window twice a second, the grids once a second of scan time, + the last
    duration = (f.msgs["/scan"][-1][0] - f.msgs["/scan"][0][0]) / 1e9
    assert counts["/bay_window/points"] <= 2 * duration + 3
    assert counts["/map"] <= duration + 3
    assert counts["/map"] == counts["/grid_map"] == counts["/map/occupancy"]


@pytest.mark.parametrize("which", ["still", "drive"])
def test_times_monotonic_and_equal_to_stamps(which, request):
    f = request.getfixturevalue(which)[0]
    for topic, ms in f.msgs.items():
        log = np.array([m[0] for m in ms], dtype=np.int64)
        assert np.all(np.diff(log) >= 0), topic
        assert all(m[0] == m[1] for m in ms), f"{topic}: publish_time != log_time"
        seq = [m[2] for m in ms]
        assert seq == sorted(seq), topic
        for log_time, _, _, msg in ms:
            if hasattr(msg, "header"):
                assert ros_ns(msg.header.stamp) == log_time, topic
            elif topic == "/tf":
                assert {ros_ns(t.header.stamp) for t in msg.transforms} == {log_time}
            elif topic == "/bay_window/panes":
                assert {e.timestamp.ToNanoseconds() for e in msg.entities} == {log_time}
            else:
                assert msg.timestamp.ToNanoseconds() == log_time, topic
    scans = np.array([m[0] for m in f.msgs["/scan"]]) / 1e9
    # the URG-04LX at 10 scans a second, from t = 0 of the simulation
    assert np.allclose(np.diff(scans), 0.1, atol=1e-6)


# ------------------------------------------------------------------ OccupancyGrid
def _og_cells(og):
    info = og.info
    grid = np.asarray(og.data, dtype=np.int8).reshape(info.height, info.width)
    ox, oy = info.origin.position.x, info.origin.position.y
    res = info.resolution
    xs = ox + (np.arange(info.width) + 0.5) * res     # x along a row (the column index)
    ys = oy + (np.arange(info.height) + 0.5) * res    # y along the rows
    X, Y = np.meshgrid(xs, ys)
    return grid, X, Y


def test_occupancy_grid_conventions(still):
    f = still[0]
    for _, _, _, og in f.msgs["/map"]:
        info = og.info
        assert og.header.frame_id == "map"
        assert len(og.data) == info.width * info.height > 0
        assert set(np.unique(og.data)) <= {-1, 0, 100}
        assert info.resolution == pytest.approx(RES, rel=1e-6)
        q = info.origin.orientation
        assert (q.x, q.y, q.z, q.w) == (0.0, 0.0, 0.0, 1.0)
        assert info.origin.position.z == 0.0
        # cell corners on the map's cell lattice (10 cm cells with the box's faces at centres)
        for c in (info.origin.position.x, info.origin.position.y):
            assert (c / RES - 0.5) == pytest.approx(round(c / RES - 0.5), abs=1e-6)


def test_occupancy_grid_against_truth(still):
    og = still[0].last("/map")
    grid, X, Y = _og_cells(og)
    occ = grid == 100
    # every occupied cell is on or beside the wall or the box (no cell a metre off, no
    # transposed or mirrored grid: the box is not symmetric about any axis of the map)
    assert occ.sum() > 20
    stray = occ & ~near_solid(X, Y, 0.12)
    assert not stray.any(), list(zip(X[stray], Y[stray], strict=True))
    # no free cell inside an object
    assert not (in_solid(X, Y) & (grid == 0)).any()
    # the wall's face cell (x 3.95–4.05) occupied on many scan planes, the box's front corner
    face = np.isclose(X, 4.0) & (np.abs(Y) < 2.5)
    assert (grid[face] == 100).sum() >= 15
    box_front = np.isclose(X, 2.0) & (Y > 1.0) & (Y < 1.4)
    box_side = np.isclose(Y, 1.0) & (X > 2.0) & (X < 2.4)
    assert (grid[box_front] == 100).sum() >= 2 and (grid[box_side] == 100).sum() >= 2
    # the floor between the robot and the wall is free, straight ahead
    ahead = (X > 0.5) & (X < 3.8) & (np.abs(Y) < 0.5)
    assert (grid[ahead] == 0).mean() > 0.95
    # behind the wall nothing is known beyond its thickness (x ≥ 4.25)
    assert grid.shape[1] * og.info.resolution + og.info.origin.position.x < 4.3


def test_foxglove_occupancy_grid_is_the_ros_one(still):
    f = still[0]
    og, g = f.last("/map"), f.last("/map/occupancy")
    assert g.frame_id == "map"
    assert [(fl.name, fl.offset) for fl in g.fields] == [("occupancy", 0)]
    assert g.fields[0].type == 1 or g.fields[0].type == g.fields[0].DESCRIPTOR.fields_by_name[
        "type"].enum_type.values_by_name["INT8"].number
    assert g.cell_stride == 1 and g.row_stride == g.column_count * g.cell_stride
    rows = len(g.data) // g.row_stride
    assert rows * g.row_stride == len(g.data)
    assert (g.column_count, rows) == (og.info.width, og.info.height)
    assert (g.pose.position.x, g.pose.position.y) == pytest.approx(
        (og.info.origin.position.x, og.info.origin.position.y))
    assert (g.cell_size.x, g.cell_size.y) == pytest.approx((og.info.resolution,) * 2)
    fox = np.frombuffer(g.data, dtype=np.int8).reshape(rows, g.column_count)
    assert np.array_equal(fox, np.asarray(og.data, dtype=np.int8).reshape(rows, -1))


# ------------------------------------------------------------------ GridMap
def _grid_map_cells(gm):
    """{layer: M} with M[i, j] grid_map's cell (i, j), and the cells' centres X[i, j], Y[i, j]
    by grid_map's convention: index (0, 0) at the largest x and y, i along −x, j along −y."""
    res = gm.info.resolution
    sx = int(round(gm.info.length_x / res))
    sy = int(round(gm.info.length_y / res))
    layers = {}
    for name, arr in zip(gm.layers, gm.data, strict=False):
        dims = arr.layout.dim
        assert [d.label for d in dims] == ["column_index", "row_index"]
        assert (dims[0].size, dims[0].stride) == (sy, sx * sy)
        assert (dims[1].size, dims[1].stride) == (sx, sx)
        assert arr.layout.data_offset == 0
        assert len(arr.data) == sx * sy
        layers[name] = np.asarray(arr.data, dtype=np.float32).reshape(sy, sx).T  # col-major
    i, j = np.meshgrid(np.arange(sx), np.arange(sy), indexing="ij")
    X = gm.info.pose.position.x + gm.info.length_x / 2 - (i + 0.5) * res
    Y = gm.info.pose.position.y + gm.info.length_y / 2 - (j + 0.5) * res
    return layers, X, Y


def test_grid_map_conventions_and_truth(still):
    f = still[0]
    gm = f.last("/grid_map")
    assert gm.header.frame_id == "map"
    assert list(gm.layers) == ["floor", "ceiling"] and list(gm.basic_layers) == []
    assert gm.outer_start_index == 0 and gm.inner_start_index == 0
    q = gm.info.pose.orientation
    assert (q.x, q.y, q.z, q.w) == (0.0, 0.0, 0.0, 1.0)
    assert gm.info.resolution == pytest.approx(RES)
    layers, X, Y = _grid_map_cells(gm)
    floor = layers["floor"]
    # the same cells as the OccupancyGrid: same extent
    og = f.last("/map")
    assert gm.info.length_x == pytest.approx(og.info.width * og.info.resolution, rel=1e-6)
    assert gm.info.length_y == pytest.approx(og.info.height * og.info.resolution, rel=1e-6)
    assert X.min() - RES / 2 == pytest.approx(og.info.origin.position.x, abs=1e-6)
    assert Y.min() - RES / 2 == pytest.approx(og.info.origin.position.y, abs=1e-6)
    # truth: the box's top is 0.8 m above the floor, the floor ahead is flat at 0
    box = ((X > BOX[0] - 0.01) & (X < BOX[3] + 0.01) & (Y > BOX[1] - 0.01)
           & (Y < BOX[4] + 0.01) & ~np.isnan(floor))     # centres in the box or on its faces
    assert box.sum() >= 3
    # the box's top, 0.8 m (seen from 0.45 m, its face's highest reading); a cell centred on a
    # face is half floor, so only the highest and the bound are sure
    assert floor[box].max() > 0.75 and np.all(floor[box] < 0.82)
    ahead = (X > 0.5) & (X < 3.8) & (np.abs(Y) < 0.5) & ~np.isnan(floor)
    assert ahead.sum() > 50
    assert np.all(np.abs(floor[ahead]) < 0.03)
    # nothing tall anywhere but at the wall and the box
    tall = floor > 0.2
    assert near_solid(X[tall], Y[tall], 0.12).all()


def test_grid_map_floor_is_the_foxglove_floor(still):
    f = still[0]
    layers, X, Y = _grid_map_cells(f.last("/grid_map"))
    for name in ("floor", "ceiling"):
        g = f.last(f"/map/{name}")
        assert [fl.name for fl in g.fields] == [name]
        assert g.cell_stride == 4 and g.row_stride == 4 * g.column_count
        fox = np.frombuffer(g.data, dtype="<f4").reshape(-1, g.column_count)
        xs = g.pose.position.x + (np.arange(g.column_count) + 0.5) * g.cell_size.x
        ys = g.pose.position.y + (np.arange(fox.shape[0]) + 0.5) * g.cell_size.y
        # grid_map's (i, j) ↔ foxglove's (row r along +y, column c along +x)
        gmx = X[:, 0]
        gmy = Y[0, :]
        ci = np.array([np.argmin(np.abs(gmx - x)) for x in xs])
        rj = np.array([np.argmin(np.abs(gmy - y)) for y in ys])
        assert np.allclose(gmx[ci], xs) and np.allclose(gmy[rj], ys)
        mine = layers[name][ci[None, :], rj[:, None]]
        assert np.array_equal(np.isnan(mine), np.isnan(fox))
        assert np.array_equal(mine[~np.isnan(mine)], fox[~np.isnan(fox)])


# ------------------------------------------------------------------ PointCloud2 and TF
def _check_cloud2(pc, fields):
    assert [f.name for f in pc.fields] == fields
    assert all(f.datatype == 7 and f.count == 1 for f in pc.fields)    # FLOAT32
    assert [f.offset for f in pc.fields] == [4 * k for k in range(len(fields))]
    assert pc.point_step == 4 * len(fields)
    assert pc.height == 1
    assert pc.row_step == pc.width * pc.point_step
    assert len(pc.data) == pc.row_step * pc.height
    assert pc.is_bigendian is False
    a = cloud2_xyz(pc)
    if pc.is_dense:
        for name in fields:
            assert np.isfinite(a[name]).all(), name
    return a


@pytest.mark.parametrize("which", ["still", "drive"])
def test_scan_points_land_on_the_truth(which, request):
    f = request.getfixturevalue(which)[0]
    tfs = tf_table(f)
    pts, _ranges = [], []
    for log_time, _, _, pc in f.msgs["/scan/points"]:
        assert pc.header.frame_id == "laser"
        a = _check_cloud2(pc, ["x", "y", "z", "range"])
        xyz = np.stack([a["x"], a["y"], a["z"]], axis=1).astype(np.float64)
        # the range field is the point's distance from the laser's origin
        assert np.allclose(np.linalg.norm(xyz, axis=1), a["range"], atol=2e-3)
        pts.append(to_frame(tfs, log_time, "laser", xyz))
    p = np.concatenate(pts)
    d = distance_to_truth_map(p)
    assert len(p) > 5000
    # the beams land on the truth: range noise of the URG is 1-3 cm; the sweep turns ~5°
    # in a scan, which the /tf's single motor angle per scan cannot follow
    assert np.median(d) < 0.02, np.percentile(d, [50, 90, 99])
    assert np.percentile(d, 95) < 0.10, np.percentile(d, [50, 90, 99])
    # the wall's face: points high on the wall, straight ahead, at x = 4.0
    wall = p[(p[:, 0] > 3.5) & (np.abs(p[:, 1]) < 2.0) & (p[:, 2] > 0.3)]
    if which == "still":
        assert len(wall) > 500
        assert np.median(wall[:, 0]) == pytest.approx(4.0, abs=0.01)


def test_foxglove_scan_is_the_ros_scan(still):
    f = still[0]
    for (_, _, _, pc), (_, _, _, fx) in zip(f.msgs["/scan/points"], f.msgs["/scan"], strict=False):
        assert fx.frame_id == pc.header.frame_id == "laser"
        p = fx.pose
        assert (p.position.x, p.position.y, p.position.z, p.orientation.w) == (0, 0, 0, 1)
        assert fx.point_stride == pc.point_step
        assert [(x.name, x.offset) for x in fx.fields] == [(x.name, x.offset) for x in pc.fields]
        assert bytes(fx.data) == bytes(pc.data)


@pytest.mark.parametrize("which", ["still", "drive"])
def test_tf_tree(which, request):
    f = request.getfixturevalue(which)[0]
    tfs = tf_table(f)
    for _stamp, links in tfs.items():
        assert {c: v[0] for c, v in links.items()} == {"odom": "map", "base_link": "odom",
                                                        "laser": "base_link"}
        for _, _, R, _ in links.values():
            assert np.allclose(R @ R.T, np.eye(3), atol=1e-9)
        # the mount: the laser 35 cm over base_link, its axis of rotation base_link's z
        _, _, R, t = links["laser"]
        assert t == pytest.approx([0.0, 0.0, MOUNT_Z])
        # vertical mounting: the scan plane (laser x-y) contains base_link's z axis
        normal = R[:, 2]
        assert abs(normal[2]) < 1e-9
        # map → odom → base_link are planar, base_link base_height above the floor
        for child, z in (("odom", 0.0), ("base_link", BASE_HEIGHT)):
            _, _, R, t = links[child]
            assert t[2] == pytest.approx(z, abs=1e-12) and np.allclose(R[:, 2], [0, 0, 1])
    # every frame a message is in reaches map at that message's stamp
    every_frame_reaches_map(f, tfs)
    # /pose is map → base_link composed
    for (log_time, _, _, pose) in f.msgs["/pose"]:
        assert pose.frame_id == "map"
        o = to_frame(tfs, log_time, "base_link", np.array([[0.0, 0, 0], [1.0, 0, 0]]))
        pp = pose.pose
        assert o[0] == pytest.approx([pp.position.x, pp.position.y, pp.position.z], abs=1e-9)
        R = quat_matrix(pp.orientation.x, pp.orientation.y, pp.orientation.z, pp.orientation.w)
        assert o[1] - o[0] == pytest.approx(R[:, 0], abs=1e-9)


def _pose_offsets(f, path):
    """For each /pose: the time offset (s) from its stamp to the true pose it equals."""
    out = []
    for (log_time, _, _, pose) in f.msgs["/pose"]:
        t = log_time / 1e9
        p = pose.pose
        yaw = 2 * math.atan2(p.orientation.z, p.orientation.w)
        ts = np.linspace(t - 0.2, t + 0.2, 401)
        c = path.pose(ts)
        err = (np.hypot(c[:, 0] - p.position.x, c[:, 1] - p.position.y)
               + np.abs(np.remainder(c[:, 2] - yaw + np.pi, 2 * np.pi) - np.pi))
        k = int(np.argmin(err))
        out.append((t, ts[k] - t, err[k]))
    return np.array(out)


def test_pose_follows_the_true_path(drive):
    f, path = drive
    off = _pose_offsets(f, path)
    assert np.all(off[:, 2] < 2e-3)                  # it is the true pose at some time near t
    # while it moves (forward 1-5 s, turning 5-8.14 s; away from the changes), the offset is
    # within the scan (0.1 s) and the same for every scan
    moving = ((off[:, 0] > 1.3) & (off[:, 0] < 4.7)) | ((off[:, 0] > 5.3) & (off[:, 0] < 7.8))
    assert moving.sum() > 50
    assert np.all((off[moving, 1] >= -1e-3) & (off[moving, 1] <= 0.1))
    assert np.ptp(off[moving, 1]) < 2e-3
    last = f.msgs["/pose"][-1][3].pose
    assert (last.position.x, last.position.y) == pytest.approx((1.0, 0.0), abs=1e-6)
    yaw = 2 * math.atan2(last.orientation.z, last.orientation.w)
    assert yaw == pytest.approx(math.pi / 2, abs=1e-6)


def test_pose_is_the_pose_at_its_stamp(drive):
    f, path = drive
    moving = []
    for (log_time, _, _, pose) in f.msgs["/pose"]:
        t = log_time / 1e9
        truth = path.pose(np.array([t]))[0]
        p = pose.pose
        yaw = 2 * math.atan2(p.orientation.z, p.orientation.w)
        moving.append((math.hypot(truth[0] - p.position.x, truth[1] - p.position.y),
                       abs(math.remainder(truth[2] - yaw, 2 * math.pi))))
    moving = np.array(moving)
    assert moving[:, 0].max() < 2e-3 and moving[:, 1].max() < 2e-3, moving.max(axis=0)


def test_bay_window_points(still):
    f = still[0]
    tfs = tf_table(f)
    for _, _, _, pc in f.msgs["/bay_window/points"]:
        assert pc.header.frame_id == "base_link"
        a = _check_cloud2(pc, ["x", "y", "z", "elevation", "kind"])
        assert set(np.unique(a["kind"])) <= {1.0, 2.0}
    log_time = f.msgs["/bay_window/points"][-1][0]     # a: the last of them
    xyz = np.stack([a["x"], a["y"], a["z"]], axis=1).astype(np.float64)
    assert len(xyz) > 200
    p = to_frame(tfs, log_time, "base_link", xyz)
    d = distance_to_truth_map(p)
    assert np.median(d) < 0.02 and np.percentile(d, 95) < 0.06
    # the readings: the foxglove cloud has as many points as kind 1
    fx = f.last("/bay_window/readings")
    assert fx.frame_id == "base_link"
    assert len(fx.data) // fx.point_stride == int((a["kind"] == 1).sum())


def test_bay_window_readings_lie_on_the_panes(still):
    """docs: each reading is drawn 'at its cell's centre on its pane at its elevation'
    (metres towards the robot): in one of /bay_window/panes' thin boxes' face rectangle, its
    elevation field its distance from that face towards the robot; and at the truth."""
    f = still[0]
    tfs = tf_table(f)
    scene = f.last("/bay_window/panes")
    assert sorted(e.id for e in scene.entities) == ["pane-front", "pane-left", "pane-right"]
    lt, _, _, fx = f.msgs["/bay_window/readings"][-1]
    assert fx.frame_id == "base_link"
    assert [(x.name, x.offset) for x in fx.fields] == [("x", 0), ("y", 4), ("z", 8),
                                                         ("elevation", 12)]
    a = np.frombuffer(fx.data, dtype="<f4").reshape(-1, fx.point_stride // 4)
    xyz, elevation = a[:, :3].astype(np.float64), a[:, 3]
    on_a_pane = np.zeros(len(a), dtype=bool)
    for e in scene.entities:
        assert e.frame_id == "base_link" and len(e.cubes) == 1
        c = e.cubes[0]
        R = quat_matrix(c.pose.orientation.x, c.pose.orientation.y, c.pose.orientation.z,
                        c.pose.orientation.w)
        centre = np.array([c.pose.position.x, c.pose.position.y, c.pose.position.z])
        assert np.dot(R[:, 0], -centre) > 0             # the face's normal towards base_link
        if e.id == "pane-front":
            assert centre == pytest.approx([4.0, 0.0, 1.0])    # map_distance, map_elevation
        local = (xyz - centre) @ R
        # a reading goes to the column where its ray meets the pane: seen from the laser,
        # close to the robot, it may stand up to a cell beside the pane's edge
        on_a_pane |= ((np.abs(local[:, 1]) <= c.size.y / 2 + RES)
                      & (np.abs(local[:, 2]) <= c.size.z / 2 + 1e-4)
                      & (np.abs(local[:, 0] - elevation) < 1e-4))
    assert on_a_pane.all(), f"{(~on_a_pane).sum()} of {len(a)} readings off every pane"
    d = distance_to_truth_map(to_frame(tfs, lt, "base_link", xyz))
    # at a cell's centre: within half a 10 cm cell's diagonal of the truth
    assert np.percentile(d, 95) < 0.05 and d.max() < 0.09


# ------------------------------------------------------------------ what ROS tools need
# (Not there: the files carry no ROS 2 tf2_msgs/TFMessage, so RViz 2 and ``ros2 bag play``
# cannot place their ROS 2 clouds; docs/live-view.md lists it. No test stands for it here:
# a test that is expected to fail would hide it.)


def test_floor_layer_matches_the_points_in_map(still):
    f = still[0]
    tfs = tf_table(f)
    pts = []
    for log_time, _, _, pc in f.msgs["/scan/points"]:
        a = cloud2_xyz(pc)
        pts.append(to_frame(tfs, log_time, "laser",
                            np.stack([a["x"], a["y"], a["z"]], axis=1).astype(np.float64)))
    p = np.concatenate(pts)
    floor_pts = p[(p[:, 0] > 0.5) & (p[:, 0] < 3.5) & (np.abs(p[:, 1]) < 0.5)]
    layers, X, Y = _grid_map_cells(f.last("/grid_map"))
    ahead = (X > 0.5) & (X < 3.5) & (np.abs(Y) < 0.5) & ~np.isnan(layers["floor"])
    assert np.median(floor_pts[:, 2]) == pytest.approx(np.median(layers["floor"][ahead]),
                                                       abs=0.03)


# ------------------------------------------------------------------ the command line
def _cli(*args, cwd=None):
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "src"), env.get("PYTHONPATH", "")])
    res = subprocess.run([sys.executable, "-m", "baywindow.cli", *map(str, args)],
                         capture_output=True, text=True, cwd=cwd, env=env, timeout=300)
    assert res.returncode == 0, res.stderr
    return res


def test_export_mcap_is_the_run_s_final_maps(still):
    """``baywindow export MAP --mcap``: a saved global map's grids are the run's last grids,
    a saved bay window's cells the run's last cells (stamps aside)."""
    f, d = still
    _cli("export", d / "global_map.npz", "--mcap", d / "global.mcap")
    _cli("export", d / "local_map.npz", "--mcap", d / "local.mcap")
    g, loc = Mcap(d / "global.mcap"), Mcap(d / "local.mcap")
    assert set(g.msgs) == {"/map", "/grid_map", "/map/floor", "/map/ceiling", "/map/occupancy"}
    assert set(loc.msgs) == {"/bay_window/points", "/bay_window/readings",
                             "/bay_window/derived", "/bay_window/panes"}
    og, og_run = g.last("/map"), f.last("/map")
    assert og.header.frame_id == "map"
    assert (og.info.width, og.info.height, og.info.resolution) == (
        og_run.info.width, og_run.info.height, og_run.info.resolution)
    assert og.info.origin.position.x == og_run.info.origin.position.x
    assert og.info.origin.position.y == og_run.info.origin.position.y
    assert np.array_equal(og.data, og_run.data)
    layers, _, _ = _grid_map_cells(g.last("/grid_map"))
    layers_run, _, _ = _grid_map_cells(f.last("/grid_map"))
    for name in ("floor", "ceiling"):
        assert np.array_equal(layers[name], layers_run[name], equal_nan=True)
    pc, pc_run = loc.last("/bay_window/points"), f.last("/bay_window/points")
    assert pc.header.frame_id == "base_link"
    _check_cloud2(pc, ["x", "y", "z", "elevation", "kind"])
    assert bytes(pc.data) == bytes(pc_run.data)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """``baywindow record nav --scenario navigation --quick --mcap nav.mcap`` and the bag's own
    /odom, read with rosbags."""
    from rosbags.rosbag2 import Reader
    d = tmp_path_factory.mktemp("record")
    _cli("record", d / "nav", "--scenario", "navigation", "--quick", "--mcap", d / "nav.mcap")
    odom = {}
    with Reader(d / "nav") as r:
        for c, _, raw in r.messages():
            if c.topic == "/odom":
                m = TS.deserialize_cdr(raw, c.msgtype)
                assert (m.header.frame_id, m.child_frame_id) == ("odom", "base_link")
                o = m.pose.pose
                odom[ros_ns(m.header.stamp)] = (o.position.x, o.position.y,
                                                2 * math.atan2(o.orientation.z,
                                                               o.orientation.w))
    return Mcap(d / "nav.mcap"), odom


def test_record_mcap_channels_and_frames(recorded):
    f, odom = recorded
    found = {ch.topic: f.summary.schemas[ch.schema_id].name
             for ch in f.summary.channels.values()}
    assert {t: s for t, (s, _) in DOC_TOPICS.items()} == found
    tfs = tf_table(f)
    every_frame_reaches_map(f, tfs)
    # the pose is the bag's odometry (no correction in this run) at some time of the scan
    xs = np.array([v[0] for _, v in sorted(odom.items())])
    ks = np.array(sorted(odom))
    for log_time, _, _, pose in f.msgs["/pose"]:
        near = np.abs(ks - log_time) <= 100_000_000             # within 0.1 s of the stamp
        assert np.min(np.abs(xs[near] - pose.pose.position.x)) < 1e-6


def test_record_mcap_pose_is_the_bag_odometry_at_its_stamp(recorded):
    f, odom = recorded
    ks = np.array(sorted(odom))
    worst = 0.0
    for log_time, _, _, pose in f.msgs["/pose"]:
        # the bag's odometry at the pose's stamp, interpolated
        k = int(np.searchsorted(ks, log_time))
        k = min(max(k, 1), len(ks) - 1)
        a, b = ks[k - 1], ks[k]
        w = (log_time - a) / (b - a)
        x = (1 - w) * odom[a][0] + w * odom[b][0]
        y = (1 - w) * odom[a][1] + w * odom[b][1]
        worst = max(worst, math.hypot(x - pose.pose.position.x, y - pose.pose.position.y))
    assert worst < 2e-3, worst
