"""Lossless map files: every map with its configuration, all its layers and its state, in one
versioned, compressed ``.npz`` file.

Loading gives back an equal map, bit for bit. Saving writes a temporary file beside the target
and renames it, so a good file is never replaced by a half-written one.
"""

from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path

import numpy as np

from ..config import ConfigError, GlobalMapConfig, LocalMapConfig
from ..geometry import Pose2D
from ..grids import GlobalElevationMap, OmniMap, SlidingBayWindowMap

__all__ = ["FORMAT", "VERSION", "MapFileError", "load_map", "maps_equal", "save_map"]

FORMAT = "baywindow-map"
#: 2: the bay window's res_row is int8, its stamp uint8 after an epoch, and it keeps floor_reach
VERSION = 2

_LAYERS = {
    "SlidingBayWindowMap": ("elevation_layer", "res_col", "res_row", "flags", "stamp",
                            "floor_reach"),
    "OmniMap": ("floor_layer", "ceiling_layer"),
    "GlobalElevationMap": ("floor_mm", "ceiling_mm", "stamp"),
}


class MapFileError(ValueError):
    """A map file is missing, truncated, foreign, of another format version, or inconsistent;
    the message names the file and the problem."""


def _state(m) -> dict:
    if isinstance(m, SlidingBayWindowMap):
        return {"yaw_acc": m._yaw_acc, "yaw_steps": int(m._yaw_steps),
                "along_acc": m._along_acc.tolist(), "along_steps": m._along_steps.tolist(),
                "stamp_epoch": m.stamp_epoch, "floor_max_z": m.floor_max_z}
    if isinstance(m, OmniMap):
        return {"row0": m._row0, "col0": m._col0, "anchor": m._anchor, "cell": list(m._cell),
                "pose": None if m.pose is None else [m.pose.x, m.pose.y, m.pose.yaw]}
    return {}


def save_map(m: SlidingBayWindowMap | OmniMap | GlobalElevationMap,
             path: str | os.PathLike[str]) -> Path:
    """Save a map (configuration, layers, state) to ``path`` (``.npz``), atomically."""
    kind = type(m).__name__
    if kind not in _LAYERS:
        raise TypeError(f"cannot save a {kind}: expected a SlidingBayWindowMap, OmniMap or "
                        "GlobalElevationMap")
    config = {"local_map" if not isinstance(m, GlobalElevationMap) else "global_map":
              m.config.to_dict()}
    if isinstance(m, OmniMap):
        config["global_map"] = m.global_config.to_dict()
    meta = {"format": FORMAT, "version": VERSION, "kind": kind, "config": config,
            "state": _state(m)}
    arrays = {name: getattr(m, name) for name in _LAYERS[kind]}
    path = Path(path)
    if path.suffix != ".npz":
        path = path.with_suffix(".npz")
    tmp = path.with_name(path.name + ".tmp")
    try:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, meta=np.array(json.dumps(meta)), **arrays)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def load_map(path: str | os.PathLike[str]) -> SlidingBayWindowMap | OmniMap | GlobalElevationMap:
    """Load a map saved by :func:`save_map`.

    Raises
    ------
    MapFileError
        The file is missing, truncated or not an npz archive, is not a baywindow map, is of
        another format version, or its layers do not fit its configuration.
    """
    path = Path(path)

    def fail(why: str) -> MapFileError:
        return MapFileError(f"{path}: {why}")

    try:
        with np.load(path, allow_pickle=False) as npz:
            data = {k: npz[k] for k in npz.files}
    except FileNotFoundError:
        raise fail("no such file") from None
    except (zipfile.BadZipFile, EOFError, OSError, ValueError) as exc:
        raise fail(f"not a readable map file (truncated or not an npz archive: {exc})") from None
    if "meta" not in data:
        raise fail("not a baywindow map file (no metadata)")
    try:
        meta = json.loads(str(data.pop("meta")))
    except json.JSONDecodeError:
        raise fail("not a baywindow map file (unreadable metadata)") from None
    if meta.get("format") != FORMAT:
        raise fail(f"not a baywindow map file (format {meta.get('format')!r})")
    if meta.get("version") != VERSION:
        raise fail(f"format version {meta.get('version')!r}; this baywindow reads version "
                   f"{VERSION}")
    kind = meta.get("kind")
    if kind not in _LAYERS:
        raise fail(f"unknown map kind {kind!r}")
    try:
        cfg = meta["config"]
        if kind == "SlidingBayWindowMap":
            m = SlidingBayWindowMap(LocalMapConfig.from_dict(cfg["local_map"]))
        elif kind == "OmniMap":
            m = OmniMap(LocalMapConfig.from_dict(cfg["local_map"]),
                        GlobalMapConfig.from_dict(cfg["global_map"]))
        else:
            m = GlobalElevationMap(GlobalMapConfig.from_dict(cfg["global_map"]))
    except (KeyError, TypeError, ConfigError) as exc:
        raise fail(f"bad configuration: {exc}") from None
    for name in _LAYERS[kind]:
        if name not in data:
            raise fail(f"layer {name!r} is missing")
        want = getattr(m, name)
        got = data[name]
        if got.shape != want.shape or got.dtype != want.dtype:
            raise fail(f"layer {name!r} is {got.dtype}{list(got.shape)}, the configuration "
                       f"asks for {want.dtype}{list(want.shape)}")
    for name in _LAYERS[kind]:
        getattr(m, name)[...] = data[name]
    st = meta.get("state", {})
    try:
        if kind == "SlidingBayWindowMap":
            m._yaw_acc = float(st["yaw_acc"])
            m._yaw_steps = int(st["yaw_steps"])
            m._along_acc[:] = st["along_acc"]
            m._along_steps[:] = st["along_steps"]
            m.stamp_epoch = None if st["stamp_epoch"] is None else float(st["stamp_epoch"])
            m.floor_max_z = None if st["floor_max_z"] is None else float(st["floor_max_z"])
        elif kind == "OmniMap":
            m._row0, m._col0 = int(st["row0"]), int(st["col0"])
            m._anchor = None if st["anchor"] is None else tuple(st["anchor"])
            m._cell = tuple(int(v) for v in st["cell"])
            m.pose = None if st["pose"] is None else Pose2D(*st["pose"])
    except (KeyError, TypeError, ValueError) as exc:
        raise fail(f"bad map state: {exc}") from None
    return m


def maps_equal(a, b) -> bool:
    """Whether two maps have the same kind, configuration, layers (bit for bit) and state."""
    if type(a) is not type(b) or a.config != b.config:
        return False
    if isinstance(a, OmniMap) and a.global_config != b.global_config:
        return False
    for name in _LAYERS[type(a).__name__]:
        x, y = getattr(a, name), getattr(b, name)
        if x.dtype != y.dtype or x.shape != y.shape:
            return False
        if x.tobytes() != y.tobytes():
            return False
    return _state(a) == _state(b)
