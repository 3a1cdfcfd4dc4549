"""Rössler (1976): a single folded band; largest Lyapunov exponent about 0.07 for the standard parameters."""

from __future__ import annotations

from chaoperform.chaos.systems.base import System, register_system


def rossler_field(x, p):
    """dx = -y - z, dy = x + a y, dz = b + z (x - c)."""
    X, Y, Z = x
    return (-Y - Z, X + p["a"] * Y, p["b"] + Z * (X - p["c"]))


ROSSLER = register_system(System("rossler", 3, rossler_field, {"a": 0.2, "b": 0.2, "c": 5.7}, (1.0, 1.0, 1.0)))
