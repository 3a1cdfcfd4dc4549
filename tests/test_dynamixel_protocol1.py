"""DynamixelBus on Protocol 1.0 (AX/MX): no sync read (a READ per servo), faults in every status byte."""

from __future__ import annotations

import sys
import time

import pytest

from chaoperform.buses.base import BusTimeout, CorruptReply, HardwareError
from chaoperform.buses.dynamixel import DynamixelBus
from chaoperform.buses.emulators.dynamixel import dynamixel_bus
from chaoperform.buses.emulators.pty import Fault

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="pseudo-terminals need a POSIX system")
SERVOS = [(1, "MX-28"), (2, "AX-12A"), (5, "MX-64")]
IDS = [1, 2, 5]


@pytest.fixture
def rig():
    with dynamixel_bus(SERVOS) as emu:
        assert emu.codec.protocol == 1.0
        with DynamixelBus(emu.port, protocol=1, models_by_id=dict(SERVOS), timeout_ms=25, retries=1) as bus:
            yield emu, bus


def test_scan_reads_model_numbers_after_ping(rig):
    _, bus = rig
    assert [(s.id, s.model_name) for s in bus.scan(range(7))] == [(1, "MX-28"), (2, "AX-12A"), (5, "MX-64")]


def test_sync_write_and_looped_reads(rig):
    emu, bus = rig
    bus.configure(IDS, profile=(300, 0))
    assert emu.servos[2].get("Return_Delay_Time") == 0 and emu.servos[2].get("Moving_Speed") == 300
    bus.set_torque(IDS, True)
    bus.write_goals({1: 2200, 2: 600, 5: 1900})
    deadline = time.monotonic() + 3
    while [s.position for s in bus.read_state(IDS).values()] != [2200, 600, 1900]:
        assert time.monotonic() < deadline
        time.sleep(0.02)
    reads = [e for e in emu.events if e.get("instruction") == "READ"]
    assert reads and not any(e.get("instruction") == "SYNC_READ" for e in emu.events)
    assert [e["instruction"] for e in emu.events if e.get("instruction", "").startswith("SYNC")][-1] == "SYNC_WRITE"


@pytest.mark.parametrize("spec, error", [("drop:5", BusTimeout), ("corrupt:5", CorruptReply),
                                         ("short:5", CorruptReply), ("late:5:50", BusTimeout)])
def test_reply_faults_are_typed_errors(rig, spec, error):
    emu, bus = rig
    emu.inject(Fault.parse(spec))
    with pytest.raises(error):
        bus.read_state(IDS)
    with pytest.raises(error):
        bus.ping(5)
    emu.clear_faults()
    assert bus.read_state(IDS)[5].position == 2048


def test_overload_arrives_in_the_status_byte_and_clears_with_its_cause(rig):
    emu, bus = rig
    bus.set_torque(IDS, True)
    emu.inject(Fault("overload", 1))
    state = bus.read_state(IDS)
    assert state[1].hardware_error == 1 << 5 and state[1].hardware_error_names == ("overload",)
    assert emu.servos[1].get("Torque_Enable") == 0               # Alarm Shutdown 36 includes overload
    with pytest.raises(HardwareError, match="overload"):
        bus.set_torque([1], True)
    emu.clear_faults()                                           # the load goes away
    bus.set_torque([1], True)
    assert bus.read_state([1])[1].hardware_error == 0


def test_reboot_is_not_available_on_protocol_1(rig):
    _, bus = rig
    with pytest.raises(NotImplementedError):
        bus.reboot(1)


def test_an_all_mx_chain_is_read_with_one_bulk_read():
    servos = [(1, "MX-28"), (2, "MX-64"), (3, "MX-106")]
    with dynamixel_bus(servos) as emu:
        with DynamixelBus(emu.port, protocol=1, models_by_id=dict(servos), timeout_ms=25, retries=1) as bus:
            bus.set_torque([1, 2, 3], True)
            emu.servos[2].external_load = 0.5
            time.sleep(0.05)
            state = bus.read_state([1, 2, 3])
            assert [s.position for s in state.values()] == [2048, 2048, 2048]
            assert state[2].load == pytest.approx(0.5, abs=0.002) and state[1].load == 0.0
            bulk = [e for e in emu.events if e.get("instruction") == "BULK_READ"]
            assert len(bulk) == 1 and not any(e.get("instruction") == "READ" and e["id"] == 3 for e in emu.events[-3:])
            emu.inject(Fault("overload", 3))
            assert bus.read_state([1, 2, 3])[3].hardware_error_names == ("overload",)
            for spec, error in (("drop:2", BusTimeout), ("short:2", CorruptReply), ("corrupt:1", CorruptReply)):
                emu.clear_faults()
                emu.inject(Fault.parse(spec))
                with pytest.raises(error):
                    bus.read_state([1, 2, 3])
