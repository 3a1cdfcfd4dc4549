"""The attractor partition: N generators on the trajectory from x0, one Voronoi cell per keyframe.

Generator i is the i-th sampled point after the transient (every skip+1 RK4 steps) from x0; cell i is
the set of attractor points nearer to generator i than to any other (chaoperform.chaos.nearest). The
trajectory from x0 therefore spells 0, 1, ..., N-1: the original piece.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from chaoperform.chaos.integrate import Sampling
from chaoperform.chaos.nearest import NearestGenerator
from chaoperform.errors import InputError


class AttractorPartition:
    """N generators of a Voronoi tiling of the attractor, labelled with keyframes 0..N-1."""

    def __init__(self, n: int, sampling: Sampling, x0: Sequence[float] | None = None) -> None:
        if n < 2:
            raise InputError("keyframes", None, f"a variation needs at least 2 keyframes, got {n}")
        self.sampling = sampling
        self.x0 = np.array(sampling.system.x0 if x0 is None else x0, dtype=float)
        self.generators, _ = sampling.points(sampling.start(self.x0), n)
        self.lookup = NearestGenerator(self.generators)
        self.spacing = self.lookup.spacing()  # distance from each generator to its nearest neighbour
        if self.spacing.min() == 0.0:
            raise InputError("--system", None, f"the {sampling.system.name} trajectory repeats a point (a fixed "
                             "point or cycle), so keyframes would share a cell; choose chaotic parameters")

    @property
    def n(self) -> int:
        """Number of generators (keyframes)."""
        return len(self.generators)

    def cells(self, points: np.ndarray) -> np.ndarray:
        """Cell (keyframe index) of each point, shape points.shape[:-1]."""
        return self.lookup.query(points)


def displaced(x0: np.ndarray, perturbation: float | Sequence[float]) -> np.ndarray:
    """``x0 + delta`` where a scalar eps means delta = (eps, 0, ..., 0) and a vector is delta itself."""
    delta = np.atleast_1d(np.asarray(perturbation, dtype=float))
    if delta.size == 1:
        delta = np.concatenate([delta, np.zeros(len(x0) - 1)])
    if delta.shape != x0.shape or not np.isfinite(delta).all():
        raise InputError("--perturb", None, f"give one number or {len(x0)} comma-separated finite numbers, "
                         f"got {np.asarray(perturbation).tolist()}")
    return x0 + delta
