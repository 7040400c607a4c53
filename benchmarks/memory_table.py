"""Memory of the maps per resolution, beside tables 4 and 5 of the dissertation.

Run: ``python benchmarks/memory_table.py``. The dissertation's figures are in KB; they are
compared here as 1000 bytes (the smaller reading, so the comparison does not favour us).
"""

from __future__ import annotations

from baywindow import GlobalElevationMap, GlobalMapConfig, LocalMapConfig, SlidingBayWindowMap
from baywindow.grids.tiles import TILE

# dissertation table 4: local map, 3 m × 3 m panes (transform / approximation method), KB
TABLE4 = {0.2: (16, 10.2, 6.93), 0.1: (31, 35.58, 23.85), 0.05: (61, 135.18, 90.09),
          0.025: (121, 540.66, 368.64)}
# dissertation table 5: global map, 20 m × 20 m, KB
TABLE5 = {0.4: (51, 21.18), 0.2: (101, 81.98), 0.1: (201, 356.36), 0.05: (401, 1310.72)}


def local_rows():
    rows = []
    for res, (cells, kb_transform, kb_shift) in TABLE4.items():
        full = SlidingBayWindowMap(LocalMapConfig(map_resolution=res))
        lean = SlidingBayWindowMap(LocalMapConfig(map_resolution=res, error_compensation=False))
        assert full.rows == cells
        rows.append((res, cells, full.nbytes, kb_transform, lean.nbytes, kb_shift))
    return rows


def global_rows():
    """Per resolution: the square's cells a side, the first release's fixed grid of three
    int16 layers over it (6 bytes a cell), today's tiles over the same square seen whole (10
    bytes a cell: the hit layer's 4 more), and table 5's KB."""
    rows = []
    for res, (cells, kb) in TABLE5.items():
        g = GlobalElevationMap(GlobalMapConfig(map_resolution=res, width=20.0, length=20.0))
        b = g.bound  # the dissertation's square, as the map's bound
        assert b.rows == b.cols == cells, (res, b.rows, cells)
        span = b.tile_span
        tiles_nb = span[0] * span[1] * TILE * TILE * 10
        rows.append((res, cells, cells * cells * 6, span, tiles_nb, kb))
    return rows


def main() -> None:
    print("Local map (3 panes of 3 m × 3 m) — dissertation table 4")
    print("| resolution | cells | baywindow, 5 layers + floor reach | table 4 transform | ratio "
          "| baywindow, no residuals (3 layers + floor reach) | table 4 approximation | ratio |")
    print("|---|---|---|---|---|---|---|---|")
    for res, cells, full, kb_t, lean, kb_s in local_rows():
        print(f"| {res * 100:g} cm | {cells}×{cells} | {full / 1000:.2f} KB | {kb_t} KB "
              f"| {full / (kb_t * 1000):.1%} | {lean / 1000:.2f} KB | {kb_s} KB "
              f"| {lean / (kb_s * 1000):.1%} |")
    print()
    print("Global map (20 m × 20 m) — dissertation table 5")
    print("| resolution | cells | first release: floor + ceiling + stamp | ratio | tiles over "
          "the square seen whole (+ hits) | ratio | table 5 |")
    print("|---|---|---|---|---|---|---|")
    for res, cells, dense, span, tiles_nb, kb in global_rows():
        print(f"| {res * 100:g} cm | {cells}×{cells} | {dense / 1000:.2f} KB "
              f"| {dense / (kb * 1000):.1%} | {span[0]} × {span[1]} tiles, "
              f"{tiles_nb / 1000:.0f} KB | {tiles_nb / (kb * 1000):.0%} | {kb} KB |")


if __name__ == "__main__":
    main()
