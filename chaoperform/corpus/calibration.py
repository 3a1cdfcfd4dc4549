"""Legality calibrated on the corpus itself: how far a posture may move in one beat, by leave-one-take-out.

The corpus's one-beat jumps are the distances D (see posture.py) between every frame and the frame one
beat later in the same take. A transition is legal by distance when its D is within the q-quantile of
those jumps. q is the smallest of QUANTILES at which every take, held out, has at least TARGET_LEGAL of
its own one-beat moves within the quantile of the *other* takes' jumps (a single take is split in two
halves). So an unvaried take of the genre reads as legal, and a variation's jumps beyond what the genre
does in a beat do not.

Per joint, the largest one-beat change of its feature rotation (the pelvis without heading) is the bound
that joint-wise bridges keep to.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from chaoperform.corpus.posture import distance
from chaoperform.motion.quaternion import angle_between

QUANTILES = (0.9, 0.95, 0.98, 0.99, 1.0)
TARGET_LEGAL = 0.95


@dataclass
class Calibration:
    """quantile q chosen, its jump (deg), and per held-out take its legal share at q."""

    quantile: float
    jump_deg: float
    target: float
    held_out: list[dict]

    def to_json(self) -> dict:
        return asdict(self)


def beat_pairs(bounds: list[tuple[int, int]], steps: list[int]) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per take, global indices (a, b) of every frame and the frame one beat later."""
    out = []
    for (start, stop), h in zip(bounds, steps):
        a = np.arange(start, max(start, stop - h))
        out.append((a, a + h))
    return out


def beat_jumps(feats: np.ndarray, weights: np.ndarray, bounds: list[tuple[int, int]],
               steps: list[int]) -> list[np.ndarray]:
    """Per take, the distances D (rad) of its one-beat moves."""
    return [distance(feats[a], feats[b], weights) for a, b in beat_pairs(bounds, steps)]


def joint_jump_max(feats: np.ndarray, bounds: list[tuple[int, int]], steps: list[int]) -> np.ndarray:
    """(J,) largest one-beat change (rad) of each joint's feature rotation over the corpus."""
    out = np.zeros(feats.shape[1])
    for a, b in beat_pairs(bounds, steps):
        if len(a):
            out = np.maximum(out, angle_between(feats[a], feats[b]).max(axis=0))
    return out


def calibrate(jumps: list[np.ndarray], names: list[str]) -> Calibration:
    """Leave one take out (see module doc); ``names`` label the takes."""
    takes = [(n, j) for n, j in zip(names, jumps) if len(j)]
    if len(takes) == 1:
        name, j = takes[0]
        half = len(j) // 2
        takes = [(f"{name} (first half)", j[:half]), (f"{name} (second half)", j[half:])]
    everything = np.concatenate([j for _, j in takes]) if takes else np.zeros(1)
    chosen, shares = QUANTILES[-1], []
    for q in QUANTILES:
        shares = []
        for i, (_, held) in enumerate(takes):
            rest = np.concatenate([j for k, (_, j) in enumerate(takes) if k != i])
            shares.append(float(np.mean(held <= np.quantile(rest, q))) if len(rest) and len(held) else 1.0)
        if min(shares, default=1.0) >= TARGET_LEGAL:
            chosen = q
            break
    held_out = [{"take": n, "legal": round(s, 4)} for (n, _), s in zip(takes, shares)]
    return Calibration(chosen, float(np.degrees(np.quantile(everything, chosen))), TARGET_LEGAL, held_out)
