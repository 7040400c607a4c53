"""Behaviour at edges no test looked at before session 13's mutation hunt: each test here was
written for a plausible bug (a mutant in ``benchmarks/mutation.py``) that every other behaviour
test let through — a diagonal gap between obstacles, a correction away from odometry's origin,
a map-server pair with ``negate`` or another resolution, a sub-box's origin, a non-square
version-2 file, the count of readings beyond a bound across files and merges, a merge at a
recording's last tick, a wedge across ±π, the omni map's integration with ray clearing."""

import json
import math

import numpy as np
import pytest
import yaml

from baywindow import Config, GlobalElevationMap, GlobalMapConfig, Mapper, Pose2D
from baywindow.grids.merge import merge_maps
from baywindow.grids.tiles import CellBox
from baywindow.io import (
    export_map_server,
    load_map,
    maps_equal,
    read_map_server,
    save_map,
    write_map_server,
)
from baywindow.sim.experiments import office_robot_config
from baywindow.sim.scene import Scene, _walls
from baywindow.sim.simulator import URG04LX, Path, Simulation

UNKNOWN_MM = -32768


def _grid(values, res=0.2):
    """A global map holding ``values`` (floor mm) in the cells of rows 0.., columns 0..."""
    g = GlobalElevationMap(Config().global_map)
    f = np.array(values, dtype=np.int16)
    box = CellBox(0, 0, f.shape[0], f.shape[1], g.resolution)
    g.write_layer("floor_mm", f, box)
    return g, box


# --------------------------------------------------------------------------- the occupancy
def test_a_floor_at_the_obstacle_threshold_is_free_as_the_fans_read_it():
    """``obstacle_threshold`` is the height an obstacle must exceed: a floor of 99 or 100 mm
    reads free, 101 mm occupied — and a floor reading of exactly 0.1 m in a seen cell stays
    free (the fans' kernels compare the same way)."""
    g, box = _grid(np.zeros((9, 11)))
    f = g.layer("floor_mm", box)
    f[4, 2], f[4, 5], f[4, 8] = 99, 100, 101
    g.write_layer("floor_mm", f, box)
    occ = g.occupancy(box)
    assert (occ[4, 2], occ[4, 5], occ[4, 8]) == (0, 0, 100)
    assert g.config.obstacle_threshold == pytest.approx(0.1)
    g.assign_points(np.array([[2 * g.resolution, 2 * g.resolution, 0.1]]), stamp=1.0)
    assert g.occupancy(box)[2, 2] == 0


@pytest.mark.parametrize("pair", [((2, 1), (2, 3)), ((1, 2), (3, 2)), ((1, 1), (3, 3)),
                                  ((1, 3), (3, 1))])
def test_a_lone_unknown_cell_between_two_free_ones_is_bridged_along_every_pair(pair):
    """The comb a sweep leaves: an unknown cell whose two opposite neighbours — across, or
    along either diagonal — are free, with nothing occupied around, reads free, whichever way
    the planes ran."""
    f = np.full((5, 5), UNKNOWN_MM)
    f[pair[0]], f[pair[1]] = 0, 0
    g, box = _grid(f)
    assert g.occupancy(box)[2, 2] == 0


@pytest.mark.parametrize("pair", [((3, 3), (5, 5)), ((3, 5), (5, 3)), ((4, 3), (4, 5))])
def test_a_one_cell_gap_between_two_obstacles_is_never_free(pair):
    """Inside seen floor, a free cell between two obstacles at opposite corners (either
    diagonal) or opposite sides is too narrow to drive through: unknown, not free."""
    f = np.zeros((9, 9))
    f[pair[0]], f[pair[1]] = 400, 400
    g, box = _grid(f)
    occ = g.occupancy(box)
    assert occ[4, 4] == -1
    assert occ[4, 1] == 0 and occ[1, 4] == 0  # the floor away from them stays free


# --------------------------------------------------------------------------- pose corrections
def _room():
    """A room with a box 2 m ahead of the origin."""
    boxes = _walls(-1.5, -3.0, 9.0, 3.0, 2.4)
    boxes.append((2.0, -0.3, 0.0, 2.4, 0.3, 0.8))
    return Scene(np.array(boxes), name="room")


def _room_frames(seconds):
    """The room; the office robot drives 10 cm forward, noise-free."""
    cfg = office_robot_config()
    sim = Simulation(_room(), cfg, Path([("forward", 0.1)], speed=0.3, wait=1.0),
                     sensor=URG04LX(noise=0.0), seed=0)
    return cfg, list(sim.frames(seconds))


def test_a_correction_puts_the_robot_where_the_localiser_says_wherever_odometry_is():
    """Odometry far from its origin and turned (odom = (1, 2, 0.7) ∘ the drive): after
    ``correct(target)`` the robot's map pose is the target."""
    cfg, frames = _room_frames(1.0)
    m = Mapper(cfg)
    off = Pose2D(1.0, 2.0, 0.7)
    for f in frames:
        m.process(f.scan, f.motor_angles, off.compose(f.odom_first), off.compose(f.odom_last))
    target = Pose2D(3.0, -1.0, 0.2)
    m.correct(target)
    p = m.map_pose
    assert (p.x, p.y, p.yaw) == pytest.approx((3.0, -1.0, 0.2), abs=1e-9)


def test_the_window_is_folded_in_where_it_was_seen_before_a_jump_moves_the_map():
    """A Mapper that has not integrated since its first scan; a correction of 1 m sideways
    re-anchors it: what the window held is folded in at the old transform (the box 2 m ahead),
    and no copy of it lands 1 m to the side."""
    cfg, frames = _room_frames(3.0)
    m = Mapper(cfg, integrate_every=1e6)
    for f in frames:
        m.process(f.scan, f.motor_angles, f.odom_first, f.odom_last)
    p = m.map_pose
    assert m.correct(Pose2D(p.x, p.y + 1.0, p.yaw)) is True
    g = m.global_map
    r = g.resolution
    here = g.occupancy(CellBox.around(1.9, -0.4, 2.5, 0.4, r))
    there = g.occupancy(CellBox.around(1.9, 0.6, 2.5, 1.4, r))
    assert (here == 100).sum() >= 4
    assert (there == 100).sum() == 0


@pytest.mark.parametrize("about_robot, jump", [(True, False), (False, True)])
def test_a_jump_is_measured_at_the_robot_not_at_odometrys_origin(about_robot, jump):
    """100 m from where its odometry started, the localiser turns the robot's heading by 1°:
    about the robot, a routine correction (the window kept); about odom's origin, the robot
    moves 1.7 m: a jump (the window emptied, re-anchored)."""
    cfg, frames = _room_frames(1.0)
    m = Mapper(cfg)
    shift = Pose2D(100.0, 0.0, 0.0)
    for f in frames:
        m.process(f.scan, f.motor_angles, shift.compose(f.odom_first), shift.compose(f.odom_last))
    p = m.map_pose
    d = math.radians(1.0)
    target = Pose2D(p.x, p.y, p.yaw + d) if about_robot else Pose2D(0.0, 0.0, d).compose(p)
    readings = m.local.read_count
    assert readings > 0
    assert m.correct(target) is jump
    assert (m.local.read_count == 0) is jump


# --------------------------------------------------------------------------- files
def test_a_negated_map_server_pair_reads_as_the_plain_one(tmp_path):
    """The same occupancy written as a plain pair and as a ``negate: 1`` pair (the image's
    grey levels inverted) reads back the same."""
    occ = np.array([[-1, 0, 100], [0, 0, 100]], dtype=np.int8)
    pgm, yml = write_map_server(occ, 0.2, (-0.1, -0.1), tmp_path / "neg")
    raw = pgm.read_bytes()
    head = b"P5\n3 2\n255\n"
    assert raw.startswith(head)
    pgm.write_bytes(head + bytes(255 - v for v in raw[len(head):]))
    meta = yaml.safe_load(yml.read_text())
    meta["negate"] = 1
    yml.write_text(yaml.safe_dump(meta))
    _p, plain = write_map_server(occ, 0.2, (-0.1, -0.1), tmp_path / "plain")
    box = CellBox(0, 0, 2, 3, 0.2)
    neg_map, plain_map = read_map_server(yml), read_map_server(plain)
    assert neg_map.layer("floor_mm", box).tolist() == plain_map.layer("floor_mm", box).tolist()
    assert neg_map.occupancy(box).tolist() == plain_map.occupancy(box).tolist()
    # (the occupancy's edge guard turns the free cells beside both kinds unknown)
    assert plain_map.occupancy(box).tolist() == [[-1, -1, 100], [0, -1, 100]]


def test_a_map_server_pair_of_another_resolution_reads_at_its_own(tmp_path):
    """A 5 cm map exported and read back with the default configuration (20 cm cells): the
    pair's resolution wins, and the occupancy comes back cell for cell."""
    g = GlobalElevationMap(GlobalMapConfig(map_resolution=0.05))
    box = CellBox(0, 0, 2, 3, 0.05)
    g.write_layer("floor_mm", np.array([[0, 0, 500], [UNKNOWN_MM, 0, 500]], dtype=np.int16), box)
    _pgm, yml = export_map_server(g, tmp_path / "fine")
    back = read_map_server(yml)
    assert back.resolution == pytest.approx(0.05)
    assert back.occupancy(box).tolist() == g.occupancy(box).tolist()


def test_a_sub_box_exports_with_its_own_origin(tmp_path):
    """Exporting part of the map (``box``, the CLI's ``--box``): the YAML's origin is that
    box's lower-left corner, so nav2 puts the image where its cells are."""
    g = GlobalElevationMap(GlobalMapConfig(map_resolution=0.1))
    whole = CellBox(-10, -10, 40, 40, 0.1)
    f = np.zeros(whole.shape, dtype=np.int16)
    f[25, 30] = 400  # the cell at x = 2.0, y = 1.5
    g.write_layer("floor_mm", f, whole)
    sub = CellBox(10, 15, 10, 10, 0.1)
    _pgm, yml = export_map_server(g, tmp_path / "sub", sub)
    origin = yaml.safe_load(yml.read_text())["origin"]
    assert origin[:2] == pytest.approx([sub.x0 - 0.05, sub.y0 - 0.05])
    back = read_map_server(yml)
    assert back.occupancy_at(np.array([[2.0, 1.5]]))[0] == 100


def test_a_version_2_file_of_a_grid_longer_than_wide_loads(tmp_path):
    """A version-2 file (a fixed grid centred on the origin) of 20 m × 10 m: it loads, and the
    obstacle at (6, −3) m is where it was."""
    cfg = GlobalMapConfig(width=20.0, length=10.0)
    rows, cols = 51, 101
    floor = np.full((rows, cols), UNKNOWN_MM, dtype=np.int16)
    floor[10, 80] = 500  # x = (80 − 50)·0.2 = 6 m, y = (10 − 25)·0.2 = −3 m
    meta = {"format": "baywindow-map", "version": 2, "kind": "GlobalElevationMap",
            "config": {"global_map": cfg.to_dict()}, "state": {}}
    p = tmp_path / "v2.npz"
    np.savez_compressed(p, meta=np.array(json.dumps(meta)), floor_mm=floor,
                        ceiling_mm=np.full((rows, cols), UNKNOWN_MM, dtype=np.int16),
                        stamp=np.zeros((rows, cols), dtype=np.uint16))
    g = load_map(p)
    assert g.occupancy_at(np.array([[6.0, -3.0], [-6.0, 3.0]])).tolist() == [100, -1]


def _bounded_with_outside(points):
    g = GlobalElevationMap(GlobalMapConfig(width=20.0, length=20.0))
    with pytest.warns(RuntimeWarning, match="beyond the configured bound"):
        g.assign_points(np.array(points, dtype=float), stamp=1.0)
    return g


def test_readings_beyond_the_bound_are_counted_through_a_file_and_a_merge(tmp_path):
    """A bounded map counts the readings it could not keep (``outside``): the count survives
    saving and loading, and a merge of two maps holds the sum of theirs."""
    a = _bounded_with_outside([[50.0, 0.0, 0.5], [51.0, 0.0, 0.5], [1.0, 1.0, 0.5]])
    b = _bounded_with_outside([[60.0, 0.0, 0.5], [61.0, 0.0, 0.5], [62.0, 0.0, 0.5],
                               [2.0, 1.0, 0.5]])
    assert (a.outside, b.outside) == (2, 3)
    back = load_map(save_map(a, tmp_path / "a.npz"))
    assert back.outside == 2 and maps_equal(a, back)
    assert merge_maps([(a, 1.0), (b, 2.0)]).outside == 5


@pytest.mark.parametrize("ends", [(0.2, 0.3), (12.2, 12.3), (1.7e9 + 12.2, 1.7e9 + 12.3)])
def test_the_newer_floor_wins_a_merge_when_it_was_read_at_the_recordings_last_scan(ends):
    """Two recordings of one cell, the later one's reading taken at its very last scan (a
    time whose tenths are not exact in binary): the merge keeps the later floor."""
    cfg = Config().global_map
    old, new = GlobalElevationMap(cfg), GlobalElevationMap(cfg)
    old.assign_points(np.array([[1.0, 1.0, 0.6]]), stamp=ends[0])
    new.assign_points(np.array([[1.0, 1.0, 0.3]]), stamp=ends[1])
    m = merge_maps([(old, ends[0]), (new, ends[1])])
    box = CellBox.around(1.0, 1.0, 1.0, 1.0, cfg.map_resolution)
    assert m.layer("floor", box)[0, 0] == pytest.approx(0.3, abs=1e-3)


# --------------------------------------------------------------------------- clearing
def test_two_planes_either_side_of_the_yaws_wrap_fill_the_wedge_between_them():
    """A robot facing −x, its wrapped yaw flipping from π − 0.047 to −π + 0.047 between two
    scans (5.4° apart): the wedge between the planes is filled as it is facing +x."""
    cfg = Config.from_dict({"global_map": {"map_resolution": 0.1, "width": 10.0,
                                           "length": 10.0}}).global_map
    out = {}
    for name, yaws, mid in (("across ±π", (math.pi - 0.047, -math.pi + 0.047), math.pi),
                            ("at 0", (-0.047, 0.047), 0.0)):
        g = GlobalElevationMap(cfg)
        for k, yaw in enumerate(yaws):
            pts = np.array([(q, 0.0, 0.0) for q in np.arange(0.02, 3.5, 0.05)])
            g.clear_scan(pts, Pose2D(0.0, 0.0, yaw), (0.0, 0.0, 0.45), 0.0, stamp=1.0 + 0.1 * k)
        q = np.array([[d * math.cos(mid), d * math.sin(mid)] for d in (1.5, 2.5, 3.3)])
        out[name] = g.occupancy_at(q).tolist()
    assert out["at 0"] == [0, 0, 0]
    assert out["across ±π"] == out["at 0"]


def test_the_omni_maps_integration_keeps_what_the_fans_cleared():
    """The omni variant with the default ray clearing, 6 s in a room: folding the horizontal
    grids in must not take back the free space the scans' fans showed — the map integrated
    as it goes holds as many free cells as the fans alone cleared, give or take the cells
    the readings mark."""
    cfg = office_robot_config(motor={"mode": "OMNI"})
    sim = Simulation(_room(), cfg, Path([("forward", 1.0)], speed=0.3, wait=1.0),
                     sensor=URG04LX(noise=0.01), seed=0)
    frames = list(sim.frames(6.0))
    counts = []
    for every in (0.5, 1e6):
        m = Mapper(cfg, integrate_every=every)
        assert m.omni and m.rays
        for f in frames:
            m.process(f.scan, f.motor_angles, f.odom_first, f.odom_last)
        counts.append(int((m.global_map.occupancy() == 0).sum()))
    integrated, fans_only = counts
    assert fans_only > 1000
    assert integrated >= 0.95 * fans_only, counts


def test_a_map_file_keeps_every_part_of_its_name(tmp_path):
    """``save_map`` adds ``.npz`` to a name that has another suffix rather than replacing it:
    two days' maps named by their dates stay two files."""
    a = GlobalElevationMap(Config().global_map)
    a.assign_points(np.array([[1.0, 1.0, 0.5]]), stamp=1.0)
    b = GlobalElevationMap(Config().global_map)
    b.assign_points(np.array([[2.0, 1.0, 0.5]]), stamp=1.0)
    pa = save_map(a, tmp_path / "office.2026-12-24")
    pb = save_map(b, tmp_path / "office.2026-12-25")
    assert (pa.name, pb.name) == ("office.2026-12-24.npz", "office.2026-12-25.npz")
    assert maps_equal(load_map(pa), a) and maps_equal(load_map(pb), b)
    assert save_map(a, tmp_path / "plain").name == "plain.npz"
    assert save_map(a, tmp_path / "kept.npz").name == "kept.npz"


# --------------------------------------------------------------------------- the window
def test_readings_the_window_forgets_by_age_take_their_floor_reach_with_them():
    """With ``floor_max_z`` the window keeps each column's farthest floor reading (for the
    window's field of view); ``clear_older_than`` forgetting every reading forgets those
    reaches too, and a field of view afterwards clears no farther than what is left."""
    from baywindow import SlidingBayWindowMap
    cfg = Config.from_dict({"global_map": {"clearing": "window"}})
    bh = cfg.global_map.base_height
    bay = SlidingBayWindowMap(cfg.local_map, floor_max_z=0.1 - bh)
    X, Y = np.meshgrid(np.arange(0.5, 2.55, 0.05), np.arange(-0.6, 0.61, 0.05))
    bay.insert(np.column_stack([X.ravel(), Y.ravel(), np.full(X.size, -bh)]), stamp=0.0)
    assert bay.floor_reach.max() > 0
    assert bay.clear_older_than(now=10.0, max_age=5.0) > 0
    assert bay.read_count == 0 and bay.floor_reach.max() == 0
    ys = np.arange(-0.6, 0.61, 0.05)
    bay.insert(np.column_stack([np.full(ys.size, 0.8), ys, np.full(ys.size, -bh)]), stamp=10.0)
    g = GlobalElevationMap(cfg.global_map)
    g.integrate(bay, Pose2D(), stamp=10.0)
    box = g.extent
    occ = g.occupancy(box)
    rows, cols = np.nonzero(occ == 0)
    assert rows.size > 0  # the field of view cleared up to the new readings
    reach = np.hypot(box.x0 + cols * g.resolution, box.y0 + rows * g.resolution)
    assert reach.max() <= 0.8 + g.resolution, reach.max()


def test_a_scans_stamp_in_the_window_is_its_nearest_tick():
    """The window stores stamps in 0.25 s ticks: a reading at 0.2 s is stamped 0.25 s (the
    nearest tick, not the one before), and is still within 5 s of 5.1 s."""
    from baywindow import SlidingBayWindowMap
    bay = SlidingBayWindowMap(Config().local_map)
    bay.insert(np.array([[3.0, 0.0, 1.0]]), stamp=0.0)
    bay.insert(np.array([[3.0, 0.5, 1.0]]), stamp=0.2)
    _pts, secs = bay.to_points(return_stamps=True)
    assert sorted(secs.tolist()) == pytest.approx([0.0, 0.25])
    assert bay.clear_older_than(now=5.1, max_age=5.0) == 1  # only the reading at 0 s


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_box_around_positions_holds_the_cells_that_hold_them(seed):
    """``CellBox.around`` and ``cell_of`` bin positions alike, on cell boundaries too (half
    a cell from a centre): the box holds the cells of its corner positions, and no column or
    row more."""
    rng = np.random.default_rng(seed)
    g = GlobalElevationMap(GlobalMapConfig(map_resolution=0.1))
    for _ in range(200):
        lo = np.round(rng.uniform(-5.0, 5.0, 2) * 20) / 20  # on multiples of half a cell
        hi = lo + np.round(rng.uniform(0.0, 2.0, 2) * 20) / 20
        b = CellBox.around(lo[0], lo[1], hi[0], hi[1], 0.1)
        (i0, j0), (i1, j1) = g.cell_of(lo[0], lo[1]), g.cell_of(hi[0], hi[1])
        assert (b.row0, b.col0, b.row0 + b.rows - 1, b.col0 + b.cols - 1) == (i0, j0, i1, j1)
