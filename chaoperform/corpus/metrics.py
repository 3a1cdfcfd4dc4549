"""Smoothing metrics for `chaoperform analyze`: legality before/after, insertions, -log-likelihood.

For a smoothed record, the variation's own numbers are those `smooth` measured; each baseline (random
shuffle, block shuffle) is smoothed here with the same corpus and settings (the corpus model comes
from the cache), so the table shows how much the chaotic variation already reads like the genre.
-log L is the mean -log P(next state | state) per move (see graph.py; an unseen succession costs
-log 1/(n+1)); "corpus" is the same mean over the corpus's own successions, the reference.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import TYPE_CHECKING, Any

from chaoperform.record import Posture, Record

if TYPE_CHECKING:
    from chaoperform.corpus.smoother import Smoother
    from chaoperform.motion.motion import Motion

ROWS = (
    ("corpus-legal before", "legal_before"),
    ("corpus-legal after", "legal_after"),
    ("left abrupt", "flagged"),
    ("postures inserted", "insertions"),
    ("bridge length, mean", "mean_bridge_length"),
    ("bridge length, max", "max_bridge_length"),
    ("-log L/move before", "nll_before"),
    ("-log L/move after", "nll_after"),
    ("-log L/move corpus", "nll_corpus"),
)


def smoother_from_record(record: Record, source: Motion | None = None) -> tuple[Callable[[], Smoother], Motion]:
    """A maker of the Smoother a smoothed record was made with (its corpus model from the cache, else rebuilt),
    and its source Motion (``source``, else loaded from the record's source file)."""
    from chaoperform.corpus.service import SmoothingSpec, open_smoother
    from chaoperform.corpus.smoother import Smoother
    from chaoperform.motion.io import load_motion

    assert record.smoothing is not None, "a smoothed record"
    settings = record.smoothing.settings
    source = source or load_motion(record.source.file)
    spec = SmoothingSpec.of_record(settings)
    smoother, _ = open_smoother(spec, source, record.source.keyframe_frames, settings.step_s)
    return lambda: Smoother(smoother.model, source, list(record.source.keyframe_frames), spec.options()), source


def baseline_metrics(record: Record, sequence: list[int], make_smoother: Callable[[], Smoother],
                     source: Motion) -> dict[str, Any]:
    from chaoperform.corpus.smoothing import smooth_record

    assert record.smoothing is not None, "a smoothed record"
    plain = replace(record, postures=[Posture(int(i), int(i)) for i in sequence], smoothing=None)
    smoothed = smooth_record(plain, make_smoother(), source.skeleton, source.positions is not None,
                             record.smoothing.settings)
    return smoothed.smoothing.metrics


def smoothing_section(record: Record, sequences: dict[str, list]) -> dict[str, dict[str, float]]:
    """analyze's smoothing rows (none for an unsmoothed record)."""
    if record.smoothing is None:
        return {}
    n = sum(p.is_keyframe for p in record.postures)
    per_label: dict[str, dict] = {}
    make_smoother = source = None
    for label, sequence in sequences.items():
        if label == "variation":
            per_label[label] = record.smoothing.metrics
            continue
        if make_smoother is None:
            make_smoother, source = smoother_from_record(record)
        per_label[label] = baseline_metrics(record, [i for i in sequence if i is not None][:n], make_smoother, source)
    return {name: {label: _number(m.get(key)) for label, m in per_label.items()} for name, key in ROWS}


def _number(value: Any) -> float:
    return float("nan") if value is None else float(value)
