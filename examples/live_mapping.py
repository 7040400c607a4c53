"""Map live with a Hokuyo on the EPOS2 sweep motor (a stationary robot), or against the
emulators with --emulate; writes the maps and pictures to --out.

    python examples/live_mapping.py --hokuyo /dev/ttyACM0 --can socketcan:can0 --seconds 30
    python examples/live_mapping.py --emulate --seconds 10

The same as ``baywindow run``; shown here as library calls. Needs ``pip install 'baywindow[hw]'``.
"""

from __future__ import annotations

import argparse
import math

import canopen

from baywindow import Config
from baywindow.hw.epos2 import Epos2
from baywindow.hw.hokuyo import Hokuyo
from baywindow.io import save_map, write_map_server
from baywindow.live import EmulatedRig, run_live
from baywindow.motion.sweep import sweep_limits
from baywindow.sim import closed_room


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--hokuyo")
    ap.add_argument("--can")
    ap.add_argument("--node-id", type=int, default=1)
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--emulate", action="store_true")
    ap.add_argument("--out", default="out/live")
    args = ap.parse_args()
    config = Config.from_dict({"sensor": {"mount_z": 0.4}})
    rig = EmulatedRig(closed_room(), config, channel="live-example") if args.emulate else None
    url = rig.url if rig else args.hokuyo
    interface, _, channel = ("virtual:live-example" if rig else args.can or "").partition(":")
    if not url or not channel:
        ap.error("give --hokuyo and --can, or --emulate")
    net = canopen.Network()
    net.connect(interface=interface, channel=channel)
    try:
        lo, hi = (math.degrees(v) for v in sweep_limits(config))
        motor = Epos2(net, rig.node_id if rig else args.node_id, limits_deg=(lo, hi))
        motor.enable()
        with Hokuyo(url) as urg:
            mapper, stats = run_live(urg, motor, config, duration=args.seconds,
                                     after_scan=rig.scan_done if rig else None)
        motor.disable()
    finally:
        net.disconnect()
        if rig:
            rig.close()
    from pathlib import Path

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    g = mapper.global_map
    save_map(g, out / "global_map.npz")
    write_map_server(g.occupancy(), g.resolution, (g.x0 - g.resolution / 2,
                                                   g.y0 - g.resolution / 2), out / "occupancy")
    occ = g.occupancy()
    print(f"{stats.scans} scans: {int((occ == 0).sum())} free and {int((occ == 100).sum())} "
          f"occupied cells; maps in {out}/")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
