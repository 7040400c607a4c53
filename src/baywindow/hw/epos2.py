"""The Maxon EPOS2 in profile position mode over CANopen (CiA 301 / CiA 402), through the
``canopen`` package on any python-can interface (socketcan, pcan, kvaser, ixxat, virtual).

The EPOS2's USB port speaks maxon's own protocol, not CANopen: this driver needs a CAN adapter
on the drive's CAN connector. Everything goes by SDO. The object dictionary entries it uses are
built in code (:func:`epos2_od`). Degrees are the motor's user-facing unit (the output shaft,
after the gearhead); counts are the drive's.

**Cable safety**: a target outside the configured angle limits is refused with
:class:`Epos2LimitError` before anything reaches the bus, and the limits are also written to
the drive's software position limits (0x607D). A fault stops all commanding until
:meth:`Epos2.fault_reset`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

from canopen import objectdictionary as cod

__all__ = ["STATUS", "Epos2", "Epos2Error", "Epos2Fault", "Epos2LimitError", "epos2_od"]

#: CiA 402 statusword values (masked with 0x006F) of the states the driver walks through
STATUS = {"switch_on_disabled": 0x0040, "ready_to_switch_on": 0x0021, "switched_on": 0x0023,
          "operation_enabled": 0x0027, "fault": 0x0008}
CW_SHUTDOWN, CW_SWITCH_ON, CW_ENABLE, CW_DISABLE, CW_FAULT_RESET = 0x06, 0x07, 0x0F, 0x00, 0x80
CW_NEW_SETPOINT, CW_CHANGE_NOW = 0x10, 0x20


class Epos2Error(Exception):
    """Talking to the drive failed: an SDO abort, a timeout, an unexpected state."""


class Epos2Fault(Epos2Error):
    """The drive is in fault; nothing is commanded until :meth:`Epos2.fault_reset`."""


class Epos2LimitError(Epos2Error, ValueError):
    """A target outside the configured angle limits (the cables would wind up)."""


def _var(name: str, index: int, sub: int, dtype: int, default: int = 0) -> cod.ODVariable:
    v = cod.ODVariable(name, index, sub)
    v.data_type = dtype
    v.access_type = "rw"
    v.default = default
    return v


def epos2_od() -> cod.ObjectDictionary:
    """The object dictionary entries the driver (and the virtual drive) use."""
    od = cod.ObjectDictionary()
    for name, index, dtype, default in (
            ("error_register", 0x1001, cod.UNSIGNED8, 0),
            ("heartbeat", 0x1017, cod.UNSIGNED16, 0),
            ("controlword", 0x6040, cod.UNSIGNED16, 0),
            ("statusword", 0x6041, cod.UNSIGNED16, 0x0140),
            ("modes_of_operation", 0x6060, cod.INTEGER8, 0),
            ("modes_of_operation_display", 0x6061, cod.INTEGER8, 0),
            ("position_actual", 0x6064, cod.INTEGER32, 0),
            ("max_following_error", 0x6065, cod.UNSIGNED32, 2000),
            ("velocity_actual", 0x606C, cod.INTEGER32, 0),
            ("target_position", 0x607A, cod.INTEGER32, 0),
            ("max_profile_velocity", 0x607F, cod.UNSIGNED32, 12000),
            ("profile_velocity", 0x6081, cod.UNSIGNED32, 1000),
            ("profile_acceleration", 0x6083, cod.UNSIGNED32, 10000),
            ("profile_deceleration", 0x6084, cod.UNSIGNED32, 10000)):
        od.add_object(_var(name, index, 0, dtype, default))
    for name, index, subs in (
            ("error_history", 0x1003, (("count", cod.UNSIGNED8), ("newest", cod.UNSIGNED32))),
            ("software_position_limit", 0x607D, (("count", cod.UNSIGNED8),
                                                  ("min", cod.INTEGER32),
                                                  ("max", cod.INTEGER32))),
            ("encoder", 0x2210, (("count", cod.UNSIGNED8), ("pulses", cod.UNSIGNED32)))):
        rec = cod.ODRecord(name, index)
        for sub, (sname, dtype) in enumerate(subs):
            default = 500 if (index == 0x2210 and sub == 1) else (len(subs) - 1 if sub == 0
                                                                   else 0)
            rec.add_member(_var(f"{name}.{sname}", index, sub, dtype, default))
        od.add_object(rec)
    return od


@dataclass(frozen=True)
class Units:
    """Degrees of the output shaft ↔ drive counts and rpm.

    500-count encoder × 4 (quadrature) = 2000 counts per motor turn; × 79 (gearhead) = 158000
    counts per output turn = 438.8889 counts per degree. Velocities are motor rpm.
    """

    encoder_counts: int = 500
    gear: float = 79.0
    counts_per_degree: float | None = None

    @property
    def cpd(self) -> float:
        """Counts per output degree."""
        if self.counts_per_degree is not None:
            return self.counts_per_degree
        return 4 * self.encoder_counts * self.gear / 360.0

    def counts(self, degrees: float) -> int:
        """Output degrees → counts (rounded)."""
        return round(degrees * self.cpd)

    def degrees(self, counts: int) -> float:
        """Counts → output degrees."""
        return counts / self.cpd

    def motor_rpm(self, output_deg_per_s: float) -> int:
        """Output speed (deg/s) → motor rpm."""
        return round(output_deg_per_s / 360.0 * 60.0 * self.gear)


class Epos2:
    """An EPOS2 in profile position mode, by SDO.

    Parameters
    ----------
    network : canopen.Network
        A connected network (the caller chooses the CAN adapter).
    node_id : int
        The drive's node id.
    limits_deg : (float, float)
        The angle limits, output degrees; targets outside are refused.
    counts_per_degree : float
        Counts per output degree [438.8889: 2000 × 79 / 360].
    turn_time : float
        Seconds per output turn of the profile velocity [6.67, the dissertation's].
    acceleration_deg : float
        Profile acceleration and deceleration, output degrees/s² [180].
    timeout : float
        Seconds to wait for a state change.
    """

    def __init__(self, network, node_id: int, *, limits_deg: tuple[float, float] = (-90.0, 90.0),
                 counts_per_degree: float = 2000 * 79 / 360, gear: float = 79.0,
                 turn_time: float = 6.67, acceleration_deg: float = 180.0,
                 timeout: float = 1.0) -> None:
        lo, hi = (float(v) for v in limits_deg)
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi and hi - lo <= 360.0):
            raise Epos2LimitError(f"limits_deg = {limits_deg!r}: need min < max, at most 360° "
                                  "apart")
        self.units = Units(gear=gear, counts_per_degree=counts_per_degree)
        self.limits_deg = (lo, hi)
        self.turn_time = turn_time
        self.acceleration_deg = acceleration_deg
        self.timeout = timeout
        self.node = network.add_node(node_id, epos2_od())
        self._faulted = False
        self.sent_targets: list[int] = []  # every target written to 0x607A, in counts

    # ------------------------------------------------------------------ SDO access
    def _read(self, index: int, sub: int = 0) -> int:
        import canopen

        try:
            entry = self.node.sdo[index] if sub == 0 else self.node.sdo[index][sub]
            return int(entry.raw)
        except (canopen.SdoAbortedError, canopen.SdoCommunicationError, KeyError) as exc:
            raise Epos2Error(f"reading 0x{index:04X}:{sub}: {exc}") from None

    def _write(self, index: int, value: int, sub: int = 0) -> None:
        import canopen

        try:
            entry = self.node.sdo[index] if sub == 0 else self.node.sdo[index][sub]
            entry.raw = int(value)
        except (canopen.SdoAbortedError, canopen.SdoCommunicationError, KeyError) as exc:
            raise Epos2Error(f"writing 0x{index:04X}:{sub} = {value}: {exc}") from None

    @property
    def statusword(self) -> int:
        """The statusword (0x6041)."""
        return self._read(0x6041)

    def _wait_state(self, state: str) -> None:
        want = STATUS[state]
        t_end = time.monotonic() + self.timeout
        while True:
            sw = self.statusword
            if sw & 0x006F == want:
                return
            if sw & 0x0008 and state != "fault":
                self._faulted = True
                raise Epos2Fault(f"drive in fault (statusword 0x{sw:04X}, error "
                                 f"0x{self._read(0x1003, 1):04X})")
            if time.monotonic() > t_end:
                raise Epos2Error(f"drive did not reach {state}: statusword 0x{sw:04X}")
            time.sleep(0.002)

    # ------------------------------------------------------------------ state machine
    def enable(self) -> None:
        """Fault reset if in fault, then shutdown → switch on → enable operation, checking the
        statusword after each step; profile position mode, its profile, and the software
        position limits."""
        if self.statusword & 0x0008:
            self.fault_reset()
        lo, hi = (self.units.counts(v) for v in self.limits_deg)
        self._write(0x607D, lo, 1)
        self._write(0x607D, hi, 2)
        self._write(0x6060, 1)  # profile position mode
        vel = self.units.motor_rpm(360.0 / self.turn_time)
        acc = self.units.motor_rpm(self.acceleration_deg)  # rpm/s
        self._write(0x6081, vel)
        self._write(0x6083, acc)
        self._write(0x6084, acc)
        for cw, state in ((CW_SHUTDOWN, "ready_to_switch_on"), (CW_SWITCH_ON, "switched_on"),
                          (CW_ENABLE, "operation_enabled")):
            self._write(0x6040, cw)
            self._wait_state(state)
        if self._read(0x6061) != 1:
            raise Epos2Error("the drive did not enter profile position mode")

    def disable(self) -> None:
        """Disable voltage (controlword 0)."""
        self._write(0x6040, CW_DISABLE)

    def fault_reset(self) -> None:
        """Clear a fault (a rising edge of controlword bit 7) and allow commanding again."""
        self._write(0x6040, CW_DISABLE)
        self._write(0x6040, CW_FAULT_RESET)
        self._write(0x6040, CW_DISABLE)
        self._wait_state("switch_on_disabled")
        self._faulted = False

    @property
    def fault(self) -> int | None:
        """The newest error code (0x1003:1) if the drive is in fault, else ``None``."""
        if self.statusword & 0x0008:
            self._faulted = True
            return self._read(0x1003, 1)
        return None

    # ------------------------------------------------------------------ motion
    def move_to(self, degrees: float) -> None:
        """Go to an absolute angle of the output shaft, degrees, at once (change immediately).

        Raises
        ------
        Epos2LimitError
            The target lies outside the limits (nothing is sent).
        Epos2Fault
            The drive is (or was found) in fault.
        """
        deg = float(degrees)
        lo, hi = self.limits_deg
        if not (math.isfinite(deg) and lo <= deg <= hi):
            raise Epos2LimitError(f"target {degrees!r}° outside the limits [{lo}°, {hi}°]: "
                                  "refused (the cables must not wind up)")
        if self._faulted or self.fault is not None:
            raise Epos2Fault("the drive is in fault: fault_reset() first")
        counts = self.units.counts(deg)
        self.sent_targets.append(counts)
        self._write(0x607A, counts)
        self._write(0x6040, CW_ENABLE | CW_NEW_SETPOINT | CW_CHANGE_NOW)
        self._write(0x6040, CW_ENABLE)

    @property
    def position_deg(self) -> float:
        """The actual position (0x6064), output degrees."""
        return self.units.degrees(self._read(0x6064))

    @property
    def target_reached(self) -> bool:
        """Statusword bit 10."""
        return bool(self.statusword & 0x0400)
