"""The servo monitor: temperature, load and hardware errors -> ok, warn, slow (derate) or stop.

Thresholds come from the figure's safety table (temperature_warn/slow/stop in °C, load_warn/slow/stop as a
fraction of max torque); a show may make them stricter, never looser. The level rises at once; it falls back
from slow only when every servo is below its warn threshold again (hysteresis), and stop latches. A hardware
error bit on any servo is a stop: latched servo errors need the operator to look at the figure.
Load is judged as a moving average over LOAD_TAU_S: a servo accelerating an arm peaks briefly, a stall or an
overload lasts.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from chaoperform.buses.base import ServoState

LEVELS = ("ok", "warn", "slow", "stop")
STAGES = ("warn", "slow", "stop")
LOAD_TAU_S = 0.5


@dataclass(frozen=True)
class Assessment:
    level: str
    reasons: tuple[str, ...] = ()


class Monitor:
    def __init__(self, figure, stricter: Mapping[str, float] | None = None) -> None:
        self.names = {int(s.id): s.name for s in figure.servos}
        limits = {}
        for quantity in ("temperature", "load"):
            for stage in STAGES:
                key = f"{quantity}_{stage}"
                value = float(getattr(figure.safety, key))
                if stricter and key in stricter:
                    value = min(value, float(stricter[key]))
                limits[key] = value
        self.limits = limits
        self.level = "ok"
        self.reasons: tuple[str, ...] = ()
        self.load: dict[int, float] = {}          # smoothed |load| per servo
        self._last_time: dict[int, float] = {}

    def _stage(self, quantity: str, value: float | None) -> int:
        if value is None:
            return 0
        for rank, stage in reversed(list(enumerate(STAGES, 1))):
            if value >= self.limits[f"{quantity}_{stage}"]:
                return rank
        return 0

    def assess(self, states: Mapping[int, ServoState]) -> Assessment:
        """Update the level from one reading of every servo."""
        worst, reasons = 0, []
        for sid, state in states.items():
            name = self.names.get(sid, str(sid))
            if state.hardware_error:
                worst = 3
                reasons.append(f"{name}: hardware error {', '.join(state.hardware_error_names) or hex(state.hardware_error)}")
            t = self._stage("temperature", state.temperature)
            load = self._smoothed(sid, state)
            ld = self._stage("load", load)
            if t:
                reasons.append(f"{name}: {state.temperature:.0f} °C ({STAGES[t - 1]})")
            if ld:
                reasons.append(f"{name}: load {load:.0%} ({STAGES[ld - 1]})")
            worst = max(worst, t, ld)
        current = LEVELS.index(self.level)
        if current == 3:
            level = 3                                   # stop latches
        elif current == 2 and worst == 1:
            level = 2                                   # hysteresis: slow until every servo is below warn
        else:
            level = worst
        self.level = LEVELS[level]
        self.reasons = tuple(reasons)
        return Assessment(self.level, self.reasons)

    def _smoothed(self, sid: int, state: ServoState) -> float | None:
        if state.load is None:
            return None
        value = abs(float(state.load))
        previous, last = self.load.get(sid), self._last_time.get(sid)
        if previous is not None and last is not None and state.time > last:
            value = previous + (1.0 - math.exp(-(state.time - last) / LOAD_TAU_S)) * (value - previous)
        self.load[sid], self._last_time[sid] = value, state.time
        return value
