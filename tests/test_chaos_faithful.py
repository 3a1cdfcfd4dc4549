"""--faithful-for K: the Lyapunov formula and its refinement track the original for about K keyframes."""

from __future__ import annotations

import pytest

from chaoperform.chaos.integrate import Sampling
from chaoperform.chaos.lyapunov import estimate_perturbation, faithful_for, first_divergence
from chaoperform.chaos.partition import AttractorPartition
from chaoperform.chaos.systems import get_system
from chaoperform.errors import InputError


@pytest.fixture(scope="module")
def lorenz_1000() -> AttractorPartition:
    return AttractorPartition(1000, Sampling(get_system("lorenz")))


@pytest.mark.parametrize("k", [100, 200])
def test_formula_diverges_near_k(lorenz_1000, k):
    """eps = r·exp(-G - λ·K·(m+1)·h) alone: measured 125 for K = 100 and 204 for K = 200."""
    reached = first_divergence(lorenz_1000, estimate_perturbation(lorenz_1000, k), 4 * k)
    assert k / 1.5 <= reached <= 1.5 * k


@pytest.mark.parametrize("k", [30, 100, 200])
def test_refined_perturbation_diverges_near_k(lorenz_1000, k):
    eps = faithful_for(lorenz_1000, k)
    reached = first_divergence(lorenz_1000, eps, 4 * k)
    assert k / 1.3 <= reached <= 1.3 * k
    assert first_divergence(lorenz_1000, eps * 1e-4, 4 * k) > reached  # smaller eps, longer tracking


def test_more_keyframes_than_double_precision_allows(lorenz_1000):
    with pytest.raises(InputError, match="beyond double precision.*at most"):
        faithful_for(lorenz_1000, 900)
    with pytest.raises(InputError, match="K must be > 0"):
        faithful_for(lorenz_1000, 0)
