"""The maps: the sliding bay window, the omnidirectional local map and the global maps."""

from .bay_window import SlidingBayWindowMap
from .global_map import FREE, OCCUPIED, UNKNOWN, GlobalElevationMap
from .omni import OmniMap

__all__ = ["FREE", "OCCUPIED", "UNKNOWN", "GlobalElevationMap", "OmniMap", "SlidingBayWindowMap"]
