"""Pictures of the maps (matplotlib, Agg backend): the three panes, the global floor and ceiling,
and the occupancy grid beside the ground truth. Axes in metres, colour bars in metres.

matplotlib is an optional dependency: ``pip install baywindow[plot]``.
"""

from __future__ import annotations

import os
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # annotations only: the pictures go through the map contract's layers
    from matplotlib.figure import Figure

    from ..geometry import Pose2D
    from ..grids import GlobalElevationMap, OmniMap, SlidingBayWindowMap

__all__ = ["plot_global", "plot_local"]


def _pyplot() -> ModuleType:
    try:
        import matplotlib
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("pictures need matplotlib: pip install 'baywindow[plot]'") from exc
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(plt: ModuleType, fig: Figure, path: str | os.PathLike[str], title: str) -> Path:
    if title:
        fig.suptitle(title)
    out = Path(path)
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out


def plot_local(local: SlidingBayWindowMap | OmniMap, path: str | os.PathLike[str],
               title: str = "") -> Path:
    """The local map, written as a PNG: the three panes' ``elevation`` layer (a map whose
    ``elevation`` layer is ``(rows, 3, cols)``: the bay window), or the ``floor`` and
    ``ceiling`` layers of a map of horizontal grids (the omni map), centred on the grid."""
    plt = _pyplot()
    names = local.layer_names
    r = local.resolution
    if "elevation" in names and local.layer("elevation").ndim == 3:
        elev = local.layer("elevation")
        rows, _, cols = elev.shape
        fig, axes = plt.subplots(1, 3, figsize=(13, 4.5), constrained_layout=True)
        ext = [-0.5 * cols * r, 0.5 * cols * r,
               local.config.map_elevation - 0.5 * rows * r,
               local.config.map_elevation + 0.5 * rows * r]
        vals = elev[np.isfinite(elev)]
        vmin, vmax = (float(vals.min()), float(vals.max())) if vals.size else (-1.0, 1.0)
        for k, (ax, name) in enumerate(zip(axes, ("right", "front", "left"), strict=True)):
            im = ax.imshow(elev[:, k, :], origin="lower", extent=ext, cmap="turbo",
                           vmin=vmin, vmax=vmax)
            ax.set(title=f"{name} pane", xlabel="along the pane (m)",
                   ylabel="z in base_link (m)")
        fig.colorbar(im, ax=axes, label="elevation towards the robot (m)")
    elif "floor" in names and "ceiling" in names:
        floor, ceiling = local.layer("floor"), local.layer("ceiling")
        rows, cols = floor.shape
        fig, axes = plt.subplots(1, 2, figsize=(10, 4.5), constrained_layout=True)
        ext = [-0.5 * cols * r, 0.5 * cols * r, -0.5 * rows * r, 0.5 * rows * r]
        for ax, grid, name in ((axes[0], floor, "floor height"),
                               (axes[1], ceiling, "ceiling value")):
            im = ax.imshow(grid, origin="lower", extent=ext, cmap="viridis")
            ax.set(title=f"{local.kind} {name} (m)", xlabel="x from the grid centre (m)",
                   ylabel="y (m)")
            fig.colorbar(im, ax=ax, label="m")
    else:
        raise TypeError(f"cannot picture a {local.kind} map: plot_local draws an elevation "
                        "layer of three panes, or floor and ceiling layers")
    return _save(plt, fig, path, title)


def plot_global(gmap: GlobalElevationMap, path: str | os.PathLike[str], *,
                truth: np.ndarray | None = None, pose: Pose2D | None = None, title: str = "",
                window: float | None = None) -> Path:
    """The global floor and ceiling maps and the occupancy grid (beside the true occupancy,
    when given), as a PNG. ``window`` (metres) crops to a square around the origin."""
    plt = _pyplot()
    n = 4 if truth is not None else 3
    fig, axes = plt.subplots(1, n, figsize=(4.6 * n, 4.4), constrained_layout=True)
    r = gmap.resolution
    ext = [gmap.x0 - r / 2, gmap.x0 + (gmap.cols - 0.5) * r, gmap.y0 - r / 2,
           gmap.y0 + (gmap.rows - 0.5) * r]
    im = axes[0].imshow(gmap.floor, origin="lower", extent=ext, cmap="viridis")
    fig.colorbar(im, ax=axes[0], label="height above the floor (m)")
    axes[0].set_title("global floor")
    im = axes[1].imshow(gmap.ceiling, origin="lower", extent=ext, cmap="magma")
    fig.colorbar(im, ax=axes[1], label="ceiling_height − height (m)")
    axes[1].set_title("global ceiling")
    occ = gmap.occupancy().astype(float)
    shade = np.where(occ < 0, 0.5, np.where(occ > 50, 0.0, 1.0))
    axes[2].imshow(shade, origin="lower", extent=ext, cmap="gray", vmin=0, vmax=1)
    axes[2].set_title("occupancy (black occupied, grey unknown)")
    if truth is not None:
        axes[3].imshow(np.where(truth, 0.0, 1.0), origin="lower", extent=ext, cmap="gray",
                       vmin=0, vmax=1)
        axes[3].set_title("true occupancy")
    for ax in axes:
        ax.set(xlabel="x (m)", ylabel="y (m)")
        if window is not None:
            ax.set_xlim(-window, window)
            ax.set_ylim(-window, window)
        if pose is not None:
            ax.plot([pose.x], [pose.y], "r^", ms=7)
    return _save(plt, fig, path, title)
