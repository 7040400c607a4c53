"""A robot that drives (issue 13): 50 m down a corridor with the default configuration keeps every
obstacle it passed — in the map, in its file, in the map-server export — and a run in
UTM-sized coordinates maps what the same run maps at the origin, shifted."""

import dataclasses
import math

import numpy as np
import pytest
import yaml

from baywindow import Config, Mapper, Pose2D
from baywindow.grids.tiles import CellBox
from baywindow.io import export_map_server, load_map, save_map
from baywindow.sim.experiments import office_robot_config
from baywindow.sim.office import office
from baywindow.sim.scene import Scene
from baywindow.sim.simulator import URG04LX, Path, Simulation


def _corridor(seed, length=56.0):
    """A corridor 3 m wide along +x with boxes by both walls every 3–5 m (random sizes and
    offsets), and the drive down its middle."""
    rng = np.random.default_rng(seed)
    ox, oy = rng.uniform(0.0, 0.2, 2)
    boxes = [(-1.0 + ox, 1.5 + oy, 0.0, length + ox, 1.65 + oy, 2.4),
             (-1.0 + ox, -1.65 + oy, 0.0, length + ox, -1.5 + oy, 2.4)]
    obstacles = []
    x = 2.0
    while x < length - 3.0:
        side = 1.0 if rng.uniform() < 0.5 else -1.0
        w, d, h = rng.uniform(0.3, 0.7), rng.uniform(0.25, 0.5), rng.uniform(0.3, 1.0)
        y0 = (1.5 - d) if side > 0 else -1.5
        b = (x + ox, y0 + oy, 0.0, x + w + ox, y0 + d + oy, h)
        boxes.append(b)
        obstacles.append(b)
        x += w + rng.uniform(3.0, 5.0)
    scene = Scene(np.array(boxes), name="corridor")
    path = Path([("forward", 50.0)], start=Pose2D(ox, oy, 0.0), speed=0.5, wait=1.0)
    return scene, path, obstacles


def _inside(b, r):
    """Centres of the cells (a grid at ``r``) that box ``b`` enters by more than 1 cm: the cells
    of its footprint (a sensor near the floor sees its faces, not its top: the inner cells may
    stay unknown)."""
    x0, y0, _, x1, y1, _ = b
    g = 0.01
    xs = np.arange(math.floor((x0 + g) / r - 0.5) + 1, math.ceil((x1 - g) / r + 0.5)) * r
    ys = np.arange(math.floor((y0 + g) / r - 0.5) + 1, math.ceil((y1 - g) / r + 0.5)) * r
    X, Y = np.meshgrid(xs, ys)
    h = 0.5 * r - g
    keep = (X + h > x0) & (X - h < x1) & (Y + h > y0) & (Y - h < y1)
    return np.column_stack([X[keep], Y[keep]])


@pytest.mark.parametrize("seed", [0, 1])
def test_50_m_down_a_corridor_keeps_every_obstacle_it_passed(seed, tmp_path):
    cfg = Config.default()
    assert cfg.global_map.width is None  # the default map has no bound
    scene, path, obstacles = _corridor(seed)
    sim = Simulation(scene, cfg, path, sensor=URG04LX(noise=0.01), seed=seed)
    mapper = Mapper(cfg)
    for f in sim.frames(path.duration + 0.5):
        mapper.process(f.scan, f.motor_angles, f.odom_first, f.odom_last)
    mapper.integrate()
    g = mapper.global_map
    assert mapper.pose.x > 49.0
    passed = [b for b in obstacles if b[3] < mapper.pose.x - 1.0]
    assert len(passed) >= 9
    r = g.resolution

    def all_there(m):
        return [b for b in passed if not (m.occupancy_at(_inside(b, r)) == 100).any()]

    assert all_there(g) == []
    # the map file: saved and reloaded, the same map
    back = load_map(save_map(g, tmp_path / "global_map.npz"))
    assert all_there(back) == []
    assert np.array_equal(back.occupancy(), g.occupancy())
    # the map-server export spans the whole drive and has every obstacle
    pgm, yml = export_map_server(g, tmp_path / "map")
    meta = yaml.safe_load(yml.read_text())
    head = pgm.read_bytes().split(maxsplit=4)
    w, h = int(head[1]), int(head[2])
    img = np.frombuffer(head[4][-w * h:], dtype=np.uint8).reshape(h, w)[::-1]
    ox, oy = meta["origin"][:2]
    # from where the first obstacles were seen to beyond the end: 50 m, not a 20 m square
    assert ox <= path.start.x + 1.0 and ox + w * r >= mapper.pose.x + 2.0
    assert oy <= -1.5 and oy + h * r >= 1.5
    for b in passed:
        c = np.floor((_inside(b, r) - (ox, oy)) / r).astype(int)
        assert (img[c[:, 1], c[:, 0]] == 0).any(), b


def _run(cfg, frames, shift):
    mapper = Mapper(cfg)
    dx, dy = shift
    for f in frames:
        a = Pose2D(f.odom_first.x + dx, f.odom_first.y + dy, f.odom_first.yaw)
        b = Pose2D(f.odom_last.x + dx, f.odom_last.y + dy, f.odom_last.yaw)
        mapper.process(f.scan, f.motor_angles, a, b)
    mapper.integrate()
    return mapper.global_map


@pytest.mark.parametrize("shift", [(5e5, 4e6), (-612_345.65, 7_654_321.05)])
def test_utm_sized_coordinates_map_as_the_origin_does_shifted(shift):
    """The same 20 s of a drive, its odometry once at the origin and once moved by a UTM-sized
    whole number of 5 cm cells: the same occupancy, cell for cell, shifted."""
    cfg = Config.from_dict({"sensor": {"mount_z": 0.35}, "global_map": {
        "map_resolution": 0.05, "base_height": 0.1, "integrate_every": 0.0}})
    scene, path, _ = _corridor(3, length=20.0)
    sim = Simulation(scene, cfg, path, sensor=URG04LX(noise=0.01), seed=3)
    frames = list(sim.frames(20.0))
    here = _run(cfg, frames, (0.0, 0.0))
    there = _run(cfg, frames, shift)
    r = 0.05
    di, dj = round(shift[1] / r), round(shift[0] / r)
    box = here.extent
    moved = CellBox(box.row0 + di, box.col0 + dj, box.rows, box.cols, r)
    a, b = here.occupancy(box), there.occupancy(moved)
    assert (a == 100).sum() > 200 and (a == 0).sum() > 2000
    assert np.array_equal(a, b), f"{int((a != b).sum())} of {a.size} cells differ"
    assert there.extent == moved



@pytest.mark.parametrize("seed", [1, 3])
def test_a_clock_started_hours_ago_maps_as_one_started_at_zero(seed):
    """A robot switched on long ago: 30 s of the office loop (a person walks through and
    leaves, the sweep at the dissertation's speed), stamped from 0 and from later clocks —
    6 540 s (the global map's 0.1 s stamp ticks wrap 13.6 s into the run), two wraps on, a
    Unix time, a Unix time whose ticks wrap within the run (offsets in whole half seconds, so
    that the 0.1 s global and 0.25 s window ticks fall alike). Every obstacle memory, wedge,
    window horizon and refresh compares stamps: the floor layer and the occupancy come out
    the same, cell for cell."""
    cfg = office_robot_config()
    world = office(seed)
    sim = Simulation(world.scene, cfg, world.path, sensor=URG04LX(noise=0.01), seed=seed)
    frames = list(sim.frames(30.0))

    def run(offset):
        mapper = Mapper(cfg, integrate_every=0.5)
        for f in frames:
            scan = dataclasses.replace(f.scan, stamp=f.scan.stamp + offset)
            mapper.process(scan, f.motor_angles, f.odom_first, f.odom_last)
        mapper.integrate()
        return mapper.global_map

    base = run(0.0)
    box = base.extent
    occ, floor = base.occupancy(box), base.layer("floor_mm", box)
    assert (occ == 100).sum() > 100 and (occ == 0).sum() > 1000
    # 6553.6 s of ticks wrap at 6553.6 s, 19 660.8 s and 1 700 003 840 s: within the run
    for offset in (6540.0, 19648.5, 1.7e9, 1_700_003_825.0):
        g = run(offset)
        assert g.extent == box, offset
        assert np.array_equal(g.layer("floor_mm", box), floor), offset
        other = g.occupancy(box)
        assert np.array_equal(other, occ), f"{offset}: {int((other != occ).sum())} cells differ"

def test_a_100_m_map_at_5_cm_exports_within_its_tiles_and_one_image(tmp_path):
    """A 100 m × 100 m map at 5 cm (2 000 × 2 000 cells, 4 096 tiles, 25 MB of layers): the
    map-server export holds one band of rows and the 4 MB image at a time — far less than a
    dense copy of the map's layers (24 MB) or its occupancy (4 MB per layer) would need."""
    import tracemalloc

    from baywindow import GlobalElevationMap, GlobalMapConfig

    g = GlobalElevationMap(GlobalMapConfig(map_resolution=0.05))
    rng = np.random.default_rng(0)
    for r0 in range(-1000, 1000, 250):  # write the map in bands, floor free with obstacles
        band = np.zeros((250, 2000), dtype=np.int16)
        band[rng.random(band.shape) < 0.05] = 500
        band[rng.random(band.shape) < 0.2] = -32768
        g.write_layer("floor_mm", band, CellBox(r0, -1000, 250, 2000, 0.05))
    assert g.tiles == 64 * 64 and g.extent.shape == (2000, 2000)
    tracemalloc.start()
    base = tracemalloc.get_traced_memory()[0]
    pgm, _yml = export_map_server(g, tmp_path / "big")
    peak = tracemalloc.get_traced_memory()[1] - base
    tracemalloc.stop()
    image = 2000 * 2000
    assert pgm.stat().st_size > image
    # the image, its flipped bytes for the file, and one band's working arrays (256 rows)
    assert peak < 2 * image + 256 * 2000 * 40, peak
    head = pgm.read_bytes().split(maxsplit=4)
    img = np.frombuffer(head[4][-image:], dtype=np.uint8).reshape(2000, 2000)[::-1]
    occ = g.occupancy(CellBox(-1000, -1000, 2000, 2000, 0.05))
    assert np.array_equal(img == 0, occ == 100) and np.array_equal(img == 254, occ == 0)


def test_the_long_drives_scoring_uses_what_its_scan_planes_swept():
    """The long drive's first 20 s are scored against the azimuths its scan planes swept, as
    the office is: the cells beside the path the planes passed are mostly free, few obstacle
    cells are free, and a run with its planes scored against every azimuth within the sweep's
    limits (the old reference) counts more cells as seen."""
    from baywindow.sim import navscore
    from baywindow.sim.longdrive import run_long_drive

    seen = {}
    real = navscore.nav_score

    def spy(occ, grid, scene, **kw):
        out = real(occ, grid, scene, **kw)
        planes = kw.pop("planes")
        seen["planes"] = planes
        seen["old"] = real(occ, grid, scene, **kw)
        return out

    navscore.nav_score = spy
    try:
        r = run_long_drive(duration=20.0)
    finally:
        navscore.nav_score = real
    assert seen["planes"].shape == (r["scans"], 5)
    assert r["free_recall"] > 0.7 and r["false_free"] < 0.05
    # the old line of sight counts cells at the sweep's limits the sensor never pointed at
    assert seen["old"]["free_recall"] < r["free_recall"]
