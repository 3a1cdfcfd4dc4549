"""Largest Lyapunov exponents kept on disk (``lyapunov.json`` in the cache folder), so `vary` does not
re-estimate one on every run.

An entry's key is the sha256 of everything the estimate depends on: the system's name, dimension,
x0, parameters, the field's code (module, name, bytecode and constants), the step and the estimate's
own settings. A field without Python bytecode (a builtin, a partial) is not cached. An unreadable or
corrupt file is ignored and rewritten; a cache folder that cannot be written leaves the estimate
uncached, never an error.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from collections.abc import Callable, Mapping

from chaoperform.cachedir import cache_dir
from chaoperform.chaos.systems.base import System

FILE = "lyapunov.json"


def estimate_key(system: System, params: Mapping[str, float], settings: tuple) -> str | None:
    """The sha256 naming an estimate, or None when the field's code cannot be fingerprinted."""
    code = getattr(system.field, "__code__", None)
    if code is None:
        return None
    identity = [system.name, system.dimension, list(system.x0), sorted(params.items()), list(settings),
                system.field.__module__, system.field.__qualname__, code.co_code.hex(), repr(code.co_consts)]
    return hashlib.sha256(json.dumps(identity).encode()).hexdigest()


def _entries() -> dict[str, float]:
    try:
        data = json.loads((cache_dir() / FILE).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return {k: v for k, v in data.items() if isinstance(v, float) and math.isfinite(v)} if isinstance(data, dict) else {}


def cached(key: str | None, compute: Callable[[], float]) -> float:
    """The stored value for ``key``, else ``compute()`` (stored when possible)."""
    if key is None:
        return compute()
    entries = _entries()
    if key in entries:
        return entries[key]
    value = compute()
    entries[key] = value
    path = cache_dir() / FILE
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".tmp{os.getpid()}")
        tmp.write_text(json.dumps(entries), encoding="utf-8")
        tmp.replace(path)
    except OSError:
        pass  # a read-only cache folder: the estimate is simply made again next time
    return value
