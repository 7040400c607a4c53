"""Configuration: one typed, validated dataclass per section, loaded from YAML.

The section and key names follow the parameter list of the dissertation (section 4.2), so a
user of the original ROS package recognises their file::

    converter:  {scan_frame: base_link}
    local_map:  {map_distance: 4.0, map_elevation: 1.0, map_angle: 0.75,
                 map_resolution: 0.10, width: 3.0, length: 3.0, error_compensation: true, ...}
    global_map: {map_resolution: 0.2, ceiling_threshold: 1.0, ceiling_height: 2.0, ...}
    motor:      {mode: V_WINDOW, ang_max: 90.0, ang_min: -90.0}
    sensor:     {mount_x: 0.0, mount_y: 0.0, mount_z: 0.0, mounting: vertical}

Lengths are in metres. The motor's ``ang_min`` / ``ang_max`` are in degrees, as in the
dissertation's file: the motor is the one user-facing edge where degrees are used; everything
else is radians.

Every bad value raises :class:`ConfigError` naming the section, the key and the value; a
configuration object is only ever returned whole and valid (the dataclasses are frozen and
validate in ``__post_init__``). Values that are valid but look like a unit mistake (limits in
radians in the degree section, a mount in centimetres) draw a :class:`UnitWarning`.

:meth:`Config.default` loads the commented default file that ships with the package (the same
as ``Config()``); ``baywindow config --write FILE`` writes a copy of it to edit.
"""

from __future__ import annotations

import dataclasses
import math
import os
import typing
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Literal

__all__ = [
    "MOTOR_MODES",
    "Config",
    "ConfigError",
    "ConverterConfig",
    "GlobalMapConfig",
    "LocalMapConfig",
    "MotorConfig",
    "SensorConfig",
    "UnitWarning",
]

MOTOR_MODES = ("V_WINDOW", "H_WINDOW", "OMNI", "SET")


class ConfigError(ValueError):
    """A configuration value is missing, of the wrong type or out of range.

    The message names the section, the key and the offending value.
    """


class UnitWarning(UserWarning):
    """A value that is valid but looks like a unit mistake: degrees where radians are expected
    (or the other way round), centimetres or millimetres where metres are expected.

    Warnings that could repeat on every scan (a motor angle, a scan's ranges, a pose's yaw) are
    given once per cause in a process; :func:`reset_unit_warnings` shows them again. Turn them
    into errors with ``warnings.simplefilter("error", baywindow.UnitWarning)``.
    """


_warned: set[str] = set()


def unit_warning(message: str, *, cause: str | None = None, stacklevel: int = 3) -> None:
    """Warn with a :class:`UnitWarning`; with ``cause``, only the first time for that cause."""
    if cause is not None:
        if cause in _warned:
            return
        _warned.add(cause)
    warnings.warn(message, UnitWarning, stacklevel=stacklevel)


def reset_unit_warnings() -> None:
    """Forget which once-per-cause unit warnings were given, so that they show again."""
    _warned.clear()


def _fail(section: str, key: str, value: Any, why: str) -> typing.NoReturn:
    raise ConfigError(f"{section}.{key} = {value!r}: {why}")


def _check_types(obj: Any) -> None:
    """Check every field of a section dataclass against its annotation (and coerce int → float)."""
    section = obj.SECTION
    hints = typing.get_type_hints(type(obj))
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        hint = hints[f.name]
        if hint is float:
            # bool is an int subclass: reject it explicitly, a YAML 'yes' is not a length.
            if isinstance(value, bool) or not isinstance(value, int | float):
                _fail(section, f.name, value, "expected a number")
            value = float(value)
            if not math.isfinite(value):
                _fail(section, f.name, value, "expected a finite number")
            object.__setattr__(obj, f.name, value)
        elif hint == float | None:
            if value is None:
                continue
            if isinstance(value, bool) or not isinstance(value, int | float):
                _fail(section, f.name, value, "expected a number or null")
            value = float(value)
            if not math.isfinite(value):
                _fail(section, f.name, value, "expected a finite number or null")
            object.__setattr__(obj, f.name, value)
        elif hint is bool:
            if not isinstance(value, bool):
                _fail(section, f.name, value, "expected true or false")
        elif hint is str:
            if not isinstance(value, str):
                _fail(section, f.name, value, "expected a string")
        elif typing.get_origin(hint) is Literal:
            allowed = typing.get_args(hint)
            if value not in allowed:
                _fail(section, f.name, value, f"expected one of {', '.join(map(str, allowed))}")
        else:  # pragma: no cover - a programming error in this module
            raise TypeError(f"unsupported annotation {hint!r} for {section}.{f.name}")


def _positive(obj: Any, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        if not value > 0.0:
            _fail(obj.SECTION, name, value, "must be greater than zero")


class _Section:
    """Mixin: construction from a mapping with unknown-key detection, and back to a dict."""

    SECTION: ClassVar[str] = ""

    @classmethod
    def from_dict(cls, data: Any) -> Any:
        """Build the section from a mapping of YAML keys to values (missing keys take defaults).

        Raises
        ------
        ConfigError
            If ``data`` is not a mapping, has a key the section does not know, or a bad value.
        """
        if data is None:
            data = {}
        if not isinstance(data, dict):
            raise ConfigError(f"{cls.SECTION} = {data!r}: expected a mapping of keys to values")
        known = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
        for key in data:
            if key not in known:
                raise ConfigError(
                    f"{cls.SECTION}.{key} = {data[key]!r}: unknown key "
                    f"(known keys: {', '.join(sorted(known))})"
                )
        return cls(**data)

    def to_dict(self) -> dict[str, Any]:
        """The section as a plain dict of YAML keys to values."""
        return dataclasses.asdict(self)  # type: ignore[call-overload]


@dataclass(frozen=True)
class ConverterConfig(_Section):
    """Scan → point cloud conversion (dissertation 4.2, node ``/conversor``).

    Attributes
    ----------
    scan_frame : str
        Frame of the converted point clouds. The maps take points in ``base_link`` only, so this
        is the one accepted value; it is kept so that the dissertation's file loads unchanged.
    """

    SECTION: ClassVar[str] = "converter"
    scan_frame: str = "base_link"

    def __post_init__(self) -> None:
        _check_types(self)
        if self.scan_frame != "base_link":
            _fail(self.SECTION, "scan_frame", self.scan_frame,
                  "the maps take points in base_link; no other frame is supported")


@dataclass(frozen=True)
class LocalMapConfig(_Section):
    """The sliding bay window (dissertation 4.1.1 and 4.2, node ``/local_map``).

    Attributes
    ----------
    map_distance : float
        Distance ``d`` from ``base_link`` to the front pane, metres [4.0].
    map_elevation : float
        Height ``e`` of the panes' centres above ``base_link``, metres [1.0].
    map_angle : float
        Fraction ``a`` in [0, 1]; the side panes turn by ``α = a·π/2`` from the front pane's
        plane (0: one flat window, 1: side panes parallel to the robot's sides) [0.75].
    map_resolution : float
        Cell size ``r``, metres [0.10]. Also the omnidirectional local grids' cell size.
    width : float
        Width ``W`` of each pane (and of the omni local grids, along x), metres [3.0].
    length : float
        Height ``L`` of each pane (and length of the omni local grids, along y), metres [3.0].
    error_compensation : bool
        Keep the rounding residuals of every cell, so cells turn back into exact points and the
        transform compensation does not accumulate rounding error [true].
    compensation : {"transform", "shift"}
        Motion compensation method of the bay window ["transform"]: ``transform`` moves every
        reading by the robot's exact motion; ``shift`` moves whole rows and columns by whole
        cells (faster, coarser).
    gap_repair : bool
        With the transform compensation: keep a reading that loses its cell to a closer one in
        the free column beside it, and fill the one-column gaps a move opens inside a surface
        with derived values, so that no empty column appears [true]. Off reproduces
        the dissertation's plain transform.
    max_range : float
        Points farther than this from ``base_link`` (3D distance) are dropped and counted before
        assignment, metres [30.0]. It keeps wild points (a reflection reported a kilometre away)
        out of the elevation layers.
    merge_within : float
        Readings of one cell whose elevations differ by at most this many resolutions are one
        surface: the cell keeps their running mean (position and elevation, up to eight
        readings, then an average that forgets) instead of only the closest [1.5]. A reading
        closer by more wins the cell outright, as in the dissertation; 0 turns averaging off
        (closest wins, the dissertation's rule).
    """

    SECTION: ClassVar[str] = "local_map"
    map_distance: float = 4.0
    map_elevation: float = 1.0
    map_angle: float = 0.75
    map_resolution: float = 0.10
    width: float = 3.0
    length: float = 3.0
    error_compensation: bool = True
    compensation: Literal["transform", "shift"] = "transform"
    gap_repair: bool = True
    max_range: float = 30.0
    merge_within: float = 1.5

    def __post_init__(self) -> None:
        _check_types(self)
        _positive(self, "map_distance", "map_resolution", "width", "length", "max_range")
        if not 0.0 <= self.merge_within <= 10.0:
            _fail(self.SECTION, "merge_within", self.merge_within,
                  "must lie in [0, 10] (resolutions; 0: closest wins, no averaging)")
        if not 0.0 <= self.map_angle <= 1.0:
            _fail(self.SECTION, "map_angle", self.map_angle, "must lie in [0, 1] (times π/2)")
        for key in ("width", "length"):
            if self.map_resolution > getattr(self, key):
                _fail(self.SECTION, "map_resolution", self.map_resolution,
                      f"larger than {key} = {getattr(self, key)!r}")
        for key in ("width", "length"):
            cells = round(getattr(self, key) / self.map_resolution) + 1
            if cells > 4001:
                _fail(self.SECTION, "map_resolution", self.map_resolution,
                      f"gives {cells} cells across {key} = {getattr(self, key)!r}; "
                      "at most 4001 per side")
        if self.max_range <= self.map_distance:
            _fail(self.SECTION, "max_range", self.max_range,
                  f"must be larger than map_distance = {self.map_distance!r}")

    @property
    def angle_rad(self) -> float:
        """The side panes' angle ``α = map_angle·π/2``, radians."""
        return self.map_angle * math.pi / 2.0


@dataclass(frozen=True)
class GlobalMapConfig(_Section):
    """The global floor and ceiling maps (dissertation 4.1.1 and 4.2, node ``/global_map``).

    Attributes
    ----------
    map_resolution : float
        Cell size, metres [0.2].
    ceiling_threshold : float
        Height above the floor from which a point belongs to the ceiling map, metres [1.0];
        a little above the robot's height, so the robot may pass under what is above it.
    ceiling_height : float
        Height of the ceiling map's base above the floor, metres [2.0]; the ceiling value of a
        point is ``ceiling_height − height``.
    width : float or None
        Optional bound along the ``map`` x axis, metres [None: no bound]. The map is kept in
        tiles of 32 × 32 cells, allocated where something is seen, so it needs no extent;
        given, it keeps only the cells whose centre lies within ``±width/2`` of the origin
        (the dissertation's fixed 20 m square is ``width: 20, length: 20``), and a reading
        beyond is counted (:attr:`GlobalElevationMap.outside`) and warned about once.
    length : float or None
        Optional bound along the ``map`` y axis, metres [None: no bound]; as ``width``.
    obstacle_threshold : float
        Floor height above which a cell is occupied in :meth:`GlobalElevationMap.occupancy`,
        metres [0.10].
    base_height : float
        Height of ``base_link`` above the floor, metres [0.0]; heights above the floor are
        ``z + base_height``.
    drop_threshold : float
        Depth below the floor from which a floor cell is a **drop** (a pit, a stair down, a
        dock edge) and occupied in :meth:`GlobalElevationMap.occupancy`, metres [0.10].
    obstacle_memory : float
        Seconds without a hit after which a ray through an obstacle's cell may clear it [5.0]
        (``clearing: rays``): longer than a sweep, so that a ray passing an obstacle in the
        part of its cell it leaves free does not clear it between two sweeps' hits; a person
        who walked away is cleared that long after the last hit.
    clearing : {"rays", "window"}
        How free space is found ["rays"]. ``rays``: each scan's vertical fan clears the cells
        over which it shows the whole obstacle band empty
        (:meth:`GlobalElevationMap.clear_scan`, called by the :class:`~baywindow.Mapper` per
        scan; needs the vertical mounting). ``window``: the bay window's field-of-view polygon
        at each integration (the previous releases' rule; horizontal mountings always use it).
    integrate_every : float
        Seconds of scan time between two integrations of the local map into the global map
        [0.5]; 0 integrates after every scan. :class:`~baywindow.Mapper` uses it unless given
        ``integrate_every`` itself. **On a moving robot** this decides how much floor is
        cleared: the local map only holds what lies in front of the robot now, so floor seen
        between two integrations that has left the window by the next one never reaches the
        global map. With ``clearing: window`` (free space from the window's field of view,
        at each integration), driving 5 m at 0.5 m/s through the simulated closed room, 0.5 s
        leaves 332 cells free, 0.1 s and 0 leave 470 (with about the same obstacles): there
        use 0 (or about 0.1) on a robot that drives. With the default ``clearing: rays``
        (each scan's fan clears as it comes) the same drive leaves 753 free at 0.5 s and 754
        at 0, so the choice matters little; 0 still keeps the obstacles freshest.
    """

    SECTION: ClassVar[str] = "global_map"
    map_resolution: float = 0.2
    ceiling_threshold: float = 1.0
    ceiling_height: float = 2.0
    width: float | None = None
    length: float | None = None
    obstacle_threshold: float = 0.10
    base_height: float = 0.0
    drop_threshold: float = 0.10
    obstacle_memory: float = 5.0
    clearing: Literal["rays", "window"] = "rays"
    integrate_every: float = 0.5

    def __post_init__(self) -> None:
        _check_types(self)
        _positive(self, "map_resolution", "ceiling_threshold", "ceiling_height",
                  "obstacle_threshold", "drop_threshold")
        for key in ("width", "length"):
            if getattr(self, key) is not None:
                _positive(self, key)
        if (self.width is None) != (self.length is None):
            key = "length" if self.length is None else "width"
            _fail(self.SECTION, key, None, "give both width and length (a bound), or neither")
        if not 0.0 <= self.obstacle_memory <= 3000.0:
            _fail(self.SECTION, "obstacle_memory", self.obstacle_memory,
                  "must lie in [0, 3000] seconds (the uint16 stamps wrap after 6553.6 s)")
        if self.clearing not in ("rays", "window"):
            _fail(self.SECTION, "clearing", self.clearing, "expected 'rays' or 'window'")
        if not 0.0 <= self.integrate_every <= 3600.0:
            _fail(self.SECTION, "integrate_every", self.integrate_every,
                  "must lie in [0, 3600] seconds (0: after every scan)")
        for key in ("width", "length") if self.width is not None else ():
            if self.map_resolution > getattr(self, key):
                _fail(self.SECTION, "map_resolution", self.map_resolution,
                      f"larger than {key} = {getattr(self, key)!r}")
        if not self.ceiling_threshold < self.ceiling_height:
            _fail(self.SECTION, "ceiling_threshold", self.ceiling_threshold,
                  f"must be below ceiling_height = {self.ceiling_height!r}")
        if not self.obstacle_threshold < self.ceiling_threshold:
            _fail(self.SECTION, "obstacle_threshold", self.obstacle_threshold,
                  f"must be below ceiling_threshold = {self.ceiling_threshold!r}")
        if self.ceiling_height > 30.0 or self.base_height < -30.0 or self.base_height > 30.0:
            key = "ceiling_height" if self.ceiling_height > 30.0 else "base_height"
            _fail(self.SECTION, key, getattr(self, key),
                  "heights are stored in millimetres as int16: must lie within ±30 m")


@dataclass(frozen=True)
class MotorConfig(_Section):
    """The sweep motor (dissertation 3.3 and 4.2, node ``/motor``).

    Attributes
    ----------
    mode : {"V_WINDOW", "H_WINDOW", "OMNI", "SET"}
        Sweep pattern ["V_WINDOW"]. The motion is always back and forth (the cables must not
        wind up). The sweep range of each mode, with the default ``local_map`` (it follows
        the local map's geometry, not ``ang_min``/``ang_max``):

        * ``V_WINDOW`` (sensor vertical): between the azimuths of the bay window's outer
          edges, **±66.1°** with the defaults;
        * ``H_WINDOW`` (sensor horizontal): tilting between the angles under which the front
          pane's top and bottom edges are seen, −32.5° to +7.8° with ``mount_z`` 0 (−28.3° to
          +13.4° with ``mount_z`` 0.4 m);
        * ``OMNI``: 0° to 360°;
        * ``SET``: ``ang_min`` to ``ang_max``.

        ``baywindow config`` does not show these; :func:`baywindow.motion.sweep.sweep_limits`
        computes them (radians) for any configuration.
    ang_max, ang_min : float
        Sweep limits, **degrees** [90, −90], used **in mode SET only** (ignored in the other
        modes). The span is at most 360°. A limit within ±2 (other than 0) draws a
        :class:`UnitWarning`: it is probably radians.
    turn_time : float
        Seconds per output turn at the profile velocity [6.67, the dissertation's].
    acceleration : float
        Profile acceleration and deceleration of the output shaft, **degrees/s²** [180].
    """

    SECTION: ClassVar[str] = "motor"
    mode: Literal["V_WINDOW", "H_WINDOW", "OMNI", "SET"] = "V_WINDOW"
    ang_max: float = 90.0
    ang_min: float = -90.0
    turn_time: float = 6.67
    acceleration: float = 180.0

    def __post_init__(self) -> None:
        _check_types(self)
        _positive(self, "turn_time", "acceleration")
        if not self.ang_min < self.ang_max:
            _fail(self.SECTION, "ang_min", self.ang_min,
                  f"must be below ang_max = {self.ang_max!r}")
        if self.ang_max - self.ang_min > 360.0:
            _fail(self.SECTION, "ang_max", self.ang_max,
                  f"span from ang_min = {self.ang_min!r} exceeds 360° (cables would wind up)")
        for key in ("ang_min", "ang_max"):
            if abs(getattr(self, key)) > 360.0:
                _fail(self.SECTION, key, getattr(self, key), "must lie within ±360°")
        used = "" if self.mode == "SET" else f" (used in mode SET only; mode is {self.mode})"
        for key in ("ang_max", "ang_min"):
            v = getattr(self, key)
            if 0.0 < abs(v) < 2.0:
                unit_warning(f"motor.{key} = {v!r}: degrees are expected; it looks like radians "
                             f"({v!r} rad = {math.degrees(v):.1f}°){used}", stacklevel=4)


@dataclass(frozen=True)
class SensorConfig(_Section):
    """Where the rotating LIDAR sits on the robot.

    ``base_link → laser`` is ``translation(mount_x, mount_y, mount_z) · Rz(motor) · Rx(−90°)``
    in vertical mounting and ``translation · Ry(motor)`` in horizontal mounting.

    .. warning::
       **The defaults put the sensor at the origin of ``base_link``** (``mount_z`` 0: on the
       floor when ``base_link`` is on the floor), as the dissertation's parameter list has
       it. **Measure your robot and set the mount**, or every height in the maps is off by
       the sensor's height: floors become obstacles or obstacles vanish. The simulator, the
       demo and ``baywindow run --emulate`` use ``mount_z`` 0.4 m;
       ``examples/config/office_robot.yaml`` is a realistic robot's file.

    Attributes
    ----------
    mount_x, mount_y, mount_z : float
        Position of the laser's optical centre on the motor axis in ``base_link``, metres [0,
        see the warning above]. A value beyond 5 m draws a :class:`UnitWarning` (centimetres
        or millimetres?).
    mounting : {"vertical", "horizontal"}
        ``vertical``: the URG tipped on its side, scanning a vertical plane that the motor turns
        about z (modes V_WINDOW, OMNI, SET). ``horizontal``: scanning a horizontal plane that the
        motor tilts about y (mode H_WINDOW) ["vertical"].
    """

    SECTION: ClassVar[str] = "sensor"
    mount_x: float = 0.0
    mount_y: float = 0.0
    mount_z: float = 0.0
    mounting: Literal["vertical", "horizontal"] = "vertical"

    def __post_init__(self) -> None:
        _check_types(self)
        for key in ("mount_x", "mount_y", "mount_z"):
            v = getattr(self, key)
            if abs(v) > 5.0:
                unit_warning(f"sensor.{key} = {v!r}: metres are expected; a mount {v!r} m from "
                             f"base_link looks like centimetres ({v / 100:g} m) or millimetres "
                             f"({v / 1000:g} m)", stacklevel=4)


_SECTIONS: dict[str, type[_Section]] = {
    "local_map": LocalMapConfig,
    "global_map": GlobalMapConfig,
    "motor": MotorConfig,
    "sensor": SensorConfig,
    "converter": ConverterConfig,
}


@dataclass(frozen=True)
class Config:
    """The whole configuration: one validated dataclass per section.

    Examples
    --------
    >>> cfg = Config()
    >>> cfg.local_map.map_resolution
    0.1
    >>> Config.from_dict({"local_map": {"map_resolution": 0.05}}).local_map.map_resolution
    0.05
    >>> Config.default() == Config()
    True
    """

    local_map: LocalMapConfig = field(default_factory=LocalMapConfig)
    global_map: GlobalMapConfig = field(default_factory=GlobalMapConfig)
    motor: MotorConfig = field(default_factory=MotorConfig)
    sensor: SensorConfig = field(default_factory=SensorConfig)
    converter: ConverterConfig = field(default_factory=ConverterConfig)

    def __post_init__(self) -> None:
        for name, cls in _SECTIONS.items():
            if not isinstance(getattr(self, name), cls):
                raise ConfigError(f"{name} = {getattr(self, name)!r}: expected a {cls.__name__}")
        mode, mounting = self.motor.mode, self.sensor.mounting
        if mode == "H_WINDOW" and mounting != "horizontal":
            raise ConfigError(f"sensor.mounting = {mounting!r}: motor.mode H_WINDOW tilts a "
                              "horizontally mounted sensor; set mounting: horizontal")
        if mode in ("V_WINDOW", "OMNI") and mounting != "vertical":
            raise ConfigError(f"sensor.mounting = {mounting!r}: motor.mode {mode} turns a "
                              "vertically mounted sensor; set mounting: vertical")

    @classmethod
    def from_dict(cls, data: Any) -> Config:
        """Build a configuration from a nested mapping (sections → keys → values).

        Missing sections and keys take their defaults.

        Raises
        ------
        ConfigError
            On an unknown section or key, a wrong type or an out-of-range value.
        """
        if data is None:
            data = {}
        if not isinstance(data, dict):
            raise ConfigError(f"configuration = {data!r}: expected a mapping of sections")
        for key in data:
            if key not in _SECTIONS:
                raise ConfigError(f"{key} = {data[key]!r}: unknown section "
                                  f"(known sections: {', '.join(sorted(_SECTIONS))})")
        return cls(**{name: sec.from_dict(data.get(name)) for name, sec in _SECTIONS.items()})

    @classmethod
    def default(cls) -> Config:
        """The default configuration, loaded from the commented file that ships with the
        package (``baywindow/data/default.yaml``): the dissertation's parameters, equal to
        ``Config()``. It works from any directory.

        Note the sensor mount: the defaults put the sensor at ``base_link``'s origin
        (:class:`SensorConfig`); set yours.
        """
        return cls.from_yaml(default_yaml_path())

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """The configuration as a nested dict, the layout of the YAML file."""
        return {name: getattr(self, name).to_dict() for name in _SECTIONS}

    @classmethod
    def from_yaml(cls, path: str | os.PathLike[str]) -> Config:
        """Load and validate a YAML configuration file.

        Raises
        ------
        ConfigError
            If the file cannot be read or parsed, or any value is bad (the message names the
            file and the key).
        """
        import yaml

        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as exc:
            raise ConfigError(f"{path}: cannot read the configuration: {exc.strerror}") from exc
        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise ConfigError(f"{path}: not valid YAML: {exc}") from exc
        try:
            return cls.from_dict(data)
        except ConfigError as exc:
            raise ConfigError(f"{path}: {exc}") from None

    def to_yaml(self, path: str | os.PathLike[str]) -> None:
        """Write the configuration as YAML (sections and keys in the dissertation's names)."""
        import yaml

        Path(path).write_text(yaml.safe_dump(self.to_dict(), sort_keys=False), encoding="utf-8")


def default_yaml_path() -> Path:
    """The commented default configuration file installed with the package."""
    return Path(__file__).resolve().parent / "data" / "default.yaml"


def default_yaml_text() -> str:
    """The text of the commented default configuration file (what ``baywindow config --write``
    writes)."""
    return default_yaml_path().read_text(encoding="utf-8")
