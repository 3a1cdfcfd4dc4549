"""The bus layer's common parts: control tables, the pty emulator core, the checked port, the owner thread."""

from __future__ import annotations

import gc
import json
import os
import sys
import threading
import time

import pytest
import serial
from dynamixel_sdk import COMM_RX_TIMEOUT, PacketHandler, PortHandler

from chaoperform.buses.base import BusTimeout, PortBusy
from chaoperform.buses.dynamixel import DynamixelBus
from chaoperform.buses.dynamixel.models import table_for
from chaoperform.buses.emulators.dynamixel import DynamixelServo, dynamixel_bus
from chaoperform.buses.emulators.pty import Fault
from chaoperform.buses.owner import OwnerThread
from chaoperform.buses.serial_port import check_latency_timer
from chaoperform.errors import InputError

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="pseudo-terminals need a POSIX system")


def test_control_table_encodings_round_trip():
    x, ax = table_for(2.0), table_for(1.0)
    assert x.encode(x["Goal_Position"], -1) == b"\xff\xff\xff\xff"
    assert x.decode(x["Present_Position"], b"\x00\xfd\xff\xff") == -768
    assert ax.encode(ax["Present_Load"], -100) == (100 | 1 << 10).to_bytes(2, "little")
    assert ax.decode(ax["Present_Load"], (100 | 1 << 10).to_bytes(2, "little")) == -100
    block = x.encode(x["Present_Input_Voltage"], 121) + x.encode(x["Present_Temperature"], 41)
    assert x.decode_block(144, block) == {"Present_Input_Voltage": 121, "Present_Temperature": 41}
    assert x.span("Present_Current", "Present_Temperature") == (126, 21)
    assert x.model_by_number(1020).name == "XM430-W350"
    with pytest.raises(InputError, match="XM430-W350"):
        x.model("XM999")


def test_fault_specs_parse_and_reject_nonsense():
    assert Fault.parse("late:*:80") == Fault("late", None, 80.0)
    assert Fault.parse("drop:3") == Fault("drop", 3, None)
    assert Fault.parse("drop:3:0.25") == Fault("drop", 3, 0.25)
    assert Fault.parse("close:2.5") == Fault("close", None, 2.5)
    for bad in ("explode:1", "late:x", "drop:1:2:3"):
        with pytest.raises(InputError):
            Fault.parse(bad)


def test_present_position_slews_toward_goal_at_profile_speed():
    servo = DynamixelServo(1, "XM430-W350")
    servo.set("Profile_Velocity", 100)          # 100 x 0.229 rpm = 1563 ticks/s
    servo.set("Torque_Enable", 1)
    servo.set("Goal_Position", 3000)
    for _ in range(10):
        servo.step(0.02)
    expected = 2048 + 100 * 0.229 / 60 * 4096 * 0.2
    assert servo.get("Present_Position") == pytest.approx(expected, abs=1)
    for _ in range(100):
        servo.step(0.02)
    assert servo.get("Present_Position") == 3000
    assert servo.get("Moving") == 0


def test_temperature_rises_under_load_and_overheat_shuts_torque_off():
    cool, loaded = DynamixelServo(1, "XM430-W350"), DynamixelServo(2, "XM430-W350")
    for servo in (cool, loaded):
        servo.set("Torque_Enable", 1)
    loaded.external_load = 0.9
    for _ in range(200):                         # 10 s
        cool.step(0.05)
        loaded.step(0.05)
    assert cool.get("Present_Temperature") == 25
    assert loaded.get("Present_Temperature") >= 38
    assert loaded.get("Present_Current") == round(0.9 / 0.00117)
    loaded.temperature = 81.0
    loaded.step(0.01)
    assert loaded.get("Hardware_Error_Status") == 1 << 2
    assert loaded.get("Torque_Enable") == 0      # Shutdown mask 52 includes overheat


def test_event_record_is_json_lines_with_decoded_writes(tmp_path):
    record = tmp_path / "bus.jsonl"
    with dynamixel_bus([(1, "XM430-W350")], record=record) as emu:
        port = PortHandler(emu.port)
        port.openPort()
        packets = PacketHandler(2.0)
        assert packets.write1ByteTxRx(port, 1, 64, 1) == (0, 0)
        assert packets.write4ByteTxRx(port, 1, 116, 2100) == (0, 0)
        port.closePort()
    lines = [json.loads(line) for line in record.read_text().splitlines()]
    writes = [w for e in lines if e["event"] == "instruction" for w in e["writes"]]
    assert writes == [{"id": 1, "register": "Torque_Enable", "value": 1},
                      {"id": 1, "register": "Goal_Position", "value": 2100}]
    times = [e["t"] for e in lines]
    assert times == sorted(times) and lines == emu.events



def _heap_growth(history, record, writes=1500):
    """Tracked objects the emulator's heap gains while serving `writes` goal writes (after a full collection)."""
    with dynamixel_bus([(1, "XM430-W350")], record=record, history=history) as emu:
        port = PortHandler(emu.port)
        port.openPort()
        packets = PacketHandler(2.0)
        assert packets.write1ByteTxRx(port, 1, 64, 1) == (0, 0)
        gc.collect()
        before = len(gc.get_objects())
        for i in range(writes):
            assert packets.write4ByteTxRx(port, 1, 116, 2000 + i % 100) == (0, 0)
        gc.collect()
        growth = len(gc.get_objects()) - before
        port.closePort()
    return growth, emu


def test_served_emulator_heap_stays_bounded_while_the_record_file_keeps_everything(tmp_path):
    """A served emulator (history=N) must not grow its heap per instruction: a growing heap made CPython's
    first full collection ~20 s into a 100 Hz show stop the serving thread for 30-47 ms, past the host's
    20 ms reply timeout (a retried state read, superseded goal writes)."""
    unbounded, _ = _heap_growth(None, None)
    record = tmp_path / "bus.jsonl"
    bounded, emu = _heap_growth(50, record)
    assert unbounded >= 1500          # the measure sees the per-instruction growth of a kept history
    assert bounded < 300
    lines = [json.loads(line) for line in record.read_text().splitlines()]
    assert emu.instructions == sum(e["event"] == "instruction" for e in lines) == 1501
    assert 50 <= len(emu.events) <= 100 and emu.events == lines[-len(emu.events):]


def test_emulator_survives_the_host_reopening_the_port_and_hears_only_its_baud_rate():
    with dynamixel_bus([(1, "XM430-W350"), (2, "XM430-W350")]) as emu:
        emu.servos[2].set_baud(57600)
        packets = PacketHandler(2.0)
        for _ in range(3):
            port = PortHandler(emu.port)
            port.openPort()
            for baud, answering in ((57600, 2), (1_000_000, 1)):
                port.setBaudRate(baud)            # closes and reopens, as every SDK baud change does
                assert packets.ping(port, answering) == (1020, 0, 0)
                assert packets.ping(port, 3 - answering)[1] == COMM_RX_TIMEOUT
            port.closePort()


def test_second_exclusive_open_is_port_busy():
    with dynamixel_bus([(1, "XM430-W350")]) as emu, DynamixelBus(emu.port) as first:
        second = DynamixelBus(emu.port)
        with pytest.raises(PortBusy):
            second.open()
        assert first.ping(1).model_name == "XM430-W350"


def test_waiting_for_a_reply_does_not_burn_a_core():
    """The SDK busy-waits on a timeout-0 read; our port blocks in select()."""
    with dynamixel_bus([(1, "XM430-W350")]) as emu:
        sdk_port = PortHandler(emu.port)
        sdk_port.openPort()
        packets = PacketHandler(2.0)
        cpu, wall = time.thread_time(), time.perf_counter()
        for _ in range(5):
            assert packets.ping(sdk_port, 9)[1] != 0
        sdk_cpu, sdk_wall = time.thread_time() - cpu, time.perf_counter() - wall
        sdk_port.closePort()
        with DynamixelBus(emu.port, timeout_ms=34, retries=0) as bus:
            for _ in range(5):
                with pytest.raises(BusTimeout):
                    bus.ping(9)
            ours_cpu = bus._owner.busy_s
    assert sdk_cpu > 0.2 * sdk_wall               # the SDK spins whenever it gets a core
    assert ours_cpu < 0.2 * sdk_cpu               # ours sleeps through the same five timeouts


def test_owner_thread_returns_raises_and_times_out():
    owner = OwnerThread("test", call_timeout_s=0.05)
    owner.start()
    try:
        assert owner.call(lambda a, b: a + b, 2, 3) == 5
        assert owner.call(threading.current_thread).name.startswith("test")
        with pytest.raises(ZeroDivisionError):
            owner.call(lambda: 1 / 0)
        with pytest.raises(BusTimeout):
            owner.call(time.sleep, 0.2)
    finally:
        owner.stop()


def test_latency_timer_is_lowered_where_writable(tmp_path):
    sysfs = tmp_path / "latency_timer"
    sysfs.write_text("16\n")
    assert check_latency_timer("/dev/ttyUSB0", sysfs) == 1
    assert sysfs.read_text().strip() == "1"
    with dynamixel_bus([(1, "XM430-W350")]) as emu:
        assert check_latency_timer(emu.port) is None     # a pty is no usb-serial device


def test_port_closing_under_the_host_fails_its_reads():
    with dynamixel_bus([(1, "XM430-W350")]) as emu:
        ser = serial.Serial(emu.port, 1_000_000, timeout=0.2)
        emu.close_port()
        deadline = time.monotonic() + 2
        while not emu.closed and time.monotonic() < deadline:
            time.sleep(0.01)
        with pytest.raises((serial.SerialException, OSError)):
            ser.write(b"\xff" * 8)
            ser.read(8)
        ser.close()
        assert not os.path.exists(emu.port) or emu.closed
