"""Lorenz (1963): the butterfly; largest Lyapunov exponent about 0.906 for the standard parameters."""

from __future__ import annotations

from chaoperform.chaos.systems.base import System, register_system


def lorenz_field(x, p):
    """dx = sigma (y - x), dy = x (r - z) - y, dz = x y - b z."""
    X, Y, Z = x
    return (p["sigma"] * (Y - X), X * (p["r"] - Z) - Y, X * Y - p["b"] * Z)


LORENZ = register_system(
    System("lorenz", 3, lorenz_field, {"sigma": 10.0, "r": 28.0, "b": 8.0 / 3.0}, (1.0, 1.0, 1.0))
)
