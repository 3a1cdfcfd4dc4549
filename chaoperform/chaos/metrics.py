"""Resemblance of a variation to the original piece (keyframes 0..N-1 in order).

Entries of a sequence are keyframe indices; ``None`` (an inserted corpus posture) matches nothing.
- n-gram preservation: fraction of the sequence's n consecutive entries that occur consecutively in the piece.
- same position: fraction of positions t < min(len, N) showing keyframe t (Dabby's tracking).
- preserved runs: the sequence cut wherever a transition is not one of the piece's; mean and longest length.
- coverage: distinct keyframes shown / N.
- first divergence: the first position t whose entry is not keyframe t (the length if there is none).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

MetricTable = dict[str, dict[str, float]]  # metric name -> sequence label -> value


def _codes(sequence: Sequence[int | None]) -> np.ndarray:
    return np.array([-1 if s is None else int(s) for s in sequence], dtype=np.int64)


def _preserved(codes: np.ndarray, order: int) -> np.ndarray:
    """For each window of ``order`` entries: does it step through the piece one keyframe at a time?"""
    if len(codes) < order:
        return np.zeros(0, dtype=bool)
    ok = np.ones(len(codes) - order + 1, dtype=bool)
    for j in range(order):
        ok &= codes[j:len(codes) - order + 1 + j] >= 0
    for j in range(1, order):
        ok &= codes[j:len(codes) - order + 1 + j] == codes[j - 1:len(codes) - order + j] + 1
    return ok


def resemblance(sequence: Sequence[int | None], n: int) -> dict[str, float]:
    """The resemblance metrics of one sequence against the piece of ``n`` keyframes."""
    codes = _codes(sequence)
    kept = _preserved(codes, 2)
    head = min(len(codes), n)
    cuts = np.flatnonzero(~kept)
    runs = np.diff(np.concatenate([[0], cuts + 1, [len(codes)]])) if len(codes) else np.zeros(1)
    return {
        "2-gram": float(kept.mean()) if kept.size else 0.0,
        "3-gram": float(_preserved(codes, 3).mean()) if len(codes) >= 3 else 0.0,
        "same position": float((codes[:head] == np.arange(head)).mean()) if head else 0.0,
        "mean run": float(runs.mean()),
        "longest run": float(runs.max()),
        "coverage": len(set(codes[codes >= 0].tolist())) / n,
    }


def first_divergence(sequence: Sequence[int | None]) -> int:
    """The first position t whose entry is not keyframe t (``len(sequence)`` when it plays 0, 1, 2, ... throughout)."""
    codes = _codes(sequence)
    differ = np.flatnonzero(codes != np.arange(len(codes)))
    return int(differ[0]) if len(differ) else len(codes)


def kept_of_original(sequence: Sequence[int | None], n: int) -> dict[str, float]:
    """How much of the original a variation keeps, as `vary` prints and records it next to every variation."""
    m = resemblance(sequence, n)
    return {"first_divergence": first_divergence(sequence), "same_position": m["same position"],
            "2-gram": m["2-gram"], "longest_run": int(m["longest run"])}


def compare(sequences: Mapping[str, Sequence[int | None]], n: int) -> MetricTable:
    """Resemblance metrics of several labelled sequences side by side."""
    per_label = {label: resemblance(seq, n) for label, seq in sequences.items()}
    names = next(iter(per_label.values())).keys() if per_label else []
    return {name: {label: values[name] for label, values in per_label.items()} for name in names}
