"""A hand-made discretisation library: named reference postures (a .poses.json file, the form the
paper's dancer-made library took); every corpus frame becomes the nearest reference posture by D."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from chaoperform.corpus.discretise.base import Symbols
from chaoperform.corpus.posture import features, nearest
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
        """Joints the library leaves out do not count in the assignment; they take the exemplar's rotation."""
        names = self.motion.skeleton.names
        unknown = [n for n in names if n not in skeleton.names]
        if unknown:
            raise InputError(self.path, "skeleton", f"joints {', '.join(unknown[:8])} are not in the corpus skeleton")
        cols = [skeleton.index(n) for n in names]
        present = np.zeros(len(skeleton), dtype=bool)
        present[cols] = True
        w = weights * present
        if w.sum() <= 0:
            raise InputError(self.path, "skeleton", "the library names none of the joints that matter (pelvis, limbs)")
        w = w / w.sum()
        centers = np.zeros((len(self.motion), len(skeleton), 4))
        centers[..., 3] = 1.0
        centers[:, cols] = features(self.motion)
        labels, dist = nearest(feats, centers, w)
        exemplars = np.empty(len(centers), dtype=np.int64)
        for s in range(len(centers)):
            members = np.flatnonzero(labels == s)
            if members.size:
                exemplars[s] = members[np.argmin(dist[members])]
            else:  # no corpus frame is nearest to it: its nearest frame still stands for it
                exemplars[s] = nearest(centers[s:s + 1], feats, w)[0][0]
        centers[:, ~present] = feats[exemplars][:, ~present]
        return Symbols(labels, exemplars, centers, self.names)
