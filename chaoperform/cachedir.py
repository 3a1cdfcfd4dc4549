"""Where chaoperform keeps its caches: $CHAOPERFORM_CACHE, else ~/.cache/chaoperform."""

from __future__ import annotations

import os
from pathlib import Path


def cache_dir() -> Path:
    """The cache folder (not created here)."""
    env = os.environ.get("CHAOPERFORM_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "chaoperform"
