"""Resemblance metrics and baselines: hand-checked cases and the salsa piece against shuffles."""

from __future__ import annotations

import numpy as np
import pytest

from chaoperform.chaos.baselines import block_shuffle, random_shuffle
from chaoperform.chaos.integrate import Sampling
from chaoperform.chaos.metrics import compare, resemblance
from chaoperform.chaos.partition import AttractorPartition
from chaoperform.chaos.stream import VariationStream
from chaoperform.chaos.systems import get_system
from chaoperform.motion.keyframes import select_keyframes


def test_metrics_by_hand():
    m = resemblance([0, 1, 2, 5, 6, None, 7, 8, 0], 10)
    assert m["2-gram"] == 4 / 8  # 0-1, 1-2, 5-6, 7-8; None matches nothing
    assert m["3-gram"] == 1 / 7  # only 0-1-2
    assert m["same position"] == 3 / 9
    assert m["longest run"] == 3 and m["mean run"] == pytest.approx(9 / 5)  # 012 | 56 | None | 78 | 0
    assert m["coverage"] == 7 / 10
    original = resemblance(list(range(50)), 50)
    assert original == {"2-gram": 1.0, "3-gram": 1.0, "same position": 1.0, "mean run": 50.0,
                        "longest run": 50.0, "coverage": 1.0}


def test_baselines_use_the_same_keyframes():
    rand = random_shuffle(100, 250, seed=3)
    assert sorted(rand.tolist()) == sorted((np.arange(250) % 100).tolist())
    assert np.array_equal(rand, random_shuffle(100, 250, seed=3))
    blocks = block_shuffle(100, 100, block=10, seed=3)
    assert sorted(blocks.tolist()) == list(range(100))
    assert all(np.all(np.diff(blocks[i:i + 10]) == 1) for i in range(0, 100, 10))
    assert not np.array_equal(blocks, np.arange(100))


def test_chaotic_variation_keeps_far_more_transitions_than_a_shuffle(cmu_motion):
    n = len(select_keyframes(cmu_motion, "all"))
    partition = AttractorPartition(n, Sampling(get_system("lorenz")))
    table = compare({"chaotic": VariationStream(partition, 1e-3).take(n).tolist(),
                     "random": random_shuffle(n, n, 0).tolist(),
                     "block": block_shuffle(n, n, 8, 0).tolist()}, n)
    # measured on 60_02 (2101 keyframes): chaotic 0.770 / random 0.000 / block 0.876
    assert table["2-gram"]["chaotic"] > 0.7 and table["2-gram"]["random"] < 0.01
    assert table["3-gram"]["chaotic"] > 0.55
    # only the chaotic variation keeps long stretches of the original in place
    assert table["longest run"]["chaotic"] > 4 * table["longest run"]["block"]
    assert 0.5 < table["coverage"]["chaotic"] < 0.7 and table["coverage"]["random"] == 1.0
