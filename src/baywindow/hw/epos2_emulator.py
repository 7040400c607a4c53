"""A virtual EPOS2: a ``canopen.LocalNode`` on a python-can bus (the ``virtual`` interface in
tests) that follows the CiA 402 state machine and moves its position along the profile
position motion (velocity, acceleration) of the targets it is sent.

Time comes from a clock callable, wall time by default; an :class:`EmulatedClock` lets the live
loop run faster than real time. Every target the drive receives is kept in
:attr:`VirtualEpos2.received_targets`, so tests can prove what reached the bus.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import numpy as np

from ..motion.sweep import ProfileMotion
from .epos2 import CW_FAULT_RESET, CW_NEW_SETPOINT, epos2_od

__all__ = ["EmulatedClock", "VirtualEpos2"]

SW_TARGET_REACHED = 0x0400
SW_SETPOINT_ACK = 0x1000
#: the statuswords an EPOS2 shows in each state (PROTOCOLS.md)
TYPICAL = {"switch_on_disabled": 0x0140, "ready_to_switch_on": 0x0121, "switched_on": 0x0123,
           "operation_enabled": 0x0137, "fault": 0x0108}


class EmulatedClock:
    """A clock that only moves when told to (seconds)."""

    def __init__(self, start: float = 0.0) -> None:
        self.t = float(start)
        self._lock = threading.Lock()

    def __call__(self) -> float:
        with self._lock:
            return self.t

    def advance(self, dt: float) -> None:
        """Move the clock forward by ``dt`` seconds."""
        with self._lock:
            self.t += dt


class VirtualEpos2:
    """An EPOS2 on ``network`` (a connected ``canopen.Network``) at ``node_id``.

    Parameters
    ----------
    network : canopen.Network
    node_id : int
    clock : callable
        Seconds now (``time.monotonic`` by default).
    counts_per_degree, gear : float
        As the real drive is configured (for the profile's rpm ↔ counts/s).
    """

    def __init__(self, network, node_id: int, *, clock: Callable[[], float] | None = None,
                 counts_per_degree: float = 2000 * 79 / 360, gear: float = 79.0) -> None:
        self.clock = clock or time.monotonic
        self.cpd = counts_per_degree
        self.gear = gear
        self.state = "switch_on_disabled"
        self.controlword = 0
        self.mode = 0
        self.error = 0
        self.received_targets: list[int] = []
        self._move: tuple[float, ProfileMotion] | None = None
        self._hold = 0.0  # degrees, when not moving
        self._ack = False
        self.node = network.create_node(node_id, epos2_od())
        self.node.add_write_callback(self._on_write)
        self.node.add_read_callback(self._on_read)

    # ------------------------------------------------------------------ motion
    def angle_deg(self, t=None):
        """Output-shaft angle at time(s) ``t`` (now by default), degrees."""
        t = self.clock() if t is None else t
        if self._move is None:
            return self._hold
        t0, move = self._move
        out = move.position(np.asarray(t, dtype=np.float64) - t0)
        return float(out) if np.ndim(out) == 0 else out

    def _moving_done(self) -> bool:
        if self._move is None:
            return True
        t0, move = self._move
        return self.clock() - t0 >= move.duration

    def _profile(self) -> tuple[float, float]:
        data = self.node.sdo
        vel_rpm = int(data[0x6081].raw)
        acc_rpm_s = int(data[0x6083].raw)
        vel = vel_rpm / self.gear * 6.0      # motor rpm → output deg/s
        acc = acc_rpm_s / self.gear * 6.0    # motor rpm/s → output deg/s²
        return max(vel, 1e-3), max(acc, 1e-3)

    def inject_fault(self, code: int = 0x8611) -> None:
        """Put the drive in fault (0x8611: following error), as the real one would."""
        self._hold = self.angle_deg()
        self._move = None
        self.state = "fault"
        self.error = code

    # ------------------------------------------------------------------ SDO callbacks
    def _statusword(self) -> int:
        sw = TYPICAL[self.state]
        if self.state == "operation_enabled" and self._moving_done():
            sw |= SW_TARGET_REACHED
        if self._ack:
            sw |= SW_SETPOINT_ACK
        return sw

    def _on_read(self, index: int, subindex: int, od):
        if index == 0x6041:
            return self._statusword()
        if index == 0x6064:
            return round(self.angle_deg() * self.cpd)
        if index == 0x606C:
            return 0
        if index == 0x6061:
            return self.mode
        if index == 0x1001:
            return 1 if self.state == "fault" else 0
        if index == 0x1003:
            return (1 if self.error else 0) if subindex == 0 else self.error
        return None

    def _on_write(self, index: int, subindex: int, od, data: bytes) -> None:
        value = od.decode_raw(data)
        if index == 0x6060:
            self.mode = value
        elif index == 0x6040:
            self._control(value)

    def _control(self, cw: int) -> None:
        prev = self.controlword
        self.controlword = cw
        if self.state == "fault":
            if cw & CW_FAULT_RESET and not prev & CW_FAULT_RESET:  # rising edge of bit 7
                self.state = "switch_on_disabled"
                self.error = 0
            return
        low = cw & 0x0F
        if low == 0x06:
            self.state = "ready_to_switch_on"
        elif low == 0x07 and self.state in ("ready_to_switch_on", "operation_enabled"):
            self.state = "switched_on"
        elif low == 0x0F and self.state in ("switched_on", "operation_enabled"):
            self.state = "operation_enabled"
        elif low in (0x00, 0x02) or not cw & 0x02:
            self._hold = self.angle_deg()
            self._move = None
            self.state = "switch_on_disabled"
        if (self.state == "operation_enabled" and self.mode == 1
                and cw & CW_NEW_SETPOINT and not prev & CW_NEW_SETPOINT):
            target = int(self.node.sdo[0x607A].raw)
            self.received_targets.append(target)
            now = self.clock()
            start = self.angle_deg(now)  # change immediately: from wherever it is now
            vel, acc = self._profile()
            goal = target / self.cpd
            if abs(goal - start) < 1e-9:
                self._hold, self._move = goal, None
            else:
                self._move = (now, ProfileMotion(start, goal, vel, acc))
            self._hold = goal
            self._ack = True
        elif not cw & CW_NEW_SETPOINT:
            self._ack = False
