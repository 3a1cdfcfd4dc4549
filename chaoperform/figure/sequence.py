"""A source piece or a variation record as a figure's joint-angle keyframes, ready for planner and gate.

A source (.bvh / .poses.json) gives its keyframes (`--keyframes`: all, auto or a rate), spaced as in the
source. A variation record gives the postures a performance plays, in order: source keyframes and inserted
(bridged) corpus postures, flagged (as stored by `smooth`/`edit`, else read from their corpus file and frame;
discarded ones left out; an unbridged "hold" fallback holds for half of its beat); `original` holds the source
keyframes in their own order for comparison.
Skeleton postures become servo angles through the figure's Retargeter, in performance order (its
continuity rules need the previous posture).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from chaoperform import record as variation
from chaoperform.corpus.render import played
from chaoperform.errors import InputError
from chaoperform.figure.retarget import Retargeter
from chaoperform.motion.io import load_motion
from chaoperform.motion.keyframes import select_keyframes
from chaoperform.motion.motion import Motion


@dataclass(frozen=True)
class Keyframes:
    """Joint-angle keyframes (K, n) of one piece for one figure, with their timing."""

    label: str
    angles: np.ndarray  # (K, n) rad, servo order
    beats: np.ndarray  # (K,) keyframe periods from the previous keyframe (the first is unused)
    tempo: float  # keyframes per minute at the piece's own pace
    inserted: np.ndarray  # (K,) bool: bridged corpus postures
    original: np.ndarray | None = None  # (K0, n) source keyframes in source order (records only)
    postures: Motion | None = None  # (K) the skeleton postures played, in order (previews draw and root them)

    def __len__(self) -> int:
        return len(self.angles)


def is_record(path: str | Path) -> bool:
    return str(path).lower().endswith(".json") and not str(path).lower().endswith(".poses.json")


def load_keyframes(path: str | Path, figure, keyframes: str = "all") -> Keyframes:
    """Keyframes of a source piece (`keyframes` spec) or of a variation record (its own postures)."""
    return _record(Path(path), figure) if is_record(path) else _source(Path(path), figure, keyframes)


def _source(path: Path, figure, spec: str) -> Keyframes:
    motion = load_motion(path)
    frames = select_keyframes(motion, spec)
    gaps = np.diff(frames).astype(float)
    mean_gap = float(gaps.mean())
    postures = motion.select(frames)
    angles = _retarget(figure, postures, path)
    beats = np.concatenate([[1.0], gaps / mean_gap])
    return Keyframes(str(path), angles, beats, 60.0 / (mean_gap * motion.frame_time), np.zeros(len(frames), bool),
                     postures=postures)


def _record(path: Path, figure) -> Keyframes:
    record = variation.load(path)
    src = record.source
    motion = load_motion(src.path(path))
    key_frames = np.asarray(src.keyframe_frames, dtype=int)
    if key_frames.max() >= len(motion):
        raise InputError(path, "source.keyframe_frames", f"frame {key_frames.max()} is beyond the "
                         f"{len(motion)} frames of {src.file}; the record does not match its source")
    corpora: dict[str, Motion] = {}
    keys = played(motion, record, lambda entry, where: _corpus_posture(entry.origin, motion, corpora, path, where))
    root = motion.skeleton.roots[0]
    sequence = replace(motion, rotations=keys.rotations, root_positions=keys.translations[:, root].copy(),
                       positions=keys.translations if motion.positions is not None else None)
    tempo = 60.0 / (float(np.diff(key_frames).mean()) * src.frame_time)
    angles = _retarget(figure, sequence, path)
    original = _retarget(figure, motion.select(key_frames), path)
    return Keyframes(str(path), angles, keys.beats, tempo, keys.inserted, original, sequence)


def _corpus_posture(corpus: variation.CorpusFrame | None, motion: Motion, cache: dict[str, Motion], path: Path,
                    where: str) -> tuple[np.ndarray, np.ndarray]:
    """Rotations and translations of an inserted posture given only by its corpus file and frame."""
    if corpus is None:
        raise InputError(path, f"{where}.posture", "an inserted posture needs its stored posture or a corpus frame")
    if corpus.file not in cache:
        cache[corpus.file] = load_motion(variation.resolve(corpus.file, path, f"{where}.corpus.file"))
    cmotion = cache[corpus.file]
    if not cmotion.skeleton.same_topology(motion.skeleton):
        raise InputError(path, f"{where}.corpus.file", "corpus skeleton differs from the source's")
    if not 0 <= corpus.frame < len(cmotion):
        raise InputError(path, f"{where}.corpus.frame", f"{corpus.frame} is outside 0..{len(cmotion) - 1}")
    return cmotion.rotations[corpus.frame], cmotion.local_translations()[corpus.frame]


def _retarget(figure, motion: Motion, source: Path) -> np.ndarray:
    return Retargeter(figure, motion.skeleton, source=str(source)).retarget_motion(motion)
