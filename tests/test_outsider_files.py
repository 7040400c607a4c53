"""An outsider's black-box check of baywindow's file outputs, read as robotics tools read them.

Nothing here reads a file back through baywindow. The readers below are written from the
published formats:

* ROS ``map_server`` / ``nav2_map_server`` (the YAML keys ``image``, ``resolution``,
  ``origin [x, y, yaw]``, ``negate``, ``occupied_thresh``, ``free_thresh``, ``mode``; a PGM
  whose row 0 is the map's top, column 0 its smallest x; the origin the pose of the lower-left
  pixel's corner; ``p = (255 − v) / 255`` with ``negate: 0``, occupied if ``p >
  occupied_thresh``, free if ``p < free_thresh``, else unknown in trinary mode);
* Netpbm PGM (``P5``, whitespace-separated width, height, maxval with ``#`` comments, one
  whitespace, then the raster);
* PCD v0.7 (FIELDS/SIZE/TYPE/COUNT/WIDTH/HEIGHT/VIEWPOINT/POINTS/DATA ascii|binary);
* PLY 1.0 (``element``/``property`` lines, ascii, binary_little_endian, binary_big_endian).

The truth comes from scenes built here: readings assigned at known map coordinates (off the
grid, several random offsets, negative coordinates and maps 50–200 m from the origin), and a
simulated wall and box seen by a robot standing 145 m from the origin.

Tests of what was a real bug say so (``(was a BUG)``, each fixed in the commit that changed it).
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
OFFICE = ROOT / "examples" / "config" / "office_robot.yaml"


# ====================================================================== independent readers
def read_pgm(path: Path) -> np.ndarray:
    """A binary PGM (P5, maxval < 256) as ``(rows, cols)`` uint8, row 0 the image's top."""
    raw = Path(path).read_bytes()
    pos = 0
    tokens: list[bytes] = []
    while len(tokens) < 4:
        if pos >= len(raw):
            raise ValueError("PGM header truncated")
        c = raw[pos:pos + 1]
        if c == b"#":  # a comment runs to the end of the line
            while pos < len(raw) and raw[pos:pos + 1] not in (b"\n", b"\r"):
                pos += 1
        elif c.isspace():
            pos += 1
        else:
            start = pos
            while pos < len(raw) and not raw[pos:pos + 1].isspace() and raw[pos:pos + 1] != b"#":
                pos += 1
            tokens.append(raw[start:pos])
    assert tokens[0] == b"P5", f"magic {tokens[0]!r}"
    width, height, maxval = int(tokens[1]), int(tokens[2]), int(tokens[3])
    assert 0 < maxval < 256
    assert raw[pos:pos + 1].isspace(), "one whitespace after maxval"
    pos += 1
    body = raw[pos:]
    assert len(body) == width * height, f"raster {len(body)} bytes, header {width}x{height}"
    return np.frombuffer(body, dtype=np.uint8).reshape(height, width)


class RosMap:
    """A map-server pair loaded as nav2_map_server loads it (trinary): ``grid[r, c]`` of the
    OccupancyGrid (row 0 at the bottom, origin at the lower-left corner), −1/0/100."""

    def __init__(self, yaml_path: Path):
        yaml_path = Path(yaml_path)
        meta = yaml.safe_load(yaml_path.read_text())
        for key in ("image", "resolution", "origin", "negate", "occupied_thresh",
                    "free_thresh"):
            assert key in meta, f"map YAML lacks {key}"
        self.meta = meta
        assert meta.get("mode", "trinary") == "trinary"
        image = Path(meta["image"])
        if not image.is_absolute():
            image = yaml_path.parent / image
        self.image = read_pgm(image)
        self.res = float(meta["resolution"])
        ox, oy, yaw = (float(v) for v in meta["origin"])
        assert yaw == 0.0
        self.ox, self.oy = ox, oy
        v = self.image.astype(np.float64)
        p = v / 255.0 if int(meta["negate"]) else (255.0 - v) / 255.0
        occ = np.full(v.shape, -1, dtype=np.int8)
        occ[p > float(meta["occupied_thresh"])] = 100
        occ[p < float(meta["free_thresh"])] = 0
        self.grid = occ[::-1]  # the OccupancyGrid: image row 0 is the top (largest y)
        self.rows, self.cols = self.grid.shape

    def cell(self, x, y):
        """Grid (row, col) holding map point(s) (x, y) (may be off the grid)."""
        c = np.floor((np.asarray(x) - self.ox) / self.res).astype(np.int64)
        r = np.floor((np.asarray(y) - self.oy) / self.res).astype(np.int64)
        return r, c

    def inside(self, r, c):
        return (r >= 0) & (r < self.rows) & (c >= 0) & (c < self.cols)

    def at(self, x, y):
        """Occupancy at map points; −2 off the image."""
        r, c = self.cell(x, y)
        ok = self.inside(r, c)
        out = np.full(np.shape(r), -2, dtype=np.int16)
        out[ok] = self.grid[r[ok], c[ok]]
        return out

    def centres(self, r, c):
        return (self.ox + (np.asarray(c) + 0.5) * self.res,
                self.oy + (np.asarray(r) + 0.5) * self.res)

    def near_border(self, x, y, frac=0.02):
        """Points within ``frac`` of a cell of a cell border (ambiguous binning)."""
        fx = ((np.asarray(x) - self.ox) / self.res) % 1.0
        fy = ((np.asarray(y) - self.oy) / self.res) % 1.0
        return (np.minimum(fx, 1 - fx) < frac) | (np.minimum(fy, 1 - fy) < frac)


_PCD_TYPES = {("F", 4): "f4", ("F", 8): "f8", ("I", 1): "i1", ("I", 2): "i2", ("I", 4): "i4",
              ("I", 8): "i8", ("U", 1): "u1", ("U", 2): "u2", ("U", 4): "u4", ("U", 8): "u8"}


def read_pcd(path: Path):
    """(header dict, structured array) of a PCD v0.7 file (ascii or binary)."""
    raw = Path(path).read_bytes()
    header: dict[str, list[str]] = {}
    pos = 0
    order = []
    while True:
        end = raw.index(b"\n", pos)
        line = raw[pos:end].decode("ascii").strip()
        pos = end + 1
        if not line or line.startswith("#"):
            continue
        key, *vals = line.split()
        header[key] = vals
        order.append(key)
        if key == "DATA":
            break
    assert order == ["VERSION", "FIELDS", "SIZE", "TYPE", "COUNT", "WIDTH", "HEIGHT",
                     "VIEWPOINT", "POINTS", "DATA"], order
    assert header["VERSION"] == ["0.7"]
    fields = header["FIELDS"]
    n_f = len(fields)
    assert len(set(fields)) == n_f, f"duplicate field names {fields}"
    assert len(header["SIZE"]) == len(header["TYPE"]) == len(header["COUNT"]) == n_f, header
    width, height, points = (int(header[k][0]) for k in ("WIDTH", "HEIGHT", "POINTS"))
    assert points == width * height
    assert len(header["VIEWPOINT"]) == 7
    names, formats = [], []
    for f, s, t, c in zip(fields, header["SIZE"], header["TYPE"], header["COUNT"], strict=False):
        assert int(c) == 1
        names.append(f)
        formats.append("<" + _PCD_TYPES[(t, int(s))])
    dt = np.dtype({"names": names, "formats": formats})
    kind = header["DATA"][0]
    if kind == "binary":
        body = raw[pos:]
        assert len(body) == points * dt.itemsize, (len(body), points, dt.itemsize)
        data = np.frombuffer(body, dtype=dt, count=points)
    elif kind == "ascii":
        rows = [ln.split() for ln in raw[pos:].decode("ascii").splitlines() if ln.strip()]
        assert len(rows) == points
        data = np.array([tuple(float(v) for v in r) for r in rows], dtype=dt)
    else:
        raise AssertionError(f"DATA {kind}")
    return header, data


_PLY_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2",
              "int16": "i2", "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4",
              "uint": "u4", "uint32": "u4", "float": "f4", "float32": "f4", "double": "f8",
              "float64": "f8"}


def read_ply(path: Path):
    """(format, comments, {element: structured array}) of a PLY file without list properties."""
    raw = Path(path).read_bytes()
    assert raw.startswith(b"ply\n"), raw[:10]
    end = raw.index(b"end_header\n") + len(b"end_header\n")
    lines = raw[:end].decode("ascii").splitlines()
    fmt = None
    elements: list[list] = []
    comments = []
    for ln in lines[1:-1]:
        w = ln.split()
        if w[0] == "format":
            assert w[2] == "1.0"
            fmt = w[1]
        elif w[0] == "comment":
            comments.append(ln)
        elif w[0] == "element":
            elements.append([w[1], int(w[2]), []])
        elif w[0] == "property":
            assert w[1] != "list"
            elements[-1][2].append((w[2], _PLY_TYPES[w[1]]))
        else:
            raise AssertionError(f"unknown PLY header line {ln!r}")
    assert fmt in ("ascii", "binary_little_endian", "binary_big_endian")
    endian = ">" if fmt == "binary_big_endian" else "<"
    body = raw[end:]
    out = {}
    pos = 0
    for name, count, props in elements:
        names = [p for p, _ in props]
        assert len(set(names)) == len(names)
        dt = np.dtype({"names": names, "formats": [endian + t for _, t in props]})
        if fmt == "ascii":
            raise AssertionError("ascii not needed here")
        n = count * dt.itemsize
        out[name] = np.frombuffer(body[pos:pos + n], dtype=dt, count=count)
        pos += n
    assert pos == len(body), f"{len(body) - pos} bytes after the last element"
    return fmt, comments, out


# ====================================================================== scenes with known truth
def _global(res=0.1, clearing="window", **kw):
    from baywindow.config import GlobalMapConfig
    from baywindow.grids import GlobalElevationMap

    return GlobalElevationMap(GlobalMapConfig(map_resolution=res, clearing=clearing, **kw))


def _scene_points(rng, cx, cy, res):
    """Readings around (cx, cy): a free floor patch 6 m × 4 m, a wall along y on its +x side,
    a box in its +y half, each at sub-cell spacing. Returns (floor, wall, box) (N, 3) arrays
    in map metres, z above the floor, and the patch bounds."""
    step = res / 3.1
    x0, x1 = cx - 3.0, cx + 3.0
    y0, y1 = cy - 2.0, cy + 2.0
    gx, gy = np.meshgrid(np.arange(x0, x1, step), np.arange(y0, y1, step))
    floor = np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])
    # the wall: x in [cx+2.03, cx+2.21], y in [cy-1.7, cy+1.3], heights 0.2..0.95
    wy = np.arange(cy - 1.7, cy + 1.3, step)
    wx = np.arange(cx + 2.03, cx + 2.21, step)
    wx, wy = np.meshgrid(wx, wy)
    # (below ceiling_threshold, 1.0 m: a reading above it goes to the ceiling layer)
    wall = np.column_stack([wx.ravel(), wy.ravel(),
                            rng.uniform(0.2, 0.95, wx.size)])
    # the box: only in the +y half (a flipped y axis would put it in the -y half)
    bx, by = np.meshgrid(np.arange(cx - 1.37, cx - 0.81, step),
                         np.arange(cy + 0.64, cy + 1.33, step))
    box = np.column_stack([bx.ravel(), by.ravel(), np.full(bx.size, 0.55)])
    return floor, wall, box, (x0, y0, x1, y1)


def _on_border(p, res, frac=0.02):
    f = (p[:, :2] / res + 0.5) % 1.0
    return (np.minimum(f, 1.0 - f) < frac).any(axis=1)


CENTRES = [(0.0, 0.0), (-7.3, -12.9), (137.4, -88.2), (-183.7, 61.05), (52.0, 199.3)]


@pytest.mark.parametrize("centre", CENTRES, ids=lambda c: f"{c[0]}_{c[1]}")
@pytest.mark.parametrize("res", [0.1, 0.05])
def test_map_server_pair_against_truth(tmp_path, centre, res):
    """Every cell holding an obstacle reading reads occupied at the right map coordinates,
    every floor-only cell free, every cell without readings unknown; y is not flipped."""
    from baywindow.io import export_map_server

    rng = np.random.default_rng(abs(hash((centre, res))) % 2**32)
    # an off-grid offset, different for every run
    cx = centre[0] + rng.uniform(0, res)
    cy = centre[1] + rng.uniform(0, res)
    floor, wall, box, _ = _scene_points(rng, cx, cy, res)
    # no reading within 2 % of a cell of a border of the documented grid (cells centred on
    # multiples of the resolution): each reading has one cell, whoever bins it
    floor, wall, box = (p[~_on_border(p, res)] for p in (floor, wall, box))
    x0, y0 = floor[:, :2].min(axis=0)
    x1, y1 = floor[:, :2].max(axis=0)
    g = _global(res)
    for pts in (floor, wall, box):
        g.assign_points(pts)
    _, yml = export_map_server(g, tmp_path / "occ")
    m = RosMap(yml)
    assert m.res == pytest.approx(res)
    obstacles = np.concatenate([wall, box])

    # truth, binned on the reader's grid
    occ_truth = np.zeros(m.grid.shape, dtype=bool)
    known_truth = np.zeros(m.grid.shape, dtype=bool)
    for pts, flag in ((floor, known_truth), (obstacles, occ_truth)):
        r, c = m.cell(pts[:, 0], pts[:, 1])
        assert m.inside(r, c).all(), "a reading falls outside the exported image"
        flag[r, c] = True
    known_truth |= occ_truth
    assert (m.grid[occ_truth] == 100).all(), "an obstacle cell is not occupied"
    assert (m.grid[known_truth & ~occ_truth] == 0).all(), "a floor cell is not free"
    assert (m.grid[~known_truth] == -1).all(), "a cell with no reading is not unknown"

    # the points themselves: each obstacle reading (away from a border) reads occupied
    assert (m.at(obstacles[:, 0], obstacles[:, 1]) == 100).all()
    # and the occupied cells' centres are within half a cell of a reading
    r, c = np.nonzero(m.grid == 100)
    ccx, ccy = m.centres(r, c)
    d = np.min(np.maximum(np.abs(ccx[:, None] - obstacles[None, :, 0]),
                          np.abs(ccy[:, None] - obstacles[None, :, 1])), axis=1)
    assert d.max() <= 0.5 * res + 1e-6
    # y is not flipped: the box is in the +y half, nothing occupied in the mirror place
    assert (m.at(np.array([cx - 1.1]), np.array([cy + 1.0])) == 100).all()
    assert (m.at(np.array([cx - 1.1]), np.array([cy - 1.0])) == 0).all()
    # the image covers the readings and no more than a cell beyond them
    assert m.ox <= x0 and m.oy <= y0
    assert m.ox + m.cols * res >= x1 - 1e-9 and m.oy + m.rows * res >= y1 - 1e-9
    assert m.ox > x0 - 1.01 * res and m.oy > y0 - 1.01 * res


def test_map_server_rays_clearing_keeps_obstacles_and_unknown(tmp_path):
    """The default configuration (``clearing: rays``) may guard edges, but an obstacle stays
    occupied where it is and unread space stays unknown, far from the origin."""
    from baywindow.io import export_map_server

    rng = np.random.default_rng(7)
    cx, cy = -61.237, -143.911
    floor, wall, box, _ = _scene_points(rng, cx, cy, 0.1)
    g = _global(0.1, clearing="rays")
    for pts in (floor, wall, box):
        g.assign_points(pts)
    _, yml = export_map_server(g, tmp_path / "occ")
    m = RosMap(yml)
    obstacles = np.concatenate([wall, box])
    ok = ~m.near_border(obstacles[:, 0], obstacles[:, 1])
    assert (m.at(obstacles[ok, 0], obstacles[ok, 1]) == 100).all()
    # (with rays only rays clear: the floor readings assign nothing, so nothing is free)
    assert not (m.grid == 0).any()
    # a place with no reading is unknown (the patch's corner beyond the wall's end)
    g.assign_points(np.array([[cx + 8.0, cy + 6.0, 0.5]]))
    _, yml = export_map_server(g, tmp_path / "occ2")
    m = RosMap(yml)
    assert (m.at(np.array([cx + 5.0]), np.array([cy + 4.0])) == -1).all()


@pytest.mark.parametrize("shape", [(1, 1), (1, 7), (7, 1), (3, 5), (31, 33), (65, 2)])
def test_write_map_server_odd_sizes_orientation(tmp_path, shape):
    """write_map_server: cell (0, 0) is the bottom-left pixel, rows along +y, any size."""
    from baywindow.io import write_map_server

    rng = np.random.default_rng(shape[0] * 100 + shape[1])
    occ = rng.choice(np.array([-1, 0, 100], dtype=np.int8), size=shape)
    ox, oy, res = -12.34, 56.78, 0.05
    _, yml = write_map_server(occ, res, (ox, oy), tmp_path / "m")
    m = RosMap(yml)
    assert (m.rows, m.cols) == shape
    assert (m.ox, m.oy, m.res) == (ox, oy, res)
    assert np.array_equal(m.grid, occ)
    # a point inside cell (i, j) of the input reads that cell's value
    i, j = shape[0] - 1, shape[1] - 1
    x = ox + (j + 0.5) * res
    y = oy + (i + 0.5) * res
    assert m.at(np.array([x]), np.array([y]))[0] == occ[i, j]
    # the top-left pixel of the image is the last row of the input
    assert m.image[0, 0] == {-1: 205, 0: 254, 100: 0}[int(occ[-1, 0])]


def test_map_server_pixel_values_and_thresholds(tmp_path):
    """254 free, 0 occupied, 205 unknown, and they load so with the YAML's thresholds."""
    from baywindow.io import write_map_server

    occ = np.array([[-1, 0, 100]], dtype=np.int8)
    pgm, yml = write_map_server(occ, 0.1, (0.0, 0.0), tmp_path / "m")
    assert list(read_pgm(pgm)[0]) == [205, 254, 0]
    meta = yaml.safe_load(yml.read_text())
    assert meta["negate"] == 0 and meta["mode"] == "trinary"
    assert meta["origin"][2] == 0.0
    assert meta["image"] == pgm.name  # relative to the YAML, as map_server resolves it
    assert meta["free_thresh"] < (255 - 205) / 255 < meta["occupied_thresh"]


def test_map_server_nothing_known(tmp_path):
    """An empty global map exports as one unknown cell at the origin (its extent)."""
    from baywindow.io import export_map_server

    g = _global(0.1)
    _, yml = export_map_server(g, tmp_path / "empty")
    m = RosMap(yml)
    assert (m.grid == -1).all()
    assert m.at(np.array([0.0]), np.array([0.0]))[0] == -1


def test_map_server_box_far_from_origin(tmp_path):
    """An export over a box: every cell of the box, at the box's place."""
    from baywindow.grids import CellBox
    from baywindow.io import export_map_server

    g = _global(0.1)
    g.assign_points(np.array([[-80.04, 120.33, 0.5], [-79.02, 121.77, 0.0]]))
    box = CellBox.around(-81.0, 119.0, -78.0, 123.0, 0.1)
    _, yml = export_map_server(g, tmp_path / "box", box)
    m = RosMap(yml)
    assert m.ox <= -81.0 + 1e-9 and m.oy <= 119.0 + 1e-9
    assert m.ox + m.cols * 0.1 >= -78.0 - 1e-9 and m.oy + m.rows * 0.1 >= 123.0 - 1e-9
    assert m.at(np.array([-80.04]), np.array([120.33]))[0] == 100
    assert m.at(np.array([-79.02]), np.array([121.77]))[0] == 0
    assert m.at(np.array([-80.5]), np.array([122.5]))[0] == -1


def test_map_server_big_map_in_bands(tmp_path):
    """A map taller than the export's band (many hundreds of rows) is not shifted or
    flipped band by band."""
    from baywindow.io import export_map_server

    g = _global(0.05)
    ys = np.arange(-30.0, 30.0, 0.731) + 0.0123
    pts = np.column_stack([np.full(ys.size, 101.013), ys, np.full(ys.size, 0.6)])
    g.assign_points(pts)
    g.assign_points(np.array([[99.0, -31.0, 0.0], [103.0, 31.0, 0.0]]))
    _, yml = export_map_server(g, tmp_path / "tall")
    m = RosMap(yml)
    assert m.rows > 1000
    assert (m.at(pts[:, 0], pts[:, 1]) == 100).all()
    assert (m.grid == 100).sum() == len(pts)


# ---------------------------------------------------------------- bad paths and values
def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))


def test_map_server_missing_folder_is_a_clear_error(tmp_path):
    from baywindow.io import write_map_server

    with pytest.raises(FileNotFoundError, match="nowhere"):
        write_map_server(np.zeros((2, 2), np.int8), 0.1, (0, 0), tmp_path / "nowhere" / "m")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("res, origin", [(math.nan, (0.0, 0.0)), (0.0, (0.0, 0.0)),
                                         (-0.1, (0.0, 0.0)), (0.1, (math.nan, 0.0)),
                                         (0.1, (0.0, math.inf))])
def test_write_map_server_rejects_bad_resolution_or_origin(tmp_path, res, origin):
    # (was a BUG) write_map_server writes a pair with resolution .nan / 0 / -0.1 or origin .nan/.inf
    # without a word; map_server cannot load it (read_map_server itself rejects it).
    from baywindow.io import write_map_server

    with pytest.raises(ValueError, match=r"resolution|origin"):
        write_map_server(np.zeros((2, 2), np.int8), res, origin, tmp_path / "m")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("occ", [np.full((2, 2), np.nan), np.zeros((0, 3), np.int8),
                                 np.full((2, 2), 101, np.int16), np.full((2, 2), -2, np.int8),
                                 np.full((2, 2), 50.5)],
                         ids=["nan-float", "no-rows", "101", "-2", "non-integer"])
def test_write_map_server_rejects_values_it_does_not_encode(tmp_path, occ):
    # (was a BUG: a float NaN grid was written as unknown (205) silently; an empty (0-row)
    # grid was written as a 3x0 PGM that map_server cannot load.) Nothing is written.
    from baywindow.io import write_map_server

    with pytest.raises(ValueError, match="occupancy"):
        write_map_server(occ, 0.1, (0.0, 0.0), tmp_path / "m")
    assert list(tmp_path.iterdir()) == []


def test_write_map_server_thresholds_percentages_as_map_saver_does(tmp_path):
    # (was a BUG: 50 and 99, a ROS OccupancyGrid's percentages, were written as unknown; ROS
    # map_saver writes 99 as occupied.) map_saver's trinary rule with the pair's own
    # thresholds (occupied from 65 %, free up to 10 %), so that reading the pair with those
    # thresholds gives back the classes written.
    from baywindow.io import write_map_server

    occ = np.array([[-1, 0, 10, 11, 50], [64, 65, 99, 100, 0]], dtype=np.int8)
    pgm, yml = write_map_server(occ, 0.1, (0.0, 0.0), tmp_path / "m")
    img = read_pgm(pgm)[::-1]  # back to rows along +y
    assert img.tolist() == [[205, 254, 254, 205, 205], [205, 0, 0, 0, 254]]
    meta = yaml.safe_load(yml.read_text())
    p = (255 - img) / 255.0
    assert ((p > meta["occupied_thresh"]) == (occ >= 65)).all()
    assert ((p < meta["free_thresh"]) == ((occ >= 0) & (occ <= 10))).all()


def test_map_server_stem_with_a_dot_keeps_its_name(tmp_path):
    # (was a BUG) the stem "office.2026-12-25" writes office.pgm/office.yaml (with_suffix replaces
    # ".2026-12-25"), overwriting another day's map: save_map guards against exactly this.
    from baywindow.io import write_map_server

    occ = np.zeros((2, 2), np.int8)
    write_map_server(occ, 0.1, (0, 0), tmp_path / "office.2026-12-24")
    _pgm, _yml = write_map_server(occ, 0.1, (0, 0), tmp_path / "office.2026-12-25")
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "office.2026-12-24.pgm", "office.2026-12-24.yaml",
        "office.2026-12-25.pgm", "office.2026-12-25.yaml"]


@pytest.mark.parametrize("blocked", ["pgm", "yaml"])
def test_map_server_failed_write_leaves_no_partial_files(tmp_path, blocked):
    # (was a BUG) when the YAML cannot be written (here a folder m.yaml) the new PGM is already in
    # place: half a pair. (Found too, fixed on outsider-files: a target that could not be
    # replaced left m.<ext>.tmp behind.)
    from baywindow.io import write_map_server

    (tmp_path / f"m.{blocked}").mkdir()
    with pytest.raises(OSError):
        write_map_server(np.zeros((2, 2), np.int8), 0.1, (0, 0), tmp_path / "m")
    assert _leftovers(tmp_path) == []
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"m.{blocked}"]


# ---------------------------------------------------------------- reading a pair back
def _pair(folder: Path, name: str, header: bytes, pixels, **meta_extra) -> Path:
    (folder / f"{name}.pgm").write_bytes(header + bytes(pixels))
    meta = {"image": f"{name}.pgm", "resolution": 0.1, "origin": [-0.05, -0.05, 0.0],
            "negate": 0, "occupied_thresh": 0.65, "free_thresh": 0.196}
    meta.update(meta_extra)
    (folder / f"{name}.yaml").write_text(yaml.safe_dump(meta))
    return folder / f"{name}.yaml"


def test_read_map_server_takes_a_pgm_with_a_comment(tmp_path):
    # (was a BUG) a PGM with a header comment (GIMP writes "# CREATOR: GIMP PNM Filter ...", the
    # Netpbm spec allows it, map_server reads it) is "bad PGM header" to read_map_server.
    from baywindow.io import read_map_server

    px = [0, 254, 205, 254, 0, 254]
    plain = read_map_server(_pair(tmp_path, "plain", b"P5\n3 2\n255\n", px))
    gimp = read_map_server(_pair(tmp_path, "gimp",
                                 b"P5\n# CREATOR: GIMP PNM Filter Version 1.1\n3 2\n255\n", px))
    assert np.array_equal(gimp.layer("floor_mm"), plain.layer("floor_mm"))


@pytest.mark.parametrize("first", [32, 10, 9, 13])
def test_read_map_server_first_pixel_of_whitespace_value(tmp_path, first):
    # (was a BUG) read_map_server splits the header with bytes.split(maxsplit=4), which eats every
    # whitespace byte after maxval, not one: a map whose first pixels are 9, 10, 13 or 32
    # (gray values a scale-mode or hand-edited map holds) is "truncated" (or shifted).
    from baywindow.io import read_map_server

    px = [first, 254, 205, 254, 0, 254]  # top row first
    g = read_map_server(_pair(tmp_path, "m", b"P5\n3 2\n255\n", px))
    f = g.layer("floor_mm")[::-1]  # top row first
    assert f[0, 0] > 100 and f[1, 1] > 100  # p = (255 - v) / 255 > 0.65: occupied


def test_read_map_server_rotated_origin_is_not_silently_ignored(tmp_path):
    # (was a BUG) an origin yaw (nav2 map YAML origin [x, y, yaw]) is dropped without a word: a map
    # rotated 90 degrees loads unrotated. It should be refused (or applied).
    from baywindow.io import MapServerError, read_map_server

    y = _pair(tmp_path, "m", b"P5\n3 2\n255\n", [0, 254, 205, 254, 0, 254],
              origin=[-0.05, -0.05, 1.5707963])
    with pytest.raises(MapServerError, match=r"yaw|rotat|origin"):
        read_map_server(y)


def test_export_read_back_export_is_the_same_pair(tmp_path):
    """export → read_map_server → export gives the same image and YAML (clearing: window),
    far from the origin."""
    from baywindow.config import GlobalMapConfig
    from baywindow.io import export_map_server, read_map_server

    rng = np.random.default_rng(11)
    floor, wall, box, _ = _scene_points(rng, -97.77, 143.21, 0.1)
    g = _global(0.1)
    for pts in (floor, wall, box):
        g.assign_points(pts)
    pgm1, yml1 = export_map_server(g, tmp_path / "a")
    back = read_map_server(yml1, GlobalMapConfig(map_resolution=0.5, clearing="window"))
    assert back.resolution == 0.1
    pgm2, yml2 = export_map_server(back, tmp_path / "b")
    assert pgm1.read_bytes() == pgm2.read_bytes()
    m1, m2 = yaml.safe_load(yml1.read_text()), yaml.safe_load(yml2.read_text())
    m1.pop("image"), m2.pop("image")
    assert m1 == m2


# ====================================================================== the simulated scene
X0, Y0, YAW = -123.37, 77.71, 0.6  # the robot stands here, 145 m from the origin
_C, _S = math.cos(YAW), math.sin(YAW)
_AX, _AY = X0 + 3.0 * _C, Y0 + 3.0 * _S   # 3 m ahead of it
WALL = (_AX + 1.0, _AY - 3.0, 0.0, _AX + 1.2, _AY + 3.0, 2.0)
BOX = (_AX - 0.5, _AY + 0.4, 0.0, _AX - 0.1, _AY + 0.8, 0.8)


def _near_solid(x, y, margin):
    out = np.zeros(np.shape(x), dtype=bool)
    for x0, y0, _, x1, y1, _ in (WALL, BOX):
        out |= (x > x0 - margin) & (x < x1 + margin) & (y > y0 - margin) & (y < y1 + margin)
    return out


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    """The office robot standing 7 s at (X0, Y0, YAW) before a wall and a box; its maps saved
    and exported through the CLI as a user would."""
    from baywindow import Config, Mapper
    from baywindow.geometry import Pose2D
    from baywindow.io import save_map
    from baywindow.sim import Path as SimPath
    from baywindow.sim import Scene, Simulation

    d = tmp_path_factory.mktemp("sim")
    config = Config.from_yaml(OFFICE)
    scene = Scene(np.array([WALL, BOX]), name="outsider files: wall and box")
    s = Simulation(scene, config, SimPath(start=Pose2D(X0, Y0, YAW), wait=7.0))
    mapper = Mapper(config)
    for f in s.frames():
        mapper.process(f.scan, f.motor_angles, f.odom_first, f.odom_last)
    save_map(mapper.global_map, d / "global_map.npz")
    save_map(mapper.local, d / "local_map.npz")
    return mapper, d, config


def _cli(*args, cwd=None):
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT / "src")
    return subprocess.run([sys.executable, "-m", "baywindow.cli", *map(str, args)],
                          capture_output=True, text=True, env=env, cwd=cwd, timeout=120)


@pytest.fixture(scope="module")
def exported(sim):
    _mapper, d, _ = sim
    r = _cli("export", d / "global_map.npz", "--pcd", d / "g.pcd", "--ply", d / "g.ply",
             "--map-server", d / "g_occ")
    assert r.returncode == 0, r.stderr
    r2 = _cli("export", d / "local_map.npz", "--pcd", d / "l.pcd", "--ply", d / "l.ply")
    assert r2.returncode == 0, r2.stderr
    return d


def test_sim_map_server_against_the_scene(sim, exported):
    """The CLI's map-server export of the simulated map: occupied cells lie on the wall and the
    box (within a cell), the box's near face and the wall's face are there, behind the wall
    nothing is free, and the picture is not mirrored."""
    m = RosMap(exported / "g_occ.yaml")
    res = m.res
    r, c = np.nonzero(m.grid == 100)
    x, y = m.centres(r, c)
    assert len(x) > 20
    # within a cell and a half: the bay window's 10 cm cells, then the global map's
    assert _near_solid(x, y, 1.5 * res).all(), "an occupied cell far from any solid"
    # the wall's face (x = WALL x0) is occupied along the robot's view, the box's -x face too
    wy = np.linspace(_AY - 1.0, _AY + 0.3, 8)
    hits = np.max([m.at(np.full(wy.size, WALL[0] + k * res), wy) for k in (-1, -0.5, 0.3)],
                  axis=0)
    assert (hits == 100).mean() >= 0.5, hits
    by = np.linspace(BOX[1] + 0.1, BOX[4] - 0.1, 3)
    assert np.any([m.at(np.full(by.size, BOX[0] + k * res), by) == 100 for k in (-1, -0.5, 0.3)])
    # mirror image of the box about the image's centre row is not occupied
    mid = m.oy + 0.5 * m.rows * res
    mirror_y = 2 * mid - 0.5 * (BOX[1] + BOX[4])
    if not _near_solid(np.array([BOX[0] + 0.05]), np.array([mirror_y]), 0.3)[0]:
        assert m.at(np.array([BOX[0] + 0.05]), np.array([mirror_y]))[0] != 100
    # free cells are not inside a solid; behind the wall nothing is free
    r, c = np.nonzero(m.grid == 0)
    x, y = m.centres(r, c)
    assert not _near_solid(x, y, -0.5 * res).any()
    assert not ((x > WALL[3] + res) & (y > WALL[1]) & (y < WALL[4])).any()
    # the floor between the robot and the box is free
    assert m.at(np.array([X0 + 1.2 * _C]), np.array([Y0 + 1.2 * _S]))[0] == 0


def test_sim_export_matches_library_occupancy(sim, exported):
    """The exported pair loads to exactly the map's own occupancy over its extent."""
    mapper, _, _ = sim
    g = mapper.global_map
    m = RosMap(exported / "g_occ.yaml")
    ext = g.extent
    assert (m.rows, m.cols) == ext.shape
    assert m.ox == pytest.approx(ext.x0 - 0.5 * g.resolution, abs=1e-9)
    assert m.oy == pytest.approx(ext.y0 - 0.5 * g.resolution, abs=1e-9)
    assert np.array_equal(m.grid, g.occupancy())


def test_cli_export_box_and_bad_target(sim, tmp_path):
    """--box XMIN YMIN XMAX YMAX covers that box; a missing folder is a one-line error."""
    _, d, _ = sim
    r = _cli("export", d / "global_map.npz", "--map-server", tmp_path / "b",
             "--box", X0 - 1, Y0 - 2, X0 + 5, Y0 + 4)
    assert r.returncode == 0, r.stderr
    m = RosMap(tmp_path / "b.yaml")
    assert m.ox <= X0 - 1 + 1e-9 and m.oy <= Y0 - 2 + 1e-9
    assert m.ox + m.cols * m.res >= X0 + 5 - 1e-9 and m.oy + m.rows * m.res >= Y0 + 4 - 1e-9
    assert m.at(np.array([X0 + 1.2 * _C]), np.array([Y0 + 1.2 * _S]))[0] == 0
    r = _cli("export", d / "global_map.npz", "--map-server", tmp_path / "no" / "b")
    assert r.returncode != 0
    assert "Traceback" not in r.stderr and str(tmp_path / "no") in r.stderr, r.stderr
    r = _cli("export", d / "local_map.npz", "--map-server", tmp_path / "loc")
    assert r.returncode != 0 and "Traceback" not in r.stderr, r.stderr
    assert not list(tmp_path.glob("loc*"))


# ====================================================================== point clouds
def test_global_pcd_and_ply_are_the_cells_in_map(sim, exported):
    """global map clouds: one point per known floor cell, at its centre in map, z = floor
    height (above the floor), value = the same; PCD and PLY agree with each other."""
    mapper, _, _ = sim
    g = mapper.global_map
    header, pcd = read_pcd(exported / "g.pcd")
    assert header["FIELDS"][:3] == ["x", "y", "z"]
    assert header["DATA"] == ["binary"]
    fmt, _, ply = read_ply(exported / "g.ply")
    assert fmt == "binary_little_endian"
    v = ply["vertex"]
    assert len(v) == len(pcd)
    for k in ("x", "y", "z"):
        assert np.array_equal(v[k], pcd[k])
    # against the map's own floor layer, read independently of map_points
    floor = g.floor
    ext = g.extent
    rr, cc = np.nonzero(np.isfinite(floor))
    assert len(pcd) >= len(rr)  # floor cells (and the ceiling's, if the CLI writes both)
    res = g.resolution
    cells = {(int(round((ext.y0 + i * res) * 100)), int(round((ext.x0 + j * res) * 100))):
             float(floor[i, j]) for i, j in zip(rr, cc, strict=False)}
    got = {}
    for x, y, z in zip(pcd["x"], pcd["y"], pcd["z"], strict=False):
        got[(int(round(float(y) * 100)), int(round(float(x) * 100)))] = float(z)
    assert set(cells) <= set(got)
    for k, z in cells.items():
        assert got[k] == pytest.approx(z, abs=1e-5)
    # points lie on the scene: z ≈ 0 on the floor, in the solids' footprints above it
    x, y, z = (pcd[k].astype(np.float64) for k in ("x", "y", "z"))
    high = z > 0.1
    assert high.any()
    assert _near_solid(x[high], y[high], 1.5 * res).all()
    # float32 at 145 m from the origin: within a millimetre of the cell centre
    assert np.abs(x / res - np.round(x / res)).max() * res < 1e-3


def test_local_pcd_is_in_base_link_and_lands_on_the_scene(sim, exported):
    """The bay window's cloud is in base_link (its docstring): moved by the robot's pose and
    its height above the floor, its points lie on the floor, the wall or the box."""
    _mapper, _, config = sim
    header, pcd = read_pcd(exported / "l.pcd")
    _fmt, _, ply = read_ply(exported / "l.ply")
    assert len(pcd) == len(ply["vertex"]) > 100
    x, y, z = (pcd[k].astype(np.float64) for k in ("x", "y", "z"))
    # base_link points → map, z above the floor
    mx = X0 + _C * x - _S * y
    my = Y0 + _S * x + _C * y
    mz = z + config.global_map.base_height
    d = np.abs(mz)
    for x0, y0, z0, x1, y1, z1 in (WALL, BOX):
        lo, hi = np.array([x0, y0, z0]), np.array([x1, y1, z1])
        q = np.column_stack([mx, my, mz])
        outside = np.maximum(np.maximum(lo - q, q - hi), 0.0)
        inside = np.minimum(q - lo, hi - q).min(axis=1)
        dbox = np.where((outside == 0).all(axis=1), -inside, np.linalg.norm(outside, axis=1))
        d = np.minimum(d, np.abs(dbox))
    res = config.local_map.map_resolution
    assert np.median(d) < 0.25 * res
    assert np.quantile(d, 0.95) < 1.0 * res
    # the header says where the cloud was taken? (VIEWPOINT: identity = base_link itself)
    assert [float(v) for v in header["VIEWPOINT"]] == [0, 0, 0, 1, 0, 0, 0]


def test_ply_read_by_plyfile(sim, exported):
    """An independent reader (plyfile, if installed) gets the same vertices."""
    plyfile = pytest.importorskip("plyfile")
    for name in ("g.ply", "l.ply"):
        ply = plyfile.PlyData.read(str(exported / name))
        v = ply["vertex"]
        _, _, mine = read_ply(exported / name)
        for k in ("x", "y", "z"):
            assert np.array_equal(np.asarray(v[k]), mine["vertex"][k])
        assert not ply.text and ply.byte_order == "<"


def test_pcd_ply_header_consistency_random(tmp_path):
    """write_pcd / write_ply of random points: the spec's header arithmetic, little-endian,
    float32 of the input."""
    from baywindow.io import write_pcd, write_ply

    rng = np.random.default_rng(3)
    for n in (0, 1, 7, 1000):
        pts = rng.normal(0, 100, (n, 3))
        vals = rng.normal(0, 1, n)
        h, data = read_pcd(write_pcd(tmp_path / f"p{n}.pcd", pts, vals, field="intensity"))
        assert h["FIELDS"] == ["x", "y", "z", "intensity"]
        assert int(h["WIDTH"][0]) == int(h["POINTS"][0]) == n and h["HEIGHT"] == ["1"]
        for i, k in enumerate("xyz"):
            assert np.array_equal(data[k], pts[:, i].astype(np.float32))
        assert np.array_equal(data["intensity"], vals.astype(np.float32))
        _fmt, _, el = read_ply(write_ply(tmp_path / f"p{n}.ply", pts, vals, field="intensity"))
        v = el["vertex"]
        assert v.dtype.names == ("x", "y", "z", "intensity")
        assert np.array_equal(v["intensity"], vals.astype(np.float32))
        assert np.array_equal(v["y"], pts[:, 1].astype(np.float32))


@pytest.mark.parametrize("field", ["x", "a b", "", "v\nDATA ascii"])
def test_pcd_rejects_field_names_that_break_the_header(tmp_path, field):
    # (was a BUG) write_pcd / write_ply take any field name: "x" duplicates a field, "a b" makes
    # FIELDS five names for four SIZEs, "" an empty name, a newline injects header lines.
    from baywindow.io import write_pcd, write_ply

    with pytest.raises(ValueError):
        write_pcd(tmp_path / "f.pcd", np.zeros((1, 3)), np.zeros(1), field=field)
    with pytest.raises(ValueError):
        write_ply(tmp_path / "f.ply", np.zeros((1, 3)), np.zeros(1), field=field)


def test_pointcloud_bad_input_and_path(tmp_path):
    from baywindow.io import write_pcd

    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        write_pcd(tmp_path / "a.pcd", np.zeros((4, 2)), np.zeros(4))
    with pytest.raises(FileNotFoundError, match="nowhere"):
        write_pcd(tmp_path / "nowhere" / "a.pcd", np.zeros((1, 3)), np.zeros(1))
    assert list(tmp_path.iterdir()) == []


def test_pointcloud_failed_write_leaves_no_tmp(tmp_path):
    # (was a BUG) a target that cannot be replaced (a folder named a.pcd)
    # left a.pcd.tmp behind.
    from baywindow.io import write_pcd

    (tmp_path / "a.pcd").mkdir()
    with pytest.raises(OSError):
        write_pcd(tmp_path / "a.pcd", np.zeros((1, 3)), np.zeros(1))
    assert _leftovers(tmp_path) == []


def test_omni_pcd_in_map(tmp_path):
    """The omni map's cloud: its cells in map, z above the floor, value = z."""
    from baywindow import Config
    from baywindow.geometry import Pose2D
    from baywindow.grids import OmniMap
    from baywindow.io import map_points, write_pcd

    cfg = Config()
    om = OmniMap(cfg.local_map, cfg.global_map)
    pose = Pose2D(-55.5, 66.6, 1.0)
    rng = np.random.default_rng(5)
    # a dense patch of points 1 m ahead of the robot (base_link), 0.3 m above base_link
    p = np.column_stack([rng.uniform(0.9, 1.1, 400), rng.uniform(-0.1, 0.1, 400),
                         np.full(400, 0.3)])
    assert om.insert(p, pose) > 0
    pts, vals = map_points(om, "floor")
    _h, data = read_pcd(write_pcd(tmp_path / "o.pcd", pts, vals))
    x, y, z = (data[k].astype(np.float64) for k in "xyz")
    ax, ay = pose.x + math.cos(pose.yaw) * 1.0, pose.y + math.sin(pose.yaw) * 1.0
    res = cfg.local_map.map_resolution
    assert np.hypot(x - ax, y - ay).max() < 0.15 + res
    assert np.allclose(z, 0.3 + cfg.global_map.base_height, atol=1e-3)
    assert np.array_equal(data["elevation"], z.astype(np.float32))


# ====================================================================== map files
@pytest.fixture(scope="module")
def maps(sim):
    """A global map, a bay window and an omni map (moved, so its ring buffer is offset)."""
    from baywindow import Config
    from baywindow.geometry import Pose2D
    from baywindow.grids import OmniMap

    mapper, _, _ = sim
    cfg = Config()
    om = OmniMap(cfg.local_map, cfg.global_map)
    rng = np.random.default_rng(9)
    for k, pose in enumerate([Pose2D(-10.0, 3.0, 0.2), Pose2D(-9.37, 3.81, 0.9)]):
        p = np.column_stack([rng.uniform(0.5, 1.2, 300), rng.uniform(-0.3, 0.3, 300),
                             np.full(300, 0.2 + 0.1 * k)])
        om.insert(p, pose)
    return {"global": mapper.global_map, "bay_window": mapper.local, "omni": om}


@pytest.mark.parametrize("kind", ["global", "bay_window", "omni"])
def test_map_file_round_trip(tmp_path, maps, kind):
    from baywindow.io import load_map, maps_equal, save_map

    m = maps[kind]
    p = save_map(m, tmp_path / "m.npz")
    back = load_map(p)
    assert type(back) is type(m) and maps_equal(back, m)
    assert back.get_state() == m.get_state()
    # and what a user reads: the layers and the points
    assert np.array_equal(np.asarray(back.to_points()), np.asarray(m.to_points()))
    if kind == "global":
        assert np.array_equal(back.occupancy(), m.occupancy())
        assert back.extent == m.extent
    # a second save of the loaded map is the same file content
    p2 = save_map(back, tmp_path / "m2.npz")
    assert maps_equal(load_map(p2), m)


def test_map_file_is_an_ordinary_npz(tmp_path, maps):
    """The file is a zip of .npy members with a JSON 'meta' (as the module says)."""
    import json

    from baywindow.io import save_map

    p = save_map(maps["global"], tmp_path / "g")
    assert p.name == "g.npz"
    with zipfile.ZipFile(p) as z:
        names = z.namelist()
        assert "meta.npy" in names
        assert z.testzip() is None
    with np.load(p, allow_pickle=False) as npz:
        meta = json.loads(str(npz["meta"]))
    assert meta["format"] == "baywindow-map" and meta["version"] == 3 and meta["kind"] == "global"


def _damaged(tmp_path, good: Path, how: str) -> Path:
    raw = good.read_bytes()
    p = tmp_path / f"bad_{how}.npz"
    if how == "truncated":
        p.write_bytes(raw[: len(raw) // 2])
    elif how == "truncated_tail":
        p.write_bytes(raw[:-10])
    elif how == "empty":
        p.write_bytes(b"")
    elif how == "text":
        p.write_text("hello, I am not a map\n")
    elif how == "directory":
        p.mkdir()
    elif how == "missing":
        pass
    elif how == "plain_npz":
        np.savez(p, a=np.zeros(3))
    elif how == "pickle":
        np.save(p.with_suffix(".npy"), np.array([{"a": 1}], dtype=object), allow_pickle=True)
        p.with_suffix(".npy").rename(p)
    else:
        raise AssertionError(how)
    return p


@pytest.mark.parametrize("how", ["truncated", "truncated_tail", "empty", "text", "directory",
                                 "missing", "plain_npz", "pickle"])
def test_map_file_damaged_is_a_map_file_error(tmp_path, maps, how):
    from baywindow.io import MapFileError, load_map, save_map

    good = save_map(maps["global"], tmp_path / "good.npz")
    p = _damaged(tmp_path, good, how)
    with pytest.raises(MapFileError) as ei:
        load_map(p)
    assert str(p) in str(ei.value)


def _rewrite_meta(tmp_path, good: Path, change) -> Path:
    """A copy of ``good`` with its metadata JSON changed by ``change(meta)``."""
    import json

    with np.load(good, allow_pickle=False) as npz:
        data = {k: npz[k] for k in npz.files}
    meta = json.loads(str(data.pop("meta")))
    change(meta)
    p = tmp_path / "changed.npz"
    np.savez_compressed(p, meta=np.array(json.dumps(meta)), **data)
    return p


@pytest.mark.parametrize("change, words", [
    (lambda m: m.update(version=4), "version"),
    (lambda m: m.update(version=1), "version"),
    (lambda m: m.update(version="3"), "version"),
    (lambda m: m.update(format="other-map"), "format"),
    (lambda m: m.update(kind="octree"), "octree"),
    (lambda m: m.update(kind=None), "kind"),
    (lambda m: m.update(kind="omni"), "omni|kind|state"),
    (lambda m: m["config"]["global_map"].update(map_resolution=-1.0), "map_resolution"),
    (lambda m: m["scalars"].update(tile=16), "tile"),
], ids=["v4", "v1", "v-str", "format", "kind-unknown", "kind-none", "kind-other", "config",
        "scalar"])
def test_map_file_foreign_metadata(tmp_path, maps, change, words):
    from baywindow.io import MapFileError, load_map, save_map

    good = save_map(maps["global"], tmp_path / "good.npz")
    p = _rewrite_meta(tmp_path, good, change)
    with pytest.raises(MapFileError, match=words) as ei:
        load_map(p)
    assert str(p) in str(ei.value)


@pytest.mark.parametrize("which", ["small", "sim"])
def test_map_file_every_flipped_byte(tmp_path, maps, which):
    # (was a BUG) of the single-byte flips of a small global map file, ~30 % raised zlib.error,
    # NotImplementedError ("zip file version") or tokenize.TokenError from deep inside
    # zipfile/numpy instead of MapFileError.
    # (was a BUG) a flip in the zip's central directory of a map with hits (the simulated one) can
    # hide the last member, hit_tiles.npy; it is optional, so the map loads without its hits,
    # silently different (3 occupancy cells of 1107 in a demo map).
    from baywindow.io import MapFileError, load_map, maps_equal, save_map

    if which == "small":
        g = _global(0.1)
        rng = np.random.default_rng(0)
        g.assign_points(np.column_stack([rng.uniform(-3, 3, 200), rng.uniform(-3, 3, 200),
                                         rng.uniform(0, 0.5, 200)]))
    else:
        g = maps["global"]
    good = save_map(g, tmp_path / "g.npz")
    raw = good.read_bytes()
    cd = raw.rfind(b"PK\x05\x06")  # the central directory and its end: every byte
    cd_off = int.from_bytes(raw[cd + 16:cd + 20], "little")
    step = 3 if which == "small" else 11
    positions = sorted(set(range(0, cd_off, step)) | set(range(cd_off, len(raw))))
    escaped = {}
    wrong = []
    p = tmp_path / "flip.npz"
    for pos in positions:
        b = bytearray(raw)
        b[pos] ^= 0xFF
        p.write_bytes(bytes(b))
        try:
            m = load_map(p)
        except MapFileError:
            continue
        except Exception as exc:
            escaped.setdefault(type(exc).__name__, pos)
            continue
        if not maps_equal(m, g):
            wrong.append(pos)
    assert wrong == [], f"flips at {wrong[:10]} load as a different map"
    assert escaped == {}, f"first byte position of each escaping exception: {escaped}"


def test_save_is_atomic_when_writing_fails(tmp_path, maps, monkeypatch):
    """A save that fails half-way (disk full) leaves the good file as it was, and no temp."""
    from baywindow.io import load_map, maps_equal, save_map

    good = save_map(maps["global"], tmp_path / "m.npz")
    before = good.read_bytes()

    def half_then_fail(fh, **arrays):
        fh.write(b"PK\x03\x04 half a file")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(np, "savez_compressed", half_then_fail)
    with pytest.raises(OSError, match="No space"):
        save_map(maps["bay_window"], tmp_path / "m.npz")
    monkeypatch.undo()
    assert good.read_bytes() == before
    assert maps_equal(load_map(good), maps["global"])
    assert _leftovers(tmp_path) == []


def test_save_map_bad_targets(tmp_path, maps):
    from baywindow.io import save_map

    with pytest.raises(OSError) as ei:
        save_map(maps["omni"], tmp_path / "nowhere" / "m.npz")
    assert "nowhere" in str(ei.value)
    (tmp_path / "d.npz").mkdir()
    with pytest.raises(OSError):
        save_map(maps["omni"], tmp_path / "d.npz")
    assert _leftovers(tmp_path) == []
    with pytest.raises(TypeError, match="map"):
        save_map(np.zeros(3), tmp_path / "x.npz")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.npz"]
    # a dated name keeps its date
    p = save_map(maps["omni"], tmp_path / "office.2026-12-25")
    assert p.name == "office.2026-12-25.npz"


def test_cli_export_damaged_map_file(tmp_path, maps):
    """The CLI on a damaged map file: a one-line error naming the file, no traceback."""
    from baywindow.io import save_map

    good = save_map(maps["global"], tmp_path / "good.npz")
    p = _damaged(tmp_path, good, "truncated")
    r = _cli("export", p, "--pcd", tmp_path / "x.pcd")
    assert r.returncode != 0
    assert "Traceback" not in r.stderr and str(p) in r.stderr, r.stderr
    assert not (tmp_path / "x.pcd").exists()


# ====================================================================== pictures
def test_pictures_are_png_of_sensible_size(sim, tmp_path):
    """plot_local / plot_global (the demo's and replay's local.png, global.png): real PNGs,
    non-empty, a few hundred pixels a side."""
    pytest.importorskip("matplotlib")
    import struct

    from baywindow.io import plot

    mapper, _, _ = sim
    paths = [plot.plot_local(mapper.local, tmp_path / "local.png", title="local"),
             plot.plot_global(mapper.global_map, tmp_path / "global.png", pose=mapper.pose,
                              title="global")]
    for p in paths:
        p = Path(p)
        raw = p.read_bytes()
        assert raw[:8] == b"\x89PNG\r\n\x1a\n"
        assert raw[12:16] == b"IHDR"
        w, h = struct.unpack(">II", raw[16:24])
        assert 200 <= w <= 5000 and 200 <= h <= 5000, (p, w, h)
        assert raw.rstrip(b"\x00")[-8:-4] == b"IEND"
        assert len(raw) > 5000


def test_read_map_server_modes(tmp_path):
    """``mode: raw`` pixels are percentages (above 100 unknown); ``scale`` classifies free
    and occupied as ``trinary`` does; any other mode is refused, naming it."""
    from baywindow.io import MapServerError, read_map_server

    px = [100, 0, 255, 66, 9, 50]  # top row first
    g = read_map_server(_pair(tmp_path, "raw", b"P5\n3 2\n255\n", px, mode="raw"))
    f = g.layer("floor_mm")[::-1]
    assert f[0, 0] > 100 and f[1, 0] > 100  # 100 %, 66 %: occupied
    assert f[0, 1] == 0 and f[1, 1] == 0  # 0 %, 9 %: free
    # 255 (no value) and 50 %: unknown, so the known extent ends before the third column
    assert f.shape == (2, 2)
    px = [0, 254, 205, 254, 0, 128]
    a = read_map_server(_pair(tmp_path, "tri", b"P5\n3 2\n255\n", px)).layer("floor_mm")
    b = read_map_server(_pair(tmp_path, "sc", b"P5\n3 2\n255\n", px, mode="scale"))
    assert np.array_equal(a, b.layer("floor_mm"))
    with pytest.raises(MapServerError, match="mode 'fancy'"):
        read_map_server(_pair(tmp_path, "bad", b"P5\n3 2\n255\n", px, mode="fancy"))


def test_map_server_pair_is_whole_when_the_yaml_write_fails(tmp_path, monkeypatch):
    """A YAML that fails while it is written (a full disk) leaves the old pair as it was,
    both files, and no temporary file: the new PGM is put in place only once both are
    written."""
    from baywindow.io import write_map_server

    old = np.full((2, 3), 100, np.int8)
    pgm, yml = write_map_server(old, 0.1, (0.0, 0.0), tmp_path / "m")
    before = (pgm.read_bytes(), yml.read_bytes())
    real = Path.write_bytes

    def full_disk(self, data):
        if self.name.endswith(".yaml.tmp"):
            raise OSError(28, "No space left on device")
        return real(self, data)

    monkeypatch.setattr(Path, "write_bytes", full_disk)
    with pytest.raises(OSError, match="No space"):
        write_map_server(np.zeros((4, 4), np.int8), 0.2, (1.0, 1.0), tmp_path / "m")
    monkeypatch.undo()
    assert (pgm.read_bytes(), yml.read_bytes()) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.pgm", "m.yaml"]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_bounded_map_exports_within_its_bound(tmp_path, seed):
    """A map with a configured bound (``width``, ``length``) keeps only the cells whose centre
    lies within it: the scene placed across the bound's +x edge exports an image inside the
    bound, the readings beyond are counted in ``outside`` and appear nowhere, and those inside
    read as they are."""
    import warnings

    from baywindow.io import export_map_server

    res = 0.1
    rng = np.random.default_rng(seed)
    width, length = 8.0, 6.0
    # the scene's patch runs x in [cx - 3, cx + 3]: with cx = 2.5 + u the bound's +x edge
    # (x = 4) cuts through it, and its wall (x >= cx + 2.03) lies wholly beyond
    cx, cy = 2.5 + rng.uniform(0, res), rng.uniform(-0.5, 0.5)
    floor, wall, box, _ = _scene_points(rng, cx, cy, res)
    floor, wall, box = (p[~_on_border(p, res)] for p in (floor, wall, box))
    g = _global(res, width=width, length=length)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the once-only warning about readings beyond
        for pts in (floor, wall, box):
            g.assign_points(pts)
    beyond = np.concatenate([floor, wall, box])
    cells = np.floor(beyond[:, :2] / res + 0.5) * res  # their cells' centres
    outside = ((np.abs(cells[:, 0]) > width / 2 + 1e-9)
               | (np.abs(cells[:, 1]) > length / 2 + 1e-9))
    assert outside.any() and g.outside == int(outside.sum())
    _, yml = export_map_server(g, tmp_path / "occ")
    m = RosMap(yml)
    # the image lies within the bound, to the half cell the cell centres allow
    assert m.ox >= -width / 2 - res and m.ox + m.cols * res <= width / 2 + res + 1e-9
    assert m.oy >= -length / 2 - res and m.oy + m.rows * res <= length / 2 + res + 1e-9
    assert (m.at(wall[:, 0], wall[:, 1]) == -2).all(), "a wall beyond the bound was kept"
    inside_box = box[~outside[len(floor) + len(wall):]]
    assert len(inside_box) and (m.at(inside_box[:, 0], inside_box[:, 1]) == 100).all()
    inside_floor = floor[~outside[:len(floor)]]
    on_box = m.at(inside_floor[:, 0], inside_floor[:, 1]) == 100
    assert (m.at(inside_floor[~on_box, 0], inside_floor[~on_box, 1]) == 0).all()


def test_read_map_server_image_paths_and_bad_headers(tmp_path):
    """(Session 15's review.) The YAML's image path may be absolute or in a subfolder, as
    the map server takes it; a PGM of negative size or a maxval other than 255 is a
    MapServerError that says so, not a numpy error or 'truncated'."""
    from baywindow.io import MapServerError, read_map_server

    px = bytes([0, 254, 205, 254, 0, 254])
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "m.pgm").write_bytes(b"P5\n3 2\n255\n" + px)
    base = {"resolution": 0.1, "origin": [-0.05, -0.05, 0.0], "negate": 0,
            "occupied_thresh": 0.65, "free_thresh": 0.196}
    for i, image in enumerate(("sub/m.pgm", str(tmp_path / "sub" / "m.pgm"))):
        y = tmp_path / f"m{i}.yaml"
        y.write_text(yaml.safe_dump({**base, "image": image}))
        assert (read_map_server(y).layer("floor_mm")[::-1][0, 0]) > 100
    for header, match in ((b"P5\n-3 -2\n255\n", "size"), (b"P5\n3 2\n100\n", "maxval 100")):
        (tmp_path / "bad.pgm").write_bytes(header + px)
        y = tmp_path / "bad.yaml"
        y.write_text(yaml.safe_dump({**base, "image": "bad.pgm"}))
        with pytest.raises(MapServerError, match=match):
            read_map_server(y)


def test_read_map_server_raw_thresholds_are_the_writers(tmp_path):
    """Raw percentages at the thresholds read as write_map_server wrote them: 65 occupied,
    10 free (map_saver's inclusive rule), with the pair's own thresholds."""
    from baywindow.io import read_map_server

    px = [65, 10, 64, 11]  # top row first
    y = _pair(tmp_path, "r", b"P5\n2 2\n255\n", px, mode="raw", occupied_thresh=0.65,
              free_thresh=0.1)
    f = read_map_server(y).layer("floor_mm")[::-1]
    assert f[0, 0] > 100 and f[0, 1] == 0  # 65 %: occupied, 10 %: free
    assert f.shape == (1, 2)  # 64 % and 11 %: unknown, the bottom row outside the known extent
