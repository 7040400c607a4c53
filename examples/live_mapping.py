"""Map live with a Hokuyo on the EPOS2 sweep motor, or against the emulators with --emulate,
the robot's odometry from a UDP stream (standing still without it); writes the global map to
--out.

    python examples/live_mapping.py --hokuyo /dev/ttyACM0 --can socketcan:can0 --seconds 30 \
        --odometry udp://127.0.0.1:5601
    python examples/live_mapping.py --emulate --seconds 10

The same as ``baywindow run``; shown here as library calls. Needs ``pip install "baywindow[hw]"``.
"""

from __future__ import annotations

import argparse
import math

import canopen

from baywindow import Config
from baywindow.cli import HelpFormatter
from baywindow.hw.epos2 import Epos2
from baywindow.hw.hokuyo import Hokuyo
from baywindow.io import save_map, write_map_server
from baywindow.live import EmulatedRig, open_odometry, run_live
from baywindow.motion.sweep import sweep_limits
from baywindow.sim import closed_room


def main() -> int:
    ap = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()),
                                 formatter_class=HelpFormatter)
    ap.add_argument("--hokuyo", help="pyserial URL of the sensor (/dev/ttyACM0, socket://…)")
    ap.add_argument("--can", help="python-can INTERFACE:CHANNEL of the EPOS2 (socketcan:can0)")
    ap.add_argument("--node-id", type=int, default=1, help="the EPOS2's CANopen node id")
    ap.add_argument("--config", help="YAML configuration (default: built-in, mount_z 0.4 m)")
    ap.add_argument("--odometry", help="udp://HOST:PORT receiving 't x y yaw' lines")
    ap.add_argument("--seconds", type=float, default=30.0, help="seconds of scans")
    ap.add_argument("--emulate", action="store_true",
                    help="against the URG emulator and a virtual EPOS2 in a simulated room")
    ap.add_argument("--out", default="out/live", help="output folder")
    args = ap.parse_args()
    config = (Config.from_yaml(args.config) if args.config
              else Config.from_dict({"sensor": {"mount_z": 0.4}}))
    odometry = (open_odometry(args.odometry, clock="run" if args.emulate else "host")
                if args.odometry else None)
    rig = EmulatedRig(closed_room(), config, channel="live-example",
                      trajectory=odometry.pose if odometry else None) if args.emulate else None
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
                                     odometry=odometry,
                                     after_scan=rig.scan_done if rig else None)
        motor.disable()
    finally:
        net.disconnect()
        if rig:
            rig.close()
        if odometry:
            odometry.close()
    from pathlib import Path

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    g = mapper.global_map
    save_map(g, out / "global_map.npz")
    write_map_server(g.occupancy(), g.resolution, (g.x0 - g.resolution / 2,
                                                   g.y0 - g.resolution / 2), out / "occupancy")
    occ = g.occupancy()
    print(f"{stats.scans} scans ({stats.skipped} without an odometry pose, not mapped): "
          f"{int((occ == 0).sum())} free and {int((occ == 100).sum())} occupied cells; maps "
          f"in {out}/")
    if odometry:
        print(odometry.summary())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
