"""The occupancy grid as a map-server pair (PGM image + YAML), as ROS 2D navigation loads it.

Pixels: free 254, occupied 0, unknown 205, row 0 at the top (+y up in the image). With
``negate: 0`` the map server reads a pixel as occupancy probability ``p = (255 − v) / 255``:
254 → 0.004, 205 → 0.196, 0 → 1. ``free_thresh`` is 0.1, below 0.196, so that unknown cells load
as unknown rather than free (with a free threshold of 0.196 or more they would load as free).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

__all__ = ["FREE_THRESH", "OCCUPIED_THRESH", "MapServerError", "read_map_server",
           "write_map_server"]

OCCUPIED_THRESH = 0.65
FREE_THRESH = 0.1


def _atomic_write(path: Path, data: bytes) -> None:
    if not path.parent.is_dir():
        raise FileNotFoundError(f"{path}: folder {path.parent} does not exist")
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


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
    img = np.full(occ.shape, 205, dtype=np.uint8)
    img[occ == 0] = 254
    img[occ == 100] = 0
    img = img[::-1]  # row 0 of the image is the top: the largest y
    header = f"P5\n{img.shape[1]} {img.shape[0]}\n255\n".encode("ascii")
    pgm = base.with_suffix(".pgm")
    yml = base.with_suffix(".yaml")
    _atomic_write(pgm, header + img.tobytes())
    meta = {"image": pgm.name, "resolution": float(resolution),
            "origin": [float(origin_xy[0]), float(origin_xy[1]), 0.0], "negate": 0,
            "occupied_thresh": OCCUPIED_THRESH, "free_thresh": FREE_THRESH, "mode": "trinary"}
    _atomic_write(yml, yaml.safe_dump(meta, sort_keys=False).encode("utf-8"))
    return pgm, yml


class MapServerError(ValueError):
    """A map-server pair cannot be read; the message names the file and the problem."""


def read_map_server(yaml_path: str | os.PathLike[str], config=None):
    """Read a map-server pair back into a :class:`~baywindow.GlobalElevationMap`, as a starting
    map: occupied cells get a floor just above ``obstacle_threshold``, free cells 0, the rest
    stays unknown.

    The image must cover a grid centred on the ``map`` origin (as :func:`write_map_server`
    writes it); its size and resolution set the map's ``width``, ``length`` and
    ``map_resolution``, the other parameters come from ``config`` (a ``GlobalMapConfig``).

    Raises
    ------
    MapServerError
        On a missing or unparsable file, a PGM that is not 8-bit binary (P5), or an origin that
        does not centre the grid.
    """
    import yaml

    from ..config import GlobalMapConfig
    from ..grids import GlobalElevationMap
    from ..grids._kernels import UNKNOWN_MM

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
    img = pixels.reshape(rows, cols)[::-1].astype(np.float64)  # back to rows along +y
    p = img / 255.0 if negate else (255.0 - img) / 255.0
    base = (config or GlobalMapConfig()).to_dict()
    base.update(map_resolution=res, width=(cols - 1) * res, length=(rows - 1) * res)
    g = GlobalElevationMap(GlobalMapConfig.from_dict(base))
    if g.shape != (rows, cols) or abs(g.x0 - res / 2 - ox) > res / 2 \
            or abs(g.y0 - res / 2 - oy) > res / 2:
        raise MapServerError(f"{yaml_path}: origin ({ox}, {oy}) does not centre a "
                             f"{cols} × {rows} grid on the map origin")
    g.floor_mm[:] = UNKNOWN_MM
    g.floor_mm[p < free_t] = 0
    g.floor_mm[p > occ_t] = round(1000 * g.config.obstacle_threshold) + 1
    return g
