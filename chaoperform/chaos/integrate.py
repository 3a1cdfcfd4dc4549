"""Fixed-step RK4 sampling of a chaotic trajectory: transient removal, then one point every skip+1 steps.

One RK4 kernel serves a single trajectory (its state: d Python floats, ~2-3 µs a Lorenz step, ten times
faster than NumPy on three numbers) and an ensemble of E trajectories (d NumPy arrays of length E, one
ufunc per operation). IEEE arithmetic makes the two bit-identical (tested), and the generators of a
partition and a variation from the same start come from this same code, so they agree exactly.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from chaoperform.chaos.systems.base import System, VectorField
from chaoperform.errors import InputError

State = list  # d coordinates: floats (one trajectory) or arrays of length E (an ensemble)


@functools.lru_cache(maxsize=None)
def _kernel(d: int) -> Callable[[VectorField, State, Mapping[str, float], float, int], State]:
    """RK4 on d coordinates, written out per coordinate (generated once per dimension, as dataclasses
    do): local variables instead of lists make a Lorenz step ~2-3 µs instead of ~7 µs."""
    xs = [f"x{i}" for i in range(d)]

    def names(prefix: str) -> str:
        return "".join(f"{prefix}{i}, " for i in range(d))

    def shifted(k: str, c: str) -> str:
        return "".join(f"x{i} + {c} * {k}{i}, " for i in range(d))

    final = ", ".join(f"x{i} + h6 * (a{i} + 2.0 * (b{i} + c{i}) + e{i})" for i in range(d))
    source = (
        "def steps(f, x, p, h, n):\n"
        "    h2, h6 = 0.5 * h, h / 6.0\n"
        f"    {names('x')}= x\n"
        "    for _ in range(n):\n"
        f"        {names('a')}= f(({names('x')}), p)\n"
        f"        {names('b')}= f(({shifted('a', 'h2')}), p)\n"
        f"        {names('c')}= f(({shifted('b', 'h2')}), p)\n"
        f"        {names('e')}= f(({shifted('c', 'h')}), p)\n"
        f"        {', '.join(xs)}, = ({final},)\n"
        f"    return [{', '.join(xs)}]\n"
    )
    namespace: dict = {}
    exec(source, namespace)  # noqa: S102 - generated from d alone
    return namespace["steps"]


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

    def advance(self, state: State, steps: int) -> State:
        """``steps`` RK4 steps from ``state``."""
        return _kernel(len(state))(self.system.field, state, self.params, self.h, steps)

    def points(self, state: State, n: int) -> tuple[np.ndarray, State]:
        """The next ``n`` sampled points after ``state``: (n, d) or (n, E, d); and the state at the last one."""
        rows = []
        for _ in range(n):
            state = self.advance(state, self.stride)
            rows.append(state)
        out = np.array(rows, dtype=float).reshape(n, len(state), -1).transpose(0, 2, 1)
        out = out[:, 0, :] if np.ndim(state[0]) == 0 else out
        if not np.isfinite(out).all():
            raise InputError("--system", None, f"the {self.system.name} trajectory diverged to infinity; "
                             "use a smaller --step or other parameters")
        return out, state

    def to_json(self) -> dict:
        """The sampling parameters as they appear in a variation record."""
        return {"system": self.system.name, "system_params": dict(self.params), "step": self.h,
                "transient": self.transient, "skip": self.skip}
