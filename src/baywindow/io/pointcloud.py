"""The maps as point clouds: binary PCD v0.7 and binary PLY, with x, y, z and one value field.

The layouts are written out field by field (little-endian float32), so any reader that follows
the header — PCL, Open3D, CloudCompare, ``numpy.fromfile`` — gets the points back.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from ._atomic import write_atomically

__all__ = ["map_points", "write_pcd", "write_ply"]


def map_points(m: object, which: str = "floor") -> tuple[np.ndarray, np.ndarray]:
    """Points and one value per point of a map, in the map's :attr:`frame`.

    A map that defines the contract's optional ``point_values(which)`` gives both:

    * bay window: its readings in ``base_link``, value = elevation (``which`` ignored);
    * omni map: its cells in ``map`` (``which`` = ``"floor"`` or ``"ceiling"``), value = height;
    * global map: its known ``which`` cells in ``map`` at their heights above the floor, value =
      the layer's value (floor height, or ``ceiling_height − height``).

    Any other map gives its :meth:`to_points`, value = ``z``.
    """
    point_values = getattr(m, "point_values", None)
    if callable(point_values):
        pts, vals = point_values(which)
        return np.asarray(pts, dtype=np.float64), np.asarray(vals, dtype=np.float64)
    to_points = getattr(m, "to_points", None)
    if not callable(to_points):
        raise TypeError(f"no points in a {type(m).__name__}: a map has to_points()")
    pts = np.asarray(to_points(), dtype=np.float64)
    return pts, pts[:, 2].copy()


def _check(points: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    pts = np.asarray(points, dtype=np.float64)
    vals = np.asarray(values, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or vals.shape != (pts.shape[0],):
        raise ValueError(f"points {pts.shape} and values {vals.shape}: expected (N, 3) and (N,)")
    return pts, vals


def _atomic(path: Path, data: bytes) -> Path:
    write_atomically((path, data))
    return path


def _check_field(field: object) -> str:
    """The value field's name: a PCD field and PLY property name, letters, digits and
    underscores, not starting with a digit, and none of x, y, z (ValueError otherwise: a space
    or a newline would corrupt the header, a duplicate the columns)."""
    if not isinstance(field, str) or re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", field) is None:
        raise ValueError(f"field = {field!r}: expected a name of letters, digits and "
                         "underscores (not starting with a digit)")
    if field in ("x", "y", "z"):
        raise ValueError(f"field = {field!r}: x, y and z are the points' own fields")
    return field


def _body(pts: np.ndarray, vals: np.ndarray) -> bytes:
    rec = np.empty(len(pts), dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("v", "<f4")])
    rec["x"], rec["y"], rec["z"], rec["v"] = pts[:, 0], pts[:, 1], pts[:, 2], vals
    return rec.tobytes()


def write_pcd(path: str | os.PathLike[str], points: np.ndarray, values: np.ndarray,
              field: str = "elevation") -> Path:
    """Write a binary PCD v0.7 file with fields ``x y z <field>`` (float32). ``field`` is a
    name of letters, digits and underscores, not x, y or z (ValueError)."""
    field = _check_field(field)
    pts, vals = _check(points, values)
    n = len(pts)
    header = (f"# .PCD v0.7 - baywindow\nVERSION 0.7\nFIELDS x y z {field}\nSIZE 4 4 4 4\n"
              f"TYPE F F F F\nCOUNT 1 1 1 1\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\n"
              f"POINTS {n}\nDATA binary\n")
    return _atomic(Path(path), header.encode("ascii") + _body(pts, vals))


def write_ply(path: str | os.PathLike[str], points: np.ndarray, values: np.ndarray,
              field: str = "elevation") -> Path:
    """Write a binary little-endian PLY file with vertex properties ``x y z <field>``
    (float32). ``field`` is a name of letters, digits and underscores, not x, y or z
    (ValueError)."""
    field = _check_field(field)
    pts, vals = _check(points, values)
    header = (f"ply\nformat binary_little_endian 1.0\ncomment baywindow\n"
              f"element vertex {len(pts)}\nproperty float x\nproperty float y\n"
              f"property float z\nproperty float {field}\nend_header\n")
    return _atomic(Path(path), header.encode("ascii") + _body(pts, vals))
