"""Sweep the EPOS2 motor back and forth between the limits of the configured mode, printing its
angle, or do it against the virtual EPOS2 with --emulate.

    python examples/sweep_motor.py --can socketcan:can0 --node-id 1 [--config FILE]
    python examples/sweep_motor.py --emulate

The EPOS2's USB port speaks maxon's protocol, not CANopen: use a CAN adapter. Needs
``pip install "baywindow[hw]"``.
"""

from __future__ import annotations

import argparse
import math
import time

import canopen

from baywindow import Config
from baywindow.cli import HelpFormatter
from baywindow.hw.epos2 import Epos2, Epos2Error
from baywindow.live import SweepController
from baywindow.motion.sweep import sweep_limits


def main() -> int:
    ap = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()),
                                 formatter_class=HelpFormatter)
    ap.add_argument("--can", help="python-can INTERFACE:CHANNEL of the EPOS2 (socketcan:can0)")
    ap.add_argument("--node-id", type=int, default=1, help="the EPOS2's CANopen node id")
    ap.add_argument("--config", help="YAML configuration (mode and limits)")
    ap.add_argument("--seconds", type=float, default=10.0, help="how long to sweep, seconds")
    ap.add_argument("--emulate", action="store_true", help="against the virtual EPOS2")
    args = ap.parse_args()
    config = Config.from_yaml(args.config) if args.config else Config()
    host = canopen.Network()
    drive_net = None
    if args.emulate:
        from baywindow.hw.epos2_emulator import VirtualEpos2

        drive_net = canopen.Network()
        drive_net.connect(interface="virtual", channel="sweep-example")
        VirtualEpos2(drive_net, args.node_id)
        interface, channel = "virtual", "sweep-example"
    elif args.can:
        interface, _, channel = args.can.partition(":")
    else:
        ap.error("give --can INTERFACE:CHANNEL or --emulate")
    host.connect(interface=interface, channel=channel)
    try:
        lo, hi = (math.degrees(v) for v in sweep_limits(config))
        motor = Epos2(host, args.node_id, limits_deg=(lo, hi),
                      turn_time=config.motor.turn_time,
                      acceleration_deg=config.motor.acceleration)
        motor.enable()
        ctrl = SweepController(motor, config)
        ctrl.start()
        t_end = time.monotonic() + args.seconds
        while time.monotonic() < t_end:
            if ctrl.update():
                print(f"target {ctrl._next:+.1f}°")
            print(f"{motor.position_deg:+7.2f}°", end="\r", flush=True)
            time.sleep(0.05)
        print()
        motor.disable()
    except Epos2Error as exc:
        print(f"sweep_motor: {exc}")
        return 2
    finally:
        host.disconnect()
        if drive_net is not None:
            drive_net.disconnect()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
