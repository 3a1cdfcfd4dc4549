"""Cues: what an operator asks for, and the board every input (OSC, MIDI, keys, signals) posts them to.

Inputs only post; the control loop drains the board at a tick boundary and decides. A stop is latching:
`request_stop` sets an event the loop checks every tick, and only a deliberate `rearm` clears it.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Protocol

# name -> kind of value it takes: None (a trigger), "number" or "word"
CUE_VALUES: dict[str, str | None] = {
    "tempo": "number", "hold": None, "freeze": None, "resume": None, "perturb": "number",
    "system": "word", "original": None, "piece": "word", "stop": None, "rearm": None,
}
# Cues the variation stream (the look-ahead producer) carries out; the rest act on the planner or runtime.
STREAM_CUES = ("perturb", "system", "original", "piece")


@dataclass(frozen=True)
class Cue:
    name: str
    value: float | str | None = None
    source: str = ""
    time: float = field(default_factory=time.perf_counter)

    def describe(self) -> str:
        value = "" if self.value is None else f" {self.value:g}" if isinstance(self.value, float) else f" {self.value}"
        return f"{self.name}{value}"


def make_cue(name: str, value: object, source: str) -> Cue | None:
    """A validated cue, or None when the value does not fit (a bad OSC argument never stops a show)."""
    kind = CUE_VALUES.get(name)
    if name not in CUE_VALUES:
        return None
    if kind is None:
        return Cue(name, None, source)
    if kind == "word":
        return Cue(name, value.strip(), source) if isinstance(value, str) and value.strip() else None
    if value is None:
        return Cue(name, None, source) if name == "perturb" else None
    try:
        number = float(value)
    except (TypeError, ValueError):
        return None
    if not math.isfinite(number) or (name == "tempo" and number <= 0):
        return None
    return Cue(name, number, source)


class CueBoard:
    """Thread-safe mailbox of cues plus the latching stop request."""

    def __init__(self) -> None:
        self._cues: deque[Cue] = deque()
        self._stop = threading.Event()
        self.stop_cue: Cue | None = None

    def post(self, cue: Cue | None) -> None:
        if cue is None:
            return
        if cue.name == "stop":
            self.request_stop(cue)
        else:
            self._cues.append(cue)

    def request_stop(self, cue: Cue) -> None:
        """Latch a stop (safe to call from a signal handler: it only sets an event and appends)."""
        if not self._stop.is_set():
            self.stop_cue = cue
            self._stop.set()
        self._cues.append(cue)

    @property
    def stop_requested(self) -> bool:
        return self._stop.is_set()

    def rearm(self) -> None:
        """Clear the latched stop (the runtime calls this when it accepts a rearm cue)."""
        self.stop_cue = None
        self._stop.clear()

    def drain(self) -> list[Cue]:
        out = []
        while self._cues:
            out.append(self._cues.popleft())
        return out

    def wait_stop(self, timeout: float) -> bool:
        return self._stop.wait(timeout)


class CueInput(Protocol):
    """One source of cues (OSC server, MIDI port, keyboard): started and closed by the runtime."""

    description: str

    def start(self) -> None: ...

    def close(self) -> None: ...
