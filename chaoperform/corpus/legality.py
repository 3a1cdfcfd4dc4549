"""Legality of a transition beyond the corpus: can the figure move that fast at the current tempo?

A speed check is any callable ``check(rot_a, rot_b, period_s) -> reason | None`` over two postures'
local rotations (J, 4); the live runtime plugs in one built from its Figure (servo max speeds mapped
onto skeleton joints). ``joint_speed_check`` builds one from per-joint limits in rad/s.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np

from chaoperform.errors import InputError
from chaoperform.motion.quaternion import angle_between
from chaoperform.motion.skeleton import Skeleton

SpeedCheck = Callable[[np.ndarray, np.ndarray, float], "str | None"]


def joint_speed_check(skeleton: Skeleton, max_speed: Mapping[str, float] | float) -> SpeedCheck:
    """A check that names the fastest joint whose angular speed over the period exceeds its limit."""
    if isinstance(max_speed, Mapping):
        unknown = [n for n in max_speed if n not in skeleton.names]
        if unknown:
            raise InputError("max speeds", None, f"unknown joints {', '.join(unknown)}")
        limit = np.array([max_speed.get(n, np.inf) for n in skeleton.names], dtype=float)
    else:
        limit = np.full(len(skeleton), float(max_speed))
    if np.any(limit <= 0):
        raise InputError("max speeds", None, "limits must be positive rad/s")

    def check(rot_a: np.ndarray, rot_b: np.ndarray, period: float) -> str | None:
        ratio = angle_between(rot_a, rot_b) / period / limit
        j = int(np.argmax(ratio))
        if ratio[j] <= 1.0:
            return None
        return (f"{skeleton.names[j]} would turn at {np.degrees(ratio[j] * limit[j]):.0f} deg/s, "
                f"above its {np.degrees(limit[j]):.0f} deg/s")

    return check
