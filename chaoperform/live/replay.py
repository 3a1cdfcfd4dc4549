"""Replaying a show log: the performed setpoints again, on any back end, through the gate again.

Only the `run` phase is replayed (soft start and the stop sequence are the runtime's own, made afresh for
the figure's present position). Setpoints are interpolated at the actual tick time, so a replay at another
control rate stays smooth. hold/freeze pause the replay clock, resume continues; tempo scales its speed.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from chaoperform.errors import InputError
from chaoperform.live.cues.base import Cue


class ReplayDriver:
    def __init__(self, records: Iterable[dict], source: str) -> None:
        times, angles = [], []
        for item in records:
            if item["type"] == "setpoint" and item.get("phase") == "run":
                times.append(float(item["t"]))
                angles.append(item["angles"])
        if len(times) < 2:
            raise InputError(source, None, "the log holds no performed (run-phase) setpoints to replay")
        self.times = np.asarray(times) - times[0]
        self.angles = np.asarray(angles, dtype=float)
        self.clock = 0.0          # position in the recording (s)
        self.speed = 1.0
        self.paused = False
        self._t_last: float | None = None
        self.inserted = False

    @property
    def duration(self) -> float:
        return float(self.times[-1])

    def first_pose(self) -> np.ndarray:
        return self.angles[0]

    def begin(self, position: np.ndarray, t: float) -> None:
        self._t_last = t

    def sample(self, t: float) -> np.ndarray:
        if self._t_last is not None and not self.paused:
            self.clock = min(self.clock + (t - self._t_last) * self.speed, self.duration)
        self._t_last = t
        k = int(np.clip(np.searchsorted(self.times, self.clock, side="right") - 1, 0, len(self.times) - 2))
        span = self.times[k + 1] - self.times[k]
        u = 0.0 if span <= 0 else min(max((self.clock - self.times[k]) / span, 0.0), 1.0)
        return (1.0 - u) * self.angles[k] + u * self.angles[k + 1]

    def replan(self, position: np.ndarray, t: float, is_safe) -> None:
        """The gate holds; the replay clock runs on and the gate lets motion resume once it is safe."""

    def cue(self, cue: Cue, t: float) -> str | None:
        if cue.name in ("hold", "freeze"):
            self.paused = True
        elif cue.name == "resume":
            self.paused = False
        elif cue.name == "tempo":
            self.speed = min(max(float(cue.value) / 60.0, 0.1), 4.0)
        else:
            return f"{cue.name} is not available in a replay"
        return None

    def derate(self, factor: float, t: float) -> None:
        self.speed = min(self.speed, factor) if factor < 1.0 else 1.0

    def finished(self) -> bool:
        return self.clock >= self.duration

    def status(self) -> dict:
        return {"piece": "replay", "heading_for": f"{self.clock:.1f} / {self.duration:.1f} s",
                "tempo": self.speed * 60.0, "tempo_unit": "(60 = recorded speed)",
                "mode": "paused" if self.paused else "playing", "inserted": False}
