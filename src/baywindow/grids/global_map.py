"""The global floor and ceiling maps, fixed in the ``map`` frame, and their occupancy grid."""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from ..config import ConfigError, GlobalMapConfig
from ..geometry import Pose2D, cells_per_side
from . import _bay_kernels as BK
from . import _kernels as K
from ._common import STAMP_TICK, stamp_ticks
from .bay_window import SlidingBayWindowMap
from .contract import MapState, register_map
from .omni import OmniMap

__all__ = ["FREE", "OCCUPIED", "UNKNOWN", "GlobalElevationMap"]

UNKNOWN = np.int8(-1)
FREE = np.int8(0)
OCCUPIED = np.int8(100)


def _bridge_combs(occ: np.ndarray) -> None:
    """In place: every unknown cell of ``occ`` whose two opposite neighbours (left and right,
    below and above, or either diagonal pair) are free, and whose 3 × 3 block holds no occupied
    cell, becomes free. One pass: a gap of two cells stays unknown."""
    free = np.pad(occ == FREE, 1)
    pad_obst = np.pad(occ == OCCUPIED, 1)
    rows, cols = occ.shape
    near = np.zeros(occ.shape, dtype=bool)
    for dr in range(3):
        for dc in range(3):
            near |= pad_obst[dr:dr + rows, dc:dc + cols]
    between = ((free[1:-1, :-2] & free[1:-1, 2:]) | (free[:-2, 1:-1] & free[2:, 1:-1])
               | (free[:-2, :-2] & free[2:, 2:]) | (free[:-2, 2:] & free[2:, :-2]))
    occ[(occ == UNKNOWN) & between & ~near] = FREE


@register_map
class GlobalElevationMap:
    """Floor and ceiling elevation grids fixed in ``map`` (dissertation 4.1.1; docs/design.md).

    The grids are ``width × length`` metres centred on the ``map`` origin, ``round(W/r) + 1``
    cells a side (dissertation table 5). Row index grows with +y, column index with +x; cell
    ``(row, col)`` has its centre at ``(x0 + col·r, y0 + row·r)`` — use :meth:`cell_of` and
    :meth:`position_of` rather than that formula.

    Storage (6 bytes per cell, against the dissertation's 8):

    ============ ====== =======================================================================
    layer        dtype  meaning
    ============ ====== =======================================================================
    floor        int16  height above the floor of the highest reading, millimetres; 0 where
                        cleared as observed-free; −32768 never observed
    ceiling      int16  ``ceiling_height − height`` of the lowest reading above
                        ``ceiling_threshold``, millimetres (larger = closer to the robot);
                        −32768 never observed
    stamp        uint16 time of the last update, 0.1 s ticks modulo 6553.6 s
    ============ ====== =======================================================================

    :attr:`floor` and :attr:`ceiling` give them decoded, float32 metres with NaN for unknown.

    Parameters
    ----------
    config : GlobalMapConfig
        Size, resolution, the floor/ceiling split and the occupancy threshold.
    """

    def __init__(self, config: GlobalMapConfig) -> None:
        if not isinstance(config, GlobalMapConfig):
            raise TypeError(f"config is a {type(config).__name__}: expected a GlobalMapConfig")
        self.config = config
        self.resolution = config.map_resolution
        self.cols = cells_per_side(config.width, self.resolution)
        self.rows = cells_per_side(config.length, self.resolution)
        self.x0 = -0.5 * (self.cols - 1) * self.resolution
        self.y0 = -0.5 * (self.rows - 1) * self.resolution
        self.floor_mm = np.full((self.rows, self.cols), K.UNKNOWN_MM, dtype=np.int16)
        self.ceiling_mm = np.full((self.rows, self.cols), K.UNKNOWN_MM, dtype=np.int16)
        self.stamp = np.zeros((self.rows, self.cols), dtype=np.uint16)
        self._fov = np.empty((3, 0, 2))
        self._fov_counts = np.zeros(3, dtype=np.int64)
        self.last_cleared = 0

    # ------------------------------------------------------------------ access
    @property
    def shape(self) -> tuple[int, int]:
        """Grid shape ``(rows, cols)``: rows along +y, columns along +x."""
        return (self.rows, self.cols)

    @property
    def nbytes(self) -> int:
        """Bytes held by the layers (as in dissertation table 5)."""
        return self.floor_mm.nbytes + self.ceiling_mm.nbytes + self.stamp.nbytes

    @staticmethod
    def _decode(mm: np.ndarray) -> np.ndarray:
        out = mm.astype(np.float32) / np.float32(1000.0)
        out[mm == K.UNKNOWN_MM] = np.nan
        return out

    @property
    def floor(self) -> np.ndarray:
        """Floor heights, float32 metres, NaN where never observed (a new array)."""
        return self._decode(self.floor_mm)

    @property
    def ceiling(self) -> np.ndarray:
        """Ceiling values ``ceiling_height − height``, float32 metres, NaN where unknown."""
        return self._decode(self.ceiling_mm)

    def cell_of(self, x: float, y: float) -> tuple[int, int] | None:
        """The ``(row, col)`` of the cell holding map position ``(x, y)``, or ``None``."""
        if not (math.isfinite(x) and math.isfinite(y)):
            raise ValueError(f"position ({x!r}, {y!r}): must be finite")
        col = math.floor((x - self.x0) / self.resolution + 0.5)
        row = math.floor((y - self.y0) / self.resolution + 0.5)
        if 0 <= row < self.rows and 0 <= col < self.cols:
            return int(row), int(col)
        return None

    def position_of(self, row: int, col: int) -> tuple[float, float]:
        """Map position ``(x, y)`` of the centre of cell ``(row, col)``, metres."""
        if not (0 <= row < self.rows and 0 <= col < self.cols):
            raise ValueError(f"cell ({row}, {col}) outside the {self.rows} × {self.cols} grid")
        return self.x0 + col * self.resolution, self.y0 + row * self.resolution

    def clear(self) -> None:
        """Forget everything: every cell unknown."""
        self.floor_mm.fill(K.UNKNOWN_MM)
        self.ceiling_mm.fill(K.UNKNOWN_MM)
        self.stamp.fill(0)

    def occupancy(self) -> np.ndarray:
        """The floor map as a tri-state occupancy grid for 2D navigation.

        Returns
        -------
        ndarray, shape (rows, cols), int8
            −1 unknown (never observed), 0 free, 100 occupied (floor height above
            ``obstacle_threshold``, or ``drop_threshold`` or more below the floor: a
            drop). Row-major with rows along +y, row 0 at ``y0``. With ``clearing: rays`` an
            unknown cell between two free ones (opposite neighbours, across or diagonally)
            with no obstacle or drop in its 3 × 3 block is free: the comb that a sweep's
            scan planes, 5.4° apart at the dissertation's speed, leave between them.
        """
        f = self.floor_mm
        occ = np.where((f > round(self.config.obstacle_threshold * 1000.0))
                       | (f <= -round(self.config.drop_threshold * 1000.0)),
                       OCCUPIED, FREE).astype(np.int8)
        occ[f == K.UNKNOWN_MM] = UNKNOWN
        if self.config.clearing == "rays":
            _bridge_combs(occ)
        return occ

    def clear_scan(self, points_base: np.ndarray, pose: Pose2D, sensor_xyz: object,
                   plane_azimuth: float, stamp: float = 0.0,
                   angle_increment: float = math.radians(360.0 / 1024.0)) -> int:
        """Clear the floor cells one scan of a **vertical** fan shows free; return how many.

        Within the scan plane, a cell at horizontal distance ``d`` from the sensor is free when
        the beams show the whole obstacle band (floor to ``ceiling_threshold``) empty there: the
        beams that reached the floor clear their rays, each up to a cell before its hit and
        never past the plane's first *shadow*, the range (less a cell) of its nearest hit in
        the band or of its first beam under the floor by more than ``drop_threshold``. The space
        behind an obstacle, under a tabletop or a seat, over a low step, beyond a drop's edge
        is so never cleared by that plane (:func:`~baywindow.grids._kernels.fan_clear`). A ray
        clears a cell only through its central half, so a cell an obstacle fills in part is not
        cleared by a ray grazing past it. Every hit in the band refreshes the stamp of the
        obstacle its cell holds, and so does every integration of the window's readings; an
        obstacle's cell is cleared only once nothing has hit it for ``obstacle_memory``
        seconds (a person who walked away, once the window no longer holds them). Stamps wrap
        after 6553.6 s: an obstacle unseen that long may be kept up to ``obstacle_memory``
        longer than it should.

        Parameters
        ----------
        points_base : ndarray, shape (N, 3)
            The scan's points in ``base_link`` (de-skewed to ``pose``), beam order.
        pose : Pose2D
            The robot's pose in ``map``.
        sensor_xyz : array_like, shape (3,)
            The laser's centre in ``base_link``, metres.
        plane_azimuth : float
            Direction of the scan plane's forward half in ``base_link``, radians (the motor
            angle, for the vertical mounting).
        stamp : float
            Seconds, written to the stamp layer of the cells cleared.
        angle_increment : float
            The scan's angle between beams, radians (default the URG-04LX's 360°/1024): the
            floor is shown only near the floor hits, each clearing back to where its
            neighbour's hit should lie.
        """
        if not isinstance(pose, Pose2D):
            raise TypeError(f"pose is a {type(pose).__name__}: expected a Pose2D")
        pts = np.ascontiguousarray(points_base, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise ValueError(f"points_base has shape {pts.shape}: expected (N, 3)")
        s = np.asarray(sensor_xyz, dtype=np.float64)
        if s.shape != (3,) or not np.all(np.isfinite(s)) or not math.isfinite(plane_azimuth):
            raise ValueError(f"sensor_xyz = {sensor_xyz!r}, plane_azimuth = {plane_azimuth!r}:"
                             " expected a finite point and angle")
        if not 0.0 < angle_increment < 0.1:
            raise ValueError(f"angle_increment = {angle_increment!r}: expected a scan's angle "
                             "between beams, radians (0 to 0.1)")
        st = stamp_ticks(stamp)
        cfg = self.config
        pm = pose.transform_points(pts)
        pm[:, 2] += cfg.base_height
        o = pose.transform_points(s[None, :])[0]
        a = pose.yaw + plane_azimuth
        return K.fan_clear(pm, pm.shape[0], o[0], o[1], o[2] + cfg.base_height, math.cos(a),
                           math.sin(a), self.floor_mm, self.stamp, self.x0, self.y0,
                           self.resolution, cfg.obstacle_threshold, cfg.ceiling_threshold,
                           cfg.drop_threshold, self.resolution, st, angle_increment,
                           np.uint16(round(cfg.obstacle_memory / STAMP_TICK)))

    # ------------------------------------------------------------------ integration
    def integrate(self, local_map: SlidingBayWindowMap | OmniMap, pose: Pose2D,
                  stamp: float = 0.0) -> int:
        """Fold a local map into the global maps; return the number of local points assigned.

        For a :class:`SlidingBayWindowMap` (pose = the robot's pose in ``map``): with
        ``clearing: window`` first the field of view is cleared on the floor grid — per pane,
        the polygon through the robot's position and, column by column, the reach of that
        column: its nearest obstacle, or else its farthest floor reading (with the window's
        ``floor_reach``, when the window was made with ``floor_max_z = obstacle_threshold −
        base_height``); between two columns the polygon crosses at the nearer reach, and it
        returns to the robot across empty columns (see
        :func:`~baywindow.grids._bay_kernels.bay_column_vertices`). Cells whose centre lies
        inside become observed-free. With ``clearing: rays`` (the default) free space comes
        from :meth:`clear_scan`, per scan, instead, and a floor reading goes only to a cell
        already known (it shows the floor at one spot, not that nothing stands over it).
        Then every filled cell (readings and the derived values of the motion compensation)
        becomes a point in ``map``: below ``ceiling_threshold`` it goes to
        the floor grid (value = height, the largest wins), otherwise to the ceiling grid
        (value = ``ceiling_height − height``, the largest wins).

        ``stamp`` (seconds) is written to the stamp layer of the cells updated.

        For an :class:`OmniMap` (already in ``map`` axes; ``pose`` is checked but its cells
        carry their own positions): with ``clearing: window`` every global cell its readings
        reach forgets what it held and takes the largest of them — the omni grid is the newer
        belief for its area; with ``rays`` its readings are assigned as a window's are (the
        fans clear what moved).
        """
        if not isinstance(pose, Pose2D):
            raise TypeError(f"pose is a {type(pose).__name__}: expected a Pose2D")
        st = stamp_ticks(stamp)
        cfg = self.config
        if isinstance(local_map, SlidingBayWindowMap):
            self.last_cleared = (self._clear_field_of_view(local_map, pose, st)
                                 if cfg.clearing == "window" else 0)
            pts = local_map.to_points(include_derived=True)
            pts = pose.transform_points(pts)
            pts[:, 2] += cfg.base_height
            overwrite = False
        elif isinstance(local_map, OmniMap):
            self.last_cleared = 0
            pts = local_map.to_points()
            # with the window's field of view the omni grid is the newer belief for its cells;
            # with rays, a cleared cell must not lose its free space to the reset
            overwrite = cfg.clearing == "window"
        else:
            raise TypeError(f"local_map is a {type(local_map).__name__}: expected a "
                            "SlidingBayWindowMap or an OmniMap")
        rays = cfg.clearing == "rays"
        return K.global_assign(pts, pts.shape[0], self.floor_mm, self.ceiling_mm, self.stamp,
                               self.x0, self.y0, self.resolution, cfg.ceiling_threshold,
                               cfg.ceiling_height, overwrite, st,
                               cfg.obstacle_threshold if rays else -math.inf,
                               cfg.drop_threshold if rays else -math.inf)

    def field_of_view(self, local_map: SlidingBayWindowMap, pose: Pose2D) -> list[np.ndarray]:
        """The field-of-view polygons of :meth:`integrate`, one ``(V, 2)`` array per pane, in
        ``map``: the robot's position, then per column the two ends of its reach."""
        lm = local_map
        cfg = self.config
        if self._fov.shape[1] < 3 * lm.cols:
            self._fov = np.empty((3, 3 * lm.cols, 2))
        # the window's kept floor reaches count only if it called floor what this map does
        floor_z = cfg.obstacle_threshold - cfg.base_height
        same_floor = lm.floor_max_z is not None and abs(lm.floor_max_z - floor_z) < 1e-9
        reach = lm.floor_reach if same_floor else np.zeros_like(lm.floor_reach)
        BK.bay_column_vertices(lm._geom, lm.config.map_elevation, lm.resolution,
                               lm.elevation_layer, lm.res_col, lm.res_row, lm.has_residuals,
                               lm.flags, reach, cfg.base_height, cfg.obstacle_threshold,
                               cfg.ceiling_threshold, self._fov, self._fov_counts)
        polys = []
        for k in range(3):
            n = int(self._fov_counts[k])
            poly = np.empty((n + 1, 2))
            poly[0] = (pose.x, pose.y)
            poly[1:] = pose.transform_points(self._fov[k, :n])
            polys.append(poly)
        return polys

    def _clear_field_of_view(self, local_map: SlidingBayWindowMap, pose: Pose2D, st) -> int:
        n = 0
        for poly in self.field_of_view(local_map, pose):
            n += K.fill_polygon(self.floor_mm, self.stamp, poly, poly.shape[0], self.x0,
                                self.y0, self.resolution, np.int16(0), st)
        return n

    def __repr__(self) -> str:
        known = int(np.count_nonzero(self.floor_mm != K.UNKNOWN_MM))
        return (f"GlobalElevationMap({self.rows} × {self.cols} cells at {self.resolution} m, "
                f"{known} floor cells known, {self.nbytes} B)")

    # ------------------------------------------------------------------ map contract
    # (the fixed grid's; issue 13's tiled map replaces this block)
    #: Registry key of this map class (:mod:`baywindow.grids.contract`).
    kind: ClassVar[str] = "global"
    #: Frame of :meth:`to_points`.
    frame: ClassVar[str] = "map"
    #: :meth:`layer`'s names: ``floor``, ``ceiling`` decoded (float32 metres, NaN unknown);
    #: ``floor_mm``, ``ceiling_mm``, ``stamp`` as stored; ``occupancy`` (:meth:`occupancy`).
    layer_names: ClassVar[tuple[str, ...]] = ("floor", "ceiling", "floor_mm", "ceiling_mm",
                                              "stamp", "occupancy")
    STATE_ARRAYS = ("floor_mm", "ceiling_mm", "stamp")

    def layer(self, name: str) -> np.ndarray:
        """Layer ``name`` (one of :attr:`layer_names`), ``(rows, cols)``, row 0 at ``y0``:
        ``floor``/``ceiling`` decoded to float32 metres with NaN unknown (new arrays), the
        stored ``floor_mm``, ``ceiling_mm`` (int16 mm) and ``stamp`` (uint16 0.1 s ticks) as
        views, ``occupancy`` int8 −1/0/100 (:meth:`occupancy`)."""
        if name == "floor":
            return self.floor
        if name == "ceiling":
            return self.ceiling
        if name in self.STATE_ARRAYS:
            return getattr(self, name)
        if name == "occupancy":
            return self.occupancy()
        raise ValueError(f"layer = {name!r}: expected one of {', '.join(self.layer_names)}")

    def get_state(self) -> MapState:
        """Everything needed to rebuild this map bit for bit (copies): ``config``
        ``{"global_map": ...}``, ``scalars`` ``x0``, ``y0`` (map position of cell (0, 0),
        metres), ``arrays`` ``floor_mm``, ``ceiling_mm``, ``stamp``."""
        return MapState(kind=self.kind, config={"global_map": self.config.to_dict()},
                        scalars={"x0": float(self.x0), "y0": float(self.y0)},
                        arrays={n: getattr(self, n).copy() for n in self.STATE_ARRAYS})

    @classmethod
    def from_state(cls, state: MapState) -> GlobalElevationMap:
        """A map rebuilt from ``state`` (:meth:`get_state`), bit for bit. ValueError naming
        the bad item (kind, configuration, scalar, array dtype or shape); nothing is built
        then."""
        if not isinstance(state, MapState):
            raise TypeError(f"state is a {type(state).__name__}: expected a MapState")
        state.require_kind(cls)
        try:
            config = GlobalMapConfig.from_dict(state.section("global_map"))
        except ConfigError as exc:
            raise ValueError(f"state.config['global_map']: {exc}") from None
        extra = sorted((set(state.config) - {"global_map"})
                       | {f"scalars {k}" for k in set(state.scalars) - {"x0", "y0"}}
                       | {f"arrays {k}" for k in set(state.arrays) - set(cls.STATE_ARRAYS)})
        if extra:
            raise ValueError(f"state {extra[0]!r}: not part of a global map's state")
        x0, y0 = state.scalar("x0", "float"), state.scalar("y0", "float")
        m = cls(config)
        if x0 != m.x0 or y0 != m.y0:
            raise ValueError(f"state.scalars['x0'], ['y0'] = {x0!r}, {y0!r}: the "
                             f"configuration centres the grid at {m.x0!r}, {m.y0!r}")
        arrays = {n: state.array(n, getattr(m, n).dtype, m.shape) for n in cls.STATE_ARRAYS}
        for n, arr in arrays.items():
            getattr(m, n)[...] = arr
        return m

    def to_points(self) -> np.ndarray:
        """One point per known cell, in ``map``: the cell centre at its height above the floor.

        Returns
        -------
        points_map : ndarray, shape (N, 3), float64
            Floor cells first (``z`` = floor height, 0 for a cell cleared as free), then
            ceiling cells (``z = ceiling_height − value``), each in row-major order.
        """
        return np.concatenate([self.point_values("floor")[0], self.point_values("ceiling")[0]])

    def point_values(self, which: str = "floor") -> tuple[np.ndarray, np.ndarray]:
        """The known cells of one layer as points in ``map`` and the layer's value at each
        (floor height, or ``ceiling_height − height``), metres; ``which`` ``"floor"`` or
        ``"ceiling"``."""
        if which not in ("floor", "ceiling"):
            raise ValueError(f"which = {which!r}: expected 'floor' or 'ceiling'")
        grid = self.layer(which)
        rows, cols = np.nonzero(np.isfinite(grid))
        v = grid[rows, cols].astype(np.float64)
        z = v if which == "floor" else self.config.ceiling_height - v
        return np.column_stack([self.x0 + cols * self.resolution,
                                self.y0 + rows * self.resolution, z]), v
