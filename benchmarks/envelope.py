"""The office robot off the point it was tuned at: the office loop driven faster, turning
faster, with the sensor lower and higher, and swept faster, each over the same seeds, scored
as ``baywindow demo office`` scores (``run_office``, without OctoMap). Every rule of the method
was chosen at the office's 0.25 m/s, 0.5 rad/s, 45 cm and 6.67 s a turn; this shows what a
robot that is not that one gets, and what the omnidirectional variant gets on the same drive.
No targets: the figures are reported
(docs/experiments.md, "Off the tuned point").

    python benchmarks/envelope.py [--seeds 20] [--res 0.1,0.2] [--only NAME ...]
                                  [--jobs 2] [--markdown FILE]
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import math
import time
from concurrent.futures import ProcessPoolExecutor

#: name: (speed m/s, turn rate rad/s, sensor above the floor m, seconds a motor turn,
#: sensor ahead of base_link m, motor mode)
VARIANTS = {
    "as tuned": (0.25, 0.5, 0.45, 6.67, 0.0, "V_WINDOW"),
    "0.5 m/s": (0.5, 0.5, 0.45, 6.67, 0.0, "V_WINDOW"),
    "0.75 m/s": (0.75, 0.5, 0.45, 6.67, 0.0, "V_WINDOW"),
    "1 rad/s turns": (0.25, 1.0, 0.45, 6.67, 0.0, "V_WINDOW"),
    "sensor 30 cm up": (0.25, 0.5, 0.30, 6.67, 0.0, "V_WINDOW"),
    "sensor 50 cm up": (0.25, 0.5, 0.50, 6.67, 0.0, "V_WINDOW"),
    "sensor 20 cm ahead": (0.25, 0.5, 0.45, 6.67, 0.2, "V_WINDOW"),
    "0.5 m/s, 3.33 s a turn": (0.5, 0.5, 0.45, 3.335, 0.0, "V_WINDOW"),
    # the omnidirectional variant (session 15): full turns, the omni grids 8 m x 8 m around
    # the robot (as the omni scenario has them), everything else as tuned
    "omni, 360°": (0.25, 0.5, 0.45, 6.67, 0.0, "OMNI"),
}
FIGURES = ("false_free", "false_free_alone", "free_recall", "occupancy_iou", "false_occupied",
           "unknown_fraction", "ghost_fraction")


def run_one(job: tuple[str, float, int]) -> tuple[str, float, int, dict]:
    """One office run of variant ``name`` at ``res`` metres, seed ``seed``: its figures."""
    name, res, seed = job
    from baywindow.sim.experiments import office_robot_config, run_office, scenario_settings
    from baywindow.sim.office import office

    speed, turn_rate, height, turn_time, ahead, mode = VARIANTS[name]
    base = office_robot_config()
    mount_z = round(height - base.global_map.base_height, 9)  # 0.45 - 0.1 is not 0.35
    local = {"width": 8.0, "length": 8.0} if mode == "OMNI" else {}
    cfg = office_robot_config(global_map={"map_resolution": res},
                              sensor={"mount_z": mount_z, "mount_x": ahead},
                              motor={"mode": mode, "turn_time": turn_time}, local_map=local)
    setting = next(s for s in scenario_settings("office") if s.name == f"{res * 100:g} cm")
    setting = dataclasses.replace(setting, config=cfg)
    path = dataclasses.replace(office(seed).path, speed=speed, turn_rate=turn_rate)
    m = run_office(setting, seed=seed, octomap=False, path=path).metrics
    return name, res, seed, {k: m.get(k) for k in (*FIGURES, "false_free_objects")}


def _mean(rows: list[dict], key: str) -> float:
    v = [r[key] for r in rows if r[key] is not None and not math.isnan(r[key])]
    return sum(v) / len(v) if v else math.nan


def table(out: list[tuple[str, float, int, dict]], seeds: int) -> str:
    """The means of every variant and resolution as a markdown table."""
    lines = [f"| variant | cells | false-free | of it alone | free recall | occupied IoU | "
             f"false-occupied | unknown | ghosts | false-free cells by kind ({seeds} runs) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for name in VARIANTS:
        for res in sorted({o[1] for o in out}):
            rows = [o[3] for o in out if o[0] == name and o[1] == res]
            if not rows:
                continue
            kinds: collections.Counter[str] = collections.Counter()
            for r in rows:
                kinds.update(r["false_free_objects"] or {})
            top = ", ".join(f"{k} {v}" for k, v in kinds.most_common(3) if v)
            f = {k: _mean(rows, k) for k in FIGURES}
            lines.append(f"| {name} | {res * 100:g} cm | {100 * f['false_free']:.2f} % | "
                         f"{100 * f['false_free_alone']:.2f} % | {f['free_recall']:.3f} | "
                         f"{f['occupancy_iou']:.3f} | "
                         f"{100 * f['false_occupied']:.2f} % | "
                         f"{100 * f['unknown_fraction']:.1f} % | "
                         f"{100 * f['ghost_fraction']:.2f} % | {top} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--res", default="0.1,0.2", help="global cell sizes, metres")
    ap.add_argument("--only", nargs="+", choices=list(VARIANTS), help="these variants only")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--markdown", help="write the table to this file")
    args = ap.parse_args()
    names = args.only or list(VARIANTS)
    jobs = [(n, float(r), s) for n in names for r in args.res.split(",")
            for s in range(args.seeds)]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(args.jobs) as pool:
        out = list(pool.map(run_one, jobs))
    text = table(out, args.seeds)
    print(text)
    print(f"{len(jobs)} runs in {time.perf_counter() - t0:.0f} s")
    if args.markdown:
        with open(args.markdown, "w", encoding="utf-8") as fh:
            fh.write(text + "\n")


if __name__ == "__main__":
    main()
