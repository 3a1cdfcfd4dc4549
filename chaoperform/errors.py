"""User-facing input errors: one line naming the file and field, exit code 2."""

from __future__ import annotations

from pathlib import Path


class InputError(Exception):
    """Bad user input (a file, a field, an option). The CLI prints it as one line and exits 2."""

    def __init__(self, source: str | Path, field: str | None, message: str) -> None:
        self.source = str(source)
        self.field = field
        self.message = message
        where = self.source if field is None else f"{self.source}: {field}"
        super().__init__(f"{where}: {message}")
