"""List the figures a bare name reaches: those in ./robots, in the user directory, and the bundled ones.

A name is looked up in that order, so a figure of yours in ./robots (or in $CHAOPERFORM_HOME/robots)
shadows a bundled one of the same name. `chaoperform init DIR` copies one to start from.

Example:
  chaoperform figures
"""

from __future__ import annotations

import argparse
import tomllib

from chaoperform.resources import Found, Kind, print_listing


def describe(found: Found) -> str:
    """The figure's own description and bus, read from its TOML (no model is compiled)."""
    try:
        data = tomllib.loads(found.path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return "(unreadable)"
    bus = data.get("bus", {}) if isinstance(data.get("bus"), dict) else {}
    return f"{len(data.get('servo', []))} servos, {bus.get('kind', '?')}: {data.get('description', '')}"


def configure(parser: argparse.ArgumentParser) -> None:
    """No options."""


def run(args: argparse.Namespace) -> int:
    return print_listing(Kind.FIGURE, describe)
