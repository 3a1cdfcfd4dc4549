"""The corpus smoother's choices and defaults, importing nothing (the CLI parser is built from them)."""

from __future__ import annotations

METHODS = ("path", "jointwise")
WEIGHTS = ("none", "nll")
FALLBACKS = ("slerp", "hold")
KINDS = ("cluster", "exact", "library")
DEFAULT_JOINT_THRESHOLD_DEG = 15.0
