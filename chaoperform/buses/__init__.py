"""Servo buses: the protocol (base.py), back ends (dynamixel/, feetech/, sim, record) and emulators.

`open_bus(kind, figure, port=None, baud=None, **options)` builds the back end a figure names (or `kind`),
opens it and returns it; use it as a context manager to close it again.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from chaoperform.buses.base import Bus
from chaoperform.errors import InputError


def _dynamixel(figure: Any, port: str, baud: int, options: dict[str, Any]) -> Bus:
    from chaoperform.buses.dynamixel import DynamixelBus

    if figure is not None:
        options.setdefault("protocol", figure.bus.protocol)
        options.setdefault("models_by_id", {s.id: s.model for s in figure.servos})
    return DynamixelBus(port, baud, **options)


# kind -> builder(figure, port, baud, options); other back ends register here.
BUILDERS: dict[str, Callable[[Any, str, int, dict[str, Any]], Bus]] = {"dynamixel": _dynamixel}
DEFAULT_BAUD = 1_000_000


def open_bus(kind: str | None, figure: Any, port: str | None = None, baud: int | None = None,
             **options: Any) -> Bus:
    """The opened bus for `figure` (a chaoperform.figure.definition.Figure, or None with explicit kind and port).

    kind None = the figure's bus kind; port and baud default to the figure's. Options go to the back end
    (e.g. timeout_ms, retries)."""
    kind = kind or (figure.bus.kind if figure is not None else None)
    if kind not in BUILDERS:
        raise InputError("bus", "kind", f"unknown bus {kind!r}; choose from {', '.join(sorted(BUILDERS))}")
    port = port or (figure.bus.port if figure is not None else "")
    if not port and kind != "sim":
        raise InputError("bus", "port", "no serial port given: pass --port (e.g. /dev/ttyUSB0)")
    baud = baud or (figure.bus.baud if figure is not None else DEFAULT_BAUD)
    bus = BUILDERS[kind](figure, port, baud, dict(options))
    bus.open()
    return bus
