"""canopen's own CiA 402 client, ``canopen.profiles.p402.BaseNode402``, drives the virtual
EPOS2 through the EDS the project ships: NMT, the state machine, profile position with the
set-point handshake, halt, quick stop and fault reset (issue 17)."""

import itertools
import time

import canopen
import pytest
from canopen.profiles.p402 import BaseNode402

from baywindow.hw.epos2 import EDS_PATH
from baywindow.hw.epos2_emulator import EmulatedClock, VirtualEpos2
from conftest import virtual_can_pair

_ids = itertools.count(1)
CPD = 2000 * 79 / 360


@pytest.fixture(scope="module")
def nets():
    with virtual_can_pair("p402-test") as pair:
        yield pair


@pytest.fixture
def pair(nets):
    drive_net, host_net = nets
    nid = next(_ids)
    clock = EmulatedClock()
    drive = VirtualEpos2(drive_net, nid, clock=clock)
    node = BaseNode402(nid, str(EDS_PATH))
    host_net.add_node(node)
    node.nmt.state = "OPERATIONAL"
    node.setup_402_state_machine(read_pdos=True)  # asserts the NMT state, reads no PDOs
    return node, drive, clock


def wait_for(cond, timeout=2.0):
    t_end = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < t_end, "timed out"
        time.sleep(0.002)


def set_point(node, counts, control=0x3F):
    """The CiA 402 handshake: new set-point, wait for its acknowledge, clear, wait."""
    node.sdo[0x607A].raw = counts
    node.controlword = control
    wait_for(lambda: node.statusword & 0x1000)
    node.controlword = control & ~0x10
    wait_for(lambda: not node.statusword & 0x1000)


def test_the_eds_is_shipped_and_parses():
    od = canopen.import_od(str(EDS_PATH))
    assert od[0x6041].access_type == "ro" and od[0x6040].access_type == "rw"
    assert od[0x1018][1].default == 0xFB  # maxon's vendor id
    for index in (0x1000, 0x1001, 0x1003, 0x6060, 0x6061, 0x6064, 0x607A, 0x607D, 0x6081,
                  0x6083, 0x6084, 0x6085, 0x6502):
        assert index in od


def test_state_machine_and_mode(pair):
    node, drive, _ = pair
    assert node.state == "SWITCH ON DISABLED"
    node.op_mode = "PROFILED POSITION"  # reads 0x6502, writes 0x6060, reads 0x6061
    assert node.op_mode == "PROFILED POSITION" and drive.mode == 1
    node.state = "OPERATION ENABLED"
    assert node.state == "OPERATION ENABLED" and drive.state == "operation_enabled"
    node.state = "SWITCHED ON"
    node.state = "READY TO SWITCH ON"
    node.state = "SWITCH ON DISABLED"
    assert drive.state == "switch_on_disabled"
    assert not node.is_op_mode_supported("HOMING")  # 0x6502 advertises profile position only


def test_profile_position_halt_and_quick_stop(pair):
    node, drive, clock = pair
    node.op_mode = "PROFILED POSITION"
    node.state = "OPERATION ENABLED"
    set_point(node, round(30 * CPD))
    assert drive.received_targets == [round(30 * CPD)]
    clock.advance(0.2)
    node.controlword = 0x010F  # halt
    clock.advance(5.0)
    halted = node.sdo[0x6064].raw
    assert 0 < halted < round(30 * CPD) and node.statusword & 0x0400
    node.controlword = 0x000F  # resume
    clock.advance(30.0)
    assert node.sdo[0x6064].raw == round(30 * CPD) and node.statusword & 0x0400
    set_point(node, round(-20 * CPD))
    clock.advance(0.2)
    node.state = "QUICK STOP ACTIVE"
    clock.advance(5.0)
    stopped = node.sdo[0x6064].raw
    clock.advance(5.0)
    assert node.sdo[0x6064].raw == stopped > round(-20 * CPD)
    node.state = "OPERATION ENABLED"  # transition 16
    set_point(node, 0)
    clock.advance(30.0)
    assert node.sdo[0x6064].raw == 0


def test_fault_emcy_and_reset(pair):
    node, drive, _ = pair
    node.state = "OPERATION ENABLED"
    drive.inject_fault(0x8611)
    assert node.emcy.wait(0x8611, timeout=2.0) is not None
    assert node.is_faulted() and node.state == "FAULT"
    assert node.sdo[0x1003][1].raw == 0x8611 and node.sdo[0x1001].raw & 0x01
    node.reset_from_fault()  # canopen: disable voltage, fault reset edge, on to enabled
    assert not node.is_faulted() and node.state == "OPERATION ENABLED"
    assert node.sdo[0x1001].raw == 0

