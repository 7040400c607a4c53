"""Issue 15: the conversions of ``baywindow.ros`` (on rosbags' message types) and the laser
frame of the live view, against hand-computed values and grid_map's own rules."""

import math

import numpy as np
import pytest

from baywindow import Config, GlobalElevationMap, LaserScan, Mapper, ros, scan_to_points
from baywindow.grids.tiles import CellBox
from baywindow.sim import URG04LX, Path, Simulation, closed_room

pytest.importorskip("rosbags")


def roundtrip(msg):
    """Through CDR bytes and back, as a bag, an MCAP file or rclpy carries it."""
    return ros.typestore().deserialize_cdr(ros.serialize(msg), msg.__msgtype__)


def small_map(resolution=0.2, clearing="rays"):
    cfg = Config.from_dict({"global_map": {"map_resolution": resolution,
                                           "clearing": clearing}})
    return GlobalElevationMap(cfg.global_map)


# ---------------------------------------------------------------------- GridMap
def test_grid_map_follows_grid_maps_conventions_hand_computed():
    g = small_map(0.2)
    box = CellBox(5, -2, 2, 3, 0.2)  # rows y = 1.0, 1.2; columns x = −0.4, −0.2, 0.0
    g.write_layer("floor_mm", np.array([[10, 20, 30], [40, 50, 60]], dtype=np.int16), box)
    g.write_layer("ceiling_mm", np.array([[-32768, 200, 300], [400, 500, 600]],
                                         dtype=np.int16), box)
    msg = roundtrip(ros.grid_map_msg(g, box, stamp=12.5))
    assert msg.header.frame_id == "map"
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (12, 500_000_000)
    assert list(msg.layers) == ["floor", "ceiling"] and list(msg.basic_layers) == []
    assert msg.info.resolution == pytest.approx(0.2)
    assert msg.info.length_x == pytest.approx(0.6) and msg.info.length_y == pytest.approx(0.4)
    # the centre of the map: x midway between −0.4 and 0.0, y between 1.0 and 1.2
    p, q = msg.info.pose.position, msg.info.pose.orientation
    assert (p.x, p.y, p.z) == pytest.approx((-0.2, 1.1, 0.0))
    assert (q.x, q.y, q.z, q.w) == (0.0, 0.0, 0.0, 1.0)
    assert (msg.outer_start_index, msg.inner_start_index) == (0, 0)
    # index (0, 0) is the cell of largest x and y (x 0.0, y 1.2: 60 mm), i along −x, j along
    # −y, stored column-major (i fastest): (0,0) (1,0) (2,0) (0,1) (1,1) (2,1)
    floor, ceiling = msg.data
    np.testing.assert_allclose(floor.data, [0.060, 0.050, 0.040, 0.030, 0.020, 0.010],
                               rtol=1e-6)
    np.testing.assert_allclose(ceiling.data, [0.6, 0.5, 0.4, 0.3, 0.2, np.nan], rtol=1e-6)
    for arr in msg.data:
        d0, d1 = arr.layout.dim
        assert (d0.label, d0.size, d0.stride) == ("column_index", 2, 6)
        assert (d1.label, d1.size, d1.stride) == ("row_index", 3, 3)
        assert arr.layout.data_offset == 0
    # the layer order is the caller's
    assert list(ros.grid_map_msg(g, box, layers=("ceiling", "floor")).layers) == [
        "ceiling", "floor"]
    with pytest.raises(ValueError, match="occupancy"):
        ros.grid_map_msg(g, box, layers=("occupancy",))


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_every_grid_map_element_sits_where_grid_maps_index_formula_puts_it(seed):
    rng = np.random.default_rng(seed)
    r = float(rng.choice([0.05, 0.1, 0.2]))
    g = small_map(r)
    rows, cols = (int(v) for v in rng.integers(1, 9, 2))
    box = CellBox(int(rng.integers(-50, 50)), int(rng.integers(-50, 50)), rows, cols, r)
    floor = rng.integers(-300, 300, (rows, cols)).astype(np.int16)
    floor[rng.random((rows, cols)) < 0.2] = -32768
    g.write_layer("floor_mm", floor, box)
    msg = roundtrip(ros.grid_map_msg(g, box, layers=("floor",)))
    size_x, size_y = msg.data[0].layout.dim[1].size, msg.data[0].layout.dim[0].size
    assert (size_x, size_y) == (cols, rows)
    c = msg.info.pose.position
    lx, ly = msg.info.length_x, msg.info.length_y
    data = np.asarray(msg.data[0].data)
    for i in range(size_x):
        for j in range(size_y):
            # grid_map_core getPositionFromIndex with start index (0, 0)
            x = c.x + 0.5 * lx - 0.5 * r - i * r
            y = c.y + 0.5 * ly - 0.5 * r - j * r
            gi, gj = g.cell_of(x, y)
            expect = floor[gi - box.row0, gj - box.col0]
            value = data[i + j * size_x]  # column-major
            if expect == -32768:
                assert math.isnan(value)
            else:
                assert value == pytest.approx(expect / 1000.0, abs=1e-7)
    np.testing.assert_array_equal(ros.grid_map_layers(msg)["floor"], g.layer("floor", box))


def test_grid_map_layers_unwinds_a_circular_buffer_start():
    g = small_map(0.1)
    box = CellBox(0, 0, 3, 4, 0.1)
    g.write_layer("floor_mm", np.arange(12, dtype=np.int16).reshape(3, 4) + 1, box)
    msg = ros.grid_map_msg(g, box, layers=("floor",))
    m = np.asarray(msg.data[0].data).reshape(3, 4).T  # M[i, j], start (0, 0)
    shifted = np.roll(m, (1, 2), axis=(0, 1))  # the same map, buffer started at (1, 2)
    msg.data[0].data = np.ascontiguousarray(shifted.T).ravel().astype(np.float32)
    msg.outer_start_index, msg.inner_start_index = 1, 2
    np.testing.assert_array_equal(ros.grid_map_layers(msg)["floor"], g.layer("floor", box))


# ---------------------------------------------------------------------- OccupancyGrid
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_occupancy_grid_is_row_major_from_the_lower_left_corner(seed):
    rng = np.random.default_rng(seed)
    g = small_map(0.1, clearing="window")  # no comb bridging: each cell classified alone
    rows, cols = (int(v) for v in rng.integers(3, 12, 2))
    box = CellBox(int(rng.integers(-40, 40)), int(rng.integers(-40, 40)), rows, cols, 0.1)
    floor = np.where(rng.random((rows, cols)) < 0.3, 500, 0).astype(np.int16)
    floor[rng.random((rows, cols)) < 0.2] = -32768
    g.write_layer("floor_mm", floor, box)
    msg = roundtrip(ros.occupancy_grid_msg(g, box, stamp=3.25, frame_id="map"))
    assert (msg.info.width, msg.info.height) == (cols, rows)
    o = msg.info.origin.position
    assert (o.x, o.y) == pytest.approx((box.col0 * 0.1 - 0.05, box.row0 * 0.1 - 0.05))
    data = np.asarray(msg.data)
    # every cell: its centre from the message's origin and index, looked up in the map
    for k in range(data.size):
        row, col = divmod(k, cols)
        x, y = o.x + (col + 0.5) * 0.1, o.y + (row + 0.5) * 0.1
        gi, gj = g.cell_of(x, y)
        f = floor[gi - box.row0, gj - box.col0]
        assert data[k] == (-1 if f == -32768 else 100 if f == 500 else 0)


# ---------------------------------------------------------------------- LaserScan
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_laser_scan_round_trips_through_the_ros_message(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(5, 700))
    ranges = rng.uniform(0.0, 6.0, n)
    ranges[rng.random(n) < 0.05] = np.nan
    ranges[rng.random(n) < 0.05] = np.inf
    scan = LaserScan(ranges=ranges, angle_min=float(rng.uniform(-2.1, -1.0)),
                     angle_increment=float(rng.uniform(0.001, 0.01)), time_increment=9.77e-5,
                     range_min=0.02, range_max=5.6, stamp=float(rng.uniform(0, 1e6)),
                     scan_time=0.1, intensities=rng.uniform(0, 100, n))
    msg = roundtrip(ros.laser_scan_to_msg(scan, "laser"))
    assert msg.header.frame_id == "laser"
    assert msg.angle_max == pytest.approx(scan.angle_min + (n - 1) * scan.angle_increment,
                                          rel=1e-6)
    back = ros.laser_scan_from_msg(msg)
    np.testing.assert_array_equal(back.ranges, ranges.astype(np.float32).astype(np.float64))
    np.testing.assert_array_equal(back.valid, scan.valid)
    assert back.stamp == pytest.approx(scan.stamp, abs=1e-9 + 1e-15 * scan.stamp)
    for name in ("angle_min", "angle_increment", "time_increment", "range_min", "range_max",
                 "scan_time"):
        assert getattr(back, name) == pytest.approx(getattr(scan, name), rel=1e-6)
    np.testing.assert_allclose(back.intensities, scan.intensities, rtol=1e-6)


# ---------------------------------------------------------------------- PointCloud2
def test_point_cloud2_fields_decode_by_their_offsets():
    rng = np.random.default_rng(4)
    pts = rng.normal(size=(57, 3))
    val = rng.normal(size=57)
    msg = roundtrip(ros.point_cloud2_msg(pts, {"v": val}, stamp=1.0, frame_id="base_link"))
    assert (msg.height, msg.width, msg.point_step) == (1, 57, 16)
    assert msg.row_step == 16 * 57 and not msg.is_bigendian
    raw = bytes(msg.data)
    for f in msg.fields:
        assert f.datatype == 7 and f.count == 1  # FLOAT32
    off = {f.name: f.offset for f in msg.fields}
    col = {k: np.array([np.frombuffer(raw, "<f4", 1, p * 16 + o)[0] for p in range(57)])
           for k, o in off.items()}
    np.testing.assert_array_equal(np.column_stack([col["x"], col["y"], col["z"]]),
                                  pts.astype(np.float32))
    np.testing.assert_array_equal(col["v"], val.astype(np.float32))
    with pytest.raises(ValueError, match="field 'v'"):
        ros.point_cloud2_msg(pts, {"v": val[:3]})


def test_bay_window_cells_tell_readings_from_derived_cells():
    cfg = Config.from_dict({"sensor": {"mount_z": 0.4}})
    sim = Simulation(closed_room(), cfg, Path([("forward", 0.5), ("turn", 0.5)], speed=0.3),
                     sensor=URG04LX(noise=0.01), seed=2)
    m = Mapper(cfg)
    for f in sim.frames(3.0):
        m.process(f.scan, f.motor_angles, f.odom_first, f.odom_last)
    bay = m.local
    pts, elev, kind = ros.bay_window_cells(bay)
    assert set(np.unique(kind)) <= {ros.READING, ros.DERIVED}
    assert (kind == ros.READING).sum() == bay.read_count
    assert (kind == ros.DERIVED).sum() == bay.filled_count - bay.read_count > 0
    np.testing.assert_array_equal(pts[kind == ros.READING], bay.to_points())
    # each point's elevation is its distance from its pane towards the robot
    for p, h in zip(pts[::37], elev[::37], strict=True):
        homes = [(name, i, j) for name, i, j in bay.cells_of(p)]
        assert any(abs(float(bay.pane(name).normal @ (p - bay.pane(name).origin)) - h) < 1e-4
                   for name, _i, _j in homes)


# ---------------------------------------------------------------------- the laser frame
@pytest.mark.parametrize("mounting", ["vertical", "horizontal"])
def test_the_laser_frames_transform_carries_the_scan_onto_its_base_link_points(mounting):
    from baywindow.viz.messages import laser_rotation

    rng = np.random.default_rng(7)
    mode = "H_WINDOW" if mounting == "horizontal" else "V_WINDOW"
    cfg = Config.from_dict({"motor": {"mode": mode},
                           "sensor": {"mounting": mounting, "mount_x": 0.1, "mount_y": -0.05,
                                       "mount_z": 0.4}})
    for _ in range(5):
        theta = float(rng.uniform(-1.5, 1.5))
        scan = LaserScan(ranges=rng.uniform(0.3, 5.0, 50), angle_min=-2.0,
                         angle_increment=0.08)
        want = scan_to_points(scan, cfg.sensor, theta)
        x, y, z, w = laser_rotation(cfg.sensor, theta)
        rot = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
        laser = np.column_stack([scan.ranges * np.cos(scan.angles),
                                 scan.ranges * np.sin(scan.angles), np.zeros(len(scan))])
        got = laser @ rot.T + [0.1, -0.05, 0.4]
        np.testing.assert_allclose(got, want, atol=1e-12)
