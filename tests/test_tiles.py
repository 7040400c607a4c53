"""The unbounded global map (issue 13): tiles against a plain dense model, anywhere in the plane
(negative indices, tile seams, UTM-sized coordinates), the optional bound, position queries and
bad input."""

import math
import warnings

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

import reference as ref
from baywindow import Config, GlobalElevationMap, GlobalMapConfig, Pose2D, SlidingBayWindowMap
from baywindow.grids import _kernels as K
from baywindow.grids.tiles import TILE, TILE_SHIFT, CellBox

UNK = K.UNKNOWN_MM


def _tiles_touched(rows, cols):
    """The tile keys of global cells ``(rows, cols)`` (arrays), as a set."""
    return set(zip((np.asarray(rows) >> TILE_SHIFT).tolist(),
                   (np.asarray(cols) >> TILE_SHIFT).tolist(), strict=True))


@given(st.integers(0, 2**32 - 1), st.sampled_from([0.05, 0.1, 0.2]),
       st.sampled_from([0, -3_000_000, 80_000_000]))
@settings(max_examples=40, deadline=None)
def test_layers_read_back_what_was_written_against_a_dense_model(seed, res, far):
    """Random writes of boxes anywhere (across tile seams, negative indices, 10⁷ cells out), read
    back over other random boxes, against one plain dense array; a tile exists exactly where a
    write left a known cell or a stamp."""
    rng = np.random.default_rng(seed)
    g = GlobalElevationMap(GlobalMapConfig(map_resolution=res))
    base = far + int(rng.integers(-100, 100))
    n = 160
    model = {name: np.full((n, n), UNK if name != "stamp" else 0,
                           dtype=np.uint16 if name == "stamp" else np.int16)
             for name in ("floor_mm", "ceiling_mm", "stamp")}
    ever = set()
    for _ in range(12):
        r0, c0 = rng.integers(0, n - 1, 2)
        h, w = rng.integers(1, n - max(r0, c0), 2)
        box = CellBox(base + int(r0), base - 40 + int(c0), int(h), int(w), res)
        for name in ("floor_mm", "ceiling_mm", "stamp"):
            if rng.random() < 0.5:
                continue
            if name == "stamp":
                v = rng.integers(0, 65535, (h, w)).astype(np.uint16)
                v[rng.random((h, w)) < 0.7] = 0
            else:
                v = rng.integers(-32768, 3000, (h, w)).astype(np.int16)
                v[rng.random((h, w)) < 0.5] = UNK
            g.write_layer(name, v, box)
            model[name][r0:r0 + h, c0:c0 + w] = v
            sl = np.s_[r0:r0 + h, c0:c0 + w]
            held = ((model["floor_mm"][sl] != UNK) | (model["ceiling_mm"][sl] != UNK)
                    | (model["stamp"][sl] != 0))
            rr, cc = np.nonzero(held)
            ever |= _tiles_touched(base + r0 + rr, base - 40 + c0 + cc)
    assert g.tiles == len(ever)
    assert g.nbytes == len(ever) * TILE * TILE * 10
    for _ in range(6):
        r0, c0 = rng.integers(0, n - 1, 2)
        h, w = rng.integers(1, n - max(r0, c0), 2)
        box = CellBox(base + int(r0), base - 40 + int(c0), int(h), int(w), res)
        for name in ("floor_mm", "ceiling_mm", "stamp"):
            assert np.array_equal(g.layer(name, box), model[name][r0:r0 + h, c0:c0 + w])
    known = (model["floor_mm"] != UNK) | (model["ceiling_mm"] != UNK)
    if known.any():
        rr, cc = np.nonzero(known)
        ext = g.extent
        assert (ext.row0, ext.col0) == (base + rr.min(), base - 40 + cc.min())
        assert ext.shape == (rr.max() - rr.min() + 1, cc.max() - cc.min() + 1)


@given(st.integers(0, 2**32 - 1), st.integers(1, 4000), st.booleans(),
       st.sampled_from([(0.0, 0.0), (-37.3, 12.9), (5e5, 4e6)]))
@example(693, 3003, True, (0.0, 0.0))
@settings(max_examples=40, deadline=None)
def test_assigning_readings_anywhere_matches_the_dense_twin(seed, n, overwrite, where):
    """Readings over a 30 m × 20 m area around a random place (several tiles, seams, negative
    indices, UTM-sized coordinates) give, cell for cell, what the numpy twin gives on one dense
    grid over the same area; in two calls as in one."""
    rng = np.random.default_rng(seed)
    res = 0.2
    cfg = GlobalMapConfig(map_resolution=res)
    g = GlobalElevationMap(cfg)
    cx, cy = where[0] + rng.uniform(-5, 5), where[1] + rng.uniform(-5, 5)
    pts = np.column_stack([cx + rng.uniform(-15, 15, n), cy + rng.uniform(-10, 10, n),
                           rng.uniform(-0.5, 2.5, n)])
    pts[rng.random(n) < 0.02] = np.nan
    half = n // 2
    g.assign_points(pts[:half], overwrite=overwrite)
    g.assign_points(pts[half:], overwrite=overwrite)
    box = CellBox.around(cx - 15.5, cy - 10.5, cx + 15.5, cy + 10.5, res)
    exp_f, exp_c = ref.global_assign(pts[:half], box.shape, box.x0, box.y0, res, 1.0, 2.0,
                                     overwrite=overwrite, obstacle_threshold=0.1, drop_below=0.1)
    # a tile is kept where something was seen: with overwrite, the second call may forget
    # every cell of a tile the first one filled (hypothesis found it: seed 693, n 3003)
    first = (exp_f != UNK) | (exp_c != UNK)
    exp_f, exp_c = ref.global_assign(pts[half:], box.shape, box.x0, box.y0, res, 1.0, 2.0,
                                     exp_f, exp_c, overwrite, 0.1, 0.1)
    assert np.array_equal(g.layer("floor_mm", box), exp_f)
    assert np.array_equal(g.layer("ceiling_mm", box), exp_c)
    known = first | (exp_f != UNK) | (exp_c != UNK)
    rr, cc = np.nonzero(known)
    assert g.tiles == len(_tiles_touched(box.row0 + rr, box.col0 + cc))


@pytest.mark.parametrize("seed", range(4))
def test_readings_at_places_far_apart_are_all_kept_and_the_directory_stays_small(seed):
    """One map, readings in turn at five places kilometres apart (the tile directory cannot
    span them all, so some are found through the map's index) and again near the first: each
    place holds, cell for cell, what the twin gives for its readings alone; the directory never
    holds more than its fixed slots or sixteen per tile (and per tile of a
    call's box)."""
    from baywindow.grids import global_map as gm

    rng = np.random.default_rng(seed)
    res = 0.1
    g = GlobalElevationMap(GlobalMapConfig(map_resolution=res))
    places = [(rng.uniform(-50, 50), rng.uniform(-50, 50))]
    places += [(rng.uniform(-3e4, 3e4), rng.uniform(-3e4, 3e4)) for _ in range(4)]
    readings = {k: [] for k in range(len(places))}
    for step in range(3 * len(places)):
        k = step % len(places) if step < 2 * len(places) else 0
        cx, cy = places[k]
        n = int(rng.integers(50, 800))
        pts = np.column_stack([cx + rng.uniform(-6, 6, n), cy + rng.uniform(-6, 6, n),
                               rng.uniform(-0.5, 2.5, n)])
        g.assign_points(pts)
        readings[k].append(pts)
        # a 12 m box at 10 cm reaches 5 × 5 tiles at most
        assert g._dir.size <= max(gm._DIR_MIN_SLOTS, gm._DIR_PER_TILE * (g.tiles + 25))
    touched = set()
    for k, (cx, cy) in enumerate(places):
        box = CellBox.around(cx - 6.5, cy - 6.5, cx + 6.5, cy + 6.5, res)
        exp_f = exp_c = None
        for pts in readings[k]:
            exp_f, exp_c = ref.global_assign(pts, box.shape, box.x0, box.y0, res, 1.0, 2.0,
                                             exp_f, exp_c, False, 0.1, 0.1)
        assert np.array_equal(g.layer("floor_mm", box), exp_f), k
        assert np.array_equal(g.layer("ceiling_mm", box), exp_c), k
        rr, cc = np.nonzero((exp_f != UNK) | (exp_c != UNK))
        touched |= _tiles_touched(box.row0 + rr, box.col0 + cc)
    assert g.tiles == len(touched)


def _random_map(rng, clearing):
    g = GlobalElevationMap(GlobalMapConfig(map_resolution=0.1, clearing=clearing))
    box = CellBox(int(rng.integers(-200, 200)), int(rng.integers(-200, 200)), 70, 90, 0.1)
    f = rng.choice(np.array([UNK, 0, 0, 0, 500, -400, 50], dtype=np.int16), box.shape)
    f[rng.random(box.shape) < 0.3] = UNK
    g.write_layer("floor_mm", f, box)
    # hits in both halves (the edge guard reads the high half: the squares rays crossed)
    h = rng.integers(0, 1 << 32, box.shape, dtype=np.uint64).astype(np.uint32)
    h[rng.random(box.shape) < 0.3] = 0
    g.write_layer("hits", h, box)
    return g, box


@pytest.mark.parametrize("clearing", ["rays", "window"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_occupancy_at_positions_agrees_with_the_grid_over_any_box(clearing, seed):
    """The vectorised position query gives what the dense grid gives (the one-cell comb bridge
    included), at random positions inside cells, and over boxes that cut the map anywhere (the
    bridge looks across the box's edge)."""
    rng = np.random.default_rng(seed)
    g, box = _random_map(rng, clearing)
    whole = g.occupancy(box.grow(5))
    xy = np.column_stack([rng.uniform(box.x0 - 0.3, box.x0 + 0.1 * box.cols + 0.3, 3000),
                          rng.uniform(box.y0 - 0.3, box.y0 + 0.1 * box.rows + 0.3, 3000)])
    at = g.occupancy_at(xy)
    big = box.grow(5)
    idx = [big.index_of(x, y) for x, y in xy]
    assert np.array_equal(at, [whole[r, c] for r, c in idx])
    for _ in range(5):
        r0, c0 = rng.integers(0, 60, 2)
        sub = CellBox(box.row0 + int(r0), box.col0 + int(c0), 9, 13, 0.1)
        part = g.occupancy(sub)
        assert np.array_equal(part, whole[r0 + 5:r0 + 14, c0 + 5:c0 + 18])
    assert set(np.unique(whole)) <= {-1, 0, 100}
    assert (whole == 0).any() and (whole == 100).any() and (whole == -1).any()


def test_a_configured_bound_counts_and_warns_about_readings_beyond_it_once():
    cfg = GlobalMapConfig(map_resolution=0.2, width=20.0, length=10.0)
    g = GlobalElevationMap(cfg)
    pts = np.array([[9.9, 0.0, 0.5], [10.2, 0.0, 0.5], [0.0, 5.2, 0.5], [0.0, -4.9, 0.5],
                    [np.nan, 0.0, 0.5]])
    with pytest.warns(RuntimeWarning, match="beyond the configured bound"):
        assert g.assign_points(pts) == 2
    assert g.outside == 2
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        g.assign_points(pts)
    assert g.outside == 4
    assert g.extent == CellBox(-25, -50, 51, 101, 0.2)
    assert g.cell_of(10.2, 0.0) is None and g.cell_of(9.9, 0.0) == (0, 50)
    occ = g.occupancy()
    assert occ.shape == (51, 101) and (occ == 100).sum() == 2
    assert g.occupancy_at([[10.2, 0.0], [9.9, 0.0]]).tolist() == [-1, 100]
    unbounded = GlobalElevationMap(GlobalMapConfig(map_resolution=0.2))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert unbounded.assign_points(pts) == 4
    assert unbounded.outside == 0


def test_a_bound_needs_both_sides():
    from baywindow import ConfigError

    with pytest.raises(ConfigError, match="length"):
        GlobalMapConfig(width=20.0)
    with pytest.raises(ConfigError, match="width"):
        GlobalMapConfig.from_dict({"width": -1.0, "length": 3.0})
    assert GlobalMapConfig.from_dict({"width": None, "length": None}).width is None


def _state(g):
    return (g.tiles, g.layer("floor_mm", CellBox(-60, -60, 120, 120, g.resolution)).tobytes(),
            g.layer("ceiling_mm", CellBox(-60, -60, 120, 120, g.resolution)).tobytes(),
            g.layer("stamp", CellBox(-60, -60, 120, 120, g.resolution)).tobytes(), g.outside)


@pytest.mark.parametrize("bad", [(float("nan"), 0.0, 0.0), (0.0, float("inf"), 0.0),
                                 (0.0, 0.0, float("nan")), (2e8, 0.0, 0.0), (0.0, -1.5e8, 0.0)])
def test_a_bad_pose_is_refused_and_the_maps_are_unchanged(bad):
    """NaN, infinite or absurd (beyond 10⁸ m) poses: a clear error naming it, and nothing
    changes, in the global map's calls and in the Mapper's."""
    from baywindow import Mapper
    from baywindow.sim.scene import Scene
    from baywindow.sim.simulator import Path, Simulation

    if any(not math.isfinite(v) for v in bad):
        with pytest.raises(ValueError, match="finite"):
            Pose2D(*bad)
        return
    pose = Pose2D(*bad)
    cfg = Config.default()
    scene = Scene(np.array([(2.0, -1.0, 0.0, 2.3, 1.0, 0.5)]))
    sim = Simulation(scene, cfg, Path([("forward", 0.3)], speed=0.3))
    mapper = Mapper(cfg, integrate_every=0.0)
    frames = list(sim.frames(2.0))
    for f in frames[:-1]:
        mapper.process(f.scan, f.motor_angles, f.odom_first, f.odom_last)
    g = mapper.global_map
    before = _state(g)
    local_before = mapper.local.elevation_layer.copy()
    with pytest.raises(ValueError, match="from the map's origin"):
        g.integrate(mapper.local, pose)
    with pytest.raises(ValueError, match="from the map's origin"):
        g.clear_scan(mapper.last_points, pose, (0.0, 0.0, 0.0), 0.0)
    f = frames[-1]
    with pytest.raises(ValueError, match="from the map's origin"):
        mapper.process(f.scan, f.motor_angles, f.odom_first, pose)
    with pytest.raises(ValueError, match="from the map's origin"):
        mapper.process(f.scan, f.motor_angles, pose, f.odom_last)
    with pytest.raises(ValueError, match="from the map's origin"):
        mapper.process(f.scan, f.motor_angles, f.odom_first, f.odom_last, map_pose=pose)
    with pytest.raises(ValueError, match="from the map's origin"):
        mapper.correct(pose)
    assert _state(g) == before
    assert np.array_equal(mapper.local.elevation_layer, local_before, equal_nan=True)
    assert mapper.process(f.scan, f.motor_angles, f.odom_first, f.odom_last) >= 0


def test_integrating_a_window_anywhere_allocates_only_what_it_touches():
    """A window's readings far out (UTM-sized) take the few tiles under them, not a square
    from the origin."""
    bay = SlidingBayWindowMap(Config.default().local_map)
    xs, zs = np.meshgrid(np.linspace(2.0, 4.0, 40), np.linspace(0.0, 0.8, 20))
    bay.insert(np.column_stack([xs.ravel(), np.zeros(xs.size), zs.ravel()]))
    g = GlobalElevationMap(GlobalMapConfig(map_resolution=0.05))
    g.integrate(bay, Pose2D(512_345.6, 4_012_345.6, 0.3))
    assert 1 <= g.tiles <= 6
    ext = g.extent
    assert abs(ext.x0 - 512_345.6) < 6 and abs(ext.y0 - 4_012_345.6) < 6
    assert (g.occupancy() == 100).any()


def test_a_boxs_tile_span_counts_the_tiles_its_cells_fall_in():
    """Tiles are 32 × 32 cells from index 0 (negative indices in tiles −1, −2, …): by hand."""
    assert CellBox(0, 0, 32, 32, 0.1).tile_span == (1, 1)
    assert CellBox(0, 0, 33, 32, 0.1).tile_span == (2, 1)
    assert CellBox(-1, 31, 2, 2, 0.1).tile_span == (2, 2)   # rows −1, 0; columns 31, 32
    assert CellBox(-50, -50, 101, 101, 0.2).tile_span == (4, 4)  # the 20 m square at 20 cm
    assert CellBox(5, 5, 0, 3, 0.1).tile_span == (0, 0)
