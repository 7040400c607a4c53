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


# ---------------------------------------------------------------- issue 17.7: CiA 402 fidelity
def sw(motor):
    return motor.statusword


def cw(motor, value):
    motor._write(0x6040, value)


def test_the_drive_enforces_its_software_limits(rig):
    motor, _drive, clock = rig
    motor.enable()
    motor._write(0x607D, 1000, 2)  # the drive's own limit, tighter than the driver's
    motor.move_to(10.0)            # 4389 counts: inside the driver's limits
    clock.advance(10.0)
    assert motor._read(0x6064) == 1000
    assert sw(motor) & 0x0800      # internal limit active
    motor.move_to(-1.0)
    clock.advance(10.0)
    assert motor._read(0x6064) == round(-1.0 * 2000 * 79 / 360) and not sw(motor) & 0x0800


def test_halt_stops_and_resumes(rig):
    motor, _drive, clock = rig
    motor.enable()
    motor.move_to(60.0)
    clock.advance(1.0)
    cw(motor, 0x010F)  # halt
    clock.advance(3.0)
    held = motor.position_deg
    clock.advance(5.0)
    assert motor.position_deg == pytest.approx(held) and held < 57.0  # not the 60° target
    assert sw(motor) & 0x0400  # halted at rest: target reached (CiA 402)
    cw(motor, 0x000F)
    clock.advance(10.0)
    assert motor.position_deg == pytest.approx(60.0, abs=0.01)


def test_relative_and_buffered_set_points(rig):
    motor, _drive, clock = rig
    motor.enable()
    step = round(10.0 * 2000 * 79 / 360)

    def setpoint(value, control):
        motor._write(0x607A, value)
        cw(motor, control)
        assert sw(motor) & 0x1000  # acknowledged
        cw(motor, 0x000F)

    setpoint(step, 0x003F)          # absolute, at once: 10°
    setpoint(step, 0x004F | 0x10)   # relative, buffered: +10° after the first
    clock.advance(0.2)
    assert 0.0 < motor.position_deg < 10.0   # still on the first move
    assert sw(motor) & 0x1000                 # the buffer is full: no new set-point yet
    clock.advance(30.0)
    assert motor.position_deg == pytest.approx(20.0, abs=0.01)
    assert not sw(motor) & 0x1000 and sw(motor) & 0x0400


def test_quick_stop_enters_quick_stop_active(rig):
    motor, _drive, clock = rig
    motor.enable()
    motor.move_to(60.0)
    clock.advance(1.0)
    cw(motor, 0x000B)  # quick stop with the enable bits set
    assert sw(motor) & 0x6F == 0x07
    clock.advance(5.0)
    p = motor.position_deg
    clock.advance(5.0)
    assert motor.position_deg == pytest.approx(p) and p < 60.0
    cw(motor, 0x000F)  # transition 16: back to operation enabled
    assert sw(motor) & 0x6F == 0x27
    cw(motor, 0x0002)
    cw(motor, 0x0000)  # transition 12
    assert sw(motor) & 0x4F == 0x40


def test_direct_transition_3_plus_4(rig):
    motor, _drive, _ = rig
    cw(motor, 0x0006)
    assert sw(motor) & 0x6F == 0x21
    cw(motor, 0x000F)
    assert sw(motor) & 0x6F == 0x27


def test_emcy_on_fault_and_boot_up_after_reset(rig):
    motor, drive, _ = rig
    motor.enable()
    drive.inject_fault(0x8611)
    err = motor.node.emcy.wait(0x8611, timeout=2.0)
    assert err is not None and err.code == 0x8611 and err.register & 0x01
    assert motor._read(0x1001) & 0x01 and motor._read(0x1003, 0) >= 1
    motor.fault_reset()
    import time

    t_end = time.monotonic() + 2.0  # the EMCY "error reset" (code 0) clears the active list
    while motor.node.emcy.active and time.monotonic() < t_end:
        time.sleep(0.005)
    assert not motor.node.emcy.active and motor.node.emcy.log[-1].code == 0x0000
    motor.node.nmt.state = "RESET"
    motor.node.nmt.wait_for_bootup(2.0)
    assert sw(motor) == 0x0140 and motor._read(0x6060) == 0


def test_identity_objects_and_access_rules(rig):
    import canopen

    motor, _drive, _ = rig
    assert motor._read(0x1000) & 0xFFFF == 402
    assert motor._read(0x6502) & 0x01  # profile position supported
    assert motor.node.sdo[0x1018][1].raw == 0xFB
    with pytest.raises(canopen.SdoAbortedError) as err:
        motor.node.sdo.download(0x6041, 0, b"\x00\x00")
    assert err.value.code == 0x06010002
    with pytest.raises(canopen.SdoAbortedError) as err:
        motor.node.sdo.download(0x6060, 0, bytes([99]))
    assert err.value.code == 0x06090030
    assert motor._read(0x6060) == 0


# ---------------------------------------------------------------- issue 17.8: the handshake
def test_the_driver_waits_for_set_point_acknowledge(rig):
    motor, drive, _clock = rig
    motor.enable()
    log = []
    orig_sw, orig_control = drive._statusword, drive._control
    drive._statusword = lambda: (lambda v: (log.append(("sw", v)), v)[1])(orig_sw())
    drive._control = lambda c: (log.append(("cw", c)), orig_control(c))[1]
    motor.move_to(20.0)
    i = log.index(("cw", 0x003F))
    j = log.index(("cw", 0x000F), i)
    assert any(k == "sw" and v & 0x1000 for k, v in log[i:j])  # acknowledged before 0x0F


def test_no_acknowledge_is_an_error(rig):
    motor, drive, _ = rig
    motor.enable()
    motor.timeout = 0.2
    drive._new_setpoint = lambda cw, now: None  # a drive that never takes the set-point
    with pytest.raises(Epos2Error, match="acknowledge"):
        motor.move_to(20.0)


def test_the_planner_matches_the_sweep_profile_from_rest():
    """From rest to rest the virtual drive's trapezoid is motion.sweep's ProfileMotion."""
    from baywindow.hw.epos2_emulator import Trajectory
    from baywindow.motion.sweep import ProfileMotion

    for start, goal, vel, acc in ((0.0, 60.0, 54.0, 180.0), (10.0, -5.0, 54.0, 180.0),
                                  (0.0, 1.0, 54.0, 180.0)):
        tr = Trajectory(0.0, start)
        tr.replan(0.0, Trajectory.plan(0.0, start, 0.0, goal, vel, acc, acc))
        ref = ProfileMotion(start, goal, vel, acc)
        t = np.linspace(0.0, ref.duration + 1.0, 500)
        assert np.allclose(tr.position(t), ref.position(t), atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(st.floats(-100, 100), st.floats(-100, 100), st.floats(-200, 200),
       st.floats(1, 100), st.floats(1, 500), st.floats(1, 500))
def test_the_planner_ends_at_rest_on_the_goal_within_its_limits(p, goal, v, vmax, acc, dec):
    from baywindow.hw.epos2_emulator import Trajectory

    tr = Trajectory(0.0, p)
    tr.replan(0.0, Trajectory.plan(0.0, p, v, goal, vmax, acc, dec))
    end_p, end_v = tr.state(tr.end + 1.0)
    assert end_p == pytest.approx(goal, abs=1e-6) and end_v == 0.0
    t = np.linspace(0.0, tr.end, 2000)
    vel = np.gradient(tr.position(t), t) if tr.end > 0 else np.zeros(1)
    assert np.all(np.abs(vel[1:-1]) <= max(abs(v), vmax) * 1.01 + 1e-6)


def test_an_hour_of_set_points_keeps_the_recent_motion_and_no_more():
    """A sweep of an hour, a set-point every 3.3 s, each replanned mid-motion: the trajectory
    keeps only the last seconds of segments (it kept every one: an emulated run got slower
    and larger by the hour), and the motion of the last ten seconds is exactly the one the
    whole history gives."""
    from baywindow.hw.epos2_emulator import Trajectory

    full = Trajectory(0.0, -60.0)
    kept = Trajectory(0.0, -60.0)
    full.KEEP = math.inf  # the history whole, for the reference
    t, goal = 0.0, 60.0
    for _ in range(1100):
        p, v = kept.state(t)
        assert (p, v) == full.state(t)
        for tr in (full, kept):
            tr.replan(t, Trajectory.plan(t, p, v, goal, 54.0, 180.0, 180.0))
        t += 3.3
        goal = -goal
    assert len(full.segs) > 3000 and len(kept.segs) <= 24  # ten seconds of segments
    recent = np.linspace(t - 10.0 + 3.3, t + 5.0, 400)
    np.testing.assert_array_equal(kept.position(recent), full.position(recent))


# ---------------------------------------------------------------- issue 18.7: the drive's errors
@pytest.mark.parametrize("can", ["socketcan:baywindow-no-such-can", "nosuchinterface:can0"])
def test_a_bus_that_cannot_be_opened_is_named(can):
    from baywindow.hw.epos2 import Epos2BusError, open_network

    with pytest.raises(Epos2BusError) as err:
        open_network(can)
    assert can in str(err.value)


@pytest.mark.parametrize("can", ["can0", ":can0", "socketcan:"])
def test_a_malformed_bus_says_how_to_write_it(can):
    from baywindow.hw.epos2 import Epos2BusError, open_network

    with pytest.raises(Epos2BusError, match="INTERFACE:CHANNEL"):
        open_network(can)


def test_a_silent_drive_names_node_id_and_bitrate():
    from baywindow.hw.epos2 import Epos2NoResponse, open_network

    net = open_network(f"virtual:silent-{next(_channels)}", bitrate=500000)
    try:
        motor = Epos2(net, 42, timeout=0.2)
        motor.node.sdo.RESPONSE_TIMEOUT = 0.05
        motor.node.sdo.MAX_RETRIES = 1  # canopen: 0 would retry for ever
        with pytest.raises(Epos2NoResponse) as err:
            motor.enable()
        msg = str(err.value)
        for part in ("node 42", "virtual:silent", "500000 bit/s", "wiring", "node id",
                     "bitrate"):
            assert part in msg, (part, msg)
        assert isinstance(err.value, Epos2Error)  # callers catching Epos2Error still do
    finally:
        net.disconnect()
