"""How far apart in time two figures on the same part move, measured from what their buses received.

The input is each emulated bus's own record (goal writes stamped with the emulator's CLOCK_MONOTONIC, which
all processes of one machine share): no node's log is trusted. For each window in which the figure moves,
the skew is the time shift that best aligns figure b's goal trajectory with figure a's (least mean absolute
angle difference, searched at 1 ms and refined at 0.05 ms); positive means b is late.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np


def goal_frames(record: Path | Iterable[dict], ids: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    """(times (N,), goal ticks (N, n)) of every sync write of all of `ids`' goals in an emulator record."""
    lines = (json.loads(line) for line in Path(record).read_text().splitlines()) if isinstance(record, Path) else record
    times, rows = [], []
    for r in lines:
        writes = [w for w in r.get("writes", []) if w.get("register") == "Goal_Position"]
        if r.get("instruction") == "SYNC_WRITE" and len(writes) == len(ids):
            by_id = {w["id"]: w["value"] for w in writes}
            times.append(r["t"])
            rows.append([by_id[i] for i in ids])
    return np.array(times, dtype=float), np.array(rows, dtype=float).reshape(-1, len(ids))


def _interp(times: np.ndarray, values: np.ndarray, at: np.ndarray) -> np.ndarray:
    return np.stack([np.interp(at, times, values[:, j]) for j in range(values.shape[1])], axis=-1)


def skews(a: tuple[np.ndarray, np.ndarray], b: tuple[np.ndarray, np.ndarray], *, window: float = 1.0,
          max_shift: float = 0.05, min_motion: float = 0.05, span: tuple[float, float] | None = None) -> np.ndarray:
    """Skew (s) of trajectory b behind a, one per window of `window` s where a moves by > min_motion (rad or
    ticks, as given) on some joint; `span` limits the windows to (start, end) in record time."""
    (ta, qa), (tb, qb) = a, b
    lo, hi = max(ta[0], tb[0]) + max_shift, min(ta[-1], tb[-1]) - max_shift
    if span is not None:
        lo, hi = max(lo, span[0]), min(hi, span[1])
    out = []
    coarse = np.arange(-max_shift, max_shift + 1e-12, 1e-3)
    for start in np.arange(lo, hi - window, window):
        grid = np.arange(start, start + window, 1e-3)
        ref = _interp(ta, qa, grid)
        if np.ptp(ref, axis=0).max() < min_motion:
            continue
        def error(shifts: np.ndarray) -> np.ndarray:
            return np.array([np.abs(_interp(tb, qb, grid + s) - ref).mean() for s in shifts])
        best = coarse[int(np.argmin(error(coarse)))]
        fine = np.arange(best - 1e-3, best + 1e-3 + 1e-12, 5e-5)
        out.append(fine[int(np.argmin(error(fine)))])
    return np.array(out)
