"""Record every bus command and reading to JSON lines; replay the commands into any back end.

A log (written anew on open) is one JSON object per line, flushed as it is written (a crash loses nothing
already sent):

    {"format": "chaoperform.buslog/1", "t": 812.03, "op": "open", "inner": "feetech", "wall": "2026-..."}
    {"t": 812.04, "op": "set_torque", "ids": [1, 2], "enabled": true}
    {"t": 812.05, "op": "write_goals", "goals": {"1": 2048, "2": 1990}}
    {"t": 812.06, "op": "read_state", "ids": [1, 2], "state": {"1": {"position": 2047, ...}, ...}}
    {"t": 812.07, "op": "read_state", "ids": [1, 2], "error": {"type": "BusTimeout", "message": "..."}}

`t` is time.monotonic() in seconds. Commands (set_torque, write_goals, set_profile, reboot) are logged when
issued, readings (ping, scan, read_state) when they return. With no inner bus, RecordBus is a dry run: it
records, and answers reads from the last commanded goals (or the `initial` positions).
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from datetime import datetime, timezone
from pathlib import Path
from typing import IO, Any, TypeVar

from chaoperform.buses.base import Bus, BusError, BusTimeout, ServoInfo, ServoState
from chaoperform.buses.protection import Protection
from chaoperform.errors import InputError
from chaoperform.jsonlines import read_objects

FORMAT = "chaoperform.buslog/1"
COMMANDS = ("set_torque", "write_goals", "set_profile", "reboot")
T = TypeVar("T")


class RecordBus(Bus):
    """Wraps `inner` (or nothing: a dry run) and logs every call to `path`."""

    kind = "record"

    def __init__(self, inner: Bus | None, path: str | Path, *, initial: Mapping[int, int] | None = None) -> None:
        self.inner = inner
        self.path = Path(path)
        self._positions: dict[int, int] = {int(k): int(v) for k, v in (initial or {}).items()}
        self._torque: dict[int, bool] = {}      # as commanded (what a dry run reads back)
        self._file: IO[str] | None = None

    # -- logging ----------------------------------------------------------------------------------------

    def _log(self, op: str, **fields: Any) -> None:
        if self._file is None:
            raise BusError(f"{self.path}: record bus is not open")
        self._file.write(json.dumps({"t": round(time.monotonic(), 6), "op": op, **fields}) + "\n")
        self._file.flush()

    def _read(self, op: str, call: Callable[[], T], encode: Callable[[T], Any], **fields: Any) -> T:
        try:
            result = call()
        except BusError as err:
            self._log(op, **fields, error={"type": type(err).__name__, "message": str(err)})
            raise
        self._log(op, **fields, result=encode(result))
        return result

    def _command(self, op: str, forward: Callable[[Bus], None], **fields: Any) -> None:
        self._log(op, **fields)
        if self.inner is not None:
            try:
                forward(self.inner)
            except BusError as err:
                self._log("error", command=op, type=type(err).__name__, message=str(err))
                raise

    # -- Bus interface ----------------------------------------------------------------------------------

    def open(self) -> None:
        if self._file is not None:
            return
        if self.inner is not None:
            self.inner.open()
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "w", encoding="utf-8")
        self._file.write(json.dumps({"format": FORMAT, "t": round(time.monotonic(), 6), "op": "open",
                                     "inner": self.inner.kind if self.inner else None,
                                     "wall": datetime.now(timezone.utc).isoformat()}) + "\n")
        self._file.flush()

    def close(self) -> None:
        if self._file is None:
            return
        try:
            if self.inner is not None:
                self.inner.close()
        finally:
            self._log("close")
            self._file.close()
            self._file = None

    def ping(self, servo_id: int) -> ServoInfo:
        return self._read("ping", lambda: self._inner_or_dry().ping(servo_id), dataclasses.asdict, id=servo_id)

    def scan(self, ids: Iterable[int]) -> list[ServoInfo]:
        ids = list(ids)
        return self._read("scan", lambda: self._inner_or_dry().scan(ids),
                          lambda found: [dataclasses.asdict(s) for s in found], ids=ids)

    def set_torque(self, ids: Iterable[int], enabled: bool) -> None:
        ids = [int(i) for i in ids]
        self._command("set_torque", lambda bus: bus.set_torque(ids, enabled), ids=ids, enabled=bool(enabled))
        self._torque.update(dict.fromkeys(ids, bool(enabled)))

    def read_torque(self, ids: Iterable[int]) -> dict[int, bool]:
        ids = [int(i) for i in ids]
        return self._read("read_torque", lambda: self._inner_or_dry().read_torque(ids),
                          lambda torque: {str(i): v for i, v in torque.items()}, ids=ids)

    def write_goals(self, goals: Mapping[int, int]) -> None:
        goals = {int(k): int(v) for k, v in goals.items()}
        self._command("write_goals", lambda bus: bus.write_goals(goals), goals=goals)
        self._positions.update(goals)

    def read_state(self, ids: Sequence[int], *, timeout_ms: float | None = None) -> dict[int, ServoState]:
        ids = [int(i) for i in ids]
        return self._read("read_state", lambda: self._inner_or_dry().read_state(ids, timeout_ms=timeout_ms),
                          lambda state: {i: _state_fields(s) for i, s in state.items()}, ids=ids)

    def set_profile(self, ids: Iterable[int], velocity: int, acceleration: int) -> None:
        ids = [int(i) for i in ids]
        self._command("set_profile", lambda bus: bus.set_profile(ids, velocity, acceleration), ids=ids,
                      velocity=int(velocity), acceleration=int(acceleration))

    def reboot(self, servo_id: int) -> None:
        self._command("reboot", lambda bus: bus.reboot(servo_id), id=int(servo_id))

    def protect(self, limits: Mapping[int, Protection]) -> list[str]:
        self._log("protect", servos={str(i): dataclasses.asdict(p) for i, p in limits.items()})
        return self.inner.protect(limits) if self.inner is not None else []

    def _inner_or_dry(self) -> Bus:
        return self.inner if self.inner is not None else _DryRun(self._positions, self._torque)


class _DryRun(Bus):
    """Answers reads from commanded goals; a servo never commanded (nor given initially) does not answer."""

    kind = "dry-run"

    def __init__(self, positions: Mapping[int, int], torque: Mapping[int, bool]) -> None:
        self.positions = positions
        self.torque = torque

    def _known(self, servo_id: int) -> int:
        if servo_id not in self.positions:
            raise BusTimeout(f"dry run: servo {servo_id} has no commanded or initial position")
        return self.positions[servo_id]

    def open(self) -> None: ...

    def close(self) -> None: ...

    def ping(self, servo_id: int) -> ServoInfo:
        self._known(servo_id)
        return ServoInfo(servo_id, 0, "dry run")

    def scan(self, ids: Iterable[int]) -> list[ServoInfo]:
        return [ServoInfo(i, 0, "dry run") for i in sorted(set(ids)) if i in self.positions]

    def set_torque(self, ids: Iterable[int], enabled: bool) -> None: ...

    def write_goals(self, goals: Mapping[int, int]) -> None: ...

    def read_torque(self, ids: Iterable[int]) -> dict[int, bool]:
        return {i: self.torque[i] for i in ids if i in self.torque}

    def read_state(self, ids: Sequence[int], *, timeout_ms: float | None = None) -> dict[int, ServoState]:
        now = time.monotonic()
        return {i: ServoState(i, self._known(i), time=now) for i in ids}

    def set_profile(self, ids: Iterable[int], velocity: int, acceleration: int) -> None: ...


def _state_fields(state: ServoState) -> dict[str, Any]:
    fields = dataclasses.asdict(state)
    del fields["id"]
    fields["hardware_error_names"] = list(fields["hardware_error_names"])
    return fields


def read_records(path: str | Path) -> Iterator[dict[str, Any]]:
    """The records of a bus log, checked: InputError naming the line for anything malformed."""
    for number, record in read_objects(path, "no such bus log"):
        if number == 1 and record.get("format") != FORMAT:
            raise InputError(path, "line 1", f"not a chaoperform bus log (expected format {FORMAT!r})")
        if not isinstance(record.get("t"), (int, float)) or not isinstance(record.get("op"), str):
            raise InputError(path, f"line {number}", "each record needs a number 't' and a string 'op'")
        yield record


def replay(records_path: str | Path, bus: Bus, speed: float = 1.0) -> int:
    """Send the logged commands into an open `bus` with their original timing (`speed` 2 = twice as fast).

    Readings in the log are not replayed. Returns the number of commands sent.
    """
    if speed <= 0:
        raise InputError(records_path, "speed", "must be > 0")
    commands = [r for r in read_records(records_path) if r["op"] in COMMANDS]
    if not commands:
        return 0
    first, start = commands[0]["t"], time.monotonic()
    for record in commands:
        wait = start + (record["t"] - first) / speed - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        _send(bus, record, records_path)
    return len(commands)


def _send(bus: Bus, record: dict[str, Any], path: str | Path) -> None:
    op = record["op"]
    try:
        if op == "set_torque":
            bus.set_torque(record["ids"], record["enabled"])
        elif op == "write_goals":
            bus.write_goals({int(k): int(v) for k, v in record["goals"].items()})
        elif op == "set_profile":
            bus.set_profile(record["ids"], record["velocity"], record["acceleration"])
        else:
            bus.reboot(record["id"])
    except (KeyError, TypeError, ValueError) as err:
        raise InputError(path, op, f"malformed {op} record at t={record['t']}: {err}") from None
