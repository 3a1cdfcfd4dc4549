"""Smoothing metrics for `chaoperform analyze`: legality before/after, insertions, -log-likelihood.

For a smoothed record, the variation's own numbers are those `smooth` measured; each baseline (random
shuffle, block shuffle) is smoothed here with the same corpus and settings (the corpus model comes
from the cache), so the table shows how much the chaotic variation already reads like the genre.
-log L is the mean -log P(next state | state) per move (see graph.py; an unseen succession costs
-log 1/(n+1)); "corpus" is the same mean over the corpus's own successions, the reference.
"""

from __future__ import annotations

from typing import Any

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


def smoother_from_record(record: dict, source=None):
    """The Smoother a smoothed record was made with (its corpus model from the cache, else rebuilt), and
    its source Motion (``source``, else loaded from the record's source file)."""
    from chaoperform.corpus.discretise import Cluster, Exact, Library
    from chaoperform.corpus.options import open_model
    from chaoperform.corpus.smoother import Options, Smoother
    from chaoperform.corpus.sources import Genre
    from chaoperform.motion.io import load_motion

    sm = record["smoothing"]
    d = sm["discretisation"]
    if d["kind"] == "exact":
        discretiser = Exact()
    elif d["kind"] == "library":
        discretiser = Library(d["library"])
    else:
        discretiser = Cluster(None if d.get("auto") else d["threshold_deg"], d["k"])
    source = source or load_motion(record["source"]["file"])
    genres = [Genre(g["genre"], g["files"], g["weight"]) for g in sm["corpus"]]
    model, _ = open_model(genres, source, discretiser, sm["step_s"], sm["joint_threshold_deg"], sm["joint_map"],
                          keyframes=record["source"]["keyframe_frames"])
    options = Options(sm["method"], sm["weights"], sm["temperature"], sm["k_paths"], sm["max_bridge"], sm["seed"],
                      sm["fallback"], sm["match_limit_deg"])
    return lambda: Smoother(model, source, record["source"]["keyframe_frames"], options), source


def baseline_metrics(record: dict, sequence: list[int], make_smoother, source) -> dict[str, Any]:
    from chaoperform.corpus.smoothing import smooth_record

    plain = {key: value for key, value in record.items() if key != "smoothing"}
    plain["postures"] = [{"source_index": int(i), "cell": int(i)} for i in sequence]
    settings = {key: value for key, value in record["smoothing"].items() if key not in ("transitions", "metrics")}
    smoothed = smooth_record(plain, make_smoother(), source.skeleton, source.positions is not None, settings)
    return smoothed["smoothing"]["metrics"]


def smoothing_section(record: dict, sequences: dict[str, list]) -> dict[str, dict[str, float]]:
    """analyze's smoothing rows (none for an unsmoothed record)."""
    if "smoothing" not in record:
        return {}
    n = sum(p.get("source_index") is not None for p in record["postures"])
    per_label: dict[str, dict] = {}
    make_smoother = source = None
    for label, sequence in sequences.items():
        if label == "variation":
            per_label[label] = record["smoothing"]["metrics"]
            continue
        if make_smoother is None:
            make_smoother, source = smoother_from_record(record)
        per_label[label] = baseline_metrics(record, [i for i in sequence if i is not None][:n], make_smoother, source)
    return {name: {label: _number(m.get(key)) for label, m in per_label.items()} for name, key in ROWS}


def _number(value: Any) -> float:
    return float("nan") if value is None else float(value)
