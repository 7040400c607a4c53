"""What the live loop needs from hardware: a scan source and a sweep motor, and the errors
hardware raises (docs/hardware-contracts.md).

:func:`~baywindow.live.run_live`, :class:`~baywindow.live.SweepController` and ``baywindow
run`` are typed by the two Protocols below, not by the drivers that ship with baywindow. A new
sensor or motor needs no base class: any object with these members will do (structural
typing; mypy checks it, and :func:`missing_members` says what an object lacks).

Units and frames: a scan's ranges are metres and its angles radians in the sensor's
``laser`` frame (:class:`~baywindow.scan.LaserScan`); its times are seconds on the clock the
odometry uses. The motor speaks degrees of its output shaft, the only place degrees appear
(the loop converts them to radians).

Errors: everything a driver raises because of its device (it does not answer, it answers
nonsense, it is in fault, a library it needs is missing) derives from :class:`HardwareError`;
``baywindow run`` prints such an error as one line and exits with code 2.
"""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Iterator
from types import ModuleType
from typing import ClassVar, Protocol, runtime_checkable

from ..scan import LaserScan

__all__ = ["HINT", "HardwareError", "MissingDependencyError", "MotorFault", "ScanSource",
           "SweepMotor", "missing_members", "require_members", "require_module"]

#: how to install the optional dependencies of the hardware drivers
HINT = 'pip install "baywindow[hw]"'


class HardwareError(Exception):
    """A device failed: it vanished, did not answer, answered something wrong, is in fault,
    or the library to talk to it is missing. The base class of every driver's errors.

    Attributes
    ----------
    role : str
        Which device failed, as the live loop sees it: ``"scan source"``, ``"sweep motor"``,
        or ``""`` when not known. A driver's error class sets it.
    """

    role: ClassVar[str] = ""


class MissingDependencyError(HardwareError, ModuleNotFoundError):
    """An optional dependency of a driver is not installed. ``name`` is the missing module;
    the message ends with the install command (:data:`HINT`)."""


class MotorFault(HardwareError):
    """The sweep motor reports a fault (:attr:`SweepMotor.fault`); it no longer sweeps."""

    role = "sweep motor"


def require_module(module: str, needed_by: str) -> ModuleType:
    """Import an optional dependency now, or say how to install it.

    Parameters
    ----------
    module : str
        The module to import (``"canopen"``, ``"serial"``).
    needed_by : str
        Who needs it, for the message (``"the EPOS2 driver"``).

    Raises
    ------
    MissingDependencyError
        The module cannot be imported; the message names it and :data:`HINT`.
    """
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise MissingDependencyError(f"{needed_by} needs the {module} package, which is not "
                                     f"installed: {HINT}", name=module) from exc


@runtime_checkable
class ScanSource(Protocol):
    """A 2D laser scanner that streams scans (the Hokuyo driver is one).

    The sensor sits on the sweep motor; each scan is one turn of its mirror, beam ``i`` at
    angle ``angle_min + i · angle_increment`` (radians, ``laser`` frame) and time
    ``stamp + i · time_increment`` (seconds).
    """

    def scans(self) -> Iterator[LaserScan]:
        """Stream scans until the caller stops iterating.

        Yields
        ------
        LaserScan
            In the order taken. ``stamp`` is the time of the first beam, seconds on the
            clock the odometry is stamped with (host time for a real device), increasing
            from scan to scan; ``time_increment`` is the time between beams (> 0 s), so
            ``beam_times`` are when each range was measured. Invalid beams are NaN, inf or
            outside ``[range_min, range_max]`` metres.

        Notes
        -----
        The caller closes the iterator (``close()``, as a generator has) when it stops
        early; a driver stops its stream there. Device failures raise
        :class:`HardwareError` subclasses.
        """
        ...


@runtime_checkable
class SweepMotor(Protocol):
    """The motor that sweeps the scanner, commanded by absolute angle (the EPOS2 driver is
    one). Angles are degrees of the output shaft, the sensor's angle about the sweep axis;
    0° is the mount's zero (``motor`` frame)."""

    @property
    def limits_deg(self) -> tuple[float, float]:
        """``(low, high)``: the angles it may be sent to, degrees; it refuses anything
        outside (so cables cannot wind up)."""
        ...

    def move_to(self, degrees: float) -> None:
        """Head for the absolute angle ``degrees`` now, replacing any target in progress;
        returns once the motor has taken the target, not when it is there.

        Raises
        ------
        ValueError
            ``degrees`` lies outside :attr:`limits_deg` (nothing is sent).
        HardwareError
            The motor is in fault or cannot be reached.
        """
        ...

    @property
    def target_reached(self) -> bool:
        """Whether the motor stands at its last target (``False`` while it moves or in
        fault)."""
        ...

    @property
    def position_deg(self) -> float:
        """The shaft's angle now, degrees."""
        ...

    @property
    def fault(self) -> int | None:
        """The motor's error code if it is in fault (it has stopped), else ``None``."""
        ...


def _members(protocol: type) -> list[str]:
    return [name for name in vars(protocol) if not name.startswith("_")]


def missing_members(obj: object, protocol: type) -> list[str]:
    """The members of ``protocol`` (:class:`ScanSource`, :class:`SweepMotor`) that ``obj``
    lacks, without calling anything (``isinstance`` on Python 3.11 reads every property,
    which for a motor means a bus round trip each)."""
    absent = object()
    return [name for name in _members(protocol)
            if inspect.getattr_static(obj, name, absent) is absent]


def require_members(obj: object, protocol: type, role: str) -> None:
    """Raise ``TypeError`` naming ``role`` and the missing members if ``obj`` does not have
    every member of ``protocol``."""
    lacking = missing_members(obj, protocol)
    if lacking:
        raise TypeError(f"{role}: a {type(obj).__name__} is not a {protocol.__name__}: it "
                        f"lacks {', '.join(lacking)} (a {protocol.__name__} has "
                        f"{', '.join(_members(protocol))})")
