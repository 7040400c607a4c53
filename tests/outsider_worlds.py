"""The outsider round's scenes and paths, in the scene frame (robot starts at the origin, +x).

Each function returns ``dict(scene=, segments=, bounds=, exclude=)``; ``segments`` are
(duration s, v m/s, omega rad/s); ``bounds`` the scoring box in the scene frame (the run moves
scene and path by a per-seed frame, and the box is moved with them, see ``world_bounds``).
"""

from __future__ import annotations

import math

import numpy as np

from outsider_raycast import Box, Cyl, Mover, Pit, Ramp, Scene

H = 2.0  # wall height


def wall(x0, y0, x1, y1, t=0.1, z1=H, name="wall"):
    cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
    L = math.hypot(x1 - x0, y1 - y0)
    return Box(cx, cy, 0.5 * L, 0.5 * t, math.atan2(y1 - y0, x1 - x0), 0.0, z1, name)


def arc(angle, v=0.3, w=0.5):
    """A turn through ``angle`` (rad, + left) at v and |w|."""
    return (abs(angle) / w, v, math.copysign(w, angle))


def dock():
    """A loading dock: beyond x = 4 the floor falls 1.2 m (a 6 m × 10 m lower apron)."""
    sc = Scene([wall(-1.5, -4, 4, -4), wall(-1.5, 5, 4, 5), wall(-1.5, -4, -1.5, 5)],
               [Pit(7.0, 0.5, 3.0, 5.5, 0.0, 1.2, "dock")])
    seg = [(6.0, 0.4, 0.0), arc(math.pi / 2, 0.3, 0.5), (5.0, 0.4, 0.0),
           arc(math.pi, 0.3, 0.5), (6.0, 0.5, 0.0)]
    return dict(scene=sc, segments=seg, bounds=(-1.5, -4.0, 8.0, 5.0))


def stairs_hole():
    """A descending staircase (5 steps of 0.17 m, 0.28 m treads, 1.2 m wide) and a hole."""
    floor = []
    for k in range(5):  # later items override: each step deeper, starting further out
        x0 = 3.5 + 0.28 * k
        floor.append(Pit(x0 + 0.5 * (5 * 0.28 + 1.0 - 0.28 * k), 0.0,
                         0.5 * (5 * 0.28 + 1.0 - 0.28 * k), 0.6, 0.0, 0.17 * (k + 1), "stairs"))
    floor.append(Pit(1.5, 2.0, 0.3, 0.3, math.radians(20), 0.5, "hole"))
    solids = [wall(3.5, 0.65, 6.0, 0.65, name="stairwall"), wall(3.5, -0.65, 6.0, -0.65,
                                                                   name="stairwall")]
    sc = Scene(solids, floor)
    seg = [(5.0, 0.4, 0.0), arc(math.pi / 2, 0.3, 0.5), (4.0, 0.3, 0.0), arc(math.pi / 2, 0.3, 0.5),
           (4.0, 0.4, 0.0)]
    return dict(scene=sc, segments=seg, bounds=(-1.0, -3.0, 6.5, 5.0))


def ramps():
    """A low ramp (0 → 8 cm over 2 m), a down ramp (0 → −9 cm), a high one (0 → 30 cm / 3 m)."""
    floor = [Ramp(3.2, 0.0, 1.0, 0.6, math.radians(10), 0.0, 0.08, "ramp_low"),
             Ramp(3.0, -2.2, 1.0, 0.6, math.radians(-5), 0.0, -0.09, "ramp_down"),
             Ramp(4.0, 2.8, 1.5, 0.6, math.radians(-15), 0.0, 0.30, "ramp_high")]
    sc = Scene([], floor)
    seg = [(5.0, 0.3, 0.0), arc(math.pi / 2, 0.3, 0.5), (3.0, 0.4, 0.0),
           arc(math.pi, 0.3, 0.5), (6.0, 0.4, 0.0)]
    return dict(scene=sc, segments=seg, bounds=(-1.0, -4.0, 6.0, 5.0))


def overhangs():
    """A table (top 0.72–0.75 m, 3 cm legs), a bench slab (0.35–0.40 m), a bar at 0.25 m,
    a wall shelf (0.60–0.63 m) and a slab overhead at 1.10 m (above the robot: not an obstacle).
    """
    th = math.radians(12)
    c, s = math.cos(th), math.sin(th)
    tx, ty = 3.0, 1.2
    legs = []
    for sx in (-1, 1):
        for sy in (-1, 1):
            lx, ly = sx * 0.55, sy * 0.35
            legs.append(Box(tx + c * lx - s * ly, ty + s * lx + c * ly, 0.015, 0.015, th, 0.0,
                            0.72, "table_leg"))
    table = Box(tx, ty, 0.6, 0.4, th, 0.72, 0.75, "table_top")
    bth = math.radians(-20)
    bc, bs = math.cos(bth), math.sin(bth)
    bx, by = 3.0, -1.4
    bench = [Box(bx, by, 0.7, 0.2, bth, 0.35, 0.40, "bench_top")]
    for sx in (-1, 1):
        bench.append(Box(bx + bc * sx * 0.65, by + bs * sx * 0.65, 0.01, 0.2, bth, 0.0, 0.35,
                         "bench_leg"))
    bar = [Box(5.2, -0.2, 0.75, 0.015, math.radians(80), 0.24, 0.27, "bar"),
           Cyl(5.2 + 0.75 * math.cos(math.radians(80)), -0.2 + 0.75 * math.sin(math.radians(80)),
               0.02, 0.0, 1.0, "bar_post"),
           Cyl(5.2 - 0.75 * math.cos(math.radians(80)), -0.2 - 0.75 * math.sin(math.radians(80)),
               0.02, 0.0, 1.0, "bar_post")]
    shelf = [wall(-0.5, 3.0, 4.0, 3.0, name="wall"),
             Box(1.5, 2.78, 0.75, 0.175, 0.0, 0.60, 0.63, "shelf")]
    over = [Box(1.0, -3.0, 0.75, 0.5, math.radians(7), 1.10, 1.15, "overhead")]
    sc = Scene([*legs, table, *bench, *bar, *shelf, *over])
    seg = [(4.0, 0.3, 0.0), arc(-math.pi / 2, 0.3, 0.5), (3.0, 0.3, 0.0),
           arc(-math.pi, 0.3, 0.5), (6.0, 0.4, 0.0), arc(-math.pi / 2, 0.3, 0.5), (1.5, 0.4, 0.0)]
    return dict(scene=sc, segments=seg, bounds=(-1.0, -4.0, 6.5, 3.2))


def oblique():
    """A wall at 30°, a box at 17°, three round pillars 0.3 m across, a room around them."""
    sol = [wall(0.0, -2.5, 7.0, -2.5 + 7.0 * math.tan(math.radians(30)), name="wall30"),
           Box(3.6, 1.5, 0.4, 0.3, math.radians(17), 0.0, 0.9, "box17"),
           Cyl(4.5, -0.3, 0.15, 0.0, 2.5, "pillar"), Cyl(2.0, -1.0, 0.15, 0.0, 2.5, "pillar"),
           Cyl(5.8, 1.5, 0.15, 0.0, 2.5, "pillar"),
           wall(-1.0, 3.0, 7.0, 3.0), wall(-1.0, -3.0, -1.0, 3.0), wall(7.5, -1.0, 7.5, 3.0)]
    sc = Scene(sol)
    seg = [(5.0, 0.4, 0.0), arc(math.pi / 2, 0.3, 0.5), (2.0, 0.4, 0.0), arc(math.pi / 2, 0.3, 0.5),
           (3.0, 0.5, 0.0), arc(math.pi / 2, 0.3, 0.5), (3.0, 0.5, 0.0)]
    return dict(scene=sc, segments=seg, bounds=(-1.0, -3.0, 7.6, 3.1))


def corridor(length=22.0):
    """A corridor ``length`` long and 2 m wide, ending in a wall with a 0.8 m doorway into a
    4 m room; the robot drives it at 0.6 m/s, goes through the door, U-turns and comes back."""
    L = length
    sol = [wall(-1.0, -1.0, L, -1.0), wall(-1.0, 1.0, L, 1.0), wall(-1.0, -1.0, -1.0, 1.0),
           wall(L, -1.0, L, -0.4, name="jamb"), wall(L, 0.4, L, 1.0, name="jamb"),
           wall(L, -2.0, L, -1.0), wall(L, 1.0, L, 2.0),
           wall(L, -2.0, L + 4.0, -2.0), wall(L, 2.0, L + 4.0, 2.0),
           wall(L + 4.0, -2.0, L + 4.0, 2.0),
           Box(L + 2.5, 1.2, 0.3, 0.3, 0.3, 0.0, 0.8, "cabinet")]
    sc = Scene(sol)
    d1 = L + 1.2
    seg = [(d1 / 0.6, 0.6, 0.0), (math.pi / 0.6, 0.0, 0.6), (d1 / 0.6, 0.6, 0.0)]
    return dict(scene=sc, segments=seg, bounds=(-1.0, -2.0, L + 4.0, 2.0))


def thin():
    """A chair on 2 cm legs (seat 0.43–0.46 m), a 3 cm pole, a trestle of 2 cm legs, and a
    person (0.5 m across) who crosses in front of the robot, then leaves."""
    sol = []
    cx, cy, th = 3.0, 1.0, math.radians(25)
    c, s = math.cos(th), math.sin(th)
    for sx in (-1, 1):
        for sy in (-1, 1):
            lx, ly = sx * 0.2, sy * 0.2
            sol.append(Cyl(cx + c * lx - s * ly, cy + s * lx + c * ly, 0.01, 0.0, 0.43,
                           "chair_leg"))
    sol.append(Box(cx, cy, 0.21, 0.21, th, 0.43, 0.46, "chair_seat"))
    sol.append(Box(cx - c * 0.2, cy - s * 0.2, 0.01, 0.21, th, 0.46, 0.9, "chair_back"))
    sol.append(Cyl(3.5, -0.8, 0.015, 0.0, 1.8, "pole"))
    for k in range(3):
        sol.append(Cyl(5.0 + 0.1 * k, -1.5 + 0.7 * k, 0.01, 0.0, 0.7, "thin_leg"))
    sol += [wall(-1.0, 3.0, 7.0, 3.0), wall(-1.0, -3.0, 7.0, -3.0), wall(7.0, -3.0, 7.0, 3.0)]
    person = Mover((2.6, -2.7), (2.6, 2.7), 3.0, 9.0)
    person2 = Mover((2.6, 2.7), (6.5, 2.7), 9.0, 13.5)  # walks away along the wall, leaves
    sc = Scene(sol, movers=[person, person2])
    seg = [(2.0, 0.0, 0.0), (6.0, 0.3, 0.0), arc(math.pi / 2, 0.3, 0.5), (2.0, 0.3, 0.0),
           arc(math.pi, 0.3, 0.5), (6.0, 0.3, 0.0)]
    return dict(scene=sc, segments=seg, bounds=(-1.0, -3.0, 7.0, 3.0), people=[person, person2])


def pillars():
    """Round pillars 0.3 m across, 2.4–4 m to the side of a straight drive, in a room."""
    pos = [(2.0, 2.6), (3.5, -2.9), (5.0, 3.3), (6.5, -2.5), (8.0, 2.9), (2.8, 3.9),
           (5.8, -3.8), (7.4, 4.0), (9.0, -3.3), (4.2, 2.4)]
    sol = [Cyl(x, y, 0.15, 0.0, 2.5, "pillar") for x, y in pos]
    sol += [wall(-1.0, -4.5, 11.0, -4.5), wall(-1.0, 4.5, 11.0, 4.5), wall(-1.0, -4.5, -1.0, 4.5),
            wall(11.0, -4.5, 11.0, 4.5)]
    seg = [(14.0, 0.45, 0.0), arc(math.pi, 0.3, 0.5), (8.0, 0.5, 0.0)]
    return dict(scene=Scene(sol), segments=seg, bounds=(-1.0, -4.5, 11.0, 4.5))


def dock_short():
    """The dock, a shorter drive (for the tests): towards the edge, a left turn, along it."""
    d = dock()
    d["segments"] = [(5.0, 0.45, 0.0), arc(math.pi / 2, 0.3, 0.5), (5.0, 0.45, 0.0)]
    return d


SCENES = dict(pillars=pillars, dock_short=dock_short, dock=dock, stairs_hole=stairs_hole,
              ramps=ramps, overhangs=overhangs,
              oblique=oblique, corridor=corridor, thin=thin)


def world_bounds(run, bounds_scene, margin=0.0):
    """The scoring box in the world: the scene box's corners moved by the run's frame."""
    # the frame is the map of the scene's origin: recover it from the first track pose
    th = run.track.th[0]
    tx, ty = run.track.x[0], run.track.y[0]
    xs, ys = [], []
    x0, y0, x1, y1 = bounds_scene
    c, s = math.cos(th), math.sin(th)
    for x in (x0, x1):
        for y in (y0, y1):
            xs.append(c * x - s * y + tx)
            ys.append(s * x + c * y + ty)
    return (min(xs) - margin, min(ys) - margin, max(xs) + margin, max(ys) + margin)


def in_scene_box(run, bounds_scene):
    """A mask maker: cells of a truth grid whose centre lies outside the scene box are excluded."""
    th = run.track.th[0]
    tx, ty = run.track.x[0], run.track.y[0]
    c, s = math.cos(th), math.sin(th)

    def outside(tr):
        ii, jj = np.meshgrid(np.arange(tr.occ.shape[0]) + tr.i0,
                             np.arange(tr.occ.shape[1]) + tr.j0, indexing="ij")
        X, Y = jj * tr.r - tx, ii * tr.r - ty
        u, v = c * X + s * Y, -s * X + c * Y
        x0, y0, x1, y1 = bounds_scene
        return (u < x0) | (u > x1) | (v < y0) | (v > y1)
    return outside


def person_mask(people, run, pad=0.15):
    """Cells the people covered (their disc + pad, along their walks), in the world."""
    def m(tr):
        ii, jj = np.meshgrid(np.arange(tr.occ.shape[0]) + tr.i0,
                             np.arange(tr.occ.shape[1]) + tr.j0, indexing="ij")
        X, Y = jj * tr.r, ii * tr.r
        out = np.zeros(X.shape, bool)
        for p in run.scene.movers:
            for f in np.linspace(0, 1, 200):
                px = p.p0[0] + f * (p.p1[0] - p.p0[0])
                py = p.p0[1] + f * (p.p1[1] - p.p0[1])
                out |= (X - px) ** 2 + (Y - py) ** 2 < (p.r + pad + tr.r * 0.71) ** 2
        return out
    return m
