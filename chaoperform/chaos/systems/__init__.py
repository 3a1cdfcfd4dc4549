"""Chaotic ODE systems: the protocol and registry (base.py) and the built-in Lorenz and Rössler."""

from chaoperform.chaos.systems import lorenz, rossler  # noqa: F401  (register the built-ins)
from chaoperform.chaos.systems.base import System, VectorField, get_system, register_system, system_names

__all__ = ["System", "VectorField", "get_system", "register_system", "system_names"]
