"""The real scservo_sdk against the emulated Feetech bus on a pty: every fault detected as its typed error.

Where the raw SDK gets a fault wrong (stale reply, short reply, hidden error bits, endianness global), the
test shows the raw SDK's wrong answer first and then ours.
"""

from __future__ import annotations

import time

import pytest
import scservo_sdk as scs

from chaoperform.buses.base import BusTimeout, CorruptReply, HardwareError, PortBusy, PortLost
from chaoperform.buses.emulators.feetech import feetech_bus
from chaoperform.buses.emulators.pty import Fault
from chaoperform.buses.feetech import FeetechBus

TIMEOUT_MS = 20.0
IDS = [1, 2, 3]


@pytest.fixture
def emu():
    with feetech_bus([(i, "STS3215") for i in IDS]) as bus:
        yield bus


@pytest.fixture
def bus(emu):
    with FeetechBus(emu.port, timeout_ms=TIMEOUT_MS) as bus:
        yield bus


def raw_sdk(port: str, protocol_end: int = 0):
    handler = scs.PortHandler(port)
    assert handler.openPort()
    return handler, scs.PacketHandler(protocol_end)


def test_ping_scan_and_sdk_ping(emu, bus):
    assert [(s.id, s.model, s.model_name) for s in bus.scan(range(0, 6))] == [(i, 777, "STS3215") for i in IDS]
    with pytest.raises(BusTimeout):
        bus.ping(9)


def test_sdk_ping_reads_the_model_number(emu):
    handler, packets = raw_sdk(emu.port)  # the unmodified SDK's ping = PING + READ(3, 2)
    assert packets.ping(handler, 1) == (777, scs.COMM_SUCCESS, 0)
    handler.closePort()


def test_goals_are_reached_at_the_servo_speed(bus):
    bus.set_torque(IDS, True)
    start = time.monotonic()
    bus.write_goals({1: 1000, 2: 3000, 3: 2048})
    time.sleep(0.05)
    mid = bus.read_state(IDS)
    elapsed = mid[1].time - start
    moved = 2048 - mid[1].position
    assert 100 < moved <= 3072 * elapsed + 5 < 1048   # slewing at <= 45 rpm, not teleporting
    time.sleep(0.45)
    state = bus.read_state(IDS)
    assert [state[i].position for i in IDS] == [1000, 3000, 2048]
    assert state[1].voltage == pytest.approx(12.0) and state[1].hardware_error == 0


def test_profile_velocity_caps_the_speed(bus):
    bus.set_torque([1], True)
    bus.set_profile([1], velocity=500, acceleration=0)
    bus.write_goals({1: 3000})
    time.sleep(0.2)
    moved = bus.read_state([1])[1].position - 2048
    assert 60 <= moved <= 130


def test_torque_on_holds_the_present_position(emu, bus):
    emu.move(1, 1500)                      # moved by hand while limp
    bus.set_torque([1], True)              # must not jump back to the old goal (2048)
    time.sleep(0.05)
    assert bus.read_state([1])[1].position == 1500


def test_raw_sdk_returns_a_stale_reply_after_a_timeout_and_ours_does_not(emu):
    handler, packets = raw_sdk(emu.port)
    emu.inject(Fault("late", 1, 50.0))     # after the SDK's 34 ms timeout
    assert packets.read2ByteTxRx(handler, 1, 3)[1] == scs.COMM_RX_TIMEOUT   # Model_Number, reply late
    emu.clear_faults()
    time.sleep(0.03)                                                          # the late reply lands
    value, result, _ = packets.read2ByteTxRx(handler, 1, 56)                  # Present_Position
    assert result == scs.COMM_SUCCESS and value == 777                        # the stale Model_Number
    handler.closePort()

    with FeetechBus(emu.port, timeout_ms=TIMEOUT_MS) as ours:
        for pause in (0.03, 0.0):          # late reply already waiting / still on its way
            emu.inject(Fault("late", 1, 1.5 * TIMEOUT_MS))
            with pytest.raises(BusTimeout):
                ours.read_register(1, "Model_Number")
            emu.clear_faults()
            time.sleep(pause)
            assert ours.read_register(1, "Present_Position") == 2048
            assert ours.read_register(1, "Model_Number") == 777


def test_dropped_replies(emu, bus):
    emu.inject(Fault("drop", 2))
    with pytest.raises(BusTimeout, match=r"\[2\]"):
        bus.read_state(IDS)
    with pytest.raises(BusTimeout):
        bus.ping(2)
    emu.clear_faults()
    assert set(bus.read_state(IDS)) == set(IDS)


def test_occasional_drops_are_retried(emu):
    with FeetechBus(emu.port, timeout_ms=TIMEOUT_MS, retries=6) as ours:
        emu.inject(Fault("drop", None, 0.3))
        for _ in range(5):
            assert ours.read_register(1, "Present_Position") == 2048


def test_corrupt_checksum(emu, bus):
    emu.inject(Fault("corrupt", 1))
    with pytest.raises(CorruptReply):
        bus.read_register(1, "Present_Position")
    with pytest.raises(CorruptReply):
        bus.read_state([1, 2])


def test_short_reply_raw_sdk_reads_the_checksum_and_ours_refuses(emu, bus):
    emu.inject(Fault("short", 1))
    handler, packets = raw_sdk(emu.port)
    value, result, _ = packets.read2ByteTxRx(handler, 1, 56)
    assert result == scs.COMM_SUCCESS and value != 2048       # low byte + the checksum byte
    handler.closePort()
    with pytest.raises(CorruptReply, match="data byte"):
        bus.read_register(1, "Present_Position")
    with pytest.raises(CorruptReply, match="data byte"):
        bus.read_state(IDS)


def test_servo_vanishing(emu, bus):
    assert set(bus.read_state(IDS)) == set(IDS)
    emu.inject(Fault("vanish", 3))
    with pytest.raises(BusTimeout, match=r"\[3\]"):
        bus.read_state(IDS)
    assert [s.id for s in bus.scan(IDS)] == [1, 2]
    emu.inject(Fault("vanish", 2))
    with pytest.raises(BusTimeout, match=r"\[2, 3\]"):   # a silent servo in the middle of the chain
        bus.read_state(IDS)


@pytest.mark.parametrize("kind, bit, name", [("overload", 0x20, "overload"), ("overheat", 0x04, "overheat")])
def test_overload_and_overheat_bits_are_not_hidden(emu, bus, kind, bit, name):
    bus.set_torque([1], True)
    emu.inject(Fault(kind, 1))
    handler, packets = raw_sdk(emu.port)
    group = scs.GroupSyncRead(handler, packets, 56, 2)
    group.addParam(1)
    assert group.txRxPacket() == scs.COMM_SUCCESS and group.getData(1, 56, 2) == 2048   # error byte dropped
    handler.closePort()

    state = bus.read_state([1, 2])
    assert state[1].hardware_error & bit and name in state[1].hardware_error_names
    assert state[2].hardware_error == 0
    assert [s.id for s in bus.scan(IDS)] == IDS              # a faulted servo is still found
    with pytest.raises(HardwareError) as err:
        bus.read_register(1, "Torque_Enable")
    assert err.value.servo_id == 1 and name in err.value.decoded
    assert emu.servos[1].get("Torque_Enable") == 0           # Unloading_Condition switched the torque off


def test_temperature_rises_under_load(emu):
    servo = emu.servos[1]
    servo.set("Torque_Enable", 1)
    servo.external_load = 0.8
    before = servo.get("Present_Temperature")
    emu.advance(time.monotonic() + 20.0)
    assert servo.get("Present_Temperature") >= before + 15
    assert servo.get("Present_Load") == 800 and servo.get("Status") == 0


def test_port_closing_under_us(emu, bus):
    emu.close_port()
    time.sleep(0.05)
    with pytest.raises(PortLost):
        bus.read_state(IDS)


def test_exclusive_open(emu, bus):
    with pytest.raises(PortBusy):
        FeetechBus(emu.port).open()


def test_waiting_does_not_burn_a_core(bus):
    wall, cpu = time.perf_counter(), time.process_time()
    for _ in range(5):
        with pytest.raises(BusTimeout):
            bus.ping(7)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    assert wall >= 5 * 3 * TIMEOUT_MS / 1000      # every retry waited its timeout ...
    assert cpu < 0.3 * wall                        # ... asleep in select(), not spinning


def test_broadcast_gets_no_reply_except_ping(emu):
    handler, packets = raw_sdk(emu.port)
    assert packets.write1ByteTxRx(handler, 0xFE, 40, 1)[0] == scs.COMM_SUCCESS
    time.sleep(0.03)
    assert handler.getBytesAvailable() == 0
    assert all(emu.servos[i].get("Torque_Enable") == 1 for i in IDS)
    handler.writePort(bytes([0xFF, 0xFF, 0xFE, 0x02, 0x01, 0xFE]))  # broadcast PING
    time.sleep(0.03)
    replies = handler.readPort(64)
    assert [replies[k + 2] for k in range(0, len(replies), 6)] == IDS
    handler.closePort()


def test_eeprom_writes_need_unlock_to_persist(emu, bus):
    handler, packets = raw_sdk(emu.port)
    assert packets.write1ByteTxRx(handler, 2, 13, 55) == (scs.COMM_SUCCESS, 0)   # Lock still 1
    handler.closePort()
    assert bus.read_register(2, "Max_Temperature_Limit") == 55
    emu.servos[2].power_cycle()
    assert bus.read_register(2, "Max_Temperature_Limit") == 70                   # lost: it was locked

    emu.move(1, 1500)
    emu.servos[1].power_cycle()
    assert bus.read_register(1, "Present_Position") == 1500                     # the horn stays where it is
    bus.set_torque([1], True)
    bus.write_eeprom(1, "Max_Temperature_Limit", 60)    # torque off, unlock, write, lock
    bus.write_eeprom(1, "Homing_Offset", -1000)         # sign-magnitude, bit 11
    assert bus.read_register(1, "Lock") == 1 and bus.read_register(1, "Torque_Enable") == 0
    emu.servos[1].power_cycle()
    assert bus.read_register(1, "Max_Temperature_Limit") == 60
    assert bus.read_register(1, "Homing_Offset") == -1000
    with pytest.raises(ValueError, match="EEPROM"):
        bus.write_register(1, "Max_Temperature_Limit", 65)
    with pytest.raises(ValueError, match="does not fit"):
        bus.write_goals({1: 40000})


def test_scs_big_endian_next_to_sts_in_one_process(emu):
    with feetech_bus([(1, "SCS0009")]) as scs_emu:
        handler, sts_packets = raw_sdk(emu.port, 0)
        scs_handler, _ = raw_sdk(scs_emu.port, 1)          # the SDK's byte order is a module global ...
        assert sts_packets.read2ByteTxRx(handler, 1, 3)[0] == 0x0903   # ... so STS 777 now reads as 2307
        handler.closePort()
        scs_handler.closePort()
        with FeetechBus(emu.port, timeout_ms=TIMEOUT_MS) as sts_bus, \
                FeetechBus(scs_emu.port, model="SCS0009", timeout_ms=TIMEOUT_MS) as scs_bus:
            for _ in range(3):
                assert sts_bus.ping(1).model == 777 and scs_bus.ping(1).model == 1284
                assert sts_bus.read_state([1])[1].position == 2048
                assert scs_bus.read_state([1])[1].position == 512
            scs_bus.set_torque([1], True)
            scs_bus.write_goals({1: 700})
            time.sleep(0.3)
            assert scs_bus.read_state([1])[1].position == 700


def test_open_bus_feetech(emu):
    from chaoperform.buses import open_bus
    from chaoperform.errors import InputError

    with open_bus("feetech", None, port=emu.port, timeout_ms=TIMEOUT_MS) as ours:
        assert ours.ping(2).model_name == "STS3215"
    with pytest.raises(InputError, match="baud"):
        open_bus("feetech", None, port=emu.port, baud=2_000_000)


def test_emulator_steps_its_model_while_idle(emu):
    """So the first reply after a long pause does not wait for the pause to be simulated (60 s: ~0.5 s)."""
    time.sleep(0.35)
    assert time.monotonic() - emu._last < 0.2


def test_the_feetech_figure_on_the_emulator_and_on_the_sim():
    """The tabletop figure (9 x STS3215): the same goals in angles reach both the emulated bus and the sim."""
    import numpy as np

    from chaoperform.buses import open_bus
    from chaoperform.figure.definition import load_figure

    figure = load_figure("tabletop")
    ids = [int(i) for i in figure.ids]
    target = np.clip(figure.safe_pose + 0.2, figure.lower + 0.05, figure.upper - 0.05)
    goals = dict(zip(ids, (int(t) for t in figure.to_ticks(target))))
    with feetech_bus([(s.id, s.model) for s in figure.servos]) as emu:
        with open_bus(None, figure, port=emu.port, timeout_ms=TIMEOUT_MS) as bus:
            assert [s.model_name for s in bus.scan(ids)] == ["STS3215"] * len(ids)
            bus.set_torque(ids, True)
            bus.write_goals(goals)
            time.sleep(0.5)
            state = bus.read_state(ids)
    reached = figure.from_ticks([state[i].position for i in ids])
    assert np.abs(reached - target).max() < 2 * np.pi / 4096
    with open_bus("sim", figure, realtime=False) as sim:
        sim.set_torque(ids, True)
        sim.write_goals(goals)
        sim.advance(1.5)
        state = sim.read_state(ids)
    assert np.abs(figure.from_ticks([state[i].position for i in ids]) - target).max() < 0.02


def test_configure_sets_and_persists_the_startup_registers(emu, bus):
    servo = emu.servos[2]
    servo.set("Return_Delay_Time", 250)             # 500 us before every reply
    servo.set("Response_Status_Level", 0)           # no replies to writes
    servo.set("Unloading_Condition", 0)             # faults would not cut the torque
    servo.flash[:] = servo.memory[: len(servo.flash)]
    changes = bus.configure([1, 2], limits={2: (3000, 1000)}, profile=(800, 20))
    assert any("servo 2: Response_Status_Level 0 -> 1" in c for c in changes)
    assert any("servo 2: Return_Delay_Time 250 -> 0" in c for c in changes)
    assert any("servo 2: Unloading_Condition 0 -> 44" in c for c in changes)
    assert not any(c.startswith("servo 1:") for c in changes)                   # already as wanted
    assert bus.limits == {1: (0, 4095), 2: (1000, 3000)}
    servo.power_cycle()
    assert bus.read_register(2, "Max_Position_Limit") == 3000 and bus.read_register(2, "Response_Status_Level") == 1
    assert bus.configure([1, 2], limits={2: (1000, 3000)}) == []
