"""The operator console in the browser: live figure view, servo health, cue log and cue controls."""

from chaoperform.console.address import DEFAULT, parse_address
from chaoperform.console.panel import Panel
from chaoperform.console.server import ConsoleInput, ConsoleServer

__all__ = ["DEFAULT", "ConsoleInput", "ConsoleServer", "Panel", "parse_address"]
