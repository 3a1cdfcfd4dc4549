"""List the shows a bare name reaches: those in ./shows, in the user directory, and the bundled ones.

`chaoperform perform NAME` performs the first of these with that name.

Example:
  chaoperform shows
"""

from __future__ import annotations

import argparse

from chaoperform.resources import Found, Kind, peek, print_listing, table


def describe(found: Found) -> str:
    """The show's title and figure (or figures, for an ensemble), read from its TOML (not validated here)."""
    data = peek(found)
    if data is None:
        return "(unreadable)"
    title = table(data, "show").get("title", found.name)
    figures = data.get("figure")
    if isinstance(figures, list):
        return f"{title} (ensemble of {len(figures)} figures)"
    return f"{title} (figure {table(data, 'show').get('figure', 'marionette')})"


def configure(parser: argparse.ArgumentParser) -> None:
    """No options."""


def run(args: argparse.Namespace) -> int:
    return print_listing(Kind.SHOW, describe)
