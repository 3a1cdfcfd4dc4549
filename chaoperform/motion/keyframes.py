"""Key postures, the method's symbols: every frame, a fixed rate, or automatic pauses of angular speed."""

from __future__ import annotations

import numpy as np
from scipy.ndimage import uniform_filter1d
from scipy.signal import argrelmin

from chaoperform.errors import InputError
from chaoperform.motion.motion import Motion
from chaoperform.motion.quaternion import angle_between

AUTO_MIN_GAP_S = 0.25
AUTO_SMOOTH_S = 0.1


def angular_speed(motion: Motion) -> np.ndarray:
    """Whole-body angular speed per frame (rad/s, summed over joints); length F, last value repeated."""
    if len(motion) < 2:
        return np.zeros(len(motion))
    step = angle_between(motion.rotations[1:], motion.rotations[:-1]).sum(axis=1) / motion.frame_time
    return np.append(step, step[-1])


def pauses(motion: Motion, min_gap_s: float = AUTO_MIN_GAP_S) -> np.ndarray:
    """Frames where the body pauses: local minima of smoothed angular speed, at least min_gap_s apart."""
    speed = uniform_filter1d(angular_speed(motion), max(1, round(AUTO_SMOOTH_S / motion.frame_time)))
    gap = max(1, round(min_gap_s / motion.frame_time))
    chosen: list[int] = [0]
    for f in sorted(argrelmin(speed, order=max(1, gap // 2))[0], key=lambda i: speed[i]):
        if all(abs(f - c) >= gap for c in chosen):
            chosen.append(int(f))
    last = len(motion) - 1
    if all(abs(last - c) >= gap for c in chosen):
        chosen.append(last)
    return np.array(sorted(chosen), dtype=int)


def select_keyframes(motion: Motion, spec: str | float, source: str = "--keyframes") -> np.ndarray:
    """Frame indices of the key postures: "all", "auto" or a rate in Hz (by time, not frame count)."""
    text = str(spec).strip().lower()
    if text == "all":
        frames = np.arange(len(motion))
    elif text == "auto":
        frames = pauses(motion)
    else:
        try:
            rate = float(text)
        except ValueError:
            raise InputError(source, None, f"{spec!r}: use all, auto or a rate in Hz such as 4") from None
        if not rate > 0 or not np.isfinite(rate):
            raise InputError(source, None, f"rate must be a positive number of Hz, found {spec!r}")
        times = np.arange(0.0, len(motion) * motion.frame_time, 1.0 / rate)
        frames = np.unique(np.minimum(np.round(times / motion.frame_time).astype(int), len(motion) - 1))
    if len(frames) < 2:
        raise InputError(motion.source or source, "keyframes", f"{len(frames)} keyframe(s) chosen: the method needs at least 2")
    return frames
