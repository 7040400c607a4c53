"""The dissertation's rotation test for each motion-compensation method.

The robot stands in the synthetic room, maps it with a dense sweep, then turns 90° left in
place in the steps that odometry delivers at 10 Hz, with no new scans; the window is compensated
after every step. Each reading is tagged (its stamp holds an identifier) so that where it ends
up can be compared with where the motion says it is.

Run: ``python benchmarks/compensation.py [--rate RAD_PER_S] [--resolution M]``. Prints two
tables of the shift mode first (issue 19): its translation error beside the transform's after
driving forward (:func:`translation_error`), and the error after ``k`` shift steps of a
rotation for each elevation correction of a step (:func:`shift_step_error`, equation 2 and
its terms); then, per method, the RMS world-position error of the surviving readings (in
resolutions), the fraction of readings kept (of those whose true position is still inside the
window), the readings kept although their true position has left the window, the derived
cells, and the empty columns (columns that a perfect compensation would fill but the map
leaves empty).
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass

import numpy as np

from baywindow import Config, LocalMapConfig, Pose2D, SlidingBayWindowMap
from baywindow.grids.bay_window import LOCAL_STAMP_TICK
from baywindow.synthetic import compact_room, sequential_cloud

METHODS = (
    ("transform, error correction, gap repair", "transform", True, True),
    ("transform, error correction, no gap repair", "transform", True, False),
    ("transform, no error correction (dissertation)", "transform", False, False),
    ("transform, no error correction, gap repair", "transform", False, True),
    ("shift, range kept on each step (equation 2 re-derived)", "shift", True, False),
)


@dataclass
class Result:
    name: str
    rms_res: float
    max_res: float
    kept: float
    readings: int
    stale: int
    derived: int
    empty_columns: int
    moves: int


def carry_identifiers(bay: SlidingBayWindowMap) -> None:
    """Give the window an int64 stamp layer with its epoch at 0 s, so that a stamp can carry
    an identifier through the moves (the kernels take a stamp layer of any integer dtype;
    the window's own uint8 layer holds only 256 ticks)."""
    bay.stamp = bay.stamp.astype(np.int64)
    bay.stamp_epoch = 0.0


def identifiers(stamps: np.ndarray) -> np.ndarray:
    """The identifiers that :func:`carry_identifiers` lets ``to_points`` return as seconds."""
    return np.rint(stamps / LOCAL_STAMP_TICK).astype(np.int64)


def filled_columns(bay: SlidingBayWindowMap) -> np.ndarray:
    return bay.filled_mask().any(axis=0)  # (3, cols)


def tagged_window(cfg: LocalMapConfig, cloud: np.ndarray
                  ) -> tuple[SlidingBayWindowMap, np.ndarray]:
    """A window of ``cfg`` holding ``cloud``, each reading tagged with its identifier, and the
    exact readings by identifier (a window with residuals holds them to float precision)."""
    exact = SlidingBayWindowMap(LocalMapConfig(**{**cfg.to_dict(), "error_compensation": True}))
    exact.insert(cloud)
    readings = exact.to_points()
    bay = SlidingBayWindowMap(cfg)
    carry_identifiers(bay)
    bay.insert(cloud)
    assert np.array_equal(bay.read_mask(), exact.read_mask())
    i, k, j = np.nonzero(bay.read_mask())
    bay.stamp[i, k, j] = np.arange(len(i))
    return bay, readings


def position_error(bay: SlidingBayWindowMap, truth: np.ndarray) -> np.ndarray:
    """Distance of every reading the window holds from its true position, in resolutions
    (``truth`` by identifier: the exact readings moved by the motion)."""
    pts, secs = bay.to_points(return_stamps=True)
    return np.linalg.norm(pts - truth[identifiers(secs)], axis=1) / bay.resolution


def rms(err: np.ndarray) -> float:
    return float(np.sqrt(np.mean(err**2))) if len(err) else float("nan")


def translation_error(method: str, forward: float, *, step: float = 0.05,
                      resolution: float = 0.1, cloud: np.ndarray | None = None
                      ) -> tuple[float, float, int]:
    """Drive ``forward`` metres straight ahead in ``step`` moves (odometry of a robot at
    0.5 m/s, 10 Hz) with no new scans; return the RMS and max position error of the readings
    kept (resolutions) and how many of them stand in a cell their true position does not
    project to (their home cell is wrong)."""
    cfg = LocalMapConfig(**{**Config().local_map.to_dict(), "map_resolution": resolution,
                            "compensation": method, "merge_within": 0.0})
    if cloud is None:
        cloud = sequential_cloud(300_000, noise=0.0, room=compact_room())
    bay, readings = tagged_window(cfg, cloud)
    n = max(1, round(forward / step))
    for _ in range(n):
        bay.move(Pose2D(forward / n, 0.0, 0.0))
    truth = Pose2D(forward, 0.0, 0.0).inverse_transform_points(readings)
    err = position_error(bay, truth)
    _pts, secs = bay.to_points(return_stamps=True)
    ids = identifiers(secs)
    names = ("right", "front", "left")
    wrong = 0
    for (i, k, j), m in zip(zip(*np.nonzero(bay.read_mask()), strict=True), ids, strict=True):
        f = bay.flags[i, k, j]
        home = j - int(f & 4 > 0) + int(f & 8 > 0)
        if (names[k], i, home) not in bay.cells_of(truth[m]):
            wrong += 1
    return rms(err), float(err.max()) if len(err) else float("nan"), wrong


def shift_step_error(correction: str, k: int, *, resolution: float = 0.1,
                     cloud: np.ndarray | None = None) -> tuple[float, float]:
    """Turn left in place by ``k`` shift steps (``k`` moves of one :attr:`step_angle` each)
    with the shift mode's elevation ``correction`` (see
    :meth:`~baywindow.SlidingBayWindowMap.shift_factors`); return the RMS and max position
    error of the readings kept, in resolutions, against their exact re-projection."""
    cfg = LocalMapConfig(**{**Config().local_map.to_dict(), "map_resolution": resolution,
                            "compensation": "shift", "merge_within": 0.0})
    if cloud is None:
        cloud = sequential_cloud(300_000, noise=0.0, room=compact_room())
    bay, readings = tagged_window(cfg, cloud)
    bay._shift_factors = bay.shift_factors(correction)
    for _ in range(k):
        bay.move(Pose2D(0.0, 0.0, bay.step_angle))
    truth = Pose2D(0.0, 0.0, k * bay.step_angle).inverse_transform_points(readings)
    err = position_error(bay, truth)
    return rms(err), float(err.max()) if len(err) else float("nan")


def rotation_experiment(name: str, method: str, error_compensation: bool, gap_repair: bool,
                        *, resolution: float = 0.1, rate: float = 0.5, angle: float = math.pi / 2,
                        cloud: np.ndarray | None = None) -> Result:
    """Turn ``angle`` radians left in place at ``rate`` rad/s, odometry at 10 Hz."""
    base = Config().local_map
    cfg = LocalMapConfig(**{**base.to_dict(), "map_resolution": resolution,
                            "compensation": method, "error_compensation": error_compensation,
                            "gap_repair": gap_repair})
    if cloud is None:
        cloud = sequential_cloud(300_000, noise=0.0, room=compact_room())
    # the truth is the exact readings (residuals on), whatever the method keeps
    exact_cfg = LocalMapConfig(**{**cfg.to_dict(), "error_compensation": True})
    exact = SlidingBayWindowMap(exact_cfg)
    exact.insert(cloud)
    readings = exact.to_points()  # storage order: the same order as np.nonzero
    bay = SlidingBayWindowMap(cfg)
    carry_identifiers(bay)
    bay.insert(cloud)
    i, k, j = np.nonzero(bay.read_mask())
    assert np.array_equal(bay.read_mask(), exact.read_mask())
    bay.stamp[i, k, j] = np.arange(len(i))
    step = rate * 0.1
    n_steps = max(1, round(angle / step))
    step = angle / n_steps
    for _ in range(n_steps):
        bay.move(Pose2D(0.0, 0.0, step))
    total = Pose2D(0.0, 0.0, angle)
    truth = total.inverse_transform_points(readings)
    pts, secs = bay.to_points(return_stamps=True)
    ids = identifiers(secs)
    err = np.linalg.norm(pts - truth[ids], axis=1) / resolution
    # the readings a perfect compensation would still hold, and the columns they fill
    ideal = SlidingBayWindowMap(exact_cfg)
    ideal.insert(truth)
    inside = np.flatnonzero([bool(bay.cells_of(p)) for p in truth])
    kept_ids = np.unique(ids)
    kept = len(np.intersect1d(kept_ids, inside)) / max(1, len(inside))
    stale = len(np.setdiff1d(kept_ids, inside))
    empty = int(np.count_nonzero(filled_columns(ideal) & ~filled_columns(bay)))
    return Result(name, float(np.sqrt(np.mean(err**2))) if len(err) else float("nan"),
                  float(err.max()) if len(err) else float("nan"), kept, len(kept_ids), stale,
                  int(np.count_nonzero(bay.flags & 2)), empty, n_steps)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rate", type=float, default=0.5, help="turn rate, rad/s [0.5]")
    ap.add_argument("--resolution", type=float, default=0.1, help="local map resolution [0.1]")
    args = ap.parse_args()
    cloud = sequential_cloud(300_000, noise=0.0, room=compact_room())
    print(f"Translation: straight ahead in 5 cm moves, {args.resolution * 100:g} cm window, "
          "compact room; error of the readings kept, in resolutions")
    print("| method | forward | RMS | max | readings in a wrong cell |")
    print("|---|---|---|---|---|")
    for method in ("shift", "transform"):
        for fwd in (0.3, 1.0):
            r, mx, wrong = translation_error(method, fwd, resolution=args.resolution,
                                             cloud=cloud)
            print(f"| {method} | {fwd:g} m | {r:.3g} | {mx:.3g} | {wrong} |")
    print()
    print("Rotation by k shift steps (k moves of one step angle), RMS (max) error of the "
          "readings kept, in resolutions, per elevation correction of a step")
    ks = (1, 10, 30)
    print("| correction | " + " | ".join(f"k = {k}" for k in ks) + " |")
    print("|---|" + "---|" * len(ks))
    for corr in ("equation2", "dissertation", "distance", "range", "none"):
        cells = [shift_step_error(corr, k, resolution=args.resolution, cloud=cloud)
                 for k in ks]
        print(f"| {corr} | " + " | ".join(f"{r:.3g} ({mx:.3g})" for r, mx in cells) + " |")
    print()
    print(f"Rotation test: 90° left in place at {args.rate} rad/s, odometry at 10 Hz "
          f"({args.rate * 0.1:.3f} rad per step), {args.resolution * 100:g} cm window, "
          "synthetic closed room (walls 3.8 m away)")
    print("| method | RMS error (res.) | max error (res.) | readings kept | kept but outside "
          "| derived cells | empty columns |")
    print("|---|---|---|---|---|---|---|")
    for name, method, ec, gr in METHODS:
        r = rotation_experiment(name, method, ec, gr, resolution=args.resolution,
                                rate=args.rate, cloud=cloud)
        print(f"| {r.name} | {r.rms_res:.2g} | {r.max_res:.2g} | {r.kept:.1%} "
              f"| {r.stale} | {r.derived} | {r.empty_columns} |")


if __name__ == "__main__":
    main()
