"""A virtual EPOS2: a ``canopen.LocalNode`` on a python-can bus (the ``virtual`` interface in
tests) with the object dictionary of the shipped EDS (``epos2_virtual.eds``), the CiA 402
device state machine and profile position mode.

What it does (docs/hardware.md has the full list and what is not emulated):

* the state machine with every transition of CiA 402 figure "state machine" a drive in profile
  position needs, including the direct 3+4 (``0x0F`` from READY TO SWITCH ON), quick stop
  (QUICK STOP ACTIVE, stopping with 0x6085; ``0x0F`` re-enables, ``0x00`` disables) and fault
  reset on the rising edge of bit 7;
* profile position: new set-point (bit 4) with the set-point acknowledge handshake (statusword
  bit 12), change immediately (bit 5) or buffered (one set-point waits for the one in
  progress), relative (bit 6, from the previous target), halt (bit 8, stops with 0x6084 and
  resumes when cleared); trapezoidal motion from wherever the shaft is, at whatever speed;
* 0x607D enforced: a target beyond the software limits is clamped to them (statusword bit 11,
  internal limit active, while it is); the shaft never passes them;
* a fault (:meth:`VirtualEpos2.inject_fault`) stops the motor, enters FAULT, fills 0x1001 and
  0x1003 and sends an EMCY; a fault reset sends the EMCY "error reset";
* NMT: a boot-up message when created and after a reset node / reset communication, then
  PRE-OPERATIONAL; a reset node also resets the state machine and the parameters;
* read-only entries are read-only (SDO abort 0x06010002); 0x6060 takes only the modes 0x6502
  advertises (profile position) or 0, and the profile never exceeds 0x607F (aborts 0x06090030
  / 0x06090031).

Time comes from a clock callable, wall time by default; an :class:`EmulatedClock` lets the live
loop run faster than real time. Every target the drive receives is kept in
:attr:`VirtualEpos2.received_targets`, so tests can prove what reached the bus.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, overload

import numpy as np
import numpy.typing as npt

from .contracts import require_module
from .epos2 import epos2_od

if TYPE_CHECKING:
    import canopen

__all__ = ["EmulatedClock", "Trajectory", "VirtualEpos2"]

SW_READY, SW_SWITCHED_ON, SW_ENABLED, SW_FAULT = 0x0001, 0x0002, 0x0004, 0x0008
SW_VOLTAGE, SW_QUICK_STOP, SW_DISABLED = 0x0010, 0x0020, 0x0040
SW_REMOTE_EPOS = 0x0100  # EPOS2: bit 8 is set in every state (PROTOCOLS.md's typical values)
SW_TARGET_REACHED, SW_INTERNAL_LIMIT, SW_SETPOINT_ACK = 0x0400, 0x0800, 0x1000
CW_SWITCH_ON, CW_ENABLE_VOLTAGE, CW_QUICK_STOP, CW_ENABLE_OPERATION = 0x01, 0x02, 0x04, 0x08
CW_NEW_SETPOINT, CW_CHANGE_NOW, CW_RELATIVE, CW_FAULT_RESET, CW_HALT = 0x10, 0x20, 0x40, 0x80, \
    0x100
#: the statuswords an EPOS2 shows in each state (PROTOCOLS.md)
TYPICAL = {"switch_on_disabled": 0x0140, "ready_to_switch_on": 0x0121, "switched_on": 0x0123,
           "operation_enabled": 0x0137, "quick_stop_active": 0x0117, "fault": 0x0108}
READ_ONLY_ABORT, RANGE_ABORT, TOO_HIGH_ABORT = 0x06010002, 0x06090030, 0x06090031
SUPPORTED_MODES = {1: 0x0001}  # profile position only (0x6502 bit 0)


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


class Trajectory:
    """A motion of piecewise constant acceleration, degrees and seconds: segments
    ``(t0, p0, v0, a)`` each valid from ``t0`` to the next one's; the last holds for ever.

    Parameters
    ----------
    t, p : float
        At rest at ``p`` degrees from time ``t`` s.
    """

    def __init__(self, t: float, p: float) -> None:
        self.segs: list[tuple[float, float, float, float]] = [(t, p, 0.0, 0.0)]

    @property
    def end(self) -> float:
        """When the motion is over (the last segment starts)."""
        return self.segs[-1][0]

    def state(self, t: float) -> tuple[float, float]:
        """Position (degrees) and velocity (degrees/s) at time ``t``."""
        t0, p0, v0, a = self.segs[0]
        for seg in self.segs:
            if seg[0] <= t:
                t0, p0, v0, a = seg
            else:
                break
        dt = max(t - t0, 0.0)
        return p0 + v0 * dt + 0.5 * a * dt * dt, v0 + a * dt

    def position(self, t: npt.ArrayLike) -> np.ndarray:
        """Positions at the times ``t`` (array), degrees."""
        seg = np.asarray(self.segs, dtype=np.float64)
        t = np.asarray(t, dtype=np.float64)
        i = np.clip(np.searchsorted(seg[:, 0], t, side="right") - 1, 0, len(seg) - 1)
        dt = np.maximum(t - seg[i, 0], 0.0)
        return seg[i, 1] + seg[i, 2] * dt + 0.5 * seg[i, 3] * dt * dt

    #: Seconds of past motion a replan keeps: a query asks about the last scan's beams, not
    #: the hour before (the segments of every set-point kept made each query walk them all,
    #: slower and larger hour after hour of an emulated run).
    KEEP = 10.0

    def replan(self, t: float, segs: list[tuple[float, float, float, float]]) -> None:
        """Keep the motion before ``t`` and follow ``segs`` (starting at ``t``) from then;
        of the motion more than :attr:`KEEP` seconds before ``t`` only the segment that held
        then stays (an older time reads as that segment's start)."""
        kept = [s for s in self.segs if s[0] < t]
        first = 0
        for k, seg in enumerate(kept):
            if seg[0] <= t - self.KEEP:
                first = k
        self.segs = kept[first:] + segs

    @staticmethod
    def stop(t: float, p: float, v: float, dec: float) -> list[tuple[float, float, float, float]]:
        """Decelerate at ``dec`` from ``(p, v)`` at ``t`` to rest."""
        if abs(v) < 1e-12:
            return [(t, p, 0.0, 0.0)]
        a = -math.copysign(dec, v)
        tb = abs(v) / dec
        return [(t, p, v, a), (t + tb, p + v * tb + 0.5 * a * tb * tb, 0.0, 0.0)]

    @staticmethod
    def plan(t: float, p: float, v: float, goal: float, vmax: float, acc: float,
             dec: float) -> list[tuple[float, float, float, float]]:
        """Trapezoidal profile from ``(p, v)`` at ``t`` to rest at ``goal``: accelerate at
        ``acc`` up to ``vmax``, decelerate at ``dec``; a motion the wrong way or too fast to
        stop in time is first brought to rest."""
        d = goal - p
        if abs(d) < 1e-12 and abs(v) < 1e-12:
            return [(t, goal, 0.0, 0.0)]
        s = math.copysign(1.0, d if abs(d) >= 1e-12 else -v)
        x, u = s * d, s * v  # distance and speed towards the goal
        if u < -1e-12 or u * u / (2 * dec) > x + 1e-9:
            first = Trajectory.stop(t, p, v, dec)
            t1, p1 = first[-1][0], first[-1][1]
            return first[:-1] + Trajectory.plan(t1, p1, 0.0, goal, vmax, acc, dec)
        u = max(u, 0.0)
        out = []
        tc, pc = t, p
        if u > vmax:  # slow down to the profile velocity first
            t1 = (u - vmax) / dec
            out.append((tc, pc, s * u, -s * dec))
            pc += s * (u * t1 - 0.5 * dec * t1 * t1)
            tc += t1
            x -= u * t1 - 0.5 * dec * t1 * t1
            u = vmax
        vp = math.sqrt(max((x + u * u / (2 * acc)) / (1 / (2 * acc) + 1 / (2 * dec)), 0.0))
        vp = max(min(vp, vmax), u)
        t1 = (vp - u) / acc
        d1 = (vp * vp - u * u) / (2 * acc)
        d3 = vp * vp / (2 * dec)
        t2 = max(x - d1 - d3, 0.0) / vp if vp > 0 else 0.0
        t3 = vp / dec
        if t1 > 0:
            out.append((tc, pc, s * u, s * acc))
            pc += s * d1
            tc += t1
        if t2 > 0:
            out.append((tc, pc, s * vp, 0.0))
            pc += s * vp * t2
            tc += t2
        if t3 > 0:
            out.append((tc, pc, s * vp, -s * dec))
            tc += t3
        out.append((tc, goal, 0.0, 0.0))
        return out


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

    def __init__(self, network: canopen.Network, node_id: int, *,
                 clock: Callable[[], float] | None = None,
                 counts_per_degree: float = 2000 * 79 / 360, gear: float = 79.0) -> None:
        self.clock = clock or time.monotonic
        self.cpd = counts_per_degree
        self.gear = gear
        self.node_id = node_id
        self.received_targets: list[int] = []
        self.emcy_sent: list[int] = []
        self.node = network.create_node(node_id, epos2_od())
        self.node.add_write_callback(self._on_write)
        self.node.add_read_callback(self._on_read)
        self.network = network
        network.subscribe(0, self._on_nmt)  # after the node's own NMT handling
        self._lock = threading.RLock()
        self._reset_application(position=0.0)
        self._boot()

    def close(self) -> None:
        """Leave the bus (the node id is free again)."""
        self.network.unsubscribe(0, self._on_nmt)
        if self.network.get(self.node_id) is self.node:
            del self.network[self.node_id]

    # ------------------------------------------------------------------ life cycle
    def _reset_application(self, position: float) -> None:
        self.state = "switch_on_disabled"
        self.controlword = 0
        self.mode = 0
        self.error = 0
        self.history: list[int] = []
        self.traj = Trajectory(self.clock(), position)
        self._goal = position       # the newest accepted set-point, degrees (clamped)
        self._prev_target = 0       # counts, what relative set-points add to
        self._setpoint_ends: list[float] = []  # when each accepted set-point is done
        self._ack = False
        self._limited = False
        self._halted = False
        self.node.data_store.clear()

    def _boot(self) -> None:
        """Boot-up message, then PRE-OPERATIONAL (as after power-on or an NMT reset)."""
        self.node.nmt.send_command(0x81)  # INITIALISING: sends the boot-up message
        self.node.nmt.send_command(0x80)  # PRE-OPERATIONAL

    def _on_nmt(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if len(data) < 2 or data[1] not in (0, self.node_id) or data[0] not in (0x81, 0x82):
            return
        with self._lock:
            if data[0] == 0x81:  # reset node: the application too
                self._reset_application(position=self.angle_deg())
        self._boot()

    # ------------------------------------------------------------------ motion
    @overload
    def angle_deg(self, t: None = None) -> float: ...

    @overload
    def angle_deg(self, t: npt.ArrayLike) -> float | np.ndarray: ...

    def angle_deg(self, t: npt.ArrayLike | None = None) -> float | np.ndarray:
        """Output-shaft angle at time(s) ``t`` (now by default), degrees: a float for a
        scalar ``t``, an array for an array."""
        if t is None:
            return self.traj.state(self.clock())[0]
        out = self.traj.position(t)
        return float(out) if np.ndim(out) == 0 else out

    def _par(self, index: int, sub: int = 0) -> int:
        entry: Any = self.node.sdo[index]  # a variable, or a record/array to index by sub
        return int(entry.raw if sub == 0 else entry[sub].raw)

    def _profile(self) -> tuple[float, float, float]:
        """Profile velocity, acceleration, deceleration in output degrees/s (²)."""
        scale = 6.0 / self.gear  # motor rpm → output deg/s
        vel = min(self._par(0x6081), self._par(0x607F)) * scale
        return max(vel, 1e-3), max(self._par(0x6083) * scale, 1e-3), \
            max(self._par(0x6084) * scale, 1e-3)

    def _limits_counts(self) -> tuple[int, int]:
        return self._par(0x607D, 1), self._par(0x607D, 2)

    def _stop_motion(self, now: float, dec: float) -> None:
        p, v = self.traj.state(now)
        self.traj.replan(now, Trajectory.stop(now, p, v, dec))
        self._goal = self.traj.segs[-1][1]
        self._setpoint_ends = []

    def _go(self, now: float) -> None:
        """Head for the newest goal from wherever the shaft is, at whatever speed."""
        vel, acc, dec = self._profile()
        p, v = self.traj.state(now)
        self.traj.replan(now, Trajectory.plan(now, p, v, self._goal, vel, acc, dec))

    def inject_fault(self, code: int = 0x8611) -> None:
        """Put the drive in fault (0x8611: following error), as the real one would: the
        motor stops with the quick-stop deceleration, 0x1001/0x1003 record the error, and an
        EMCY goes out."""
        with self._lock:
            now = self.clock()
            self._stop_motion(now, max(self._par(0x6085) * 6.0 / self.gear, 1e-3))
            self.state = "fault"
            self.error = code
            self.history = [code, *self.history][:5]
            self._ack = False
        self.node.emcy.send(code, self._error_register())
        self.emcy_sent.append(code)

    def _error_register(self) -> int:
        return 0x01 if self.state == "fault" else 0x00

    # ------------------------------------------------------------------ SDO callbacks
    def _statusword(self) -> int:
        now = self.clock()
        sw = TYPICAL[self.state]
        if self.state == "operation_enabled" and self.mode == 1:
            p, v = self.traj.state(now)
            if self._halted:
                if abs(v) < 1e-9:
                    sw |= SW_TARGET_REACHED
            elif now >= self.traj.end and abs(p - self._goal) < 1e-9:
                sw |= SW_TARGET_REACHED
            if self._limited:
                sw |= SW_INTERNAL_LIMIT
            if self._ack and not self.controlword & CW_NEW_SETPOINT and not self._buffer_full(now):
                self._ack = False
            if self._ack:
                sw |= SW_SETPOINT_ACK
        return sw

    def _buffer_full(self, now: float) -> bool:
        self._setpoint_ends = [t for t in self._setpoint_ends if t > now]
        return len(self._setpoint_ends) >= 2

    def _on_read(self, index: int, subindex: int, od: canopen.objectdictionary.ODVariable
                 ) -> int | None:
        with self._lock:
            if index == 0x6041:
                return self._statusword()
            if index == 0x6064:
                return round(self.angle_deg() * self.cpd)
            if index == 0x606C:  # motor rpm
                return round(self.traj.state(self.clock())[1] / 6.0 * self.gear)
            if index == 0x6061:
                return self.mode
            if index == 0x1001:
                return self._error_register()
            if index == 0x1003:
                if subindex == 0:
                    return len(self.history)
                return self.history[subindex - 1] if subindex <= len(self.history) else 0
        return None

    def _on_write(self, index: int, subindex: int, od: canopen.objectdictionary.ODVariable,
                  data: bytes) -> None:
        canopen = require_module("canopen", "the virtual EPOS2")

        value = od.decode_raw(data)
        if not isinstance(value, int):  # the entries acted on below are all integers
            return
        with self._lock:
            if index == 0x6060:
                if value != 0 and value not in SUPPORTED_MODES:
                    raise canopen.SdoAbortedError(RANGE_ABORT)
                self.mode = value
            elif index == 0x6081 and value > self._par(0x607F):
                raise canopen.SdoAbortedError(TOO_HIGH_ABORT)
            elif index == 0x1003 and subindex == 0:
                if value != 0:
                    raise canopen.SdoAbortedError(RANGE_ABORT)
                self.history = []
            elif index == 0x607D and subindex in (1, 2):
                lo, hi = self._limits_counts()
                lo, hi = (value, hi) if subindex == 1 else (lo, value)
                if lo > hi:
                    raise canopen.SdoAbortedError(RANGE_ABORT)
            elif index == 0x6040:
                self._control(value)

    # ------------------------------------------------------------------ state machine
    def _control(self, cw: int) -> None:
        prev = self.controlword
        self.controlword = cw
        now = self.clock()
        if self.state == "fault":
            if cw & CW_FAULT_RESET and not prev & CW_FAULT_RESET:  # rising edge of bit 7
                self.state = "switch_on_disabled"
                self.error = 0
                self.node.emcy.reset(0)
            return
        if cw & CW_FAULT_RESET:
            return  # no transition while bit 7 is set
        _, _, dec = self._profile()
        was = self.state
        ev, qs, so, eo = (bool(cw & CW_ENABLE_VOLTAGE), bool(cw & CW_QUICK_STOP),
                          bool(cw & CW_SWITCH_ON), bool(cw & CW_ENABLE_OPERATION))
        if not ev:                                   # disable voltage: 7, 9, 10, 12
            self.state = "switch_on_disabled"
        elif not qs:                                 # quick stop: 7, 10, 11
            self.state = "quick_stop_active" if was in ("operation_enabled",
                                                        "quick_stop_active") \
                else "switch_on_disabled"
        elif not so:                                 # shutdown: 2, 6, 8
            if was != "quick_stop_active":
                self.state = "ready_to_switch_on"
        elif not eo:                                 # switch on / disable operation: 3, 5
            if was in ("ready_to_switch_on", "operation_enabled"):
                self.state = "switched_on"
        elif was in ("ready_to_switch_on", "switched_on", "quick_stop_active",
                     "operation_enabled"):           # enable operation: 3+4, 4, 16
            self.state = "operation_enabled"
        if was == "operation_enabled" and self.state == "quick_stop_active":
            self._stop_motion(now, max(self._par(0x6085) * 6.0 / self.gear, 1e-3))
            self._ack = False
        elif was == "operation_enabled" and self.state != "operation_enabled":
            self._stop_motion(now, dec)
            self._ack = False
        if self.state == "operation_enabled" and was != "operation_enabled":
            p, _ = self.traj.state(now)
            self._goal = p
            self._setpoint_ends = []
        if self.state != "operation_enabled" or self.mode != 1:
            return
        # profile position
        halt = bool(cw & CW_HALT)
        if halt and not self._halted:
            self._halted = True
            p, v = self.traj.state(now)
            self.traj.replan(now, Trajectory.stop(now, p, v, dec))
            self._setpoint_ends = []
        elif not halt and self._halted:
            self._halted = False
            self._go(now)
            self._setpoint_ends = [self.traj.end]
        if cw & CW_NEW_SETPOINT and not prev & CW_NEW_SETPOINT:
            self._new_setpoint(cw, now)

    def _new_setpoint(self, cw: int, now: float) -> None:
        immediate = bool(cw & CW_CHANGE_NOW)
        if not immediate and self._buffer_full(now):
            return  # not acknowledged: the host must wait for bit 12 to clear
        target = self._par(0x607A)
        self.received_targets.append(target)
        if cw & CW_RELATIVE:
            target = self._prev_target + target
        self._prev_target = target
        lo, hi = self._limits_counts()
        clamped = min(max(target, lo), hi)
        self._limited = clamped != target
        goal = clamped / self.cpd
        self._ack = True
        vel, acc, dec = self._profile()
        busy = now < self.traj.end and bool(self._setpoint_ends)
        if immediate or not busy or self._halted:
            self._goal = goal
            if not self._halted:
                self._go(now)
            self._setpoint_ends = [self.traj.end]
        else:  # buffered: starts when the motion in progress is done
            t_end, p_end = self.traj.end, self.traj.segs[-1][1]
            self._goal = goal
            self.traj.replan(t_end, Trajectory.plan(t_end, p_end, 0.0, goal, vel, acc, dec))
            self._setpoint_ends.append(self.traj.end)

