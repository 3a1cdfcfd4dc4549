"""List the figures a bare name reaches: those in ./robots, in the user directory, and the bundled ones.

A name is looked up in that order, so a figure of yours in ./robots (or in $CHAOPERFORM_HOME/robots)
shadows a bundled one of the same name. `chaoperform init DIR` copies one to start from.

Example:
  chaoperform figures
"""

from __future__ import annotations

import argparse

from chaoperform.resources import Found, Kind, peek, print_listing, table


def describe(found: Found) -> str:
    """The figure's own description and bus, read from its TOML (no model is compiled)."""
    data = peek(found)
    if data is None:
        return "(unreadable)"
    return f"{len(data.get('servo', []))} servos, {table(data, 'bus').get('kind', '?')}: {data.get('description', '')}"


def configure(parser: argparse.ArgumentParser) -> None:
    """No options."""


def run(args: argparse.Namespace) -> int:
    return print_listing(Kind.FIGURE, describe)
