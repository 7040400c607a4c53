"""baywindow: sliding bay window 3D mapping for rotating 2D LIDARs.

The public names robot code imports::

    from baywindow import (Config, ConfigError, LocalMapConfig, GlobalMapConfig, MotorConfig,
                           SensorConfig, Pose2D, LaserScan, scan_to_points,
                           SlidingBayWindowMap, OmniMap, GlobalElevationMap, Mapper,
                           InsertStats, MoveStats, MapState, register_map, map_class)

Start from ``Config.default()`` (the commented defaults that ship with the package) or your
own file (``baywindow config --write my_robot.yaml`` writes a copy to edit).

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
    UnitWarning,
)
from .geometry import Pane, Pose2D
from .grids import (
    CellBox,
    GlobalElevationMap,
    InsertStats,
    MapState,
    MoveStats,
    OmniMap,
    SlidingBayWindowMap,
    map_class,
    register_map,
)
from .mapper import Mapper
from .scan import LaserScan, scan_to_points


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("baywindow")  # [project] version of pyproject.toml, as installed
    except PackageNotFoundError:  # pragma: no cover - run from a source tree, not installed
        return "0+unknown"


__version__ = _version()

__all__ = [
    "CellBox",
    "Config",
    "ConfigError",
    "ConverterConfig",
    "GlobalElevationMap",
    "GlobalMapConfig",
    "InsertStats",
    "LaserScan",
    "LocalMapConfig",
    "MapState",
    "Mapper",
    "MotorConfig",
    "MoveStats",
    "OmniMap",
    "Pane",
    "Pose2D",
    "SensorConfig",
    "SlidingBayWindowMap",
    "UnitWarning",
    "__version__",
    "map_class",
    "register_map",
    "scan_to_points",
]
