"""Record / replay: JSON lines flushed per line, dry runs, and replay into the Feetech emulator."""

from __future__ import annotations

import json
import time

import pytest

from chaoperform.buses.base import BusTimeout
from chaoperform.buses.emulators.feetech import feetech_bus
from chaoperform.buses.feetech import FeetechBus
from chaoperform.buses.record import RecordBus, read_records, replay
from chaoperform.errors import InputError

GOALS = [{1: 2048 + 40 * k, 2: 2048 - 25 * k} for k in range(12)]
STEP_S = 0.02


def goal_writes(emu, expected: int = len(GOALS)) -> list[dict[int, int]]:
    """Goal_Position writes the emulated servos received, one dict per SYNC_WRITE (waits for bytes in flight)."""
    deadline = time.monotonic() + 1.0
    while len(sync_write_times(emu)) < expected and time.monotonic() < deadline:
        time.sleep(0.01)
    out = []
    for event in list(emu.events):
        if event.get("instruction") == "SYNC_WRITE":
            out.append({w["id"]: w["value"] for w in event["writes"] if w["register"] == "Goal_Position"})
    return out


def sync_write_times(emu) -> list[float]:
    return [e["t"] for e in list(emu.events) if e.get("instruction") == "SYNC_WRITE"]


def record_show(path, port) -> None:
    with RecordBus(FeetechBus(port, timeout_ms=20), path) as bus:
        bus.set_torque([1, 2], True)
        for goals in GOALS:
            bus.write_goals(goals)
            bus.read_state([1, 2])
            time.sleep(STEP_S)


def test_every_call_is_logged_and_flushed_per_line(tmp_path):
    path = tmp_path / "show.jsonl"
    with feetech_bus([(1, "STS3215"), (2, "STS3215")]) as emu, \
            RecordBus(FeetechBus(emu.port, timeout_ms=20), path) as bus:
        bus.set_torque([1, 2], True)
        bus.write_goals({1: 1000, 2: 3000})
        state = bus.read_state([1, 2])
        lines = path.read_text().splitlines()                       # read while still open: nothing buffered
        with pytest.raises(BusTimeout):
            bus.read_state([1, 9])
    records = list(read_records(path))
    assert [r["op"] for r in records] == ["open", "set_torque", "write_goals", "read_state", "read_state", "close"]
    assert len(lines) == 4 and json.loads(lines[2])["goals"] == {"1": 1000, "2": 3000}
    assert records[3]["result"]["1"]["position"] == state[1].position
    assert records[4]["error"]["type"] == "BusTimeout"
    times = [r["t"] for r in records]
    assert times == sorted(times)


def test_dry_run_answers_from_the_commanded_goals(tmp_path):
    path = tmp_path / "dry.jsonl"
    with RecordBus(None, path, initial={1: 2048, 2: 2048}) as bus:
        assert bus.read_state([1, 2])[2].position == 2048
        bus.write_goals({2: 1500})
        assert bus.read_state([1, 2])[2].position == 1500
        assert [s.id for s in bus.scan(range(5))] == [1, 2]
        with pytest.raises(BusTimeout):
            bus.read_state([3])
    assert [r["op"] for r in read_records(path)][-2:] == ["read_state", "close"]


def test_replay_into_the_emulator_reproduces_the_goal_sequence_and_timing(tmp_path):
    path = tmp_path / "show.jsonl"
    with feetech_bus([(1, "STS3215"), (2, "STS3215")]) as emu:
        record_show(path, emu.port)
        recorded = goal_writes(emu)
        recorded_times = sync_write_times(emu)
    assert recorded == GOALS

    for speed in (1.0, 2.0):
        with feetech_bus([(1, "STS3215"), (2, "STS3215")]) as emu:
            with FeetechBus(emu.port, timeout_ms=20) as target:
                assert replay(path, target, speed=speed) == 1 + len(GOALS)
            assert goal_writes(emu) == GOALS
            assert emu.servos[1].get("Torque_Enable") == 1
            span = sync_write_times(emu)[-1] - sync_write_times(emu)[0]
            original = recorded_times[-1] - recorded_times[0]
            assert span == pytest.approx(original / speed, rel=0.25)


def test_a_log_cut_short_by_a_crash_still_replays(tmp_path):
    path = tmp_path / "crash.jsonl"
    with RecordBus(None, path, initial={1: 2048}) as bus:
        bus.write_goals({1: 2100})
        bus.write_goals({1: 2200})
    text = path.read_text().splitlines()
    path.write_text("\n".join(text[:3]) + "\n" + text[3][:9])     # the close line half written
    assert [r["op"] for r in read_records(path)] == ["open", "write_goals", "write_goals"]


def test_bad_logs_are_input_errors(tmp_path):
    path = tmp_path / "bad.jsonl"
    path.write_text('{"t": 1, "op": "write_goals"}\n')
    with pytest.raises(InputError, match="line 1"):
        list(read_records(path))
    path.write_text('{"format": "chaoperform.buslog/1", "t": 1, "op": "open"}\nnot json\n{"t": 2, "op": "close"}\n')
    with pytest.raises(InputError, match="line 2"):
        list(read_records(path))
    with pytest.raises(InputError, match="speed"):
        replay(path, None, speed=0)
