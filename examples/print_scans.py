"""Print scans from a Hokuyo URG (SCIP 2.0), or from the emulator with --emulate.

    python examples/print_scans.py /dev/ttyACM0
    python examples/print_scans.py socket://192.168.0.10:10940
    python examples/print_scans.py --emulate

Needs ``pip install "baywindow[hw]"``.
"""

from __future__ import annotations

import argparse
import contextlib

import numpy as np

from baywindow.cli import HelpFormatter
from baywindow.hw.hokuyo import Hokuyo, HokuyoError


def main() -> int:
    ap = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()),
                                 formatter_class=HelpFormatter)
    ap.add_argument("url", nargs="?", help="pyserial URL or device of the sensor")
    ap.add_argument("--emulate", action="store_true", help="talk to the built-in emulator")
    ap.add_argument("--count", type=int, default=10, help="scans to print")
    args = ap.parse_args()
    with contextlib.ExitStack() as stack:
        url = args.url
        if args.emulate:
            from baywindow.hw.urg_emulator import URGEmulator

            def ranges(k: int) -> np.ndarray:  # a room 3 m away, breathing slowly
                return np.full(682, 3000 + 10 * (k % 20), dtype=np.int64)

            url = stack.enter_context(URGEmulator(ranges, realtime=True)).url
        if url is None:
            ap.error("give a URL or --emulate")
        try:
            urg = stack.enter_context(Hokuyo(url))
        except HokuyoError as exc:
            print(f"print_scans: {exc}")
            return 2
        print(f"{urg.info.get('PROD')} firmware {urg.info.get('FIRM')}, "
              f"range {urg.info['DMIN']}–{urg.info['DMAX']} mm")
        for scan in urg.scans(count=args.count):
            valid = scan.valid
            print(f"t = {scan.stamp:.3f} s: {int(valid.sum())} of {len(scan)} beams, "
                  f"median {np.median(scan.ranges[valid]):.3f} m")
        print(f"stats: {urg.stats}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
