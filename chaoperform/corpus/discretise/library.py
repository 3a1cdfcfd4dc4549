"""A hand-made discretisation library: named reference postures (a .poses.json file, the form the
paper's dancer-made library took); every corpus frame becomes the nearest reference posture by D."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from chaoperform.corpus.discretise.base import Symbols
from chaoperform.corpus.posture import features, nearest
from chaoperform.corpus.sources import match_skeleton
from chaoperform.errors import InputError
from chaoperform.motion.poses import read_poses
from chaoperform.motion.skeleton import Skeleton


class Library:
    kind = "library"

    def __init__(self, path: str) -> None:
        if not str(path).lower().endswith(".poses.json"):
            raise InputError(path, None, "a posture library is a .poses.json file of named reference postures")
        self.path = str(path)
        self.motion = read_poses(path)
        postures = json.loads(Path(path).read_text())["postures"]
        self.names = [str(p.get("name") or f"posture {i}") for i, p in enumerate(postures)]

    def params(self) -> dict:
        return {"kind": self.kind, "library": self.path, "content": Path(self.path).read_text()}

    def fit(self, feats: np.ndarray, weights: np.ndarray, skeleton: Skeleton) -> Symbols:
        centers = features(match_skeleton(self.motion, skeleton))
        labels, dist = nearest(feats, centers, weights)
        exemplars = np.empty(len(centers), dtype=np.int64)
        for s in range(len(centers)):
            members = np.flatnonzero(labels == s)
            if members.size:
                exemplars[s] = members[np.argmin(dist[members])]
            else:  # no corpus frame is nearest to it: its nearest frame still stands for it
                exemplars[s] = nearest(centers[s:s + 1], feats, weights)[0][0]
        return Symbols(labels, exemplars, centers, self.names)
