"""The NumPy nearest-generator lookup gives exactly cKDTree's cells, ties included, and its spacing."""

from __future__ import annotations

import numpy as np
from hypothesis import example, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial import cKDTree

from chaoperform.chaos.integrate import Sampling
from chaoperform.chaos.nearest import NearestGenerator
from chaoperform.chaos.systems import get_system


def _same_as_kdtree(generators: np.ndarray, points: np.ndarray) -> None:
    lookup = NearestGenerator(generators)
    tree = cKDTree(generators)
    assert np.array_equal(lookup.query(points), tree.query(points)[1])
    assert np.array_equal(lookup.spacing(), tree.query(generators, k=2)[0][:, 1])


@st.composite
def clouds(draw, elements: st.SearchStrategy) -> tuple[np.ndarray, np.ndarray]:
    d = draw(st.integers(1, 4))
    n = draw(st.integers(2, 80))
    generators = draw(arrays(float, (n, d), elements=elements))
    points = draw(arrays(float, (draw(st.integers(1, 60)), d), elements=elements))
    return generators, points


@settings(max_examples=150, deadline=None)
@given(clouds(st.floats(-1e3, 1e3, allow_nan=False, width=64)))
@example((np.array([[5e-324], [0.0]]), np.array([[0.0]])))     # a subnormal extent (its half underflows)
def test_random_clouds_match_kdtree(cloud):
    _same_as_kdtree(*cloud)


@settings(max_examples=150, deadline=None)
@given(clouds(st.integers(-3, 3).map(float)))
def test_ties_and_repeated_generators_match_kdtree(cloud):
    """Small integer lattices: many points are equally near two or more generators, generators repeat."""
    _same_as_kdtree(*cloud)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(1e-6, 1e4), st.integers(50, 400))
def test_clusters_and_far_points_match_kdtree(seed, far, n):
    """A tight cluster with a few outliers and points far outside: the widening search and the full comparison."""
    rng = np.random.default_rng(seed)
    generators = np.vstack([rng.normal(scale=1e-3, size=(n, 3)), rng.normal(scale=far, size=(5, 3))])
    points = np.vstack([rng.normal(scale=far * 3, size=(100, 3)), rng.normal(scale=1e-3, size=(100, 3))])
    _same_as_kdtree(generators, points)


def test_attractor_partitions_match_kdtree():
    """The partitions vary builds: both systems, short and long pieces, a perturbed trajectory's points."""
    for name in ("lorenz", "rossler"):
        for n, skip in ((12, 83), (36, 27), (1000, 8), (9000, 10)):
            sampling = Sampling(get_system(name), skip=skip)
            x0 = np.array(sampling.system.x0)
            generators, _ = sampling.points(sampling.start(x0), n)
            points, _ = sampling.points(sampling.start(x0 + [1e-3, 0.0, 0.0]), 5000)
            _same_as_kdtree(generators, points)


def test_ensemble_shaped_points_keep_their_shape():
    rng = np.random.default_rng(1)
    generators = rng.normal(size=(300, 3))
    points = rng.normal(size=(7, 11, 3))
    cells = NearestGenerator(generators).query(points)
    assert cells.shape == (7, 11)
    assert np.array_equal(cells, cKDTree(generators).query(points)[1])
