"""The chaotic system chosen by the phrase length wanted: the system whose measured phrases are nearest.

The phrase length a choreographer hears is the mean run of postures played in the original's order
after the variation's first divergence. ``python -m bench.systems`` measures it for the default
variation of every bundled and shared take (docs/variations.md, 31 takes × keyframe rates): Lorenz 2.4
keyframes, Rössler 5.8. ``system_for_phrase`` picks, among the systems on offer that have a measurement,
the one whose measured mean run is nearest the length asked, by ratio (so 3.7 keyframes, the geometric
mean of 2.4 and 5.8, is the boundary); "short" is the shortest measured, "long" the longest.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from types import MappingProxyType

from chaoperform.errors import InputError

MEASURED_RUN = MappingProxyType({"lorenz": 2.4, "rossler": 5.8})  # keyframes, bench.systems, all 31 takes
WORDS = ("short", "long")

Phrase = float | str  # a length in keyframes, or "short" / "long"


def parse_phrase(value: object, source: str, field: str | None = None) -> Phrase:
    """A phrase length: "short", "long" or a number of keyframes >= 1 (from a CLI option or a show key)."""
    if isinstance(value, str) and value.strip().lower() in WORDS:
        return value.strip().lower()
    try:
        length = float(value) if not isinstance(value, bool) else math.nan
    except (TypeError, ValueError):
        length = math.nan
    if not (math.isfinite(length) and length >= 1):
        raise InputError(source, field, f"give short, long or a phrase length in keyframes >= 1, got {value!r}")
    return length


def system_for_phrase(phrase: Phrase, offered: Iterable[str], source: str = "--phrase-length",
                      field: str | None = None) -> str:
    """The name, among ``offered``, of the system whose measured mean run is nearest ``phrase``."""
    measured = {name: MEASURED_RUN[name] for name in offered if name in MEASURED_RUN}
    if not measured:
        raise InputError(source, field, f"no system on offer has a measured phrase length; measured: "
                         f"{', '.join(f'{n} {r:g}' for n, r in MEASURED_RUN.items())}")
    if phrase == "short":
        return min(measured, key=measured.__getitem__)
    if phrase == "long":
        return max(measured, key=measured.__getitem__)
    return min(measured, key=lambda name: abs(math.log(measured[name] / float(phrase))))
