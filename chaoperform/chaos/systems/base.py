"""The chaotic-system protocol and its registry.

A system is a name, a dimension, a vector field ``f(x, params) -> dx``, default parameters and a
default initial condition. ``x`` is indexable by coordinate: ``x[i]`` is a float (one trajectory) or
a NumPy array over an ensemble, so one field serves both; return one value per coordinate.
Users add a system with ``register_system(System(...))`` or name one in a show file as
``"package.module:attribute"`` (a ``System`` or a zero-argument callable returning one).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType

from chaoperform.errors import InputError

VectorField = Callable[[Sequence, Mapping[str, float]], Sequence]


@dataclass(frozen=True)
class System:
    """An autonomous ODE dx/dt = field(x, params)."""

    name: str
    dimension: int
    field: VectorField
    params: Mapping[str, float] = field(default_factory=dict)
    x0: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if self.dimension < 1:
            raise ValueError(f"system {self.name!r}: dimension must be >= 1")
        if len(self.x0) != self.dimension:
            raise ValueError(f"system {self.name!r}: x0 has {len(self.x0)} values, dimension is {self.dimension}")
        object.__setattr__(self, "params", MappingProxyType(dict(self.params)))
        object.__setattr__(self, "x0", tuple(float(v) for v in self.x0))
        if len(self.field(self.x0, self.params)) != self.dimension:
            raise ValueError(f"system {self.name!r}: the field must return {self.dimension} values")

    def with_params(self, overrides: Mapping[str, float] | None, source: str = "parameters") -> dict[str, float]:
        """The default parameters updated by ``overrides``; unknown names are an InputError."""
        merged = dict(self.params)
        for key, value in (overrides or {}).items():
            if key not in merged:
                raise InputError(source, key, f"system {self.name!r} has no parameter {key!r}; "
                                 f"it has {', '.join(sorted(merged)) or 'none'}")
            merged[key] = float(value)
        return merged


_REGISTRY: dict[str, System] = {}


def register_system(system: System) -> System:
    """Add (or replace) a system under ``system.name``; returns it, so it can decorate a module constant."""
    if not isinstance(system, System):
        raise TypeError(f"register_system expects a System, got {type(system).__name__}")
    _REGISTRY[system.name] = system
    return system


def system_names() -> list[str]:
    """Names of the registered systems, sorted."""
    return sorted(_REGISTRY)


def get_system(name: str | System) -> System:
    """A registered system by name, or a user system by dotted name ``package.module:attribute``."""
    if isinstance(name, System):
        return name
    if name in _REGISTRY:
        return _REGISTRY[name]
    if ":" in name:
        return _load_dotted(name)
    raise InputError("--system", None, f"unknown system {name!r}; choose one of {', '.join(system_names())} "
                     "or name your own as package.module:attribute")


def _load_dotted(spec: str) -> System:
    module_name, _, attribute = spec.partition(":")
    try:
        target = getattr(importlib.import_module(module_name), attribute)
    except (ImportError, AttributeError, ValueError) as err:
        raise InputError("--system", None, f"cannot load {spec!r}: {err}") from None
    system = target if isinstance(target, System) else target() if callable(target) else None
    if not isinstance(system, System):
        raise InputError("--system", None, f"{spec!r} is not a System or a callable returning one")
    return register_system(system) if system.name not in _REGISTRY else system
