"""Corpus smoothing from one spec: the discretiser, the (cached) corpus model, the Smoother, a smoothed record.

``SmoothingSpec`` is what the CLI options (corpus/cli.py), a show's piece table and a smoothed record's own
settings all describe; everything that smooths goes through ``open_smoother``.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from chaoperform.corpus import cache
from chaoperform.corpus.choices import DEFAULT_JOINT_THRESHOLD_DEG
from chaoperform.corpus.discretise import Cluster, Discretiser, Exact, Library
from chaoperform.corpus.model import MODEL_FORMAT, CorpusModel, build_model
from chaoperform.corpus.posture import features
from chaoperform.corpus.smoother import Options, Smoother
from chaoperform.corpus.smoothing import smooth_record
from chaoperform.corpus.sources import Genre, content_hash, load_corpus, read_joint_map
from chaoperform.errors import InputError
from chaoperform.motion.motion import Motion
from chaoperform.record import GenreRef, Record, SmoothingSettings


@dataclass(frozen=True)
class SmoothingSpec:
    """A corpus and how to smooth through it (the defaults are the CLI's)."""

    genres: tuple[Genre, ...]
    method: str = "path"
    weights: str = "nll"
    temperature: float = 0.0
    k_paths: int = 5
    max_bridge: int = 8
    fallback: str = "slerp"
    match_limit_deg: float = 45.0
    discretise: str = "cluster"
    threshold_deg: float | None = None  # cluster radius; None: auto
    states: int | None = None  # cluster into this many states instead of a radius
    library: str | None = None  # named postures for discretise "library"
    joint_threshold_deg: float = DEFAULT_JOINT_THRESHOLD_DEG
    joint_map: str | None = None
    seed: int = 0
    use_cache: bool = True
    where: str = "--library"  # the option or show field naming the library (for errors)

    def options(self) -> Options:
        return Options(self.method, self.weights, self.temperature, self.k_paths, self.max_bridge, self.seed,
                       self.fallback, self.match_limit_deg)

    def discretiser(self) -> Discretiser:
        if self.discretise == "exact":
            return Exact()
        if self.discretise == "library":
            if not self.library:
                raise InputError(self.where, None, "the library discretisation needs a FILE.poses.json of named postures")
            return Library(self.library)
        return Cluster(self.threshold_deg if self.states is None else None, self.states)

    @classmethod
    def of_record(cls, settings: SmoothingSettings) -> SmoothingSpec:
        """The spec a smoothed record was made with."""
        d = settings.discretisation
        auto = d.get("auto") or d.get("threshold_deg") == "auto"
        return cls(tuple(Genre(g.genre, list(g.files), g.weight) for g in settings.corpus), settings.method,
                   settings.weights, settings.temperature, settings.k_paths, settings.max_bridge, settings.fallback,
                   settings.match_limit_deg, d["kind"], None if auto else d.get("threshold_deg"), d.get("k"),
                   d.get("library"), settings.joint_threshold_deg, settings.joint_map, settings.seed)


def open_model(genres: list[Genre], source: Motion, discretiser: Discretiser, step_s: float,
               joint_threshold_deg: float = DEFAULT_JOINT_THRESHOLD_DEG, joint_map_file: str | None = None,
               use_cache: bool = True, keyframes: list[int] | None = None) -> tuple[CorpusModel, bool]:
    """The corpus model for ``source``'s skeleton at keyframe period ``step_s``: cached or built.
    With ``keyframes`` (frames of the source), an auto discretisation connects those postures."""
    joint_map = read_joint_map(joint_map_file)
    files = [f for g in genres for f in g.files]
    skel = source.skeleton
    key = content_hash(files, {
        "format": MODEL_FORMAT, "code": code_version(), "files": files, "genres": [(g.name, len(g.files)) for g in genres],
        "skeleton": [list(skel.names), list(skel.parents)], "joint_map": joint_map,
        "discretisation": discretiser.params(), "step_s": round(step_s, 9), "joint_threshold": joint_threshold_deg,
        "anchors": None if keyframes is None else features(source.select(keyframes)).round(6).tolist(),
    })

    def build() -> CorpusModel:
        anchors = None if keyframes is None else features(source.select(keyframes))
        return build_model(load_corpus(genres, skel, joint_map), discretiser, step_s, joint_threshold_deg, anchors)

    model, cached = cache.load_or_build(key, build, use_cache)
    model.meta["genres"] = [{"name": g.name, "weight": g.weight, "files": len(g.files)} for g in genres]
    return model, cached


def code_version() -> str:
    """sha256 of this package's source: a cached model never outlives the code that built it."""
    digest = hashlib.sha256()
    for path in sorted(Path(__file__).parent.rglob("*.py")):
        digest.update(path.read_bytes())
    return digest.hexdigest()


def open_smoother(spec: SmoothingSpec, source: Motion, keyframe_frames: list[int] | np.ndarray,
                  period_s: float) -> tuple[Smoother, SmoothingSettings]:
    """The Smoother ``spec`` describes for these keyframes of ``source``, and the settings a record keeps."""
    frames = [int(f) for f in keyframe_frames]
    options = spec.options()
    model, cached = open_model(list(spec.genres), source, spec.discretiser(), period_s, spec.joint_threshold_deg,
                               spec.joint_map, spec.use_cache, frames)
    smoother = Smoother(model, source, frames, options)
    settings = SmoothingSettings(
        corpus=[GenreRef(g.name, g.weight, list(g.files)) for g in spec.genres], joint_map=spec.joint_map,
        method=options.method, weights=options.weights, temperature=options.temperature, k_paths=options.k,
        seed=options.seed, max_bridge=options.max_bridge, fallback=options.fallback,
        match_limit_deg=options.match_limit_deg, discretisation=model.meta["discretisation"],
        calibration=model.meta["calibration"], joint_threshold_deg=model.meta["joint_threshold_deg"],
        step_s=period_s, corpus_frames=model.meta["frames"],
        graph={"states": smoother.graph.graph.number_of_nodes(), "edges": smoother.graph.graph.number_of_edges()},
        cached=cached)
    return smoother, settings


def smooth(record: Record, source: Motion, spec: SmoothingSpec) -> Record:
    """``record`` smoothed through the corpus ``spec`` names (its source loaded as ``source``)."""
    smoother, settings = open_smoother(spec, source, record.source.keyframe_frames, record.source.period_s)
    return smooth_record(record, smoother, source.skeleton, source.positions is not None, settings)
