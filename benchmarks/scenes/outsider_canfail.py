"""Checks that the passing outsider tests can fail: a wrong mount given to the mapper, a lower
obstacle threshold for the ramps. Prints the figures the tests assert on."""
import sys
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests"))
warnings.simplefilter("ignore")
import outsider_raycast as rc  # noqa: E402
import outsider_worlds as ow  # noqa: E402
import test_outsider_scenes as T  # noqa: E402

for seed in (0, 1, 2):
    spec = ow.oblique()
    run = rc.simulate(spec["scene"], spec["segments"], seed, mount=(0.2, -0.1, 0.30),
                      base_height=0.20, mapper_mount=(0.0, 0.0, 0.30))
    box = ow.world_bounds(run, spec["bounds"], margin=0.3)
    for r in (0.1, 0.2):
        f = rc.score(run, r, box, exclude=ow.in_scene_box(run, spec["bounds"]))
        print("mount ignored", seed, r, "ff", round(f["false_free"], 4), "recall",
              round(f["free_recall"], 3), "ff25", len(f["ff25_cells"]))
    spec = T._ramp_spec()
    run = rc.simulate(spec["scene"], spec["segments"], seed, cfg_over={"obstacle_threshold": 0.05,
                                                                       "drop_threshold": 0.05})
    box = ow.world_bounds(run, spec["bounds"], margin=0.3)
    for r in (0.1, 0.2):
        f = rc.score(run, r, box)
        print("thresholds 5 cm", seed, r, "ramp_n", f.get("ramp_n"), "ramp_free",
              round(f.get("ramp_free", -1), 3), "ramp_occ", round(f.get("ramp_occ", -1), 3))
