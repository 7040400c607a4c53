"""The sliding bay window: three vertical elevation grids standing in front of the robot."""

from __future__ import annotations

import numpy as np

from ..config import LocalMapConfig
from ..geometry import PANE_NAMES, Pane, Pose2D, bay_window_panes, cells_per_side
from . import _kernels as K
from ._common import STAMP_TICK, InsertStats, age_ticks, check_points, stamp_ticks

__all__ = ["SlidingBayWindowMap"]


class SlidingBayWindowMap:
    """The local map of the sliding bay window method (dissertation 4.1.1, DESIGN §3).

    Three vertical panes — right, front, left — stand in front of the robot and move with it.
    Each cell holds the **elevation** of the closest reading that projects onto it: the signed
    distance from the pane towards the robot, metres (positive = closer to the robot than the
    pane). Points arrive in ``base_link``.

    Layers, each of shape ``(rows, 3, cols)`` (row grows with z; pane 0 right, 1 front, 2 left;
    column grows counter-clockwise seen from above, so ``reshape(rows, 3 * cols)`` is the
    dissertation's concatenated ``s × 3s`` strip):

    ============== ======= =====================================================================
    layer          dtype   meaning
    ============== ======= =====================================================================
    ``elevation``  float32 elevation ``h``, metres; NaN where the cell holds nothing
    ``res_col``    int16   column rounding residual, fixed point over ``[−r/2, r/2]``
    ``res_row``    int16   row (vertical) rounding residual, same encoding
    ``flags``      uint8   bit 0 read, bit 1 derived (filled in by compensation, not read)
    ``stamp``      uint16  time of the last reading, 0.1 s ticks modulo 6553.6 s
    ============== ======= =====================================================================

    The residual layers exist only with ``error_compensation`` (they are what makes
    :meth:`to_points` exact, and the dissertation's variant without them is what
    ``error_compensation: false`` reproduces). 11 bytes per cell with them, 7 without; the
    dissertation's grids held three float32-or-larger layers (table 4).

    Parameters
    ----------
    config : LocalMapConfig
        Geometry and resolution of the window.

    Examples
    --------
    >>> import numpy as np
    >>> from baywindow import Config, SlidingBayWindowMap
    >>> bay = SlidingBayWindowMap(Config().local_map)
    >>> bay.insert(np.array([[3.0, 0.0, 1.0]]))
    1
    >>> bay.cell_of([3.0, 0.0, 1.0])
    ('front', 15, 15)
    >>> float(bay.elevation("front")[15, 15])
    1.0
    """

    LAYERS = ("elevation", "res_col", "res_row", "flags", "stamp")

    def __init__(self, config: LocalMapConfig) -> None:
        if not isinstance(config, LocalMapConfig):
            raise TypeError(f"config is a {type(config).__name__}: expected a LocalMapConfig")
        self.config = config
        self.resolution = config.map_resolution
        self.rows = cells_per_side(config.length, self.resolution)
        self.cols = cells_per_side(config.width, self.resolution)
        self.panes: tuple[Pane, Pane, Pane] = bay_window_panes(config)
        self.has_residuals = bool(config.error_compensation)
        self._origins = np.array([p.origin for p in self.panes])
        self._col_axes = np.array([p.col_axis for p in self.panes])
        self._normals = np.array([p.normal for p in self.panes])
        self._edges_lo = np.array([p.edge_lo for p in self.panes])
        self._edges_hi = np.array([p.edge_hi for p in self.panes])
        shape = (self.rows, 3, self.cols)
        self.elevation_layer = np.full(shape, np.nan, dtype=np.float32)
        res_shape = shape if self.has_residuals else (0, 0, 0)
        self.res_col = np.zeros(res_shape, dtype=np.int16)
        self.res_row = np.zeros(res_shape, dtype=np.int16)
        self.flags = np.zeros(shape, dtype=np.uint8)
        self.stamp = np.zeros(shape, dtype=np.uint16)
        self._all_panes = np.ones(3, dtype=np.bool_)
        self.last_insert = InsertStats()

    # ------------------------------------------------------------------ properties
    @property
    def shape(self) -> tuple[int, int, int]:
        """Layer shape ``(rows, 3, cols)``."""
        return (self.rows, 3, self.cols)

    @property
    def nbytes(self) -> int:
        """Bytes held by the layers (the map's memory, as in dissertation table 4)."""
        return sum(a.nbytes for a in (self.elevation_layer, self.res_col, self.res_row,
                                      self.flags, self.stamp))

    @property
    def read_count(self) -> int:
        """Number of cells that hold a reading."""
        return int(np.count_nonzero(self.flags & K.READ))

    def pane(self, name: str) -> Pane:
        """The geometry of pane ``name`` (``"right"``, ``"front"`` or ``"left"``)."""
        return self.panes[self._pane_index(name)]

    def layer(self, layer: str, pane: str | None = None) -> np.ndarray:
        """A layer as stored, for all panes ``(rows, 3, cols)`` or one pane ``(rows, cols)``.

        Returns a view: write to it only if you mean to change the map. Residual layers are
        returned decoded, in metres (a new array).
        """
        if layer not in self.LAYERS:
            raise ValueError(f"layer = {layer!r}: expected one of {', '.join(self.LAYERS)}")
        if layer in ("res_col", "res_row"):
            if not self.has_residuals:
                raise ValueError(f"layer = {layer!r}: this map keeps no residuals "
                                 "(error_compensation is false)")
            raw = self.res_col if layer == "res_col" else self.res_row
            arr = raw.astype(np.float64) * (self.resolution / K.RESIDUAL_SCALE)
        else:
            arr = {"elevation": self.elevation_layer, "flags": self.flags,
                   "stamp": self.stamp}[layer]
        return arr if pane is None else arr[:, self._pane_index(pane), :]

    def elevation(self, pane: str) -> np.ndarray:
        """Elevation of one pane, ``(rows, cols)`` float32 metres, NaN where unread (a view)."""
        return self.elevation_layer[:, self._pane_index(pane), :]

    def read_mask(self, pane: str | None = None) -> np.ndarray:
        """Boolean mask of the cells that hold a reading."""
        m = (self.flags & K.READ).astype(bool)
        return m if pane is None else m[:, self._pane_index(pane), :]

    def strip(self, layer: str = "elevation") -> np.ndarray:
        """A layer as the dissertation's ``rows × 3·cols`` strip (right → front → left)."""
        return self.layer(layer).reshape(self.rows, 3 * self.cols)

    # ------------------------------------------------------------------ positions ↔ cells
    def _pane_index(self, name: str) -> int:
        try:
            return PANE_NAMES.index(name)
        except ValueError:
            raise ValueError(f"pane = {name!r}: expected one of "
                             f"{', '.join(PANE_NAMES)}") from None

    def cells_of(self, point: object) -> list[tuple[str, int, int]]:
        """Every ``(pane, row, col)`` a ``base_link`` point would be assigned to (0, 1 or 2)."""
        p = np.asarray(point, dtype=np.float64)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ValueError(f"point = {point!r}: expected three finite coordinates")
        x, y, z = p
        r = self.resolution
        i = int(np.floor((z - self.config.map_elevation) / r + 0.5 * (self.rows - 1) + 0.5))
        if not 0 <= i < self.rows:
            return []
        out = []
        for k, pane in enumerate(self.panes):
            lo, hi = pane.edge_lo, pane.edge_hi
            if lo[0] * y - lo[1] * x < 0.0 or x * hi[1] - y * hi[0] < 0.0:
                continue
            c = (x - pane.origin[0]) * pane.col_axis[0] + (y - pane.origin[1]) * pane.col_axis[1]
            j = int(np.floor(c / r + 0.5 * (self.cols - 1) + 0.5))
            if 0 <= j < self.cols:
                out.append((PANE_NAMES[k], i, j))
        return out

    def cell_of(self, point: object) -> tuple[str, int, int] | None:
        """The ``(pane, row, col)`` a ``base_link`` point is assigned to, or ``None``.

        A point near a hinge can belong to two panes; this returns the first in strip order
        (right, front, left) — :meth:`cells_of` returns both.
        """
        cells = self.cells_of(point)
        return cells[0] if cells else None

    def position_of(self, pane: str, row: int, col: int) -> np.ndarray:
        """Centre of cell ``(pane, row, col)`` on the pane's plane, in ``base_link``, metres."""
        k = self._pane_index(pane)
        if not (0 <= row < self.rows and 0 <= col < self.cols):
            raise ValueError(f"cell ({row}, {col}) outside the {self.rows} × {self.cols} pane")
        pn = self.panes[k]
        c = (col - 0.5 * (self.cols - 1)) * self.resolution
        v = (row - 0.5 * (self.rows - 1)) * self.resolution
        return pn.origin + c * pn.col_axis + np.array([0.0, 0.0, v])

    # ------------------------------------------------------------------ updates
    def clear(self) -> None:
        """Forget every reading."""
        self.elevation_layer.fill(np.nan)
        self.res_col.fill(0)
        self.res_row.fill(0)
        self.flags.fill(0)
        self.stamp.fill(0)

    def insert(self, points: object, stamp: float = 0.0) -> int:
        """Insert a cloud in ``base_link``, in scan order; return how many cells it wrote.

        Runs the sequential neighbour filter (a point closer than half a resolution to the last
        kept point is dropped), then assigns every kept point to the pane(s) whose azimuth
        sector holds it. Within one call, the reading closest to the robot wins a cell; a cell
        written by this call loses what it held before.

        Parameters
        ----------
        points : array_like, shape (N, 3)
            Points in ``base_link``, metres, in the sensor's order. Points with a NaN or inf
            coordinate, or farther than ``max_range``, are dropped and counted in
            :attr:`last_insert`.
        stamp : float
            Time of the readings, seconds (stored in 0.1 s ticks).

        Returns
        -------
        int
            Distinct cells written.

        Raises
        ------
        ValueError
            On a wrong shape or dtype; the map is left untouched.
        """
        pts = check_points(points)
        st = np.array([stamp_ticks(stamp)], dtype=np.uint16)
        n = pts.shape[0]
        keep = np.empty(n, dtype=np.int64)
        n_kept, n_nonfinite, n_far = K.neighbour_filter(
            pts, 0.5 * self.resolution, self.config.max_range, keep)
        n_assigned, n_written = self._assign(pts, keep, n_kept, st)
        self.last_insert = InsertStats(
            received=n, nonfinite=n_nonfinite, too_far=n_far,
            filtered=n - n_nonfinite - n_far - n_kept, assigned=n_assigned,
            outside=n_kept - n_assigned, cells_written=n_written)
        return n_written

    def _assign(self, pts, idx, n_idx, stamps):
        return K.bay_assign(pts, idx, n_idx, self._origins, self._col_axes, self._normals,
                            self._edges_lo, self._edges_hi, self.config.map_elevation,
                            self.resolution, self.elevation_layer, self.res_col, self.res_row,
                            self.has_residuals, self.flags, self.stamp, stamps)

    def to_points(self, pane: str | None = None, *,
                  return_stamps: bool = False) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """One point per read cell, in ``base_link``.

        With residuals kept (``error_compensation``) each point is the reading that won its
        cell, exact to float32 precision; without them, the cell centre at the stored
        elevation. A reading near a hinge that went to two panes comes back twice.

        Parameters
        ----------
        pane : str, optional
            Only this pane's cells.
        return_stamps : bool
            Also return each cell's time stamp (uint16 ticks of 0.1 s).

        Returns
        -------
        points_base : ndarray, shape (N, 3), float64
        stamps : ndarray, shape (N,), uint16
            Only with ``return_stamps``.
        """
        mask = self._all_panes
        if pane is not None:
            mask = np.zeros(3, dtype=np.bool_)
            mask[self._pane_index(pane)] = True
        n_max = self.read_count
        out = np.empty((n_max, 3), dtype=np.float64)
        stamps = np.empty(n_max, dtype=np.uint16)
        n = K.bay_to_points(self._origins, self._col_axes, self._normals,
                            self.config.map_elevation, self.resolution, self.elevation_layer,
                            self.res_col, self.res_row, self.has_residuals, self.flags, mask,
                            out, self.stamp, stamps)
        if return_stamps:
            return out[:n], stamps[:n]
        return out[:n]

    def move(self, delta: Pose2D) -> int:
        """Compensate the robot's motion ``delta`` (expressed in the previous ``base_link``).

        Transform compensation: every read cell becomes a point, is moved by the inverse
        motion ``R(−Δyaw)·(p − Δt)``, and is re-assigned with the rule of :meth:`insert` (no
        neighbour filter); cells it no longer reaches are cleared. Returns the number of cells
        that hold data afterwards.

        Only the plain transform is implemented so far: the empty-column repair and the shift
        method of DESIGN §3 are not (``compensation: shift`` raises ``NotImplementedError``).
        """
        if not isinstance(delta, Pose2D):
            raise TypeError(f"delta is a {type(delta).__name__}: expected a Pose2D")
        if self.config.compensation != "transform":
            raise NotImplementedError("compensation 'shift' is not implemented yet")
        if delta.x == 0.0 and delta.y == 0.0 and delta.yaw == 0.0:
            return self.read_count
        pts, stamps = self.to_points(return_stamps=True)
        K.rigid_inverse_2d(pts, delta.x, delta.y, delta.yaw)
        self.clear()
        idx = np.arange(pts.shape[0], dtype=np.int64)
        self._assign(pts, idx, pts.shape[0], stamps)
        return self.read_count

    def clear_older_than(self, now: float, max_age: float) -> int:
        """Forget readings older than ``max_age`` seconds at time ``now``; return how many.

        Stamps wrap every 6553.6 s, so ``max_age`` must be below that and this should run at
        least that often.
        """
        if not 0.0 <= max_age < 6553.0:
            raise ValueError(f"max_age = {max_age!r}: must lie in [0, 6553) seconds")
        old = (age_ticks(self.stamp, now) > max_age / STAMP_TICK) & (self.flags != 0)
        n = int(np.count_nonzero(old))
        self.elevation_layer[old] = np.nan
        self.flags[old] = 0
        if self.has_residuals:
            self.res_col[old] = 0
            self.res_row[old] = 0
        return n

    def __repr__(self) -> str:
        c = self.config
        return (f"SlidingBayWindowMap(3 × {self.rows} × {self.cols} cells at "
                f"{c.map_resolution} m, d={c.map_distance} m, e={c.map_elevation} m, "
                f"α={np.degrees(c.angle_rad):.1f}°, {self.read_count} read, {self.nbytes} B)")
