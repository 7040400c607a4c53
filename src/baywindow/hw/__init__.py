"""Hardware: what the live loop needs from a sensor and a motor (:mod:`.contracts`), and the
adapters that ship — the Hokuyo URG-04LX (SCIP 2.0 over pyserial) and the Maxon EPOS2
(CANopen over python-can), each with a protocol-level emulator.

Hardware code never imports the maps. Importing this package or a driver module needs no
optional dependency; opening a device without it raises :class:`MissingDependencyError` with
the hint ``pip install "baywindow[hw]"``.
"""

from .contracts import (
    HINT,
    HardwareError,
    MissingDependencyError,
    MotorFault,
    ScanSource,
    SweepMotor,
    missing_members,
    require_members,
    require_module,
)

__all__ = ["HINT", "HardwareError", "MissingDependencyError", "MotorFault", "ScanSource",
           "SweepMotor", "missing_members", "require_members", "require_module"]
