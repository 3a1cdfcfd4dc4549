"""Root motion of a free-base figure in previews: the source pelvis's tilt (heading removed) and its lift.

Per keyframe the figure's root (the torso) takes the source pelvis's orientation in the heading frame, and
rises by the source's lowest joint above the source's floor (scaled to the figure): a bow bows, a jump
jumps. Between keyframes both follow the keyframe the performance heads for, smoothed over a window; the
renderer then puts the lowest point of the figure on the floor plus that lift, so feet never sink into it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from chaoperform.figure import limbs
from chaoperform.figure.retarget import Retargeter
from chaoperform.motion.motion import Motion

SMOOTH_S = 0.25  # width of the moving average over the root's tilt and lift


@dataclass(frozen=True)
class RootMotion:
    """Per preview row: root orientation (N, 4) as MuJoCo quaternions (w, x, y, z) and lift (N,) in m."""

    quats: np.ndarray
    lift: np.ndarray


def root_keys(retargeter: Retargeter, postures: Motion, figure_height: float) -> RootMotion:
    """Root tilt and lift of each keyframe posture; the source is scaled by figure height / source height."""
    pelvis, _ = retargeter.source_frames(postures.rotations)
    positions, _ = limbs.pelvis_world(postures, retargeter.family)
    heights = positions @ retargeter.family.up
    lowest = heights.min(axis=1)
    source_height = float(np.median(heights.max(axis=1) - lowest))
    lift = (lowest - lowest.min()) * figure_height / max(source_height, 1e-9)
    return RootMotion(Rotation.from_matrix(pelvis).as_quat(scalar_first=True), lift)


def at_rows(keys: RootMotion, position: np.ndarray, rate_hz: float) -> RootMotion:
    """Root motion at fractional keyframe positions (N,) of the preview rows, smoothed over SMOOTH_S."""
    k = np.clip(np.floor(position).astype(int), 0, len(keys.lift) - 1)
    k1 = np.minimum(k + 1, len(keys.lift) - 1)
    u = (position - k)[:, None]
    q0, q1 = keys.quats[k], keys.quats[k1]
    q1 = np.where(np.sum(q0 * q1, axis=1, keepdims=True) < 0, -q1, q1)
    quats, lift = (1 - u) * q0 + u * q1, (1 - u[:, 0]) * keys.lift[k] + u[:, 0] * keys.lift[k1]
    width = max(1, int(round(SMOOTH_S * rate_hz)))
    kernel = np.ones(width) / width
    pad = width // 2

    def smooth(v: np.ndarray) -> np.ndarray:
        return np.convolve(np.pad(v, (pad, width - 1 - pad), mode="edge"), kernel, mode="valid")

    quats = np.stack([smooth(quats[:, i]) for i in range(4)], axis=1)
    return RootMotion(quats / np.linalg.norm(quats, axis=1, keepdims=True), smooth(lift))
