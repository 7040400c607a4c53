"""The ``baywindow`` command.

Verbs so far:

* ``baywindow demo`` — map the built-in synthetic room (one sweep of a URG-04LX across the bay
  window), integrate into the global map and print a summary with a picture of the occupancy
  grid. The simulator scenarios of the dissertation's chapter 5 are not there yet.
* ``baywindow config`` — print the default configuration as YAML.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence

import numpy as np

from .config import Config, ConfigError


def _occupancy_picture(occ: np.ndarray, gmap, half_extent: float) -> str:
    """Text picture of the occupancy grid around the origin: '#' occupied, '.' free, ' '
    unknown, 'R' the robot; +x to the right, +y up."""
    r = gmap.resolution
    n = int(round(half_extent / r))
    cr, cc = gmap.cell_of(0.0, 0.0)
    lines = []
    for row in range(min(gmap.rows - 1, cr + n), max(-1, cr - n - 1), -1):
        chars = []
        for col in range(max(0, cc - n // 2), min(gmap.cols, cc + 2 * n)):
            v = occ[row, col]
            chars.append("R" if (row, col) == (cr, cc) else "#" if v == 100 else
                         "." if v == 0 else " ")
        lines.append("".join(chars))
    return "\n".join(lines)


def _demo(args: argparse.Namespace) -> int:
    from . import GlobalElevationMap, Pose2D, SlidingBayWindowMap
    from .synthetic import synthetic_cloud

    config = Config.from_yaml(args.config) if args.config else Config()
    t0 = time.perf_counter()
    cloud = synthetic_cloud(config, sweeps=args.sweeps, noise=args.noise)
    t_cloud = time.perf_counter() - t0
    bay = SlidingBayWindowMap(config.local_map)
    gmap = GlobalElevationMap(config.global_map)
    t0 = time.perf_counter()
    bay.insert(cloud)
    t_first = time.perf_counter() - t0  # includes JIT compilation or cache loading
    t0 = time.perf_counter()
    written = bay.insert(cloud)
    t_insert = time.perf_counter() - t0
    gmap.integrate(bay, Pose2D())
    t0 = time.perf_counter()
    assigned = gmap.integrate(bay, Pose2D())
    t_integrate = time.perf_counter() - t0
    st = bay.last_insert
    occ = gmap.occupancy()
    lm = config.local_map
    print("baywindow demo: synthetic room, one V_WINDOW sweep of a URG-04LX, robot still")
    print(f"  cloud            {st.received} points from {args.sweeps} sweep(s) "
          f"(made in {t_cloud:.2f} s)")
    print(f"  neighbour filter kept {st.received - st.filtered - st.nonfinite - st.too_far}, "
          f"dropped {st.filtered} (closer than {lm.map_resolution / 2:.3f} m), "
          f"{st.nonfinite} non-finite, {st.too_far} too far")
    print(f"  bay window       3 × {bay.rows} × {bay.cols} cells at {lm.map_resolution} m; "
          f"{written} cells written; " + ", ".join(
              f"{p.name} {int(bay.read_mask(p.name).sum())}" for p in bay.panes))
    print(f"  insert           {t_insert * 1e3:.2f} ms ({st.received / t_insert / 1e6:.1f} M "
          f"points/s); first call {t_first:.2f} s (numba compile or cache load)")
    print(f"  global map       {gmap.rows} × {gmap.cols} at {gmap.resolution} m; "
          f"{assigned} points integrated in {t_integrate * 1e3:.2f} ms; "
          f"{int((occ == 0).sum())} free, {int((occ == 100).sum())} occupied, "
          f"{int((occ == -1).sum())} unknown cells")
    print(f"  memory           local {bay.nbytes} B, global {gmap.nbytes} B")
    print("  occupancy (# occupied, . free, R robot; x to the right, y up):")
    print(_occupancy_picture(occ, gmap, 3.0))
    return 0


def _config(args: argparse.Namespace) -> int:
    import yaml

    config = Config.from_yaml(args.config) if args.config else Config()
    sys.stdout.write(yaml.safe_dump(config.to_dict(), sort_keys=False))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``baywindow`` console script."""
    parser = argparse.ArgumentParser(prog="baywindow", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="verb", required=True)
    p = sub.add_parser("demo", help="map the built-in synthetic room and print a summary")
    p.add_argument("--config", help="YAML configuration (default: built-in defaults)")
    p.add_argument("--sweeps", type=int, default=1, help="motor sweeps to record [1]")
    p.add_argument("--noise", type=float, default=0.01,
                   help="relative range noise (URG-04LX: about 0.01–0.03) [0.01]")
    p.set_defaults(func=_demo)
    p = sub.add_parser("config", help="print the (default or given) configuration as YAML")
    p.add_argument("--config", help="YAML configuration to validate and print")
    p.set_defaults(func=_config)
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except BrokenPipeError:  # e.g. piped into `head`
        return 0
    except ConfigError as exc:
        print(f"baywindow: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
