"""The hardware contracts (baywindow.hw.contracts): the live loop takes any scan source and any
sweep motor that has the Protocols' members; the shipped drivers have them; every driver error
is a HardwareError, which the CLI prints as one line; the optional dependencies are imported
only when a device is opened."""

import inspect
import math
import os
import subprocess
import sys
import textwrap
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from baywindow import Config, LaserScan, cli
from baywindow.hw import (
    HardwareError,
    MissingDependencyError,
    MotorFault,
    ScanSource,
    SweepMotor,
    missing_members,
)
from baywindow.live import SweepController, run_live
from baywindow.motion.sweep import sweep_limits

ROOT = Path(__file__).resolve().parents[1]


# ---------------------------------------------------------------- fakes (no baywindow base class)
class Clock:
    t = 0.0


class FakeScanner:
    """A scan source of its own: a URG-like fan of ranges 2 m, ten scans a second, whose
    stream records being closed."""

    def __init__(self, clock: Clock, count: int = 1000, t0: float = 500.0) -> None:
        self.clock, self.count, self.t0 = clock, count, t0
        clock.t = t0
        self.yielded = 0
        self.closed = False

    def scans(self) -> Iterator[LaserScan]:
        try:
            for k in range(self.count):
                stamp = self.t0 + 0.1 * k
                self.clock.t = stamp + 0.1  # the loop reads the motor after the last beam
                self.yielded += 1
                yield LaserScan(ranges=np.full(682, 2.0), angle_min=math.radians(-119.5),
                                angle_increment=2 * math.pi / 1024, time_increment=0.1 / 1024,
                                range_min=0.02, range_max=5.6, stamp=stamp, scan_time=0.1)
        finally:
            self.closed = True


class FakeMotor:
    """A sweep motor of its own: 60 °/s towards the target on the scanner's clock; it can be
    told to fault at a time."""

    def __init__(self, clock: Clock, limits: tuple[float, float] = (-90.0, 90.0),
                 fault_at: float | None = None) -> None:
        self.clock = clock
        self.limits_deg = limits
        self.targets: list[float] = []
        self._pos, self._goal = 0.0, 0.0
        self._t: float | None = None
        self.fault_at = fault_at

    def _advance(self) -> None:
        t = self.clock.t
        if self._t is not None:
            if self.fault_at is not None and t >= self.fault_at:
                t = self.fault_at  # stopped where the fault caught it
            step = 60.0 * max(t - self._t, 0.0)
            d = self._goal - self._pos
            self._pos += max(-step, min(step, d))
        self._t = t

    def move_to(self, degrees: float) -> None:
        lo, hi = self.limits_deg
        if not lo <= degrees <= hi:
            raise ValueError(f"{degrees} outside {self.limits_deg}")
        self._advance()
        self._goal = degrees
        self.targets.append(degrees)

    @property
    def target_reached(self) -> bool:
        self._advance()
        return self.fault is None and abs(self._pos - self._goal) < 1e-9

    @property
    def position_deg(self) -> float:
        self._advance()
        return self._pos

    @property
    def fault(self) -> int | None:
        at = self.fault_at
        return 0x8611 if at is not None and self.clock.t >= at else None


class MotorWithoutFault:
    limits_deg = (-90.0, 90.0)

    def move_to(self, degrees: float) -> None:
        raise AssertionError("nothing may be sent to a motor that was refused")

    target_reached = True
    position_deg = 0.0


# ---------------------------------------------------------------- the loop takes any implementation
def test_run_live_takes_a_scan_source_and_motor_of_its_own():
    clock = Clock()
    scanner, motor = FakeScanner(clock), FakeMotor(clock)
    cfg = Config()
    lo, hi = (math.degrees(v) for v in sweep_limits(cfg))
    mapper, stats = run_live(scanner, motor, cfg, duration=6.0)
    assert stats.scans == mapper.scans == scanner.yielded == 61  # 0 … 6.0 s of stamps
    assert scanner.closed  # the stream was closed when the run ended
    assert mapper.points > 10_000  # the ranges reached the map
    # the sweep: high first, then back and forth, every target sent once it was reached
    assert motor.targets[:3] == [pytest.approx(hi), pytest.approx(lo), pytest.approx(hi)]
    assert stats.targets == len(motor.targets)
    # at 60 °/s, 0 → 66.1° takes 1.10 s and 132.2° 2.20 s; each arrival is seen at the next
    # scan's update (every 0.1 s, after its last beam): targets at 0, 1.2, 3.5 and 5.8 s
    assert len(motor.targets) == 4


def test_the_fakes_and_the_shipped_drivers_satisfy_the_protocols(emulated_devices):
    clock = Clock()
    assert isinstance(FakeScanner(clock), ScanSource)
    assert isinstance(FakeMotor(clock), SweepMotor)
    assert not isinstance(MotorWithoutFault(), SweepMotor)
    assert missing_members(MotorWithoutFault(), SweepMotor) == ["fault"]
    urg, epos2 = emulated_devices
    assert isinstance(urg, ScanSource) and missing_members(urg, ScanSource) == []
    assert isinstance(epos2, SweepMotor) and missing_members(epos2, SweepMotor) == []


@pytest.fixture
def emulated_devices():
    """The Hokuyo driver on the URG emulator, the EPOS2 driver on the virtual EPOS2."""
    import canopen

    from baywindow.hw.epos2 import Epos2
    from baywindow.hw.epos2_emulator import VirtualEpos2
    from baywindow.hw.hokuyo import Hokuyo
    from baywindow.hw.urg_emulator import URGEmulator

    channel = f"contracts-{os.getpid()}"
    drive_net, host_net = canopen.Network(), canopen.Network()
    drive_net.connect(interface="virtual", channel=channel)
    host_net.connect(interface="virtual", channel=channel)
    VirtualEpos2(drive_net, 3)
    motor = Epos2(host_net, 3, limits_deg=(-70.0, 70.0))
    motor.enable()
    emu = URGEmulator(lambda k: np.full(682, 1500))
    urg = Hokuyo(emu.url)
    yield urg, motor
    urg.close()
    emu.close()
    host_net.disconnect()
    drive_net.disconnect()


def test_a_motor_without_a_member_is_refused_by_name():
    with pytest.raises(TypeError, match=r"motor: a MotorWithoutFault .* lacks fault"):
        SweepController(MotorWithoutFault(), Config())
    clock = Clock()
    with pytest.raises(TypeError, match="scanner: a object is not a ScanSource: it lacks scans"):
        run_live(object(), FakeMotor(clock), Config(), duration=1.0)


def test_a_sweep_beyond_the_motors_limits_is_refused_before_anything_is_sent():
    motor = FakeMotor(Clock(), limits=(-45.0, 45.0))
    with pytest.raises(ValueError, match=r"to 66\.0958° \(V_WINDOW\) leaves the motor's "
                                         r"limits \[-45°, 45°\]"):
        SweepController(motor, Config())
    assert motor.targets == []


# ---------------------------------------------------------------- a motor fault ends the run
def test_a_motor_fault_ends_the_run_instead_of_mapping_one_plane():
    # before: the controller only waited for target_reached, which a faulted drive never
    # reports, so the run went on for its whole duration with the sensor standing still
    clock = Clock()
    scanner, motor = FakeScanner(clock), FakeMotor(clock, fault_at=502.0)
    with pytest.raises(MotorFault, match="0x8611"):
        run_live(scanner, motor, Config(), duration=10.0)
    assert scanner.yielded == 20  # the scan taken when the fault was seen ended it
    assert scanner.closed


def test_an_emulated_drive_fault_ends_the_live_run():
    import canopen

    from baywindow.hw.epos2 import Epos2
    from baywindow.hw.hokuyo import Hokuyo
    from baywindow.live import EmulatedRig
    from baywindow.sim import closed_room

    cfg = Config.from_dict({"sensor": {"mount_z": 0.4}})
    lo, hi = (math.degrees(v) for v in sweep_limits(cfg))
    done = []
    with EmulatedRig(closed_room(), cfg, channel=f"contracts-fault-{os.getpid()}") as rig:
        net = canopen.Network()
        net.connect(interface="virtual", channel=rig.channel)
        try:
            motor = Epos2(net, rig.node_id, limits_deg=(lo, hi))
            motor.enable()

            def after_scan():
                done.append(1)
                if len(done) == 5:
                    rig.drive.inject_fault(0x8611)
                rig.scan_done()

            with Hokuyo(rig.url) as urg, pytest.raises(MotorFault, match="0x8611"):
                run_live(urg, motor, cfg, duration=10.0, after_scan=after_scan)
        finally:
            net.disconnect()
    assert len(done) == 5  # the next scan's update saw the fault


# ---------------------------------------------------------------- one base class for errors
def test_every_driver_error_is_a_hardware_error():
    import baywindow.hw.epos2 as epos2
    import baywindow.hw.hokuyo as hokuyo
    import baywindow.hw.scip as scip

    errors = [obj for mod in (epos2, hokuyo, scip) for obj in vars(mod).values()
              if inspect.isclass(obj) and issubclass(obj, Exception)]
    assert len(errors) >= 10
    assert all(issubclass(e, HardwareError) for e in errors), errors
    roles = {e.__name__: e.role for e in errors}
    assert {roles["HokuyoTimeout"], roles["ScipError"]} == {"scan source"}
    assert {roles["Epos2NoResponse"], roles["Epos2Fault"]} == {"sweep motor"}
    assert issubclass(epos2.Epos2Fault, MotorFault)
    assert issubclass(epos2.Epos2LimitError, ValueError)  # the Protocol's "outside the limits"


class LidarOnFire(HardwareError):
    """A third party's driver error, defined here."""


def test_the_cli_prints_a_hardware_error_as_one_line(monkeypatch, capsys):
    def verb(args):
        raise LidarOnFire("the mirror stopped\nsecond line of detail")

    monkeypatch.setattr(cli, "_run", verb)
    assert cli.main(["run", "--emulate"]) == 2
    err = capsys.readouterr().err
    assert err == "baywindow: LidarOnFire: the mirror stopped\n"


@pytest.mark.parametrize("role, where", [("scan source", "Hokuyo socket://127.0.0.1:"),
                                         ("sweep motor", "EPOS2 node 1 on virtual:"),
                                         ("", "hardware: ")])
def test_a_live_run_names_the_device_whose_error_it_was(monkeypatch, capsys, tmp_path, role,
                                                        where):
    class Failing(HardwareError):
        pass

    Failing.role = role

    class BrokenScanner:
        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return None

        def scans(self):
            raise Failing("it broke\nand more")
            yield

    import baywindow.live

    rigs = []

    class Rig(baywindow.live.EmulatedRig):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            rigs.append(self)

    monkeypatch.setattr(baywindow.live, "EmulatedRig", Rig)
    monkeypatch.setattr(cli, "_scan_source", lambda url: BrokenScanner())
    assert cli.main(["run", "--emulate", "--no-progress", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"baywindow: {where}")
    assert "it broke (check the device's cable" in err and "and more" not in err
    # the drive was enabled for the run, and disabled again after the failure
    assert rigs[0].drive.received_targets and rigs[0].drive.state == "switch_on_disabled"


# ---------------------------------------------------------------- optional dependencies, lazily
def python(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True,
                          text=True, check=False, timeout=120)


def test_the_drivers_import_without_canopen_and_opening_one_says_how_to_install_it():
    res = python("""
        import sys
        sys.modules["canopen"] = None  # as if the hw extra were not installed
        import baywindow.hw, baywindow.hw.epos2, baywindow.hw.epos2_emulator, baywindow.live
        from baywindow.hw import HardwareError
        from baywindow.hw.epos2 import Epos2, Epos2Error, epos2_od, open_network
        for call in (lambda: open_network("virtual:x"), lambda: Epos2(object(), 1), epos2_od):
            try:
                call()
            except Epos2Error as exc:
                assert isinstance(exc, HardwareError) and isinstance(exc, ModuleNotFoundError)
                assert exc.name == "canopen", exc.name
                print(exc)
            else:
                raise SystemExit("no error")
        """)
    assert res.returncode == 0, res.stderr
    lines = res.stdout.splitlines()
    assert len(lines) == 3
    assert all('canopen' in ln and ln.endswith('pip install "baywindow[hw]"') for ln in lines)


def test_the_hokuyo_imports_without_pyserial_and_opening_it_says_how_to_install_it():
    res = python("""
        import sys
        sys.modules["serial"] = None
        from baywindow.hw.hokuyo import Hokuyo, HokuyoError
        urg = Hokuyo("loop://", connect=False)  # built, not opened: no pyserial needed
        try:
            urg.open()
        except HokuyoError as exc:
            assert isinstance(exc, ModuleNotFoundError) and exc.name == "serial"
            print(exc)
        """)
    assert res.returncode == 0, res.stderr
    assert "pyserial" in res.stdout and res.stdout.strip().endswith('pip install "baywindow[hw]"')


def test_the_cli_without_canopen_gives_the_install_hint_in_one_line():
    res = python("""
        import sys
        sys.modules["canopen"] = None
        from baywindow.cli import main
        sys.exit(main(["run", "--emulate", "--duration", "1"]))
        """)
    assert res.returncode == 2
    assert res.stderr == 'baywindow run: needs canopen: pip install "baywindow[hw]"\n'


def test_missing_dependency_error_is_both_a_hardware_and_an_import_error():
    from baywindow.hw import require_module

    with pytest.raises(MissingDependencyError) as info:
        require_module("baywindow_no_such_module", "a test")
    assert isinstance(info.value, ImportError) and info.value.name == "baywindow_no_such_module"
    assert require_module("math", "a test") is math


# ---------------------------------------------------------------- mypy sees the same
def test_mypy_accepts_the_drivers_and_fakes_and_rejects_a_motor_without_fault(tmp_path,
                                                                             monkeypatch):
    from mypy import api

    monkeypatch.setenv("MYPYPATH", str(ROOT / "tests"))  # for the fakes of this file
    src = tmp_path / "uses_contracts.py"
    src.write_text(textwrap.dedent("""
        from baywindow.hw import ScanSource, SweepMotor
        from baywindow.hw.epos2 import Epos2
        from baywindow.hw.hokuyo import Hokuyo
        from test_hw_contracts import Clock, FakeMotor, FakeScanner, MotorWithoutFault

        def sources(h: Hokuyo, f: FakeScanner) -> list[ScanSource]:
            return [h, f]

        def motors(e: Epos2, f: FakeMotor) -> list[SweepMotor]:
            return [e, f]

        bad: SweepMotor = MotorWithoutFault()
        """))
    out, err, _ = api.run([str(src), "--follow-imports=silent", "--ignore-missing-imports",
                                "--cache-dir", str(tmp_path / "cache"), "--no-error-summary"])
    errors = [ln for ln in out.splitlines() if ": error:" in ln]
    assert len(errors) == 1, out + err
    assert f"{src.name}:13" in errors[0] and "MotorWithoutFault" in errors[0]
