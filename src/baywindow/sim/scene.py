"""Scenes for the simulator: solid boxes and vertical cylinders over a floor, under an optional
ceiling, with a numba ray caster and the ground truth the experiments are scored against.

Coordinates are the ``map`` frame: metres, ``z = 0`` on the floor. Composite objects (a person,
a table) are groups of primitives.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

__all__ = ["Mover", "Scene", "building", "closed_room", "open_place", "person", "table"]


@dataclass(frozen=True)
class Mover:
    """An object that moves through a scene: its primitives, placed relative to a reference
    point, carried along a piecewise-linear track.

    Attributes
    ----------
    boxes : ndarray, shape (B, 6)
        Boxes ``(x0, y0, z0, x1, y1, z1)`` relative to the reference point, metres.
    cylinders : ndarray, shape (C, 5)
        Cylinders ``(cx, cy, radius, z0, z1)`` relative to the reference point, metres.
    track : ndarray, shape (K, 3)
        Waypoints ``(t, x, y)``: seconds and the reference point's ``map`` position; before the
        first and after the last the object stands at that waypoint. Times must increase.
    name : str
        What it is (for reports).
    """

    boxes: np.ndarray
    cylinders: np.ndarray
    track: np.ndarray
    name: str = "mover"

    def __post_init__(self) -> None:
        track = np.asarray(self.track, dtype=np.float64).reshape(-1, 3)
        if track.shape[0] == 0 or np.any(np.diff(track[:, 0]) <= 0.0):
            raise ValueError(f"mover {self.name!r}: track times must be given and increase")
        object.__setattr__(self, "track", track)
        object.__setattr__(self, "boxes", np.asarray(self.boxes, dtype=np.float64
                                                     ).reshape(-1, 6))
        object.__setattr__(self, "cylinders", np.asarray(self.cylinders, dtype=np.float64
                                                         ).reshape(-1, 5))

    def position(self, t: float) -> tuple[float, float]:
        """The reference point's ``(x, y)`` at time ``t``, metres."""
        tr = self.track
        return (float(np.interp(t, tr[:, 0], tr[:, 1])),
                float(np.interp(t, tr[:, 0], tr[:, 2])))

    def placed(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The primitives at time ``t``, in ``map``: ``(boxes, cylinders)``."""
        x, y = self.position(t)
        b = self.boxes + np.array([x, y, 0.0, x, y, 0.0])
        c = self.cylinders + np.array([x, y, 0.0, 0.0, 0.0])
        return b, c

    @property
    def leaves_at(self) -> float:
        """Time of the last waypoint, seconds (where it then stays)."""
        return float(self.track[-1, 0])


@dataclass
class Scene:
    """A static scene.

    Attributes
    ----------
    boxes : ndarray, shape (B, 6)
        Axis-aligned solid boxes ``(x0, y0, z0, x1, y1, z1)``, metres.
    cylinders : ndarray, shape (C, 5)
        Vertical solid cylinders ``(cx, cy, radius, z0, z1)``, metres.
    ceiling : float
        Height of a ceiling plane, metres; ``inf`` for none (an open place).
    name : str
        What the scene is.
    table_top : tuple or None
        ``(x0, y0, x1, y1, height)`` of the table in the scene, if any (for the ceiling
        experiment's check of the floor under it).
    movers : tuple of Mover
        Objects that move (people); :meth:`at` places them.
    pits : ndarray, shape (P, 5)
        Holes in the floor ``(x0, y0, x1, y1, depth)``: no floor inside, a bottom ``depth``
        metres down, vertical walls (a pit, a stairwell, a loading dock's edge). Boxes may
        stand in a pit (z below 0: a stair's steps).
    """

    boxes: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))
    cylinders: np.ndarray = field(default_factory=lambda: np.zeros((0, 5)))
    ceiling: float = math.inf
    name: str = "scene"
    table_top: tuple[float, float, float, float, float] | None = None
    movers: tuple[Mover, ...] = ()
    pits: np.ndarray = field(default_factory=lambda: np.zeros((0, 5)))

    def __post_init__(self) -> None:
        self.pits = np.ascontiguousarray(np.reshape(self.pits, (-1, 5)), dtype=np.float64)
        if np.any(self.pits[:, 2:4] <= self.pits[:, 0:2]) or np.any(self.pits[:, 4] <= 0.0):
            raise ValueError("a pit needs x0 < x1, y0 < y1 and a positive depth")
        self.boxes = np.ascontiguousarray(np.reshape(self.boxes, (-1, 6)), dtype=np.float64)
        self.cylinders = np.ascontiguousarray(np.reshape(self.cylinders, (-1, 5)),
                                              dtype=np.float64)
        if np.any(self.boxes[:, 3:] < self.boxes[:, :3]):
            raise ValueError("a box has an upper corner below its lower corner")
        if np.any(self.cylinders[:, 2] <= 0) or np.any(self.cylinders[:, 4] < self.cylinders[:, 3]):
            raise ValueError("a cylinder has a non-positive radius or an inverted height")
        self.movers = tuple(self.movers)

    def at(self, t: float) -> Scene:
        """The scene at time ``t`` seconds: the static primitives and every mover where it is
        then, as a static scene (the scene itself when nothing moves)."""
        if not self.movers:
            return self
        boxes, cyls = [self.boxes], [self.cylinders]
        for m in self.movers:
            b, c = m.placed(t)
            boxes.append(b)
            cyls.append(c)
        return Scene(np.concatenate(boxes), np.concatenate(cyls), ceiling=self.ceiling,
                     name=self.name, table_top=self.table_top, pits=self.pits)

    def static(self) -> Scene:
        """The scene without its movers."""
        return Scene(self.boxes, self.cylinders, ceiling=self.ceiling, name=self.name,
                     table_top=self.table_top, pits=self.pits)

    def cast(self, origins: np.ndarray, dirs: np.ndarray, max_range: float = math.inf
             ) -> np.ndarray:
        """Distance along each unit direction to the first surface; ``inf`` where nothing is
        hit within ``max_range``. ``origins`` is ``(3,)`` or ``(N, 3)``, ``dirs`` ``(N, 3)``."""
        dirs = np.ascontiguousarray(dirs, dtype=np.float64)
        origins = np.ascontiguousarray(np.broadcast_to(origins, dirs.shape), dtype=np.float64)
        out = np.empty(dirs.shape[0])
        _cast(origins, dirs, self.boxes, self.cylinders, self.ceiling, max_range, out,
              self.pits)
        return out

    def distance_to_surface(self, points: np.ndarray) -> np.ndarray:
        """Distance from each ``(N, 3)`` point to the nearest surface (floor, ceiling, a face
        of a box or a cylinder), metres."""
        pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
        out = np.empty(pts.shape[0])
        _surface_distance(pts, self.boxes, self.cylinders, self.ceiling, out)
        return out

    def floor_height(self, x: np.ndarray, y: np.ndarray, ceiling_threshold: float) -> np.ndarray:
        """True floor map: at each ``(x, y)``, the height of the highest solid point below
        ``ceiling_threshold`` (0 on bare floor) — what a perfect floor map holds."""
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        h = np.zeros(np.broadcast(x, y).shape)
        for x0, y0, z0, x1, y1, z1 in self.boxes:
            if z0 >= ceiling_threshold:
                continue
            inside = (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)
            h = np.where(inside, np.maximum(h, min(z1, ceiling_threshold)), h)
        for cx, cy, rad, z0, z1 in self.cylinders:
            if z0 >= ceiling_threshold:
                continue
            inside = (x - cx) ** 2 + (y - cy) ** 2 <= rad * rad
            h = np.where(inside, np.maximum(h, min(z1, ceiling_threshold)), h)
        return h

    def occupancy(self, xs: np.ndarray, ys: np.ndarray, resolution: float,
                  ceiling_threshold: float, obstacle_threshold: float, *,
                  centre_only: bool = False, margin: float = 0.0) -> np.ndarray:
        """True occupancy of the grid cells centred at ``xs`` (columns) × ``ys`` (rows): a cell
        is occupied when any part of its square (with ``centre_only``: its centre; with
        ``margin``: of its square shrunk by ``margin`` metres on every side) holds a solid
        point whose height lies between ``obstacle_threshold`` and ``ceiling_threshold``.
        Returns a bool ``(rows, cols)``."""
        half = 0.0 if centre_only else max(0.5 * resolution - margin, 0.0)
        centre_only = centre_only or half == 0.0
        X, Y = np.meshgrid(xs, ys)
        occ = np.zeros(X.shape, dtype=bool)
        for x0, y0, z0, x1, y1, z1 in self.boxes:
            if z0 >= ceiling_threshold or z1 <= obstacle_threshold:
                continue
            if centre_only:
                occ |= (X >= x0) & (X <= x1) & (Y >= y0) & (Y <= y1)
            else:
                occ |= (X + half > x0) & (X - half < x1) & (Y + half > y0) & (Y - half < y1)
        for cx, cy, rad, z0, z1 in self.cylinders:
            if z0 >= ceiling_threshold or z1 <= obstacle_threshold:
                continue
            dx = np.maximum(np.abs(X - cx) - half, 0.0)
            dy = np.maximum(np.abs(Y - cy) - half, 0.0)
            occ |= dx * dx + dy * dy < rad * rad if not centre_only else \
                dx * dx + dy * dy <= rad * rad
        return occ


@njit(cache=True)
def _cast(origins, dirs, boxes, cylinders, ceiling, max_range, out, pits):
    for n in range(dirs.shape[0]):
        ox, oy, oz = origins[n, 0], origins[n, 1], origins[n, 2]
        dx, dy, dz = dirs[n, 0], dirs[n, 1], dirs[n, 2]
        best = max_range
        # floor (z = 0) and ceiling planes, seen from between them; a pit has no floor but a
        # bottom and four walls
        if dz < 0.0 and oz > 0.0:
            t = -oz / dz
            hx = ox + t * dx
            hy = oy + t * dy
            in_pit = -1
            for p in range(pits.shape[0]):
                if pits[p, 0] < hx < pits[p, 2] and pits[p, 1] < hy < pits[p, 3]:
                    in_pit = p
            if in_pit < 0:
                if t < best:
                    best = t
            else:
                x0, y0, x1, y1, depth = pits[in_pit]
                tb = (-depth - oz) / dz  # the bottom
                if tb < best and x0 <= ox + tb * dx <= x1 and y0 <= oy + tb * dy <= y1:
                    best = tb
                for a, lo, hi in ((0, x0, x1), (1, y0, y1)):  # the walls, seen from inside
                    d = dx if a == 0 else dy
                    o = ox if a == 0 else oy
                    if d != 0.0:
                        w = hi if d > 0.0 else lo
                        tw = (w - o) / d
                        if t < tw < best and -depth <= oz + tw * dz <= 0.0:
                            best = tw
        if dz > 0.0 and oz < ceiling:
            t = (ceiling - oz) / dz
            if t < best:
                best = t
        for b in range(boxes.shape[0]):
            t_near = -math.inf
            t_far = math.inf
            hit = 1
            for a in range(3):
                o = ox if a == 0 else (oy if a == 1 else oz)
                d = dx if a == 0 else (dy if a == 1 else dz)
                lo = boxes[b, a]
                hi = boxes[b, a + 3]
                if d == 0.0:
                    if o < lo or o > hi:
                        hit = 0
                else:
                    t0 = (lo - o) / d
                    t1 = (hi - o) / d
                    if t0 > t1:
                        t0, t1 = t1, t0
                    t_near = max(t_near, t0)
                    t_far = min(t_far, t1)
            if hit and t_near <= t_far and t_near > 0.0 and t_near < best:
                best = t_near
        for c in range(cylinders.shape[0]):
            cx, cy, rad = cylinders[c, 0], cylinders[c, 1], cylinders[c, 2]
            z0, z1 = cylinders[c, 3], cylinders[c, 4]
            px = ox - cx
            py = oy - cy
            a2 = dx * dx + dy * dy
            # side wall
            if a2 > 0.0:
                b2 = px * dx + py * dy
                c2 = px * px + py * py - rad * rad
                disc = b2 * b2 - a2 * c2
                if disc >= 0.0:
                    t = (-b2 - math.sqrt(disc)) / a2
                    if t > 0.0 and t < best:
                        z = oz + t * dz
                        if z0 <= z <= z1:
                            best = t
            # caps
            if dz != 0.0:
                for zc in (z0, z1):
                    t = (zc - oz) / dz
                    if t > 0.0 and t < best:
                        qx = px + t * dx
                        qy = py + t * dy
                        if qx * qx + qy * qy <= rad * rad:
                            best = t
        out[n] = best if best < max_range else math.inf


@njit(cache=True)
def _surface_distance(points, boxes, cylinders, ceiling, out):
    for n in range(points.shape[0]):
        x, y, z = points[n, 0], points[n, 1], points[n, 2]
        best = abs(z)
        if math.isfinite(ceiling):
            best = min(best, abs(ceiling - z))
        for b in range(boxes.shape[0]):
            qx = max(boxes[b, 0] - x, 0.0, x - boxes[b, 3])
            qy = max(boxes[b, 1] - y, 0.0, y - boxes[b, 4])
            qz = max(boxes[b, 2] - z, 0.0, z - boxes[b, 5])
            outside = math.sqrt(qx * qx + qy * qy + qz * qz)
            if outside > 0.0:
                d = outside
            else:  # inside: distance to the nearest face
                d = min(x - boxes[b, 0], boxes[b, 3] - x, y - boxes[b, 1], boxes[b, 4] - y,
                        z - boxes[b, 2], boxes[b, 5] - z)
            best = min(best, d)
        for c in range(cylinders.shape[0]):
            rho = math.hypot(x - cylinders[c, 0], y - cylinders[c, 1])
            dr = rho - cylinders[c, 2]
            dz = max(cylinders[c, 3] - z, z - cylinders[c, 4])
            if dr <= 0.0 and dz <= 0.0:
                d = min(-dr, -dz)
            else:
                d = math.hypot(max(dr, 0.0), max(dz, 0.0))
            best = min(best, d)
        out[n] = best


# ------------------------------------------------------------------------- composite objects
def person(x: float, y: float, height: float = 1.75) -> tuple[np.ndarray, np.ndarray]:
    """A standing person at ``(x, y)``: two legs, a torso, arms and a head (boxes, cylinders)."""
    s = height / 1.75
    legs = [(x, y - 0.1 * s, 0.07 * s, 0.0, 0.85 * s), (x, y + 0.1 * s, 0.07 * s, 0.0, 0.85 * s)]
    head = [(x, y, 0.1 * s, 1.5 * s, 1.72 * s)]
    boxes = [(x - 0.12 * s, y - 0.2 * s, 0.85 * s, x + 0.12 * s, y + 0.2 * s, 1.45 * s),
             (x - 0.05 * s, y - 0.28 * s, 0.8 * s, x + 0.05 * s, y - 0.2 * s, 1.4 * s),
             (x - 0.05 * s, y + 0.2 * s, 0.8 * s, x + 0.05 * s, y + 0.28 * s, 1.4 * s)]
    return np.array(boxes), np.array(legs + head)


def table(x0: float, y0: float, x1: float, y1: float, height: float = 0.9
          ) -> tuple[np.ndarray, np.ndarray]:
    """A table: a 4 cm top at ``height`` over four legs (cylinders of 3 cm radius)."""
    top = [(x0, y0, height - 0.04, x1, y1, height)]
    inset = 0.06
    legs = [(cx, cy, 0.03, 0.0, height - 0.04)
            for cx in (x0 + inset, x1 - inset) for cy in (y0 + inset, y1 - inset)]
    return np.array(top), np.array(legs)


def _walls(x0: float, y0: float, x1: float, y1: float, height: float, t: float = 0.1
           ) -> list[tuple[float, ...]]:
    return [(x0 - t, y0 - t, 0.0, x1 + t, y0, height), (x0 - t, y1, 0.0, x1 + t, y1 + t, height),
            (x0 - t, y0, 0.0, x0, y1, height), (x1, y0, 0.0, x1 + t, y1, height)]


def closed_room() -> Scene:
    """Figure 29a: a closed room with simple shapes and a ceiling — 8 m × 8 m, 2.6 m high,
    the robot starting at the origin facing +x, with a crate, a pillar, a barrel, a low step,
    a cabinet and a shelf. The walls stand 4.4–5.2 m from the robot, within the URG's 5.6 m.
    The faces lie on the centres of the global map's 20 cm cells (10 cm from their edges), so
    that the few-centimetre range noise does not decide the occupancy of whole cells."""
    boxes = [
        *_walls(-3.0, -4.0, 5.0, 4.0, 2.6),
        (2.6, 0.4, 0.0, 3.2, 1.0, 0.8),       # crate
        (2.2, -1.8, 0.0, 2.4, -1.6, 2.6),     # pillar
        (1.8, -0.4, 0.0, 2.0, 0.2, 0.25),     # low step
        (0.8, 3.0, 0.0, 1.6, 4.0, 1.9),       # cabinet against the left wall
        (3.8, -2.6, 0.0, 4.4, -1.6, 1.2),     # shelf
    ]
    cylinders = [(3.8, -0.6, 0.2, 0.0, 1.1)]  # barrel (its rim crosses cells: not aligned)
    return Scene(np.array(boxes), np.array(cylinders), ceiling=2.6, name="closed room")


def open_place() -> Scene:
    """Figure 29b: an open place with two standing people and a table 0.9 m high (no
    ceiling, no walls)."""
    b1, c1 = person(3.1, -1.1)
    b2, c2 = person(2.7, 1.3, 1.65)
    bt, ct = table(2.23, -0.37, 3.37, 0.43, 0.9)
    return Scene(np.concatenate([b1, b2, bt]), np.concatenate([c1, c2, ct]), name="open place",
                 table_top=(2.23, -0.37, 3.37, 0.43, 0.9))


def building(size: float = 20.0, height: float = 2.4) -> Scene:
    """A building-sized scene: ``size × size`` metres of rooms (a 4 × 4 grid of 5 m rooms with
    doorways), walls 2.4 m high, and some furniture; no ceiling. For the memory and speed
    comparison with OctoMap."""
    half = size / 2.0
    t = 0.1
    boxes = _walls(-half, -half, half, half, height, t)
    n = 4
    step = size / n
    door = 1.0
    for k in range(1, n):
        c = -half + k * step
        for m in range(n):  # wall segments between rooms, each with a door in the middle
            lo, hi = -half + m * step, -half + (m + 1) * step
            mid = 0.5 * (lo + hi)
            for a, b in ((lo, mid - door / 2), (mid + door / 2, hi)):
                boxes.append((c - t / 2, a, 0.0, c + t / 2, b, height))   # along y
                boxes.append((a, c - t / 2, 0.0, b, c + t / 2, height))   # along x
    rng = np.random.default_rng(7)
    for _ in range(24):
        x, y = rng.uniform(-half + 0.6, half - 0.6, 2)
        w, d = rng.uniform(0.3, 1.0, 2)
        boxes.append((x, y, 0.0, x + w, y + d, float(rng.uniform(0.4, 1.8))))
    return Scene(np.array(boxes), name="building")
