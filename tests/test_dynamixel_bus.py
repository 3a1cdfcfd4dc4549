"""DynamixelBus (Protocol 2.0) over the real dynamixel_sdk against the emulated X-series bus on a pty.

Every fault the emulator can inject comes back as its typed error, never as a success or a stale value.
"""

from __future__ import annotations

import sys
import time

import pytest

from chaoperform.buses import open_bus
from chaoperform.buses.base import (
    BusTimeout, CommandRejected, CorruptReply, HardwareError, PortLost,
)
from chaoperform.buses.dynamixel import DynamixelBus
from chaoperform.buses.emulators.dynamixel import dynamixel_bus
from chaoperform.buses.emulators.pty import Fault

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="pseudo-terminals need a POSIX system")
SERVOS = [(1, "XM430-W350"), (2, "XL430-W250"), (3, "XM430-W350")]
IDS = [1, 2, 3]


@pytest.fixture
def rig():
    with dynamixel_bus(SERVOS) as emu:
        bus = DynamixelBus(emu.port, models_by_id=dict(SERVOS), timeout_ms=25, retries=1)
        with bus:
            yield emu, bus


def wait_until(predicate, timeout=2.0):
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, "condition not reached"
        time.sleep(0.01)


def test_scan_finds_models_and_skips_absent_ids(rig):
    _, bus = rig
    found = bus.scan(range(0, 8))
    assert [(s.id, s.model, s.model_name) for s in found] == [
        (1, 1020, "XM430-W350"), (2, 1060, "XL430-W250"), (3, 1020, "XM430-W350")]
    assert found[0].firmware == 45


def test_torque_then_sync_write_moves_servos_and_sync_read_sees_it(rig):
    emu, bus = rig
    bus.set_torque(IDS, True)
    bus.write_goals({1: 2300, 2: 1800, 3: 2048})
    wait_until(lambda: [s.position for s in bus.read_state(IDS).values()] == [2300, 1800, 2048])
    state = bus.read_state(IDS)
    assert state[1].temperature == 25.0 and state[1].voltage == pytest.approx(12.0)
    assert state[2].hardware_error == 0 and state[2].hardware_error_names == ()
    writes = [(w["id"], w["register"], w["value"]) for e in emu.events if e["event"] == "instruction"
              for w in e["writes"]]
    first_goal = writes.index((1, "Goal_Position", 2300))
    assert {(i, "Torque_Enable", 1) for i in IDS} <= set(writes[:first_goal])
    sync_writes = [e for e in emu.events if e.get("instruction") == "SYNC_WRITE"]
    assert len(sync_writes) == 1 and len(sync_writes[0]["writes"]) == 3


def test_torque_on_holds_where_the_servo_is(rig):
    emu, bus = rig
    emu.move(2, 1500)                      # a limp servo pushed by hand; its goal register still says 2048
    bus.set_torque([2], True)
    time.sleep(0.1)
    assert bus.read_state([2])[2].position == 1500


@pytest.mark.parametrize("spec, error", [
    ("drop:2", BusTimeout), ("corrupt:2", CorruptReply), ("late:2:50", BusTimeout),
    ("short:2", CorruptReply), ("vanish:2", BusTimeout),
])
def test_every_reply_fault_is_a_typed_error(rig, spec, error):
    emu, bus = rig
    emu.inject(Fault.parse(spec))
    with pytest.raises(error):
        bus.read_state(IDS)
    with pytest.raises(error):
        bus.read_register(2, "Present_Position")
    with pytest.raises(BusTimeout if spec.startswith(("drop", "late", "vanish")) else CorruptReply):
        bus.set_torque([2], True)
    assert bus.read_register(1, "Present_Position") == 2048     # the healthy servos still answer
    emu.clear_faults()
    if not spec.startswith("vanish"):
        assert bus.read_state(IDS)[2].position == 2048


def test_a_late_reply_is_never_taken_for_a_later_one(rig):
    """The raw SDK returns a late reply as the next read's success (test_dynamixel_emulator.py)."""
    emu, bus = rig
    bus.retries = 0
    emu.inject(Fault("late", 1, 50.0))
    for _ in range(3):
        with pytest.raises(BusTimeout):
            bus.read_register(1, "Present_Position")
        emu.move(1, 3000)                  # every late reply in flight now carries a stale 2048
    emu.clear_faults()
    assert bus.read_register(1, "Present_Position") == 3000


def test_overload_reports_bits_shuts_torque_and_reboot_clears_it(rig):
    emu, bus = rig
    bus.set_torque(IDS, True)
    emu.inject(Fault("overload", 2))
    state = bus.read_state(IDS)
    assert state[2].hardware_error == 1 << 5 and state[2].hardware_error_names == ("overload",)
    assert state[1].hardware_error == 0
    assert emu.servos[2].get("Torque_Enable") == 0            # Shutdown mask 52 includes overload
    assert any(e["event"] == "shutdown" and e["id"] == 2 for e in emu.events)
    with pytest.raises(HardwareError) as caught:
        bus.set_torque([2], True)
    assert caught.value.servo_id == 2 and caught.value.decoded == ("overload",)
    bus.set_torque([2], False)                                # torque off works on a faulted servo
    emu.clear_faults()
    bus.reboot(2)
    assert bus.read_state(IDS)[2].hardware_error == 0
    bus.set_torque([2], True)
    assert emu.servos[2].get("Torque_Enable") == 1


def test_overheat_is_decoded_from_hardware_error_status(rig):
    emu, bus = rig
    emu.inject(Fault("overheat", 3))
    state = bus.read_state(IDS)[3]
    assert state.hardware_error_names == ("overheat",) and state.temperature >= 81
    with pytest.raises(HardwareError, match="overheat"):
        bus.read_register(3, "Present_Position")


def test_shutdown_mask_decides_whether_torque_goes_off(rig):
    emu, bus = rig
    bus.write_register(1, "Shutdown", 1 << 2)                 # overheat only
    bus.set_torque([1], True)
    emu.inject(Fault("overload", 1))
    assert bus.read_state([1])[1].hardware_error_names == ("overload",)
    assert emu.servos[1].get("Torque_Enable") == 1


def test_port_closing_under_us_is_port_lost(rig):
    emu, bus = rig
    emu.close_port()
    wait_until(lambda: emu.closed)
    with pytest.raises(PortLost):
        bus.read_state(IDS)
    with pytest.raises(PortLost):
        bus.write_goals({1: 2000})


def test_eeprom_is_locked_while_torque_is_on(rig):
    emu, bus = rig
    bus.set_torque([1], True)
    with pytest.raises(CommandRejected, match="access"):
        bus.write_register(1, "Return_Delay_Time", 0)
    assert emu.servos[1].get("Return_Delay_Time") == 250


def test_configure_sets_startup_registers_and_limits_clamp_goals(rig):
    emu, bus = rig
    emu.servos[3].set("Status_Return_Level", 1)               # writes would get no reply
    emu.servos[2].set("Temperature_Limit", 99)                # looser than the XL430's factory 72 degC
    emu.servos[2].set("Present_Input_Voltage", 150)           # 15 V on a 6.0-14.0 V servo
    bus.set_torque([1], True)
    changes = bus.configure(IDS, limits={1: (1000, 3000)}, profile=(80, 20))
    assert "servo 1: torque off for EEPROM writes" in changes
    assert "servo 3: Status_Return_Level 1 -> 2" in changes
    assert "servo 2: Temperature_Limit 99 -> 72" in changes and emu.servos[2].get("Temperature_Limit") == 72
    assert "servo 2: WARNING supply 15.0 V outside 6.0-14.0 V (check the power supply)" in changes
    for servo in emu.servos.values():
        assert servo.get("Return_Delay_Time") == 0 and servo.get("Profile_Velocity") == 80
        assert servo.get("Shutdown") & 52 == 52 and servo.get("Operating_Mode") == 3
    assert (emu.servos[1].get("Min_Position_Limit"), emu.servos[1].get("Max_Position_Limit")) == (1000, 3000)
    emu.servos[2].set("Present_Input_Voltage", 120)
    assert bus.configure(IDS, limits={1: (1000, 3000)}, profile=(80, 20)) == []   # idempotent
    bus.set_torque(IDS, True)
    bus.write_goals({1: 3500, 2: 2100})
    assert bus.clamped == 1
    wait_until(lambda: bus.read_state([1])[1].position == 3000)


def test_open_bus_builds_a_dynamixel_bus_from_options():
    with dynamixel_bus([(4, "XM430-W350")]) as emu:
        with open_bus("dynamixel", None, emu.port, 1_000_000, timeout_ms=10) as bus:
            assert bus.ping(4).model == 1020
