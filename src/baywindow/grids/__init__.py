"""The maps: the sliding bay window, the omnidirectional local map and the global maps, and the
map contract they implement (:mod:`baywindow.grids.contract`)."""

from ._common import InsertStats
from .bay_window import MoveStats, SlidingBayWindowMap
from .contract import (
    MapContract,
    MapState,
    UnknownMapKindError,
    map_class,
    map_kinds,
    register_map,
)
from .global_map import FREE, OCCUPIED, UNKNOWN, UNKNOWN_MM, GlobalElevationMap
from .omni import OmniMap
from .tiles import TILE, CellBox

__all__ = ["FREE", "OCCUPIED", "TILE", "UNKNOWN", "UNKNOWN_MM", "CellBox", "GlobalElevationMap",
           "InsertStats", "MapContract",
           "MapState", "MoveStats", "OmniMap", "SlidingBayWindowMap", "UnknownMapKindError",
           "map_class", "map_kinds", "register_map"]
