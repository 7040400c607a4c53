"""The live loop: a Hokuyo, the sweep motor on an EPOS2, and the Mapper.

The :class:`SweepController` drives the motor back and forth between the limits of the
configured mode (the same :func:`~baywindow.motion.sweep.sweep_limits` the simulator uses) and
tags each scan with the motor angle at its first and last beam. :class:`EmulatedRig` puts the
URG emulator and a virtual EPOS2 on a simulated scene, in lockstep on one emulated clock, so
the whole live path runs with no device attached and faster than real time.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .config import Config
from .geometry import Pose2D
from .mapper import Mapper
from .motion.sweep import sweep_limits

__all__ = ["EmulatedRig", "SweepController", "run_live"]


class SweepController:
    """Send the motor to the sweep limits of ``config``'s mode, back and forth.

    ``motor`` is an :class:`~baywindow.hw.epos2.Epos2` (or anything with ``move_to(deg)``,
    ``target_reached`` and ``position_deg``)."""

    def __init__(self, motor, config: Config) -> None:
        lo, hi = (math.degrees(v) for v in sweep_limits(config))
        self.motor = motor
        self.low, self.high = lo, hi
        self._next = hi

    def start(self) -> None:
        """Send the first target."""
        self.motor.move_to(self._next)

    def update(self) -> bool:
        """Send the next target when the current one is reached; return whether it did."""
        if self.motor.target_reached:
            self._next = self.low if self._next == self.high else self.high
            self.motor.move_to(self._next)
            return True
        return False

    @property
    def angle(self) -> float:
        """The motor angle now, radians."""
        return math.radians(self.motor.position_deg)


class EmulatedRig:
    """The URG emulator and a virtual EPOS2 on one emulated clock, over a simulated scene.

    Scan ``k`` starts at ``k · 0.1`` s; its ranges are ray-cast with the virtual drive's angle
    at every beam's time. The emulator waits for the live loop to finish a scan before it makes
    the next one (:meth:`scan_done`), so the loop reads the motor angle of the scan it has.
    """

    def __init__(self, scene, config: Config, *, noise: float = 0.01, channel: str = "baywindow",
                 node_id: int = 1, seed: int = 0) -> None:
        import canopen

        from .hw.epos2_emulator import EmulatedClock, VirtualEpos2
        from .hw.urg_emulator import URGEmulator
        from .sim.simulator import URG04LX, Simulation

        self.clock = EmulatedClock()
        self.sim = Simulation(scene, config, sensor=URG04LX(noise=noise), seed=seed)
        self.drive_network = canopen.Network()
        self.drive_network.connect(interface="virtual", channel=channel)
        self.drive = VirtualEpos2(self.drive_network, node_id, clock=self.clock)
        self._ready = threading.Semaphore(1)
        self.urg = URGEmulator(self._ranges)
        self.channel, self.node_id = channel, node_id

    @property
    def url(self) -> str:
        """The URG emulator's pyserial URL."""
        return self.urg.url

    def _ranges(self, k: int) -> np.ndarray:
        self._ready.acquire(timeout=5.0)
        sen = self.sim.sensor
        t = k * sen.scan_time + np.arange(sen.beams) * sen.time_increment
        theta = np.radians(np.broadcast_to(self.drive.angle_deg(t), t.shape))
        rho = self.sim.cast_scan(theta, np.zeros((sen.beams, 3)))
        self.clock.t = float(t[-1])  # the loop reads the motor as the last beam is taken
        return np.round(rho * 1000.0).astype(np.int64)

    def scan_done(self) -> None:
        """The loop has processed a scan: let the emulator make the next."""
        self._ready.release()

    def close(self) -> None:
        """Stop the emulators."""
        self._ready.release()
        self.urg.close()
        self.drive_network.disconnect()

    def __enter__(self) -> EmulatedRig:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


@dataclass
class LiveStats:
    """What a live run did."""

    scans: int = 0
    targets: int = 0


def run_live(hokuyo, motor, config: Config, *, duration: float,
             odometry: Callable[[float], Pose2D] | None = None,
             after_scan: Callable[[], None] | None = None,
             progress: Callable[[int], None] | None = None) -> tuple[Mapper, LiveStats]:
    """Map live for ``duration`` seconds of sensor time.

    ``odometry(t)`` gives the robot's pose at time ``t`` (a stationary robot by default). The
    motor angle at a scan's last beam is read as the scan arrives; its first beam takes the
    previous reading (linear in between).
    """
    mapper = Mapper(config)
    ctrl = SweepController(motor, config)
    stats = LiveStats()
    ctrl.start()
    stats.targets += 1
    prev = ctrl.angle
    t0 = None
    odom = odometry or (lambda _t: Pose2D())
    for scan in hokuyo.scans():
        angle = ctrl.angle
        t0 = scan.stamp if t0 is None else t0
        t_last = scan.stamp + (len(scan) - 1) * scan.time_increment
        mapper.process(scan, (prev, angle), odom(scan.stamp), odom(t_last))
        prev = angle
        stats.scans += 1
        if ctrl.update():
            stats.targets += 1
        if progress is not None:
            progress(stats.scans)
        if after_scan is not None:
            after_scan()
        if scan.stamp - t0 >= duration - 1e-9:
            break
    mapper.integrate()
    return mapper, stats
