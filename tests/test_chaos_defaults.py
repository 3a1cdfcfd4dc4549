"""The default variation is visible on short and long pieces alike (the sampling rule), and `vary` says
how much of the original each variation keeps; eps = 0 still plays the original bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from chaoperform.chaos.coverage import LYAPUNOV_TIMES, covering_skip
from chaoperform.chaos.integrate import Sampling
from chaoperform.chaos.lyapunov import largest_lyapunov
from chaoperform.chaos.metrics import first_divergence, resemblance
from chaoperform.chaos.partition import AttractorPartition
from chaoperform import record as variation
from chaoperform.chaos.stream import VariationStream
from chaoperform.chaos.systems import get_system
from chaoperform.cli import main
from tests.conftest import CMU_FOLLOW, CMU_LEAD, REPO

PIECES = sorted((REPO / "shows" / "pieces").glob("*.poses.json"))


def _vary(tmp_path, capsys, source, *options):
    out = tmp_path / "v.json"
    assert main(["vary", str(source), *options, "--out", str(out)]) == 0
    record = variation.load(out)
    return record, record.source_indices(), capsys.readouterr().out


@pytest.mark.parametrize("source, keyframes", [(CMU_LEAD, "auto"), (CMU_FOLLOW, "auto"), (CMU_LEAD, "1"),
                                               (CMU_LEAD, "2"), (CMU_FOLLOW, "4"), *[(p, "all") for p in PIECES]])
def test_default_variation_of_a_short_piece_is_visible(tmp_path, capsys, source, keyframes):
    record, indices, said = _vary(tmp_path, capsys, source, "--keyframes", keyframes)
    n = len(record.source.keyframe_frames)
    m = resemblance(indices, n)
    assert n < 200
    assert m["same position"] <= 0.6 and (m["2-gram"] >= 0.3 or n < 16)
    kept = record.resemblance
    assert kept["same_position"] == m["same position"] and kept["first_divergence"] == first_divergence(indices)
    assert f"same position {m['same position']:.3f}" in said and "(derived)" in said


@pytest.mark.parametrize("source, keyframes", [(CMU_LEAD, "all"), (CMU_FOLLOW, "30"), (CMU_LEAD, "60")])
def test_default_variation_of_a_long_piece(tmp_path, capsys, source, keyframes):
    record, indices, _ = _vary(tmp_path, capsys, source, "--keyframes", keyframes)
    n = len(record.source.keyframe_frames)
    m = resemblance(indices, n)
    assert n >= 500 and m["same position"] <= 0.5 and m["2-gram"] >= 0.5


@pytest.mark.parametrize("system", ["lorenz", "rossler"])
def test_the_rule_spans_the_same_lyapunov_times_for_every_n(system):
    s = get_system(system)
    lam = largest_lyapunov(Sampling(s))
    for n in (12, 36, 100, 1000, 5000):
        stride = covering_skip(n, s) + 1
        assert stride >= 9 and n * stride * 0.01 * lam >= LYAPUNOV_TIMES
        assert stride == 9 or n * (stride - 1) * 0.01 * lam < LYAPUNOV_TIMES  # the smallest such stride


def test_skip_overrides_the_rule(tmp_path, capsys):
    record, _, said = _vary(tmp_path, capsys, CMU_LEAD, "--skip", "8", "--perturb", "1e-3")
    assert record.parameters.skip == 8 and "skip 8," in said and "(derived)" not in said


@pytest.mark.parametrize("n", [36, 1000])
def test_zero_perturbation_is_the_original_bit_for_bit(n):
    s = get_system("lorenz")
    partition = AttractorPartition(n, Sampling(s, skip=covering_skip(n, s)))
    assert np.array_equal(VariationStream(partition, 0.0).take(n), np.arange(n))
    assert np.array_equal(VariationStream(partition, [0.0, 0.0, 0.0]).ensemble([0.0], n)[0], np.arange(n))
