"""Outsider round: run the scenes of tests/outsider_worlds.py and print the figures.

    PYTHONPATH=src:tests python benchmarks/scenes/outsider_scenes.py \
        SCENE [SCENE...] --seeds 0 1 2 [--mount 0.2 -0.1 0.3 --base-height 0.2] [--drift]
"""

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests"))
import warnings

import numpy as np

warnings.simplefilter("ignore", RuntimeWarning)

import outsider_raycast as rc  # noqa: E402
import outsider_worlds as ow  # noqa: E402


def run_one(name, seed, mount=(0.0, 0.0, 0.35), base_height=0.10, drift=None, kw=None):
    spec = ow.SCENES[name](**(kw or {}))
    run = rc.simulate(
        spec["scene"], spec["segments"], seed, mount=mount, base_height=base_height, drift=drift
    )
    box = ow.world_bounds(run, spec["bounds"], margin=0.3)
    outside = ow.in_scene_box(run, spec["bounds"])
    pm = ow.person_mask(None, run) if run.scene.movers else None

    def ex(tr):
        m = outside(tr)
        if pm is not None:
            m = m | pm(tr)
        return m

    res = {}
    for r in (0.1, 0.2):
        sc = rc.score(run, r, box, exclude=ex)
        if pm is not None:  # ghosts: the people's cells (not touching static things) occupied
            tr, om = sc["_truth"], sc["_map"]
            pmask = pm(tr) & ~outside(tr) & ~tr.touched
            from scipy.ndimage import binary_dilation

            pmask &= ~binary_dilation(tr.touched | tr.occ, iterations=1)
            sc["ghost_n"] = int((pmask & (om == 100)).sum())
            sc["ghost_of"] = int((pmask & (om != -1)).sum())
        res[r] = sc
    return run, res


def fmt(sc):
    keys = [
        "occ_seen",
        "ff_n",
        "false_free",
        "ff1_n",
        "ffc_n",
        "ff25_n",
        "free_vis",
        "free_recall",
        "false_occ",
        "unknown_vis",
        "drop_n",
        "drop_free",
        "drop_occ",
        "drop_unknown",
        "drop2_n",
        "drop2_free",
        "dropc_free",
        "drop25_free",
        "ramp_n",
        "ramp_free",
        "ramp_occ",
        "high_n",
        "high_free",
        "high_occ",
        "ghost_n",
        "ghost_of",
        "over_n",
        "over_free",
        "over_occ",
        "ff_by",
        "ff25_cells",
        "drop25_free_cells",
    ]
    out = []
    for k in keys:
        if k in sc:
            v = sc[k]
            out.append(f"{k}={v:.4f}" if isinstance(v, float) else f"{k}={v}")
    return " ".join(out)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("scenes", nargs="+")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--mount", type=float, nargs=3, default=[0.0, 0.0, 0.35])
    ap.add_argument("--base-height", type=float, default=0.10)
    ap.add_argument(
        "--drift",
        action="store_true",
        help="odometry 1 %% long in distance, 1.75 %% (1°/rad) long in turns",
    )
    ap.add_argument("--length", type=float, default=None, help="corridor length")
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    allres = []
    for name in a.scenes:
        for seed in a.seeds:
            t = time.time()
            kw = {"length": a.length} if (name == "corridor" and a.length) else None
            run, res = run_one(
                name,
                seed,
                tuple(a.mount),
                a.base_height,
                (1.01, 0.0, 1.0175) if a.drift else None,
                kw,
            )
            dt = time.time() - t
            for r, sc in res.items():
                print(
                    f"{name} seed={seed} res={r} t={run.t_end:.1f}s ({dt:.0f}s wall) {fmt(sc)}",
                    flush=True,
                )
                allres.append(
                    {
                        "scene": name,
                        "seed": seed,
                        **{k: v for k, v in sc.items() if not k.startswith("_")},
                    }
                )
    if a.json:
        Path(a.json).write_text(json.dumps(allres, indent=1, default=str))
    # means per scene and resolution
    print("--- means")
    for name in a.scenes:
        for r in (0.1, 0.2):
            rows = [x for x in allres if x["scene"] == name and x["res"] == r]
            m = {
                k: np.mean([x[k] for x in rows])
                for k in rows[0]
                if isinstance(rows[0][k], (int, float)) and k not in ("seed", "res")
            }
            print(name, r, " ".join(f"{k}={v:.4g}" for k, v in m.items()))


if __name__ == "__main__":
    main()
