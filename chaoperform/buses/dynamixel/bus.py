"""Dynamixel back end over the real dynamixel_sdk: Protocol 2.0 (X series) and 1.0 (AX/MX).

The SDK frames every packet and checks its CRC/checksum (PacketHandler.txRxPacket / rxPacket, GroupSyncRead
for the request, GroupSyncWrite); we check every reply again: id, parameter count, and the error byte, which
the SDK's sync read throws away (a hardware alert there is otherwise invisible). Values are encoded and
decoded here from the control table. On top:
- one owner thread per port (buses/owner.py), callers block on results with a timeout;
- the port (buses/serial_port.py): exclusive open, select() instead of the SDK's busy-wait, monotonic packet
  timeout, PortLost/PortBusy, FTDI latency timer check;
- bounded retries of timeouts and corrupt replies; after any failure the input is drained until quiet for
  two timeouts, so a late reply is never taken for the next transaction's (the SDK's own flush happens
  before the late bytes arrive);
- hardware errors: the alert bit of every reply (2.0) or the error bits (1.0), and a round-robin READ of
  Hardware Error Status (70) on each read_state(), decoded into names; a servo refusing an instruction
  raises CommandRejected;
- configure(): Return Delay 0, Status Return Level 2, Shutdown mask, position mode, EEPROM limits checked
  (and set to the figure's range), profile velocity/acceleration.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import TypeVar

import dynamixel_sdk as dxl

from chaoperform.buses.base import (
    Bus, BusError, BusTimeout, CommandRejected, CorruptReply, HardwareError, PortLost, ServoInfo, ServoState,
)
from chaoperform.buses.control_table import ModelSpec
from chaoperform.buses.dynamixel import models
from chaoperform.buses.dynamixel.protocol import CODES, ERR_ALERT
from chaoperform.buses.owner import OwnerThread
from chaoperform.buses.serial_port import DEFAULT_TIMEOUT_MS, CheckedPort
from chaoperform.errors import InputError

T = TypeVar("T")
SDK_BAUDS = (9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 576000, 921600, 1000000, 1152000,
             2000000, 2500000, 3000000, 3500000, 4000000)
STATE = {2.0: ("Present_Current", "Present_Temperature"), 1.0: ("Present_Position", "Present_Temperature")}
SHUTDOWN_DEFAULT = {2.0: ("overheat", "electrical shock", "overload"), 1.0: ("overheat", "overload")}
MAX_ID = 252


class DynamixelPort(CheckedPort, dxl.PortHandler):
    """dynamixel_sdk's PortHandler with buses/serial_port.py's fixes."""


class DynamixelBus(Bus):
    """Dynamixel servos of one protocol on one serial port."""

    kind = "dynamixel"

    def __init__(self, port: str, baud: int = 1_000_000, protocol: float = 2.0, *,
                 models_by_id: Mapping[int, str] | None = None, model: str | None = None,
                 timeout_ms: float = DEFAULT_TIMEOUT_MS, scan_timeout_ms: float = 10.0, retries: int = 2,
                 call_timeout_s: float = 5.0) -> None:
        if baud not in SDK_BAUDS:
            raise InputError(port, "baud", f"{baud} is not a Dynamixel baud rate; use one of {SDK_BAUDS}")
        if float(protocol) not in models.TABLE_FILES:
            raise InputError(port, "protocol", f"protocol {protocol} unknown; use 1 or 2")
        self.protocol = float(protocol)
        self.wide = self.protocol >= 2.0
        self.table = models.table_for(self.protocol)
        self.default_model = self.table.model(model or models.DEFAULT_MODEL[self.protocol])
        self.models = {int(i): self.table.model(name) for i, name in (models_by_id or {}).items()}
        self.port_name, self.baud = port, baud
        self.timeout_ms, self.scan_timeout_ms, self.retries = timeout_ms, scan_timeout_ms, retries
        self.owner = OwnerThread(f"dynamixel {port}", call_timeout_s)
        self.port: DynamixelPort | None = None
        self.packets = dxl.PacketHandler(self.protocol)
        self.hardware_errors: dict[int, int] = {}     # last known Hardware Error Status per id
        self.limits: dict[int, tuple[int, int]] = {}  # position limits read by configure(), goals clamp to them
        self.clamped = 0                              # goals clamped to those limits
        self._dirty = False
        self._poll = 0
        self._state_start, self._state_len = self.table.span(*STATE[self.protocol])

    # -- Bus interface ------------------------------------------------------------------------------------
    def open(self) -> None:
        if self.owner.running:
            return
        self.owner.start()
        try:
            self.owner.call(self._open)
        except BaseException:
            self.owner.stop()
            raise

    def close(self) -> None:
        if not self.owner.running:
            return
        try:
            self.owner.call(self._close)
        finally:
            self.owner.stop()

    def ping(self, servo_id: int) -> ServoInfo:
        return self.owner.call(self._retry, lambda: self._ping(servo_id))

    def scan(self, ids: Iterable[int] = range(MAX_ID + 1)) -> list[ServoInfo]:
        return self.owner.call(self._scan, sorted(set(ids)))

    def set_torque(self, ids: Iterable[int], enabled: bool) -> None:
        """Torque on first makes the goal the present position, so no servo jumps to a stale goal.
        Torque off also works on a servo with a hardware error (recorded in hardware_errors)."""
        def torque() -> None:
            for servo_id in ids:
                if enabled:
                    self._write(servo_id, "Goal_Position", self._read(servo_id, "Present_Position"))
                self._write(servo_id, "Torque_Enable", int(enabled), hardware_ok=not enabled)
        self.owner.call(torque)

    def write_goals(self, goals: Mapping[int, int]) -> None:
        self.owner.call(self._sync_write, "Goal_Position", {i: self._clamp(i, v) for i, v in goals.items()})

    def read_state(self, ids: Sequence[int]) -> dict[int, ServoState]:
        return self.owner.call(self._read_state, list(ids))

    def set_profile(self, ids: Iterable[int], velocity: int, acceleration: int) -> None:
        """2.0: Profile Velocity (0.229 rpm) and Profile Acceleration (214.6 rev/min^2), 0 = unlimited.
        1.0: Moving Speed (0.114 rpm, 0 = maximum); 1.0 servos have no acceleration register here."""
        def profile() -> None:
            for servo_id in ids:
                if self.wide:
                    self._write(servo_id, "Profile_Acceleration", acceleration)
                    self._write(servo_id, "Profile_Velocity", velocity)
                else:
                    self._write(servo_id, "Moving_Speed", velocity)
        self.owner.call(profile)

    def reboot(self, servo_id: int) -> None:
        """REBOOT (2.0 only): the only way to clear a hardware-error shutdown; waits for the servo to return."""
        if not self.wide:
            super().reboot(servo_id)
        self.owner.call(self._reboot, servo_id)

    # -- registers and startup ----------------------------------------------------------------------------
    def read_register(self, servo_id: int, name: str) -> int:
        return self.owner.call(self._read, servo_id, name)

    def write_register(self, servo_id: int, name: str, value: int) -> None:
        self.owner.call(self._write, servo_id, name, value)

    def configure(self, ids: Iterable[int], *, limits: Mapping[int, tuple[int, int]] | None = None,
                  profile: tuple[int, int] | None = None) -> list[str]:
        """Startup configuration; returns what was changed. EEPROM changes switch the torque off first.

        Return Delay Time 0, Status Return Level 2, Shutdown mask (overheat, overload, electrical shock),
        position mode (2.0), position limits = `limits[id]` (ticks) where given, else read and kept;
        `profile` = (velocity, acceleration) as in set_profile()."""
        return self.owner.call(self._configure, list(ids), dict(limits or {}), profile)

    # -- owner-thread side --------------------------------------------------------------------------------
    def _open(self) -> None:
        self.port = DynamixelPort(self.port_name, self.timeout_ms)
        self.port.baudrate = self.baud
        self.port.openPort()
        if self.port.latency_timer_ms and self.port.latency_timer_ms > 1:
            self.port.timeout_ms = max(self.timeout_ms, 2.0 * self.port.latency_timer_ms + 4.0)

    def _close(self) -> None:
        if self.port is not None and self.port.ser is not None:
            self.port.closePort()
        self.port = None

    def _model(self, servo_id: int) -> ModelSpec:
        return self.models.get(servo_id, self.default_model)

    def _retry(self, action: Callable[[], T], retries: int | None = None) -> T:
        failure: BusError | None = None
        for _ in range((self.retries if retries is None else retries) + 1):
            try:
                return action()
            except (BusTimeout, CorruptReply) as err:
                failure = err
        raise failure

    def _sdk(self, action: Callable[[], T]) -> T:
        """One SDK exchange: drain after an earlier failure, run, release the SDK's busy flag."""
        port = self.port
        if port is None:
            raise PortLost(f"{self.port_name}: bus is not open")
        if self._dirty:
            port.drain(2 * port.timeout_ms / 1000.0)
            self._dirty = False
        try:
            return action()
        finally:
            port.is_using = False  # the SDK leaves it set when an exception passes through it

    def _check(self, result: int, what: str) -> None:
        if result == dxl.COMM_SUCCESS:
            return
        self._dirty = True
        if result == dxl.COMM_RX_TIMEOUT:
            raise BusTimeout(f"{what}: no reply within {self.port.timeout_ms:g} ms")
        if result == dxl.COMM_RX_CORRUPT:
            raise CorruptReply(f"{what}: incomplete reply or bad {'CRC' if self.wide else 'checksum'}")
        if result in (dxl.COMM_TX_FAIL, dxl.COMM_TX_ERROR):
            raise PortLost(f"{what}: could not send the request")
        raise BusError(f"{what}: {self.packets.getTxRxResult(result)}")

    def _unpack(self, rx: list[int], servo_id: int, n_params: int | None, what: str) -> tuple[int, bytes]:
        """Our checks of a reply the SDK accepted: id and parameter count. Returns (error byte, params)."""
        if self.wide:
            rid, n, error, params = rx[4], (rx[5] | rx[6] << 8) - 4, rx[8], rx[9:]
        else:
            rid, n, error, params = rx[2], rx[3] - 2, rx[4], rx[5:]
        if rid != servo_id:
            self._dirty = True
            raise CorruptReply(f"{what}: reply from servo {rid}")
        if n_params is not None and n != n_params:
            self._dirty = True
            raise CorruptReply(f"{what}: {n} data byte(s) in the reply, expected {n_params}")
        return error, bytes(params[:n])

    def _hardware_bits(self, error: int) -> int:
        return error & ERR_ALERT if self.wide else error & models.error_bits(self.table, set(models.HARDWARE_BITS_1))

    def _judge(self, servo_id: int, error: int, what: str, hardware_ok: bool = False) -> None:
        """Raise for an error byte: HardwareError (decoded) for a fault, CommandRejected for a refusal.
        With hardware_ok (torque off, which must work on a faulted servo) a fault is only recorded."""
        hardware = self._hardware_bits(error)
        refused = error & ~hardware
        if hardware:
            bits = self._read_hardware_error(servo_id) if self.wide else hardware
            self.hardware_errors[servo_id] = bits
            if not hardware_ok or refused:
                raise HardwareError(servo_id, bits, models.error_names(self.table, bits))
        if refused:
            raise CommandRejected(servo_id, error, f"{what}: {models.rejection_text(self.table, error)}")

    def _transact(self, servo_id: int, instruction: str, params: bytes, n_reply: int | None, what: str,
                  retries: int | None = None) -> tuple[int, bytes]:
        """One request/reply with retries; returns (error byte, params) after our checks."""
        def once() -> tuple[int, bytes]:
            if self.wide:
                length = len(params) + 3
                tx = [0, 0, 0, 0, servo_id, length & 0xFF, length >> 8, CODES[instruction], *params, 0, 0]
            else:
                tx = [0, 0, servo_id, len(params) + 2, CODES[instruction], *params, 0]
            rx, result, _ = self._sdk(lambda: self.packets.txRxPacket(self.port, tx))
            self._check(result, what)
            return self._unpack(rx, servo_id, n_reply, what)
        return self._retry(once, retries)

    def _address(self, address: int, length: int | None = None) -> bytes:
        if self.wide:
            out = address.to_bytes(2, "little")
            return out + length.to_bytes(2, "little") if length is not None else out
        return bytes([address]) + (bytes([length]) if length is not None else b"")

    def _read_block(self, servo_id: int, address: int, length: int, what: str) -> tuple[int, bytes]:
        return self._transact(servo_id, "READ", self._address(address, length), length, what)

    def _read(self, servo_id: int, name: str) -> int:
        reg = self.table[name]
        what = f"read servo {servo_id} {name}"
        error, data = self._read_block(servo_id, reg.address, reg.size, what)
        self._judge(servo_id, error, what)
        return self.table.decode(reg, data)

    def _read_hardware_error(self, servo_id: int) -> int:
        """Hardware Error Status (70); its own reply carries the alert bit, which is the point."""
        reg = self.table["Hardware_Error_Status"]
        error, data = self._read_block(servo_id, reg.address, reg.size, f"servo {servo_id} hardware error")
        if error & ~ERR_ALERT:
            raise CommandRejected(servo_id, error, models.rejection_text(self.table, error))
        return data[0]

    def _encode(self, name: str, value: int) -> bytes:
        reg = self.table[name]
        data = self.table.encode(reg, int(value))
        if self.table.decode(reg, data) != int(value):
            raise ValueError(f"{value} does not fit {name} ({reg.size} byte(s), {reg.encoding})")
        return data

    def _write(self, servo_id: int, name: str, value: int, hardware_ok: bool = False) -> None:
        reg = self.table[name]
        if not reg.writable:
            raise ValueError(f"{name} is read-only")
        what = f"write servo {servo_id} {name}={value}"
        error, _ = self._transact(servo_id, "WRITE", self._address(reg.address) + self._encode(name, value), 0, what)
        self._judge(servo_id, error, what, hardware_ok)

    def _ping(self, servo_id: int, retries: int | None = None) -> ServoInfo:
        what = f"ping servo {servo_id}"
        error, params = self._transact(servo_id, "PING", b"", 3 if self.wide else 0, what, retries)
        if self._hardware_bits(error):
            self.hardware_errors[servo_id] = self._read_hardware_error(servo_id) if self.wide else error
        if self.wide:
            number, firmware = params[0] | params[1] << 8, params[2]
        else:
            start, length = self.table.span("Model_Number", "Firmware_Version")
            _, block = self._transact(servo_id, "READ", self._address(start, length), length, what, retries)
            values = self.table.decode_block(start, block)
            number, firmware = values["Model_Number"], values["Firmware_Version"]
        return ServoInfo(servo_id, number, models.model_name(self.protocol, number), firmware)

    def _scan(self, ids: list[int]) -> list[ServoInfo]:
        """Unicast pings with a short timeout (a broadcast ping would collide on 1.0 and wait ~0.8 s)."""
        self.port.timeout_ms = self.scan_timeout_ms
        try:
            found = []
            for servo_id in ids:
                try:
                    found.append(self._ping(servo_id, retries=0))
                except BusTimeout:
                    continue
            return found
        finally:
            self.port.timeout_ms = self.timeout_ms

    def _clamp(self, servo_id: int, value: int) -> int:
        low, high = self.limits.get(servo_id, (value, value))
        clamped = min(max(int(value), low), high)
        self.clamped += clamped != int(value)
        return clamped

    def _sync_write(self, name: str, values: Mapping[int, int]) -> None:
        if not values:
            return
        reg = self.table[name]
        group = dxl.GroupSyncWrite(self.port, self.packets, reg.address, reg.size)
        for servo_id, value in values.items():
            group.addParam(int(servo_id), list(self._encode(name, value)))
        self._check(self._sdk(group.txPacket), f"sync write {name}")

    def _exchange_sync_read(self, ids: list[int]) -> dict[int, tuple[int, bytes]]:
        """SYNC_READ of the state block; every reply checked whole (the SDK would drop its error byte)."""
        group = dxl.GroupSyncRead(self.port, self.packets, self._state_start, self._state_len)
        for servo_id in ids:
            group.addParam(servo_id)
        what = f"sync read of servos {ids}"

        def exchange() -> dict[int, tuple[int, bytes]]:
            self._check(group.txPacket(), what)
            replies: dict[int, tuple[int, bytes]] = {}
            pending = list(ids)
            while pending:
                rx, result = self.packets.rxPacket(self.port, False)
                if result == dxl.COMM_RX_TIMEOUT:
                    break
                self._check(result, what)
                if rx[4] not in pending:
                    self._dirty = True
                    raise CorruptReply(f"{what}: unexpected reply from servo {rx[4]}")
                servo_id = rx[4]
                del pending[: pending.index(servo_id) + 1]   # servos skipped before it stayed silent
                replies[servo_id] = self._unpack(rx, servo_id, self._state_len, f"servo {servo_id} state")
            return replies

        replies = self._sdk(exchange)
        missing = [i for i in ids if i not in replies]
        if missing:
            self._dirty = True
            raise BusTimeout(f"{what}: servo(s) {missing} did not answer within {self.port.timeout_ms:g} ms")
        return replies

    def _read_state(self, ids: list[int]) -> dict[int, ServoState]:
        if not ids:
            return {}
        if self.wide:
            replies = self._retry(lambda: self._exchange_sync_read(ids))
        else:   # Protocol 1.0 has no sync read
            replies = {i: self._read_block(i, self._state_start, self._state_len, f"servo {i} state") for i in ids}
        now = time.monotonic()
        polled = ids[self._poll % len(ids)]
        self._poll += 1
        for servo_id, (error, _) in replies.items():
            hardware = self._hardware_bits(error)
            if self.wide and (hardware or servo_id == polled):
                self.hardware_errors[servo_id] = self._retry(lambda i=servo_id: self._read_hardware_error(i))
            elif not self.wide:
                self.hardware_errors[servo_id] = hardware
            if error & ~(ERR_ALERT if self.wide else hardware):
                raise CommandRejected(servo_id, error, models.rejection_text(self.table, error))
        return {i: self._state(i, replies[i][1], now) for i in ids}

    def _state(self, servo_id: int, block: bytes, now: float) -> ServoState:
        values = self.table.decode_block(self._state_start, block)
        bits = self.hardware_errors.get(servo_id, 0)
        load = values["Present_Current" if self.wide else "Present_Load"] * self._model(servo_id).load_per_unit
        voltage = values["Present_Input_Voltage" if self.wide else "Present_Voltage"]
        return ServoState(id=servo_id, position=values["Present_Position"],
                          temperature=float(values["Present_Temperature"]), load=load,
                          voltage=voltage * float(self.table.extra["voltage_unit"]), hardware_error=bits,
                          hardware_error_names=tuple(models.error_names(self.table, bits)), time=now)

    def _reboot(self, servo_id: int) -> None:
        what = f"reboot servo {servo_id}"
        error, _ = self._transact(servo_id, "REBOOT", b"", 0, what)
        if error & ~ERR_ALERT:
            raise CommandRejected(servo_id, error, f"{what}: {models.rejection_text(self.table, error)}")
        deadline = time.monotonic() + 2.0
        while True:
            try:
                self._ping(servo_id, retries=0)
                break
            except BusTimeout:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.05)
        self.hardware_errors[servo_id] = self._read_hardware_error(servo_id)

    def _set_if(self, servo_id: int, name: str, value: int, changes: list[str]) -> None:
        """Write a register only when it differs; EEPROM writes switch the torque off first."""
        current = self._read(servo_id, name)
        if current == value:
            return
        if self.table[name].address < self.table.eeprom_end and self._read(servo_id, "Torque_Enable"):
            self._write(servo_id, "Torque_Enable", 0)
            changes.append(f"servo {servo_id}: torque off for EEPROM writes")
        self._write(servo_id, name, value)
        changes.append(f"servo {servo_id}: {name} {current} -> {value}")

    def _configure(self, ids: list[int], limits: dict[int, tuple[int, int]],
                   profile: tuple[int, int] | None) -> list[str]:
        changes: list[str] = []
        shutdown = models.error_bits(self.table, set(SHUTDOWN_DEFAULT[self.protocol]))
        low_name, high_name = (("Min_Position_Limit", "Max_Position_Limit") if self.wide
                               else ("CW_Angle_Limit", "CCW_Angle_Limit"))
        for servo_id in ids:
            self._ensure_status_return(servo_id, changes)
            self._set_if(servo_id, "Return_Delay_Time", 0, changes)
            self._set_if(servo_id, "Shutdown", self._read(servo_id, "Shutdown") | shutdown, changes)
            if self.wide:
                self._set_if(servo_id, "Operating_Mode", 3, changes)
            if servo_id in limits:
                low, high = sorted(int(v) for v in limits[servo_id])
                self._set_if(servo_id, low_name, low, changes)
                self._set_if(servo_id, high_name, high, changes)
            self.limits[servo_id] = (self._read(servo_id, low_name), self._read(servo_id, high_name))
            if profile is not None:
                velocity, acceleration = profile
                if self.wide:
                    self._set_if(servo_id, "Profile_Velocity", velocity, changes)
                    self._set_if(servo_id, "Profile_Acceleration", acceleration, changes)
                else:
                    self._set_if(servo_id, "Moving_Speed", velocity, changes)
        return changes

    def _ensure_status_return(self, servo_id: int, changes: list[str]) -> None:
        """Status Return Level 2 (replies to writes): written without waiting for a reply, then read back."""
        level = self._read(servo_id, "Status_Return_Level")
        if level == 2:
            return
        reg = self.table["Status_Return_Level"]
        self._check(self._sdk(lambda: self.packets.writeTxOnly(self.port, servo_id, reg.address, 1, [2])),
                    f"servo {servo_id} Status_Return_Level")
        if self._read(servo_id, "Status_Return_Level") != 2:
            raise CommandRejected(servo_id, 0, "Status_Return_Level stays below 2")
        changes.append(f"servo {servo_id}: Status_Return_Level {level} -> 2")
