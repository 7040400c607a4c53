"""The sliding bay window: three vertical elevation grids standing in front of the robot."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar, NoReturn, cast

import numpy as np

from ..config import ConfigError, LocalMapConfig
from ..geometry import PANE_NAMES, Pane, Pose2D, bay_window_panes, cells_per_side
from . import _bay_kernels as K
from ._common import InsertStats, check_points, finite_time, finite_xyz, stamp_seconds
from .contract import MapState, register_map

__all__ = ["MAX_MOVE", "MoveStats", "SlidingBayWindowMap"]

#: The bay window's stamps are uint8 ticks of this many seconds after :attr:`stamp_epoch`.
LOCAL_STAMP_TICK = 0.25
_STAMP_TOP = 255
#: When a stamp would pass the top tick, the epoch moves on so the newest lands here, leaving
#: 64 ticks (16 s) before the next move; ages are exact up to this many ticks.
_STAMP_REBASE = 191
#: Longest ``max_age`` that :meth:`SlidingBayWindowMap.clear_older_than` can tell, seconds.
MAX_LOCAL_AGE = _STAMP_REBASE * LOCAL_STAMP_TICK
#: Longest translation :meth:`SlidingBayWindowMap.move` takes, metres: no odometry step is
#: that long; a longer one is a unit or overflow error, refused before it changes anything.
MAX_MOVE = 1e8
#: How far from a scan plane (metres) :meth:`SlidingBayWindowMap.clear_by_scan` forgets a
#: reading of a wide object the plane passed through (see there).
WIDE_TOLERANCE = 0.15
#: The fewest neighbouring columns of one row that make an object wide for
#: :meth:`SlidingBayWindowMap.clear_by_scan`: three 10 cm columns are wider than any pole.
WIDE_RUN = 3
_TWO_PI = 2.0 * math.pi


def _checked_motion(delta: object) -> tuple[float, float, float]:
    """``(dx, dy, dyaw)`` of a motion, the yaw wrapped into ``(−π, π]``; TypeError if it is no
    Pose2D, ValueError naming the coordinate if one is not finite or the translation is longer
    than :data:`MAX_MOVE`."""
    if not isinstance(delta, Pose2D):
        raise TypeError(f"delta is a {type(delta).__name__}: expected a Pose2D")
    return _checked_xyyaw(delta.x, delta.y, delta.yaw)


def _checked_xyyaw(dx: float, dy: float, dyaw: float) -> tuple[float, float, float]:
    """:func:`_checked_motion` of a motion given as three floats."""
    if not (math.isfinite(dx) and math.isfinite(dy) and math.isfinite(dyaw)
            and abs(dx) <= MAX_MOVE and abs(dy) <= MAX_MOVE):
        _motion_error(dx, dy, dyaw)
    # IEEE remainder is exact: 2π (the float) wraps to 0.0, not to a rounding crumb
    dyaw = math.remainder(dyaw, _TWO_PI)
    if dyaw == -math.pi:
        dyaw = math.pi
    return dx, dy, dyaw


def _motion_error(dx: float, dy: float, dyaw: float) -> NoReturn:
    """The ValueError of :func:`_checked_xyyaw` naming the first bad coordinate (of a motion
    that has one)."""
    for name, v in (("x", dx), ("y", dy), ("yaw", dyaw)):
        if not math.isfinite(v):
            raise ValueError(f"delta.{name} = {v!r}: must be finite")
    for name, v in (("x", dx), ("y", dy)):
        if abs(v) > MAX_MOVE:
            raise ValueError(f"delta.{name} = {v!r} m: a motion longer than {MAX_MOVE:g} m "
                             "between two moves is no odometry step (a unit error?)")
    raise AssertionError(f"({dx!r}, {dy!r}, {dyaw!r}) is a good motion")


@dataclass(frozen=True)
class MoveStats:
    """What one ``move`` did.

    Attributes
    ----------
    method : str
        ``"transform"``, ``"shift"`` or ``"none"`` (no motion).
    readings : int
        Readings the window held before the move (each once, hinge copies not counted).
    left : int
        Readings whose new position lies outside every pane (transform, and the translation
        of a shift).
    merged : int
        Readings lost to a closer reading in the same cell, with no free column beside it
        (transform, and the translation of a shift), and read cells shifted off an end of
        the strip (the turn of a shift).
    hosted : int
        Readings kept in the column beside their home (gap repair).
    derived : int
        Cells filled with interpolated values (gap repair).
    columns_shifted : int
        Strip columns shifted for the rotation (shift).
    """

    method: str = "none"
    readings: int = 0
    left: int = 0
    merged: int = 0
    hosted: int = 0
    derived: int = 0
    columns_shifted: int = 0


#: The stats of a move by nothing (and before the first).
_NO_MOVE = MoveStats()


@register_map
class SlidingBayWindowMap:
    """The local map of the sliding bay window method (dissertation 4.1.1; docs/design.md).

    Three vertical panes — right, front, left — stand in front of the robot and move with it.
    Each cell holds the **elevation** of the closest surface that projects onto it — the mean
    of its readings within ``merge_within`` resolutions of each other — as the signed distance
    from the pane towards the robot, metres (positive = closer to the robot than the pane).
    Points arrive in ``base_link``.

    Layers, each of shape ``(rows, 3, cols)`` (row grows with z; pane 0 right, 1 front, 2 left;
    column grows counter-clockwise seen from above, so ``reshape(rows, 3 * cols)`` is the
    dissertation's concatenated ``s × 3s`` strip):

    ============== ======= =====================================================================
    layer          dtype   meaning
    ============== ======= =====================================================================
    ``elevation``  float32 elevation ``h``, metres; NaN where the cell holds nothing
    ``res_col``    int16   column rounding residual, fixed point, r/65534 steps over
                           ``[−r/2, r/2]``
    ``res_row``    int8    row (vertical) rounding residual, r/254 steps (a height never
                           changes under planar motion, so it never drifts)
    ``flags``      uint8   bit 0 read; bit 1 derived (interpolated by the motion
                           compensation, not read); bits 2, 3 hosted (the reading's home
                           is the previous / next column); bits 4–6 how many readings
                           were averaged into the cell, less one (7: eight or more)
    ``stamp``      uint8   time of the last reading, 0.25 s ticks after :attr:`stamp_epoch`
                           (which moves on as time passes; older stamps saturate at 0)
    ============== ======= =====================================================================

    The residual layers exist only with ``error_compensation`` (they are what makes
    :meth:`to_points` exact, and the dissertation's variant without them is what
    ``error_compensation: false`` reproduces). 9 bytes per cell with them, 6 without; the
    dissertation's grids held three layers of 4 bytes or more (table 4).

    Beside the layers, ``floor_reach`` ``(3, cols)`` uint16 holds per column the horizontal
    range of the farthest floor reading it has seen, millimetres (0: none): the floor is
    edge-on to a vertical pane, so its cells keep only the nearest floor reading, and the
    global map's field of view needs the farthest (what the beams show free). It is kept only
    when ``floor_max_z`` is given, and only while the robot stands still: any move forgets it
    (it stands for a beam from where the robot was; moved, it would reach past what stood
    nearer).

    Parameters
    ----------
    config : LocalMapConfig
        Geometry and resolution of the window.
    floor_max_z : float, optional
        Readings at or below this height in ``base_link`` (metres) are floor readings for
        ``floor_reach``: ``obstacle_threshold − base_height`` of the global map the window
        feeds (:class:`~baywindow.Mapper` passes it). None keeps no floor reach.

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

    def __init__(self, config: LocalMapConfig, *, floor_max_z: float | None = None) -> None:
        if not isinstance(config, LocalMapConfig):
            raise TypeError(f"config is a {type(config).__name__}: expected a LocalMapConfig")
        if floor_max_z is not None and not math.isfinite(floor_max_z):
            raise ValueError(f"floor_max_z = {floor_max_z!r}: expected a finite height or None")
        self.config = config
        self.floor_max_z = None if floor_max_z is None else float(floor_max_z)
        self.resolution = config.map_resolution
        self.rows = cells_per_side(config.length, self.resolution)
        self.cols = cells_per_side(config.width, self.resolution)
        self.panes: tuple[Pane, Pane, Pane] = bay_window_panes(config)
        self.has_residuals = bool(config.error_compensation)
        self._geom = K.pane_geometry(self.panes)
        self.phi, self.cvec = self._shift_vectors()
        self.step_angle = float(self.phi[(3 * self.cols) // 2])
        self._shift_factors = self.shift_factors()
        shape = (self.rows, 3, self.cols)
        self.elevation_layer = np.full(shape, np.nan, dtype=np.float32)
        res_shape = shape if self.has_residuals else (1, 1, 1)  # a single zero, never written
        self.res_col = np.zeros(res_shape, dtype=np.int16)
        self.res_row = np.zeros(res_shape, dtype=np.int8)
        self.flags = np.zeros(shape, dtype=np.uint8)
        self.stamp = np.zeros(shape, dtype=np.uint8)
        self.floor_reach = np.zeros((3, self.cols), dtype=np.uint16)
        #: Time of stamp tick 0, seconds (set by the first insert).
        self.stamp_epoch: float | None = None
        self._all_panes = np.ones(3, dtype=np.bool_)
        self._last_insert: InsertStats | tuple[int, ...] = InsertStats()
        self._last_move: MoveStats | tuple = _NO_MOVE
        # shift compensation state: yaw accumulated since construction, and the columns
        # shifted for it so far (integers, so no remainder is lost). The along-pane pair is
        # what map files of the former translation shift hold; translations are re-binned
        # exactly now, so it stays zero (kept so those files still load)
        self._yaw_acc = 0.0
        self._yaw_steps = 0
        self._along_acc = np.zeros(3)
        self._along_steps = np.zeros(3, dtype=np.int64)
        self._work: K.MoveWork | None = None  # the transform's working arrays
        self._work_tuple: tuple | None = None  # and as the plain tuple bay_transform takes
        self._one_tick = np.zeros(1, dtype=np.uint8)  # the kernels' stamp for a whole cloud
        # _filled_points' buffers: room for every cell (made on first use)
        self._fill_out: np.ndarray | None = None
        self._fill_stamps: np.ndarray | None = None

    def _arrays(self) -> tuple:
        """The window as the kernels take it: the fields of a
        :class:`~baywindow.grids._bay_kernels.BayArrays`, as a plain tuple (numba types that
        at C speed, a named tuple field by field in Python). Made per call: a layer may be
        replaced, as the tests do with an int64 stamp layer."""
        # BayArrays' field order, written out: making the named tuple first costs half a
        # microsecond of a small scan's insert (tests/test_bay_window.py checks the order)
        return (self._geom, self.config.map_elevation, self.resolution, self.elevation_layer,
                self.res_col, self.res_row, self.has_residuals, self.flags, self.stamp,
                self.floor_reach)

    def _shift_vectors(self) -> tuple[np.ndarray, np.ndarray]:
        """φ (angle each strip column subtends at the robot, radians) and C (distance from each
        column's centre to the circle of radius ``map_distance``, metres), strip order."""
        r, d = self.resolution, self.config.map_distance
        c = (np.arange(self.cols) - 0.5 * (self.cols - 1)) * r
        phi, cvec = [], []
        for p in self.panes:
            centre = p.origin[:2] + c[:, None] * p.col_axis[:2]
            a = centre - 0.5 * r * p.col_axis[:2]
            b = centre + 0.5 * r * p.col_axis[:2]
            cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
            dot = np.sum(a * b, axis=1)
            phi.append(np.abs(np.arctan2(cross, dot)))
            cvec.append(np.hypot(centre[:, 0], centre[:, 1]) - d)
        return np.concatenate(phi), np.concatenate(cvec)

    #: The elevation corrections of a shift step that :meth:`shift_factors` knows.
    SHIFT_CORRECTIONS = ("range", "none", "distance", "equation2", "dissertation")

    def shift_factors(self, correction: str = "range") -> tuple[tuple[np.ndarray, np.ndarray],
                                                                 tuple[np.ndarray, np.ndarray]]:
        """The factors ``(fa, fb)`` of a one-column shift step, ``M_t = fa[t]·M_s + fb[t]``
        for the cell moved from source column ``s`` to destination ``t`` (strip order): first
        for a step towards column 0 (``s = t + 1``), then away from it (``s = t − 1``).

        ``correction`` (see ``docs/design-motion.md``, where each is measured):

        ``"range"`` (what the window uses)
            The reading keeps its horizontal range from the robot, as a rotation does: with
            ``R_j`` the distance from the robot to column ``j``'s centre on its pane and
            ``D_j`` that pane's distance, a reading of elevation ``M_s`` lies at range
            ``ρ = R_s·(D_s − M_s)/D_s``, and ``M_t = D_t − ρ·D_t/R_t``.
        ``"distance"``
            Equation 2's distance term alone, linearised: ``M_t = M_s + (C(t) − C(s))·(d −
            M_s)/d``, ``C`` the distance of each column's centre to the circle of radius ``d``
            (the first-order form of ``"range"`` on the front pane).
        ``"equation2"``
            Both terms of equation 2 as the window had them, destination minus source:
            ``M_t = M_s·(1 − (φ(t) − φ(s))/φ_c) + (C(t) − C(s))·(d − M_s)/d``.
        ``"dissertation"``
            Equation 2 with the dissertation's signs, source minus destination.
        ``"none"``
            Elevations move unchanged.

        Returns
        -------
        ((fa, fb), (fa, fb)) : ndarrays of shape (3·cols,), float64
            Towards column 0, then away from it; ``fa = 1``, ``fb = 0`` where a column has no
            source (it enters empty).
        """
        if correction not in self.SHIFT_CORRECTIONS:
            raise ValueError(f"correction = {correction!r}: expected one of "
                             f"{', '.join(self.SHIFT_CORRECTIONS)}")
        n = 3 * self.cols
        d = self.config.map_distance
        phi, cv = self.phi, self.cvec
        phi_c = phi[n // 2]
        c = (np.arange(self.cols) - 0.5 * (self.cols - 1)) * self.resolution
        dist = np.repeat(self._geom[:, K.G_D], self.cols)  # D of each strip column's pane
        rng = np.concatenate([np.hypot(p.origin[0] + c * p.col_axis[0],
                                       p.origin[1] + c * p.col_axis[1]) for p in self.panes])
        out = []
        for src_off in (1, -1):
            t = np.arange(max(0, -src_off), n - max(0, src_off))
            s = t + src_off
            fa, fb = np.ones(n), np.zeros(n)
            if correction == "range":
                k = (dist[t] * rng[s]) / (rng[t] * dist[s])
                fa[t], fb[t] = k, dist[t] - k * dist[s]
            elif correction == "distance":
                b = (cv[t] - cv[s]) / d
                fa[t], fb[t] = 1.0 - b, b * d
            elif correction in ("equation2", "dissertation"):
                sign = 1.0 if correction == "equation2" else -1.0
                a = 1.0 - sign * (phi[t] - phi[s]) / phi_c
                b = sign * (cv[t] - cv[s]) / d
                fa[t], fb[t] = a - b, b * d
            out.append((fa, fb))
        return out[0], out[1]

    # ------------------------------------------------------------------ properties
    @property
    def shape(self) -> tuple[int, int, int]:
        """Layer shape ``(rows, 3, cols)``."""
        return (self.rows, 3, self.cols)

    @property
    def nbytes(self) -> int:
        """Bytes held by the layers (the map's memory, as in dissertation table 4)."""
        return sum(a.nbytes for a in (self.elevation_layer, self.res_col, self.res_row,
                                      self.flags, self.stamp, self.floor_reach))

    @property
    def read_count(self) -> int:
        """Number of cells that hold a reading."""
        return int(np.count_nonzero(self.flags & K.READ))

    @property
    def filled_count(self) -> int:
        """Number of cells that hold a reading or a derived value."""
        return int(np.count_nonzero(self.flags & K.FILLED))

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
            if layer == "res_col":
                arr = self.res_col.astype(np.float64) * (self.resolution / K.RESIDUAL_SCALE)
            else:
                arr = self.res_row.astype(np.float64) * (self.resolution
                                                         / K.ROW_RESIDUAL_SCALE)
        else:
            arr = cast(np.ndarray, {"elevation": self.elevation_layer, "flags": self.flags,
                                    "stamp": self.stamp}[layer])
        return arr if pane is None else arr[:, self._pane_index(pane), :]

    def elevation(self, pane: str) -> np.ndarray:
        """Elevation of one pane, ``(rows, cols)`` float32 metres, NaN where unread (a view)."""
        return self.elevation_layer[:, self._pane_index(pane), :]

    def read_mask(self, pane: str | None = None) -> np.ndarray:
        """Boolean mask of the cells that hold a reading."""
        m = (self.flags & K.READ).astype(bool)
        return m if pane is None else m[:, self._pane_index(pane), :]

    def filled_mask(self, pane: str | None = None) -> np.ndarray:
        """Boolean mask of the cells that hold a reading or a derived value (finite elevation)."""
        m = (self.flags & K.FILLED).astype(bool)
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
        inv_r = 1.0 / self.resolution
        i = int(np.floor((z - self.config.map_elevation) * inv_r + 0.5 * (self.rows - 1) + 0.5))
        if not 0 <= i < self.rows:
            return []
        out = []
        for k in range(3):  # the kernels' own rule, so the two can never disagree
            j, _tc, _h = K._pane_column(self._geom.reshape(-1), np.uint64(k), float(x),
                                        float(y), inv_r, 0.5 * (self.cols - 1), self.cols)
            if j >= 0:
                out.append((PANE_NAMES[k], i, j))
        return out

    def _project(self, k: int, x: float, y: float) -> float | None:
        """Column coordinate (metres from the pane centre) where the ray from the robot
        through ``(x, y)`` meets pane ``k``, or ``None`` at or behind the robot."""
        ok, c, _h = K._project(self._geom.reshape(-1), np.uint64(k), float(x), float(y))
        return float(c) if ok else None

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
        """Forget every reading (and the kept floor reaches)."""
        self._clear_layers()
        self.floor_reach.fill(0)

    def _clear_layers(self) -> None:
        self.elevation_layer.fill(np.nan)
        self.res_col.fill(0)
        self.res_row.fill(0)
        self.flags.fill(0)
        self.stamp.fill(0)

    def insert(self, points: object, stamp: float | np.ndarray = 0.0) -> int:
        """Insert a cloud in ``base_link``, in scan order; return how many cells it wrote.

        Runs the sequential neighbour filter (a point closer than half a resolution to the last
        kept point is dropped), then assigns every kept point to the pane(s) whose azimuth
        sector holds it. A reading within ``merge_within`` resolutions of the elevation a cell
        holds is the same surface and is averaged in (with a reading from this call, or a plain
        one from before); otherwise, within one call, the reading closest to the robot wins the
        cell, and a cell written by this call loses what it held before. A cell's mean is held in
        double precision while the call runs and stored (float32 elevation, fixed-point
        residuals) when it ends.

        Parameters
        ----------
        points : array_like, shape (N, 3)
            Points in ``base_link``, metres, in the sensor's order. Points with a NaN or inf
            coordinate, or farther than ``max_range``, are dropped and counted in
            :attr:`last_insert`.
        stamp : float or ndarray, shape (N,)
            Time of the readings, seconds (stored in 0.25 s ticks after ``stamp_epoch``,
            ``LOCAL_STAMP_TICK``): one for all, or one per
            point.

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
        st = self._stamp_ticks(stamp, pts.shape[0])
        n = pts.shape[0]
        n_kept, n_nonfinite, n_far, n_assigned, n_written = K.bay_insert(
            pts, 0.5 * self.resolution, self.config.max_range, self._geom,
            self.config.map_elevation, self.resolution, self.elevation_layer, self.res_col,
            self.res_row, self.has_residuals, self.flags, self.stamp, st,
            self.config.merge_within * self.resolution,
            -math.inf if self.floor_max_z is None else self.floor_max_z, self.floor_reach)
        # the counts, made into InsertStats when asked for (making it here cost a microsecond
        # of a scan's eight)
        self._last_insert = (n, n_nonfinite, n_far, n - n_nonfinite - n_far - n_kept,
                             n_assigned, n_kept - n_assigned, n_written)
        return n_written

    @property
    def last_insert(self) -> InsertStats:
        """What the last :meth:`insert` did with its cloud (all zeros before the first)."""
        if not isinstance(self._last_insert, InsertStats):
            self._last_insert = InsertStats(*self._last_insert)
        return self._last_insert

    def to_points(self, pane: str | None = None, *, include_derived: bool = False,
                  return_stamps: bool = False) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """One point per read cell, in ``base_link``.

        With residuals kept (``error_compensation``) each point is the reading that won its
        cell, or the mean of the readings averaged into it: across the pane to float32
        precision, in height to r/254 (the int8 row step) —
        a hosted reading too, its flag names its home column. Without them, each point is the
        home cell's centre at the stored elevation. A reading near a hinge that went to two
        panes comes back twice.

        Parameters
        ----------
        pane : str, optional
            Only this pane's cells.
        include_derived : bool
            Also the cells the motion compensation filled in (interpolated, not read).
        return_stamps : bool
            Also return each cell's time stamp (seconds, to 0.25 s; a reading older than
            :data:`MAX_LOCAL_AGE` may come back as young as that).

        Returns
        -------
        points_base : ndarray, shape (N, 3), float64
        stamps : ndarray, shape (N,), float64
            Only with ``return_stamps``.
        """
        mask = self._all_panes
        if pane is not None:
            mask = np.zeros(3, dtype=np.bool_)
            mask[self._pane_index(pane)] = True
        which = K.FILLED if include_derived else K.READ
        n_max = int(np.count_nonzero(self.flags & which))
        out = np.empty((n_max, 3), dtype=np.float64)
        stamps = np.empty(n_max, dtype=self.stamp.dtype)
        n = K.bay_to_points(self._arrays(), which, mask, out, stamps)
        if return_stamps:
            return out[:n], self._stamp_seconds(stamps[:n])
        return out[:n]

    def _filled_points(self, min_tick: int = 0) -> np.ndarray:
        """``to_points(include_derived=True)`` as a view of a buffer the window keeps (valid
        until the next call; the integration's points): the same kernel, without counting
        the cells first or allocating per call. Only the cells stamped ``min_tick`` or later
        (:meth:`_fresh_tick`)."""
        out, stamps = self._fill_out, self._fill_stamps
        n_cells = self.flags.size
        if (out is None or stamps is None or out.shape[0] < n_cells
                or stamps.dtype != self.stamp.dtype):
            out = self._fill_out = np.empty((n_cells, 3), dtype=np.float64)
            stamps = self._fill_stamps = np.empty(n_cells, dtype=self.stamp.dtype)
        n = K.bay_to_points(self._arrays(), K.FILLED, self._all_panes, out, stamps, min_tick)
        return out[:n]

    def _fresh_tick(self, now: float, max_age: float | None) -> int:
        """The first stamp tick of the readings at most ``max_age`` seconds older than ``now``
        (stamps are rounded to the tick: up to 0.375 s more pass); 0, every reading, with
        ``max_age`` None or not finite or before the first insert; past the last tick, none
        (an integration long after the window's last reading)."""
        if max_age is None or self.stamp_epoch is None or not math.isfinite(max_age):
            return 0
        tick = math.floor((now - max_age - self.stamp_epoch) / LOCAL_STAMP_TICK)
        return min(max(tick, 0), _STAMP_TOP + 1)

    def move(self, delta: Pose2D) -> MoveStats:
        """Compensate the robot's motion ``delta``, expressed in the previous ``base_link``.

        The panes move with the robot, so what they hold moves the other way: a static point
        ``p`` of the old ``base_link`` is at ``R(−Δyaw)·(p − Δt)`` in the new one. The method
        is ``config.compensation``:

        ``transform`` (the default, dissertation 4.1.1)
            Every reading becomes its exact point (cell centre + residuals + elevation along
            the normal; cell centre only without ``error_compensation``), is moved, and is
            re-assigned: the reading closest to the robot wins a cell (a move does not average;
            an averaged cell moves as one reading, with its count). With ``gap_repair``
            (default) the dissertation's empty-column problem is solved: a reading that loses
            its cell is kept in the free column beside it (*hosted*, its position unchanged),
            and a one-column gap that opens between two neighbouring readings of one surface is
            filled with a *derived* value interpolated between them (flag ``DERIVED``, never a
            reading: not returned by :meth:`to_points` unless asked, overwritten by the next
            reading). A jump in depth
            between neighbours (an edge) is never bridged, and a derived point is never
            farther than ``√2·r`` from a reading, so no obstacle is invented.
        ``shift`` (the dissertation's approximation, for rotations)
            Translation: under the central projection a point's column is where the ray from
            the robot through it meets the pane, so a translation changes columns unevenly
            (driving towards the pane moves a point outwards, even into the next pane); no
            whole-column shift can follow it. Shift mode re-bins translations exactly, as
            ``transform`` does (with its gap repair when ``gap_repair`` is on). Rotation:
            each time the accumulated yaw passes the step angle (:attr:`step_angle`, the angle
            the front pane's central cell subtends at the robot) the whole ``rows × 3·cols``
            strip shifts by one column and each moved elevation is corrected so that the
            reading keeps its range from the robot (the distance term of the dissertation's
            equation 2, in its exact form; see :func:`~baywindow.grids._bay_kernels.bay_shift`
            and ``docs/design-motion.md``). The yaw is accumulated exactly, so no remainder is
            lost between calls. A motion with both is translated first, then turned (the
            order of ``R(−Δyaw)·(p − Δt)``).

        The motion is checked before anything changes: a coordinate that is not finite, or a
        translation longer than :data:`MAX_MOVE` metres (no odometry step is that long; such
        a value is a unit or overflow error), raises ValueError and leaves the window as it
        was. The yaw is taken modulo a full turn, into ``(−π, π]``: a whole turn is no motion.

        Parameters
        ----------
        delta : Pose2D
            The robot's motion, e.g. ``Pose2D.between(pose_prev, pose_curr)`` of two odometry
            poses.

        Returns
        -------
        MoveStats
            Also kept in :attr:`last_move`.

        Raises
        ------
        TypeError
            If ``delta`` is not a Pose2D.
        ValueError
            If a coordinate is not finite or the translation is longer than :data:`MAX_MOVE`;
            the window is left as it was.
        """
        self._move(*_checked_motion(delta))
        return self.last_move

    def _move(self, dx: float, dy: float, dyaw: float) -> None:
        """:meth:`move` by a checked motion (:func:`_checked_xyyaw`); its stats kept as a
        plain tuple until :attr:`last_move` is read."""
        if dx == 0.0 and dy == 0.0 and dyaw == 0.0:
            self._last_move = _NO_MOVE
        else:
            if self.config.compensation == "transform":
                self._last_move = self._move_transform(dx, dy, dyaw)
            else:
                self._last_move = self._move_shift(dx, dy, dyaw)
            # a kept reach stands for a beam from where the robot was, binned to the column it
            # was seen in: moved, it would reach past what stood nearer (parallax) or beside
            # it (a turn re-bins it to within half a column), so any move forgets it
            self.floor_reach.fill(0)

    @property
    def last_move(self) -> MoveStats:
        """What the last :meth:`move` did (:class:`MoveStats`; ``method`` "none" before the
        first)."""
        if not isinstance(self._last_move, MoveStats):
            self._last_move = MoveStats(*self._last_move)
        return self._last_move

    @property
    def workspace_nbytes(self) -> int:
        """Bytes of the transform compensation's working arrays, which the window keeps from
        move to move once the first move has made them (0 before). Not part of
        :attr:`nbytes`: nothing of the map is stored there between moves. The pages a move
        never touched take no memory: a move uses about 80 bytes per reading."""
        return 0 if self._work is None else sum(a.nbytes for a in self._work)

    def _move_workspace(self) -> K.MoveWork:
        """The transform's working arrays, made on first use: the gathered readings (points,
        stamps, counts, runs, seqs; one per cell, the most readings a window holds) and
        :func:`~baywindow.grids._bay_kernels.bay_place`'s candidates (three per reading),
        owners, hosts and placed marks. Kept, because a move allocating them afresh faults
        in megabytes of new pages each time (a millisecond at 2.5 cm here)."""
        if self._work is None or self._work.stamps.dtype != self.stamp.dtype:
            n = self.rows * 3 * self.cols
            c = 3 * n + 1
            self._work = K.MoveWork(
                np.empty((n, 3)), np.empty(n, dtype=self.stamp.dtype),
                np.empty(n, dtype=np.uint8), np.empty(n, dtype=np.int32),
                np.empty(n, dtype=np.int32),
                np.empty(c, dtype=np.int32), np.empty(c, dtype=np.int32),
                np.empty(c, dtype=np.int32), np.empty(c, dtype=np.int32),
                np.empty(c), np.empty(c), np.empty(c),
                np.empty(self.shape, dtype=np.int32), np.empty(self.shape, dtype=np.int8),
                np.empty(n, dtype=np.bool_))
        return self._work

    def _move_transform(self, dx: float, dy: float, dyaw: float) -> tuple:
        ws = self._move_workspace()
        work = self._work_tuple
        if work is None or work[0] is not ws.points:
            work = self._work_tuple = tuple(ws)
        n, left, merged, hosted, derived = K.bay_transform(
            self._arrays(), work, dx, dy, dyaw, self.config.gap_repair)
        return ("transform", n, left, merged, hosted, derived, 0)

    def _move_shift(self, dx: float, dy: float, dyaw: float) -> MoveStats:
        readings = self.read_count
        left = merged = hosted = derived = 0
        if dx != 0.0 or dy != 0.0:
            # translations re-binned exactly: no column shift can follow a central projection
            _m, _n, left, merged, hosted, derived, _s = self._move_transform(dx, dy, 0.0)
        shifted = 0
        if dyaw != 0.0:
            self._yaw_acc += dyaw
            target = math.floor(self._yaw_acc / self.step_angle + 0.5)
            shifted = target - self._yaw_steps
            if shifted:
                # turning left moves static content clockwise: towards strip column 0
                back = shifted > 0
                fa, fb = self._shift_factors[0 if back else 1]
                merged += K.bay_shift(self.elevation_layer, self.res_col, self.res_row,
                                      self.has_residuals, self.flags, self.stamp, -shifted,
                                      fa, fb)
                self._yaw_steps = target
        return MoveStats("shift", readings, left, merged, hosted, derived, shifted)

    def clear_by_scan(self, points: object, sensor_xyz: object, plane_azimuth: float, *,
                      tolerance: float | None = None, margin: float | None = None,
                      angle_increment: float = math.radians(360.0 / 1024.0),
                      wide: float | None = None, wide_run: int = WIDE_RUN) -> int:
        """Forget the readings one scan of a **vertical** fan shows gone; return how many
        cells.

        A reading lying within ``tolerance`` (default half a cell) of the scan plane,
        between two neighbouring beams that both reached farther than it by more than
        ``margin`` (default a cell), is where the beams passed: what it saw has gone (a
        person who walked away). A nearer reading wins a cell, so without this the reading of
        what left would stay until the window moved past it (and be integrated again and
        again).

        A reading farther from the plane than ``tolerance`` but within ``wide`` of it (default
        :data:`WIDE_TOLERANCE`), under beams that passed it as above, is forgotten too when it
        belongs to a wide object the plane passed through: a run of at least ``wide_run``
        filled cells of its row and pane in neighbouring columns, each within ``margin`` of
        the next in elevation, holding inside it (not at an end) a reading the rule above
        forgets, no farther than ``margin`` from this one along the plane. Had the object
        still stood there, the plane would have met it; a thin one (a pole, in one or two
        columns) makes no such run and keeps the strict rule, and a wall whose end reading
        the plane passes beside (a corner, a door frame) keeps the rest. At the dissertation's
        sweep speed the planes lie 20 cm apart 2 m out, so a person's readings are rarely all
        within half a cell of one; without this rule the office's 20 cm map kept 0.97 % ghost
        cells, with it 0.89 % (docs/experiments.md).

        Parameters
        ----------
        points : array_like, shape (N, 3)
            The scan's points in ``base_link``, metres, in beam order (before :meth:`insert`).
        sensor_xyz : array_like, shape (3,)
            The laser's centre in ``base_link``, metres.
        plane_azimuth : float
            Direction of the scan plane's forward half in ``base_link``, radians.
        tolerance, margin : float, optional
            Metres (defaults above).
        angle_increment : float
            The scan's angle between beams, radians: two beams farther apart than 2.5 of it
            (a beam without echo between them) show nothing.
        wide : float, optional
            Metres (default :data:`WIDE_TOLERANCE`; 0 turns the wide-object rule off).
        wide_run : int
            The fewest neighbouring columns that make an object wide (default
            :data:`WIDE_RUN`; 2 acts as 3, since the forgotten reading must lie inside the
            run, not at its end).

        Raises
        ------
        ValueError
            If the sensor or the azimuth is not finite, ``wide`` is negative or not a number,
            or ``wide_run`` is not an integer of at least 2.
        """
        pts = check_points(points)
        o = finite_xyz(sensor_xyz)
        if o is None or not math.isfinite(plane_azimuth):
            raise ValueError(f"sensor_xyz = {sensor_xyz!r}, plane_azimuth = {plane_azimuth!r}:"
                             " expected a finite point and angle")
        tol = 0.5 * self.resolution if tolerance is None else float(tolerance)
        mg = self.resolution if margin is None else float(margin)
        wd = WIDE_TOLERANCE if wide is None else wide
        if isinstance(wd, bool) or not isinstance(wd, int | float) or not 0.0 <= wd < 1e3:
            raise ValueError(f"wide = {wide!r}: expected metres, a finite number >= 0")
        if isinstance(wide_run, bool) or not isinstance(wide_run, int) or wide_run < 2:
            raise ValueError(f"wide_run = {wide_run!r}: expected an integer >= 2 (columns)")
        return int(K.bay_clear_fan(self._arrays(), pts, pts.shape[0], o[0], o[1], o[2],
                                   math.cos(plane_azimuth), math.sin(plane_azimuth), tol, mg,
                                   2.5 * angle_increment, float(wd), int(wide_run)))

    def clear_older_than(self, now: float, max_age: float) -> int:
        """Forget readings (and derived cells) older than ``max_age`` seconds at time ``now``;
        return how many readings.

        Ages are told to the stamp tick (0.25 s) and exactly up to :data:`MAX_LOCAL_AGE`
        (47.75 s): older stamps saturate there, so ``max_age`` must be shorter (a longer one
        is refused rather than answered wrongly). A stamp never wraps around, however long
        between calls.

        Raises
        ------
        ValueError
            If ``max_age`` lies outside ``[0, MAX_LOCAL_AGE)`` or ``now`` is not finite.
        """
        if not 0.0 <= max_age < MAX_LOCAL_AGE:
            raise ValueError(f"max_age = {max_age!r}: must lie in [0, {MAX_LOCAL_AGE}) seconds "
                             "(the bay window's uint8 stamps tell ages up to that)")
        if not math.isfinite(now):
            raise ValueError(f"now = {now!r}: must be a finite time in seconds")
        epoch = 0.0 if self.stamp_epoch is None else self.stamp_epoch
        age = (now - epoch) / LOCAL_STAMP_TICK - self.stamp.astype(np.float64)
        old = (age > max_age / LOCAL_STAMP_TICK + 1e-9) & (self.flags != 0)
        n = int(np.count_nonzero(old & ((self.flags & K.READ) != 0)))
        self.elevation_layer[old] = np.nan
        self.flags[old] = 0
        if self.has_residuals:
            self.res_col[old] = 0
            self.res_row[old] = 0
        # a kept floor reach has no stamp of its own: it goes with its column's last reading
        self.floor_reach[~(self.flags & K.FILLED).any(axis=0)] = 0
        return n

    # ------------------------------------------------------------------ time stamps
    def _stamp_ticks(self, stamp: object, n: int) -> np.ndarray:
        """Seconds (a scalar, or one per point) → uint8 ticks after the epoch for the kernels
        (length 1 or n); moves the epoch on first, if the newest would not fit."""
        if isinstance(stamp, (int, float)) and not isinstance(stamp, bool):
            # one stamp for the whole cloud (the usual case): plain floats, no numpy overhead
            t = finite_time(stamp)
            self._fit_epoch(t, t)
            assert self.stamp_epoch is not None  # _fit_epoch set it
            tick = round((t - self.stamp_epoch) / LOCAL_STAMP_TICK)
            self._one_tick[0] = min(max(tick, 0), _STAMP_TOP)
            return self._one_tick
        arr = stamp_seconds(stamp, n)
        if arr.size == 0:
            return np.zeros(1, dtype=np.uint8)
        self._fit_epoch(float(arr.min()), float(arr.max()))
        ticks = np.round((arr - self.stamp_epoch) / LOCAL_STAMP_TICK)
        return np.clip(ticks, 0, _STAMP_TOP).astype(np.uint8)

    def _fit_epoch(self, earliest: float, latest: float) -> None:
        """Set the epoch at the first stamps seen; move it on (rebasing the layer) when the
        tick of ``latest`` would pass the top one, so that it lands on ``_STAMP_REBASE``."""
        if self.stamp_epoch is None:
            self.stamp_epoch = math.floor(earliest / LOCAL_STAMP_TICK) * LOCAL_STAMP_TICK
        top = round((latest - self.stamp_epoch) / LOCAL_STAMP_TICK)
        if top > _STAMP_TOP:
            self._rebase_stamps(top - _STAMP_REBASE)

    def _rebase_stamps(self, shift: int) -> None:
        """Move the epoch ``shift`` ticks on; stamps older than the new epoch saturate at 0."""
        st = self.stamp.astype(np.int64) - shift
        np.clip(st, 0, _STAMP_TOP, out=st)
        self.stamp[...] = st
        assert self.stamp_epoch is not None  # stamps to move only once there is an epoch
        self.stamp_epoch = float(self.stamp_epoch) + shift * LOCAL_STAMP_TICK

    def _stamp_seconds(self, ticks: np.ndarray) -> np.ndarray:
        epoch = 0.0 if self.stamp_epoch is None else self.stamp_epoch
        return epoch + ticks.astype(np.float64) * LOCAL_STAMP_TICK

    def __repr__(self) -> str:
        c = self.config
        return (f"SlidingBayWindowMap(3 × {self.rows} × {self.cols} cells at "
                f"{c.map_resolution} m, d={c.map_distance} m, e={c.map_elevation} m, "
                f"α={np.degrees(c.angle_rad):.1f}°, {self.read_count} read, {self.nbytes} B)")

    # ------------------------------------------------------------------ map contract
    #: Registry key of this map class (:mod:`baywindow.grids.contract`).
    kind: ClassVar[str] = "bay_window"
    #: Frame of :meth:`to_points`.
    frame: ClassVar[str] = "base_link"
    #: The layers :meth:`layer` gives (see the class docstring).
    layer_names: ClassVar[tuple[str, ...]] = LAYERS
    #: The arrays of :meth:`get_state`: the layers as stored, and the kept floor reaches.
    STATE_ARRAYS = ("elevation_layer", "res_col", "res_row", "flags", "stamp", "floor_reach")

    def get_state(self) -> MapState:
        """Everything needed to rebuild this window bit for bit (copies).

        Returns
        -------
        MapState
            ``kind`` ``"bay_window"``; ``config`` ``{"local_map": ...}``; ``scalars``
            ``yaw_acc`` (radians accumulated by the shift compensation), ``yaw_steps``
            (columns shifted for it), ``along_acc`` / ``along_steps`` (three each: the former
            translation shift's state, zero today, kept so old files load), ``stamp_epoch``
            (seconds of stamp tick 0, or None) and ``floor_max_z`` (metres, or None);
            ``arrays`` :attr:`STATE_ARRAYS` as stored. :attr:`last_insert`,
            :attr:`last_move` and the transform's working arrays are reports and scratch,
            not state.
        """
        return MapState(
            kind=self.kind,
            config={"local_map": self.config.to_dict()},
            scalars={"yaw_acc": float(self._yaw_acc), "yaw_steps": int(self._yaw_steps),
                     "along_acc": [float(v) for v in self._along_acc],
                     "along_steps": [int(v) for v in self._along_steps],
                     "stamp_epoch": None if self.stamp_epoch is None
                     else float(self.stamp_epoch),
                     "floor_max_z": self.floor_max_z},
            arrays={name: getattr(self, name).copy() for name in self.STATE_ARRAYS})

    @classmethod
    def from_state(cls, state: MapState) -> SlidingBayWindowMap:
        """A window rebuilt from :meth:`get_state`'s ``state``, bit for bit.

        Raises
        ------
        ValueError
            Naming the bad item: another kind, a missing or bad ``local_map`` section, a
            missing, unknown or ill-typed scalar, a missing or unknown array, or an array
            whose dtype or shape does not fit the configuration. Nothing is built then.
        """
        if not isinstance(state, MapState):
            raise TypeError(f"state is a {type(state).__name__}: expected a MapState")
        state.require_kind(cls)
        try:
            config = LocalMapConfig.from_dict(state.section("local_map"))
        except ConfigError as exc:
            raise ValueError(f"state.config['local_map']: {exc}") from None
        extra = sorted(set(state.config) - {"local_map"})
        if extra:
            raise ValueError(f"state.config[{extra[0]!r}]: a bay_window takes only local_map")
        known = ("yaw_acc", "yaw_steps", "along_acc", "along_steps", "stamp_epoch",
                 "floor_max_z")
        extra = sorted(set(state.scalars) - set(known))
        if extra:
            raise ValueError(f"state.scalars[{extra[0]!r}]: not a bay_window scalar "
                             f"(expected {', '.join(known)})")
        yaw_acc = state.scalar("yaw_acc", "float")
        yaw_steps = state.scalar("yaw_steps", "int")
        along_acc = state.scalar("along_acc", "floats", length=3)
        along_steps = state.scalar("along_steps", "ints", length=3)
        stamp_epoch = state.scalar("stamp_epoch", "float", optional=True)
        floor_max_z = state.scalar("floor_max_z", "float", optional=True)
        m = cls(config, floor_max_z=floor_max_z)
        extra = sorted(set(state.arrays) - set(cls.STATE_ARRAYS))
        if extra:
            raise ValueError(f"state.arrays[{extra[0]!r}]: not a bay_window array "
                             f"(expected {', '.join(cls.STATE_ARRAYS)})")
        arrays = {}
        for name in cls.STATE_ARRAYS:
            want = getattr(m, name)
            arrays[name] = state.array(name, want.dtype, want.shape)
        for name, arr in arrays.items():
            getattr(m, name)[...] = arr
        m._yaw_acc = yaw_acc
        m._yaw_steps = yaw_steps
        m._along_acc[:] = along_acc
        m._along_steps[:] = along_steps
        m.stamp_epoch = stamp_epoch
        return m

    def column_reach_vertices(self, base_height: float, obstacle_threshold: float,
                              ceiling_threshold: float, floor_reach: np.ndarray,
                              out: np.ndarray, counts: np.ndarray) -> None:
        """The field-of-view polygon of each pane, in ``base_link`` (xy), without the robot's
        vertex: what :meth:`GlobalElevationMap.field_of_view` clears.

        Per column, the reach of its nearest obstacle (a filled cell whose height above the
        floor lies between ``obstacle_threshold`` and ``ceiling_threshold``), or else of its
        farthest floor reading — of its cells and of ``floor_reach`` — less one cell
        (:func:`~baywindow.grids._bay_kernels.bay_column_vertices`). Writes
        ``out[k, :counts[k]]`` for pane ``k``.

        Parameters
        ----------
        base_height : float
            Height of ``base_link`` above the floor, metres.
        obstacle_threshold, ceiling_threshold : float
            The global map's obstacle band above the floor, metres.
        floor_reach : ndarray, shape (3, cols), uint16
            Farthest floor reading per column, millimetres (0: none): :attr:`floor_reach`
            when the window's ``floor_max_z`` matches the global map's floor, else zeros.
        out : ndarray, shape (3, V, 2), float64, V ≥ 3·cols
            Receives the vertices, metres in ``base_link``.
        counts : ndarray, shape (3,), int64
            Receives the number of vertices per pane.

        Raises
        ------
        ValueError
            If an array has the wrong shape or dtype (nothing is written then).
        """
        if floor_reach.shape != (3, self.cols) or floor_reach.dtype != np.uint16:
            raise ValueError(f"floor_reach is {floor_reach.dtype}{list(floor_reach.shape)}: "
                             f"expected uint16[3, {self.cols}]")
        if (out.ndim != 3 or out.shape[0] != 3 or out.shape[1] < 3 * self.cols
                or out.shape[2] != 2 or out.dtype != np.float64):
            raise ValueError(f"out is {out.dtype}{list(out.shape)}: expected "
                             f"float64[3, >= {3 * self.cols}, 2]")
        if counts.shape != (3,) or counts.dtype != np.int64:
            raise ValueError(f"counts is {counts.dtype}{list(counts.shape)}: expected int64[3]")
        K.bay_column_vertices(self._geom, self.config.map_elevation, self.resolution,
                              self.elevation_layer, self.res_col, self.res_row,
                              self.has_residuals, self.flags, floor_reach, base_height,
                              obstacle_threshold, ceiling_threshold, out, counts)

    def point_values(self, which: str = "elevation") -> tuple[np.ndarray, np.ndarray]:
        """The read cells as points with one value each, for point-cloud export (the
        contract's optional :meth:`point_values`).

        Parameters
        ----------
        which : str
            Ignored: a window has one value per cell (the argument is the contract's, where
            a map of floor and ceiling grids picks one).

        Returns
        -------
        points_base : ndarray, shape (N, 3), float64
            :meth:`to_points`, in ``base_link``.
        values : ndarray, shape (N,), float64
            Each point's cell elevation, metres towards the robot.
        """
        i, k, j = np.nonzero(self.read_mask())
        return (cast(np.ndarray, self.to_points()),
                self.elevation_layer[i, k, j].astype(np.float64))
