"""The occupancy grid as a map-server pair (PGM image + YAML), as ROS 2D navigation loads it.

Pixels: free 254, occupied 0, unknown 205, row 0 at the top (+y up in the image). With
``negate: 0`` the map server reads a pixel as occupancy probability ``p = (255 − v) / 255``:
254 → 0.004, 205 → 0.196, 0 → 1. ``free_thresh`` is 0.1, below 0.196, so that unknown cells load
as unknown rather than free (with a free threshold of 0.196 or more they would load as free).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from ..config import GlobalMapConfig
    from ..grids import GlobalElevationMap
    from ..grids.tiles import CellBox

__all__ = ["FREE_THRESH", "OCCUPIED_THRESH", "MapServerError", "export_map_server",
           "read_map_server", "write_map_server"]

#: Rows of the map the export reads at a time (it holds one band and the output image).
_BAND = 256

OCCUPIED_THRESH = 0.65
FREE_THRESH = 0.1


def _atomic_write(path: Path, data: bytes) -> None:
    if not path.parent.is_dir():
        raise FileNotFoundError(f"{path}: folder {path.parent} does not exist")
    tmp = path.with_name(path.name + ".tmp")
    try:
        tmp.write_bytes(data)
        os.replace(tmp, path)
    finally:  # a write or rename that failed leaves no temporary file behind
        tmp.unlink(missing_ok=True)


def write_map_server(occupancy: np.ndarray, resolution: float, origin_xy: tuple[float, float],
                     path: str | os.PathLike[str]) -> tuple[Path, Path]:
    """Write ``occupancy`` (int8, −1 / 0 / 100, rows along +y) as ``path.pgm`` + ``path.yaml``.

    Parameters
    ----------
    occupancy : ndarray, shape (rows, cols), int8
    resolution : float
        Cell size, metres.
    origin_xy : (float, float)
        Map position of the lower-left corner of cell ``(0, 0)``, metres.
    path : path-like
        File name without extension.

    Returns
    -------
    (pgm_path, yaml_path)
    """
    import yaml

    occ = np.asarray(occupancy)
    if occ.ndim != 2:
        raise ValueError(f"occupancy has shape {occ.shape}: expected (rows, cols)")
    base = Path(path)
    img = _pixels(occ)[::-1]  # row 0 of the image is the top: the largest y
    header = f"P5\n{img.shape[1]} {img.shape[0]}\n255\n".encode("ascii")
    pgm = base.with_suffix(".pgm")
    yml = base.with_suffix(".yaml")
    _atomic_write(pgm, header + img.tobytes())
    meta = {"image": pgm.name, "resolution": float(resolution),
            "origin": [float(origin_xy[0]), float(origin_xy[1]), 0.0], "negate": 0,
            "occupied_thresh": OCCUPIED_THRESH, "free_thresh": FREE_THRESH, "mode": "trinary"}
    _atomic_write(yml, yaml.safe_dump(meta, sort_keys=False).encode("utf-8"))
    return pgm, yml


def _pixels(occ: np.ndarray) -> np.ndarray:
    img = np.full(occ.shape, 205, dtype=np.uint8)
    img[occ == 0] = 254
    img[occ == 100] = 0
    return img


def export_map_server(global_map: GlobalElevationMap, path: str | os.PathLike[str],
                      box: CellBox | None = None) -> tuple[Path, Path]:
    """Write a :class:`~baywindow.GlobalElevationMap`'s occupancy as a map-server pair, over
    ``box`` (a :class:`~baywindow.grids.tiles.CellBox`; default the map's
    :attr:`~baywindow.GlobalElevationMap.extent`, every known cell).

    The map is read a band of rows at a time, so a big map (100 m × 100 m at 5 cm: 4 MB of
    image) needs no more than its tiles, one band and the output image. The YAML's origin is
    the lower-left corner of the box's first cell in ``map``.

    Returns
    -------
    (pgm_path, yaml_path)
    """
    import yaml

    from ..grids.tiles import CellBox as CellBoxT

    g = global_map
    box = g.extent if box is None else box
    if box.empty:
        raise ValueError(f"box {box} holds no cell")
    img = np.empty(box.shape, dtype=np.uint8)  # rows along +y; flipped when written
    for r0 in range(0, box.rows, _BAND):
        band = CellBoxT(box.row0 + r0, box.col0, min(_BAND, box.rows - r0), box.cols,
                         box.resolution)
        img[r0:r0 + band.rows] = _pixels(g.occupancy(band))
    base = Path(path)
    header = f"P5\n{box.cols} {box.rows}\n255\n".encode("ascii")
    pgm = base.with_suffix(".pgm")
    yml = base.with_suffix(".yaml")
    _atomic_write(pgm, header + img[::-1].tobytes())
    r = box.resolution
    meta = {"image": pgm.name, "resolution": float(r),
            "origin": [box.x0 - 0.5 * r, box.y0 - 0.5 * r, 0.0], "negate": 0,
            "occupied_thresh": OCCUPIED_THRESH, "free_thresh": FREE_THRESH, "mode": "trinary"}
    _atomic_write(yml, yaml.safe_dump(meta, sort_keys=False).encode("utf-8"))
    return pgm, yml


class MapServerError(ValueError):
    """A map-server pair cannot be read; the message names the file and the problem."""


def read_map_server(yaml_path: str | os.PathLike[str],
                    config: GlobalMapConfig | None = None) -> GlobalElevationMap:
    """Read a map-server pair back into a :class:`~baywindow.GlobalElevationMap`, as a starting
    map: occupied cells get a floor just above ``obstacle_threshold``, free cells 0, the rest
    stays unknown.

    The image's cells must lie on the map's cells: its origin (the lower-left corner of its
    first pixel) half a cell off a multiple of the resolution, as :func:`export_map_server`
    and :func:`write_map_server` of a map's box write it. Its resolution sets
    ``map_resolution``; the other parameters come from ``config`` (a ``GlobalMapConfig``;
    a configured bound is kept, and the image must lie within it).

    Raises
    ------
    MapServerError
        On a missing or unparsable file, a PGM that is not 8-bit binary (P5), or an origin off
        the map's cells.
    """
    import yaml

    from ..config import GlobalMapConfig
    from ..grids import UNKNOWN_MM, GlobalElevationMap
    from ..grids.tiles import CellBox

    yaml_path = Path(yaml_path)
    try:
        meta = yaml.safe_load(yaml_path.read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError) as exc:
        raise MapServerError(f"{yaml_path}: cannot read the map YAML: {exc}") from None
    try:
        res = float(meta["resolution"])
        ox, oy = float(meta["origin"][0]), float(meta["origin"][1])
        image = yaml_path.with_name(str(meta["image"]))
        occ_t = float(meta.get("occupied_thresh", OCCUPIED_THRESH))
        free_t = float(meta.get("free_thresh", FREE_THRESH))
        negate = int(meta.get("negate", 0))
    except (TypeError, KeyError, ValueError, IndexError) as exc:
        raise MapServerError(f"{yaml_path}: missing or bad key: {exc}") from None
    if not (np.isfinite([res, ox, oy]).all() and res > 0.0):
        raise MapServerError(f"{yaml_path}: resolution {res} and origin ({ox}, {oy}) must be "
                             "finite, the resolution > 0")
    try:
        raw = image.read_bytes()
    except OSError as exc:
        raise MapServerError(f"{image}: cannot read the image: {exc.strerror}") from None
    parts = raw.split(maxsplit=4)
    if len(parts) < 5 or parts[0] != b"P5":
        raise MapServerError(f"{image}: not a binary PGM (P5)")
    try:
        cols, rows, maxval = int(parts[1]), int(parts[2]), int(parts[3])
    except ValueError:
        raise MapServerError(f"{image}: bad PGM header") from None
    pixels = np.frombuffer(parts[4][:cols * rows], dtype=np.uint8)
    if maxval != 255 or pixels.size != cols * rows:
        raise MapServerError(f"{image}: truncated or not 8-bit ({pixels.size} of "
                             f"{cols * rows} pixels, maxval {maxval})")
    col0 = (ox + 0.5 * res) / res
    row0 = (oy + 0.5 * res) / res
    if abs(col0 - round(col0)) > 0.01 or abs(row0 - round(row0)) > 0.01:
        raise MapServerError(f"{yaml_path}: origin ({ox}, {oy}) is not on the corner of a "
                             f"{res} m cell of the map (cells are centred on multiples of the "
                             "resolution)")
    img = pixels.reshape(rows, cols)[::-1].astype(np.float64)  # back to rows along +y
    p = img / 255.0 if negate else (255.0 - img) / 255.0
    base = (config or GlobalMapConfig()).to_dict()
    base.update(map_resolution=res)
    try:
        g = GlobalElevationMap(GlobalMapConfig.from_dict(base))
        floor = np.full((rows, cols), UNKNOWN_MM, dtype=np.int16)
        floor[p < free_t] = 0
        floor[p > occ_t] = round(1000 * g.config.obstacle_threshold) + 1
        g.write_layer("floor_mm", floor, CellBox(round(row0), round(col0), rows, cols, res))
    except ValueError as exc:
        raise MapServerError(f"{yaml_path}: {exc}") from None
    return g
