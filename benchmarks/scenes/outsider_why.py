"""For the failing outsider cells: what the stored floor layer holds there (public layer API):
0 mm = a ray cleared it, 1 mm = a wedge between two planes filled it, unknown (-32768) = the
occupancy's comb bridge made it free. Also the cell's hit bits (0: no fan hit, no ray crossed)."""

import sys
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests"))
warnings.simplefilter("ignore")
import test_outsider_scenes as T  # noqa: E402

cases = [("dock_short", s, None, None) for s in (0, 1, 2)]
cases += [("stairs_short", s, T._stairs_spec(), "stairs_short") for s in (0, 1, 2)]
cases += [("pillars", s, None, None) for s in (0, 1, 2)]
cases += [("oblique", s, None, None) for s in (0, 1, 2)]
for name, seed, spec, tag in cases:
    res = T._run(name, seed, spec=spec, tag=tag)
    run = res["run"]
    for r in (0.1, 0.2):
        gm = run.mappers[r].global_map
        box = gm.extent
        fl = gm.layer("floor_mm", box)
        hb = gm.layer("hits", box)
        cells = [(c[0], c[1], "drop", c[2]) for c in res[r].get("drop25_free_cells", [])]
        cells += [(c[0], c[1], c[2], c[3]) for c in res[r]["ff25_cells"]]
        for i, j, what, cov in cells:
            v = int(fl[i - box.row0, j - box.col0])
            h = int(hb[i - box.row0, j - box.col0])
            how = {0: "ray", 1: "wedge"}.get(
                v, "bridge (unknown stored)" if v == -32768 else f"{v} mm"
            )
            print(
                f"{name} seed {seed} {r} m cell ({i}, {j}) {what} covered {cov}: "
                f"floor {v} mm -> {how};"
                f" hits low 0x{h & 0xFFFF:04x} high 0x{h >> 16:04x}"
            )
