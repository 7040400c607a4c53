"""baywindow: sliding bay window 3D mapping for rotating 2D LIDARs.

The public names robot code imports::

    from baywindow import (Config, ConfigError, LocalMapConfig, GlobalMapConfig, MotorConfig,
                           SensorConfig, Pose2D, LaserScan, scan_to_points,
                           SlidingBayWindowMap, OmniMap, GlobalElevationMap)

Metres and radians throughout; degrees only in the motor section of the configuration.
"""

from .config import (
    Config,
    ConfigError,
    ConverterConfig,
    GlobalMapConfig,
    LocalMapConfig,
    MotorConfig,
    SensorConfig,
)
from .geometry import Pane, Pose2D
from .grids import GlobalElevationMap, OmniMap, SlidingBayWindowMap
from .grids._common import InsertStats
from .mapper import Mapper
from .scan import LaserScan, scan_to_points

__version__ = "0.1.0"

__all__ = [
    "Config",
    "ConfigError",
    "ConverterConfig",
    "GlobalElevationMap",
    "GlobalMapConfig",
    "InsertStats",
    "LaserScan",
    "LocalMapConfig",
    "Mapper",
    "MotorConfig",
    "OmniMap",
    "Pane",
    "Pose2D",
    "SensorConfig",
    "SlidingBayWindowMap",
    "__version__",
    "scan_to_points",
]
