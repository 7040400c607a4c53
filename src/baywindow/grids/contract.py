"""The map contract: what every map class declares, and the registry that finds a class by kind.

A map class declares its **kind** (the registry key that map files store), the **frame** of its
points, the named **layers** a user may read, and its **state**: everything needed to rebuild
it bit for bit, as plain configuration dictionaries, JSON-able scalars and named arrays
(:class:`MapState`). It rebuilds itself from that state (:meth:`MapContract.from_state`), and
it gives its content as points (:meth:`MapContract.to_points`). Map files, point-cloud export,
plots and the experiments use only this contract, so adding a map type means one new module
(plus its kernels and their reference twins) whose class is decorated with
:func:`register_map`; see ``docs/map-contract.md``.

The idea is OctoMap's ``AbstractOcTree`` with its class registry (a file names its tree type,
the registry builds it) and grid_map's named layers.

Examples
--------
>>> from baywindow import Config, SlidingBayWindowMap
>>> from baywindow.grids import map_class, map_kinds
>>> "bay_window" in map_kinds()
True
>>> bay = SlidingBayWindowMap(Config().local_map)
>>> state = bay.get_state()
>>> state.kind
'bay_window'
>>> back = map_class(state.kind).from_state(state)
>>> back.get_state() == state
True
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol, Self, TypeVar, cast, runtime_checkable

import numpy as np
import numpy.typing as npt

__all__ = ["MapContract", "MapState", "UnknownMapKindError", "map_class", "map_kinds",
           "register_map"]


def _json_bytes(value: object) -> str:
    """``value`` as canonical JSON (floats by ``repr``, so ``-0.0`` and ``0.0`` differ)."""
    return json.dumps(value, sort_keys=True, allow_nan=True)


class _Kinded(Protocol):
    """A class with a registry key (what :meth:`MapState.require_kind` reads)."""

    kind: ClassVar[str]


@dataclass(frozen=True)
class MapState:
    """Everything a map needs to be rebuilt bit for bit.

    A map's :meth:`~MapContract.get_state` returns one holding copies (changing it does not
    change the map); :meth:`~MapContract.from_state` of the class registered under
    :attr:`kind` builds an equal map from it. Map files store exactly this: the three first
    fields as JSON metadata, the arrays under their names.

    Attributes
    ----------
    kind : str
        The registry key of the map class (:func:`map_class`), e.g. ``"bay_window"``.
    config : dict of str to dict
        The configuration sections as plain dictionaries (``Config.to_dict()`` form), e.g.
        ``{"local_map": {...}}`` or ``{"global_map": {...}}``.
    scalars : dict of str to object
        JSON-able state: floats, ints, strings, booleans, None, and lists of those.
    arrays : dict of str to ndarray
        Named arrays: the layers as stored, and any other array state.

    Notes
    -----
    Two states compare equal when their kinds, configurations and scalars are the same (floats
    bit for bit, ``1`` and ``1.0`` differ) and their arrays have the same names, dtypes,
    shapes and bytes.

    Raises
    ------
    TypeError
        On construction, if a field has the wrong type, naming it (a scalar that JSON cannot
        hold, an array that is not an ndarray).
    """

    kind: str
    config: dict[str, dict]
    scalars: dict[str, object]
    arrays: dict[str, np.ndarray]

    def __post_init__(self) -> None:
        if not isinstance(self.kind, str) or not self.kind:
            raise TypeError(f"MapState.kind = {self.kind!r}: expected a non-empty string")
        if not isinstance(self.config, dict):
            raise TypeError(f"MapState.config is a {type(self.config).__name__}: expected a "
                            "dict of configuration sections")
        for name, section in self.config.items():
            if not isinstance(name, str) or not isinstance(section, dict):
                raise TypeError(f"MapState.config[{name!r}] is a {type(section).__name__}: "
                                "expected a dict (a configuration section)")
        if not isinstance(self.scalars, dict):
            raise TypeError(f"MapState.scalars is a {type(self.scalars).__name__}: "
                            "expected a dict")
        for name, value in self.scalars.items():
            try:
                _json_bytes(value)
            except (TypeError, ValueError):
                raise TypeError(f"MapState.scalars[{name!r}] = {value!r}: not JSON-able "
                                "(expected floats, ints, None or lists of them)") from None
        if not isinstance(self.arrays, dict):
            raise TypeError(f"MapState.arrays is a {type(self.arrays).__name__}: "
                            "expected a dict")
        for name, arr in self.arrays.items():
            if not isinstance(arr, np.ndarray):
                raise TypeError(f"MapState.arrays[{name!r}] is a {type(arr).__name__}: "
                                "expected an ndarray")

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, MapState):
            return NotImplemented
        if (self.kind != other.kind or _json_bytes(self.config) != _json_bytes(other.config)
                or _json_bytes(self.scalars) != _json_bytes(other.scalars)
                or self.arrays.keys() != other.arrays.keys()):
            return False
        for name, a in self.arrays.items():
            b = other.arrays[name]
            if a.dtype != b.dtype or a.shape != b.shape or a.tobytes() != b.tobytes():
                return False
        return True

    # ------------------------------------------------------------------ checking helpers
    def require_kind(self, cls: type[_Kinded]) -> None:
        """ValueError unless :attr:`kind` is ``cls.kind``."""
        if self.kind != cls.kind:
            raise ValueError(f"state.kind = {self.kind!r}: {cls.__name__}.from_state takes "
                             f"kind {cls.kind!r}")

    def section(self, name: str) -> dict:
        """The configuration section ``name``; ValueError naming it if it is missing."""
        if name not in self.config:
            raise ValueError(f"state.config[{name!r}] is missing (it holds "
                             f"{sorted(self.config) or 'nothing'})")
        return self.config[name]

    def array(self, name: str, dtype: npt.DTypeLike, shape: tuple[int, ...]) -> np.ndarray:
        """Array ``name``, checked to be of ``dtype`` and ``shape``; ValueError naming it
        otherwise (missing, or its dtype and shape against the expected ones)."""
        if name not in self.arrays:
            raise ValueError(f"state.arrays[{name!r}] is missing (it holds "
                             f"{sorted(self.arrays) or 'nothing'})")
        arr = self.arrays[name]
        want = np.dtype(dtype)
        if arr.dtype != want or arr.shape != tuple(shape):
            raise ValueError(f"state.arrays[{name!r}] is {arr.dtype}{list(arr.shape)}: "
                             f"expected {want}{list(shape)}")
        return arr

    def scalar(self, name: str, kind: str, *, length: int | None = None,
               optional: bool = False) -> Any:
        """Scalar ``name`` checked and converted: ``kind`` ``"float"`` (finite), ``"int"``,
        ``"floats"`` or ``"ints"`` (lists of ``length``); None allowed if ``optional``.
        ValueError naming the scalar otherwise."""
        if name not in self.scalars:
            raise ValueError(f"state.scalars[{name!r}] is missing (it holds "
                             f"{sorted(self.scalars) or 'nothing'})")
        v = self.scalars[name]
        if v is None and optional:
            return None

        def bad(want: str) -> ValueError:
            return ValueError(f"state.scalars[{name!r}] = {v!r}: expected {want}"
                              + (" or None" if optional else ""))

        def one_float(x: object) -> float:
            if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
                raise bad("a finite number" if kind == "float"
                          else f"a list of {length} finite numbers")
            return float(x)

        def one_int(x: object) -> int:
            if isinstance(x, bool) or not isinstance(x, int):
                raise bad("an integer" if kind == "int" else f"a list of {length} integers")
            return int(x)

        if kind == "float":
            return one_float(v)
        if kind == "int":
            return one_int(v)
        if not isinstance(v, list | tuple) or (length is not None and len(v) != length):
            raise bad(f"a list of {length} " + ("numbers" if kind == "floats" else "integers"))
        conv = one_float if kind == "floats" else one_int
        return [conv(x) for x in v]


@runtime_checkable
class MapContract(Protocol):
    """What every map class provides (a structural type: no base class to inherit).

    Attributes
    ----------
    kind : str
        The registry key, stored in map files: ``"bay_window"``, ``"omni"``, ``"global"``.
    frame : str
        The frame of :meth:`to_points`: ``"base_link"`` or ``"map"``.
    layer_names : tuple of str
        The named layers :meth:`layer` gives (each class documents their dtype and meaning).

    Notes
    -----
    Optional: ``point_values(which) -> (points, values)``, one value per point, for the value
    field of point-cloud files (:func:`baywindow.io.map_points`; without it the value is
    ``z``). The built-in maps define it: the bay window's elevation, the omni and global
    maps' ``"floor"`` or ``"ceiling"`` cells.
    """

    kind: ClassVar[str]
    frame: ClassVar[str]
    layer_names: ClassVar[tuple[str, ...]]

    def layer(self, name: str, /) -> np.ndarray:
        """The layer ``name`` (one of :attr:`layer_names`): decoded (float32 metres, NaN where
        empty) or raw, as the class documents. ValueError naming an unknown layer."""
        ...

    def get_state(self) -> MapState:
        """Everything needed to rebuild the map bit for bit (copies, not views)."""
        ...

    @classmethod
    def from_state(cls, state: MapState) -> Self:
        """A map rebuilt from ``state``. Checks the kind, the configuration, every array's
        name, dtype and shape and every scalar; ValueError naming the bad item, before
        anything is built."""
        ...

    def to_points(self) -> np.ndarray:
        """The map's content as an ``(N, 3)`` float64 array of points in :attr:`frame`."""
        ...


_REGISTRY: dict[str, type[MapContract]] = {}
_REQUIRED = ("layer", "get_state", "from_state", "to_points")


_C = TypeVar("_C", bound=type)


class UnknownMapKindError(KeyError):
    """No map class is registered under a kind; the message lists the known kinds."""

    def __str__(self) -> str:  # KeyError would print the message quoted
        return str(self.args[0]) if self.args else ""


def register_map(cls: _C) -> _C:
    """Class decorator: register a map class under its :attr:`~MapContract.kind`.

    Raises
    ------
    TypeError
        If the class lacks a member of :class:`MapContract` (named), or its ``kind``,
        ``frame`` or ``layer_names`` has the wrong type.
    ValueError
        If another class is already registered under the same kind (registering the same
        class again is a no-op). Nothing is registered when it raises.
    """
    if not isinstance(cls, type):
        raise TypeError(f"register_map decorates a class, not a {type(cls).__name__}")
    kind = getattr(cls, "kind", None)
    if not isinstance(kind, str) or not kind:
        raise TypeError(f"{cls.__name__}.kind = {kind!r}: expected a non-empty string")
    frame = getattr(cls, "frame", None)
    if not isinstance(frame, str) or not frame:
        raise TypeError(f"{cls.__name__}.frame = {frame!r}: expected a frame name such as "
                        "'base_link' or 'map'")
    names = getattr(cls, "layer_names", None)
    if not isinstance(names, tuple) or not all(isinstance(n, str) for n in names):
        raise TypeError(f"{cls.__name__}.layer_names = {names!r}: expected a tuple of strings")
    for member in _REQUIRED:
        if not callable(getattr(cls, member, None)):
            raise TypeError(f"{cls.__name__} has no method {member}(): every map class "
                            "implements layer, get_state, from_state and to_points")
    known = _REGISTRY.get(kind)
    if known is not None and known is not cls:
        raise ValueError(f"map kind {kind!r} is already registered to "
                         f"{known.__module__}.{known.__qualname__}; pick another kind for "
                         f"{cls.__module__}.{cls.__qualname__}")
    # checked above: the class has the contract's attributes and methods
    _REGISTRY[kind] = cast(type[MapContract], cls)
    return cls


def map_class(kind: str) -> type[MapContract]:
    """The map class registered under ``kind``.

    Raises
    ------
    UnknownMapKindError
        (a KeyError) naming ``kind`` and listing the known kinds.
    """
    try:
        return _REGISTRY[kind]
    except (KeyError, TypeError):
        raise UnknownMapKindError(f"unknown map kind {kind!r}: known kinds are "
                                  f"{', '.join(map_kinds()) or 'none'}") from None


def map_kinds() -> tuple[str, ...]:
    """The registered kinds, in registration order."""
    return tuple(_REGISTRY)
