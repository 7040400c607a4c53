"""The occupancy grid as a map-server pair (PGM image + YAML), as ROS 2D navigation loads it.

Pixels: free 254, occupied 0, unknown 205, row 0 at the top (+y up in the image). With
``negate: 0`` the map server reads a pixel as occupancy probability ``p = (255 − v) / 255``:
254 → 0.004, 205 → 0.196, 0 → 1. ``free_thresh`` is 0.1, below 0.196, so that unknown cells load
as unknown rather than free (with a free threshold of 0.196 or more they would load as free).
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ._atomic import with_suffix_added, write_atomically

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


def _save_pair(path: str | os.PathLike[str], img: np.ndarray, resolution: float,
               origin: tuple[float, float]) -> tuple[Path, Path]:
    """Write the trinary pixels ``img`` (rows along +y: flipped here, row 0 of the image is
    the top) as ``path.pgm`` + ``path.yaml`` with the resolution and the origin (the lower-left
    corner of the first cell), the suffixes added (a path that already ends in ``.pgm`` or
    ``.yaml`` names the pair it belongs to). The PGM is renamed into place first, the YAML
    last (:func:`~baywindow.io._atomic.write_atomically`)."""
    import yaml

    pgm = with_suffix_added(path, ".pgm", ".yaml")
    yml = with_suffix_added(path, ".yaml", ".pgm")
    header = f"P5\n{img.shape[1]} {img.shape[0]}\n255\n".encode("ascii")
    meta = {"image": pgm.name, "resolution": float(resolution),
            "origin": [float(origin[0]), float(origin[1]), 0.0], "negate": 0,
            "occupied_thresh": OCCUPIED_THRESH, "free_thresh": FREE_THRESH, "mode": "trinary"}
    write_atomically((pgm, header + img[::-1].tobytes()),
                     (yml, yaml.safe_dump(meta, sort_keys=False).encode("utf-8")))
    return pgm, yml


def _check_geometry(resolution: object, origin_xy: object) -> tuple[float, float, float]:
    """``resolution`` (finite, > 0) and ``origin_xy`` (two finite numbers) as floats, or a
    ValueError naming the bad one."""
    try:
        res = float(resolution)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ValueError(f"resolution = {resolution!r}: expected metres, a number") from None
    if not (math.isfinite(res) and res > 0.0):
        raise ValueError(f"resolution = {resolution!r}: must be finite and > 0 (metres)")
    try:
        ox, oy = (float(v) for v in origin_xy)  # type: ignore[attr-defined]
    except (TypeError, ValueError):
        raise ValueError(f"origin_xy = {origin_xy!r}: expected two numbers (metres)") from None
    if not (math.isfinite(ox) and math.isfinite(oy)):
        raise ValueError(f"origin_xy = {origin_xy!r}: must be finite (metres)")
    return res, ox, oy


def write_map_server(occupancy: np.ndarray, resolution: float, origin_xy: tuple[float, float],
                     path: str | os.PathLike[str]) -> tuple[Path, Path]:
    """Write ``occupancy`` (rows along +y) as ``path.pgm`` + ``path.yaml``.

    The values are a ROS ``OccupancyGrid``'s: −1 unknown, 0–100 the occupancy in percent.
    They are written as ``map_saver`` writes them in trinary mode with this pair's
    thresholds: occupied (pixel 0) from :data:`OCCUPIED_THRESH` (65) up, free (254) up to
    :data:`FREE_THRESH` (10), unknown (205) between and for −1; so a map server reading the
    pair gets back the classes written.

    Parameters
    ----------
    occupancy : ndarray, shape (rows, cols)
        Integers −1 to 100 (any integer or float dtype holding such values).
    resolution : float
        Cell size, metres (finite, > 0).
    origin_xy : (float, float)
        Map position of the lower-left corner of cell ``(0, 0)``, metres.
    path : path-like
        File name; ``.pgm`` and ``.yaml`` are added (a name ending in either names the pair).

    Returns
    -------
    (pgm_path, yaml_path)

    Raises
    ------
    ValueError
        For a grid that is not 2-D or holds no cell, a value that is not an integer from −1
        to 100 (named), a resolution that is not finite and positive, or an origin that is
        not finite; nothing is written then.
    FileNotFoundError, IsADirectoryError
        For a folder that does not exist, or a target name taken by a folder; nothing is
        written, an existing pair stays as it was (the two files are renamed into place last,
        the YAML after the PGM).
    """
    occ = np.asarray(occupancy)
    if occ.ndim != 2:
        raise ValueError(f"occupancy has shape {occ.shape}: expected (rows, cols)")
    if occ.size == 0:
        raise ValueError(f"occupancy has shape {occ.shape}: holds no cell")
    if not (np.issubdtype(occ.dtype, np.integer) or np.issubdtype(occ.dtype, np.floating)):
        raise ValueError(f"occupancy has dtype {occ.dtype}: expected integers −1 to 100")
    with np.errstate(invalid="ignore"):
        bad = ~((occ >= -1) & (occ <= 100) & (occ == np.round(occ)))
    if bad.any():
        r, c = (int(v) for v in np.argwhere(bad)[0])
        raise ValueError(f"occupancy[{r}, {c}] = {occ[r, c]!r}: expected −1 (unknown) or an "
                         f"integer 0–100 (percent); {int(bad.sum())} such cells")
    res, ox, oy = _check_geometry(resolution, origin_xy)
    return _save_pair(path, _pixels(occ), res, (ox, oy))


def _pixels(occ: np.ndarray) -> np.ndarray:
    """Occupancy (−1, 0–100) → trinary pixels, as map_saver thresholds them."""
    img = np.full(occ.shape, 205, dtype=np.uint8)
    img[(occ >= 0) & (occ <= round(100 * FREE_THRESH))] = 254
    img[occ >= round(100 * OCCUPIED_THRESH)] = 0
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
    r = box.resolution
    return _save_pair(path, img, r, (box.x0 - 0.5 * r, box.y0 - 0.5 * r))


def _pgm_header(raw: bytes, image: Path) -> tuple[int, int, int, int]:
    """``(width, height, maxval, offset of the first pixel)`` of a binary PGM (P5): the
    header's fields separated by whitespace, ``#`` comments to the end of a line anywhere
    between them, and exactly one whitespace byte after the maxval (the pixels may begin
    with bytes that look like whitespace)."""
    if raw[:2] != b"P5":
        raise MapServerError(f"{image}: not a binary PGM (P5)")
    fields: list[int] = []
    i = 2
    n = len(raw)
    while len(fields) < 3:
        while i < n and (raw[i] in b" \t\r\n\v\f" or raw[i] == ord("#")):
            if raw[i] == ord("#"):
                while i < n and raw[i] not in b"\r\n":
                    i += 1
            else:
                i += 1
        j = i
        while j < n and raw[j] not in b" \t\r\n\v\f#":
            j += 1
        try:
            fields.append(int(raw[i:j]))
        except ValueError:
            raise MapServerError(f"{image}: bad PGM header (field {len(fields) + 1}: "
                                 f"{raw[i:j][:20]!r})") from None
        i = j
    if i >= n or raw[i] not in b" \t\r\n\v\f":
        raise MapServerError(f"{image}: bad PGM header (no whitespace after the maxval)")
    if fields[0] <= 0 or fields[1] <= 0:
        raise MapServerError(f"{image}: bad PGM header (size {fields[0]} × {fields[1]})")
    return fields[0], fields[1], fields[2], i + 1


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

    The YAML's ``mode`` is read as the map server reads it: ``trinary`` and ``scale`` give
    the same free and occupied cells (a scaled value between the thresholds is unknown
    here), ``raw`` pixels are the occupancy in percent (above 100 unknown).

    Raises
    ------
    MapServerError
        On a missing or unparsable file, a PGM that is not 8-bit binary (P5), an origin off
        the map's cells or turned (a yaw other than 0), or an unknown mode.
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
        oyaw = float(meta["origin"][2]) if len(meta["origin"]) > 2 else 0.0
        image = Path(str(meta["image"]))
        if not image.is_absolute():  # relative to the YAML's folder, as the map server has it
            image = yaml_path.parent / image
        occ_t = float(meta.get("occupied_thresh", OCCUPIED_THRESH))
        free_t = float(meta.get("free_thresh", FREE_THRESH))
        negate = int(meta.get("negate", 0))
        mode = str(meta.get("mode", "trinary"))
    except (TypeError, KeyError, ValueError, IndexError) as exc:
        raise MapServerError(f"{yaml_path}: missing or bad key: {exc}") from None
    if not (np.isfinite([res, ox, oy]).all() and res > 0.0):
        raise MapServerError(f"{yaml_path}: resolution {res} and origin ({ox}, {oy}) must be "
                             "finite, the resolution > 0")
    if oyaw != 0.0:
        raise MapServerError(f"{yaml_path}: origin yaw {oyaw!r}: a rotated image cannot be "
                             "laid on the map's cells (only yaw 0 is read)")
    if mode not in ("trinary", "scale", "raw"):
        raise MapServerError(f"{yaml_path}: mode {mode!r}: expected trinary, scale or raw")
    try:
        raw = image.read_bytes()
    except OSError as exc:
        raise MapServerError(f"{image}: cannot read the image: {exc.strerror}") from None
    cols, rows, maxval, start = _pgm_header(raw, image)
    if maxval != 255:
        raise MapServerError(f"{image}: maxval {maxval}: only 8-bit images with maxval 255 "
                             "are read (as map_saver writes them)")
    pixels = np.frombuffer(raw[start:start + cols * rows], dtype=np.uint8)
    if pixels.size != cols * rows:
        raise MapServerError(f"{image}: truncated ({pixels.size} of {cols * rows} pixels)")
    col0 = (ox + 0.5 * res) / res
    row0 = (oy + 0.5 * res) / res
    if abs(col0 - round(col0)) > 0.01 or abs(row0 - round(row0)) > 0.01:
        raise MapServerError(f"{yaml_path}: origin ({ox}, {oy}) is not on the corner of a "
                             f"{res} m cell of the map (cells are centred on multiples of the "
                             "resolution)")
    img = pixels.reshape(rows, cols)[::-1].astype(np.float64)  # back to rows along +y
    if mode == "raw":
        # the pixel is the occupancy in percent (above 100, 255 as a rule, unknown), read
        # with the thresholds inclusive, as write_map_server and map_saver write them
        pct = np.where(img <= 100.0, img, np.nan)
        with np.errstate(invalid="ignore"):
            occupied, free = pct >= 100.0 * occ_t, pct <= 100.0 * free_t
    else:  # trinary and scale classify free and occupied alike; what lies between is unknown
        p = img / 255.0 if negate else (255.0 - img) / 255.0
        occupied, free = p > occ_t, p < free_t
    base = (config or GlobalMapConfig()).to_dict()
    base.update(map_resolution=res)
    try:
        g = GlobalElevationMap(GlobalMapConfig.from_dict(base))
        floor = np.full((rows, cols), UNKNOWN_MM, dtype=np.int16)
        floor[free] = 0
        floor[occupied] = round(1000 * g.config.obstacle_threshold) + 1
        g.write_layer("floor_mm", floor, CellBox(round(row0), round(col0), rows, cols, res))
    except ValueError as exc:
        raise MapServerError(f"{yaml_path}: {exc}") from None
    return g
