"""Servo-side protections derived from a figure, in raw ticks: the second layer, which holds even if the host
dies. Each back end writes them in its own registers and units (`Bus.protect`) and reads them back.

Per servo: position limits (the figure's joint limits in ticks, rounded outward; widened to take in a servo
found outside them at start, so the gated ramp back inside is not refused), speed (its max speed) and
acceleration (its max acceleration), both in ticks per second (squared).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Protection:
    low: int          # position limits, ticks
    high: int
    speed: float      # ticks/s
    accel: float      # ticks/s^2

    def taking_in(self, position: int) -> "Protection":
        """These limits widened to include `position` (a servo that starts outside them)."""
        return Protection(min(self.low, position), max(self.high, position), self.speed, self.accel)


def tick_limits(figure) -> dict[int, tuple[int, int]]:
    """servo id -> (low, high) goal ticks of the figure's joint limits, rounded outward."""
    scale = np.array([s.sign * s.ticks_per_rev / (2 * math.pi) for s in figure.servos])
    zero = np.array([s.zero_offset for s in figure.servos], dtype=float)
    low, high = np.sort(np.stack([zero + scale * figure.lower, zero + scale * figure.upper]), axis=0)
    return {int(i): (math.floor(lo), math.ceil(hi)) for i, lo, hi in zip(figure.ids, low, high)}


def per_second(figure, attribute: str) -> dict[int, float]:
    """servo id -> a rad/s (or rad/s^2) servo field in ticks/s (or ticks/s^2), e.g. "max_speed"."""
    return {int(s.id): getattr(s, attribute) * s.ticks_per_rev / (2 * math.pi) for s in figure.servos}


def protections(figure) -> dict[int, Protection]:
    """servo id -> what the figure asks the servo itself to enforce."""
    limits, speed, accel = tick_limits(figure), per_second(figure, "max_speed"), per_second(figure, "max_accel")
    return {i: Protection(*limits[i], speed[i], accel[i]) for i in limits}
