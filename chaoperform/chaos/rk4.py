"""Fixed-step RK4 kernels generated per vector field, with the field written out inline when it can be traced.

A kernel advances a state of d coordinates: d Python floats (one trajectory; local variables instead of
lists, a Lorenz step ~0.6 µs inlined, ~1 µs calling the field) or d NumPy arrays of length E (an ensemble,
one ufunc per operation). IEEE arithmetic makes the two bit-identical.

Inlining: the field is called once with symbols in place of the coordinates and parameters; each
arithmetic operation on a symbol writes its Python source, fully parenthesised, so the inlined code
performs the same operations in the same order as the field (same bits, checked on a test step). A
field that does anything else with its arguments (``np.sin``, ``math.exp``, comparisons) cannot be
traced and is called as a function instead.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping, Sequence
from numbers import Real

State = list  # d coordinates: floats (one trajectory) or arrays of length E (an ensemble)
Steps = Callable[[State, Mapping[str, float], float, int], State]
Samples = Callable[[State, Mapping[str, float], float, int, int], tuple[list, State]]


class _Symbol:
    """A traced expression: arithmetic with numbers or other symbols builds Python source."""

    __slots__ = ("code",)

    def __init__(self, code: str) -> None:
        self.code = code

    def __bool__(self) -> bool:
        raise TypeError("a traced field cannot branch on its arguments")


def _operand(value: object) -> str | None:
    if isinstance(value, _Symbol):
        return value.code
    if isinstance(value, Real) and not isinstance(value, bool):
        return repr(value)
    return None


def _binary(op: str) -> tuple[Callable, Callable]:
    def forward(self: _Symbol, other: object) -> _Symbol:
        code = _operand(other)
        return NotImplemented if code is None else _Symbol(f"({self.code} {op} {code})")

    def reflected(self: _Symbol, other: object) -> _Symbol:
        code = _operand(other)
        return NotImplemented if code is None else _Symbol(f"({code} {op} {self.code})")

    return forward, reflected


for _name, _op in (("add", "+"), ("sub", "-"), ("mul", "*"), ("truediv", "/"), ("pow", "**")):
    _forward, _reflected = _binary(_op)
    setattr(_Symbol, f"__{_name}__", _forward)
    setattr(_Symbol, f"__r{_name}__", _reflected)
_Symbol.__neg__ = lambda self: _Symbol(f"(-{self.code})")  # type: ignore[attr-defined]
_Symbol.__pos__ = lambda self: _Symbol(f"(+{self.code})")  # type: ignore[attr-defined]


def _trace(field: Callable, inputs: Sequence[str], params: Mapping[str, str]) -> list[str] | None:
    """Source of each component of ``field`` at symbols ``inputs``, or None when it cannot be traced."""
    try:
        out = field(tuple(_Symbol(v) for v in inputs), {k: _Symbol(v) for k, v in params.items()})
        codes = [_operand(c) for c in out]
    except Exception:  # noqa: BLE001 - anything but arithmetic on its arguments: not traceable
        return None
    return codes if len(codes) == len(inputs) and None not in codes else None


def _source(field: Callable, d: int, param_names: Sequence[str], inline: bool) -> str:
    """A module defining ``steps(f, x, p, h, n)`` and ``samples(f, x, p, h, n, stride)``."""
    x = [f"x{i}" for i in range(d)]
    locals_ = {name: f"p{i}" for i, name in enumerate(param_names)}

    def stage(out: str, inputs: list[str], indent: str) -> list[str]:
        codes = _trace(field, inputs, locals_) if inline else None
        names = ", ".join(f"{out}{i}" for i in range(d))
        if codes is None:
            return [f"{indent}{names}, = f(({', '.join(inputs)},), p)"]
        return [f"{indent}{names}, = ({', '.join(codes)},)"]

    def body(indent: str) -> list[str]:
        lines = stage("a", x, indent)
        for out, previous, factor in (("b", "a", "h2"), ("c", "b", "h2"), ("e", "c", "h")):
            lines.append(f"{indent}{', '.join(f'y{i}' for i in range(d))}, = "
                         f"({', '.join(f'x{i} + {factor} * {previous}{i}' for i in range(d))},)")
            lines += stage(out, [f"y{i}" for i in range(d)], indent)
        final = ", ".join(f"x{i} + h6 * (a{i} + 2.0 * (b{i} + c{i}) + e{i})" for i in range(d))
        lines.append(f"{indent}{', '.join(x)}, = ({final},)")
        return lines

    head = ["    h2, h6 = 0.5 * h, h / 6.0", f"    {', '.join(x)}, = x"]
    head += [f"    {local} = p[{name!r}]" for name, local in locals_.items()] if inline else []
    return "\n".join([
        "def steps(f, x, p, h, n):", *head, "    for _ in range(n):", *body("        "),
        f"    return [{', '.join(x)}]",
        "def samples(f, x, p, h, n, stride):", *head, "    out = []", "    for _ in range(n):",
        "        for _ in range(stride):", *body("            "),
        f"        out.append(({', '.join(x)},))", f"    return out, [{', '.join(x)}]",
    ]) + "\n"


def _compile(source: str) -> tuple[Callable, Callable]:
    namespace: dict = {}
    exec(compile(source, "<rk4 kernel>", "exec"), namespace)  # noqa: S102 - generated from the traced field alone
    return namespace["steps"], namespace["samples"]


@functools.lru_cache(maxsize=None)
def kernels(field: Callable, d: int, param_names: tuple[str, ...]) -> tuple[Steps, Samples, bool]:
    """``steps(x, p, h, n)`` (n RK4 steps), ``samples(x, p, h, n, stride)`` (the state every ``stride``
    steps, n times; and the last state) for ``field`` on d coordinates, and whether the field is inlined.

    The inlined kernel is kept only if it reproduces the calling kernel bit for bit on a test step.
    """
    calling = _compile(_source(field, d, param_names, inline=False))
    same = False
    if _trace(field, [f"x{i}" for i in range(d)], {name: name for name in param_names}) is not None:
        inlined = _compile(_source(field, d, param_names, inline=True))
        probe = [0.5 + 0.25 * i for i in range(d)]
        params = {name: 0.75 + 0.125 * i for i, name in enumerate(param_names)}
        try:
            same = inlined[0](field, probe, params, 0.01, 2) == calling[0](field, probe, params, 0.01, 2)
        except Exception:  # noqa: BLE001 - e.g. a division by zero at the probe: keep the calling kernel
            same = False
    steps, samples = inlined if same else calling
    return functools.partial(steps, field), functools.partial(samples, field), same
