"""A building for the long drive (issue 13): 120 m × 60 m of rooms, a corridor and an open hall,
and a drive of about 260 m through it.

Layout, in the building's own frame (the robot starts at its origin facing +x):

* a corridor 3 m wide along x from 0 to 100 m (``|y| < 1.5``), with clutter by its walls
  (bins, a bench, a cabinet, a fire-extinguisher post);
* twenty rooms, 10 m × 12 m, ten on either side of the corridor, each with a 1.2 m doorway and
  some furniture (desks, a table, a cabinet, a stool);
* an open hall beyond, 20 m × 60 m (x from 100 to 120), with a grid of pillars, tables and
  low platforms.

The drive runs the corridor's length, loops the hall and comes back 60 m down the corridor:
about 262 m at 0.5 m/s. :func:`long_drive` moves the whole building by a seed's sub-cell
offset, so that no face lies on a cell centre or edge by construction.
"""

from __future__ import annotations

import math

import numpy as np

from ..geometry import Pose2D
from .office import Layout, Office
from .scene import Scene
from .simulator import Path

__all__ = ["HALL", "SIZE", "long_drive"]

#: The building's footprint, ``(x0, y0, x1, y1)`` metres in its own frame.
SIZE = (0.0, -30.0, 120.0, 30.0)
#: The open hall's footprint.
HALL = (100.0, -30.0, 120.0, 30.0)

_H = 2.6     # wall height
_T = 0.15    # wall thickness


def long_drive(seed: int = 0) -> Office:
    """The building of ``seed`` and the drive through it (an :class:`~.office.Office`: scene,
    path, offset, the named obstacles' footprints)."""
    rng = np.random.default_rng(2000 + seed)
    ox, oy = (float(v) for v in rng.uniform(0.0, 0.2, 2))
    lay = Layout()
    boxes, cyls, add, add_cyl = lay.boxes, lay.cyls, lay.add, lay.add_cyl

    x0, y0, x1, y1 = SIZE
    # outer shell; the hall's west wall is open onto the corridor
    boxes += [(x0 - _T, y0 - _T, 0.0, x1 + _T, y0, _H), (x0 - _T, y1, 0.0, x1 + _T, y1 + _T, _H),
              (x0 - _T, y0, 0.0, x0, y1, _H), (x1, y0, 0.0, x1 + _T, y1, _H)]
    # the rooms' back walls end the room rows at y = ±13.5; beyond lies dead space (solid)
    boxes += [(x0, 13.5, 0.0, 100.0, 13.5 + _T, _H), (x0, -13.5 - _T, 0.0, 100.0, -13.5, _H)]
    # corridor walls with a doorway into each room, and the walls between the rooms
    door = 1.2
    for side in (1.0, -1.0):
        yw = 1.5 * side
        lo_y, hi_y = (yw, yw + _T) if side > 0 else (yw - _T, yw)
        for k in range(10):
            a, b = 10.0 * k, 10.0 * (k + 1)
            d = a + 2.0 + 6.0 * rng.uniform()  # the doorway's place along the room
            boxes.append((a, lo_y, 0.0, d, hi_y, _H))
            boxes.append((d + door, lo_y, 0.0, b, hi_y, _H))
            if k:
                ry0, ry1 = (1.5, 13.5) if side > 0 else (-13.5, -1.5)
                boxes.append((a - _T / 2, ry0, 0.0, a + _T / 2, ry1, _H))
            # furniture of the room
            ry = 1.5 * side
            far = 13.5 * side
            for _ in range(3):
                w, dpt = rng.uniform(0.8, 1.6), rng.uniform(0.6, 0.9)
                fx = a + rng.uniform(0.8, 10.0 - 0.8 - w)
                fy = ry + side * rng.uniform(2.5, 10.0)
                fy0, fy1 = sorted((fy, fy + side * dpt))
                add("desk", (fx, fy0, 0.0, fx + w, fy1, 0.74))
            cx = a + rng.uniform(1.0, 9.0)
            add("cabinet", (cx, min(far, far - side * 0.5), 0.0, cx + 1.0,
                            max(far, far - side * 0.5), 1.8))
            add_cyl("stool", (a + rng.uniform(1.0, 9.0), ry + side * rng.uniform(2.0, 10.0),
                              0.17, 0.0, 0.46))
    # corridor clutter by the walls: bins, a bench, posts
    for xc in np.arange(7.0, 100.0, 13.0):
        side = 1.0 if rng.uniform() < 0.5 else -1.0
        kind = ("bin", "bench", "post")[int(rng.integers(0, 3))]
        yc = side * (1.5 - 0.3)
        if kind == "bin":
            add_cyl("bin", (xc, yc, 0.15, 0.0, 0.5))
        elif kind == "bench":
            add("bench", (xc, min(yc, yc + side * -0.1) - 0.2, 0.0, xc + 1.4,
                          max(yc, yc + side * -0.1) + 0.2, 0.45))
        else:
            add_cyl("pole", (xc, yc + 0.15 * side, 0.03, 0.0, 1.2))
    # the hall: pillars every 8 m, tables, low platforms
    for px in (104.0, 112.0):
        for py in np.arange(-26.0, 27.0, 8.0):
            add("pillar", (px + 2.0, py - 0.25, 0.0, px + 2.5, py + 0.25, _H))
    placed = 0
    while placed < 8:  # tables off the drive's lanes (x = 101, 113 and y = ±20, 1.2 m aside)
        tx, ty = rng.uniform(101.0, 117.5), rng.uniform(-28.0, 27.0)
        xs, ys = (tx - 1.2, tx + 2.4), (ty - 1.2, ty + 2.0)
        on_lane = (any(xs[0] < lx < xs[1] for lx in (101.0, 113.0)) and -21.2 < ty < 21.2) \
            or (any(ys[0] < ly < ys[1] for ly in (-20.0, 20.0)) and 100.0 < tx < 114.2)
        if not on_lane:
            add("table", (tx, ty, 0.0, tx + 1.2, ty + 0.8, 0.78))
            placed += 1
    add("step", (114.5, 3.0, 0.0, 117.5, 6.0, 0.15))
    add("step", (103.0, -27.0, 0.0, 106.0, -24.5, 0.12))

    def moved(b: tuple[float, ...]) -> tuple[float, ...]:
        return (b[0] + ox, b[1] + oy, b[2], b[3] + ox, b[4] + oy, b[5])

    scene = Scene(np.array([moved(b) for b in boxes]),
                  np.array([(c[0] + ox, c[1] + oy, *c[2:]) for c in cyls]),
                  ceiling=_H, name="building")
    named = {k: [(a + ox, b + oy, c + ox, d + oy) for a, b, c, d in v]
             for k, v in lay.named.items()}
    quarter = math.pi / 2
    path = Path([("forward", 100.0), ("turn", quarter), ("forward", 20.0),
                 ("turn", -quarter), ("forward", 12.0), ("turn", -quarter),
                 ("forward", 40.0), ("turn", -quarter), ("forward", 12.0),
                 ("turn", -quarter), ("forward", 20.0), ("turn", quarter),
                 ("forward", 60.0)],
                start=Pose2D(ox + 1.0, oy, 0.0), speed=0.5, turn_rate=0.5, wait=2.0)
    return Office(scene, path, (ox, oy), named)
