"""Key postures, the method's symbols: every frame, a fixed rate, or automatic pauses of angular speed."""

from __future__ import annotations

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from chaoperform.bounds import KEYFRAME_RATE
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


def moving_average(x: np.ndarray, width: int) -> np.ndarray:
    """Centred moving average over `width` samples, edges padded with the end values."""
    if width <= 1:
        return x.copy()
    left = width // 2
    padded = np.pad(x, (left, width - 1 - left), mode="edge")
    return sliding_window_view(padded, width).mean(axis=1)


def local_minima(x: np.ndarray, order: int) -> np.ndarray:
    """Indices strictly below every neighbour within `order` samples on both sides."""
    padded = np.pad(x, order, mode="constant", constant_values=np.inf)
    windows = sliding_window_view(padded, 2 * order + 1)
    others = np.delete(windows, order, axis=1)
    return np.flatnonzero(np.all(x[:, None] < others, axis=1))


def pauses(motion: Motion, min_gap_s: float = AUTO_MIN_GAP_S) -> np.ndarray:
    """Frames where the body pauses: local minima of smoothed angular speed, at least min_gap_s apart."""
    speed = moving_average(angular_speed(motion), max(1, round(AUTO_SMOOTH_S / motion.frame_time)))
    gap = max(1, round(min_gap_s / motion.frame_time))
    chosen: list[int] = [0]
    for f in sorted(local_minima(speed, max(1, gap // 2)), key=lambda i: speed[i]):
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
        problem = KEYFRAME_RATE.problem(rate)
        if problem is not None:
            raise InputError(source, None, f"the keyframe rate {problem}")
        if rate * motion.frame_time > 1.0:
            raise InputError(source, None, f"{rate:g} Hz is above the piece's {1 / motion.frame_time:g} frames/s: "
                             "use all for every frame")
        times = np.arange(0.0, len(motion) * motion.frame_time, 1.0 / rate)
        frames = np.unique(np.minimum(np.round(times / motion.frame_time).astype(int), len(motion) - 1))
    if len(frames) < 2:
        raise InputError(motion.source or source, "keyframes", f"{len(frames)} keyframe(s) chosen: the method needs at least 2")
    return frames
