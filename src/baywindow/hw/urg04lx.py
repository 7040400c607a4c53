"""The Hokuyo URG-04LX's published parameters, in one place: the URG emulator serves them and
the simulator's sensor model (:class:`baywindow.sim.URG04LX`) takes its defaults from them. The
Hokuyo driver reads the geometry from the device's ``PP`` reply instead.

``PP`` and ``VV`` are what the sensor reports to the commands of those names (SCIP 2.0, as
strings); the constants below are the same values as numbers. Ranges below ``DMIN`` are error
codes (0: possibly beyond 22 m; 1, 2: low intensity; 6–17: various; 18: strong reflector;
19: not measurable), never distances.
"""

from __future__ import annotations

__all__ = ["AFRT", "AMAX", "AMIN", "ARES", "BEAMS", "DMAX", "DMIN", "MAX_STEP", "PP",
           "SCAN_RPM", "SCAN_TIME", "VV"]

DMIN = 20           #: shortest distance, mm
DMAX = 5600         #: longest distance, mm
ARES = 1024         #: steps per turn
AMIN = 44           #: first measurable step
AMAX = 725          #: last measurable step
AFRT = 384          #: the front step (straight ahead)
SCAN_RPM = 600      #: turns per minute
MAX_STEP = 768      #: the last step a GD/MD may ask for (the scan area, 0–768)
BEAMS = AMAX - AMIN + 1            #: 682 readings of the measurable steps
SCAN_TIME = 60.0 / SCAN_RPM        #: 0.1 s per scan

PP = {"MODL": "URG-04LX", "DMIN": str(DMIN), "DMAX": str(DMAX), "ARES": str(ARES),
      "AMIN": str(AMIN), "AMAX": str(AMAX), "AFRT": str(AFRT), "SCAN": str(SCAN_RPM)}
VV = {"VEND": "Hokuyo Automatic Co., Ltd.", "PROD": "SOKUIKI Sensor URG-04LX",
      "FIRM": "3.4.03(17/Dec./2012)", "PROT": "SCIP 2.0", "SERI": "H0000000"}
