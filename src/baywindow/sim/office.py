"""A realistic office for the navigation-fidelity runs: a room, a corridor and doorways, solid
desks and a table, chairs, thin poles, pillars, two low steps, a bin, a stool, and two people
who walk through and leave — placed off the global grid by a per-seed sub-cell offset.

The robot drives a loop of about 70 s with four left turns: along the room, through a doorway
into the corridor, down the corridor, and back through a second doorway. The scene and the
path are laid out in the office's own frame, with the robot starting at its origin facing +x;
:func:`office` moves the whole office (path included) by a random offset of less than one
20 cm cell, so that no face lies on a cell centre or a cell edge by construction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..geometry import Pose2D
from .scene import Mover, Scene, _walls, person
from .simulator import Path

__all__ = ["Office", "office"]

#: Height of the office's solid desks and of its table, metres.
DESK_HEIGHT = 0.74
TABLE_HEIGHT = 0.78


@dataclass(frozen=True)
class Office:
    """One office run's world.

    Attributes
    ----------
    scene : Scene
        The office, with its two walking people as movers.
    path : Path
        The robot's drive (about 70 s, four turns).
    offset : tuple of float
        ``(dx, dy)`` the office was moved by from its own frame, metres.
    sweep_phase : float
        Where in its sweep the motor stands when the run starts, as a fraction of the way from
        its low limit to its high one (``[0, 1)``, per seed): with the office and the path
        moved together, it is what varies which azimuths the scan planes take, and so what
        falls between them.
    named : dict
        Footprints ``(x0, y0, x1, y1)`` in ``map`` of the objects a planner must never see as
        free, by kind (``"desk"``, ``"step"``, ``"pole"``, ``"pillar"``, ...), for the per-kind
        false-free check.
    """

    scene: Scene
    path: Path
    offset: tuple[float, float]
    named: dict[str, list[tuple[float, float, float, float]]]
    sweep_phase: float = 0.0


class Layout:
    """A scene being laid out: its boxes and cylinders, and the footprints ``(x0, y0, x1, y1)``
    of the named ones by kind (for the per-kind false-free check)."""

    def __init__(self) -> None:
        self.boxes: list[tuple[float, ...]] = []
        self.cyls: list[tuple[float, ...]] = []
        self.named: dict[str, list[tuple[float, float, float, float]]] = {}

    def add(self, kind: str, box: tuple[float, ...]) -> None:
        """A named box ``(x0, y0, z0, x1, y1, z1)``."""
        self.boxes.append(box)
        self.named.setdefault(kind, []).append((box[0], box[1], box[3], box[4]))

    def add_cyl(self, kind: str, c: tuple[float, ...]) -> None:
        """A named cylinder ``(x, y, radius, z0, z1)``."""
        self.cyls.append(c)
        self.named.setdefault(kind, []).append((c[0] - c[2], c[1] - c[2], c[0] + c[2],
                                                c[1] + c[2]))


def _chair(x: float, y: float) -> tuple[list, list]:
    """A chair at ``(x, y)``: four thin legs, a seat 45 cm high, a backrest on its −x side."""
    s = 0.21
    legs = [(x + dx, y + dy, 0.012, 0.0, 0.43) for dx in (-0.18, 0.18) for dy in (-0.18, 0.18)]
    boxes = [(x - s, y - s, 0.43, x + s, y + s, 0.47),
             (x - s, y - s, 0.47, x - s + 0.04, y + s, 0.9)]
    return boxes, legs


def office(seed: int = 0) -> Office:
    """The office of ``seed``: the same layout, moved by a seed's sub-cell offset (uniform in
    ``[0, 0.2)`` m on each axis), the people's tracks jittered by up to 0.3 s, and the motor's
    place in its sweep at the start (``sweep_phase``, uniform)."""
    rng = np.random.default_rng(1000 + seed)
    ox, oy = (float(v) for v in rng.uniform(0.0, 0.2, 2))
    h = 2.6
    lay = Layout()
    boxes, cyls, named, add, add_cyl = lay.boxes, lay.cyls, lay.named, lay.add, lay.add_cyl

    # the shell: room A (y < 1.0), the corridor (1.1 < y < 3.0), room B beyond (y > 3.1)
    boxes += _walls(-2.5, -3.5, 6.5, 6.0, h)
    for a, b in ((-2.5, -1.5), (-0.5, 3.5), (4.5, 6.5)):       # room A | corridor, two doors
        boxes.append((a, 1.0, 0.0, b, 1.1, h))
    for a, b in ((-2.5, 1.5), (2.5, 6.5)):                     # corridor | room B, one door
        boxes.append((a, 3.0, 0.0, b, 3.1, h))
    # room A's furniture
    add("desk", (2.0, -1.6, 0.0, 3.4, -0.9, DESK_HEIGHT))
    add("desk", (5.2, -0.6, 0.0, 6.4, 0.4, DESK_HEIGHT))
    add("table", (0.4, -3.0, 0.0, 1.8, -2.2, TABLE_HEIGHT))
    for cx, cy in ((2.7, -0.55), (1.1, -1.95)):
        b, c = _chair(cx, cy)
        for bx in b:
            add("chair", bx)
        for cl in c:
            add_cyl("chair", cl)
    add("step", (1.3, 0.45, 0.0, 2.3, 0.95, 0.18))             # a low platform by the wall
    add("step", (-2.4, -3.4, 0.0, -1.4, -2.6, 0.12))           # a lower one in a corner
    add("pillar", (4.9, -2.4, 0.0, 5.2, -2.1, h))
    add("pillar", (-0.2, 2.75, 0.0, 0.05, 3.0, h))             # in the corridor, by its wall
    add_cyl("pole", (3.1, 0.62, 0.015, 0.0, 1.6))              # a 3 cm pole (a lamp stand)
    add_cyl("pole", (-1.9, -0.9, 0.02, 0.0, 1.9))              # a 4 cm coat stand
    add_cyl("bin", (0.9, -1.0, 0.14, 0.0, 0.42))
    add_cyl("stool", (4.4, -1.3, 0.17, 0.0, 0.46))
    # corridor clutter: a cabinet against the far wall
    add("cabinet", (5.4, 2.5, 0.0, 6.4, 2.95, 1.2))

    # two people who walk through and leave
    jit = rng.uniform(-0.3, 0.3, 2)
    pb, pc = person(0.0, 0.0, 1.7)
    walker_a = Mover(pb, pc, np.array([
        (0.0, 3.2, -2.6), (8.0 + jit[0], 3.2, -2.6),      # stands in the robot's view ...
        (16.0 + jit[0], 0.0, -1.8),                       # ... walks west ...
        (22.0 + jit[0], -1.8, -2.0)]), name="person A")   # ... and stays in the far corner
    walker_b = Mover(pb, pc, np.array([
        (0.0, 2.0, 4.5), (24.0 + jit[1], 2.0, 4.5),       # in room B, out of view
        (27.0 + jit[1], 2.0, 2.3), (30.0 + jit[1], 2.0, 2.3),   # steps into the corridor
        (34.0 + jit[1], 2.0, 4.5)]), name="person B")     # and goes back into room B

    def moved(b: tuple[float, ...]) -> tuple[float, ...]:
        return (b[0] + ox, b[1] + oy, b[2], b[3] + ox, b[4] + oy, b[5])

    def moved_mover(m: Mover) -> Mover:
        tr = m.track.copy()
        tr[:, 1] += ox
        tr[:, 2] += oy
        return Mover(m.boxes, m.cylinders, tr, name=m.name)

    scene = Scene(np.array([moved(b) for b in boxes]),
                  np.array([(c[0] + ox, c[1] + oy, *c[2:]) for c in cyls]),
                  ceiling=h, name="office",
                  movers=(moved_mover(walker_a), moved_mover(walker_b)))
    named = {k: [(a + ox, b + oy, c + ox, d + oy) for a, b, c, d in v]
             for k, v in named.items()}
    path = Path([("forward", 4.0), ("turn", math.pi / 2), ("forward", 2.0),
                 ("turn", math.pi / 2), ("forward", 5.0), ("turn", math.pi / 2),
                 ("forward", 2.0), ("turn", math.pi / 2), ("forward", 1.0)],
                start=Pose2D(ox, oy, 0.0), speed=0.25, turn_rate=0.5, wait=2.0)
    # drawn last, from its own stream, so that the layout of every seed stays as it was
    phase = float(np.random.default_rng(7000 + seed).uniform(0.0, 1.0))
    return Office(scene, path, (ox, oy), named, phase)
