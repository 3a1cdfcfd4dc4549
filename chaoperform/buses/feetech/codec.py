"""Feetech SCS/STS packet framing and checksum.

Packet: `FF FF ID LEN CODE PARAM... CHK`, LEN = len(PARAM) + 2, CHK = ~(ID + LEN + CODE + sum(PARAM)) & 0xFF.
CODE is the instruction in a request and the error byte in a status reply. No CRC, no byte stuffing.
Register values (byte order: STS little-endian, SCS big-endian; sign-magnitude "sm:N" encodings) are encoded
by the control tables (chaoperform.buses.control_table). Used by the driver, to check every reply itself,
and by the emulator, to serve the SDK.
"""

from __future__ import annotations

from enum import IntEnum
from typing import NamedTuple

HEADER = b"\xff\xff"
BROADCAST_ID = 0xFE
MAX_ID = 0xFD  # the highest id a servo can have


class Instruction(IntEnum):
    PING = 0x01
    READ = 0x02
    WRITE = 0x03
    REG_WRITE = 0x04
    ACTION = 0x05
    SYNC_READ = 0x82
    SYNC_WRITE = 0x83


class Packet(NamedTuple):
    """A decoded packet: `code` is the instruction (request) or the error byte (status reply)."""

    id: int
    code: int
    params: bytes


class FramingError(ValueError):
    """Bytes that are not a well-formed packet (bad header, length or checksum)."""


def checksum(body: bytes | bytearray) -> int:
    """Checksum over ID, LEN, CODE and PARAM bytes."""
    return ~sum(body) & 0xFF


def encode_packet(servo_id: int, code: int, params: bytes | bytearray = b"") -> bytes:
    if not 0 <= servo_id <= BROADCAST_ID:
        raise ValueError(f"servo id {servo_id} outside 0..{BROADCAST_ID}")
    if len(params) > 253:
        raise ValueError(f"{len(params)} parameter bytes do not fit one packet")
    body = bytes((servo_id, len(params) + 2, code)) + bytes(params)
    return HEADER + body + bytes((checksum(body),))


def decode_packet(data: bytes | bytearray) -> Packet:
    """Decode exactly one packet; raise FramingError on anything malformed."""
    if len(data) < 6 or data[:2] != HEADER:
        raise FramingError(f"not a packet: {bytes(data).hex(' ')}")
    length = data[3]
    if length < 2 or len(data) != length + 4:
        raise FramingError(f"length byte {length} does not match {len(data)} bytes")
    if checksum(data[2:-1]) != data[-1]:
        raise FramingError(f"bad checksum 0x{data[-1]:02x} (expected 0x{checksum(data[2:-1]):02x})")
    return Packet(data[2], data[4], bytes(data[5:-1]))


def split_packet(buffer: bytes | bytearray) -> tuple[Packet | None, int]:
    """Find the first packet in a byte stream.

    Returns (packet, bytes consumed). (None, n > 0) means n bytes of garbage (or a corrupt packet) were
    skipped; (None, 0) means more bytes are needed.
    """
    start = bytes(buffer).find(HEADER)
    if start < 0:
        return None, max(len(buffer) - 1, 0)  # keep a trailing 0xFF that may start a header
    if start > 0:
        return None, start
    if len(buffer) < 4:
        return None, 0
    if buffer[2] == 0xFF:  # FF FF FF ...: the first FF was noise
        return None, 1
    length = buffer[3]
    if length < 2:
        return None, 2
    end = length + 4
    if len(buffer) < end:
        return None, 0
    try:
        return decode_packet(buffer[:end]), end
    except FramingError:
        return None, 2
