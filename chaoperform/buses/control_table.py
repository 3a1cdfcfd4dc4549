"""Servo control tables as data: registers (address, size, access, encoding) and models, loaded from TOML.

A table file (e.g. buses/dynamixel/tables/x_series.toml) looks like:

    name = "X series"            protocol = 2.0        byteorder = "little"     eeprom_end = 64
    [registers]
    Goal_Position = { address = 116, size = 4, access = "RW", encoding = "s", initial = 2048 }
    [models."XM430-W350"]
    number = 1020   resolution = 4096   max_speed_rpm = 46   load_per_unit = 0.00117
    initial = { Velocity_Limit = 200 }

Encodings: "u" unsigned (default), "s" two's complement, "sm:N" sign-magnitude with the sign in bit N
(Feetech positions use sm:15). Drivers and emulators share these files so both sides agree byte for byte.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any

from chaoperform.errors import InputError


@dataclass(frozen=True)
class Register:
    name: str
    address: int
    size: int
    access: str = "RW"
    encoding: str = "u"
    initial: int = 0

    @property
    def writable(self) -> bool:
        return "W" in self.access


@dataclass(frozen=True)
class ModelSpec:
    """One servo model: its model number and the physical numbers the emulator and driver need."""

    name: str
    number: int
    resolution: int = 4096            # ticks per revolution
    max_speed_rpm: float = 50.0       # no-load speed at nominal voltage
    load_per_unit: float = 0.001      # fraction of stall torque per unit of the load/current register
    initial: dict[str, int] = field(default_factory=dict)


@dataclass(frozen=True)
class ControlTable:
    name: str
    protocol: float
    byteorder: str
    eeprom_end: int
    registers: dict[str, Register]
    models: dict[str, ModelSpec]
    source: str = ""
    extra: dict[str, Any] = field(default_factory=dict)
    by_address: tuple[Register, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "by_address", tuple(sorted(self.registers.values(), key=lambda r: r.address)))

    @property
    def size(self) -> int:
        return max(r.address + r.size for r in self.registers.values())

    def __getitem__(self, name: str) -> Register:
        try:
            return self.registers[name]
        except KeyError:
            raise KeyError(f"{self.name} table has no register {name!r}") from None

    def __contains__(self, name: object) -> bool:
        return name in self.registers

    def covering(self, address: int, length: int) -> list[Register]:
        """Registers lying wholly inside [address, address+length), in address order."""
        end = address + length
        return [r for r in self.by_address if address <= r.address and r.address + r.size <= end]

    def span(self, *names: str) -> tuple[int, int]:
        """(address, length) of the smallest contiguous block holding all the named registers."""
        regs = [self[n] for n in names]
        start = min(r.address for r in regs)
        return start, max(r.address + r.size for r in regs) - start

    def encode(self, register: Register, value: int) -> bytes:
        bits = 8 * register.size
        if register.encoding == "s":
            raw = int(value) & ((1 << bits) - 1)
        elif register.encoding.startswith("sm:"):
            sign_bit = int(register.encoding[3:])
            raw = min(abs(int(value)), (1 << sign_bit) - 1) | ((1 << sign_bit) if value < 0 else 0)
        else:
            raw = int(value) & ((1 << bits) - 1)
        return raw.to_bytes(register.size, self.byteorder)

    def decode(self, register: Register, data: bytes | bytearray) -> int:
        raw = int.from_bytes(data[: register.size], self.byteorder)
        if register.encoding == "u":
            return raw
        if register.encoding == "s" and raw >= 1 << (8 * register.size - 1):
            return raw - (1 << (8 * register.size))
        if register.encoding.startswith("sm:"):
            sign_bit = int(register.encoding[3:])
            magnitude = raw & ((1 << sign_bit) - 1)
            return -magnitude if raw & (1 << sign_bit) else magnitude
        return raw

    def decode_block(self, address: int, data: bytes | bytearray) -> dict[str, int]:
        """Every register wholly inside a block read from `address`."""
        return {r.name: self.decode(r, data[r.address - address: r.address - address + r.size])
                for r in self.covering(address, len(data))}

    def model(self, name: str) -> ModelSpec:
        try:
            return self.models[name]
        except KeyError:
            raise InputError(self.source or self.name, "model",
                             f"unknown model {name!r}; known: {', '.join(sorted(self.models))}") from None

    def model_by_number(self, number: int) -> ModelSpec | None:
        return next((m for m in self.models.values() if m.number == number), None)

    def baud_code(self, rate: int) -> int:
        """The Baud_Rate register value of a rate in bits/s, from the table's [baud_codes]."""
        codes = {int(r): int(c) for c, r in self.extra["baud_codes"].items()}
        if rate not in codes:
            raise ValueError(f"{self.name} servos have no {rate} baud setting; choose from {sorted(codes)}")
        return codes[rate]


def _int_or(value: Any, default: int) -> int:
    return default if value is None else int(value)


@cache
def load_table(path: str | Path) -> ControlTable:
    """Parse a control-table TOML file (cached: tables are immutable)."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as err:
        raise InputError(path, None, f"cannot read control table: {err}") from err
    registers = {}
    for name, spec in data.get("registers", {}).items():
        registers[name] = Register(name=name, address=int(spec["address"]), size=int(spec["size"]),
                                   access=spec.get("access", "RW"), encoding=spec.get("encoding", "u"),
                                   initial=_int_or(spec.get("initial"), 0))
    models = {}
    for name, spec in data.get("models", {}).items():
        models[name] = ModelSpec(name=name, number=int(spec["number"]), resolution=int(spec.get("resolution", 4096)),
                                 max_speed_rpm=float(spec.get("max_speed_rpm", 50.0)),
                                 load_per_unit=float(spec.get("load_per_unit", 0.001)),
                                 initial={k: int(v) for k, v in spec.get("initial", {}).items()})
    known = {"name", "protocol", "byteorder", "eeprom_end", "registers", "models"}
    return ControlTable(name=data.get("name", path.stem), protocol=float(data.get("protocol", 0.0)),
                        byteorder=data.get("byteorder", "little"), eeprom_end=int(data.get("eeprom_end", 0)),
                        registers=registers, models=models, source=str(path),
                        extra={k: v for k, v in data.items() if k not in known})


def find_model(tables: list[ControlTable], model: str) -> tuple[ControlTable, ModelSpec]:
    """The table and spec of a model name among several tables (InputError naming the known models)."""
    for table in tables:
        if model in table.models:
            return table, table.models[model]
    known = sorted(m for t in tables for m in t.models)
    raise InputError("model", None, f"unknown servo model {model!r}; known: {', '.join(known)}")
