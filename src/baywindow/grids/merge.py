"""Merging global maps, tile by tile: the rule that puts a fleet's recordings into one map.

Every recording is mapped into its own :class:`~baywindow.GlobalElevationMap` (on a Dask
worker, :mod:`baywindow.batch`); the maps are then merged cell by cell through their map
contract state (:meth:`~baywindow.GlobalElevationMap.get_state`), never through private
attributes. A cell of the global map keeps four values: the floor (int16 mm), the ceiling
value (``ceiling_height − height``, int16 mm), one stamp (uint16 ticks of 0.1 s of absolute
time, modulo 65536: they wrap every 6553.6 s) and the hits (uint32: where in the cell the fans
hit something, which a ray must pass through to clear it, and where rays crossed it free).

**One time base.** A map's stamps are taken to the absolute tick (``round(t / 0.1)``, no
wrap) with the time of the recording's last scan, ``end``: a stamp stands for the latest
time at or before ``end`` that has its tick. That is exact for a recording shorter than
6553.6 s (1 h 49 min), every stamp of which lies between its first and its last scan. A cell
that knows neither floor nor ceiling and whose stamp is 0 was never stamped (a fresh tile's
cell): it has no time.

**The rule**, per cell, over the maps that hold it (a map without the cell's tile holds an
empty cell):

* floor, stamp and hits come together from one map, the one whose cell is greatest in the order
  (floor known, absolute stamp, ``|floor|``, floor): the **newest known floor wins**, a cell
  that knows only the ceiling never takes the floor of another map away; on the same tick
  the value farthest from the floor wins (as the map itself assigns readings), on the
  same distance the larger, and on the same floor the larger hits — their low half (where
  the fans hit) first, then the high half (where rays crossed the cell free): a tie never
  trades the evidence of a hit for that of a ray;
* the ceiling is the largest of the ceilings (the map's own rule: the lowest ceiling seen
  stays);
* ``outside`` (readings beyond a configured bound) is the sum over the recordings, each
  counted once (a map merged with itself counts its own once).

Both parts pick the greatest element of a total order, so the merge is associative,
commutative and idempotent: the merged map is bit for bit the same for any number of
workers, completion order and grouping. It equals mapping the recordings one after another
into one map cell for cell wherever only one recording touched a cell (a tile that only one
of them holds, or cells the others left empty). Where several recordings touched a cell
(they overlap in space), the newest floor wins, which is what mapping them one after another
gives where the later one cleared the cell or saw an obstacle at least as far from the floor
— but the sequence would keep an older, taller obstacle that the later one saw lower, and it
would give a later floor reading to a cell the earlier one knew (the later recording alone
drops a floor reading on an unknown cell), and where the later one's beam hit something in a
cell the earlier one's wedges filled, the sequence returns that fill's 3 × 3 block to unknown
(:func:`~baywindow.grids._kernels.fan_clear`) — cells the later recording may not have
touched otherwise, whose fill the merge keeps. Where recordings overlap in time as well, there
is no "one after another": the cell's newest observation wins, whichever robot made it.

Examples
--------
>>> from baywindow import Config, GlobalElevationMap
>>> from baywindow.grids import CellBox
>>> from baywindow.grids.merge import merge_maps
>>> cfg = Config().global_map
>>> a, b = GlobalElevationMap(cfg), GlobalElevationMap(cfg)
>>> _ = a.assign_points(np.array([[1.0, 1.0, 0.40]]), stamp=10.0)
>>> _ = b.assign_points(np.array([[1.0, 1.0, 0.25]]), stamp=20.0)
>>> m = merge_maps([(a, 10.0), (b, 20.0)])
>>> float(m.layer("floor", CellBox.around(1.0, 1.0, 1.0, 1.0, cfg.map_resolution))[0, 0])
0.25
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Self

import numpy as np

from ..config import GlobalMapConfig
from ._common import STAMP_TICK, STAMP_WRAP, finite_time
from .contract import MapState, _json_bytes
from .global_map import UNKNOWN_MM, GlobalElevationMap
from .tiles import TILE

__all__ = ["NEVER", "MergeError", "StampedMap", "absolute_ticks", "merge_maps"]

#: The absolute tick of a cell that was never stamped (before every other).
NEVER = np.int64(-(1 << 62))
_UNK = int(UNKNOWN_MM)


class MergeError(ValueError):
    """Maps that cannot be merged (different configurations, a bad end time)."""


def absolute_ticks(ticks: np.ndarray, end: float) -> np.ndarray:
    """Stamp ticks (uint16, modulo 65536) as absolute ticks of :data:`STAMP_TICK` seconds: for
    each, the latest tick at or before ``end`` (seconds) that has its value modulo 65536.

    Parameters
    ----------
    ticks : ndarray of uint16
        A map's stamp layer.
    end : float
        The time of the map's last stamp or later, seconds (the recording's last scan).

    Returns
    -------
    ndarray of int64, same shape
    """
    end_tick = int(round(finite_time(end) / STAMP_TICK))
    t = np.asarray(ticks).astype(np.int64)
    return end_tick - np.mod(end_tick - t, STAMP_WRAP)


def _hits_order(hits: np.ndarray) -> np.ndarray:
    """The hits (uint32) as the merge orders them: the halves swapped, so that the low half
    (where the fans hit, :func:`~baywindow.grids._kernels.hit_bit`) decides before the high
    half (the squares rays crossed while the cell was free, ``FREE_SHIFT``). A bijection of
    uint32: the order stays total."""
    h = hits.astype(np.uint32, copy=False)
    return (h << np.uint32(16)) | (h >> np.uint32(16))


def _codes(keys: np.ndarray) -> np.ndarray:
    """Tile keys (row, col) as one int64 each, ordered as the keys are lexicographically."""
    return (keys[:, 0].astype(np.int64) << 32) + keys[:, 1].astype(np.int64)


class StampedMap:
    """A global map's tiles with every cell's stamp on one absolute time base: what the merge
    works on (:meth:`merge`), so that maps recorded hours or weeks apart compare by time.

    Build one with :meth:`of`; :meth:`to_map` gives the merged global map. Equal when the
    configurations, tiles, layers, absolute stamps and per-source ``outside`` counts are.

    Attributes
    ----------
    config : GlobalMapConfig
    keys : ndarray, shape (T, 2), int64
        Tile keys (tile row, tile column), ascending (as :meth:`GlobalElevationMap.get_state`).
    floor, ceiling : ndarray, shape (T, 32, 32), int16
        The layers as stored (mm; ``UNKNOWN_MM`` where unknown).
    ticks : ndarray, shape (T, 32, 32), int64
        Absolute stamp ticks (``round(t / 0.1)``), :data:`NEVER` for a cell never stamped.
    outside : dict of str to int
        Per source (recording), the readings beyond the configured bound.
    hits : ndarray, shape (T, 32, 32), uint32
        The hit layer as stored (``hit_tiles`` of the state; 0 where the state has none).
    """

    def __init__(self, config: GlobalMapConfig, keys: np.ndarray, floor: np.ndarray,
                 ceiling: np.ndarray, ticks: np.ndarray, outside: dict[str, int],
                 hits: np.ndarray | None = None) -> None:
        n = keys.shape[0]
        if hits is None:
            hits = np.zeros(floor.shape, dtype=np.uint32)
        if (keys.shape != (n, 2) or floor.shape != (n, TILE, TILE)
                or ceiling.shape != floor.shape or ticks.shape != floor.shape
                or hits.shape != floor.shape):
            raise ValueError(f"StampedMap: keys {keys.shape}, floor {floor.shape}, ceiling "
                             f"{ceiling.shape}, ticks {ticks.shape}, hits {hits.shape} do not "
                             "fit together")
        self.config = config
        self.keys = keys.astype(np.int64, copy=False)
        self.floor = floor.astype(np.int16, copy=False)
        self.ceiling = ceiling.astype(np.int16, copy=False)
        self.ticks = ticks.astype(np.int64, copy=False)
        self.hits = hits.astype(np.uint32, copy=False)
        self.outside = dict(sorted(outside.items()))

    @classmethod
    def of(cls, global_map: GlobalElevationMap | MapState, end: float,
           source: str = "") -> StampedMap:
        """A global map (or its :meth:`~GlobalElevationMap.get_state`) whose last stamp is no
        later than ``end`` seconds (its recording's last scan), from ``source`` (the
        recording's name: its ``outside`` count is kept under it).

        Raises
        ------
        MergeError
            If ``end`` is not a time the maps take (finite, within ``[0, 1e12]`` s).
        ValueError
            If the state is not a global map's (as :meth:`GlobalElevationMap.from_state`).
        """
        if isinstance(global_map, MapState):
            # checks the state, and takes a dense (version-2) one to tiles
            global_map = GlobalElevationMap.from_state(global_map)
        if not isinstance(global_map, GlobalElevationMap):
            raise TypeError(f"global_map is a {type(global_map).__name__}: expected a "
                            "GlobalElevationMap or its MapState")
        state = global_map.get_state()
        config = GlobalMapConfig.from_dict(state.section("global_map"))
        try:
            abs_t = absolute_ticks(state.arrays["stamp_tiles"], end)
        except ValueError as exc:
            raise MergeError(f"end = {end!r}: {exc}") from None
        floor = state.arrays["floor_tiles"]
        ceiling = state.arrays["ceiling_tiles"]
        never = (floor == _UNK) & (ceiling == _UNK) & (state.arrays["stamp_tiles"] == 0)
        abs_t[never] = NEVER
        outside = int(state.scalars["outside"])  # type: ignore[call-overload]
        return cls(config, state.arrays["tile_keys"], floor, ceiling, abs_t,
                   {source: outside} if outside else {}, state.arrays.get("hit_tiles"))

    # ------------------------------------------------------------------ the merge
    def _aligned(self, codes: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The layers over the tiles ``codes`` (a superset of this map's, sorted): absent
        tiles hold empty cells."""
        n = codes.shape[0]
        floor = np.full((n, TILE, TILE), _UNK, dtype=np.int16)
        ceiling = np.full((n, TILE, TILE), _UNK, dtype=np.int16)
        ticks = np.full((n, TILE, TILE), NEVER, dtype=np.int64)
        hits = np.zeros((n, TILE, TILE), dtype=np.uint32)
        at = np.searchsorted(codes, _codes(self.keys))
        floor[at], ceiling[at], ticks[at], hits[at] = (self.floor, self.ceiling, self.ticks,
                                                       self.hits)
        return floor, ceiling, ticks, hits

    def merge(self, other: StampedMap) -> StampedMap:
        """The two maps merged by the module's rule (a new map; neither changes).

        Raises
        ------
        MergeError
            If their configurations differ (naming the first key that does).
        """
        if not isinstance(other, StampedMap):
            raise TypeError(f"other is a {type(other).__name__}: expected a StampedMap")
        a_cfg, b_cfg = self.config.to_dict(), other.config.to_dict()
        if _json_bytes(a_cfg) != _json_bytes(b_cfg):
            key = next(k for k in sorted(set(a_cfg) | set(b_cfg))
                       if _json_bytes(a_cfg.get(k)) != _json_bytes(b_cfg.get(k)))
            raise MergeError(f"the maps' configurations differ: global_map.{key} = "
                             f"{a_cfg.get(key)!r} against {b_cfg.get(key)!r}; map every "
                             "recording with one configuration")
        if self.keys.shape[0] == other.keys.shape[0] and np.array_equal(self.keys, other.keys):
            keys = self.keys
            fa, ca, ta, ha, fb, cb, tb, hb = (self.floor, self.ceiling, self.ticks, self.hits,
                                              other.floor, other.ceiling, other.ticks,
                                              other.hits)
        else:
            keys = np.unique(np.concatenate([self.keys, other.keys]), axis=0).reshape(-1, 2)
            codes = _codes(keys)
            fa, ca, ta, ha = self._aligned(codes)
            fb, cb, tb, hb = other._aligned(codes)
        ka, kb = fa != _UNK, fb != _UNK
        aa, ab = np.abs(fa.astype(np.int32)), np.abs(fb.astype(np.int32))
        qa, qb = _hits_order(ha), _hits_order(hb)
        a_wins = (ka > kb) | ((ka == kb) & (
            (ta > tb) | ((ta == tb) & ((aa > ab) | ((aa == ab) & (
                (fa > fb) | ((fa == fb) & (qa >= qb))))))))
        outside = dict(self.outside)
        for src, n in other.outside.items():
            outside[src] = max(n, outside.get(src, 0))
        return StampedMap(self.config, keys.copy(), np.where(a_wins, fa, fb),
                          np.maximum(ca, cb), np.where(a_wins, ta, tb), outside,
                          np.where(a_wins, ha, hb))

    def to_map(self) -> GlobalElevationMap:
        """The global map: the stamps back to uint16 ticks (modulo 65536; never stamped: 0),
        ``outside`` the sum over the sources."""
        ticks = np.where(self.ticks == NEVER, 0, np.mod(self.ticks, STAMP_WRAP)).astype(np.uint16)
        state = MapState(kind=GlobalElevationMap.kind,
                         config={"global_map": self.config.to_dict()},
                         scalars={"tile": TILE, "outside": int(sum(self.outside.values()))},
                         arrays={"tile_keys": self.keys.copy(), "floor_tiles": self.floor.copy(),
                                 "ceiling_tiles": self.ceiling.copy(), "stamp_tiles": ticks,
                                 "hit_tiles": self.hits.copy()})
        return GlobalElevationMap.from_state(state)

    @property
    def tiles(self) -> int:
        """Tiles held."""
        return int(self.keys.shape[0])

    @property
    def nbytes(self) -> int:
        """Bytes of the arrays (what a worker would ship of it)."""
        return int(self.keys.nbytes + self.floor.nbytes + self.ceiling.nbytes + self.ticks.nbytes
                   + self.hits.nbytes)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, StampedMap):
            return NotImplemented
        return (_json_bytes(self.config.to_dict()) == _json_bytes(other.config.to_dict())
                and self.outside == other.outside
                and all(np.array_equal(getattr(self, n), getattr(other, n))
                        for n in ("keys", "floor", "ceiling", "ticks", "hits")))

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return f"StampedMap({self.tiles} tiles, sources {sorted(self.outside) or 'none'})"

    def copy(self) -> Self:
        """A deep copy."""
        return type(self)(self.config, self.keys.copy(), self.floor.copy(),
                          self.ceiling.copy(), self.ticks.copy(), dict(self.outside),
                          self.hits.copy())


def merge_maps(maps: Iterable[tuple[GlobalElevationMap | MapState, float]]
               ) -> GlobalElevationMap:
    """Merge global maps, each given with the time of its last stamp (its recording's last
    scan, seconds), by the module's rule; the same map for any order of ``maps``.

    Raises
    ------
    MergeError
        If no map is given, or their configurations differ.
    """
    merged: StampedMap | None = None
    for k, (m, end) in enumerate(maps):
        s = StampedMap.of(m, end, source=str(k))
        merged = s if merged is None else merged.merge(s)
    if merged is None:
        raise MergeError("no maps to merge")
    return merged.to_map()

