"""The default sampling: the N keyframes' generators span a fixed number of Lyapunov times, whatever N is.

A variation leaves the original once its displacement has grown from the cell size to the size of
the attractor, which takes a few Lyapunov times 1/λ; and the N generators cover the attractor (as
Bradley & Stuart size their trajectory) only if the trajectory they come from is long enough to
visit all of it. With skip m fixed, N keyframes span N·(m+1)·h time units: on Lorenz at m = 8 a
36-keyframe piece spans 3.2 (three Lyapunov times, four loops), so a variation can barely leave it
(89 % of postures in place). The rule: the smallest stride m+1 >= MIN_STRIDE with

    N · (m+1) · h >= LYAPUNOV_TIMES / λ

For Lorenz (λ = 0.90) that is 10 time units, m = 27 for 36 keyframes and m = 8 from 112 keyframes on;
for Rössler (λ = 0.073) 123 time units, m = 341 for 36 keyframes and m = 12 for 1 000. Nine Lyapunov
times is the measured compromise: fewer leave short pieces in place, more make consecutive samples
so far apart in time that the variation keeps no transitions of the original (2-gram falls); the
measurements are in docs/variations.md. ``--skip`` overrides the rule.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from chaoperform.chaos.integrate import Sampling
from chaoperform.chaos.lyapunov import largest_lyapunov
from chaoperform.chaos.systems.base import System

LYAPUNOV_TIMES = 9.0  # how many Lyapunov times the N generators span at least
MIN_STRIDE = 9  # RK4 steps between keyframes at least (skip 8): the spacing for long pieces


def covering_skip(n: int, system: System, params: Mapping[str, float] | None = None, h: float = 0.01,
                  transient: int = 1000) -> int:
    """The skip m for ``n`` keyframes: the smallest m >= MIN_STRIDE - 1 whose generators span LYAPUNOV_TIMES / λ."""
    lam = largest_lyapunov(Sampling(system, params or {}, h, transient, MIN_STRIDE - 1))
    if not lam > 0:
        return MIN_STRIDE - 1  # not chaotic here: nothing to cover; faithful-for reports it
    return max(MIN_STRIDE, math.ceil(LYAPUNOV_TIMES / (lam * max(1, n) * h))) - 1
