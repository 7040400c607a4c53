"""``fan_clear`` against its numpy twin (``reference.fan_clear``): every output layer, the
reaches and the count, on vertical fans ray-cast in random scenes (walls, steps, a person, a
table, a pit) over maps with random prior contents."""

import functools
import math

import numpy as np
import pytest

from baywindow.grids import _kernels as K
from baywindow.sim.scene import Scene, person, table
from reference import UNKNOWN_MM, WEDGE_MM
from reference import fan_clear as twin_fan_clear

THR, CEIL, DROP = 0.10, 1.0, 0.10  # the global map's defaults
INC = math.radians(360.0 / 1024.0)  # the URG-04LX's beam spacing
MAX_RANGE = 5.6


def _on_plane(rng, ox, oy, fx, fy, lo, hi):
    """A point on the scan plane's line ``lo``–``hi`` m from the sensor, either half."""
    s = rng.uniform(lo, hi) * rng.choice([-1.0, 1.0])
    return ox + s * fx, oy + s * fy


def _box_across(rng, ox, oy, fx, fy, lo, hi, size):
    """``(x0, y0, x1, y1)`` of a box on the plane's line, ``lo``–``hi`` m out, half-sides
    ``size``, at least 0.4 m from the sensor (which stands on the floor, under nothing)."""
    while True:
        cx, cy = _on_plane(rng, ox, oy, fx, fy, lo, hi)
        a, b = rng.uniform(*size, 2)
        if math.hypot(max(abs(ox - cx) - a, 0.0), max(abs(oy - cy) - b, 0.0)) >= 0.4:
            return cx - a, cy - b, cx + a, cy + b


def _scene(rng, ox, oy, fx, fy):
    """Boxes across the scan plane: a wall, a step, a person, a table at 0.7 m; a pit, a trench."""
    boxes, cyls, pits = [], [], []
    if rng.random() < 0.8:  # a wall
        x0, y0, x1, y1 = _box_across(rng, ox, oy, fx, fy, 2.0, 4.5, (0.05, 1.5))
        boxes.append((x0, y0, 0.0, x1, y1, 2.0))
    if rng.random() < 0.7:  # a step
        x0, y0, x1, y1 = _box_across(rng, ox, oy, fx, fy, 0.6, 2.5, (0.2, 0.8))
        boxes.append((x0, y0, 0.0, x1, y1, rng.uniform(0.12, 0.25)))
    if rng.random() < 0.6:  # a person
        b, c = person(*_on_plane(rng, ox, oy, fx, fy, 0.8, 3.0), height=rng.uniform(1.5, 1.9))
        boxes += list(b)
        cyls += list(c)
    if rng.random() < 0.6:  # a table, floor hits beyond under it
        t, legs = table(*_box_across(rng, ox, oy, fx, fy, 1.0, 2.5, (0.3, 0.7)), height=0.7)
        boxes += list(t)
        cyls += list(legs)
    if rng.random() < 0.5:  # a pit: drops
        pits.append((*_box_across(rng, ox, oy, fx, fy, 0.8, 3.0, (0.3, 1.0)),
                     rng.uniform(0.3, 1.2)))
    if rng.random() < 0.6:  # a trench, so narrow that the beams cross it into its far wall
        x0, y0, x1, y1 = _box_across(rng, ox, oy, fx, fy, 1.5, 4.0, (0.05, 0.25))
        if rng.random() < 0.5:  # long across the plane
            cx, cy, a = 0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.5 * (x1 - x0)
            b = rng.uniform(0.5, 1.5)
            x0, y0, x1, y1 = cx - a, cy - b, cx + a, cy + b
        pits.append((x0, y0, x1, y1, rng.uniform(0.3, 1.2)))
    return Scene(np.array(boxes).reshape(-1, 6), np.array(cyls).reshape(-1, 5),
                 ceiling=2.5 if rng.random() < 0.5 else math.inf, pits=np.array(pits))


def _fan(rng, scene, ox, oy, oz, fx, fy):
    """One vertical scan in beam order: 240° of beams from behind-down to ahead-up (or back),
    ranges with the URG's noise (σ 5 mm, 0.5 % beyond 1 m); misses and short readings NaN."""
    n = 682
    th = -math.radians(210.0) + rng.uniform(-0.2, 0.2) + INC * np.arange(n)
    if rng.random() < 0.5:
        th = th[::-1]
    dirs = np.column_stack([np.cos(th) * fx, np.cos(th) * fy, np.sin(th)])
    t = scene.cast(np.array([ox, oy, oz]), dirs, MAX_RANGE)
    t = t + rng.normal(0.0, 1.0, n) * np.maximum(0.005, 0.005 * np.where(np.isfinite(t), t, 0))
    t[(t < 0.02) | (rng.random(n) < 0.02)] = np.nan
    pts = np.array([ox, oy, oz]) + t[:, None] * dirs
    return np.ascontiguousarray(pts)


def _prior(rng, shape, sv, mem, line):
    """Random prior layers: unknown, free (by a ray, and a wedge's fill), floor readings,
    obstacles (0.15–0.95 m, some old, some fresh, some stamped this tick; more of them on the
    scan plane's ``line``, a bool grid: people who were there), drops; hit bits over 1–10
    squares in some cells, and squares rays crossed (the high half) in others."""
    floor = rng.choice(np.array([UNKNOWN_MM, 0, WEDGE_MM, 20, -40, 150, 400, 800, -300],
                                np.int16),
                       size=shape, p=[0.55, 0.12, 0.08, 0.04, 0.02, 0.04, 0.05, 0.06, 0.04])
    obst = floor > 100
    obst |= line & (rng.random(shape) < 0.4)
    floor[obst] = rng.integers(120, 950, int(obst.sum()))
    age = np.where(rng.random(shape) < 0.5, rng.integers(0, mem + 1, shape),
                   rng.integers(mem + 1, 60000, shape))
    age[rng.random(shape) < 0.05] = 0
    stamp = np.where(floor != UNKNOWN_MM, (sv - age) % 65536, 0).astype(np.uint16)
    hits = np.zeros(shape, dtype=np.uint32)
    some = rng.random(shape) < np.where(obst, 0.7, 0.1)
    for i, j in zip(*np.nonzero(some), strict=True):
        bits = rng.choice(16, size=int(rng.integers(1, 11)), replace=False)
        hits[i, j] = np.uint32(np.sum(1 << bits))
    # the squares rays crossed, in the high half, in some free cells and fills — and, left
    # from a free spell before a reading made them so, in some obstacles' cells and drops
    # (what reads the hits there must take the low half only)
    crossed = (((floor == 0) | (floor == WEDGE_MM) | (floor == 20)) & (rng.random(shape) < 0.5)
               | ((obst | (floor <= -40)) & (rng.random(shape) < 0.3)))
    for i, j in zip(*np.nonzero(crossed), strict=True):
        bits = rng.choice(16, size=int(rng.integers(1, 17)), replace=False)
        hits[i, j] |= np.uint32(np.sum(1 << bits)) << np.uint32(16)
    return floor, stamp, hits


def _case(seed, res):
    rng = np.random.default_rng([seed, int(res * 100)])
    shape = (int(round(9.0 / res)), int(round(10.0 / res)))
    x0, y0 = rng.uniform(-30.0, 30.0, 2)
    ox = x0 + (shape[1] / 2 + rng.uniform(-0.5, 0.5) * shape[1] / 4) * res
    oy = y0 + (shape[0] / 2 + rng.uniform(-0.5, 0.5) * shape[0] / 4) * res
    oz = rng.uniform(0.3, 0.5)
    az = rng.uniform(-math.pi, math.pi)
    fx, fy = math.cos(az), math.sin(az)
    pts = _fan(rng, _scene(rng, ox, oy, fx, fy), ox, oy, oz, fx, fy)
    sv, mem = int(rng.integers(0, 65536)), int(rng.integers(0, 100))
    i, j = np.indices(shape)
    px, py = (round(x0 / res) + j) * res - ox, (round(y0 / res) + i) * res - oy
    floor, stamp, hits = _prior(rng, shape, sv, mem, np.abs(px * fy - py * fx) < 0.6 * res)
    args = (x0, y0, res, THR, CEIL, DROP, 0.5 * res)
    return pts, (ox, oy, oz), (fx, fy), (floor, stamp, hits), args, sv, mem


@functools.cache
def _both(seed, res):
    """The kernel's outputs and the twin's on case ``(seed, res)``, and the prior layers."""
    pts, o, f, layers, args, sv, mem = _case(seed, res)
    mark = THR + 0.1
    floor, stamp, hits = (a.copy() for a in layers)
    reach = np.zeros(2)
    n = K.fan_clear(pts, len(pts), *o, *f, floor, stamp, hits, *args, np.uint16(sv), INC,
                    np.uint16(mem), reach, mark)
    want = twin_fan_clear(pts, o, f, *layers, *args, sv, INC, mem, mark)
    return (floor, stamp, hits, reach, n), want, layers, sv, mem


@pytest.mark.parametrize("res", [0.1, 0.2])
@pytest.mark.parametrize("seed", range(20))
def test_fan_clear_equals_its_twin(seed, res):
    got, want, layers, _sv, _mem = _both(seed, res)
    for name, a, b in zip(("floor", "stamp", "hits", "reach"), got, want, strict=False):
        np.testing.assert_array_equal(a, b, err_msg=name)
    assert got[4] == want[4]
    # not vacuous: the fan changed the map and showed the floor free somewhere
    assert any((a != b).any() for a, b in zip(got[:3], layers, strict=True))
    assert got[3].max() > 0.0


def test_the_random_fans_exercise_every_rule():
    """Over the seeds, the kernel's outputs show each rule at work (so the equality above
    compares something): drops marked, low hits marked, memories ended by a pass-through,
    hit squares recorded, squares rays crossed recorded and taken back (by a hit there, or a
    fill's retraction), cells cleared (stale obstacles among them), wedges' fills taken back,
    both half-planes reaching out; and the watch left cells alone (below)."""
    seen = dict.fromkeys(("cleared", "drop", "low", "pass", "hit", "crossed", "unmarked",
                          "stale", "retracted", "reach0", "reach1"), 0)
    for seed in range(20):
        for res in (0.1, 0.2):
            (floor, stamp, hits, reach, _), _, (f0, s0, h0), sv, mem = _both(seed, res)
            seen["cleared"] += int(((floor == 0) & (f0 != 0)).sum())
            seen["drop"] += int(((floor <= -100) & (floor != f0)).sum())
            seen["low"] += int(((floor > 100) & (floor <= 200) & (floor != f0)).sum())
            seen["pass"] += int(((stamp == (sv - mem - 1) % 65536) & (stamp != s0)).sum())
            seen["hit"] += int(((hits & ~h0 & 0xFFFF) != 0).sum())
            seen["crossed"] += int((((hits & ~h0) >> 16) != 0).sum())
            seen["unmarked"] += int(((h0 >> 16) & ~(hits >> 16) != 0).sum())
            seen["stale"] += int(((f0 > 100) & (floor == 0)).sum())
            seen["retracted"] += int(((f0 == WEDGE_MM) & (floor == UNKNOWN_MM)).sum())
            seen["reach0"] += int(reach[0] > 1.0)
            seen["reach1"] += int(reach[1] > 1.0)
    assert min(seen.values()) > 0, seen


def test_the_watch_leaves_cells_beside_the_unknown_in_the_random_fans(monkeypatch):
    """The watch mattered: on some of the random cases the twin without it (WATCH_DISTANCE 0)
    clears cells the kernel, like the twin with it, leaves alone — and never the other way
    round (the watch only ever leaves a cell as it was)."""
    import reference

    left_alone = 0
    for seed in range(20):
        for res in (0.1, 0.2):
            (floor, *_), _, layers, sv, mem = _both(seed, res)
            pts, o, f, _l, args, _sv, _mem = _case(seed, res)
            monkeypatch.setattr(reference, "WATCH_DISTANCE", 0.0)
            plain = twin_fan_clear(pts, o, f, *layers, *args, sv, INC, mem, THR + 0.1)[0]
            monkeypatch.undo()
            assert not ((floor == 0) & (plain != 0) & (layers[0] != 0)).any()
            left_alone += int(((plain == 0) & (floor != 0)).sum())
    assert left_alone > 0

