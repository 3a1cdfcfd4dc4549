"""Servo health as the console shows it: per servo temperature, load, position and faults, with a monitor level.

`servo_rows` only reads what a runtime already keeps (the bus worker's last servo states, the monitor's
smoothed loads and limits); a single show's panel and an ensemble node's status both use it.
"""

from __future__ import annotations

import math

import numpy as np

from chaoperform.live.monitor import LEVELS, STAGES


def number(value: object, digits: int = 3) -> float | None:
    """A finite float rounded for the page, or None (JSON has no NaN)."""
    if value is None or isinstance(value, bool):
        return None
    value = float(value)
    return round(value, digits) if math.isfinite(value) else None


def stage(limits: dict[str, float], quantity: str, value: float | None) -> str:
    """The monitor level a single reading of one servo reaches ("ok", "warn", "slow" or "stop")."""
    if value is None:
        return "ok"
    reached = [s for s in STAGES if value >= limits[f"{quantity}_{s}"]]
    return reached[-1] if reached else "ok"


def servo_rows(runtime, ids: list[int]) -> list[dict]:
    """Per servo of `ids`: temperature (°C), smoothed |load| (fraction), position (rad), faults, monitor level."""
    limits, states = runtime.monitor.limits, dict(runtime.worker.states)
    if not all(i in states for i in ids):
        return [{"id": i, "level": "ok"} for i in ids]
    positions = runtime.figure.from_ticks(np.array([states[i].position for i in ids]))
    out = []
    for sid, position in zip(ids, positions):
        state = states[sid]
        load = runtime.monitor.load.get(sid, None if state.load is None else abs(float(state.load)))
        level = max(stage(limits, "temperature", state.temperature), stage(limits, "load", load),
                    "stop" if state.hardware_error else "ok", key=LEVELS.index)
        out.append({"id": sid, "temperature": number(state.temperature, 1), "load": number(load),
                    "position": number(position), "faults": list(state.hardware_error_names), "level": level})
    return out
