"""Exact symbols, for keyframed pieces that reuse postures: equal quaternions (to 1e-6) are one state."""

from __future__ import annotations

import numpy as np

from chaoperform.corpus.discretise.base import Symbols
from chaoperform.motion.skeleton import Skeleton

DECIMALS = 6


class Exact:
    kind = "exact"

    def params(self) -> dict:
        return {"kind": self.kind, "decimals": DECIMALS}

    def fit(self, feats: np.ndarray, weights: np.ndarray, skeleton: Skeleton) -> Symbols:
        # q and -q are one rotation: make the largest-magnitude component of every joint positive
        flat = feats.reshape(-1, 4)
        sign = np.sign(flat[np.arange(len(flat)), np.argmax(np.abs(flat), axis=1)])
        canon = np.round(flat * sign[:, None], DECIMALS).reshape(len(feats), -1) + 0.0  # -0.0 -> 0.0
        _, first, labels = np.unique(canon, axis=0, return_index=True, return_inverse=True)
        order = np.argsort(first)  # states numbered by first appearance
        rank = np.empty_like(order)
        rank[order] = np.arange(len(order))
        exemplars = first[order]
        return Symbols(rank[labels.ravel()], exemplars, feats[exemplars], [f"p{i}" for i in range(len(exemplars))])
