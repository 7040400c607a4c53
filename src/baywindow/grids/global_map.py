"""The global floor and ceiling maps, fixed in the ``map`` frame, unbounded (in tiles), and
their occupancy grid."""

from __future__ import annotations

import math
import sys
import warnings
from typing import ClassVar

import numpy as np

from ..config import ConfigError, GlobalMapConfig
from ..geometry import Pose2D
from . import _kernels as K
from . import tiles as T
from ._common import STAMP_TICK, finite_xyz, stamp_ticks
from .bay_window import SlidingBayWindowMap
from .contract import MapState, register_map
from .omni import OmniMap
from .tiles import TILE, TILE_SHIFT, CellBox

__all__ = ["FREE", "MAX_POSITION", "OCCUPIED", "UNKNOWN", "UNKNOWN_MM", "CellBox",
           "GlobalElevationMap", "check_pose"]

#: The floor and ceiling layers' value of a cell never observed (int16 millimetres).
UNKNOWN_MM = K.UNKNOWN_MM
UNKNOWN = np.int8(-1)
FREE = np.int8(0)
OCCUPIED = np.int8(100)


def _pad(a: np.ndarray) -> np.ndarray:
    """``a`` padded by one cell (False) on its last two axes."""
    return np.pad(a, ((0, 0),) * (a.ndim - 2) + ((1, 1), (1, 1)))


def _bridge_combs(occ: np.ndarray) -> None:
    """In place: every unknown cell of ``occ`` whose two opposite neighbours (left and right,
    below and above, or either diagonal pair) are free, and whose 3 × 3 block holds no occupied
    cell, becomes free. One pass: a gap of two cells stays unknown. The grid is ``occ``'s last
    two axes (leading ones: a stack of grids)."""
    free = _pad(occ == FREE)
    pad_obst = _pad(occ == OCCUPIED)
    rows, cols = occ.shape[-2:]
    near = np.zeros(occ.shape, dtype=bool)
    for dr in range(3):
        for dc in range(3):
            near |= pad_obst[..., dr:dr + rows, dc:dc + cols]
    between = ((free[..., 1:-1, :-2] & free[..., 1:-1, 2:])
               | (free[..., :-2, 1:-1] & free[..., 2:, 1:-1])
               | (free[..., :-2, :-2] & free[..., 2:, 2:])
               | (free[..., :-2, 2:] & free[..., 2:, :-2]))
    occ[(occ == UNKNOWN) & between & ~near] = FREE


#: A free cell beside an obstacle and the unknown keeps free in the occupancy when rays crossed
#: at least this many of the 4 squares (of 4 × 4, :func:`~baywindow.grids._kernels.hit_bit`)
#: along each of its sides that does not face a free cell (:func:`_guard_edges`).
GUARD_SQUARES = 3
# the bits of the squares along each side of a cell (bit 4·row + column, row 0 towards −y):
# (row offset, column offset of the neighbour across it, bits)
_SIDES = ((-1, 0, (0, 1, 2, 3)), (1, 0, (12, 13, 14, 15)), (0, -1, (0, 4, 8, 12)),
          (0, 1, (3, 7, 11, 15)))


def _guard_edges(occ: np.ndarray, free_squares: np.ndarray | None = None,
                 drops: np.ndarray | None = None) -> None:
    """In place: a free cell of ``occ`` that touches (of its 8 neighbours) both an occupied and
    an unknown cell, or that lies between two occupied ones (opposite neighbours, across or
    diagonally), becomes unknown — the first unless ``free_squares`` (the squares rays crossed
    in each cell, uint16 of :func:`~baywindow.grids._kernels.hit_bit`'s bits, ``occ``'s shape)
    shows at least :data:`GUARD_SQUARES` of the 4 squares along each side of it that does not
    face a free cell crossed (its corners are not asked: a cell whose obstacle and unknown
    touch it only at its corners stays free). A side facing a drop (``drops``, a mask of
    ``occ``'s shape) is never shown: a ray shows the band empty, not the floor there — and so
    (session 17) a free cell with a drop across one of its sides becomes unknown whatever
    touches it: where the floor ends between the two is not known, and a ray along the edge
    crossed only the floor's part of the cell (an outsider's stairs: a cell 38 % over the
    drop, every neighbour known).

    The first is the edge of what was seen beside an obstacle: an obstacle that fills only part
    of a cell (a desk's edge, a bin's rim, a wall's end, 2 cm into the cell) leaves the rest
    free, and a ray through that part clears the cell — while the obstacle's unseen side lies
    in the unknown next to it. Rays that crossed the cell along its edges towards what is not
    free show that part empty too. The second is a one-cell gap in a wall or between two
    obstacles, too narrow to drive through, which a ray grazing both sides cleared. Free cells
    inside seen free space, and those along a wall seen from the open side, stay free. The grid
    is ``occ``'s last two axes (leading ones: a stack of grids).
    """
    free = occ == FREE
    rows, cols = occ.shape[-2:]
    po = _pad(occ == OCCUPIED)
    pu = _pad(occ == UNKNOWN)
    near_obst = np.zeros(occ.shape, dtype=bool)
    near_unknown = np.zeros(occ.shape, dtype=bool)
    for dr in range(3):
        for dc in range(3):
            near_obst |= po[..., dr:dr + rows, dc:dc + cols]
            near_unknown |= pu[..., dr:dr + rows, dc:dc + cols]
    between = ((po[..., 1:-1, :-2] & po[..., 1:-1, 2:]) | (po[..., :-2, 1:-1] & po[..., 2:, 1:-1])
               | (po[..., :-2, :-2] & po[..., 2:, 2:]) | (po[..., :-2, 2:] & po[..., 2:, :-2]))
    edge = near_obst & near_unknown
    pdrop = None if drops is None else _pad(drops)
    if free_squares is not None:
        sq = free_squares.astype(np.uint16, copy=False)  # (2 bytes a cell: a map's bands)
        pnf = _pad(~free)
        shown = np.ones(occ.shape, dtype=bool)
        for dr, dc, bits in _SIDES:
            faces = pnf[..., 1 + dr:1 + dr + rows, 1 + dc:1 + dc + cols]
            ok = sum((sq >> b) & 1 for b in bits) >= GUARD_SQUARES
            if pdrop is not None:
                ok &= ~pdrop[..., 1 + dr:1 + dr + rows, 1 + dc:1 + dc + cols]
            shown &= ~faces | ok
        edge &= ~shown
    if pdrop is not None:  # a drop across a side: unknown whatever else touches the cell
        for dr, dc, _bits in _SIDES:
            edge |= pdrop[..., 1 + dr:1 + dr + rows, 1 + dc:1 + dc + cols]
    occ[free & (edge | between)] = UNKNOWN


#: The fan's rays clear up to this many cells before each hit (and before a plane's shadow).
FAN_MARGIN_CELLS = 0.5
#: Two consecutive scan planes at most this far apart in azimuth (radians), from sensor
#: positions at most :data:`WEDGE_MAX_MOVE` apart and scans at most :data:`WEDGE_MAX_DT`
#: apart, have the wedge between them filled (:func:`~baywindow.grids._kernels.fan_wedge`).
WEDGE_MAX_GAP = math.radians(7.0)
WEDGE_MAX_MOVE = 0.1
WEDGE_MAX_DT = 0.15
#: A fan's hit in the obstacle band lower than this above ``obstacle_threshold`` (metres)
#: marks its cell itself (a low step, which the window's rows lose).
LOW_HIT_BAND = 0.1


#: A pose farther than this from the map's origin is refused, metres.
MAX_POSITION = 1e8


def _check_sensor_xy(sensor_xy: object, pose: Pose2D) -> tuple[float, float]:
    """``sensor_xy`` as two finite floats (default: ``pose``'s position), else a ``ValueError``
    naming it."""
    if sensor_xy is None:
        return (pose.x, pose.y)
    try:
        sx, sy = (float(v) for v in sensor_xy)  # type: ignore[attr-defined]
    except (TypeError, ValueError):
        raise ValueError(f"sensor_xy = {sensor_xy!r}: expected two numbers (x, y), metres in "
                         "map") from None
    if not (math.isfinite(sx) and math.isfinite(sy)):
        raise ValueError(f"sensor_xy = {sensor_xy!r}: must be finite")
    return (sx, sy)


def check_pose(pose: object, name: str = "pose") -> Pose2D:
    """``pose`` if it is a :class:`Pose2D` within :data:`MAX_POSITION` of the origin, else a
    ``TypeError``/``ValueError`` naming it (a NaN or infinite pose cannot be built at all)."""
    if not isinstance(pose, Pose2D):
        raise TypeError(f"{name} is a {type(pose).__name__}: expected a Pose2D")
    if abs(pose.x) > MAX_POSITION or abs(pose.y) > MAX_POSITION:
        raise ValueError(f"{name} = ({pose.x!r}, {pose.y!r}): more than {MAX_POSITION:g} m from "
                         "the map's origin (a unit mix-up, or an uninitialised pose?)")
    return pose


def check_angle_increment(angle_increment: float) -> None:
    """ValueError unless ``angle_increment`` is a scan's angle between beams, radians in
    (0, 0.1) (what :meth:`GlobalElevationMap.clear_scan` takes)."""
    if not 0.0 < angle_increment < 0.1:
        raise ValueError(f"angle_increment = {angle_increment!r}: expected a scan's angle "
                         "between beams, radians (0 to 0.1)")


def _classify(f: np.ndarray, obstacle_mm: int, drop_mm: int) -> np.ndarray:
    occ = np.where((f > obstacle_mm) | (f <= -drop_mm), OCCUPIED, FREE).astype(np.int8)
    occ[f == K.UNKNOWN_MM] = UNKNOWN
    return occ


@register_map
class GlobalElevationMap:
    """Floor and ceiling elevation maps fixed in ``map`` (dissertation 4.1.1; docs/design.md),
    unbounded: kept in tiles allocated where something is seen.

    Cell ``(i, j)`` — row ``i`` along +y, column ``j`` along +x — has its centre at
    ``(j·r, i·r)`` of ``map``, in an index that stays the same as the map grows
    (:meth:`cell_of`, :meth:`position_of`; the tiles and boxes are in
    :mod:`baywindow.grids.tiles`). Memory grows with the area seen: a tile of 32 × 32 cells,
    10 KiB, is allocated the first time a cell of it becomes known. ``global_map.width`` and
    ``length``, if configured, bound the map to the cells centred within ``±width/2``,
    ``±length/2`` of the origin; readings beyond are counted in :attr:`outside` and warned
    about once.

    Layers, per cell (10 bytes; the dissertation's had 8):

    ============ ====== =======================================================================
    layer        dtype  meaning
    ============ ====== =======================================================================
    floor        int16  height above the floor of the reading farthest from the floor,
                        millimetres (a drop is negative); 0 where a ray cleared it as
                        observed-free, 1 (``WEDGE_MM``) where the wedge between two scan
                        planes filled it as free (:meth:`clear_scan`); −32768 never observed
    ceiling      int16  ``ceiling_height − height`` of the lowest reading above
                        ``ceiling_threshold``, millimetres (larger = closer to the robot);
                        −32768 never observed
    stamp        uint16 time of the last update, 0.1 s ticks modulo 6553.6 s
    hits         uint32 low 16 bits: where in the cell the fans hit something in the
                        obstacle band, bit ``4·row + column`` of a 4 × 4 split of the cell;
                        high 16 bits: the squares rays crossed while the cell was free
                        (:meth:`clear_scan`); 0 none
    ============ ====== =======================================================================

    Read them over a box of cells (:meth:`layer`, :meth:`occupancy`; by default the
    :attr:`extent`, the box of the known cells — or the bound, if configured), or at
    positions (:meth:`occupancy_at`).

    Parameters
    ----------
    config : GlobalMapConfig
        Resolution, optional bound, the floor/ceiling split and the occupancy thresholds.
    """

    def __init__(self, config: GlobalMapConfig) -> None:
        if not isinstance(config, GlobalMapConfig):
            raise TypeError(f"config is a {type(config).__name__}: expected a GlobalMapConfig")
        self.config = config
        self.resolution = config.map_resolution
        self.bound: CellBox | None = None
        if config.width is not None and config.length is not None:
            r = self.resolution
            c = math.floor(0.5 * config.width / r + 1e-9)
            w = math.floor(0.5 * config.length / r + 1e-9)
            self.bound = CellBox(-w, -c, 2 * w + 1, 2 * c + 1, r)
        self._fov = np.empty((3, 0, 2))
        self._fov_counts = np.zeros(3, dtype=np.int64)
        self.last_cleared = 0
        #: Readings beyond the configured bound since the map was made (unbounded: only any
        #: more than 2⁶² cells from the origin).
        self.outside = 0
        # the previous scan plane of clear_scan: sensor x, y, azimuth, reaches, stamp
        # (and the cosine and sine of the azimuth)
        self._prev_fan: tuple[float, float, float, tuple[float, float], float, float,
                              float] | None = None
        #: clear_scan's constants of the configuration (:func:`_fan_constants`)
        self._fan_consts = _fan_constants(config, self.resolution)
        self._warned_outside = False
        self._bounds = np.zeros(4, dtype=np.int64)
        b = self.bound
        #: the cells the kernels may touch, (i0, i1, j0, j1) inclusive: the bound, or any
        self._limits = (np.array([b.row0, b.row0 + b.rows - 1, b.col0, b.col0 + b.cols - 1],
                                 dtype=np.float64) if b is not None
                        else np.array([-_NO_LIMIT, _NO_LIMIT, -_NO_LIMIT, _NO_LIMIT],
                                      dtype=np.float64))
        self._state = np.zeros(4, dtype=np.int64)  # tiles_assign's resumable state
        self._deferred = np.empty(1024, dtype=np.int64)  # and the readings it puts off
        self._frame = np.zeros(7)  # and the pose it moves the points by, the sensor
        #: tiles_assign's params, with rays (True) and with the window's clearing (False)
        self._assign_params = {
            rays: np.array([config.map_resolution, config.ceiling_threshold,
                            config.ceiling_height,
                            config.obstacle_threshold if rays else -math.inf,
                            config.drop_threshold if rays else -math.inf])
            for rays in (True, False)}
        self._reset_tiles(0)

    # ------------------------------------------------------------------ tiles
    def _reset_tiles(self, capacity: int) -> None:
        self._floor_t = np.full((capacity, TILE, TILE), K.UNKNOWN_MM, dtype=np.int16)
        self._ceiling_t = np.full((capacity, TILE, TILE), K.UNKNOWN_MM, dtype=np.int16)
        self._stamp_t = np.zeros((capacity, TILE, TILE), dtype=np.uint16)
        #: the squares the fans' hits pinned in each cell (4 × 4, _kernels.hit_bit): what a
        #: ray must pass through to clear the cell; in the high 16 bits (_kernels.FREE_SHIFT)
        #: the squares rays crossed while it was free, which the occupancy's edge guard reads.
        #: Tiles are never freed, so a new tile's entry is the pool's initial 0
        self._hits_t = np.zeros((capacity, TILE, TILE), dtype=np.uint32)
        self._keys = np.zeros((capacity, 2), dtype=np.int64)
        self._count = np.zeros(1, dtype=np.int64)
        self._index: dict[tuple[int, int], int] = {}
        # the tile directory: _dir[a, b] is the pool index of tile (_dir0[0] + a, _dir0[1] + b)
        # or -1; every allocated tile inside its rectangle is in it. It grows over the tiles
        # the map writes to (_grow_dir) while it stays small against them; tiles beyond it
        # are found through _index
        self._dir = np.full((0, 0), -1, dtype=np.int64)
        self._dir0 = np.zeros(2, dtype=np.int64)

    def _reserve(self, more: int) -> None:
        """Room for ``more`` tiles beyond those in use; grows by an eighth at least."""
        n = int(self._count[0])
        cap = self._floor_t.shape[0]
        if n + more <= cap:
            return
        new_cap = max(n + more, cap + cap // 8 + 4)
        for name, fill in (("_floor_t", K.UNKNOWN_MM), ("_ceiling_t", K.UNKNOWN_MM),
                           ("_stamp_t", 0), ("_hits_t", 0)):
            old = getattr(self, name)
            grown = np.full((new_cap, TILE, TILE), fill, dtype=old.dtype)
            grown[:n] = old[:n]
            setattr(self, name, grown)
        keys = np.zeros((new_cap, 2), dtype=np.int64)
        keys[:n] = self._keys[:n]
        self._keys = keys

    def _lut(self, box: tuple[int, int, int, int], grow: bool = True
             ) -> tuple[np.ndarray, int, int]:
        """The tiles over ``box`` = ``(row0, col0, rows, cols)``: ``lut[a, b]`` is the pool
        index of tile ``(ti0 + a, tj0 + b)`` or −1. A view of the directory where it covers
        the box (after growing it, with ``grow``, if it may), so that a kernel allocating a
        tile records it there; else a table of its own (:meth:`_index_new` records the
        kernel's new tiles)."""
        i0, j0, h, w = box
        ti0 = i0 >> TILE_SHIFT
        tj0 = j0 >> TILE_SHIFT
        ti1 = (i0 + h - 1) >> TILE_SHIFT
        tj1 = (j0 + w - 1) >> TILE_SHIFT
        if self._covers(ti0, tj0, ti1, tj1) or (grow and self._grow_dir(ti0, tj0, ti1, tj1)):
            a, b = ti0 - int(self._dir0[0]), tj0 - int(self._dir0[1])
            return self._dir[a:a + ti1 - ti0 + 1, b:b + tj1 - tj0 + 1], ti0, tj0
        lut = np.full((ti1 - ti0 + 1, tj1 - tj0 + 1), -1, dtype=np.int64)
        get = self._index.get
        for a in range(lut.shape[0]):
            for b in range(lut.shape[1]):
                lut[a, b] = get((ti0 + a, tj0 + b), -1)
        return lut, ti0, tj0

    def _covers(self, ti0: int, tj0: int, ti1: int, tj1: int) -> bool:
        """Whether the directory covers tiles ``ti0..ti1`` × ``tj0..tj1``."""
        return _lut_covers(self._dir, self._dir0, ti0, tj0, ti1, tj1)

    def _grow_dir(self, ti0: int, tj0: int, ti1: int, tj1: int) -> bool:
        """Grow the directory over tiles ``ti0..ti1`` × ``tj0..tj1`` too, with a margin, unless
        it would then hold more than ``max(_DIR_MIN_SLOTS, _DIR_PER_TILE × (tiles + the box's
        tiles))`` slots (the map's tiles lie far apart); returns whether it covers them."""
        # the cap counts the tiles the box may add; the slots count the union's rectangle
        cap = max(_DIR_MIN_SLOTS,
                  _DIR_PER_TILE * (self.tiles + (ti1 - ti0 + 1) * (tj1 - tj0 + 1)))
        h, w = self._dir.shape
        if h and w:
            d0, d1 = int(self._dir0[0]), int(self._dir0[1])
            ti0, tj0 = min(ti0, d0), min(tj0, d1)
            ti1, tj1 = max(ti1, d0 + h - 1), max(tj1, d1 + w - 1)
        mi, mj = 2 + (ti1 - ti0 + 1) // 4, 2 + (tj1 - tj0 + 1) // 4
        for m_i, m_j in ((mi, mj), (0, 0)):
            rows, cols = ti1 - ti0 + 1 + 2 * m_i, tj1 - tj0 + 1 + 2 * m_j
            if rows * cols <= cap:
                break
        else:
            return False
        lut = np.full((rows, cols), -1, dtype=np.int64)
        org = np.array([ti0 - m_i, tj0 - m_j], dtype=np.int64)
        keys = self._keys[:self.tiles]
        a, b = keys[:, 0] - org[0], keys[:, 1] - org[1]
        inside = (a >= 0) & (a < rows) & (b >= 0) & (b < cols)
        lut[a[inside], b[inside]] = np.flatnonzero(inside)
        self._dir, self._dir0 = lut, org
        return True

    def _gather(self, box: tuple[int, int, int, int], ceiling: bool = True, grow: bool = True
                ) -> tuple[tuple[np.ndarray, int, int], np.ndarray, np.ndarray | None, np.ndarray]:
        """Dense copies of the layers over ``box`` (row0, col0, rows, cols); the ceiling's is
        None unless ``ceiling``. ``grow``: the box will be scattered back (see :meth:`_lut`)."""
        lut, ti0, tj0 = self._lut(box, grow)
        shape = (box[2], box[3])
        floor = np.empty(shape, dtype=np.int16)
        stamp = np.empty(shape, dtype=np.uint16)
        ceil = np.empty(shape, dtype=np.int16) if ceiling else _NO_CEILING
        T.gather_layers(self._floor_t, self._ceiling_t, self._stamp_t, lut, ti0, tj0, box[0],
                        box[1], floor, ceil, stamp, K.UNKNOWN_MM, ceiling)
        return (lut, ti0, tj0), floor, (ceil if ceiling else None), stamp

    def _scatter(self, where: tuple[np.ndarray, int, int], box: tuple[int, int, int, int],
                 floor: np.ndarray, ceil: np.ndarray | None, stamp: np.ndarray) -> None:
        lut, ti0, tj0 = where
        self._reserve(lut.size)
        n0 = int(self._count[0])
        if T.scatter(self._floor_t, self._ceiling_t, self._stamp_t, self._keys, self._count, lut,
                  ti0, tj0, box[0], box[1], floor, floor if ceil is None else ceil, stamp,
                  K.UNKNOWN_MM, ceil is not None):
            self._index_new(n0)

    def _box_of(self, xy: np.ndarray, extra: tuple[float, float] | None = None,
                pad: int = 1) -> tuple[int, int, int, int] | None:
        """The (bound-clipped) box ``(row0, col0, rows, cols)`` of the cells of the finite
        positions ``xy`` (rows of x, y; more columns ignored) and of ``extra``, grown by
        ``pad`` cells; None when there is none."""
        m = T.cell_bounds(xy, xy.shape[0], 1.0 / self.resolution, self._bounds)
        return self._box_from_bounds(m, extra, pad)

    def _box_from_bounds(self, m: int, extra: tuple[float, float] | None = None,
                         pad: int = 1) -> tuple[int, int, int, int] | None:
        """:meth:`_box_of` once :func:`~baywindow.grids.tiles.cell_bounds` has written the
        cells' bounds of ``m`` finite positions to ``_bounds``."""
        inv = 1.0 / self.resolution
        i0, i1, j0, j1 = self._bounds.tolist() if m else (0, -1, 0, -1)
        if extra is not None:
            ei = math.floor(extra[1] * inv + 0.5)
            ej = math.floor(extra[0] * inv + 0.5)
            i0, i1, j0, j1 = ((ei, ei, ej, ej) if not m
                              else (min(i0, ei), max(i1, ei), min(j0, ej), max(j1, ej)))
        elif not m:
            return None
        return self._clip_box(i0 - pad, j0 - pad, i1 + pad, j1 + pad)

    def _box_of_finite(self, xs: tuple[float, ...], ys: tuple[float, ...],
                       pad: int = 1) -> tuple[int, int, int, int] | None:
        """:meth:`_box_of` of a few finite positions given as plain floats (x's, then y's),
        binned as :func:`~baywindow.grids.tiles.cell_bounds` bins them, without numpy."""
        inv = 1.0 / self.resolution
        return self._clip_box(math.floor(min(ys) * inv + 0.5) - pad,
                              math.floor(min(xs) * inv + 0.5) - pad,
                              math.floor(max(ys) * inv + 0.5) + pad,
                              math.floor(max(xs) * inv + 0.5) + pad)

    def _clip_box(self, i0: int, j0: int, i1: int, j1: int
                  ) -> tuple[int, int, int, int] | None:
        """The box of cells ``i0..i1`` × ``j0..j1`` (inclusive) as ``(row0, col0, rows,
        cols)``, clipped to the bound (None if nothing is left); ValueError if too wide."""
        if (i1 - i0 + 1) * (j1 - j0 + 1) > _MAX_SCRATCH:
            self._too_wide(i0, j0, i1, j1)
        b = self.bound
        if b is not None:
            i0, j0 = max(i0, b.row0), max(j0, b.col0)
            i1, j1 = min(i1, b.row0 + b.rows - 1), min(j1, b.col0 + b.cols - 1)
            if i1 < i0 or j1 < j0:
                return None
        return (i0, j0, i1 - i0 + 1, j1 - j0 + 1)

    def _too_wide(self, i0: int, j0: int, i1: int, j1: int) -> None:
        raise ValueError(f"positions span {i1 - i0 + 1} × {j1 - j0 + 1} cells at once "
                         f"(at {self.resolution} m, from x = {j0 * self.resolution:.6g}, "
                         f"y = {i0 * self.resolution:.6g} m): more than one scan or local "
                         "map can reach")

    # ------------------------------------------------------------------ access
    @property
    def tiles(self) -> int:
        """Tiles allocated (each :data:`~baywindow.grids.tiles.TILE`² cells)."""
        return int(self._count[0])

    @property
    def nbytes(self) -> int:
        """Bytes of the layers in the allocated tiles: ``tiles × 32² × 10`` (floor, ceiling
        and stamp, 2 bytes each, and hits, 4)."""
        return self.tiles * TILE * TILE * 10

    @property
    def held_nbytes(self) -> int:
        """Bytes the map holds: its arrays with their spare tile capacity, the tile keys, the
        tile directory, and the index from tile keys to tiles (a dict and its key tuples)."""
        index = sys.getsizeof(self._index) + sum(
            sys.getsizeof(k) + sys.getsizeof(k[0]) + sys.getsizeof(k[1]) for k in self._index)
        return (self._floor_t.nbytes + self._ceiling_t.nbytes + self._stamp_t.nbytes
                + self._hits_t.nbytes + self._keys.nbytes + self._dir.nbytes + index)

    @property
    def extent(self) -> CellBox:
        """The box of cells the layer reads cover by default: the configured bound if there
        is one, else the smallest box holding every known cell (the one cell at the origin
        while nothing is known)."""
        if self.bound is not None:
            return self.bound
        out = np.zeros(4, dtype=np.int64)
        if not T.known_bounds(self._floor_t, self._ceiling_t, self._keys, self.tiles,
                              K.UNKNOWN_MM, out):
            return CellBox(0, 0, 1, 1, self.resolution)
        i0, i1, j0, j1 = (int(v) for v in out)
        return CellBox(i0, j0, i1 - i0 + 1, j1 - j0 + 1, self.resolution)

    @property
    def shape(self) -> tuple[int, int]:
        """``(rows, cols)`` of :attr:`extent`."""
        return self.extent.shape

    @property
    def rows(self) -> int:
        """Rows of :attr:`extent`."""
        return self.extent.rows

    @property
    def cols(self) -> int:
        """Columns of :attr:`extent`."""
        return self.extent.cols

    @property
    def x0(self) -> float:
        """``map`` x of the centre of :attr:`extent`'s first column, metres."""
        return self.extent.x0

    @property
    def y0(self) -> float:
        """``map`` y of the centre of :attr:`extent`'s first row, metres."""
        return self.extent.y0

    def _box(self, box: CellBox | None) -> CellBox:
        if box is None:
            return self.extent
        if not isinstance(box, CellBox):
            raise TypeError(f"box is a {type(box).__name__}: expected a CellBox")
        if abs(box.resolution - self.resolution) > 1e-12:
            raise ValueError(f"box at {box.resolution} m, the map's cells are "
                             f"{self.resolution} m")
        if box.rows * box.cols > _MAX_READ:
            raise ValueError(f"box of {box.rows} × {box.cols} cells: more than {_MAX_READ} at "
                             "once; read it in parts")
        return box

    def layer(self, name: str, box: CellBox | None = None) -> np.ndarray:
        """A layer over ``box`` (default :attr:`extent`), a new array, row ``r`` / column
        ``c`` for cell ``(box.row0 + r, box.col0 + c)``.

        ``name``: ``floor_mm``, ``ceiling_mm`` (int16 mm, −32768 unknown), ``stamp`` (uint16
        ticks), ``hits`` (uint32: where fans hit the cell, and where rays crossed it free; 0
        none), ``floor``, ``ceiling`` (float32 metres, NaN unknown), ``occupancy`` (int8
        −1/0/100, as :meth:`occupancy`). Cells outside the bound read as unknown (hits 0).
        """
        if name == "occupancy":
            return self.occupancy(box)
        if name == "hits":
            box = self._box(box)
            out = np.zeros(box.shape, dtype=np.uint32)
            if not box.empty and self.tiles:
                lut, ti0, tj0 = self._lut(_t(box), False)
                T.gather(self._hits_t, lut, ti0, tj0, box.row0, box.col0, out, np.uint32(0))
            if self.bound is not None:
                inside = box.intersect(self.bound)
                keep = np.zeros(box.shape, dtype=bool)
                keep[inside.row0 - box.row0:inside.row0 - box.row0 + inside.rows,
                     inside.col0 - box.col0:inside.col0 - box.col0 + inside.cols] = True
                out[~keep] = 0
            return out
        if name not in _LAYER_NAMES:
            raise ValueError(f"layer {name!r}: expected one of {', '.join(_LAYER_NAMES)}, "
                             "hits, occupancy")
        box = self._box(box)
        floor, ceil, stamp = self._dense(box)
        if self.bound is not None:
            inside = box.intersect(self.bound)
            mask = np.ones(box.shape, dtype=bool)
            mask[inside.row0 - box.row0:inside.row0 - box.row0 + inside.rows,
                 inside.col0 - box.col0:inside.col0 - box.col0 + inside.cols] = False
            floor[mask] = K.UNKNOWN_MM
            ceil[mask] = K.UNKNOWN_MM
            stamp[mask] = 0
        raw = {"floor_mm": floor, "ceiling_mm": ceil, "stamp": stamp,
               "floor": floor, "ceiling": ceil}[name]
        return self._decode(raw) if name in ("floor", "ceiling") else raw

    def write_layer(self, name: str, values: object, box: CellBox | None = None) -> None:
        """Write a raw layer over ``box`` (default :attr:`extent`): ``floor_mm``,
        ``ceiling_mm`` (int16 mm, −32768 unknown) or ``stamp`` (uint16 ticks), an array of
        ``box.shape`` (for a map loaded from an image, a test's hand-made scene). Tiles are
        allocated where a cell becomes known or takes a stamp. The box must lie within the
        configured bound. ``hits`` (uint32, :meth:`layer`) goes only to tiles that exist:
        write the floor first (a cell nothing is known of holds no hits)."""
        if name not in ("floor_mm", "ceiling_mm", "stamp", "hits"):
            raise ValueError(f"layer {name!r}: expected floor_mm, ceiling_mm, stamp or hits")
        box = self._box(box)
        dtype: type[np.integer] = (np.uint16 if name == "stamp" else np.uint32
                                   if name == "hits" else np.int16)
        v = np.asarray(values)
        if v.shape != box.shape:
            raise ValueError(f"values have shape {v.shape}: the box is {box.shape}")
        if v.dtype != dtype:
            info = np.iinfo(dtype)
            if v.dtype.kind not in "iu" or (v.size and (v.min() < info.min or v.max() > info.max)):
                raise ValueError(f"values are {v.dtype} from {v.min() if v.size else '-'} to "
                                 f"{v.max() if v.size else '-'}: layer {name} is "
                                 f"{np.dtype(dtype)}")
            v = v.astype(dtype)
        if self.bound is not None and box.intersect(self.bound) != box:
            raise ValueError(f"box {box} reaches beyond the configured bound {self.bound}")
        if box.empty:
            return
        if name == "hits":
            if self.tiles:
                lut, ti0, tj0 = self._lut(_t(box), False)
                T.scatter_existing(self._hits_t, lut, ti0, tj0, box.row0, box.col0,
                                   np.ascontiguousarray(v))
            return
        where, floor, ceil, stamp = self._gather(_t(box))
        assert ceil is not None
        {"floor_mm": floor, "ceiling_mm": ceil, "stamp": stamp}[name][...] = v
        self._scatter(where, _t(box), floor, ceil, stamp)

    def _dense(self, box: CellBox) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Dense copies of the floor, ceiling and stamp layers over ``box``."""
        if box.empty:
            return (np.zeros(box.shape, dtype=np.int16), np.zeros(box.shape, dtype=np.int16),
                    np.zeros(box.shape, dtype=np.uint16))
        _, floor, ceil, stamp = self._gather(_t(box), grow=False)
        assert ceil is not None
        return floor, ceil, stamp

    @staticmethod
    def _decode(mm: np.ndarray) -> np.ndarray:
        out = mm.astype(np.float32) / np.float32(1000.0)
        out[mm == K.UNKNOWN_MM] = np.nan
        return out

    @property
    def floor_mm(self) -> np.ndarray:
        """The floor layer over :attr:`extent`, int16 mm (a read-only copy)."""
        return _read_only(self.layer("floor_mm"))

    @property
    def ceiling_mm(self) -> np.ndarray:
        """The ceiling layer over :attr:`extent`, int16 mm (a read-only copy)."""
        return _read_only(self.layer("ceiling_mm"))

    @property
    def stamp(self) -> np.ndarray:
        """The stamp layer over :attr:`extent`, uint16 ticks (a read-only copy)."""
        return _read_only(self.layer("stamp"))

    @property
    def floor(self) -> np.ndarray:
        """Floor heights over :attr:`extent`, float32 metres, NaN where never observed."""
        return self.layer("floor")

    @property
    def ceiling(self) -> np.ndarray:
        """Ceiling values ``ceiling_height − height`` over :attr:`extent`, float32 metres, NaN
        where unknown."""
        return self.layer("ceiling")

    def cell_of(self, x: float, y: float) -> tuple[int, int] | None:
        """The global index ``(i, j)`` of the cell holding map position ``(x, y)`` — centred at
        ``(j·r, i·r)`` —, or ``None`` outside the configured bound."""
        if not (math.isfinite(x) and math.isfinite(y)):
            raise ValueError(f"position ({x!r}, {y!r}): must be finite")
        if abs(x) > MAX_POSITION or abs(y) > MAX_POSITION:
            raise ValueError(f"position ({x!r}, {y!r}): more than {MAX_POSITION:g} m from the "
                             "origin")
        inv = 1.0 / self.resolution  # binned as the kernels bin: x·(1/r)
        i = math.floor(y * inv + 0.5)
        j = math.floor(x * inv + 0.5)
        b = self.bound
        if b is not None and not (b.row0 <= i < b.row0 + b.rows and b.col0 <= j < b.col0 + b.cols):
            return None
        return int(i), int(j)

    def position_of(self, i: int, j: int) -> tuple[float, float]:
        """Map position ``(x, y)`` of the centre of cell ``(i, j)`` (global index), metres."""
        for name, v in (("i", i), ("j", j)):
            if isinstance(v, bool) or not isinstance(v, int | np.integer):
                raise TypeError(f"cell index {name} = {v!r}: expected an integer")
        return j * self.resolution, i * self.resolution

    def clear(self) -> None:
        """Forget everything: every cell unknown, every tile released."""
        self._reset_tiles(0)
        self.outside = 0
        self._prev_fan = None

    def occupancy(self, box: CellBox | None = None) -> np.ndarray:
        """The floor map as a tri-state occupancy grid for 2D navigation, over ``box``
        (default :attr:`extent`; the box's :attr:`~CellBox.x0`, :attr:`~CellBox.y0` give its
        origin for a nav2 or ROS ``OccupancyGrid``).

        Returns
        -------
        ndarray, shape (box.rows, box.cols), int8
            −1 unknown (never observed), 0 free, 100 occupied (floor height above
            ``obstacle_threshold``, or ``drop_threshold`` or more below the floor: a
            drop). Row-major with rows along +y, row 0 at ``box.y0``. With ``clearing: rays``
            an unknown cell between two free ones (opposite neighbours, across or diagonally)
            with no obstacle or drop in its 3 × 3 block is free: the comb that a sweep's
            scan planes, 5.4° apart at the dissertation's speed, leave between them; then a
            free cell that touches both an obstacle and the unknown, or lies between two
            obstacles, is unknown (:func:`_guard_edges`: the part of an obstacle's edge cell
            a ray crossed beside it is not the whole cell).
        """
        box = self._box(box)
        if self.config.clearing != "rays":
            return _classify(self.layer("floor_mm", box), self._obstacle_mm, self._drop_mm)
        wide = box.grow(2)  # the guard reads the bridged neighbours, which read theirs
        floor = self.layer("floor_mm", wide)
        occ = _classify(floor, self._obstacle_mm, self._drop_mm)
        _bridge_combs(occ)
        _guard_edges(occ, self._free_squares(wide), self._drops(floor))
        return occ[2:-2, 2:-2].copy()

    def _free_squares(self, box: CellBox) -> np.ndarray:
        """The squares rays crossed in each cell of ``box`` (the hits layer's high half,
        uint16; 0 where no tile)."""
        out = np.zeros(box.shape, dtype=np.uint32)
        if not box.empty and self.tiles:
            lut, ti0, tj0 = self._lut(_t(box), False)
            T.gather(self._hits_t, lut, ti0, tj0, box.row0, box.col0, out, np.uint32(0))
        np.right_shift(out, np.uint32(K.FREE_SHIFT), out=out)
        return out.astype(np.uint16)

    def _drops(self, floor_mm: np.ndarray) -> np.ndarray:
        """Where the floor layer ``floor_mm`` holds a drop (``drop_threshold`` or more below
        the floor)."""
        return (floor_mm != K.UNKNOWN_MM) & (floor_mm <= -self._drop_mm)

    @property
    def _obstacle_mm(self) -> int:
        return round(self.config.obstacle_threshold * 1000.0)

    @property
    def _drop_mm(self) -> int:
        return round(self.config.drop_threshold * 1000.0)

    def occupancy_at(self, points_xy: object) -> np.ndarray:
        """The occupancy (−1/0/100, as :meth:`occupancy`) at map positions.

        Parameters
        ----------
        points_xy : array_like, shape (N, 2)
            ``map`` positions, metres; each must be finite.

        Returns
        -------
        ndarray, shape (N,), int8
        """
        xy = np.asarray(points_xy, dtype=np.float64)
        if xy.ndim != 2 or xy.shape[1] != 2:
            raise ValueError(f"points_xy has shape {xy.shape}: expected (N, 2)")
        if not np.isfinite(xy).all():
            bad = int(np.flatnonzero(~np.isfinite(xy).all(axis=1))[0])
            raise ValueError(f"points_xy[{bad}] = {xy[bad].tolist()}: must be finite")
        if xy.shape[0] and np.abs(xy).max() > MAX_POSITION:
            raise ValueError(f"points_xy reach {np.abs(xy).max():.6g} m: more than "
                             f"{MAX_POSITION:g} m from the origin")
        inv = 1.0 / self.resolution
        i = np.floor(xy[:, 1] * inv + 0.5).astype(np.int64)
        j = np.floor(xy[:, 0] * inv + 0.5).astype(np.int64)
        if self.config.clearing != "rays":
            return _classify(self._floor_at(i, j), self._obstacle_mm, self._drop_mm)
        # each position's 5 × 5 block: the bridging of its 3 × 3 neighbours, then the edge
        # guard of its own cell, exactly as occupancy() does over a grid
        f = np.stack([self._floor_at(i + di, j + dj) for di in range(-2, 3)
                      for dj in range(-2, 3)], axis=1).reshape(-1, 5, 5)
        sq = np.stack([self._floor_at(i + di, j + dj, self._hits_t) for di in range(-2, 3)
                       for dj in range(-2, 3)], axis=1).reshape(-1, 5, 5)
        occ = _classify(f, self._obstacle_mm, self._drop_mm)
        _bridge_combs(occ)
        _guard_edges(occ, (sq >> np.uint32(K.FREE_SHIFT)).astype(np.uint16), self._drops(f))
        return occ[:, 2, 2].copy()

    def _floor_at(self, i: np.ndarray, j: np.ndarray, pool: np.ndarray | None = None
                  ) -> np.ndarray:
        """Floor mm at global cells ``(i, j)``; unknown where no tile or outside the bound.
        With ``pool`` (the hits tiles), that layer's values instead (0 where none)."""
        out = (np.full(i.shape, K.UNKNOWN_MM, dtype=np.int16) if pool is None
               else np.zeros(i.shape, dtype=pool.dtype))
        n = self.tiles
        if n == 0 or i.size == 0:
            return out
        keys = self._keys[:n]
        code = (keys[:, 0] << 32) + keys[:, 1]
        order = np.argsort(code)
        sorted_code = code[order]
        q = ((i >> TILE_SHIFT) << 32) + (j >> TILE_SHIFT)
        pos = np.searchsorted(sorted_code, q)
        pos_c = np.minimum(pos, n - 1)
        hit = sorted_code[pos_c] == q
        if self.bound is not None:
            b = self.bound
            hit &= ((i >= b.row0) & (i < b.row0 + b.rows) & (j >= b.col0)
                    & (j < b.col0 + b.cols))
        t = order[pos_c[hit]]
        src = self._floor_t if pool is None else pool
        out[hit] = src[t, i[hit] & (TILE - 1), j[hit] & (TILE - 1)]
        return out

    def clear_scan(self, points_base: np.ndarray, pose: Pose2D, sensor_xyz: object,
                   plane_azimuth: float, stamp: float = 0.0,
                   angle_increment: float = math.radians(360.0 / 1024.0)) -> int:
        """Clear the floor cells one scan of a **vertical** fan shows free; return how many
        cell updates that made (:func:`~baywindow.grids._kernels.fan_clear`'s count, and the
        wedges' cells).

        Within the scan plane, a cell at horizontal distance ``d`` from the sensor is free when
        the beams show the whole obstacle band (floor to ``ceiling_threshold``) empty there: the
        beams that reached the floor clear their rays, each up to half a cell
        (:data:`FAN_MARGIN_CELLS`) before its hit and never past the plane's first *shadow*,
        the range (less half a cell) of its nearest hit in the band or of its first beam under
        the floor by more than ``drop_threshold``. The space
        behind an obstacle, under a tabletop or a seat, over a low step, beyond a drop's edge
        is so never cleared by that plane (:func:`~baywindow.grids._kernels.fan_clear`). A ray
        clears a cell only through its central half, so a cell an obstacle fills in part is not
        cleared by a ray grazing past it. Every hit in the band refreshes the stamp of the
        obstacle its cell holds, and so does every integration of the window's readings; an
        obstacle's cell is cleared only once nothing has hit it for ``obstacle_memory``
        seconds (a person who walked away, once the window no longer holds them). Stamps wrap
        after 6553.6 s: an obstacle unseen that long may be kept up to ``obstacle_memory``
        longer than it should.

        The fans record where in a cell they hit something (the ``hits`` layer, 4 × 4 squares
        of the cell); a ray clears a cell that was hit only by passing through one of those
        squares (a pole's corner, a step's edge stay), and a beam that went on past a cell
        where its highest reading was, at that height and through where it was hit over at
        least :data:`~baywindow.grids._kernels.PASS_MIN_SQUARES` squares, ends its obstacle
        memory at once (a person who left: the next ray through the squares frees it; a
        pole's few squares, a tabletop passed under, stay).

        A hit in the band less than :data:`LOW_HIT_BAND` above ``obstacle_threshold`` (a low
        step's top) marks its cell itself, the highest reading winning: the window's rows keep
        the nearest reading of their height, the step's face below the threshold, and lose
        it — unless range noise may have brought it short of the next cell and the beams above
        it hit the same face higher (a wall's foot, which the window maps;
        :func:`~baywindow.grids._kernels._tall_face`). Between this plane and the previous one
        (a scan at most :data:`WEDGE_MAX_DT` s before, at most :data:`WEDGE_MAX_GAP` away in
        azimuth, from within :data:`WEDGE_MAX_MOVE` m) the unknown cells of the wedge out to
        the nearer of the two
        planes' reaches become free, stopped before any obstacle or drop inside it
        (:func:`~baywindow.grids._kernels.fan_wedge`); without stamps (all 0) no wedge is
        filled.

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
        check_pose(pose)
        pts = np.ascontiguousarray(points_base, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise ValueError(f"points_base has shape {pts.shape}: expected (N, 3)")
        sensor = finite_xyz(sensor_xyz)
        if sensor is None or not math.isfinite(plane_azimuth):
            raise ValueError(f"sensor_xyz = {sensor_xyz!r}, plane_azimuth = {plane_azimuth!r}:"
                             " expected a finite point and angle")
        check_angle_increment(angle_increment)
        return self._clear_scan(pts, pose.x, pose.y, pose.yaw, sensor, plane_azimuth, stamp,
                                float(angle_increment))

    def _clear_scan(self, pts: np.ndarray, pose_x: float, pose_y: float, pose_yaw: float,
                    sensor: tuple[float, float, float], plane_azimuth: float, stamp: float,
                    angle_increment: float) -> int:
        """:meth:`clear_scan` on checked input: ``pts`` C-contiguous float64 ``(N, 3)``, the
        pose's finite coordinates, the sensor's three finite floats, a finite azimuth and an
        angle increment in (0, 0.1) (the :class:`~baywindow.Mapper` calls it directly)."""
        sx, sy, sz = sensor
        st = stamp_ticks(stamp)
        cfg = self.config
        consts = self._fan_consts
        if consts[0] is not cfg:
            consts = self._fan_consts = _fan_constants(cfg, self.resolution)
        _cfg, mark_below, margin, memory_ticks, obstacle_mm, drop_mm = consts
        # the points in map, z above the floor (as pose.transform_points, then + base_height),
        # and the bounds of their cells, in one kernel call
        c, sn = math.cos(pose_yaw), math.sin(pose_yaw)
        pm = np.empty(pts.shape)
        m = K.scan_to_map(pts, c, sn, pose_x, pose_y, cfg.base_height, pm, self._bounds,
                          1.0 / self.resolution)
        # the sensor in map, as transform_points moves a point (the same operations)
        o = (c * sx - sn * sy + pose_x, sn * sx + c * sy + pose_y, sz)
        box = self._box_from_bounds(m, extra=(o[0], o[1]))
        if box is None:
            return 0
        a = pose_yaw + plane_azimuth
        ca, sa = math.cos(a), math.sin(a)
        r = self.resolution
        # one box holds the fan and the wedges to the previous plane: its layers are gathered
        # and scattered back once
        prev = self._prev_fan
        if prev is not None and not self._wedge_follows(prev, o, a, stamp):
            prev = None
        if prev is not None:
            px, py = prev[0], prev[1]
            b2 = self._wedge_box(prev, o, ca, sa)
            if b2 is not None:
                i0, j0 = min(box[0], b2[0]), min(box[1], b2[1])
                i1 = max(box[0] + box[2], b2[0] + b2[2]) - 1
                j1 = max(box[1] + box[3], b2[1] + b2[3]) - 1
                big = self._clip_box(i0, j0, i1, j1)
                box = big if big is not None else box
            # its sensor position, direction and reaches, for the wedges
            wedge = (1, px, py, prev[5], prev[6], prev[3][0], prev[3][1], obstacle_mm,
                     drop_mm)
        else:
            wedge = (0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, obstacle_mm, drop_mm)
        # gather the box's floor, stamp and hits out of the tiles, clear the fan and the
        # wedges, scatter the box back (allocating the tiles that became known; the hits in a
        # tile still unknown are dropped: the first reading there comes with the next ones):
        # one kernel call (K.clear_scan_tiles)
        lut, ti0, tj0 = self._lut(box)
        self._reserve(lut.size)
        n0 = int(self._count[0])
        reach = np.zeros(2)
        n, new = K.clear_scan_tiles(
            (self._floor_t, self._ceiling_t, self._stamp_t, self._hits_t, self._keys,
             self._count), lut, (box[0], box[1], box[2], box[3], ti0, tj0), pm,
            (o[0], o[1], o[2] + cfg.base_height, ca, sa, box[1] * r, box[0] * r, r,
             cfg.obstacle_threshold, cfg.ceiling_threshold, cfg.drop_threshold, margin,
             float(angle_increment), mark_below), wedge, int(st), memory_ticks, reach)
        self._prev_fan = (float(o[0]), float(o[1]), a, (float(reach[0]), float(reach[1])),
                          stamp, ca, sa)
        if new:
            self._index_new(n0)
        return int(n)

    def _wedge_box(self, prev: tuple, o: tuple[float, float, float], ca: float, sa: float
                   ) -> tuple[int, int, int, int] | None:
        """The box (:meth:`_clip_box`) of every cell :func:`~baywindow.grids._kernels.fan_wedge`
        may test between the previous plane ``prev`` (``_prev_fan``) and this one (sensor
        ``o`` in map, direction ``(ca, sa)``).

        Each wedge is fan_wedge's triangle from the two sensor positions' midpoint along both
        planes' directions out to the nearer of their reaches, at most the previous plane's:
        the triangles out to the previous reaches hold them, and two cells around their
        corners' bounds hold every cell fan_wedge tests (its own bounds, floored and ceiled in
        the box's frame). A wedge is filled only out to more than a cell. (The square of the
        previous reach around both sensor positions holds them too, and made the box four
        times the size, all of it gathered out of the tiles and scattered back: a median 7304
        cells a scan against 1678 in the one-hour replay.)"""
        r = self.resolution
        mx, my = 0.5 * (prev[0] + o[0]), 0.5 * (prev[1] + o[1])
        pr0, pr1 = prev[3]
        xs, ys = [mx], [my]
        if pr0 > r:
            xs += [mx + pr0 * prev[5], mx + pr0 * ca]
            ys += [my + pr0 * prev[6], my + pr0 * sa]
        if pr1 > r:
            xs += [mx + pr1 * -prev[5], mx + pr1 * -ca]
            ys += [my + pr1 * -prev[6], my + pr1 * -sa]
        return self._box_of_finite(tuple(xs), tuple(ys), pad=2)

    @staticmethod
    def _wedge_follows(prev: tuple, o: tuple[float, float, float], a: float,
                       stamp: float) -> bool:
        """Whether this scan plane and the previous one (``prev``: its sensor position,
        azimuth, reaches and stamp) are neighbours of one sweep, the wedge between them filled
        (:data:`WEDGE_MAX_DT`, :data:`WEDGE_MAX_GAP`, :data:`WEDGE_MAX_MOVE`)."""
        px, py, pa, _preach, pstamp = prev[:5]
        gap = abs(math.remainder(a - pa, 2.0 * math.pi))
        return (0.0 < stamp - pstamp <= WEDGE_MAX_DT and gap <= WEDGE_MAX_GAP
                and math.hypot(o[0] - px, o[1] - py) <= WEDGE_MAX_MOVE)

    # ------------------------------------------------------------------ integration
    def integrate(self, local_map: SlidingBayWindowMap | OmniMap, pose: Pose2D,
                  stamp: float = 0.0, sensor_xy: tuple[float, float] | None = None, *,
                  max_age: float | None = None) -> int:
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

        With ``clearing: rays``, a window's reading in the obstacle band that would lie in the
        next cell along its line from the sensor had it been :data:`~baywindow.grids._kernels.
        HIT_SLACK` longer (2σ of the URG's range noise), where that next cell holds an
        obstacle, writes nothing: it may be a short reading of that obstacle's face, and made
        the cell before every face occupied (false-occupied 2.3 → 1.7 % at 10 cm and 3.0 → 1.5 %
        at 20 cm in the office). The cost: a face that enters its cell by less than the slack
        is left to the readings that land past it, and the office's false-free rose 0.1 points
        (docs/experiments.md). ``sensor_xy`` is the sensor's position in ``map`` (default: the
        pose's); the :class:`~baywindow.Mapper` gives it.

        With ``max_age`` (seconds; a window only), only the window's cells stamped at most
        that long before ``stamp`` (to the window's 0.25 s ticks) are folded in: an older
        reading was folded in when it was read, and folding it in again would refresh the
        obstacle memory of what the sweep has since passed without reading again (a person
        who left: the window keeps the nearest reading of a cell until the robot drives past
        it). The :class:`~baywindow.Mapper` gives one sweep there and back
        (:func:`~baywindow.motion.sweep.sweep_period`), after which the planes have come back
        to every azimuth they swept, and at least the time since its last integration.

        For an :class:`OmniMap` (already in ``map`` axes; ``pose`` is checked but its cells
        carry their own positions): with ``clearing: window`` every global cell its readings
        reach forgets what it held and takes the largest of them — the omni grid is the newer
        belief for its area; with ``rays`` its readings are assigned as a window's are (the
        fans clear what moved), but without the short-reading rule above (its cells hold
        readings from all round, not from one sensor position).
        """
        check_pose(pose)
        st = stamp_ticks(stamp)
        cfg = self.config
        sensor = _check_sensor_xy(sensor_xy, pose)
        if max_age is not None:
            if not max_age >= 0.0:
                raise ValueError(f"max_age = {max_age!r}: expected seconds, >= 0")
            if not isinstance(local_map, SlidingBayWindowMap):
                raise ValueError(f"max_age = {max_age!r} for a {type(local_map).__name__}: "
                                 "only a SlidingBayWindowMap's readings are selected by age")
        if isinstance(local_map, SlidingBayWindowMap):
            self.last_cleared = (self._clear_field_of_view(local_map, pose, st)
                                 if cfg.clearing == "window" else 0)
            # base_link points (the window's buffer: every filled cell, or those of max_age):
            # the kernel moves them into map (by pose, and up by base_height)
            pts = local_map._filled_points(local_map._fresh_tick(stamp, max_age))
            return self._assign(pts, st, False,
                                (pose.x, pose.y, pose.yaw), cfg.base_height,
                                sensor if cfg.clearing == "rays" else None)
        elif isinstance(local_map, OmniMap):
            self.last_cleared = 0
            pts = local_map.to_points()
            # with the window's field of view the omni grid is the newer belief for its cells;
            # with rays, a cleared cell must not lose its free space to the reset
            overwrite = cfg.clearing == "window"
        else:
            raise TypeError(f"local_map is a {type(local_map).__name__}: expected a "
                            "SlidingBayWindowMap or an OmniMap")
        return self._assign(np.ascontiguousarray(pts, dtype=np.float64), st, overwrite)

    def _integrate_window(self, local_map: SlidingBayWindowMap, x: float, y: float,
                          yaw: float, stamp: float, sensor: tuple[float, float],
                          max_age: float | None = None) -> int:
        """:meth:`integrate` of a sliding bay window with ``clearing: rays`` on checked input
        (the :class:`~baywindow.Mapper` calls it directly): the pose's finite floats within
        :data:`MAX_POSITION`, the sensor's two finite floats in ``map``, ``max_age`` None or
        seconds ≥ 0; ``stamp`` is checked here. The same kernels on the same points, without
        a Pose2D and the per-call arrays (:meth:`SlidingBayWindowMap._filled_points`)."""
        st = stamp_ticks(stamp)
        self.last_cleared = 0
        return self._assign(local_map._filled_points(local_map._fresh_tick(stamp, max_age)),
                            st, False, (x, y, yaw), self.config.base_height, sensor)

    def assign_points(self, points_map: np.ndarray, stamp: float = 0.0, *,
                      overwrite: bool = False) -> int:
        """Assign readings of ``map`` (z = height above the floor) as :meth:`integrate` does
        with a local map's points; return the number assigned.

        Readings beyond the configured bound are counted in :attr:`outside` (and warned about
        the first time); non-finite ones are skipped.
        """
        pts = np.ascontiguousarray(points_map, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise ValueError(f"points_map has shape {pts.shape}: expected (N, 3)")
        return self._assign(pts, stamp_ticks(stamp), overwrite)

    def _assign(self, pts: np.ndarray, st: np.uint16, overwrite: bool,
                pose: tuple[float, float, float] | None = None, dz: float = 0.0,
                sensor: tuple[float, float] | None = None) -> int:
        """:meth:`assign_points` on checked points (C-contiguous float64, ``(N, 3)``): in
        ``map``, or with ``pose`` (``x, y, yaw``: a :class:`Pose2D`'s floats) in the frame it
        maps to ``map``; ``dz`` is added to their
        heights (base_link's height above the floor); with ``sensor`` (its ``map`` position)
        an obstacle reading noise may have brought short of the next cell's obstacle writes
        nothing (:meth:`integrate`)."""
        params = self._assign_params[self.config.clearing == "rays"]
        frame = self._frame
        if pose is None:
            frame[0], frame[1], frame[2], frame[3] = 1.0, 0.0, 0.0, 0.0
        else:
            frame[0], frame[1] = math.cos(pose[2]), math.sin(pose[2])
            frame[2], frame[3] = pose[0], pose[1]
        frame[4] = dz
        frame[5], frame[6] = sensor if sensor is not None else (math.nan, math.nan)
        if overwrite:
            assert pose is None and dz == 0.0
            box = self._box_of(pts, pad=0)
            if box is None:
                return 0
            lut, ti0, tj0 = self._lut(box)
            K.tiles_forget(pts, self._floor_t, self._ceiling_t, lut,
                           np.array([ti0, tj0], dtype=np.int64), self._limits, params)
        n0 = int(self._count[0])
        state = self._state
        state.fill(0)
        if self._deferred.shape[0] < pts.shape[0]:
            self._deferred = np.empty(2 * pts.shape[0], dtype=np.int64)
        out = self._bounds
        lut, org = self._dir, self._dir0
        while K.tiles_assign(pts, frame, self._floor_t, self._ceiling_t, self._stamp_t,
                             self._keys, self._count, lut, org, self._limits, params, st, state,
                             out, self._deferred) < 0:
            # point state[0] needs a tile beyond lut, or a new tile and the pool is full
            ti, tj = int(out[0]) >> TILE_SHIFT, int(out[1]) >> TILE_SHIFT
            if self._count[0] >= self._keys.shape[0] and _lut_covers(lut, org, ti, tj, ti, tj):
                self._reserve(1)
            elif self._grow_dir(ti - 1, tj - 1, ti + 1, tj + 1):
                lut, org = self._dir, self._dir0
            else:  # tiles far apart: a table over the rest's box, with room for all of it
                rest = pts[int(state[0]):]
                box = self._box_of(rest if pose is None else Pose2D(*pose).transform_points(rest),
                                   pad=0)
                assert box is not None
                lut, ti0, tj0 = self._lut(box, grow=False)
                org = np.array([ti0, tj0], dtype=np.int64)
                self._reserve(lut.size)
        if state[2]:
            self._beyond(int(state[2]))
        if self._count[0] != n0:
            self._index_new(n0)
        return int(state[1])

    def _index_new(self, n0: int) -> None:
        """Index the tiles a kernel allocated since there were ``n0``, in the dict and, where
        they lie inside it, in the directory."""
        d0, d1 = int(self._dir0[0]), int(self._dir0[1])
        h, w = self._dir.shape
        for t in range(n0, self.tiles):
            ki, kj = int(self._keys[t, 0]), int(self._keys[t, 1])
            self._index[(ki, kj)] = t
            if 0 <= ki - d0 < h and 0 <= kj - d1 < w:
                self._dir[ki - d0, kj - d1] = t

    def _beyond(self, n: int) -> None:
        """Count ``n`` readings the kernel found beyond the map's cells; warn the first time."""
        self.outside += n
        if self._warned_outside:
            return
        self._warned_outside = True
        where = (f"beyond the configured bound (global_map.width = {self.config.width}, "
                 f"length = {self.config.length} m around the origin)" if self.bound is not None
                 else "beyond any cell (more than 2⁶² cells from the origin)")
        warnings.warn(f"global map: {n} readings {where} are not kept; "
                      "GlobalElevationMap.outside counts them (warned once"
                      + ("; leave width/length unset for an unbounded map)"
                         if self.bound is not None else ")"), RuntimeWarning, stacklevel=4)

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
        lm.column_reach_vertices(cfg.base_height, cfg.obstacle_threshold,
                                 cfg.ceiling_threshold, reach, self._fov, self._fov_counts)
        polys = []
        for k in range(3):
            n = int(self._fov_counts[k])
            poly = np.empty((n + 1, 2))
            poly[0] = (pose.x, pose.y)
            poly[1:] = pose.transform_points(self._fov[k, :n])
            polys.append(poly)
        return polys

    def _clear_field_of_view(self, local_map: SlidingBayWindowMap, pose: Pose2D,
                             st: np.uint16) -> int:
        polys = self.field_of_view(local_map, pose)
        box = self._box_of(np.vstack(polys))
        if box is None:
            return 0
        where, floor, _, stamp_box = self._gather(box, ceiling=False)
        n = 0
        r = self.resolution
        for poly in polys:
            n += K.fill_polygon(floor, stamp_box, poly, poly.shape[0], box[1] * r, box[0] * r,
                                self.resolution, np.int16(0), st)
        self._scatter(where, box, floor, None, stamp_box)
        return n

    # ------------------------------------------------------------------ map contract
    #: Registry key of this map class (:mod:`baywindow.grids.contract`).
    kind: ClassVar[str] = "global"
    #: Frame of :meth:`to_points`.
    frame: ClassVar[str] = "map"
    #: :meth:`layer`'s names: ``floor``, ``ceiling`` decoded (float32 metres, NaN unknown);
    #: ``floor_mm``, ``ceiling_mm``, ``stamp`` as stored; ``occupancy`` (:meth:`occupancy`).
    layer_names: ClassVar[tuple[str, ...]] = ("floor", "ceiling", "floor_mm", "ceiling_mm",
                                              "stamp", "hits", "occupancy")
    #: The arrays of :meth:`get_state`: the tiles' keys ``(T, 2)`` (tile row, tile column) in
    #: ascending order, and their layers ``(T, 32, 32)``.
    STATE_ARRAYS = ("tile_keys", "floor_tiles", "ceiling_tiles", "stamp_tiles")
    #: Arrays of the state that may be absent (a map saved before they existed, or a merged
    #: map): ``hit_tiles`` (T, 32, 32) uint32, the squares the fans' hits pinned in each cell and
    #: where rays crossed it free (:meth:`clear_scan`; uint16, from before the rays' squares
    #: were kept, loads as the hits alone); absent, all 0.
    OPTIONAL_STATE_ARRAYS = ("hit_tiles",)

    def get_state(self) -> MapState:
        """Everything needed to rebuild this map bit for bit (copies): ``config``
        ``{"global_map": ...}``; ``scalars`` ``tile`` (cells a side), ``outside``; ``arrays``
        the allocated tiles, sorted by key (:attr:`STATE_ARRAYS`), so that two maps holding
        the same cells in the same tiles have equal states whatever order they grew in."""
        n = self.tiles
        keys = self._keys[:n]
        order = np.lexsort((keys[:, 1], keys[:, 0]))
        return MapState(kind=self.kind, config={"global_map": self.config.to_dict()},
                        scalars={"tile": TILE, "outside": int(self.outside)},
                        arrays={"tile_keys": keys[order].copy(),
                                "floor_tiles": self._floor_t[:n][order],
                                "ceiling_tiles": self._ceiling_t[:n][order],
                                "stamp_tiles": self._stamp_t[:n][order],
                                "hit_tiles": self._hits_t[:n][order]})

    @classmethod
    def from_state(cls, state: MapState) -> GlobalElevationMap:
        """A map rebuilt from ``state`` (:meth:`get_state`), bit for bit. Also takes the dense
        state of a version-2 map file (``scalars`` ``x0``, ``y0``: the centre of its first
        cell; ``arrays`` ``floor_mm``, ``ceiling_mm``, ``stamp`` of its fixed grid). Raises
        ValueError naming the bad item (kind, configuration, scalar, array dtype or shape,
        a tile off the configured bound or twice); nothing is built then."""
        if not isinstance(state, MapState):
            raise TypeError(f"state is a {type(state).__name__}: expected a MapState")
        state.require_kind(cls)
        try:
            config = GlobalMapConfig.from_dict(state.section("global_map"))
        except ConfigError as exc:
            raise ValueError(f"state.config['global_map']: {exc}") from None
        dense = "floor_mm" in state.arrays
        scal = {"x0", "y0"} if dense else {"tile", "outside"}
        arrs = ({"floor_mm", "ceiling_mm", "stamp"} if dense
                else set(cls.STATE_ARRAYS) | set(cls.OPTIONAL_STATE_ARRAYS))
        extra = sorted((set(state.config) - {"global_map"})
                       | {f"scalars {k}" for k in set(state.scalars) - scal}
                       | {f"arrays {k}" for k in set(state.arrays) - arrs})
        if extra:
            raise ValueError(f"state {extra[0]!r}: not part of a global map's state")
        m = cls(config)
        if dense:
            return m._from_dense(state)
        tile = state.scalar("tile", "int")
        if tile != TILE:
            raise ValueError(f"state.scalars['tile'] = {tile!r}: this baywindow keeps tiles of "
                             f"{TILE} cells")
        outside = state.scalar("outside", "int")
        if outside < 0:
            raise ValueError(f"state.scalars['outside'] = {outside!r}: must be ≥ 0")
        n = state.arrays["tile_keys"].shape[0] if "tile_keys" in state.arrays else 0
        keys = state.array("tile_keys", np.int64, (n, 2))
        layers = [state.array(name, dt, (n, TILE, TILE)) for name, dt in
                  (("floor_tiles", np.int16), ("ceiling_tiles", np.int16),
                   ("stamp_tiles", np.uint16))]
        hit_tiles = None
        if "hit_tiles" in state.arrays:
            old = getattr(state.arrays["hit_tiles"], "dtype", None) == np.uint16
            hit_tiles = state.array("hit_tiles", np.uint16 if old else np.uint32,
                                    (n, TILE, TILE))
        seen = set()
        for k in keys.tolist():
            if tuple(k) in seen:
                raise ValueError(f"state.arrays['tile_keys'] holds tile {tuple(k)} twice")
            seen.add(tuple(k))
            if m.bound is not None:
                b = m.bound
                i0, j0 = k[0] * TILE, k[1] * TILE
                if (i0 + TILE <= b.row0 or i0 >= b.row0 + b.rows or j0 + TILE <= b.col0
                        or j0 >= b.col0 + b.cols):
                    raise ValueError(f"state.arrays['tile_keys']: tile {tuple(k)} lies off the "
                                     f"configured bound {b}")
        m._reset_tiles(n)
        m._keys[:] = keys
        m._floor_t[:], m._ceiling_t[:], m._stamp_t[:] = layers
        if hit_tiles is not None:
            m._hits_t[:] = hit_tiles
        m._count[0] = n
        m._index = {(int(a), int(b)): t for t, (a, b) in enumerate(keys.tolist())}
        m.outside = outside
        return m

    def _from_dense(self, state: MapState) -> GlobalElevationMap:
        """This (new) map filled from a version-2 file's dense grid."""
        r = self.resolution
        x0, y0 = state.scalar("x0", "float"), state.scalar("y0", "float")
        fl = state.arrays.get("floor_mm")
        shape = fl.shape if isinstance(fl, np.ndarray) and fl.ndim == 2 else (0, 0)
        arrays = {n: state.array(n, np.uint16 if n == "stamp" else np.int16, shape)
                  for n in ("floor_mm", "ceiling_mm", "stamp")}
        c0, r0 = x0 / r, y0 / r
        if abs(c0 - round(c0)) > 1e-6 or abs(r0 - round(r0)) > 1e-6:
            raise ValueError(f"state.scalars['x0'], ['y0'] = {x0!r}, {y0!r}: the old grid's cells "
                             f"are not centred on multiples of {r} m, as this map's are")
        box = CellBox(round(r0), round(c0), shape[0], shape[1], r)
        if self.bound is not None and box.intersect(self.bound) != box:
            raise ValueError(f"the old grid {box} reaches beyond the configured bound "
                             f"{self.bound}")
        for n, arr in arrays.items():
            self.write_layer(n, arr, box)
        return self

    def to_points(self) -> np.ndarray:
        """One point per known cell, in ``map``: the cell centre at its height above the floor.

        Returns
        -------
        points_map : ndarray, shape (N, 3), float64
            Floor cells first (``z`` = floor height: 0 for a cell a ray cleared as free,
            0.001 for one a wedge between two scan planes filled), then
            ceiling cells (``z = ceiling_height − value``), each in the order of
            :meth:`get_state`'s tiles, row-major inside a tile.
        """
        return np.concatenate([self.point_values("floor")[0], self.point_values("ceiling")[0]])

    def point_values(self, which: str = "floor") -> tuple[np.ndarray, np.ndarray]:
        """The known cells of one layer as points in ``map`` and the layer's value at each
        (floor height, or ``ceiling_height − height``), metres; ``which`` ``"floor"`` or
        ``"ceiling"``."""
        if which not in ("floor", "ceiling"):
            raise ValueError(f"which = {which!r}: expected 'floor' or 'ceiling'")
        st = self.get_state()
        tiles = st.arrays["floor_tiles" if which == "floor" else "ceiling_tiles"]
        t, r, c = np.nonzero(tiles != K.UNKNOWN_MM)
        keys = st.arrays["tile_keys"]
        v = tiles[t, r, c].astype(np.float64) / 1000.0
        v = v.astype(np.float32).astype(np.float64)  # as the decoded layers hold it
        z = v if which == "floor" else self.config.ceiling_height - v
        res = self.resolution
        return np.column_stack([(keys[t, 1] * TILE + c) * res, (keys[t, 0] * TILE + r) * res,
                                z]), v

    def __repr__(self) -> str:
        bound = ("unbounded" if self.bound is None
                 else f"bound {self.bound.rows} × {self.bound.cols} cells")
        return (f"GlobalElevationMap({self.resolution} m cells, {bound}, {self.tiles} tiles, "
                f"{self.nbytes} B)")


def _fan_constants(cfg: GlobalMapConfig, resolution: float) -> tuple:
    """:meth:`GlobalElevationMap.clear_scan`'s constants of ``cfg``: ``(cfg, mark_below,
    margin, memory_ticks, obstacle_mm, drop_mm)`` (the ticks a plain int, for the kernel)."""
    return (cfg, cfg.obstacle_threshold + LOW_HIT_BAND, FAN_MARGIN_CELLS * resolution,
            int(np.uint16(round(cfg.obstacle_memory / STAMP_TICK))),
            round(cfg.obstacle_threshold * 1000.0), round(cfg.drop_threshold * 1000.0))


def _lut_covers(lut: np.ndarray, org: np.ndarray, ti0: int, tj0: int, ti1: int,
                tj1: int) -> bool:
    """Whether tile table ``lut``, its first tile ``org``, covers tiles ``ti0..ti1`` ×
    ``tj0..tj1``."""
    a0, b0 = int(org[0]), int(org[1])
    h, w = lut.shape
    return a0 <= ti0 and ti1 < a0 + h and b0 <= tj0 and tj1 < b0 + w


def _t(box: CellBox) -> tuple[int, int, int, int]:
    return (box.row0, box.col0, box.rows, box.cols)


def _read_only(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


_LAYER_NAMES = ("floor_mm", "ceiling_mm", "stamp", "floor", "ceiling")
#: The ceiling box of a gather without the ceiling (never written).
_NO_CEILING = np.empty((0, 0), dtype=np.int16)
#: Most cells one scan or local map may span at once (a 400 m square at 10 cm).
_MAX_SCRATCH = 4096 * 4096
#: The kernels' cell limits of an unbounded map (any cell index a finite position can have
#: within MAX_POSITION is far inside).
_NO_LIMIT = 1 << 62
#: The tile directory's slots: at most this many, or this many per allocated tile (8 bytes
#: each, against a tile's 10 KiB), whichever is more.
_DIR_MIN_SLOTS = 1 << 14
_DIR_PER_TILE = 16
#: Most cells one read of a layer may cover (8192² cells: 400 m at 5 cm).
_MAX_READ = 8192 * 8192
