"""The EPOS2 driver against the virtual EPOS2, over a real python-can virtual bus."""

import itertools
import math

import canopen
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from baywindow.hw.epos2 import Epos2, Epos2Error, Epos2Fault, Epos2LimitError, Units
from baywindow.hw.epos2_emulator import EmulatedClock, VirtualEpos2

_channels = itertools.count()
_node_ids = itertools.count(1)


@pytest.fixture(scope="module")
def bus():
    """One virtual CAN bus for the module (a network takes a second to shut down), with the
    drives' side and the host's side on it."""
    channel = f"epos-test-{next(_channels)}"
    drive_net, host_net = canopen.Network(), canopen.Network()
    drive_net.connect(interface="virtual", channel=channel)
    host_net.connect(interface="virtual", channel=channel)
    yield drive_net, host_net
    host_net.disconnect()
    drive_net.disconnect()


def new_rig(bus):
    """A fresh virtual EPOS2 (its own node id) and the driver for it."""
    drive_net, host_net = bus
    node = next(_node_ids)
    assert node < 128
    clock = EmulatedClock()
    drive = VirtualEpos2(drive_net, node, clock=clock)
    motor = Epos2(host_net, node, limits_deg=(-66.0, 66.0))
    return motor, drive, clock


@pytest.fixture
def rig(bus):
    return new_rig(bus)


def test_units_by_hand():
    u = Units()
    assert u.cpd == pytest.approx(438.8889, abs=1e-4)
    assert u.counts(90.0) == 39500 and u.degrees(158000) == pytest.approx(360.0)
    assert u.motor_rpm(360.0 / 6.67) == 711  # the dissertation's 6.67 s per output turn


def test_enable_walks_the_state_machine(rig):
    motor, drive, _ = rig
    assert motor.statusword == 0x0140  # switch on disabled
    seen = []
    orig = drive._control
    drive._control = lambda cw: (orig(cw), seen.append((cw, drive.state)))[0]
    motor.enable()
    assert [s for _, s in seen] == ["ready_to_switch_on", "switched_on", "operation_enabled"]
    assert [cw for cw, _ in seen] == [0x06, 0x07, 0x0F]
    assert motor.statusword & 0x6F == 0x27 and drive.mode == 1
    # the profile and the software position limits reached the drive
    sdo = drive.node.sdo
    assert int(sdo[0x6081].raw) == 711
    assert int(sdo[0x607D][1].raw) == round(-66 * 2000 * 79 / 360)
    assert int(sdo[0x607D][2].raw) == round(66 * 2000 * 79 / 360)


def test_moves_follow_the_profile(rig):
    motor, drive, clock = rig
    motor.enable()
    motor.move_to(60.0)
    assert not motor.target_reached and motor.position_deg == pytest.approx(0.0)
    clock.advance(0.5)
    mid = motor.position_deg
    assert 0.0 < mid < 60.0
    clock.advance(5.0)
    assert motor.target_reached and motor.position_deg == pytest.approx(60.0, abs=0.01)
    assert drive.received_targets == [round(60 * 2000 * 79 / 360)]
    motor.move_to(-30.0)
    clock.advance(10.0)
    assert motor.position_deg == pytest.approx(-30.0, abs=0.01)


def test_fault_stops_commanding_until_reset(rig):
    motor, drive, clock = rig
    motor.enable()
    drive.inject_fault(0x8611)
    assert motor.fault == 0x8611
    with pytest.raises(Epos2Fault):
        motor.move_to(10.0)
    assert drive.received_targets == []
    motor.fault_reset()
    assert motor.fault is None
    motor.enable()
    motor.move_to(10.0)
    clock.advance(5.0)
    assert motor.position_deg == pytest.approx(10.0, abs=0.01)


def test_limits_are_refused_before_the_bus(rig):
    motor, drive, _ = rig
    motor.enable()
    for bad in (66.01, -90.0, math.nan, math.inf):
        with pytest.raises(Epos2LimitError, match="outside the limits"):
            motor.move_to(bad)
    assert drive.received_targets == []
    with pytest.raises(Epos2LimitError):
        Epos2(canopen.Network(), 5, limits_deg=(10.0, -10.0))


@settings(max_examples=40, deadline=None)
@given(st.lists(st.one_of(st.floats(-400, 400), st.sampled_from([math.nan, math.inf, -math.inf,
                                                                   66.0, -66.0])),
                min_size=1, max_size=15))
def test_no_out_of_limit_target_ever_reaches_the_bus(bus, requests):
    motor, drive, _ = new_rig(bus)
    motor.enable()
    for deg in requests:
        try:
            motor.move_to(deg)
        except Epos2LimitError:
            assert not (-66.0 <= deg <= 66.0)
    lim = round(66.0 * 2000 * 79 / 360)
    assert all(-lim <= t <= lim for t in drive.received_targets)
    assert len(drive.received_targets) == sum(1 for d in requests if -66 <= d <= 66)
    assert drive.received_targets == motor.sent_targets


_NOBODY = []


def bus_for_nobody():
    """A bus with no drive on it (kept for the module, like the other)."""
    if not _NOBODY:
        net = canopen.Network()
        net.connect(interface="virtual", channel=f"empty-{next(_channels)}")
        _NOBODY.append((None, net))
    return _NOBODY[0]


def test_no_drive_on_the_bus_raises_a_typed_error():
    _, host_net = bus_for_nobody()
    motor = Epos2(host_net, 120, timeout=0.2)  # no drive has node id 120
    motor.node.sdo.RESPONSE_TIMEOUT = 0.05
    with pytest.raises(Epos2Error):
        motor.enable()


def test_unknown_object_is_a_typed_error(rig):
    motor, _, _ = rig
    with pytest.raises(Epos2Error, match="0x1234"):
        motor._read(0x1234)
    assert np.isfinite(motor.position_deg)


def test_sdo_abort_from_the_drive_is_a_typed_error(rig):
    motor, drive, _ = rig

    def abort(index, subindex, od):
        raise canopen.SdoAbortedError(0x06020000)  # "object does not exist", from the drive

    drive.node._read_callbacks.insert(0, abort)  # before the drive's own answer
    with pytest.raises(Epos2Error, match="0x6041"):
        _ = motor.statusword
