"""Lossless map files: any registered map with its configuration, all its layers and its state,
in one versioned, compressed ``.npz`` file.

A file holds a map's :class:`~baywindow.grids.MapState` (the map contract): a ``meta`` entry, a
JSON object ``{"format": "baywindow-map", "version": 3, "kind", "config", "scalars"}``, and the
state's arrays under their own names. Loading looks the kind up in the registry
(:func:`~baywindow.grids.map_class`) and rebuilds the map with its ``from_state``, so a new map
type is saved and loaded without any change here.

Loading gives back an equal map, bit for bit. Saving writes a temporary file beside the target
and renames it, so a good file is never replaced by a half-written one. Version 2 files (the
fixed kinds ``SlidingBayWindowMap``, ``OmniMap``, ``GlobalElevationMap``, their state under
``"state"``) still load.
"""

from __future__ import annotations

import json
import os
import struct
import tokenize
import zipfile
import zlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..grids import MapState, map_class, map_kinds
from ..grids.contract import UnknownMapKindError
from ._atomic import with_suffix_added, write_atomically

__all__ = ["FORMAT", "VERSION", "MapFileError", "load_map", "maps_equal", "save_map"]

FORMAT = "baywindow-map"
#: 3: the map contract's state (kind, config, scalars, named arrays). 2: the three fixed kinds
#: (still read).
VERSION = 3
#: The versions :func:`load_map` reads.
READABLE_VERSIONS = (2, 3)

#: Version 2's kind names, and the registry keys they load as.
_V2_KINDS = {"SlidingBayWindowMap": "bay_window", "OmniMap": "omni",
             "GlobalElevationMap": "global"}
_META = "meta"


class MapFileError(ValueError):
    """A map file is missing, truncated, foreign, of another format version, or inconsistent;
    the message names the file and the problem."""


def _state_of(m: object) -> MapState:
    get_state = getattr(m, "get_state", None)
    kind = getattr(type(m), "kind", None)
    if not callable(get_state) or not isinstance(kind, str):
        raise TypeError(f"cannot save a {type(m).__name__}: not a map (a map class implements "
                        f"the map contract; registered kinds: {', '.join(map_kinds())})")
    try:
        map_class(kind)
    except UnknownMapKindError as exc:
        raise TypeError(f"cannot save a {type(m).__name__}: {exc} (decorate it with "
                        "@register_map)") from None
    return get_state()


def save_map(m: object, path: str | os.PathLike[str]) -> Path:
    """Save a map (configuration, layers, state) to ``path`` (``.npz``, added if missing),
    atomically.

    Parameters
    ----------
    m : map or MapState
        Any map of a registered kind (:func:`~baywindow.grids.map_kinds`), or the
        :class:`~baywindow.grids.MapState` of one (its ``get_state()``, a copy: what a thread
        saves while the map goes on changing).
    path : path-like
        Target file.

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    TypeError
        If ``m`` is not a map of a registered kind.
    ValueError
        If one of its array names is ``"meta"`` (reserved for the metadata).
    """
    state = _state_of(m) if not isinstance(m, MapState) else m
    if isinstance(m, MapState):
        try:
            map_class(state.kind)
        except UnknownMapKindError as exc:
            raise TypeError(f"cannot save a MapState of kind {state.kind!r}: {exc}") from None
    if _META in state.arrays:
        raise ValueError(f"a {state.kind} state names an array {_META!r}: that name holds a "
                         "map file's metadata")
    meta = {"format": FORMAT, "version": VERSION, "kind": state.kind, "config": state.config,
            "scalars": state.scalars}
    path = with_suffix_added(path, ".npz")
    # Any: savez_compressed's stub would match a ``**dict`` of arrays to its bool
    # ``allow_pickle`` too; every value here is an ndarray
    entries: dict[str, Any] = {_META: np.array(json.dumps(meta)), **state.arrays}
    write_atomically((path, lambda fh: np.savez_compressed(fh, **entries)))
    return path


def _v2_state(meta: dict[str, Any], arrays: dict[str, np.ndarray],
              fail: Callable[[str], MapFileError]) -> MapState:
    """A version 2 file's metadata and arrays as a :class:`MapState`."""
    old = meta.get("kind")
    if old not in _V2_KINDS:
        raise fail(f"unknown map kind {old!r} (a version 2 file holds "
                   f"{', '.join(_V2_KINDS)})")
    kind = _V2_KINDS[old]
    config = meta.get("config")
    scalars = meta.get("state", {})
    if not isinstance(config, dict) or not isinstance(scalars, dict):
        raise fail("bad configuration: config and state must be JSON objects")
    if kind == "global":
        # version 2 kept no origin: the fixed grid is centred on the map origin
        try:
            r = float(config["global_map"]["map_resolution"])
            rows, cols = arrays["floor_mm"].shape
        except (KeyError, TypeError, ValueError) as exc:
            raise fail(f"bad configuration or layers: {exc!r}") from None
        scalars = {"x0": -0.5 * (cols - 1) * r, "y0": -0.5 * (rows - 1) * r}
    return MapState(kind, config, scalars, arrays)


def _zip_entries(path: Path) -> int | None:
    """The member count in the end record of the zip archive at ``path`` (None if there is
    no plain end record: a ZIP64 archive, or none found)."""
    with open(path, "rb") as fh:
        fh.seek(0, os.SEEK_END)
        size = fh.tell()
        fh.seek(max(0, size - 22 - 65535))
        tail = fh.read()
    at = tail.rfind(b"PK\x05\x06")
    if at < 0 or at + 22 > len(tail):
        return None
    total = int.from_bytes(tail[at + 10:at + 12], "little")
    return None if total == 0xFFFF else total


def load_map(path: str | os.PathLike[str]) -> object:
    """Load a map saved by :func:`save_map` (format version 3, or 2).

    Returns
    -------
    map
        An instance of the class registered under the file's kind, equal to the map saved
        (:func:`maps_equal`).

    Raises
    ------
    MapFileError
        The file is missing, truncated or not an npz archive, is not a baywindow map, is of
        another format version or of an unknown kind, or its configuration, scalars or
        arrays do not fit (the message names the file and the bad item).
    """
    path = Path(path)

    def fail(why: str) -> MapFileError:
        return MapFileError(f"{path}: {why}")

    try:
        with np.load(path, allow_pickle=False) as npz:
            data = {k: npz[k] for k in npz.files}
    except FileNotFoundError:
        raise fail("no such file") from None
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, zlib.error, NotImplementedError,
            SyntaxError, tokenize.TokenError, struct.error, UnicodeDecodeError) as exc:
        # a damaged archive fails wherever zipfile, zlib or numpy's header parser meets it:
        # a bad deflate stream (zlib.error), a mangled version field (NotImplementedError),
        # a mangled .npy header (TokenError, SyntaxError), before the member's CRC is checked
        raise fail(f"not a readable map file (truncated, damaged or not an npz archive: "
                   f"{type(exc).__name__}: {exc})") from None
    listed = _zip_entries(path)
    if listed is not None and listed != len(data):
        # a damaged central directory can end zipfile's listing early without an error,
        # hiding members; an optional array hidden so would load as a different map
        raise fail(f"damaged: the archive's directory lists {listed} members, "
                   f"{len(data)} could be read")
    if _META not in data:
        raise fail("not a baywindow map file (no metadata)")
    try:
        meta = json.loads(str(data.pop(_META)))
    except json.JSONDecodeError:
        raise fail("not a baywindow map file (unreadable metadata)") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        got = meta.get("format") if isinstance(meta, dict) else None
        raise fail(f"not a baywindow map file (format {got!r})")
    version = meta.get("version")
    if version not in READABLE_VERSIONS or isinstance(version, bool):
        raise fail(f"format version {version!r}; this baywindow reads versions "
                   f"{', '.join(map(str, READABLE_VERSIONS))}")
    try:
        if version == 2:
            state = _v2_state(meta, data, fail)
        else:
            # JSON values of any type (or missing): MapState checks them (TypeError)
            kind: Any = meta.get("kind")
            config: Any = meta.get("config")
            scalars: Any = meta.get("scalars")
            state = MapState(kind, config, scalars, data)
    except TypeError as exc:
        raise fail(f"bad metadata: {exc}") from None
    try:
        cls = map_class(state.kind)
    except UnknownMapKindError as exc:
        raise fail(str(exc)) from None
    try:
        return cls.from_state(state)
    except (ValueError, TypeError, KeyError) as exc:
        raise fail(f"bad map state: {exc}") from None


def maps_equal(a: object, b: object) -> bool:
    """Whether two maps have the same kind, configuration, layers (bit for bit) and state:
    their :class:`~baywindow.grids.MapState` compare equal."""
    if type(a) is not type(b):
        return False
    return _state_of(a) == _state_of(b)
