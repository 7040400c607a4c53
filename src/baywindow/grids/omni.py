"""The omnidirectional local map: horizontal floor and ceiling grids centred on the robot."""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from ..config import ConfigError, GlobalMapConfig, LocalMapConfig
from ..geometry import Pose2D, cells_per_side
from . import _kernels as K
from ._common import InsertStats, check_points
from .contract import MapState, register_map

__all__ = ["OmniMap"]


@register_map
class OmniMap:
    """The local map of the omnidirectional method (dissertation 4.1.2; docs/design.md).

    Two horizontal grids — floor (at ``base_footprint``) and ceiling (at
    ``ceiling_footprint``) — of ``width × length`` at the local resolution, aligned with
    ``map``: they translate with the robot but never rotate. A reading whose height above the
    floor is below ``ceiling_threshold`` goes to the floor grid with value = height; otherwise
    to the ceiling grid with value = ``ceiling_height − height``. Both float32 metres, NaN where
    empty (8 bytes per cell for the pair).

    The grids move in whole cells as a ring buffer (like grid_map's ``move``): the grid centre
    is always the start position plus an integer number of cells, so no sub-cell remainder is
    lost and no drift builds up however far the robot drives. What leaves the grid is dropped,
    what enters is empty.

    Parameters
    ----------
    local_config : LocalMapConfig
        ``map_resolution``, ``width`` (along x) and ``length`` (along y) of the grids, and
        ``max_range`` of the input filter.
    global_config : GlobalMapConfig
        ``ceiling_threshold``, ``ceiling_height`` and ``base_height``.
    """

    def __init__(self, local_config: LocalMapConfig, global_config: GlobalMapConfig) -> None:
        if not isinstance(local_config, LocalMapConfig):
            raise TypeError(f"local_config is a {type(local_config).__name__}: "
                            "expected a LocalMapConfig")
        if not isinstance(global_config, GlobalMapConfig):
            raise TypeError(f"global_config is a {type(global_config).__name__}: "
                            "expected a GlobalMapConfig")
        self.config = local_config
        self.global_config = global_config
        self.resolution = local_config.map_resolution
        self.cols = cells_per_side(local_config.width, self.resolution)
        self.rows = cells_per_side(local_config.length, self.resolution)
        self.floor_layer = np.full((self.rows, self.cols), np.nan, dtype=np.float32)
        self.ceiling_layer = np.full((self.rows, self.cols), np.nan, dtype=np.float32)
        self._row0 = 0
        self._col0 = 0
        self._anchor: tuple[float, float] | None = None  # map position of the first centre
        self._cell = (0, 0)  # grid centre = anchor + cell · r (integers: no drift)
        self.pose: Pose2D | None = None
        self.last_insert = InsertStats()

    # ------------------------------------------------------------------ access
    @property
    def nbytes(self) -> int:
        """Bytes held by the two grids."""
        return self.floor_layer.nbytes + self.ceiling_layer.nbytes

    @property
    def center(self) -> tuple[float, float]:
        """Map position of the grid's centre cell, metres (the origin before the first pose)."""
        ax, ay = self._anchor if self._anchor is not None else (0.0, 0.0)
        return ax + self._cell[0] * self.resolution, ay + self._cell[1] * self.resolution

    def _logical(self, grid: np.ndarray) -> np.ndarray:
        return np.roll(grid, (-self._row0, -self._col0), axis=(0, 1))

    @property
    def floor(self) -> np.ndarray:
        """Floor heights, ``(rows, cols)`` float32 metres, NaN where empty; row 0 is the −y
        side, column 0 the −x side (a new array, unrolled from the ring buffer)."""
        return self._logical(self.floor_layer)

    @property
    def ceiling(self) -> np.ndarray:
        """Ceiling values ``ceiling_height − height``, like :attr:`floor`."""
        return self._logical(self.ceiling_layer)

    def cell_of(self, x: float, y: float) -> tuple[int, int] | None:
        """Logical ``(row, col)`` of the cell holding map position ``(x, y)``, or ``None``."""
        if not (math.isfinite(x) and math.isfinite(y)):
            raise ValueError(f"position ({x!r}, {y!r}): must be finite")
        cx, cy = self.center
        col = math.floor((x - cx) / self.resolution + 0.5 * (self.cols - 1) + 0.5)
        row = math.floor((y - cy) / self.resolution + 0.5 * (self.rows - 1) + 0.5)
        if 0 <= row < self.rows and 0 <= col < self.cols:
            return int(row), int(col)
        return None

    def position_of(self, row: int, col: int) -> tuple[float, float]:
        """Map position of the centre of logical cell ``(row, col)``, metres."""
        if not (0 <= row < self.rows and 0 <= col < self.cols):
            raise ValueError(f"cell ({row}, {col}) outside the {self.rows} × {self.cols} grid")
        cx, cy = self.center
        return (cx + (col - 0.5 * (self.cols - 1)) * self.resolution,
                cy + (row - 0.5 * (self.rows - 1)) * self.resolution)

    # ------------------------------------------------------------------ updates
    def clear(self) -> None:
        """Forget every reading (the grid stays where it is)."""
        self.floor_layer.fill(np.nan)
        self.ceiling_layer.fill(np.nan)

    def move_to(self, pose: Pose2D) -> tuple[int, int]:
        """Follow the robot to ``pose`` (in ``map``); return the ``(cols, rows)`` shifted.

        The grid centre snaps to the cell nearest the robot; whole cells are shifted out
        (dropped) and in (empty). The first call only anchors the grid at the pose.
        """
        if not isinstance(pose, Pose2D):
            raise TypeError(f"pose is a {type(pose).__name__}: expected a Pose2D")
        self.pose = pose
        if self._anchor is None:
            self._anchor = (pose.x, pose.y)
            return (0, 0)
        ax, ay = self._anchor
        target = (math.floor((pose.x - ax) / self.resolution + 0.5),
                  math.floor((pose.y - ay) / self.resolution + 0.5))
        dc, dr = target[0] - self._cell[0], target[1] - self._cell[1]
        if dc or dr:
            for grid in (self.floor_layer, self.ceiling_layer):
                self._shift(grid, dr, dc)
            self._row0 = (self._row0 + dr) % self.rows
            self._col0 = (self._col0 + dc) % self.cols
            self._cell = target
        return (dc, dr)

    def _shift(self, grid: np.ndarray, dr: int, dc: int) -> None:
        """Clear the physical rows/columns that the logical grid reuses for entering cells."""
        if abs(dr) >= self.rows or abs(dc) >= self.cols:
            grid.fill(np.nan)
            return
        if dr:
            new = range(self.rows - dr, self.rows) if dr > 0 else range(0, -dr)
            grid[[(i + self._row0 + dr) % self.rows for i in new], :] = np.nan
        if dc:
            new = range(self.cols - dc, self.cols) if dc > 0 else range(0, -dc)
            grid[:, [(j + self._col0 + dc) % self.cols for j in new]] = np.nan

    def insert(self, points: object, pose: Pose2D) -> int:
        """Insert a cloud of ``base_link`` points taken at robot pose ``pose`` (in ``map``).

        Moves the grids to ``pose`` first (:meth:`move_to`), then runs the neighbour filter
        and the assignment. Within one call the largest value wins a cell; a cell written by
        this call forgets what it held. Returns the number of cells written.

        Raises
        ------
        ValueError
            On a wrong shape or dtype; the map is left untouched.
        """
        pts = check_points(points)
        if not isinstance(pose, Pose2D):
            raise TypeError(f"pose is a {type(pose).__name__}: expected a Pose2D")
        self.move_to(pose)
        n = pts.shape[0]
        keep = np.empty(n, dtype=np.int64)
        n_kept, n_nonfinite, n_far = K.neighbour_filter(
            pts, 0.5 * self.resolution, self.config.max_range, keep)
        cx, cy = self.center
        g = self.global_config
        n_assigned, n_written = K.omni_assign(
            pts, keep, n_kept, math.cos(pose.yaw), math.sin(pose.yaw), pose.x - cx, pose.y - cy,
            g.base_height, self.resolution, self._row0, self._col0, g.ceiling_threshold,
            g.ceiling_height, self.floor_layer, self.ceiling_layer)
        self.last_insert = InsertStats(
            received=n, nonfinite=n_nonfinite, too_far=n_far,
            filtered=n - n_nonfinite - n_far - n_kept, assigned=n_assigned,
            outside=n_kept - n_assigned, cells_written=n_written)
        return n_written

    def to_points(self) -> np.ndarray:
        """One point per filled cell, in ``map``: the cell centre at its height above the floor.

        Returns
        -------
        points_map : ndarray, shape (N, 3), float64
            Floor cells first, then ceiling cells (``z = ceiling_height − value``).
        """
        out = []
        for grid, is_ceiling in ((self.floor, False), (self.ceiling, True)):
            rows, cols = np.nonzero(np.isfinite(grid))
            cx, cy = self.center
            x = cx + (cols - 0.5 * (self.cols - 1)) * self.resolution
            y = cy + (rows - 0.5 * (self.rows - 1)) * self.resolution
            v = grid[rows, cols].astype(np.float64)
            z = self.global_config.ceiling_height - v if is_ceiling else v
            out.append(np.column_stack([x, y, z]))
        return np.concatenate(out)

    def __repr__(self) -> str:
        filled = int(np.count_nonzero(np.isfinite(self.floor_layer)))
        return (f"OmniMap({self.rows} × {self.cols} cells at {self.resolution} m, centre "
                f"{self.center}, {filled} floor cells filled, {self.nbytes} B)")

    # ------------------------------------------------------------------ map contract
    #: Registry key of this map class (:mod:`baywindow.grids.contract`).
    kind: ClassVar[str] = "omni"
    #: Frame of :meth:`to_points`.
    frame: ClassVar[str] = "map"
    #: The layers :meth:`layer` gives (see the class docstring).
    layer_names: ClassVar[tuple[str, ...]] = ("floor", "ceiling")
    #: The arrays of :meth:`get_state`: the two grids as stored (ring buffers).
    STATE_ARRAYS = ("floor_layer", "ceiling_layer")
    _SCALARS = ("row0", "col0", "anchor", "cell", "pose")

    def layer(self, name: str) -> np.ndarray:
        """Layer ``name`` (``"floor"`` or ``"ceiling"``): ``(rows, cols)`` float32 metres, NaN
        where empty, row 0 the −y side (a new array, unrolled from the ring buffer)."""
        if name == "floor":
            return self.floor
        if name == "ceiling":
            return self.ceiling
        raise ValueError(f"layer = {name!r}: expected one of {', '.join(self.layer_names)}")

    def get_state(self) -> MapState:
        """Everything needed to rebuild this map bit for bit (copies).

        Returns
        -------
        MapState
            ``kind`` ``"omni"``; ``config`` ``{"local_map": ..., "global_map": ...}``;
            ``scalars`` ``row0``, ``col0`` (the ring buffer's origin), ``anchor`` (map
            position of the first centre, metres, or None), ``cell`` (the centre's offset
            from it, in cells) and ``pose`` (``[x, y, yaw]`` of the last pose, or None);
            ``arrays`` :attr:`STATE_ARRAYS` as stored. :attr:`last_insert` is a report, not
            state.
        """
        return MapState(
            kind=self.kind,
            config={"local_map": self.config.to_dict(),
                    "global_map": self.global_config.to_dict()},
            scalars={"row0": int(self._row0), "col0": int(self._col0),
                     "anchor": None if self._anchor is None
                     else [float(v) for v in self._anchor],
                     "cell": [int(v) for v in self._cell],
                     "pose": None if self.pose is None
                     else [float(self.pose.x), float(self.pose.y), float(self.pose.yaw)]},
            arrays={name: getattr(self, name).copy() for name in self.STATE_ARRAYS})

    @classmethod
    def from_state(cls, state: MapState) -> OmniMap:
        """A map rebuilt from :meth:`get_state`'s ``state``, bit for bit.

        Raises
        ------
        ValueError
            Naming the bad item: another kind, a missing or bad configuration section, a
            missing, unknown or ill-typed scalar (a ring origin outside the grid), a missing
            or unknown array, or an array whose dtype or shape does not fit the
            configuration. Nothing is built then.
        """
        if not isinstance(state, MapState):
            raise TypeError(f"state is a {type(state).__name__}: expected a MapState")
        state.require_kind(cls)
        configs = []
        for name, section_cls in (("local_map", LocalMapConfig),
                                  ("global_map", GlobalMapConfig)):
            try:
                configs.append(section_cls.from_dict(state.section(name)))
            except ConfigError as exc:
                raise ValueError(f"state.config[{name!r}]: {exc}") from None
        extra = sorted(set(state.config) - {"local_map", "global_map"})
        if extra:
            raise ValueError(f"state.config[{extra[0]!r}]: an omni map takes only local_map "
                             "and global_map")
        extra = sorted(set(state.scalars) - set(cls._SCALARS))
        if extra:
            raise ValueError(f"state.scalars[{extra[0]!r}]: not an omni scalar (expected "
                             f"{', '.join(cls._SCALARS)})")
        row0 = state.scalar("row0", "int")
        col0 = state.scalar("col0", "int")
        anchor = state.scalar("anchor", "floats", length=2, optional=True)
        cell = state.scalar("cell", "ints", length=2)
        pose = state.scalar("pose", "floats", length=3, optional=True)
        m = cls(*configs)
        if not (0 <= row0 < m.rows and 0 <= col0 < m.cols):
            raise ValueError(f"state.scalars['row0'], ['col0'] = {row0}, {col0}: outside the "
                             f"{m.rows} × {m.cols} grid")
        extra = sorted(set(state.arrays) - set(cls.STATE_ARRAYS))
        if extra:
            raise ValueError(f"state.arrays[{extra[0]!r}]: not an omni array (expected "
                             f"{', '.join(cls.STATE_ARRAYS)})")
        arrays = {name: state.array(name, np.float32, (m.rows, m.cols))
                  for name in cls.STATE_ARRAYS}
        for name, arr in arrays.items():
            getattr(m, name)[...] = arr
        m._row0, m._col0 = row0, col0
        m._anchor = None if anchor is None else (anchor[0], anchor[1])
        m._cell = (cell[0], cell[1])
        m.pose = None if pose is None else Pose2D(*pose)
        return m

    def point_values(self, which: str = "floor") -> tuple[np.ndarray, np.ndarray]:
        """The cells of one grid as points with one value each, for point-cloud export (the
        contract's optional :meth:`point_values`).

        Parameters
        ----------
        which : str
            ``"floor"`` or ``"ceiling"``.

        Returns
        -------
        points_map : ndarray, shape (N, 3), float64
            The filled cells of that grid, in ``map`` (as in :meth:`to_points`).
        values : ndarray, shape (N,), float64
            Each point's height above the floor (its ``z``), metres.
        """
        if which not in self.layer_names:
            raise ValueError(f"which = {which!r}: expected 'floor' or 'ceiling'")
        pts = self.to_points()
        n_floor = int(np.count_nonzero(np.isfinite(self.floor_layer)))
        pts = pts[:n_floor] if which == "floor" else pts[n_floor:]
        return pts, pts[:, 2].copy()
