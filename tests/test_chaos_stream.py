"""The partition and the variation stream on the CMU salsa piece (every frame a keyframe: N = 2101)."""

from __future__ import annotations

import numpy as np
import pytest

from chaoperform.chaos.integrate import Sampling
from chaoperform.chaos.metrics import resemblance
from chaoperform.chaos.partition import AttractorPartition, displaced
from chaoperform.chaos.stream import VariationStream
from chaoperform.chaos.systems import get_system
from chaoperform.errors import InputError
from chaoperform.motion.keyframes import select_keyframes


@pytest.fixture(scope="module")
def salsa(cmu_motion) -> AttractorPartition:
    frames = select_keyframes(cmu_motion, "all")
    assert len(frames) == 2101
    return AttractorPartition(len(frames), Sampling(get_system("lorenz")))


def test_same_start_reconstructs_the_piece_exactly(salsa):
    assert np.array_equal(VariationStream(salsa, 0.0).take(salsa.n), np.arange(salsa.n))
    assert np.array_equal(VariationStream(salsa, [0.0, 0.0, 0.0]).take(salsa.n), np.arange(salsa.n))


def test_perturbed_start_differs(salsa):
    # T = 2101 keyframes * 9 steps * 0.01 = 189 time units; λT ≈ 170 >> ln(1/1e-3) ≈ 6.9
    varied = VariationStream(salsa, 1e-3).take(salsa.n)
    m = resemblance(varied.tolist(), salsa.n)
    assert m["same position"] < 0.1
    assert m["2-gram"] > 0.7  # ...yet it keeps the original's transitions
    assert set(varied.tolist()) <= set(range(salsa.n))


def test_scalar_perturbation_moves_the_first_coordinate_and_a_vector_all():
    x0 = np.array([1.0, 1.0, 1.0])
    assert displaced(x0, -0.001).tolist() == [0.999, 1.0, 1.0]
    assert displaced(x0, [0.1, 0.2, 0.3]).tolist() == [1.1, 1.2, 1.3]
    with pytest.raises(InputError, match="--perturb"):
        displaced(x0, [0.1, 0.2])


def test_iteration_and_batches_agree(salsa):
    one_by_one = VariationStream(salsa, 1e-6, chunk=7)
    first = [next(one_by_one) for _ in range(500)]
    assert first == VariationStream(salsa, 1e-6).take(500).tolist()
    batched = VariationStream(salsa, 1e-6)
    parts = np.concatenate([batched.take(123), batched.take(1), batched.take(376)])
    assert parts.tolist() == first and batched.emitted == 500


def test_stream_is_unbounded(salsa):
    long = VariationStream(salsa, 0.0).take(3 * salsa.n)
    assert np.array_equal(long[:salsa.n], np.arange(salsa.n)) and long.max() < salsa.n


def test_ensemble_equals_individual_runs(salsa):
    perturbations = [0.0, 1e-9, -1e-3, [1e-4, -1e-4, 2e-4]]
    together = VariationStream(salsa).ensemble(perturbations, 3000)
    assert together.shape == (4, 3000)
    for row, eps in zip(together, perturbations):
        assert np.array_equal(row, VariationStream(salsa, eps).take(3000))


def test_live_cues(salsa):
    stream = VariationStream(salsa, 1e-3)
    stream.take(40)
    reference = VariationStream(salsa, 1e-3)
    reference.take(40)
    stream.perturb(0.0)  # re-seeding at the current point with no displacement changes nothing
    assert stream.take(300).tolist() == reference.take(300).tolist()
    here = stream.point
    stream.perturb(0.5)
    assert np.allclose(stream.point, here + [0.5, 0.0, 0.0])
    assert stream.take(300).tolist() != reference.take(300).tolist()
    stream.return_to_original()
    assert stream.take(100).tolist() == list(range(100))


def test_set_system_repartitions(salsa):
    stream = VariationStream(salsa, 0.0)
    stream.take(10)
    stream.set_system("rossler")
    assert stream.partition.sampling.system.name == "rossler" and stream.partition.n == salsa.n
    assert stream.take(salsa.n).tolist() == list(range(salsa.n))  # perturbation 0 on the new attractor


def test_cells_are_nearest_generators(salsa):
    rng = np.random.default_rng(1)
    points = salsa.generators[rng.integers(0, salsa.n, 200)] + rng.normal(0, 0.5, (200, 3))
    brute = np.argmin(((points[:, None, :] - salsa.generators[None]) ** 2).sum(-1), axis=1)
    assert np.array_equal(salsa.cells(points), brute)


def test_fewer_than_two_keyframes_is_an_input_error():
    with pytest.raises(InputError, match="at least 2 keyframes"):
        AttractorPartition(1, Sampling(get_system("lorenz")))


def test_cues_from_another_thread_keep_the_stream_consistent(salsa):
    import threading

    stream = VariationStream(salsa, 1e-3, chunk=16)
    pulled: list[int] = []
    done = threading.Event()

    def pull() -> None:
        while not done.is_set():
            pulled.append(next(stream))

    puller = threading.Thread(target=pull)
    puller.start()
    for k in range(60):
        if k % 3:
            stream.perturb(1e-6 * (k + 1))
        else:
            stream.return_to_original()
    done.set()
    puller.join()
    assert pulled and all(0 <= i < salsa.n for i in pulled)
    stream.return_to_original()
    assert stream.take(50).tolist() == list(range(50))
