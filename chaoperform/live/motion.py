"""The runtime's own motion: minimum-jerk ramps (soft start, safe pose) and the brake of a stop."""

from __future__ import annotations

import numpy as np

from chaoperform.figure.planner import Planner

MIN_RAMP_S = 0.3
PEAK_RATIO = 1.875          # a minimum-jerk move peaks at 1.875 x its mean speed


def ramp_beats(start: np.ndarray, end: np.ndarray, max_speed: np.ndarray, fraction: float) -> float:
    """Seconds (= beats at 60/min) for a minimum-jerk move whose peak stays under fraction x max speed."""
    return max(MIN_RAMP_S, float(np.max(PEAK_RATIO * np.abs(end - start) / (fraction * max_speed))))


def ramp(figure, rate_hz: float, start: np.ndarray, target: np.ndarray, fraction: float, t: float) -> Planner:
    """A planner moving from `start` at time t to `target` (rad, one per servo), peaking at fraction x max speed."""
    planner = Planner(figure, rate_hz, 60.0)
    planner.reset(start, t)
    planner.push(target, ramp_beats(start, target, np.asarray(figure.max_speed, dtype=float), fraction))
    return planner


class Brake:
    """Decelerate every joint from (q0, v0) at its max acceleration, evaluated at the actual time."""

    def __init__(self, q0: np.ndarray, v0: np.ndarray, accel: np.ndarray, t0: float) -> None:
        self.q0, self.v0, self.t0 = q0.copy(), v0.copy(), t0
        self.a = -np.sign(v0) * accel
        self.stop_after = np.abs(v0) / accel

    def sample(self, t: float) -> np.ndarray:
        tau = np.minimum(max(t - self.t0, 0.0), self.stop_after)
        return self.q0 + self.v0 * tau + 0.5 * self.a * tau * tau

    def done(self, t: float) -> bool:
        return t - self.t0 >= float(self.stop_after.max(initial=0.0))
