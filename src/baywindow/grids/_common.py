"""Helpers shared by the maps: input checks and time stamps."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import SupportsFloat, cast

import numpy as np
import numpy.typing as npt

#: Per-cell time stamps are uint16 ticks of this many seconds, wrapping every 6553.6 s.
STAMP_TICK = 0.1
STAMP_WRAP = 65536
#: Latest time stamp the maps take, seconds (about 31,700 years; a Unix time in seconds is
#: 1.7e9, one in nanoseconds 1.7e18 and refused). Far inside the float64 range where a 0.1 s
#: tick is still exact, and the maps' tick arithmetic never overflows.
MAX_STAMP = 1e12


def _bad_time(stamp: object) -> ValueError:
    return ValueError(f"stamp = {stamp!r}: must be a finite time in seconds within "
                      f"[0, {MAX_STAMP:g}]")


def finite_time(stamp: SupportsFloat) -> float:
    """A time stamp in seconds as a float; ValueError naming it unless it is finite and within
    ``[0, MAX_STAMP]``."""
    value = float(stamp)
    if not 0.0 <= value <= MAX_STAMP:  # also False for NaN (math, not numpy: a scalar)
        raise _bad_time(stamp)
    return value


def stamp_seconds(stamp: object, n: int) -> np.ndarray:
    """Validate a time in seconds for ``n`` points: a scalar (→ shape (1,)) or one per point
    (shape (n,)); float64. ValueError on a wrong shape or a non-finite time."""
    # any input is checked here, so the casts only tell mypy what numpy and float() accept
    if np.ndim(cast(npt.ArrayLike, stamp)) == 0:
        return np.array([finite_time(cast(SupportsFloat, stamp))])
    arr = np.asarray(stamp, dtype=np.float64)
    if arr.shape != (n,):
        raise ValueError(f"stamp has shape {arr.shape}: expected a scalar or ({n},)")
    ok = (arr >= 0.0) & (arr <= MAX_STAMP)  # False for NaN too
    if not np.all(ok):
        bad = arr[np.flatnonzero(~ok)[0]]
        raise ValueError(f"stamp = an array holding {bad!r}: every time must be finite "
                         f"seconds within [0, {MAX_STAMP:g}]")
    return arr


#: Every tick as a numpy scalar, looked up: making one costs about a microsecond (numpy 2).
_TICKS = np.arange(STAMP_WRAP, dtype=np.uint16)


def stamp_ticks(stamp: float) -> np.uint16:
    """Seconds → the uint16 tick stored in a stamp layer (modulo 65536 ticks). ValueError
    unless ``stamp`` is a finite time within ``[0, MAX_STAMP]`` (:func:`finite_time`)."""
    return _TICKS[int(round(finite_time(stamp) / STAMP_TICK)) % STAMP_WRAP]


def check_points(points: object, name: str = "points") -> np.ndarray:
    """Validate an ``(N, 3)`` cloud and return it as C-contiguous float64 (no copy if it is one).

    Raises
    ------
    ValueError
        On a wrong shape or a non-numeric dtype (NaN and inf are allowed here: the kernels
        drop and count them).
    """
    if (type(points) is np.ndarray and points.dtype == np.float64 and points.ndim == 2
            and points.shape[1] == 3 and points.flags.c_contiguous):
        return points  # the usual case, checked in a fraction of a microsecond
    arr = np.asarray(points)
    if arr.dtype == object or not (np.issubdtype(arr.dtype, np.floating)
                                   or np.issubdtype(arr.dtype, np.integer)):
        raise ValueError(f"{name} has dtype {arr.dtype}: expected real numbers")
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"{name} has shape {arr.shape}: expected (N, 3)")
    return np.ascontiguousarray(arr, dtype=np.float64)


@dataclass(frozen=True)
class InsertStats:
    """What one ``insert`` did with its cloud.

    Attributes
    ----------
    received : int
        Points passed in.
    nonfinite : int
        Dropped: a NaN or inf coordinate.
    too_far : int
        Dropped: farther than ``max_range`` from ``base_link``.
    filtered : int
        Dropped by the neighbour filter (closer than half a resolution to the last kept point).
    assigned : int
        Kept points that landed in at least one cell.
    outside : int
        Kept points that landed in no cell.
    cells_written : int
        Distinct cells written.
    """

    received: int = 0
    nonfinite: int = 0
    too_far: int = 0
    filtered: int = 0
    assigned: int = 0
    outside: int = 0
    cells_written: int = 0


def finite_xyz(xyz: object) -> tuple[float, float, float] | None:
    """``xyz`` (a sensor's position, metres) as three finite floats, or None if it is no
    finite point of 3."""
    if type(xyz) is tuple and len(xyz) == 3:
        x, y, z = xyz
        if (type(x) is float and type(y) is float and type(z) is float and math.isfinite(x)
                and math.isfinite(y) and math.isfinite(z)):
            return x, y, z  # the Mapper's case, without numpy
    o = np.asarray(xyz, dtype=np.float64)
    if o.shape != (3,) or not np.all(np.isfinite(o)):
        return None
    return float(o[0]), float(o[1]), float(o[2])
