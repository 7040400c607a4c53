"""The merge of global maps (baywindow.grids.merge): associative, commutative and idempotent on
random tiled maps (negative tile indices, stamps that wrap), equal to a slow cell-by-cell
twin of the documented rule, and equal to mapping one after another where the maps do not
share cells."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from baywindow import Config, GlobalElevationMap
from baywindow.grids import MapState
from baywindow.grids._common import STAMP_TICK
from baywindow.grids.global_map import UNKNOWN_MM
from baywindow.grids.merge import NEVER, MergeError, StampedMap, absolute_ticks, merge_maps
from baywindow.grids.tiles import TILE, CellBox

CFG = Config().global_map
UNK = int(UNKNOWN_MM)


def random_map(rng, n_tiles=None, key_pool=None, cfg=CFG):
    """A global map of random tiles (keys from ``key_pool``, negative ones included), random
    floors (obstacles, free, drops, unknown), ceilings and stamps; some cells empty."""
    pool = key_pool if key_pool is not None else [(a, b) for a in range(-3, 3)
                                                  for b in range(-3, 3)]
    n = int(rng.integers(0, 6)) if n_tiles is None else n_tiles
    pick = rng.choice(len(pool), size=min(n, len(pool)), replace=False)
    keys = np.array([pool[k] for k in sorted(pick)], dtype=np.int64).reshape(-1, 2)
    keys = keys[np.lexsort((keys[:, 1], keys[:, 0]))]
    shape = (keys.shape[0], TILE, TILE)
    # few distinct values so that ties of stamp and of |floor| happen
    floor = rng.choice(np.array([UNK, 0, 0, 120, -120, 300, -450, 80], dtype=np.int16), shape)
    ceiling = rng.choice(np.array([UNK, UNK, 200, 900, 1500], dtype=np.int16), shape)
    stamps = rng.choice(np.array([0, 1, 7, 65535, 40000, 3], dtype=np.uint16), shape)
    # the hits: where fans hit (low half) and where rays crossed the cell free (high half)
    hits = rng.choice(np.array([0, 0, 1, 0x8001, 0xFFFF, 0x10000, 0x10001, 0xFFFF0000],
                               dtype=np.uint32), shape)
    empty = rng.random(shape) < 0.3
    floor[empty], ceiling[empty], stamps[empty], hits[empty] = UNK, UNK, 0, 0
    arrays = {"tile_keys": keys, "floor_tiles": floor, "ceiling_tiles": ceiling,
              "stamp_tiles": stamps}
    u = rng.random()
    if u < 0.6:
        arrays["hit_tiles"] = hits
    elif u < 0.8:  # a state from before the rays' squares were kept: uint16, the hits alone
        arrays["hit_tiles"] = (hits & 0xFFFF).astype(np.uint16)
    # else a state without the optional hit layer (an older file)
    state = MapState(kind="global", config={"global_map": cfg.to_dict()},
                     scalars={"tile": TILE, "outside": int(rng.integers(0, 3))},
                     arrays=arrays)
    return GlobalElevationMap.from_state(state)


def stamped(rng, source):
    end = float(rng.choice([100.0, 6553.5, 6600.0, 1.7e9 + rng.uniform(0, 1e4)]))
    return StampedMap.of(random_map(rng), end, source=source)


seeds = st.integers(min_value=0, max_value=2**32 - 1)


@settings(max_examples=25, deadline=None)
@given(seeds)
def test_merge_is_associative_commutative_and_idempotent(seed):
    rng = np.random.default_rng(seed)
    a, b, c = (stamped(rng, s) for s in "abc")
    assert a.merge(b) == b.merge(a)
    assert a.merge(b).merge(c) == a.merge(b.merge(c)) == c.merge(a).merge(b)
    assert a.merge(a) == a and a.merge(b).merge(b) == a.merge(b)
    assert a.merge(b).to_map().get_state() == b.merge(a).to_map().get_state()


def reference_merge(maps):
    """The documented rule, cell by cell in plain Python, on ``(map, end)`` pairs."""
    cells = {}
    for m, end in maps:
        st_ = m.get_state()
        end_tick = round(end / STAMP_TICK)
        for t, (ti, tj) in enumerate(st_.arrays["tile_keys"].tolist()):
            for r in range(TILE):
                for c in range(TILE):
                    f = int(st_.arrays["floor_tiles"][t, r, c])
                    ce = int(st_.arrays["ceiling_tiles"][t, r, c])
                    s = int(st_.arrays["stamp_tiles"][t, r, c])
                    h = int(st_.arrays["hit_tiles"][t, r, c])
                    tick = int(NEVER) if (f == UNK and ce == UNK and s == 0) else \
                        end_tick - ((end_tick - s) % 65536)
                    cells.setdefault((ti, tj, r, c), []).append((f, ce, tick, h))
    out = {}
    for key, obs in cells.items():
        f, _, tick, h = max(obs, key=lambda o: (o[0] != UNK, o[2], abs(o[0]), o[0],
                                                o[3] & 0xFFFF, o[3] >> 16))
        out[key] = (f, max(o[1] for o in obs), tick, h)
    return out


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_merge_is_the_documented_rule_cell_by_cell(seed):
    rng = np.random.default_rng(seed)
    maps = [(random_map(rng, n_tiles=3), e) for e in (50.0, 6600.0, 1.7e9 + 12.3)]
    merged = StampedMap.of(*maps[0]).merge(StampedMap.of(*maps[1])).merge(
        StampedMap.of(*maps[2]))
    ref = reference_merge(maps)
    keys = {tuple(k) for k in merged.keys.tolist()}
    assert keys == {k[:2] for k in ref}
    for t, (ti, tj) in enumerate(merged.keys.tolist()):
        for r in range(TILE):
            for c in range(TILE):
                got = (int(merged.floor[t, r, c]), int(merged.ceiling[t, r, c]),
                       int(merged.ticks[t, r, c]), int(merged.hits[t, r, c]))
                assert got == ref[(ti, tj, r, c)], (ti, tj, r, c)


def test_on_the_same_floor_and_tick_the_fans_hits_win_over_the_squares_rays_crossed():
    """Two maps whose cell holds the same obstacle at the same tick: the merge keeps the one
    whose fans hit the cell (the hits' low half, which a ray must pass through to clear it)
    over one that only holds squares rays crossed while it was free (the high half), in
    either order."""
    box = CellBox.around(1.0, 1.0, 1.0, 1.0, CFG.map_resolution)
    maps = []
    for h in (0x0000FFFF, 0x00010000):
        m = GlobalElevationMap(CFG)
        m.write_layer("floor_mm", np.full(box.shape, 400, dtype=np.int16), box)
        m.write_layer("stamp", np.full(box.shape, 7, dtype=np.uint16), box)
        m.write_layer("hits", np.full(box.shape, h, dtype=np.uint32), box)
        maps.append(m)
    for order in ((0, 1), (1, 0)):
        merged = merge_maps([(maps[k], 10.0) for k in order])
        assert int(merged.layer("hits", box)[0, 0]) == 0xFFFF


def test_a_map_round_trips_and_its_stamps_unwrap_near_its_end():
    rng = np.random.default_rng(5)
    m = random_map(rng, n_tiles=4)
    assert StampedMap.of(m, 1.7e9).to_map().get_state() == m.get_state()
    # 6553.6 s of stamps: tick 65535 a tenth of a second before a recording ending at 6553.6
    ticks = absolute_ticks(np.array([65535, 0, 5], dtype=np.uint16), 6554.6)
    assert ticks.tolist() == [65535, 65536, 65541]
    assert absolute_ticks(np.array([65535], dtype=np.uint16), 6553.5)[0] == 65535
    with pytest.raises(MergeError, match="end"):
        StampedMap.of(m, math.nan)


def _one_cell(value, stamp, ceiling=None):
    g = GlobalElevationMap(CFG)
    pts = [[-3.0, -5.0, value]] if value is not None else []
    if ceiling is not None:
        pts.append([-3.0, -5.0, ceiling])
    g.assign_points(np.array(pts).reshape(-1, 3), stamp=stamp)
    return g


def _cell(g, what):
    box = CellBox.around(-3.0, -5.0, -3.0, -5.0, CFG.map_resolution)
    return g.layer(what, box)[0, 0]


def test_the_newest_floor_wins_across_the_stamps_wrap():
    """A recording an hour and a half after another: its stamps wrapped to small ticks, yet
    its floor is the newer (an obstacle moved: lower now)."""
    old, new = _one_cell(0.6, 6000.0), _one_cell(0.3, 6000.0 + 5400.0)
    assert _cell(new, "stamp") < _cell(old, "stamp")  # the raw ticks wrapped
    for order in ([(old, 6000.0), (new, 11400.0)], [(new, 11400.0), (old, 6000.0)]):
        m = merge_maps(order)
        assert _cell(m, "floor") == pytest.approx(0.3)
        assert _cell(m, "stamp") == _cell(new, "stamp")


def test_a_newer_ceiling_only_cell_keeps_the_older_floor_and_the_lowest_ceiling_stays():
    floor_only = _one_cell(0.5, 100.0)
    ceiling_only = _one_cell(None, 200.0, ceiling=CFG.ceiling_threshold + 0.3)
    both_old = _one_cell(0.2, 50.0, ceiling=CFG.ceiling_threshold + 0.1)  # a lower ceiling
    m = merge_maps([(floor_only, 100.0), (ceiling_only, 200.0), (both_old, 50.0)])
    assert _cell(m, "floor") == pytest.approx(0.5)
    assert _cell(m, "stamp") == _cell(floor_only, "stamp")
    assert _cell(m, "ceiling") == _cell(both_old, "ceiling")
    assert _cell(both_old, "ceiling") > _cell(ceiling_only, "ceiling")


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_maps_that_share_no_cell_merge_to_the_one_after_another_map(seed):
    """Readings of three recordings (random places, negative cells too, later recordings at
    later times) into one map one after another, against each into its own map, merged."""
    rng = np.random.default_rng(seed)
    seq = GlobalElevationMap(CFG)
    parts = []
    t = float(rng.uniform(0, 1e9))
    for k in range(3):
        centre = rng.uniform(-30, 30, 2) + np.array([k * 120.0, 0.0])
        g = GlobalElevationMap(CFG)
        for _ in range(5):
            t += float(rng.uniform(0.1, 2000.0))
            pts = np.column_stack([centre + rng.normal(0, 3.0, (400, 2)),
                                   rng.choice([0.4, -0.3, 2.5, 1.0], 400)
                                   + rng.normal(0, 0.05, 400)])
            g.assign_points(pts, stamp=t)
            seq.assign_points(pts, stamp=t)
        parts.append((g, t))
    order = rng.permutation(3)
    merged = merge_maps([parts[k] for k in order])
    assert merged.get_state() == seq.get_state()


def test_different_configurations_do_not_merge():
    import dataclasses

    a = StampedMap.of(GlobalElevationMap(CFG), 1.0)
    b = StampedMap.of(GlobalElevationMap(dataclasses.replace(CFG, map_resolution=0.05)), 1.0)
    with pytest.raises(MergeError, match="map_resolution"):
        a.merge(b)
    with pytest.raises(MergeError, match="no maps"):
        merge_maps([])


def test_never_stamped_cells_lose_to_every_stamped_one():
    rng = np.random.default_rng(9)
    m = StampedMap.of(random_map(rng, n_tiles=2), 10.0)
    empty = (m.floor == UNK) & (m.ceiling == UNK)
    assert (m.ticks[~empty] > NEVER).all()
    assert (m.ticks[empty] == NEVER).any()
