"""Issue 15: the Foxglove live view and the MCAP output.

``replay --foxglove`` is run as a subprocess and watched by a WebSocket client of the test's
own (the ``websockets`` package speaking the Foxglove WebSocket protocol, subprotocol
``foxglove.sdk.v1``); the ``foxglove.Grid`` messages are decoded with ``protobuf`` from the
schema the server advertises, never with the SDK. The MCAP files are read with the ``mcap``
reader library and their ROS 2 messages decoded by ``rosbags`` from the schemas in the file.
"""

import asyncio
import base64
import json
import queue
import re
import signal
import struct
import subprocess
import sys
import threading
import time
import warnings

import numpy as np
import pytest

from baywindow import Config, Mapper
from baywindow.io import load_map
from baywindow.io.bag import read_bag, write_bag
from baywindow.sim import URG04LX, Path, Simulation, closed_room

pytest.importorskip("foxglove")
websockets = pytest.importorskip("websockets")
pytest.importorskip("google.protobuf")
pytest.importorskip("mcap")

CFG = Config.from_dict({"sensor": {"mount_z": 0.4}})
SUBPROTOCOL = "foxglove.sdk.v1"


def frames(seconds, seed):
    path = Path([("forward", 0.4), ("turn", 0.6)], speed=0.3, wait=0.2)
    sim = Simulation(closed_room(), CFG, path, sensor=URG04LX(noise=0.01), seed=seed)
    return [(f.scan, f.motor_angles, f.odom_first, f.odom_last) for f in sim.frames(seconds)]


# ---------------------------------------------------------------------- protocol helpers
def message_class(schema_b64: str, name: str):
    """The protobuf class of ``name`` from a base64 FileDescriptorSet (as advertised)."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    fds = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(schema_b64))
    pool = descriptor_pool.DescriptorPool()
    pending = list(fds.file)
    added: set[str] = set()
    while pending:  # a file after the files it imports
        f = next(f for f in pending if all(d in added for d in f.dependency))
        pool.Add(f)
        added.add(f.name)
        pending.remove(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(name))


def grid_cells(grid, field: str) -> np.ndarray:
    """A decoded foxglove.Grid's one field as a (rows, cols) array, read through its strides."""
    (f,) = [f for f in grid.fields if f.name == field]
    dtype = {"INT8": np.int8, "FLOAT32": np.float32}[type(f).NumericType.Name(f.type)]
    rows = len(grid.data) // grid.row_stride
    raw = np.frombuffer(grid.data, dtype=np.uint8).reshape(rows, grid.row_stride)
    size = np.dtype(dtype).itemsize
    cells = raw[:, :grid.column_count * grid.cell_stride].reshape(
        rows, grid.column_count, grid.cell_stride)[:, :, f.offset:f.offset + size]
    return np.ascontiguousarray(cells).view(np.dtype(dtype).newbyteorder("<"))[:, :, 0]


async def watch(port: int, topic: str, until: threading.Event | None, timeout: float):
    """Connect, subscribe to ``topic``; collect ``(timestamp, payload)`` of its messages until
    ``until`` is set (or, without it, the first message). Returns (serverInfo, channel,
    messages)."""
    url = f"ws://127.0.0.1:{port}"
    async with websockets.connect(url, subprotocols=[SUBPROTOCOL], max_size=None) as ws:
        assert ws.subprotocol == SUBPROTOCOL
        info = json.loads(await asyncio.wait_for(ws.recv(), timeout))
        assert info["op"] == "serverInfo"
        channel = None
        got = []
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if until is not None and until.is_set() and got:
                break
            try:
                frame = await asyncio.wait_for(ws.recv(), 0.2)
            except TimeoutError:
                continue
            if isinstance(frame, str):
                op = json.loads(frame)
                if op["op"] == "advertise" and channel is None:
                    mine = [c for c in op["channels"] if c["topic"] == topic]
                    if mine:
                        channel = mine[0]
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                            {"id": 42, "channelId": channel["id"]}]}))
                continue
            opcode, sub_id, stamp = struct.unpack_from("<BIQ", frame)
            assert opcode == 0x01 and sub_id == 42  # messageData of our subscription
            got.append((stamp, frame[13:]))
            if until is None:
                break
        return info, channel, got


def read_lines(stream, out: queue.Queue) -> None:
    for line in stream:
        out.put(line)


def follow_live_view(proc, timeout: float):
    """Follow a ``--foxglove`` CLI run's stderr: wait for its ``live view on ws://…`` line,
    then, on a thread, for ``serving the final maps``. Returns ``(port, finished, waiter,
    log)``: the port, an event set at the final line, the waiting thread and the lines read
    so far (for an assertion's message). ``timeout`` guards each line against a hang; it is
    no timing."""
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=read_lines, args=(proc.stderr, lines), daemon=True).start()
    finished = threading.Event()
    log: list[str] = []
    port = None
    while port is None:
        line = lines.get(timeout=timeout)
        log.append(line)
        m = re.search(r"live view on ws://localhost:(\d+)", line)
        port = int(m.group(1)) if m else None

    def wait_final():
        while True:
            line = lines.get(timeout=timeout)
            log.append(line)
            if "serving the final maps" in line:
                finished.set()
                return

    waiter = threading.Thread(target=wait_final, daemon=True)
    waiter.start()
    return port, finished, waiter, log


# ---------------------------------------------------------------------- the live view
def test_replay_foxglove_serves_the_occupancy_as_it_builds_and_the_final_map_to_a_late_viewer(
        tmp_path):
    bag = write_bag(tmp_path / "run", frames(3.0, seed=3))
    cfg = tmp_path / "c.yaml"
    CFG.to_yaml(cfg)
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "baywindow.cli", "replay", str(bag), "--config", str(cfg),
         "--out", str(out), "--no-progress", "--foxglove", "--port", "0", "--rate", "2"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        # a first run compiles the kernels
        port, finished, waiter, log = follow_live_view(proc, 120)
        # a viewer connected while the map builds: occupancy grids arrive during the run
        _info, channel, during = asyncio.run(watch(port, "/map/occupancy", finished, 60.0))
        waiter.join(60)
        assert finished.is_set(), "".join(log)
        assert channel["schemaName"] == "foxglove.Grid" and channel["encoding"] == "protobuf"
        assert during, "no occupancy grid while mapping"
        # a viewer connecting after the run gets the final map at once (nothing new is
        # published any more: only the latest message, re-sent on subscribe)
        t0 = time.monotonic()
        _info, channel, late = asyncio.run(watch(port, "/map/occupancy", None, 10.0))
        assert late and time.monotonic() - t0 < 5.0
        Grid = message_class(channel["schema"], "foxglove.Grid")
        grid = Grid.FromString(late[0][1])
        # the map the run wrote, after the run: what the server must be showing now
        g = load_map(out / "global_map.npz")
        box = g.extent
        occ = g.occupancy(box)
        assert (occ == 100).sum() > 20 and (occ == 0).sum() > 100  # a real map
        cells = grid_cells(grid, "occupancy")
        assert cells.shape == occ.shape
        np.testing.assert_array_equal(cells, occ)
        r = g.resolution
        assert grid.frame_id == "map"
        assert grid.cell_size.x == pytest.approx(r) and grid.cell_size.y == pytest.approx(r)
        assert grid.pose.position.x == pytest.approx(box.x0 - r / 2)
        assert grid.pose.position.y == pytest.approx(box.y0 - r / 2)
        # the grids seen while mapping were the map so far: smaller or equal, never more
        first = Grid.FromString(during[0][1])
        assert (grid_cells(first, "occupancy") != -1).sum() <= (occ != -1).sum()
        # the bay window's readings: one point a read cell, at the cell's centre
        _info, channel, cells = asyncio.run(watch(port, "/bay_window/readings", None, 10.0))
        assert channel["schemaName"] == "foxglove.PointCloud" and cells
        cloud = message_class(channel["schema"], "foxglove.PointCloud").FromString(cells[0][1])
        assert cloud.frame_id == "base_link"
        names = [f.name for f in cloud.fields]
        rec = np.frombuffer(cloud.data, dtype=[(n, "<f4") for n in names])
        bay = load_map(out / "local_map.npz")
        readings = bay.to_points()
        assert len(rec) == bay.read_count == len(readings) > 50
        got = np.column_stack([rec["x"], rec["y"], rec["z"]]).astype(np.float64)
        nearest = np.sqrt(((got[:, None, :] - readings[None, :, :]) ** 2).sum(-1)).min(1)
        assert nearest.max() <= bay.resolution
        # and the frames of the last scan, so that the cells in base_link can be placed
        _info, channel, tfs = asyncio.run(watch(port, "/tf", None, 10.0))
        assert channel["schemaName"] == "foxglove.FrameTransforms" and tfs
        tf = message_class(channel["schema"], "foxglove.FrameTransforms").FromString(
            tfs[0][1])
        assert [(t.parent_frame_id, t.child_frame_id) for t in tf.transforms] == [
            ("map", "odom"), ("odom", "base_link"), ("base_link", "laser")]
        last = list(read_bag(bag, map_poses=True))[-1]
        odom = tf.transforms[1].translation
        assert (odom.x, odom.y) == pytest.approx((last[3].x, last[3].y))
        proc.send_signal(signal.SIGINT)
        # a hang guard, not a timing: a loaded CI machine once took more than 20 s
        assert proc.wait(timeout=180) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stdout.close()
        proc.stderr.close()


# ---------------------------------------------------------------------- MCAP
def mcap_messages(path):
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        msgs = [(schema, channel, message) for schema, channel, message
                in reader.iter_messages()]
    return summary, msgs


def ros_decode(schema, data: bytes):
    """A CDR message decoded by rosbags from the ros2msg schema stored in the file."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(schema.data.decode("utf-8"), schema.name))
    return store.deserialize_cdr(data, schema.name)


def grid_map_layer(msg, k: int) -> np.ndarray:
    """Layer ``k`` of a GridMap back in baywindow's orientation, from grid_map's rules stated
    here by hand: column-major size_x × size_y, index (0, 0) at the largest x and y."""
    dims = msg.data[k].layout.dim
    assert [d.label for d in dims] == ["column_index", "row_index"]
    size_y, size_x = dims[0].size, dims[1].size
    flat = np.asarray(msg.data[k].data)
    out = np.empty((size_y, size_x), dtype=np.float32)  # rows along +y, cols along +x
    for i in range(size_x):
        for j in range(size_y):
            out[size_y - 1 - j, size_x - 1 - i] = flat[i + j * size_x]
    return out


def test_record_mcap_has_every_channel_with_its_schema_and_ros_maps_equal_to_the_replay(
        tmp_path):
    from baywindow.cli import main
    from baywindow.sim.experiments import scenario_settings

    bag, mc = tmp_path / "rec", tmp_path / "rec.mcap"
    assert main(["record", str(bag), "--scenario", "navigation", "--quick", "--mcap",
                 str(mc)]) == 0
    summary, msgs = mcap_messages(mc)
    topics = {c.topic: c for c in summary.channels.values()}
    assert set(topics) == {"/scan", "/bay_window/readings", "/bay_window/derived",
                           "/bay_window/panes", "/map/floor", "/map/ceiling",
                           "/map/occupancy", "/tf", "/pose", "/map", "/grid_map",
                           "/scan/points", "/bay_window/points"}
    for c in summary.channels.values():
        schema = summary.schemas.get(c.schema_id)
        assert c.schema_id != 0 and schema is not None and schema.data, c.topic
        assert summary.statistics.channel_message_counts[c.id] > 0, c.topic
        assert (schema.encoding, c.message_encoding) in (("protobuf", "protobuf"),
                                                         ("ros2msg", "cdr")), c.topic
    assert summary.schemas[topics["/map"].schema_id].name == "nav_msgs/msg/OccupancyGrid"
    assert summary.schemas[topics["/grid_map"].schema_id].name == "grid_map_msgs/msg/GridMap"
    # the same map as a replay of the bag makes
    setting = scenario_settings("navigation", quick=True)[0]
    mapper = Mapper(setting.config)
    n = 0
    for scan, motor, o0, o1, mp in read_bag(bag, map_poses=True):
        mapper.process(scan, motor, o0, o1, map_pose=mp)
        n += 1
    mapper.integrate()
    g = mapper.global_map
    box, r = g.extent, g.resolution
    assert summary.statistics.channel_message_counts[topics["/scan"].id] == n
    # the grids at most once a second of scan time, plus the final one
    assert summary.statistics.channel_message_counts[topics["/map"].id] <= n * 0.1 + 2
    last = {}
    for schema, channel, message in msgs:
        last[channel.topic] = (schema, message)
    og = ros_decode(last["/map"][0], last["/map"][1].data)
    assert og.header.frame_id == "map"
    assert (og.info.width, og.info.height) == (box.cols, box.rows)
    assert og.info.resolution == pytest.approx(r)
    assert og.info.origin.position.x == pytest.approx(box.x0 - r / 2)
    assert og.info.origin.position.y == pytest.approx(box.y0 - r / 2)
    occ = g.occupancy(box)
    assert (occ == 100).any() and (occ == 0).any()
    np.testing.assert_array_equal(np.asarray(og.data).reshape(box.rows, box.cols), occ)
    gm = ros_decode(last["/grid_map"][0], last["/grid_map"][1].data)
    assert list(gm.layers) == ["floor", "ceiling"] and gm.header.frame_id == "map"
    assert gm.info.pose.position.x == pytest.approx(box.x0 + (box.cols - 1) * r / 2)
    assert gm.info.pose.position.y == pytest.approx(box.y0 + (box.rows - 1) * r / 2)
    for k, name in enumerate(gm.layers):
        want = g.layer(name, box)
        assert np.isfinite(want).sum() > 50
        np.testing.assert_array_equal(grid_map_layer(gm, k), want)
    # the foxglove.Grid of the occupancy in the file is the same map
    schema, message = last["/map/occupancy"]
    grid = message_class(base64.b64encode(schema.data).decode(), "foxglove.Grid").FromString(
        message.data)
    np.testing.assert_array_equal(grid_cells(grid, "occupancy"), occ)


def test_export_mcap_of_a_global_map_and_of_a_bay_window(tmp_path):
    from baywindow.cli import main
    from baywindow.io import save_map

    mapper = Mapper(CFG)
    for scan, motor, o0, o1 in frames(1.5, seed=11):
        mapper.process(scan, motor, o0, o1)
    mapper.integrate()
    gpath, lpath = save_map(mapper.global_map, tmp_path / "g.npz"), save_map(
        mapper.local, tmp_path / "l.npz")
    assert main(["export", str(gpath), "--mcap", str(tmp_path / "g.mcap")]) == 0
    summary, msgs = mcap_messages(tmp_path / "g.mcap")
    by_topic = {c.topic: m for _s, c, m in msgs}
    assert set(by_topic) == {"/map/floor", "/map/ceiling", "/map/occupancy", "/map",
                             "/grid_map"}
    g = load_map(gpath)
    schema = summary.schemas[next(c for c in summary.channels.values()
                                  if c.topic == "/map").schema_id]
    og = ros_decode(schema, by_topic["/map"].data)
    np.testing.assert_array_equal(np.asarray(og.data).reshape(g.shape), g.occupancy())
    assert main(["export", str(lpath), "--mcap", str(tmp_path / "l.mcap")]) == 0
    summary, msgs = mcap_messages(tmp_path / "l.mcap")
    by_topic = {c.topic: (s, m) for s, c, m in msgs}
    assert set(by_topic) == {"/bay_window/readings", "/bay_window/derived",
                             "/bay_window/panes", "/bay_window/points"}
    schema, message = by_topic["/bay_window/points"]
    pc = ros_decode(schema, message.data)
    rec = np.frombuffer(bytes(pc.data), dtype=[(f.name, "<f4") for f in pc.fields])
    read = rec["kind"] == 1
    bay = load_map(lpath)
    want = bay.to_points()
    assert read.sum() == len(want) > 100 and pc.header.frame_id == "base_link"
    got = np.column_stack([rec["x"][read], rec["y"][read], rec["z"][read]])
    np.testing.assert_allclose(got, want, atol=1e-5)
    # an existing target is refused before anything is written
    assert main(["export", str(lpath), "--mcap", str(tmp_path / "l.mcap")]) == 2


@pytest.mark.parametrize("bounded", [False, True])
def test_the_grids_built_off_the_mapping_thread_equal_the_maps_own_reads(tmp_path, bounded):
    """The live view reads the raw layers in the mapping thread and classifies a copy in its
    worker; a configured bound, the comb bridging of ray clearing and the ceiling come out as
    the map's own occupancy() and layer() give them."""
    from baywindow.viz import McapRecorder

    extra = {"global_map": {"width": 6.0, "length": 5.0}} if bounded else {}
    cfg = Config.from_dict({"sensor": {"mount_z": 0.4}, **extra})
    mapper = Mapper(cfg)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the bounded map warns of the readings beyond it
        for scan, motor, o0, o1 in frames(2.0, seed=21):
            mapper.process(scan, motor, o0, o1)
        mapper.integrate()
    g = mapper.global_map
    assert (g.outside > 0) == bounded
    with McapRecorder(tmp_path / "m.mcap", ros2=False) as rec:
        rec.publish_maps(mapper)
    _summary, msgs = mcap_messages(tmp_path / "m.mcap")
    grids = {c.topic: (s, m) for s, c, m in msgs if c.topic.startswith("/map/")}
    assert set(grids) == {"/map/floor", "/map/ceiling", "/map/occupancy"}
    for topic, (schema, message) in grids.items():
        layer = topic.rsplit("/", 1)[1]
        grid = message_class(base64.b64encode(schema.data).decode(), "foxglove.Grid"
                             ).FromString(message.data)
        want = g.layer(layer)
        if layer == "floor":
            assert np.isfinite(want).sum() > 20
        if layer == "occupancy":
            assert (want == 0).sum() > 20 and (want == 100).any()
        np.testing.assert_array_equal(grid_cells(grid, layer), want)


def test_the_live_views_worker_sends_the_cells_and_grids_of_the_last_scan(tmp_path):
    """The threaded publisher (the live view's): the cells from copies of two layers, at their
    cells' centres, readings and derived apart; the grids classified on a copy."""
    import foxglove

    from baywindow.viz import MapPublisher

    ctx = foxglove.Context()
    writer = foxglove.open_mcap(str(tmp_path / "w.mcap"), context=ctx)  # subscribes to all
    pub = MapPublisher(ctx, clock="stamp", scan_rate=None, window_rate=None, map_rate=None,
                       threaded=True)
    mapper = Mapper(CFG)
    for scan, motor, o0, o1 in frames(2.5, seed=8):
        mapper.process(scan, motor, o0, o1)
        pub.publish(mapper, scan, motor)
    pub.close()  # runs what the worker holds
    writer.close()
    _summary, msgs = mcap_messages(tmp_path / "w.mcap")
    last = {c.topic: (s, m) for s, c, m in msgs}
    bay, g = mapper.local, mapper.global_map

    def cloud(topic):
        schema, message = last[topic]
        pc = message_class(base64.b64encode(schema.data).decode(), "foxglove.PointCloud"
                           ).FromString(message.data)
        rec = np.frombuffer(pc.data, dtype=[(f.name, "<f4") for f in pc.fields])
        return np.column_stack([rec["x"], rec["y"], rec["z"]]).astype(np.float64), rec[
            "elevation"]

    for topic, mask in (("/bay_window/readings", bay.read_mask()),
                        ("/bay_window/derived", bay.filled_mask() & ~bay.read_mask())):
        cells = {(("right", "front", "left")[k], int(i), int(j))
                 for i, k, j in zip(*np.nonzero(mask), strict=True)}
        pts, elev = cloud(topic)
        assert len(pts) == len(cells) > (10 if topic.endswith("readings") else 0), topic
        # each point is its cell's centre on the ray at its elevation: within a cell of the
        # exact point of some filled cell
        exact = bay.to_points(include_derived=True)
        nearest = np.sqrt(((pts[:, None, :] - exact[None, :, :]) ** 2).sum(-1)).min(1)
        assert nearest.max() <= bay.resolution, topic
        want = bay.layer("elevation")[mask]
        np.testing.assert_allclose(np.sort(elev), np.sort(want), rtol=1e-6)
    schema, message = last["/map/occupancy"]
    grid = message_class(base64.b64encode(schema.data).decode(), "foxglove.Grid").FromString(
        message.data)
    np.testing.assert_array_equal(grid_cells(grid, "occupancy"), g.occupancy())


@pytest.mark.parametrize("big", [False, True])
def test_a_large_maps_grids_come_less_often_and_are_still_the_maps(tmp_path, big):
    """The grids cost and weigh in proportion to the map's known extent: a building's map
    (here 640 000 cells: 160 m × 160 m at 20 cm) is published every
    cells / map_cells seconds, not every second; a room's at map_rate. The last grid sent is
    still the map's."""
    import foxglove

    from baywindow.viz import MapPublisher
    from baywindow.viz.publisher import MAP_CELLS

    ctx = foxglove.Context()
    writer = foxglove.open_mcap(str(tmp_path / "w.mcap"), context=ctx)
    pub = MapPublisher(ctx, clock="stamp", scan_rate=None, window_rate=None, map_rate=1.0)
    mapper = Mapper(CFG)
    if big:  # known cells far off: a building's map, what the robot mapped of it long ago
        r = mapper.global_map.resolution
        xs, ys = np.meshgrid(np.arange(-80.0, 80.0, r) + 0.37 * r,
                             np.arange(-80.0, 80.0, r) + 0.41 * r)
        mapper.global_map.assign_points(np.column_stack(
            [xs.ravel(), ys.ravel(), np.full(xs.size, 1.0)]), stamp=0.0)
    for scan, motor, o0, o1 in frames(12.0, seed=3):
        mapper.process(scan, motor, o0, o1)
        pub.publish(mapper, scan, motor)
    writer.close()
    _summary, msgs = mcap_messages(tmp_path / "w.mcap")
    grids = [m for _s, c, m in msgs if c.topic == "/map/occupancy"]
    box = mapper.global_map.extent
    cells = box.rows * box.cols
    if big:
        assert cells > 2 * MAP_CELLS
        period = cells / MAP_CELLS
        assert len(grids) == pytest.approx(12.0 / period + 1, abs=1)
    else:
        assert cells < MAP_CELLS and len(grids) in (12, 13)
    schema, message = next((s, m) for s, c, m in reversed(msgs) if c.topic == "/map/occupancy")
    grid = message_class(base64.b64encode(schema.data).decode(), "foxglove.Grid").FromString(
        message.data)
    # the last one sent: the map as it was then (the scans after it only add near the robot)
    sent = grid_cells(grid, "occupancy")
    now = mapper.global_map.occupancy(box)
    assert sent.shape == now.shape and np.mean(sent == now) > 0.98
