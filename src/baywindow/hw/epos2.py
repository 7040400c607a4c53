"""The Maxon EPOS2 in profile position mode over CANopen (CiA 301 / CiA 402), through the
``canopen`` package on any python-can interface (socketcan, pcan, kvaser, ixxat, virtual).

The EPOS2's USB port speaks maxon's own protocol, not CANopen: this driver needs a CAN adapter
on the drive's CAN connector. Everything goes by SDO. The object dictionary entries it uses
are read from the EDS the project ships for the virtual drive (:func:`epos2_od`,
``epos2_virtual.eds``); the driver uses only entries a real EPOS2 has. Degrees are the motor's
user-facing unit (the output shaft, after the gearhead); counts are the drive's.

**Cable safety**: a target outside the configured angle limits is refused with
:class:`Epos2LimitError` before anything reaches the bus, and the limits are also written to
the drive's software position limits (0x607D). A fault stops all commanding until
:meth:`Epos2.fault_reset`.

:class:`Epos2` is a :class:`~baywindow.hw.contracts.SweepMotor`; its errors are
:class:`~baywindow.hw.contracts.HardwareError` subclasses. ``canopen`` (the ``hw`` extra) is
imported when a bus or a drive is opened, not with this module; without it that raises
:class:`~baywindow.hw.contracts.MissingDependencyError` with the install hint.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any

from .contracts import HardwareError, MissingDependencyError, MotorFault, require_module

if TYPE_CHECKING:
    import canopen

__all__ = ["EDS_PATH", "STATUS", "Epos2", "Epos2BusError", "Epos2Error", "Epos2Fault",
           "Epos2LimitError", "Epos2MissingDependency", "Epos2NoResponse", "epos2_od",
           "open_network"]

#: the EDS of the virtual EPOS2 (the entries the driver and the emulator use)
EDS_PATH = Path(__file__).with_name("epos2_virtual.eds")

#: CiA 402 statusword values (masked with 0x006F) of the states the driver walks through
STATUS = {"switch_on_disabled": 0x0040, "ready_to_switch_on": 0x0021, "switched_on": 0x0023,
          "operation_enabled": 0x0027, "fault": 0x0008}
CW_SHUTDOWN, CW_SWITCH_ON, CW_ENABLE, CW_DISABLE, CW_FAULT_RESET = 0x06, 0x07, 0x0F, 0x00, 0x80
CW_NEW_SETPOINT, CW_CHANGE_NOW = 0x10, 0x20
SW_SETPOINT_ACK = 0x1000


class Epos2Error(HardwareError):
    """Talking to the drive failed: an SDO abort, a timeout, an unexpected state."""

    role = "sweep motor"


class Epos2Fault(Epos2Error, MotorFault):
    """The drive is in fault; nothing is commanded until :meth:`Epos2.fault_reset`."""


class Epos2LimitError(Epos2Error, ValueError):
    """A target outside the configured angle limits (the cables would wind up)."""


class Epos2BusError(Epos2Error):
    """The CAN bus could not be opened; the message names ``INTERFACE:CHANNEL``."""


class Epos2NoResponse(Epos2Error):
    """The drive did not answer an SDO; the message names the node id and the bitrate and
    says what to check (wiring, node id, bitrate)."""


class Epos2MissingDependency(Epos2Error, MissingDependencyError):
    """``canopen`` (the ``hw`` extra) is not installed; the message gives the install
    command."""


def _canopen() -> ModuleType:
    """The ``canopen`` module, imported on first use."""
    try:
        return require_module("canopen", "the EPOS2 driver")
    except MissingDependencyError as exc:
        raise Epos2MissingDependency(str(exc), name=exc.name) from exc.__cause__


def open_network(can: str, *, bitrate: int | None = None) -> canopen.Network:
    """A ``canopen.Network`` connected to the CAN bus ``INTERFACE:CHANNEL``
    (``socketcan:can0``, ``pcan:PCAN_USBBUS1``, ``virtual:test``).

    Parameters
    ----------
    can : str
        python-can interface and channel, separated by a colon.
    bitrate : int, optional
        Bits/s (1000000 … 125000 for an EPOS2); ``None`` leaves the adapter's setting
        (socketcan takes it from ``ip link``).

    Raises
    ------
    Epos2BusError
        The text is malformed or the bus cannot be opened; the message names the bus.
    Epos2MissingDependency
        ``canopen`` is not installed.
    """
    interface, sep, channel = str(can).partition(":")
    if not (sep and interface and channel):
        raise Epos2BusError(f"CAN bus {can!r}: give it as INTERFACE:CHANNEL, e.g. "
                            "socketcan:can0")
    network = _canopen().Network()
    kwargs: dict[str, Any] = {} if bitrate is None else {"bitrate": int(bitrate)}
    try:
        network.connect(interface=interface, channel=channel, **kwargs)
    except Exception as exc:  # python-can raises OSError, ValueError, CanError, ImportError…
        raise Epos2BusError(f"cannot open the CAN bus {interface}:{channel}: {exc}") from None
    # recorded on the network for the drivers' error messages
    setattr(network, "baywindow_bus", f"{interface}:{channel}")  # noqa: B010
    setattr(network, "baywindow_bitrate", bitrate)  # noqa: B010
    return network


def epos2_od() -> canopen.ObjectDictionary:
    """The object dictionary of the virtual EPOS2, from the shipped EDS (a fresh copy).

    Raises
    ------
    Epos2MissingDependency
        ``canopen`` is not installed.
    """
    od: canopen.ObjectDictionary = _canopen().import_od(str(EDS_PATH))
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
        Seconds to wait for a state change or a set-point acknowledge.
    bitrate : int, optional
        The bus's bitrate, bits/s, for error messages (:func:`open_network` records it).

    Raises
    ------
    Epos2LimitError
        Bad ``limits_deg``.
    Epos2MissingDependency
        ``canopen`` is not installed.
    """

    def __init__(self, network: canopen.Network, node_id: int, *,
                 limits_deg: tuple[float, float] = (-90.0, 90.0),
                 counts_per_degree: float = 2000 * 79 / 360, gear: float = 79.0,
                 turn_time: float = 6.67, acceleration_deg: float = 180.0,
                 timeout: float = 1.0, bitrate: int | None = None) -> None:
        lo, hi = (float(v) for v in limits_deg)
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi and hi - lo <= 360.0):
            raise Epos2LimitError(f"limits_deg = {limits_deg!r}: need min < max, at most 360° "
                                  "apart")
        self.units = Units(gear=gear, counts_per_degree=counts_per_degree)
        self.limits_deg = (lo, hi)
        self.turn_time = turn_time
        self.acceleration_deg = acceleration_deg
        self.timeout = timeout
        self.node_id = node_id
        self.bus = getattr(network, "baywindow_bus", None)
        self.bitrate = bitrate if bitrate is not None else getattr(network, "baywindow_bitrate",
                                                                   None)
        od = epos2_od()  # needs canopen: says how to install it before the network is used
        self.node = network.add_node(node_id, od)
        self._faulted = False
        self.sent_targets: list[int] = []  # every target written to 0x607A, in counts

    # ------------------------------------------------------------------ SDO access
    def _sdo_error(self, what: str, exc: Exception) -> Epos2Error:
        if isinstance(exc, _canopen().SdoCommunicationError) and "response" in str(exc).lower():
            rate = f"{self.bitrate} bit/s" if self.bitrate else "the bus's (not given)"
            on = f" on {self.bus}" if self.bus else ""
            return Epos2NoResponse(
                f"EPOS2 node {self.node_id}{on} did not answer ({what}: {exc}); check the CAN "
                f"wiring and termination, that the drive is powered, that its node id is "
                f"{self.node_id} and that its bitrate matches {rate} (0x2001, or its DIP "
                "switches)")
        return Epos2Error(f"{what}: {exc}")

    def _read(self, index: int, sub: int = 0) -> int:
        canopen = _canopen()
        try:
            entry = self.node.sdo[index]
            if sub or not hasattr(entry, "raw"):  # a record or an array
                entry = entry[sub]
            return int(entry.raw)
        except (canopen.SdoAbortedError, canopen.SdoCommunicationError, KeyError) as exc:
            raise self._sdo_error(f"reading 0x{index:04X}:{sub}", exc) from None

    def _write(self, index: int, value: int, sub: int = 0) -> None:
        canopen = _canopen()
        try:
            entry = self.node.sdo[index]
            if sub or not hasattr(entry, "raw"):  # a record or an array
                entry = entry[sub]
            entry.raw = int(value)
        except (canopen.SdoAbortedError, canopen.SdoCommunicationError, KeyError) as exc:
            raise self._sdo_error(f"writing 0x{index:04X}:{sub} = {value}", exc) from None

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

        The set-point handshake of CiA 402 profile position: wait until the drive can take a
        new set-point (statusword bit 12, set-point acknowledge, clear), write the target
        (0x607A), raise new set-point with change immediately (controlword 0x3F), **wait for
        the drive to acknowledge it (bit 12 set)**, then clear new set-point (0x0F). A drive
        that does not acknowledge within ``timeout`` raises :class:`Epos2Error`.

        Raises
        ------
        Epos2LimitError
            The target lies outside the limits (nothing is sent).
        Epos2Fault
            The drive is (or was found) in fault.
        Epos2Error
            No set-point acknowledge within ``timeout``, or an SDO failed.
        """
        deg = float(degrees)
        lo, hi = self.limits_deg
        if not (math.isfinite(deg) and lo <= deg <= hi):
            raise Epos2LimitError(f"target {degrees!r}° outside the limits [{lo}°, {hi}°]: "
                                  "refused (the cables must not wind up)")
        if self._faulted or self.fault is not None:
            raise Epos2Fault("the drive is in fault: fault_reset() first")
        counts = self.units.counts(deg)
        self._wait_ack(False, "ready for a new set-point")
        self.sent_targets.append(counts)
        self._write(0x607A, counts)
        self._write(0x6040, CW_ENABLE | CW_NEW_SETPOINT | CW_CHANGE_NOW)
        self._wait_ack(True, "set-point acknowledge")
        self._write(0x6040, CW_ENABLE)

    def _wait_ack(self, want: bool, what: str) -> None:
        t_end = time.monotonic() + self.timeout
        while True:
            sw = self.statusword
            if bool(sw & SW_SETPOINT_ACK) == want:
                return
            if sw & 0x0008:
                self._faulted = True
                raise Epos2Fault(f"drive in fault waiting for {what} (statusword 0x{sw:04X})")
            if time.monotonic() > t_end:
                raise Epos2Error(f"no {what} (statusword bit 12 "
                                 f"{'set' if want else 'clear'}) within {self.timeout} s: "
                                 f"statusword 0x{sw:04X}")
            time.sleep(0.001)

    @property
    def position_deg(self) -> float:
        """The actual position (0x6064), output degrees."""
        return self.units.degrees(self._read(0x6064))

    @property
    def target_reached(self) -> bool:
        """Statusword bit 10."""
        return bool(self.statusword & 0x0400)
