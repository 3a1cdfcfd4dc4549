"""Variation amount in musical terms: the largest Lyapunov exponent and ``--faithful-for K``.

A displacement eps of x0 along its first coordinate grows by a factor exp(G) through the transient
(G is measured: near x0 the flow is not yet chaotic), then like exp(λ t) on the attractor. The
variation leaves the original's itinerary when the displacement reaches the size r of a cell, so it
follows the original for K keyframes (each (m+1)·h time units) when

    eps = r · exp(-G - λ · K · (m+1) · h),

with r half the median distance from a generator to its nearest neighbour.
"""

from __future__ import annotations

import math

import numpy as np

from chaoperform.chaos.integrate import Sampling
from chaoperform.chaos.lyapunov_cache import cached, estimate_key
from chaoperform.chaos.partition import AttractorPartition
from chaoperform.errors import InputError

SMALLEST_EPS = 1e-13  # relative to |x0[0]|: below this the displaced start rounds to nearly x0

_MEMO: dict[tuple, float] = {}


def largest_lyapunov(sampling: Sampling, duration: float = 400.0, renormalise_every: int = 10,
                     d0: float = 1e-8) -> float:
    """Benettin's estimate of the largest Lyapunov exponent (1/time unit) at the sampling's step h.

    Two trajectories d0 apart are integrated from the system's x0 after the transient; every
    ``renormalise_every`` steps their separation is logged and rescaled back to d0. Estimates are
    kept in memory and on disk (chaoperform.chaos.lyapunov_cache).
    """
    settings = (sampling.h, sampling.transient, duration, renormalise_every, d0)
    memo = (sampling.system.name, id(sampling.system.field), tuple(sorted(sampling.params.items())), settings)
    if memo not in _MEMO:
        def estimate() -> float:
            x = sampling.start(np.array(sampling.system.x0))
            rounds = max(1, round(duration / (sampling.h * renormalise_every)))
            direction = np.ones(len(x)) / math.sqrt(len(x))
            growth = log_growth(sampling, x, direction, rounds * renormalise_every, renormalise_every, d0)
            return growth / (rounds * renormalise_every * sampling.h)

        _MEMO[memo] = cached(estimate_key(sampling.system, sampling.params, settings), estimate)
    return _MEMO[memo]


def log_growth(sampling: Sampling, x: list[float], direction: np.ndarray, steps: int,
               renormalise_every: int = 10, d0: float = 1e-8) -> float:
    """ln of the factor by which a small displacement of ``x`` along ``direction`` grows in ``steps`` steps."""
    y = (np.array(x) + d0 * direction).tolist()
    total = 0.0
    while steps > 0:
        k = min(renormalise_every, steps)
        x, y = sampling.advance(x, k), sampling.advance(y, k)
        gap = math.dist(x, y)
        if not 0.0 < gap < math.inf:
            raise InputError("--system", None, f"{sampling.system.name}: a displacement of {d0:g} vanished or "
                             "diverged; the Lyapunov exponent cannot be estimated with these parameters")
        total += math.log(gap / d0)
        y = [a + (b - a) * d0 / gap for a, b in zip(x, y)]
        steps -= k
    return total


def cell_scale(partition: AttractorPartition) -> float:
    """Half the median nearest-neighbour distance between generators: how far a point may stray."""
    return 0.5 * float(np.median(partition.spacing))


def first_divergence(partition: AttractorPartition, perturbation: float, horizon: int) -> int:
    """Index of the first posture where the variation from x0 + perturbation leaves the original
    itinerary (``horizon`` if it follows it that long)."""
    from chaoperform.chaos.stream import VariationStream

    varied = VariationStream(partition, perturbation).take(horizon)
    original = np.arange(horizon) if horizon <= partition.n else VariationStream(partition).take(horizon)
    differ = np.flatnonzero(original != varied)
    return int(differ[0]) if len(differ) else horizon


def estimate_perturbation(partition: AttractorPartition, keyframes: float) -> float:
    """The formula: eps = r · exp(-G - λ·K·(m+1)·h) along x0's first coordinate."""
    sampling = partition.sampling
    lam = largest_lyapunov(sampling)
    if lam <= 0:
        raise InputError("--faithful-for", None, f"{sampling.system.name} is not chaotic here (λ = {lam:.3g}); "
                         "choose a chaotic system or parameters")
    first_axis = np.eye(len(partition.x0))[0]
    transient_growth = log_growth(sampling, partition.x0.tolist(), first_axis, sampling.transient)
    return cell_scale(partition) * math.exp(-transient_growth - lam * keyframes * sampling.stride * sampling.h)


def faithful_for(partition: AttractorPartition, keyframes: float, rounds: int = 16, at_most: bool = False) -> float:
    """The perturbation eps (first coordinate) whose variation follows the original for about ``keyframes``.

    Starts from ``estimate_perturbation`` and refines it by bisection on ln eps against the measured
    first divergence, which fixes the formula's error for few, large cells and large eps. The first
    divergence is a step function of eps, so "about K" is the nearest step that exists. K beyond what
    double precision can track is an InputError, or with ``at_most`` the smallest usable eps.
    """
    if not keyframes > 0:
        raise InputError("--faithful-for", None, f"K must be > 0 keyframes, got {keyframes}")
    k = max(1, round(keyframes))
    floor = SMALLEST_EPS * max(1.0, abs(partition.x0[0]))
    reach = first_divergence(partition, floor, k)
    if reach < k and at_most:
        return floor
    if reach < k:
        raise InputError("--faithful-for", None, f"{keyframes:g} keyframes is beyond double precision for "
                         f"{partition.sampling.system.name} (λ = {largest_lyapunov(partition.sampling):.3f}): "
                         f"at most {reach} here; choose a system with a smaller λ (rossler) for longer tracking")
    low = math.log(floor)  # ln eps: low follows the original for >= k keyframes, high does not
    high = math.log(max(estimate_perturbation(partition, keyframes), floor)) + 2.0
    widest = math.log(float(np.ptp(partition.generators, axis=0).max()))
    reached = {low: reach, high: first_divergence(partition, math.exp(high), k + 1)}
    while high < widest and reached[high] >= k:
        low, high = high, high + 2.0
        reached[high] = first_divergence(partition, math.exp(high), k + 1)
    for _ in range(rounds):
        middle = 0.5 * (low + high)
        reached[middle] = first_divergence(partition, math.exp(middle), k + 1)
        if reached[middle] >= k:
            low = middle
        else:
            high = middle
    # the first divergence jumps with eps: take the side of the jump nearer to K (by ratio)
    reached[low] = first_divergence(partition, math.exp(low), 4 * k)
    return math.exp(min((low, high), key=lambda u: abs(math.log((reached[u] + 1) / (k + 1)))))
