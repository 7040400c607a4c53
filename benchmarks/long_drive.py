"""The long drive (issue 13): a 264 m drive through a 120 m × 60 m building at the URG's real
rate, mapped by the real Mapper (office robot configuration). Prints the per-scan time of the
first and last tenth (median of Mapper.process), memory against the area seen, and the
navigation figures; ``--json`` writes them too.

    python benchmarks/long_drive.py [--seed N] [--seconds S] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import time

from baywindow.sim.longdrive import run_long_drive


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--seconds", type=float, default=None, help="simulate only this long")
    ap.add_argument("--json", help="write the figures to this file")
    args = ap.parse_args()
    t0 = time.perf_counter()
    r = run_long_drive(seed=args.seed, duration=args.seconds)
    r["wall_s"] = round(time.perf_counter() - t0, 1)
    print(f"{r['scans']} scans, {r['metres']} m driven (farthest {r['farthest_m']} m from the "
          f"start), extent {r['extent_m'][0]} m × {r['extent_m'][1]} m, {r['wall_s']} s")
    print(f"Mapper.process median: first tenth {r['process_us_first_tenth']} µs, last tenth "
          f"{r['process_us_last_tenth']} µs (ratio {r['ratio']})")
    print(f"memory: {r['tiles']} tiles, layers {r['tile_nbytes'] / 1e6:.2f} MB, held "
          f"{r['held_nbytes'] / 1e6:.2f} MB (×{r['memory_ratio']}), area seen "
          f"{r['area_seen_m2']} m² ({r['known_cells']} cells): "
          f"{r['held_nbytes'] / r['area_seen_m2'] / 1e3:.2f} KB per m² seen")
    print("navigation: " + ", ".join(f"{k} {r[k]}" for k in (
        "false_free", "free_recall", "occupancy_iou", "false_occupied", "unknown_fraction")))
    print(f"false-free cells per kind: {r['false_free_objects']}")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(r, fh, indent=1, default=str)


if __name__ == "__main__":
    main()
