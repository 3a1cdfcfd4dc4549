"""Feetech framing and value encoding, against the byte examples of the protocol (notes/servo-buses.md)."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from chaoperform.buses.feetech import codec
from chaoperform.buses.feetech.models import error_names, lookup, model_name

STS, _ = lookup("STS3215")
SCS, _ = lookup("SCS0009")


def test_packets_match_the_protocol_examples():
    goal = STS.encode(STS["Goal_Position"], 2048)
    assert codec.encode_packet(1, codec.Instruction.WRITE, bytes([42]) + goal).hex(" ") == "ff ff 01 05 03 2a 00 08 c4"
    assert codec.encode_packet(1, codec.Instruction.READ, bytes([56, 2])).hex(" ") == "ff ff 01 04 02 38 02 be"
    sync = bytes([42, 2, 1, 0, 8, 2, 0, 8])
    assert codec.encode_packet(0xFE, codec.Instruction.SYNC_WRITE, sync).hex(" ") == \
        "ff ff fe 0a 83 2a 02 01 00 08 02 00 08 35"


def test_decode_rejects_bad_checksum_and_length():
    good = codec.encode_packet(3, 0, b"\x01\x02")
    assert codec.decode_packet(good) == codec.Packet(3, 0, b"\x01\x02")
    with pytest.raises(codec.FramingError, match="checksum"):
        codec.decode_packet(good[:-1] + bytes([good[-1] ^ 1]))
    with pytest.raises(codec.FramingError, match="length"):
        codec.decode_packet(good[:-2] + good[-1:])


def test_split_packet_resynchronises_after_garbage_and_corruption():
    good = codec.encode_packet(1, codec.Instruction.PING)
    bad = bytearray(codec.encode_packet(2, codec.Instruction.PING))
    bad[-1] ^= 0xFF
    stream = bytearray(b"\x00\xff\x13" + bad + good)
    packets = []
    while stream:
        packet, used = codec.split_packet(stream)
        if used == 0:
            break
        del stream[:used]
        if packet:
            packets.append(packet)
    assert packets == [codec.Packet(1, codec.Instruction.PING, b"")]
    assert codec.split_packet(good[:5]) == (None, 0)  # incomplete: wait for more bytes


def test_byte_order_per_series():
    assert STS.encode(STS["Model_Number"], 777) == bytes([0x09, 0x03])
    assert SCS.encode(SCS["Model_Number"], 1284) == bytes([0x05, 0x04])
    assert model_name(777) == "STS3215" and model_name(1284) == "SCS0009" and model_name(1) == ""


def test_sign_magnitude_bits():
    assert STS.encode(STS["Goal_Position"], -5) == bytes([0x05, 0x80])      # bit 15
    assert STS.encode(STS["Homing_Offset"], -5) == bytes([0x05, 0x08])      # bit 11
    assert STS.decode(STS["Present_Load"], bytes([0x64, 0x04])) == -100     # bit 10
    assert SCS.encode(SCS["Goal_Velocity"], -1) == bytes([0x80, 0x01])      # big-endian, bit 15


@settings(deadline=None, max_examples=300)
@given(st.sampled_from([(t, r) for t in (STS, SCS) for r in t.registers.values() if r.encoding.startswith("sm:")]),
       st.data())
def test_sign_magnitude_round_trip(table_register, data):
    table, register = table_register
    bit = int(register.encoding[3:])
    value = data.draw(st.integers(-(1 << bit) + 1, (1 << bit) - 1))
    raw = table.encode(register, value)
    assert table.decode(register, raw) == value
    magnitude = int.from_bytes(raw, table.byteorder)
    assert bool(magnitude >> bit & 1) == (value < 0) and magnitude & ((1 << bit) - 1) == abs(value)


def test_error_names():
    assert error_names(STS, 0x24) == ("overheat", "overload")
    assert error_names(STS, 0x10) == ("bit 4",)


@settings(deadline=None, max_examples=300)
@given(st.binary(max_size=40), st.integers(0, 253), st.binary(max_size=20))
def test_split_packet_fuzz(garbage, servo_id, params):
    """Any byte stream: no exception, only checksum-valid packets; after 0xFF-free noise the packet is found."""
    packet = codec.encode_packet(servo_id, codec.Instruction.WRITE, params)
    stream, found = bytearray(garbage + packet), []
    while True:
        result, used = codec.split_packet(stream)
        if used == 0:
            break
        del stream[:used]
        if result is not None:
            found.append(result)
    for p in found:
        assert codec.decode_packet(codec.encode_packet(p.id, p.code, p.params)) == p
    if 0xFF not in garbage:
        assert found[-1] == codec.Packet(servo_id, codec.Instruction.WRITE, params)
