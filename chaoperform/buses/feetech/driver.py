"""Feetech STS/SCS back end over the real scservo_sdk, with the checks the SDK leaves out.

Every reply goes through the SDK's own framing and checksum code (`txRxPacket`, `rxPacket`, GroupSyncRead,
GroupSyncWrite), then through ours: reply length, id and error byte are checked, and every value is encoded and
decoded here from the control table (sign-magnitude, byte order), so nothing depends on the SDK's endianness
global. That global (`SCS_END`) is still set before every transaction under a process-wide lock, so an STS bus
and an SCS bus can share a process.

All SDK calls run on one owner thread per bus; public methods hand them over and wait with a timeout. Failed
transactions (timeout, corrupt reply) are retried a bounded number of times; after each failure the input is
drained until it has been quiet for two timeouts, so a late reply cannot be taken for the next one's (a reply
more than three timeouts late could still be; the length and id checks catch it unless both match).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import TypeVar

import scservo_sdk as scs
from scservo_sdk import scservo_def

from chaoperform.buses.base import (
    Bus, BusError, BusTimeout, CommandRejected, CorruptReply, HardwareError, PortLost, ServoInfo, ServoState,
)
from chaoperform.buses.feetech import codec
from chaoperform.buses.feetech.codec import BROADCAST_ID, Instruction, Packet
from chaoperform.buses.control_table import Register
from chaoperform.buses.feetech.models import lookup, model_name, status_names
from chaoperform.buses.owner import OwnerThread
from chaoperform.buses.serial_port import CheckedPort
from chaoperform.errors import InputError

T = TypeVar("T")

_SDK_LOCK = threading.Lock()  # guards scservo_def.SCS_END, a module global of the SDK
STATE_FIRST, STATE_LAST = "Present_Position", "Status"  # one sync read covers position..status
SDK_BAUDS = (4800, 9600, 14400, 19200, 38400, 57600, 115200, 128000, 250000, 500000, 1000000)
DEFAULT_TIMEOUT_MS = 50.0  # LeRobot's patch of the SDK's 34 ms packet timeout, which slow adapters miss


class FeetechPort(CheckedPort, scs.PortHandler):
    """scservo_sdk's PortHandler whose clearPort() really drops stale input (the SDK's only drains TX)."""


class FeetechBus(Bus):
    """A chain of Feetech servos of one series (all STS or all SCS) on one serial port."""

    kind = "feetech"

    def __init__(self, port: str, baud: int = 1_000_000, model: str = "STS3215", *,
                 timeout_ms: float = DEFAULT_TIMEOUT_MS, scan_timeout_ms: float = 10.0, retries: int = 2,
                 call_timeout_s: float = 5.0) -> None:
        if baud not in SDK_BAUDS:
            raise InputError(port, "baud", f"{baud} is not a Feetech baud rate; use one of {SDK_BAUDS}")
        self.table, self.spec = lookup(model)
        self.lock = self.table.extra["lock_register"]
        self.voltage_unit = float(self.table.extra["voltage_unit"])
        self.port_name, self.baud = port, baud
        self.timeout_ms, self.scan_timeout_ms, self.retries = timeout_ms, scan_timeout_ms, retries
        self._owner = OwnerThread(f"feetech {port}", call_timeout_s)
        self._port: FeetechPort | None = None
        self._packets: scs.protocol_packet_handler | None = None
        self._dirty = False
        self._state_start, self._state_len = self.table.span(STATE_FIRST, STATE_LAST)

    # -- Bus interface ------------------------------------------------------------------------------------

    def open(self) -> None:
        if self._owner.running:
            return
        self._owner.start()
        try:
            self._call(self._open)
        except BaseException:
            self._owner.stop()
            raise

    def close(self) -> None:
        if not self._owner.running:
            return
        try:
            self._call(self._close)
        finally:
            self._owner.stop()

    def ping(self, servo_id: int) -> ServoInfo:
        return self._call(self._ping, servo_id, self.timeout_ms, self.retries)

    def scan(self, ids: Iterable[int]) -> list[ServoInfo]:
        def scan_all() -> list[ServoInfo]:
            found = []
            for servo_id in sorted(set(ids)):
                try:
                    found.append(self._ping(servo_id, self.scan_timeout_ms, 0))
                except BusTimeout:
                    continue
            return found
        return self._call(scan_all)

    def set_torque(self, ids: Iterable[int], enabled: bool) -> None:
        """Torque on first makes the goal the present position, so no servo jumps to a stale goal."""
        def torque() -> None:
            for servo_id in ids:
                if enabled:
                    present = self._read(servo_id, "Present_Position")
                    self._write(servo_id, "Goal_Position", present)
                self._write(servo_id, "Torque_Enable", int(enabled))
        self._call(torque)

    def write_goals(self, goals: Mapping[int, int]) -> None:
        self._call(self._sync_write, "Goal_Position", goals)

    def read_state(self, ids: Sequence[int]) -> dict[int, ServoState]:
        return self._call(self._retry, lambda: self._sync_read_state(list(ids)))

    def set_profile(self, ids: Iterable[int], velocity: int, acceleration: int) -> None:
        """Goal_Velocity in ticks/s (0 = the servo's maximum) and Acceleration in 100 ticks/s^2 (0 = maximum)."""
        def profile() -> None:
            for servo_id in ids:
                self._write(servo_id, "Acceleration", acceleration)
                self._write(servo_id, "Goal_Velocity", velocity)
        self._call(profile)

    # -- registers ----------------------------------------------------------------------------------------

    def read_register(self, servo_id: int, name: str) -> int:
        return self._call(self._read, servo_id, name)

    def write_register(self, servo_id: int, name: str, value: int) -> None:
        """A RAM register; EEPROM registers go through write_eeprom()."""
        if self.table[name].address < self.table.eeprom_end:
            raise ValueError(f"{name} is in EEPROM: use write_eeprom()")
        self._call(self._write, servo_id, name, value)

    def write_eeprom(self, servo_id: int, name: str, value: int) -> None:
        """Torque off, unlock, write, lock, read back. Torque stays off afterwards."""
        def eeprom() -> None:
            self._write(servo_id, "Torque_Enable", 0)
            self._write(servo_id, self.lock, 0)
            try:
                self._write(servo_id, name, value)
            finally:
                self._write(servo_id, self.lock, 1)
            stored = self._read(servo_id, name)
            if stored != value:
                raise CommandRejected(servo_id, 0, f"{name} reads back {stored} after writing {value}")
        self._call(eeprom)

    # -- owner-thread side --------------------------------------------------------------------------------

    def _call(self, fn: Callable[..., T], *args: object) -> T:
        return self._owner.call(fn, *args)

    def _open(self) -> None:
        self._port = FeetechPort(self.port_name, self.timeout_ms)
        self._port.baudrate = self.baud
        self._port.openPort()
        self._packets = scs.PacketHandler(int(self.table.protocol))

    def _close(self) -> None:
        if self._port is not None and self._port.ser is not None:
            self._port.closePort()
        self._port = None

    def _retry(self, action: Callable[[], T], retries: int | None = None) -> T:
        for attempt in range((self.retries if retries is None else retries) + 1):
            try:
                return action()
            except (BusTimeout, CorruptReply) as err:
                failure = err
        raise failure

    def _sdk(self, action: Callable[[], T]) -> T:
        """One SDK transaction: drain after an earlier failure, set the SDK's endianness, run, release."""
        port = self._port
        if port is None:
            raise PortLost(f"{self.port_name}: bus is not open")
        if self._dirty:
            port.drain(2 * port.timeout_ms / 1000.0)
            self._dirty = False
        with _SDK_LOCK:
            scservo_def.SCS_SETEND(int(self.table.protocol))
            try:
                return action()
            finally:
                port.is_using = False  # the SDK leaves it set when an exception passes through it

    def _check(self, result: int, what: str) -> None:
        if result == scs.COMM_SUCCESS:
            return
        self._dirty = True
        if result == scs.COMM_RX_TIMEOUT:
            raise BusTimeout(f"{what}: no reply within {self._port.timeout_ms:g} ms")
        if result == scs.COMM_RX_CORRUPT:
            raise CorruptReply(f"{what}: incomplete or bad-checksum reply")
        if result == scs.COMM_TX_FAIL:
            raise PortLost(f"{what}: could not send the request")
        raise BusError(f"{what}: {self._packets.getTxRxResult(result)}")

    def _reply(self, raw: list[int], servo_id: int, n_params: int, what: str) -> Packet:
        """Our own checks of a reply the SDK accepted: framing, id, length, error byte."""
        try:
            packet = codec.decode_packet(bytes(raw[: raw[3] + 4]) if len(raw) >= 4 else bytes(raw))
        except codec.FramingError as err:
            self._dirty = True
            raise CorruptReply(f"{what}: {err}") from None
        if packet.id != servo_id:
            self._dirty = True
            raise CorruptReply(f"{what}: reply from servo {packet.id}")
        if len(packet.params) != n_params:
            self._dirty = True
            raise CorruptReply(f"{what}: {len(packet.params)} data byte(s) in the reply, expected {n_params}")
        return packet

    def _hardware(self, servo_id: int, bits: int) -> None:
        if bits:
            raise HardwareError(servo_id, bits, status_names(self.table, bits))

    def _transact(self, servo_id: int, instruction: Instruction, params: bytes, n_reply: int, what: str,
                  retries: int | None = None) -> Packet:
        def once() -> Packet:
            tx = [0, 0, servo_id, len(params) + 2, instruction, *params, 0]
            raw, result, _ = self._sdk(lambda: self._packets.txRxPacket(self._port, tx))
            self._check(result, what)
            return self._reply(raw, servo_id, n_reply, what)
        packet = self._retry(once, retries)
        self._hardware(servo_id, packet.code)
        return packet

    def _ping(self, servo_id: int, timeout_ms: float, retries: int) -> ServoInfo:
        """PING, then READ of firmware and Model_Number (the SDK's ping is PING + READ(3, 2))."""
        self._port.timeout_ms = timeout_ms
        try:
            self._transact(servo_id, Instruction.PING, b"", 0, f"ping servo {servo_id}", retries)
            last = self.table["Model_Number"]
            packet = self._transact(servo_id, Instruction.READ, bytes((0, last.address + last.size)),
                                    last.address + last.size, f"servo {servo_id} model", retries)
        finally:
            self._port.timeout_ms = self.timeout_ms
        values = self.table.decode_block(0, packet.params)
        number = values["Model_Number"]
        return ServoInfo(servo_id, number, model_name(number), values["Firmware_Major_Version"] * 100
                         + values["Firmware_Minor_Version"])

    def _read(self, servo_id: int, name: str) -> int:
        reg = self.table[name]
        packet = self._transact(servo_id, Instruction.READ, bytes((reg.address, reg.size)), reg.size,
                                f"read servo {servo_id} {name}")
        return self.table.decode(reg, packet.params)

    def _write(self, servo_id: int, name: str, value: int) -> None:
        reg = self.table[name]
        if not reg.writable:
            raise ValueError(f"{name} is read-only")
        self._transact(servo_id, Instruction.WRITE, bytes((reg.address,)) + self._encode(reg, value), 0,
                       f"write servo {servo_id} {name}={value}")

    def _encode(self, reg: Register, value: int) -> bytes:
        """The register's bytes for `value`; ValueError where the table would clamp or wrap it."""
        data = self.table.encode(reg, int(value))
        if self.table.decode(reg, data) != value:
            raise ValueError(f"{value} does not fit {reg.name} ({reg.size} byte(s), {reg.encoding})")
        return data

    def _sync_write(self, name: str, values: Mapping[int, int]) -> None:
        if not values:
            return
        reg = self.table[name]
        group = scs.GroupSyncWrite(self._port, self._packets, reg.address, reg.size)
        for servo_id, value in values.items():
            group.addParam(int(servo_id), list(self._encode(reg, value)))
        self._check(self._sdk(group.txPacket), f"sync write {name}")

    def _sync_read_state(self, ids: list[int]) -> dict[int, ServoState]:
        """SYNC_READ of Present_Position..Status; each reply checked whole (the SDK drops its error byte)."""
        if not ids:
            return {}
        group = scs.GroupSyncRead(self._port, self._packets, self._state_start, self._state_len)
        for servo_id in ids:
            group.addParam(servo_id)
        what = f"sync read of servos {ids}"

        def exchange() -> dict[int, Packet]:
            self._check(group.txPacket(), what)
            replies: dict[int, Packet] = {}
            pending = list(ids)
            while pending:
                raw, result = self._packets.rxPacket(self._port)
                if result == scs.COMM_RX_TIMEOUT:
                    break
                self._check(result, what)
                if raw[2] not in pending:
                    self._dirty = True
                    raise CorruptReply(f"{what}: unexpected reply from servo {raw[2]}")
                servo_id = raw[2]
                del pending[: pending.index(servo_id) + 1]  # servos skipped before it stayed silent
                replies[servo_id] = self._reply(raw, servo_id, self._state_len, f"servo {servo_id} state")
            return replies

        replies = self._sdk(exchange)
        missing = [i for i in ids if i not in replies]
        if missing:
            self._dirty = True
            raise BusTimeout(f"{what}: servo(s) {missing} did not answer within {self._port.timeout_ms:g} ms")
        return {servo_id: self._state(servo_id, replies[servo_id]) for servo_id in ids}

    def _state(self, servo_id: int, packet: Packet) -> ServoState:
        values = self.table.decode_block(self._state_start, packet.params)
        bits = packet.code | values["Status"]
        return ServoState(
            id=servo_id, position=values["Present_Position"], temperature=float(values["Present_Temperature"]),
            load=values["Present_Load"] * self.spec.load_per_unit,
            voltage=values["Present_Voltage"] * self.voltage_unit,
            hardware_error=bits, hardware_error_names=status_names(self.table, bits), time=time.monotonic(),
        )

