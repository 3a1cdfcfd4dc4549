"""The discretisation protocol: corpus posture features in, one symbol (state) per frame out."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from chaoperform.motion.skeleton import Skeleton


@dataclass
class Symbols:
    """labels (F,): state of every corpus frame; exemplars (S,): a real corpus frame (global index) per
    state, the one inserted when a bridge passes through it; centers (S, J, 4): the features new postures
    are matched against; names: a label per state."""

    labels: np.ndarray
    exemplars: np.ndarray
    centers: np.ndarray
    names: list[str]


class Discretiser(Protocol):
    """Turns (F, J, 4) posture features into Symbols; ``params`` enter the cache key and the record."""

    kind: str

    def params(self) -> dict: ...

    def fit(self, feats: np.ndarray, weights: np.ndarray, skeleton: Skeleton) -> Symbols: ...
