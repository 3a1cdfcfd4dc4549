"""The check before any torque is on: a servo far outside the figure's limits refuses the start.

A servo found outside its limits by at most START_OUTSIDE_MAX is torqued on where it is and brought inside
by the soft-start ramp (the gate lets it move only towards its limits); one further outside refuses.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from chaoperform.buses.base import ServoState

START_OUTSIDE_MAX = 1.5708  # rad (90 deg): a servo further outside its limits at start refuses the start


class StartRefused(Exception):
    """The show cannot start safely (raised before any torque is on); the message is one line for the operator."""


def check_start(figure, lower: np.ndarray, upper: np.ndarray, present: np.ndarray,
                states: Mapping[int, ServoState]) -> None:
    """StartRefused naming the first servo more than START_OUTSIDE_MAX outside [lower, upper] (rad, servo order)."""
    outside = np.maximum(lower - present, present - upper)
    for i in np.flatnonzero(outside > START_OUTSIDE_MAX):
        servo = figure.servos[i]
        ticks = states[int(servo.id)].position
        raise StartRefused(
            f"servo {servo.id} ({servo.name}) is at {present[i]:.3f} rad ({ticks} ticks), {outside[i]:.3f} rad "
            f"outside its limits [{lower[i]:.3f}, {upper[i]:.3f}] (more than {START_OUTSIDE_MAX:.2f} rad): "
            f"check its calibration, or move it back by hand with torque off")
