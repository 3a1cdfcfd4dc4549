"""List the shows a bare name reaches: those in ./shows, in the user directory, and the bundled ones.

`chaoperform perform NAME` performs the first of these with that name.

Example:
  chaoperform shows
"""

from __future__ import annotations

import argparse
import tomllib

from chaoperform.resources import Found, Kind, print_listing


def describe(found: Found) -> str:
    """The show's title and figure, read from its TOML (the show is not validated here)."""
    try:
        data = tomllib.loads(found.path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return "(unreadable)"
    show = data.get("show", {}) if isinstance(data.get("show"), dict) else {}
    return f"{show.get('title', found.name)} (figure {show.get('figure', 'marionette')})"


def configure(parser: argparse.ArgumentParser) -> None:
    """No options."""


def run(args: argparse.Namespace) -> int:
    return print_listing(Kind.SHOW, describe)
