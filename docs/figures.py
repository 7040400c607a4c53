"""The figures of docs/design.md, drawn from the library itself (so they follow the code).

    python docs/figures.py            # writes docs/img/bay-window-*.png

* ``bay-window-from-above.png``: the three panes of the default bay window in ``base_link``
  seen from above, with the frame, each pane's column axis ``u`` and inward normal ``n``, the
  sectors' edges, and a point's central projection onto its column and its elevation.
* ``bay-window-strip.png``: the elevation layer of a window after one insert, as the
  ``rows × 3·cols`` strip (right → front → left), with the row and column conventions.

Needs matplotlib (``pip install "baywindow[plot]"``). The geometry comes from
:class:`baywindow.SlidingBayWindowMap` (``panes``, ``cell_of``, ``position_of``, ``strip``)
and the default configuration; nothing here restates it.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from baywindow import Config, SlidingBayWindowMap

OUT = Path(__file__).resolve().parent / "img"
COLOURS = {"right": "tab:blue", "front": "tab:orange", "left": "tab:green"}


def _arrow(ax, start, vec, colour, label=None, **kw):
    ax.annotate("", xy=(start[0] + vec[0], start[1] + vec[1]), xytext=(start[0], start[1]),
                arrowprops={"arrowstyle": "-|>", "color": colour, "lw": 1.6, **kw})
    if label:
        ax.text(start[0] + 1.15 * vec[0], start[1] + 1.15 * vec[1], label, color=colour,
                ha="center", va="center", fontsize=10)


def from_above(bay: SlidingBayWindowMap, path: Path) -> None:
    """The panes seen from above, in ``base_link`` (x forward, y left)."""
    cfg = bay.config
    fig, ax = plt.subplots(figsize=(6.4, 6.4))
    for pane in bay.panes:
        c = COLOURS[pane.name]
        lo, hi = pane.edge_lo, pane.edge_hi
        ax.plot([lo[0], hi[0]], [lo[1], hi[1]], color=c, lw=4, solid_capstyle="butt",
                label=f"{pane.name} (pane {pane.index})")
        # the sector: the azimuths between the pane's outer edges, seen from the origin
        for e in (lo, hi):
            ax.plot([0, e[0]], [0, e[1]], color=c, lw=0.6, ls=":")
        # cell columns: a tick at every fifth column centre, and the first column's index
        for col in range(0, bay.cols, 5):
            p = bay.position_of(pane.name, bay.rows // 2, col)
            q = p[:2] + 0.08 * pane.normal[:2]
            ax.plot([p[0], q[0]], [p[1], q[1]], color=c, lw=1)
        for col, side in ((0, -1.0), (bay.cols - 1, 1.0)):
            p = bay.position_of(pane.name, bay.rows // 2, col)
            t = p[:2] + 0.3 * side * pane.col_axis[:2] - 0.12 * pane.normal[:2]
            ax.text(t[0], t[1], f"col {col}", color=c, fontsize=7, ha="center", va="center")
        o = pane.origin
        behind = o[:2] - 0.2 * pane.normal[:2]  # drawn behind the pane, where it shows
        _arrow(ax, behind, 0.6 * pane.col_axis[:2], c, "u")
        _arrow(ax, o[:2], 0.6 * pane.normal[:2], c, "n")
    # base_link
    _arrow(ax, (0.0, 0.0), (0.8, 0.0), "black", "x")
    _arrow(ax, (0.0, 0.0), (0.0, 0.8), "black", "y")
    ax.plot(0, 0, "ko", ms=4)
    ax.text(-0.15, -0.25, "base_link", fontsize=9, ha="right")
    # a point, the ray of its column (central projection) and its elevation
    p = np.array([3.3, -0.8, cfg.map_elevation])
    name, _row, col = bay.cell_of(p)
    pane = bay.panes[[q.name for q in bay.panes].index(name)]
    # the column is where the ray from the origin through p meets the pane
    n2, o2 = pane.normal[:2], pane.origin[:2]
    meet = p[:2] * float(n2 @ o2) / float(n2 @ p[:2])
    ax.plot([0, meet[0]], [0, meet[1]], color="0.35", lw=0.8)
    h = float(pane.normal @ (p - pane.origin))
    foot = p[:2] - h * pane.normal[:2]
    ax.plot([foot[0], p[0]], [foot[1], p[1]], color="crimson", lw=2)
    ax.plot(*p[:2], "o", color="crimson", ms=5)
    ax.text(p[0] - 0.1, p[1] - 0.28, f"p: {name} pane, col {col}\nelevation h = {h:.2f} m",
            color="crimson", fontsize=8, ha="right", va="top")
    # map_distance and the side panes' angle
    ax.annotate("", xy=(cfg.map_distance, -2.95), xytext=(0, -2.95),
                arrowprops={"arrowstyle": "<->", "color": "0.3"})
    ax.text(cfg.map_distance / 2, -3.05, f"map_distance d = {cfg.map_distance:g} m",
            ha="center", va="top", fontsize=8, color="0.3")
    hinge = bay.panes[1].edge_hi
    alpha = cfg.angle_rad
    arc = np.linspace(math.pi / 2, math.pi / 2 + alpha, 30)
    ax.plot(hinge[0] + 0.5 * np.cos(arc), hinge[1] + 0.5 * np.sin(arc), color="0.3", lw=0.8)
    ax.plot([hinge[0], hinge[0]], [hinge[1], hinge[1] + 0.8], color="0.3", lw=0.6, ls="--")
    ax.text(hinge[0] + 0.1, hinge[1] + 0.65,
            f"α = map_angle·π/2\n= {math.degrees(alpha):.1f}°", fontsize=8, color="0.3")
    ax.set_aspect("equal")
    ax.set_xlim(-0.9, 5.0)
    ax.set_ylim(-3.4, 3.4)
    ax.set_xlabel("x (m, forward)")
    ax.set_ylabel("y (m, left)")
    ax.grid(alpha=0.25)
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title(f"The default bay window from above ({bay.cols} columns a pane, "
                 f"{cfg.map_resolution * 100:g} cm)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _scene_points() -> np.ndarray:
    """A wall 3.8 m ahead, a box on the right, a cupboard's side on the left (base_link)."""
    ys, zs = np.meshgrid(np.linspace(-3.5, 3.5, 300), np.linspace(0.0, 2.2, 120))
    wall = np.column_stack([np.full(ys.size, 3.8), ys.ravel(), zs.ravel()])
    bx, bz = np.meshgrid(np.linspace(-1.6, -0.6, 60), np.linspace(0.0, 0.9, 50))
    box = np.column_stack([np.full(bx.size, 2.6), bx.ravel(), bz.ravel()])
    sx, sz = np.meshgrid(np.linspace(0.8, 2.6, 80), np.linspace(0.0, 1.5, 60))
    side = np.column_stack([sx.ravel(), np.full(sx.size, 2.3), sz.ravel()])  # a cupboard's side
    return np.vstack([wall, box, side])


def strip(bay: SlidingBayWindowMap, path: Path) -> None:
    """The elevation layer as the dissertation's strip, after inserting a small scene."""
    bay.insert(_scene_points())
    s = bay.strip("elevation")  # noqa: B005  (the map's strip, not str.strip)
    cols, rows = bay.cols, bay.rows
    fig, ax = plt.subplots(figsize=(8.0, 3.6))
    im = ax.imshow(s, origin="lower", cmap="viridis", interpolation="nearest",
                   extent=(-0.5, 3 * cols - 0.5, -0.5, rows - 0.5))
    for k, pane in enumerate(bay.panes):
        if k:
            ax.axvline(k * cols - 0.5, color="white", lw=1.5)
        ax.text(k * cols + cols / 2 - 0.5, rows + 0.6, f"{pane.name} (pane {k})",
                ha="center", va="bottom", color=COLOURS[pane.name], fontsize=9)
    centre = rows // 2
    ax.axhline(centre, color="white", lw=0.6, ls=":")
    ax.text(3 * cols - 0.2, centre + 0.4, f"row {centre}: z = map_elevation", color="white",
            fontsize=7, ha="right", va="bottom")
    ax.set_xlabel("strip column = pane · cols + col  (col grows counter-clockwise seen "
                  "from above: right → left)", fontsize=8)
    ax.set_ylabel("row (grows with z)", fontsize=8)
    ax.set_ylim(-0.5, rows + 2.5)
    cb = fig.colorbar(im, ax=ax, fraction=0.03, pad=0.02)
    cb.set_label("elevation h (m towards the robot); empty: NaN", fontsize=8)
    ax.set_title("strip('elevation'): the layer (rows, 3, cols) reshaped to "
                 f"rows × 3·cols = {rows} × {3 * cols}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    OUT.mkdir(exist_ok=True)
    cfg = Config().local_map
    from_above(SlidingBayWindowMap(cfg), OUT / "bay-window-from-above.png")
    strip(SlidingBayWindowMap(cfg), OUT / "bay-window-strip.png")
    print(f"wrote {OUT / 'bay-window-from-above.png'} and {OUT / 'bay-window-strip.png'}")


if __name__ == "__main__":
    main()
