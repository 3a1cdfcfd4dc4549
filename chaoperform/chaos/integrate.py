"""Fixed-step RK4 sampling of a chaotic trajectory: transient removal, then one point every skip+1 steps.

The RK4 kernels (chaoperform.chaos.rk4) serve a single trajectory (d Python floats) and an ensemble
of E trajectories (d NumPy arrays of length E) with the same code, bit-identical; the generators of a
partition and a variation from the same start come from this same code, so they agree exactly.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from chaoperform.chaos.rk4 import State, kernels
from chaoperform.chaos.systems.base import System
from chaoperform.errors import InputError


@dataclass(frozen=True)
class Sampling:
    """How a trajectory of ``system`` is sampled: step ``h``, ``transient`` steps dropped, ``skip`` steps between points."""

    system: System
    params: Mapping[str, float] = field(default_factory=dict)
    h: float = 0.01
    transient: int = 1000
    skip: int = 8

    def __post_init__(self) -> None:
        if not (math.isfinite(self.h) and self.h > 0):
            raise InputError("--step", None, f"the RK4 step must be a positive number, got {self.h}")
        if self.transient < 0:
            raise InputError("--transient", None, f"the transient must be >= 0 steps, got {self.transient}")
        if self.skip < 0:
            raise InputError("--skip", None, f"skip must be >= 0 steps, got {self.skip}")
        object.__setattr__(self, "params", self.system.with_params(self.params))

    @property
    def stride(self) -> int:
        """RK4 steps between consecutive sampled points (skip + 1)."""
        return self.skip + 1

    def start(self, x: Sequence[float] | np.ndarray) -> State:
        """State after the transient from ``x``: shape (d,) gives one trajectory, (E, d) an ensemble."""
        arr = np.asarray(x, dtype=float)
        d = self.system.dimension
        if arr.shape[-1:] != (d,) or arr.ndim > 2 or not np.isfinite(arr).all():
            raise InputError("x0", None, f"initial conditions for {self.system.name!r} must be finite, "
                             f"shape ({d},) or (E, {d}); got shape {arr.shape}")
        return self.advance(arr.tolist() if arr.ndim == 1 else list(arr.T.copy()), self.transient)

    def _kernels(self, d: int):  # noqa: ANN202 - (steps, samples, inlined) of chaoperform.chaos.rk4.kernels
        return kernels(self.system.field, d, tuple(self.params))

    def advance(self, state: State, steps: int) -> State:
        """``steps`` RK4 steps from ``state``."""
        return self._kernels(len(state))[0](state, self.params, self.h, steps)

    def points(self, state: State, n: int, finite: bool = True) -> tuple[np.ndarray, State]:
        """The next ``n`` sampled points after ``state``: (n, d) or (n, E, d); and the state at the last one.

        A trajectory that diverged to infinity is an InputError, unless ``finite`` is False (then its
        points are inf or NaN)."""
        rows, state = self._kernels(len(state))[1](state, self.params, self.h, n, self.stride)
        out = np.array(rows, dtype=float).reshape(n, len(state), -1).transpose(0, 2, 1)
        out = out[:, 0, :] if np.ndim(state[0]) == 0 else out
        if finite and not np.isfinite(out).all():
            raise InputError("--system", None, f"the {self.system.name} trajectory diverged to infinity; "
                             "use a smaller --step or other parameters")
        return out, state

    def to_json(self) -> dict:
        """The sampling parameters as they appear in a variation record."""
        return {"system": self.system.name, "system_params": dict(self.params), "step": self.h,
                "transient": self.transient, "skip": self.skip}
