"""The Dynamixel emulator byte for byte (e-Manual examples), and the SDK pitfalls our driver exists to fix,
shown with the raw dynamixel_sdk against the same emulator."""

from __future__ import annotations

import sys
import time

import pytest
import serial
from hypothesis import given, settings
from hypothesis import strategies as st
from dynamixel_sdk import COMM_RX_TIMEOUT, COMM_SUCCESS, GroupSyncRead, PacketHandler, PortHandler

from chaoperform.buses.dynamixel import DynamixelBus
from chaoperform.buses.dynamixel.codec import crc16, frame1, frame2, stuff, unstuff
from chaoperform.buses.base import CorruptReply
from chaoperform.buses.emulators.dynamixel import DynamixelCodec, dynamixel_bus
from chaoperform.buses.emulators.pty import Fault

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="pseudo-terminals need a POSIX system")


def exchange(ser: serial.Serial, packet: bytes, expect: int, wait: float = 0.5) -> bytes:
    ser.reset_input_buffer()
    ser.write(packet)
    deadline = time.monotonic() + wait
    data = b""
    while len(data) < expect and time.monotonic() < deadline:
        data += ser.read(expect - len(data))
    return data


def test_crc_and_framing_match_the_emanual():
    assert crc16(b"123456789") == 0xFEE8
    assert frame2(1, b"\x01") == bytes.fromhex("FF FF FD 00 01 03 00 01 19 4E")
    assert frame2(1, bytes.fromhex("02 84 00 04 00")) == bytes.fromhex("FF FF FD 00 01 07 00 02 84 00 04 00 1D 15")
    assert frame2(1, bytes.fromhex("03 74 00 FF FF FD 00")) == bytes.fromhex(
        "FF FF FD 00 01 0A 00 03 74 00 FF FF FD FD 00 21 E7")
    assert frame1(1, b"\x01") == bytes.fromhex("FF FF 01 02 01 FB")


def test_emulator_answers_the_emanual_packets_byte_for_byte():
    with dynamixel_bus([(1, "XM430-W210")]) as emu:
        emu.servos[1].set("Firmware_Version", 0x26)
        emu.servos[1].set("Return_Delay_Time", 0)
        emu.servos[1].set("Max_Position_Limit", 0x7FFFFFFF)
        with serial.Serial(emu.port, 1_000_000, timeout=0.1) as ser:
            assert exchange(ser, bytes.fromhex("FF FF FD 00 01 03 00 01 19 4E"), 14) == bytes.fromhex(
                "FF FF FD 00 01 07 00 55 00 06 04 26 65 5D")
            # the stuffed WRITE of 0x00FDFFFF to Goal Position: unstuffed and stored
            reply = exchange(ser, bytes.fromhex("FF FF FD 00 01 0A 00 03 74 00 FF FF FD FD 00 21 E7"), 11)
            assert reply[7:9] == b"\x55\x00"
            assert emu.servos[1].get("Goal_Position") == 0x00FDFFFF
            # a reply containing FF FF FD is stuffed by the servo too
            reply = exchange(ser, frame2(1, bytes.fromhex("02 74 00 04 00")), 16)
            assert reply == frame2(1, bytes.fromhex("55 00 FF FF FD 00")) and reply[5] == 0x09
            # a bad CRC is ignored, a broadcast WRITE gets no reply, a broadcast PING gets every servo
            assert exchange(ser, bytes.fromhex("FF FF FD 00 01 03 00 01 19 4F"), 1, wait=0.05) == b""
            assert exchange(ser, frame2(0xFE, bytes.fromhex("03 41 00 01")), 1, wait=0.05) == b""
            assert emu.servos[1].get("LED") == 1
            assert len(exchange(ser, frame2(0xFE, b"\x01"), 14)) == 14


def test_status_return_level_and_return_delay():
    with dynamixel_bus([(1, "XM430-W350")]) as emu:
        with serial.Serial(emu.port, 1_000_000, timeout=0.1) as ser:
            start = time.perf_counter()
            assert len(exchange(ser, frame2(1, b"\x01"), 14)) == 14
            assert time.perf_counter() - start >= 0.0005          # default Return Delay Time 250 = 500 us
            emu.servos[1].set("Status_Return_Level", 0)
            assert exchange(ser, frame2(1, bytes.fromhex("02 84 00 04 00")), 1, wait=0.05) == b""
            assert len(exchange(ser, frame2(1, b"\x01"), 14)) == 14   # PING always answers


def test_sdk_takes_a_late_reply_as_the_next_reads_success():
    """Why the driver drains after a failure: the SDK's flush runs before the late bytes arrive."""
    with dynamixel_bus([(1, "XM430-W350")]) as emu:
        port = PortHandler(emu.port)
        port.openPort()
        packets = PacketHandler(2.0)
        emu.inject(Fault("late", 1, 45.0))
        assert packets.read4ByteTxRx(port, 1, 132)[1] == COMM_RX_TIMEOUT
        emu.move(1, 3000)
        value, result, _ = packets.read4ByteTxRx(port, 1, 132)
        assert (value, result) == (2048, COMM_SUCCESS)              # stale, reported as success
        port.closePort()


def test_sdk_sync_read_hides_the_alert_bit_and_takes_short_replies():
    with dynamixel_bus([(1, "XM430-W350"), (2, "XM430-W350")]) as emu:
        emu.inject(Fault("overload", 2))
        port = PortHandler(emu.port)
        port.openPort()
        packets = PacketHandler(2.0)
        group = GroupSyncRead(port, packets, 132, 4)
        for servo_id in (1, 2):
            group.addParam(servo_id)
        assert group.txRxPacket() == COMM_SUCCESS                   # alert bit 0x80 dropped
        assert packets.read1ByteTxRx(port, 2, 70)[2] & 0x80         # only a single READ shows it
        emu.inject(Fault("short", 2))
        assert group.txRxPacket() == COMM_SUCCESS
        garbage = group.getData(2, 132, 4)                          # 3 data bytes + the CRC's low byte
        assert garbage != 2048 and garbage >> 24 == frame2(2, bytes.fromhex("55 80 00 08 00"))[-2]
        port.closePort()
        with DynamixelBus(emu.port, timeout_ms=200, retries=0) as bus:   # a loaded host may answer late
            with pytest.raises(CorruptReply, match="3 data byte"):
                bus.read_register(2, "Present_Position")
            emu.clear_faults()
            assert bus.read_state([1, 2])[2].hardware_error_names == ("overload",)


@settings(deadline=None, max_examples=150)
@given(noise=st.binary(max_size=40), params=st.binary(max_size=24), servo_id=st.integers(0, 252),
       protocol=st.sampled_from([1.0, 2.0]))
def test_parser_finds_the_packet_after_any_noise(noise, params, servo_id, protocol):
    """Whatever garbage (without header bytes) precedes it, the parser recovers the instruction, unstuffed."""
    codec = DynamixelCodec(protocol)
    frame = frame2 if protocol == 2.0 else frame1
    buffer = bytearray(noise.replace(b"\xff", b"\x00") + frame(servo_id, b"\x03" + params))
    found = codec.parse(buffer)
    assert [(i.name, i.servo_id, i.params) for i in found] == [("WRITE", servo_id, params)]
    assert unstuff(stuff(params)) == params
