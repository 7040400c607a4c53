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

__all__ = ["FREE_THRESH", "OCCUPIED_THRESH", "write_map_server"]

OCCUPIED_THRESH = 0.65
FREE_THRESH = 0.1


def _atomic_write(path: Path, data: bytes) -> None:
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
