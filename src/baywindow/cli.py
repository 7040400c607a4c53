"""The ``baywindow`` command.

Verbs:

* ``baywindow demo [SCENARIO …] [--out DIR] [--quick]`` — run the dissertation's experiments
  in the simulator, scored against ground truth: pictures, map-server occupancy maps and
  ``metrics.json`` in the output folder, and the metrics table at the end. Scenarios:
  reconstruction (the default), ceiling, rotation, navigation, hwindow, omni, or ``all``.
* ``baywindow config`` — print the default (or a given) configuration as YAML.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from .config import Config, ConfigError

DEFAULT_SCENARIO = "reconstruction"


def _slug(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")


def _fmt(v) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        return "nan" if v != v else f"{v:.3f}"
    return str(v)


METRIC_COLUMNS = ("surface_rms_res", "coverage", "occupancy_iou", "false_occupied",
                  "rotation_iou", "under_table_occupied", "under_table_free")


def _table(records: list[dict]) -> str:
    head = "| scenario | setting | " + " | ".join(METRIC_COLUMNS) + " | targets |"
    lines = [head, "|" + "---|" * (len(METRIC_COLUMNS) + 3)]
    for r in records:
        targets = ", ".join(f"{k} {t['op']} {t['value']:g}: {'met' if t['met'] else 'MISSED'}"
                            for k, t in r["targets"].items()) or "–"
        lines.append(f"| {r['scenario']} | {r['setting']} | "
                     + " | ".join(_fmt(r.get(c)) for c in METRIC_COLUMNS) + f" | {targets} |")
    return "\n".join(lines)


def _demo(args: argparse.Namespace) -> int:
    from .sim.experiments import SCENARIOS, run_setting, scenario_settings

    names = list(args.scenario) or [DEFAULT_SCENARIO]
    if "all" in names:
        names = list(SCENARIOS)
    for n in names:
        if n not in SCENARIOS:
            print(f"baywindow: scenario {n!r} is not one of {', '.join(SCENARIOS)}, all",
                  file=sys.stderr)
            return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    try:
        from .io import plot
        plot._pyplot()
    except ImportError as exc:
        plot = None
        print(f"baywindow: no pictures: {exc}", file=sys.stderr)
    from tqdm import tqdm

    from .io.mapserver import write_map_server

    metrics_path = out / "metrics.json"
    records = []
    t_all = time.perf_counter()
    for name in names:
        for setting in scenario_settings(name, quick=args.quick):
            folder = out / name / _slug(setting.name)
            folder.mkdir(parents=True, exist_ok=True)
            total = int(round((setting.duration or 0.0) / 0.1))
            with tqdm(total=total, desc=f"{name}: {setting.name}", unit="scan",
                      leave=False, file=sys.stderr, disable=args.no_progress) as bar:
                result = run_setting(setting, progress=lambda done, _t, b=bar: b.update(
                    done - b.n))
            rec = result.record()
            records.append(rec)
            g = result.mapper.global_map
            write_map_server(g.occupancy(), g.resolution,
                             (g.x0 - g.resolution / 2, g.y0 - g.resolution / 2),
                             folder / "occupancy")
            if plot is not None:
                plot.plot_local(result.mapper.local, folder / "local.png",
                                title=f"{name}: {setting.name} — local map")
                plot.plot_global(g, folder / "global.png", truth=result.truth_occupancy,
                                 pose=result.mapper.pose, window=6.0,
                                 title=f"{name}: {setting.name} — global maps")
            (folder / "metrics.json").write_text(json.dumps(rec, indent=2))
    metrics_path.write_text(json.dumps(records, indent=2))
    print(_table(records))
    print(f"\nwrote {out}/ (pictures, occupancy.pgm/.yaml and metrics.json per setting) in "
          f"{time.perf_counter() - t_all:.1f} s")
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
    p = sub.add_parser("demo", help="run the dissertation's experiments in the simulator")
    p.add_argument("scenario", nargs="*",
                   help="reconstruction (default), ceiling, rotation, navigation, hwindow, "
                        "omni, or all")
    p.add_argument("--out", default="out", help="output folder [out]")
    p.add_argument("--quick", action="store_true", help="shorter runs")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_demo)
    p = sub.add_parser("config", help="print the (default or given) configuration as YAML")
    p.add_argument("--config", help="YAML configuration to validate and print")
    p.set_defaults(func=_config)
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except BrokenPipeError:  # e.g. piped into `head`
        return 0
    except (ConfigError, OSError) as exc:
        print(f"baywindow: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
