"""Reading the project's JSON-lines logs (show logs, bus logs): one object per line, flushed line by line,
so a crash can cut only the last line, which is then dropped; anything else malformed is an InputError."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from chaoperform.errors import InputError


def read_objects(path: str | Path, missing: str = "file not found") -> Iterator[tuple[int, dict[str, Any]]]:
    """(line number, object) for every non-blank line; `missing` is the message for an absent file."""
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except FileNotFoundError:
        raise InputError(path, None, missing) from None
    except (OSError, UnicodeDecodeError) as err:
        raise InputError(path, None, f"cannot read: {err}") from None
    for number, text in enumerate(lines, 1):
        if not text.strip():
            continue
        try:
            item = json.loads(text)
        except json.JSONDecodeError as err:
            if number == len(lines):  # a line cut short by a crash: everything before it is good
                return
            raise InputError(path, f"line {number}", f"not JSON ({err.msg})") from None
        if not isinstance(item, dict):
            raise InputError(path, f"line {number}", "each line must be a JSON object")
        yield number, item
