"""The variation record (JSON, format ``chaoperform.variation/1``): build, save, load with validation.

A record names its source piece and keyframes, every parameter needed to recompute the variation,
and one entry per output posture: ``{"source_index": i, "cell": i}`` for keyframe i of the source,
or an inserted corpus posture ``{"source_index": null, "inserted": true, "corpus": {...}, ...}``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from chaoperform.chaos.integrate import Sampling
from chaoperform.chaos.partition import AttractorPartition
from chaoperform.chaos.systems.base import get_system
from chaoperform.errors import InputError

FORMAT = "chaoperform.variation/1"
PARAMETERS = ("system", "system_params", "x0", "perturbation", "x0_variation", "skip", "step", "transient",
              "length", "seed", "faithful_for", "lyapunov")
OPTIONAL_PARAMETERS = ("faithful_achieved",)  # absent from records of earlier versions
METHODS = ("path", "jointwise", "slerp", "hold")
STATUSES = ("pending", "approved", "discarded", "replaced")


def build_record(source: Mapping[str, Any], parameters: Mapping[str, Any], indices: Sequence[int],
                 resemblance: Mapping[str, float] | None = None) -> dict:
    """A record from its ``source`` block, ``parameters`` block, the emitted keyframe indices and, optionally,
    how much of the original they keep (chaoperform.chaos.metrics.kept_of_original)."""
    record = {
        "format": FORMAT,
        "source": dict(source),
        "parameters": {key: parameters[key] for key in (*PARAMETERS, *OPTIONAL_PARAMETERS) if key in parameters},
        "postures": [{"source_index": i, "cell": i} for i in np.asarray(indices, dtype=np.int64).tolist()],
    }
    if resemblance is not None:
        record["resemblance"] = dict(resemblance)
    return record


def _layout(value: Any, pad: str = "") -> str:
    """JSON for people and fast to write: objects one member a line, lists of numbers on one line, lists of
    objects one item a line, everything below that compact."""
    inner = pad + " "
    if isinstance(value, dict) and value:
        members = (f"{inner}{json.dumps(str(k))}: {_layout(v, inner)}" for k, v in value.items())
        return "{\n" + ",\n".join(members) + f"\n{pad}}}"
    if isinstance(value, list) and value and isinstance(value[0], (dict, list)):
        return "[\n" + ",\n".join(inner + json.dumps(v) for v in value) + f"\n{pad}]"
    return json.dumps(value)


def save_record(record: Mapping[str, Any], path: str | Path) -> None:
    """Write ``record`` as JSON laid out by ``_layout`` (floats round-trip exactly)."""
    Path(path).write_text(_layout(dict(record)) + "\n", encoding="utf-8")


def load_record(path: str | Path) -> dict:
    """Read and validate a record; an InputError names the file and the offending field."""
    try:
        record = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(path, None, "no such file; give a record written by `chaoperform vary --out`") from None
    except (OSError, UnicodeDecodeError) as err:
        raise InputError(path, None, f"cannot read: {err}") from None
    except json.JSONDecodeError as err:
        raise InputError(path, f"line {err.lineno}", f"not JSON: {err.msg}") from None
    validate_record(record, str(path))
    return record


def _require(ok: bool, source: str, field: str, message: str) -> None:
    if not ok:
        raise InputError(source, field, message)


def _index(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


def _number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def validate_record(record: Any, source: str) -> None:
    """Check the structure the rest of chaoperform relies on."""
    _require(isinstance(record, dict), source, "(top level)", "must be a JSON object")
    _require(record.get("format") == FORMAT, source, "format", f"must be {FORMAT!r}, got {record.get('format')!r}")
    src = record.get("source")
    _require(isinstance(src, dict), source, "source", "missing or not an object")
    _require(isinstance(src.get("file"), str), source, "source.file", "must be the source piece's path")
    frames = src.get("keyframe_frames")
    _require(isinstance(frames, list) and len(frames) >= 2 and all(_index(f) for f in frames),
             source, "source.keyframe_frames", "must list at least 2 frame indices (integers >= 0)")
    _require(_number(src.get("frame_time")) and src["frame_time"] > 0, source, "source.frame_time",
             "must be a positive number of seconds")
    params = record.get("parameters")
    _require(isinstance(params, dict), source, "parameters", "missing or not an object")
    for key in PARAMETERS:
        _require(key in params, source, f"parameters.{key}", "missing")
    _require(_index(params.get("faithful_achieved", 0)), source, "parameters.faithful_achieved",
             "must be a number of keyframes (an integer >= 0)")
    postures = record.get("postures")
    _require(isinstance(postures, list) and postures, source, "postures", "must be a non-empty list")
    for i, entry in enumerate(postures):
        _validate_posture(entry, len(frames), source, f"postures[{i}]")


def _validate_posture(entry: Any, n: int, source: str, where: str) -> None:
    _require(isinstance(entry, dict), source, where, "must be an object")
    index = entry.get("source_index")
    if index is None:
        _require(entry.get("inserted") is True, source, f"{where}.inserted",
                 "a posture without source_index must be an inserted one (inserted: true)")
        corpus = entry.get("corpus")
        _require(isinstance(entry.get("joints"), dict) or (isinstance(corpus, dict)
                 and isinstance(corpus.get("file"), str) and _index(corpus.get("frame"))),
                 source, f"{where}.corpus", "must be {file, frame} (or per-joint sources under joints)")
        _require(entry.get("method") in METHODS, source, f"{where}.method", f"must be one of {', '.join(METHODS)}")
        _require(entry.get("status") in STATUSES, source, f"{where}.status",
                 f"must be one of {', '.join(STATUSES)}")
    else:
        _require(_index(index) and index < n, source,
                 f"{where}.source_index", f"must be a keyframe index 0..{n - 1} or null, got {index!r}")


def source_indices(record: Mapping[str, Any]) -> list[int | None]:
    """The keyframe index of every output posture (None for an inserted one)."""
    return [p["source_index"] for p in record["postures"]]


def partition_from_record(record: Mapping[str, Any]) -> AttractorPartition:
    """Recompute the attractor partition a record was made on."""
    p = record["parameters"]
    sampling = Sampling(get_system(p["system"]), p["system_params"], p["step"], p["transient"], p["skip"])
    return AttractorPartition(len(record["source"]["keyframe_frames"]), sampling, np.array(p["x0"], dtype=float))
