"""The variation record (JSON, format ``chaoperform.variation/1``) as types: load with validation, save, play.

A record names its source piece and keyframes (``Source``), every parameter needed to recompute the
variation (``Parameters``) and one ``Posture`` per output posture: keyframe ``source_index`` of the source,
or an inserted corpus posture (``source_index`` None) with its provenance, a whole ``corpus`` frame or
per-joint sources (``joints``). Smoothing adds the ``Smoothing`` block, editing the ``edits`` log, the
``undo`` stack and the ``clipboard``. It sits beside chaos/ and corpus/ because both stages write it.
The schema is documented in docs/formats.md; ``load`` names the file and the field of any error.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from chaoperform.chaos.integrate import Sampling
from chaoperform.chaos.partition import AttractorPartition
from chaoperform.chaos.systems.base import get_system
from chaoperform.errors import InputError
from chaoperform.outputs import Outputs

FORMAT = "chaoperform.variation/1"
METHODS = ("path", "jointwise", "slerp", "hold")
STATUSES = ("pending", "approved", "discarded", "replaced")

Json = dict[str, Any]


# --- the record's parts ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Source:
    """The source piece: its file (as given), keyframe spec, keyframe frames and frame time (s)."""

    file: str
    keyframe_frames: list[int]
    frame_time: float
    keyframes: str | None = None

    @property
    def period_s(self) -> float:
        """The keyframe period in seconds: the median keyframe spacing."""
        return float(np.median(np.diff(self.keyframe_frames))) * self.frame_time

    def path(self, record_path: str | Path) -> Path:
        """The source file, resolved as every path in a record is (see ``resolve``)."""
        return resolve(self.file, record_path, "source.file")


@dataclass(frozen=True)
class Parameters:
    """Everything that recomputes the variation: system, sampling, start points and perturbation."""

    system: str
    system_params: dict[str, float]
    x0: list[float]
    perturbation: float | list[float]
    x0_variation: list[float]
    skip: int
    step: float
    transient: int
    length: int
    seed: int
    faithful_for: float | None
    lyapunov: float | None  # λ estimate (1/time unit); None when not estimated
    faithful_achieved: int | None = None  # absent from records of earlier versions

    def partition(self, n: int) -> AttractorPartition:
        """The attractor partition of ``n`` keyframes the variation was made on."""
        sampling = Sampling(get_system(self.system), self.system_params, self.step, self.transient, self.skip)
        return AttractorPartition(n, sampling, np.array(self.x0, dtype=float))


@dataclass(frozen=True)
class CorpusFrame:
    """One frame of a corpus file (path as given)."""

    file: str
    frame: int


@dataclass(frozen=True)
class Abrupt:
    """A transition the smoother could not bridge: why, and what was done instead (slerp or hold)."""

    reason: str
    fallback: str | None


@dataclass
class Posture:
    """One output posture: keyframe ``source_index`` (``cell``: the attractor cell it came from), or an
    inserted corpus posture with ``corpus`` (or per-joint ``joints`` sources and the ``nearest`` whole frame),
    ``method``, ``status`` and the placed ``posture`` (root, rotations, translations by joint name)."""

    source_index: int | None
    cell: int | None = None
    inserted: bool = False
    corpus: CorpusFrame | None = None
    method: str | None = None
    status: str | None = None
    transition: int | None = None
    state: int | None = None
    nearest: Json | None = None
    synthesised: bool | None = None
    joints: dict[str, Json] | None = None
    posture: Json | None = None
    abrupt: Abrupt | None = None
    fixed: bool = False
    replaced: Json | None = None

    @property
    def is_keyframe(self) -> bool:
        return self.source_index is not None

    @property
    def played(self) -> bool:
        """Whether a performance plays it (discarded postures stay in the record, unplayed)."""
        return self.status != "discarded"

    @property
    def holds(self) -> bool:
        """Whether the move into it holds the previous posture for half a beat (an unbridged "hold" fallback)."""
        return self.abrupt is not None and self.abrupt.fallback == "hold"

    @property
    def origin(self) -> CorpusFrame | None:
        """The corpus frame it came from (the nearest whole frame for a joint-wise posture)."""
        if self.corpus is not None or self.nearest is None:
            return self.corpus
        return CorpusFrame(self.nearest["file"], self.nearest["frame"])


@dataclass(frozen=True)
class GenreRef:
    """A corpus genre as recorded: name, mixing weight and files (paths as given)."""

    genre: str
    weight: float
    files: list[str]


@dataclass(frozen=True)
class Transition:
    """One transition of the unsmoothed variation, as judged and bridged."""

    start: int  # JSON "from"
    to: int
    legal: bool
    reason: str | None
    inserted: int
    resolved: bool
    unresolved: str | None
    fallback: str | None
    cost: float | None
    log_likelihood: float | None


@dataclass(frozen=True)
class SmoothingSettings:
    """How a record was smoothed: corpus, smoother options, discretisation and what was built from them."""

    corpus: list[GenreRef]
    joint_map: str | None
    method: str
    weights: str
    temperature: float
    k_paths: int
    seed: int
    max_bridge: int
    fallback: str
    match_limit_deg: float
    discretisation: Json
    calibration: Json
    joint_threshold_deg: float
    step_s: float
    corpus_frames: int
    graph: Json
    cached: bool


@dataclass
class Smoothing:
    """The smoothing block: settings, one ``Transition`` per original transition, and the metrics."""

    settings: SmoothingSettings
    transitions: list[Transition]
    metrics: dict[str, float | int | None]


@dataclass(frozen=True)
class Edit:
    """One logged edit: verb, arguments, UTC time (ISO 8601), postures after it; ``undone`` once undone."""

    verb: str
    args: list[str]
    time: str
    postures: int
    undone: bool = False


@dataclass
class Snapshot:
    """The state before an edit, which ``undo`` restores."""

    postures: list[Posture]
    clipboard: list[Posture]


@dataclass
class Record:
    """A variation record; ``postures`` in performance order, discarded ones included."""

    source: Source
    parameters: Parameters
    postures: list[Posture]
    resemblance: dict[str, float] | None = None
    smoothing: Smoothing | None = None
    edits: list[Edit] = field(default_factory=list)
    undo: list[Snapshot] = field(default_factory=list)
    clipboard: list[Posture] = field(default_factory=list)

    @classmethod
    def of_variation(cls, source: Source, parameters: Parameters, indices: Sequence[int],
                     resemblance: dict[str, float] | None = None) -> Record:
        """A record of keyframe ``indices`` (and how much of the original they keep, chaos.metrics)."""
        postures = [Posture(i, i) for i in np.asarray(indices, dtype=np.int64).tolist()]
        return cls(source, parameters, postures, resemblance)

    def source_indices(self) -> list[int | None]:
        """The keyframe index of every output posture (None for an inserted one)."""
        return [p.source_index for p in self.postures]

    def playable_postures(self) -> list[Posture]:
        """The postures a performance plays, in order (discarded ones dropped)."""
        return [p for p in self.postures if p.played]

    def partition(self) -> AttractorPartition:
        """Recompute the attractor partition the record was made on."""
        return self.parameters.partition(len(self.source.keyframe_frames))

    def to_json(self) -> Json:
        out: Json = {"format": FORMAT, "source": _source_json(self.source), "parameters": _params_json(self.parameters),
                     "postures": [posture_json(p) for p in self.postures]}
        if self.resemblance is not None:
            out["resemblance"] = dict(self.resemblance)
        if self.smoothing is not None:
            out["smoothing"] = _smoothing_json(self.smoothing)
        if self.edits:
            out["edits"] = [_edit_json(e) for e in self.edits]
        if self.undo:
            out["undo"] = [{"postures": [posture_json(p) for p in s.postures],
                            "clipboard": [posture_json(p) for p in s.clipboard]} for s in self.undo]
        if self.clipboard:
            out["clipboard"] = [posture_json(p) for p in self.clipboard]
        return out


def resolve(file: str, record_path: str | Path, where: str) -> Path:
    """A path as written in a record: as given (relative to the working directory), else beside the record."""
    for candidate in (Path(file), Path(record_path).parent / file):
        if candidate.exists():
            return candidate
    raise InputError(record_path, where, f"{file} not found (as given, or next to the record)")


# --- writing ---------------------------------------------------------------------------------------------
def dumps(record: Record) -> str:
    """The record as JSON text laid out for people (floats round-trip exactly)."""
    return _layout(record.to_json()) + "\n"


def write(record: Record, path: str | Path) -> None:
    """Write the record to ``path`` as it stands (inside an ``Outputs`` block, ``path`` is its temporary)."""
    Path(path).write_text(dumps(record), encoding="utf-8")


def save(record: Record, path: str | Path, option: str = "--out") -> None:
    """Write the record atomically (chaoperform.outputs): a failed write leaves any earlier file intact."""
    with Outputs((option, path)) as outputs:
        outputs.write(option, lambda temp: write(record, temp))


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


def _source_json(s: Source) -> Json:
    out: Json = {"file": s.file}
    if s.keyframes is not None:
        out["keyframes"] = s.keyframes
    return out | {"keyframe_frames": list(s.keyframe_frames), "frame_time": s.frame_time}


def _params_json(p: Parameters) -> Json:
    out = {k: getattr(p, k) for k in PARAMETERS}
    if p.faithful_achieved is not None:
        out["faithful_achieved"] = p.faithful_achieved
    return out


def posture_json(p: Posture) -> Json:
    """One posture entry as stored (fields left at their defaults are left out)."""
    out: Json = {"source_index": p.source_index}
    for name in _POSTURE_FIELDS:
        value = getattr(p, name)
        if value is None or value is False and name in ("inserted", "fixed"):
            continue
        if isinstance(value, (CorpusFrame, Abrupt)):
            value = dict(vars(value))
        out[name] = value
    return out


def _smoothing_json(s: Smoothing) -> Json:
    settings = dict(vars(s.settings))
    settings["corpus"] = [dict(vars(g)) for g in s.settings.corpus]
    transitions = [{"from": t.start, **{k: v for k, v in vars(t).items() if k != "start"}} for t in s.transitions]
    return settings | {"transitions": transitions, "metrics": dict(s.metrics)}


def _edit_json(e: Edit) -> Json:
    out = {k: v for k, v in vars(e).items() if k != "undone"}
    return out | ({"undone": True} if e.undone else {})


# --- reading ---------------------------------------------------------------------------------------------
PARAMETERS = ("system", "system_params", "x0", "perturbation", "x0_variation", "skip", "step", "transient",
              "length", "seed", "faithful_for", "lyapunov")
_POSTURE_FIELDS = ("cell", "inserted", "corpus", "method", "status", "transition", "state", "nearest",
                   "synthesised", "joints", "posture", "abrupt", "fixed", "replaced")


def load(path: str | Path) -> Record:
    """Read and validate a record; an InputError names the file and the offending field."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(path, None, "no such file; give a record written by `chaoperform vary --out`") from None
    except (OSError, UnicodeDecodeError) as err:
        raise InputError(path, None, f"cannot read: {err}") from None
    except json.JSONDecodeError as err:
        raise InputError(path, f"line {err.lineno}", f"not JSON: {err.msg}") from None
    return from_json(data, str(path))


def from_json(data: Any, name: str) -> Record:
    """A record from parsed JSON, validated (``name`` is the file the errors name)."""
    top = _Fields(data, name, "")
    fmt = top.raw("format")
    top.require(fmt == FORMAT, "format", f"must be {FORMAT!r}, got {fmt!r}")
    source = _source(top.table("source"))
    parameters = _parameters(top.table("parameters"))
    n = len(source.keyframe_frames)
    postures = top.postures("postures", n, non_empty=True)
    resemblance = top.optional("resemblance", _is_dict, "must be an object")
    smoothing = _smoothing(top.table("smoothing")) if top.has("smoothing") else None
    edits = [_edit(e) for e in top.tables("edits")]
    undo = [Snapshot(s.postures("postures", n), s.postures("clipboard", n)) for s in top.tables("undo")]
    return Record(source, parameters, postures, resemblance, smoothing, edits, undo, top.postures("clipboard", n))


def _is_index(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= 0


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _is_dict(v: Any) -> bool:
    return isinstance(v, dict)


def _is_str(v: Any) -> bool:
    return isinstance(v, str)


def _is_bool(v: Any) -> bool:
    return isinstance(v, bool)


def _is_vector(v: Any) -> bool:
    return isinstance(v, list) and bool(v) and all(_is_number(x) for x in v)


class _Fields:
    """Checked access to one JSON object of a record; errors name the file and the field's full path."""

    def __init__(self, data: Any, name: str, where: str) -> None:
        self.name, self.where = name, where
        self.require(isinstance(data, dict), "", "must be a JSON object")
        self.data: Json = data

    def field(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def require(self, ok: bool, key: str, message: str) -> None:
        if not ok:
            raise InputError(self.name, (self.field(key) if key else self.where) or "(top level)", message)

    def has(self, key: str) -> bool:
        return key in self.data

    def raw(self, key: str) -> Any:
        return self.data.get(key)

    def get(self, key: str, ok: Callable[[Any], bool], message: str) -> Any:
        self.require(key in self.data, key, "missing")
        self.require(ok(self.data[key]), key, message)
        return self.data[key]

    def optional(self, key: str, ok: Callable[[Any], bool], message: str, default: Any = None) -> Any:
        if self.data.get(key) is None:
            return default
        self.require(ok(self.data[key]), key, message)
        return self.data[key]

    def table(self, key: str) -> _Fields:
        self.require(isinstance(self.data.get(key), dict), key, "missing or not an object")
        return _Fields(self.data[key], self.name, self.field(key))

    def tables(self, key: str) -> list[_Fields]:
        items = self.optional(key, lambda v: isinstance(v, list), "must be a list", [])
        return [_Fields(item, self.name, f"{self.field(key)}[{i}]") for i, item in enumerate(items)]

    def postures(self, key: str, n: int, non_empty: bool = False) -> list[Posture]:
        if non_empty:
            value = self.data.get(key)
            self.require(isinstance(value, list) and bool(value), key, "must be a non-empty list")
        return [_posture(entry, n) for entry in self.tables(key)]


def _source(f: _Fields) -> Source:
    file = f.get("file", _is_str, "must be the source piece's path")
    frames = f.get("keyframe_frames", lambda v: isinstance(v, list) and len(v) >= 2 and all(_is_index(x) for x in v),
                   "must list at least 2 frame indices (integers >= 0)")
    frame_time = f.get("frame_time", lambda v: _is_number(v) and v > 0, "must be a positive number of seconds")
    keyframes = f.optional("keyframes", _is_str, "must be the keyframe spec (all, auto or a rate)")
    return Source(file, list(frames), float(frame_time), keyframes)


def _parameters(f: _Fields) -> Parameters:
    for key in PARAMETERS:
        f.require(f.has(key), key, "missing")
    number = "must be a number"
    return Parameters(
        system=f.get("system", _is_str, "must be a system name"),
        system_params=f.get("system_params", lambda v: _is_dict(v) and all(map(_is_number, v.values())),
                            "must map parameter names to numbers"),
        x0=f.get("x0", _is_vector, "must be a list of numbers"),
        perturbation=f.get("perturbation", lambda v: _is_number(v) or _is_vector(v), "must be a number or a list"),
        x0_variation=f.get("x0_variation", _is_vector, "must be a list of numbers"),
        skip=f.get("skip", _is_index, "must be a number of RK4 steps (an integer >= 0)"),
        step=f.get("step", lambda v: _is_number(v) and v > 0, "must be a positive number"),
        transient=f.get("transient", _is_index, "must be a number of RK4 steps (an integer >= 0)"),
        length=f.get("length", _is_index, "must be a number of postures (an integer >= 0)"),
        seed=f.get("seed", lambda v: isinstance(v, int) and not isinstance(v, bool), "must be an integer"),
        faithful_for=f.optional("faithful_for", _is_number, number),
        lyapunov=f.optional("lyapunov", _is_number, number),
        faithful_achieved=f.optional("faithful_achieved", _is_index,
                                     "must be a number of keyframes (an integer >= 0)"),
    )


def _posture(f: _Fields, n: int) -> Posture:
    index = f.raw("source_index")
    optional_index = (lambda key: f.optional(key, _is_index, "must be an integer >= 0"))
    abrupt = None
    if f.has("abrupt"):
        a = f.table("abrupt")
        abrupt = Abrupt(a.get("reason", _is_str, "must say why"), a.optional("fallback", _is_str, "must be a name"))
    common = dict(cell=optional_index("cell"), abrupt=abrupt,
                  status=f.optional("status", lambda v: v in STATUSES, f"must be one of {', '.join(STATUSES)}"),
                  fixed=f.optional("fixed", _is_bool, "must be true or false", False))
    if index is not None:
        f.require(_is_index(index) and index < n, "source_index",
                  f"must be a keyframe index 0..{n - 1} or null, got {index!r}")
        return Posture(index, **common)
    f.require(f.raw("inserted") is True, "inserted",
              "a posture without source_index must be an inserted one (inserted: true)")
    corpus = f.raw("corpus")
    joints = f.optional("joints", _is_dict, "must map joints to their sources")
    f.require(joints is not None or (_is_dict(corpus) and _is_str(corpus.get("file")) and _is_index(corpus.get("frame"))),
              "corpus", "must be {file, frame} (or per-joint sources under joints)")
    f.require(common["status"] is not None, "status", f"must be one of {', '.join(STATUSES)}")
    return Posture(
        None, inserted=True, corpus=CorpusFrame(corpus["file"], corpus["frame"]) if _is_dict(corpus) else None,
        method=f.get("method", lambda v: v in METHODS, f"must be one of {', '.join(METHODS)}"),
        transition=optional_index("transition"), state=optional_index("state"),
        nearest=f.optional("nearest", _is_dict, "must be an object"),
        synthesised=f.optional("synthesised", _is_bool, "must be true or false"), joints=joints,
        posture=f.optional("posture", _is_dict, "must be an object"),
        replaced=f.optional("replaced", _is_dict, "must be an object"), **common)


def _smoothing(f: _Fields) -> Smoothing:
    corpus = [GenreRef(g.get("genre", _is_str, "must be a name"), g.get("weight", _is_number, "must be a number"),
                       g.get("files", lambda v: isinstance(v, list) and all(map(_is_str, v)), "must list files"))
              for g in f.tables("corpus")]
    number, name, table = "must be a number", "must be a name", "must be an object"
    settings = SmoothingSettings(
        corpus=corpus, joint_map=f.optional("joint_map", _is_str, "must be a file path"),
        method=f.get("method", _is_str, name), weights=f.get("weights", _is_str, name),
        temperature=f.get("temperature", _is_number, number), k_paths=f.get("k_paths", _is_index, number),
        seed=f.get("seed", lambda v: isinstance(v, int), number), max_bridge=f.get("max_bridge", _is_index, number),
        fallback=f.get("fallback", _is_str, name), match_limit_deg=f.get("match_limit_deg", _is_number, number),
        discretisation=f.get("discretisation", lambda v: _is_dict(v) and _is_str(v.get("kind")),
                             "must be an object with its kind"),
        calibration=f.get("calibration", _is_dict, table),
        joint_threshold_deg=f.get("joint_threshold_deg", _is_number, number),
        step_s=f.get("step_s", lambda v: _is_number(v) and v > 0, "must be a positive number of seconds"),
        corpus_frames=f.get("corpus_frames", _is_index, number), graph=f.get("graph", _is_dict, table),
        cached=f.get("cached", _is_bool, "must be true or false"))
    transitions = []
    for t in f.tables("transitions"):
        text = (lambda key: t.optional(key, _is_str, "must be text"))
        count = (lambda key: t.optional(key, _is_number, number))
        transitions.append(Transition(
            t.get("from", _is_index, "must be a keyframe index"), t.get("to", _is_index, "must be a keyframe index"),
            t.get("legal", _is_bool, "must be true or false"), text("reason"), t.get("inserted", _is_index, number),
            t.get("resolved", _is_bool, "must be true or false"), text("unresolved"), text("fallback"),
            count("cost"), count("log_likelihood")))
    metrics = f.get("metrics", lambda v: _is_dict(v) and all(x is None or _is_number(x) for x in v.values()),
                    "must map metric names to numbers")
    return Smoothing(settings, transitions, metrics)


def _edit(f: _Fields) -> Edit:
    return Edit(f.get("verb", _is_str, "must be an edit verb"),
                f.get("args", lambda v: isinstance(v, list) and all(map(_is_str, v)), "must list the arguments"),
                f.get("time", _is_str, "must be an ISO 8601 time"), f.get("postures", _is_index, "must be a count"),
                f.optional("undone", _is_bool, "must be true or false", False))
