"""User-facing input errors: one line naming the file and field, exit code 2."""

from __future__ import annotations

import re
from pathlib import Path

_CONTROL = re.compile(r"[\x00-\x1f\x7f\u2028\u2029]")


class InputError(Exception):
    """Bad user input (a file, a field, an option). The CLI prints it as one line and exits 2."""

    def __init__(self, source: str | Path, field: str | None, message: str) -> None:
        self.source = str(source)
        self.field = field
        self.message = message
        where = self.source if field is None else f"{self.source}: {field}"
        super().__init__(one_line(f"{where}: {message}"))


def one_line(text: str) -> str:
    """``text`` with line breaks and other control characters escaped (a key may hold a newline)."""
    return _CONTROL.sub(lambda m: repr(m.group())[1:-1], text)
