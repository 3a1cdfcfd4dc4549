"""The documented range of every size, count, rate and time a user gives, one rule for CLI and files.

A CLI option uses ``Bound.option`` as its argparse type; a show or figure file checks the same Bound on
its key. Upper bounds keep every command finite: a count past them would take hours or all memory.
docs/input-validation.md lists them.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass


def finite_number(value: object) -> bool:
    """An int or float (not a bool) that is a finite double (a 400-digit integer is not)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


@dataclass(frozen=True)
class Bound:
    """A closed (or, with ``open_lo``, half-open) interval of finite numbers, optionally integers."""

    lo: float
    hi: float
    integer: bool = False
    open_lo: bool = False
    unit: str = ""

    def describe(self) -> str:
        kind = "an integer" if self.integer else "a number"
        low = f"> {self.lo:g}" if self.open_lo else f">= {self.lo:g}"
        return f"{kind} {low} and <= {self.hi:g}" + (f" {self.unit}" if self.unit else "")

    def problem(self, value: object) -> str | None:
        """Why ``value`` (a number from a file) is refused, or None when it is in range."""
        if self.integer and not isinstance(value, int) or not finite_number(value) \
                or value < self.lo or value > self.hi or (self.open_lo and value == self.lo):
            return f"must be {self.describe()}, got {str(value)[:40]}"
        return None

    def option(self, text: str) -> int | float:
        """argparse type: parse and check a CLI value (argparse names the option in its one-line error)."""
        try:
            value: int | float = int(text) if self.integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r}: give {self.describe()}") from None
        problem = self.problem(value)
        if problem is not None:
            raise argparse.ArgumentTypeError(f"{text!r}: give {self.describe()}")
        return value


# Live control and offline performance (show [control], check/preview --rate).
CONTROL_RATE = Bound(10.0, 1000.0, unit="Hz")
# Keyframes per minute or beats per minute (show [tempo], check/preview --tempo).
TEMPO = Bound(0.1, 12_000.0, unit="per minute")
# Seconds of a show; longer runs are "endless" (show.duration, perform --duration).
DURATION = Bound(0.0, 86_400.0, open_lo=True, unit="s")
# Offline check/preview: setpoints planned (duration x rate), about an hour at 100 Hz.
MAX_SETPOINTS = 360_000
# Seconds per frame of a piece (.poses.json frame_time, BVH Frame Time): 10 kHz capture to an hour a posture.
FRAME_TIME = Bound(0.0001, 3600.0, unit="s")
# Rate of key postures picked from a capture (--keyframes HZ, pieces.NAME.keyframes).
KEYFRAME_RATE = Bound(0.0, 1000.0, open_lo=True, unit="Hz")
# The chaotic sampling (vary options, show [variation]).
STEP = Bound(0.0, 1.0, open_lo=True)
TRANSIENT = Bound(0, 10_000_000, integer=True, unit="RK4 steps")
SKIP = Bound(0, 10_000, integer=True, unit="RK4 steps")
LENGTH = Bound(1, 1_000_000, integer=True, unit="postures")
FAITHFUL_FOR = Bound(0.0, 1_000_000.0, open_lo=True, unit="keyframes")
SEED = Bound(0, 2**32 - 1, integer=True)
# RK4 steps one command may integrate in all (transient + (keyframes + length) x (skip + 1)): about a minute.
MAX_RK4_STEPS = 50_000_000
# Networking and buses.
PORT = Bound(0, 65535, integer=True)
BAUD = Bound(1200, 4_500_000, integer=True, unit="baud")
SERVO_ID = Bound(0, 252, integer=True)
# Servo safety (figure [safety] and per-servo limits, show [safety]).
STALE_TIMEOUT = Bound(0.01, 10.0, unit="s")
REARM_WINDOW = Bound(0.0, 3600.0, unit="s")
TEMPERATURE = Bound(0.0, 150.0, open_lo=True, unit="°C")
LOAD = Bound(0.0, 2.0, open_lo=True, unit="of stall torque")
MAX_SPEED = Bound(0.0, 100.0, open_lo=True, unit="rad/s")
MAX_ACCEL = Bound(0.0, 10_000.0, open_lo=True, unit="rad/s^2")
# Listing and rendering.
LISTED = Bound(0, 100_000, integer=True)
PIXELS = Bound(16, 4096, integer=True, unit="px")
FPS = Bound(1.0, 240.0, unit="frames/s")
