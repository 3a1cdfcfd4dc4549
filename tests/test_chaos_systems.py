"""Chaotic systems: the registry, user ODEs (object and dotted name), RK4 kernels, Lyapunov exponents."""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest

from chaoperform.chaos.integrate import Sampling
from chaoperform.chaos.lyapunov import largest_lyapunov
from chaoperform.chaos.partition import AttractorPartition
from chaoperform.chaos.stream import VariationStream
from chaoperform.chaos.systems import System, get_system, register_system, system_names
from chaoperform.chaos.systems import base as systems_base
from chaoperform.errors import InputError


@pytest.fixture(autouse=True)
def _registry_restored(monkeypatch):
    """Systems a test registers are gone after it (shows declare every registered system by default)."""
    monkeypatch.setattr(systems_base, "_REGISTRY", dict(systems_base._REGISTRY))


def thomas(x, p):
    """Thomas' cyclically symmetric attractor (b = 0.208186 is chaotic)."""
    X, Y, Z = x
    return (np.sin(Y) - p["b"] * X, np.sin(Z) - p["b"] * Y, np.sin(X) - p["b"] * Z)


def test_builtins_registered_with_standard_parameters():
    assert {"lorenz", "rossler"} <= set(system_names())
    lorenz = get_system("lorenz")
    assert dict(lorenz.params) == {"sigma": 10.0, "r": 28.0, "b": 8.0 / 3.0} and lorenz.x0 == (1.0, 1.0, 1.0)
    assert lorenz.field((1.0, 2.0, 3.0), lorenz.params) == (10.0, 1.0 * 25.0 - 2.0, 2.0 - 8.0)
    assert dict(get_system("rossler").params) == {"a": 0.2, "b": 0.2, "c": 5.7}


def test_user_ode_runs_through_the_engine_unchanged():
    register_system(System("thomas", 3, thomas, {"b": 0.208186}, (0.1, 0.0, 0.0)))
    partition = AttractorPartition(300, Sampling(get_system("thomas"), h=0.05, skip=4))
    assert np.array_equal(VariationStream(partition).take(300), np.arange(300))
    assert not np.array_equal(VariationStream(partition, 1e-3).take(300), np.arange(300))
    assert largest_lyapunov(partition.sampling) > 0.01


def test_user_ode_by_dotted_name(tmp_path, monkeypatch):
    (tmp_path / "my_show_systems.py").write_text(
        "from chaoperform.chaos.systems import System\n"
        "def field(x, p):\n"
        "    X, Y, Z = x\n"
        "    return (p['a'] * (Y - X), (p['c'] - p['a']) * X - X * Z + p['c'] * Y, X * Y - p['b'] * Z)\n"
        "def chen():\n"
        "    return System('chen', 3, field, {'a': 35.0, 'b': 3.0, 'c': 28.0}, (-10.0, 0.0, 37.0))\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    system = get_system("my_show_systems:chen")
    assert system.name == "chen" and "chen" in system_names()
    partition = AttractorPartition(200, Sampling(system, h=0.002, transient=2000, skip=9))
    assert np.array_equal(VariationStream(partition).take(200), np.arange(200))
    sys.modules.pop("my_show_systems", None)


@pytest.mark.parametrize("name", ["nosuch", "no_such_module_xyz:thing", "math:pi"])
def test_unknown_system_is_an_input_error(name):
    with pytest.raises(InputError, match="--system"):
        get_system(name)


def test_bad_parameters_and_sampling_are_input_errors():
    with pytest.raises(InputError, match="no parameter 'rho'"):
        Sampling(get_system("lorenz"), {"rho": 28.0})
    for kwargs, option in [({"h": 0.0}, "--step"), ({"h": math.nan}, "--step"), ({"skip": -1}, "--skip"),
                           ({"transient": -5}, "--transient")]:
        with pytest.raises(InputError, match=option):
            Sampling(get_system("lorenz"), **kwargs)
    with pytest.raises(ValueError, match="x0 has 2 values"):
        System("bad", 3, thomas, {}, (0.0, 1.0))


def test_scalar_and_ensemble_kernels_are_bit_identical():
    sampling = Sampling(get_system("lorenz"), transient=100)
    starts = np.array([[1.0, 1.0, 1.0], [1.001, 1.0, 1.0], [0.5, -2.0, 20.0]])
    together, _ = sampling.points(sampling.start(starts), 500)
    for e, x in enumerate(starts):
        alone, _ = sampling.points(sampling.start(x), 500)
        assert np.array_equal(together[:, e], alone)


def test_rk4_is_fourth_order():
    """On x'' = -x from (1, 0), the error at t = 2 shrinks by ~16 when h is halved."""
    oscillator = System("oscillator", 2, lambda x, p: (x[1], -x[0]), {}, (1.0, 0.0))

    def error(h: float) -> float:
        s = Sampling(oscillator, h=h, transient=0, skip=round(2.0 / h) - 1)
        x = s.points(s.start(oscillator.x0), 1)[0][0]
        return float(np.hypot(x[0] - math.cos(2.0), x[1] + math.sin(2.0)))

    assert error(0.1) < 1e-5
    assert 15 < error(0.1) / error(0.05) < 17


def test_diverging_system_is_an_input_error():
    blowup = System("blowup", 1, lambda x, p: (x[0] * x[0],), {}, (1.0,))
    with pytest.raises(InputError, match="diverged"):
        AttractorPartition(10, Sampling(blowup, h=0.5, transient=0))


def test_lyapunov_exponents_match_the_literature():
    assert largest_lyapunov(Sampling(get_system("lorenz"))) == pytest.approx(0.906, abs=0.04)
    assert largest_lyapunov(Sampling(get_system("rossler"))) == pytest.approx(0.071, abs=0.015)


def test_a_non_chaotic_system_that_repeats_points_is_refused():
    decay = System("decay", 2, lambda x, p: (-x[0], -x[1]), {}, (1.0, 1.0))
    with pytest.raises(InputError, match="repeats a point"):
        AttractorPartition(50, Sampling(decay, h=0.5, transient=5000))
