"""Corpus files: paths, folders and globs of .bvh / .poses.json, grouped by genre, matched to a skeleton.

A genre is one ``--corpus`` group; its first path may carry a name, ``martial=takes/*.bvh``. Files keep
the path exactly as given (it goes into the record). Every corpus file is matched to the source
skeleton by joint name (optionally renamed through a joint map, a JSON object {"corpus name":
"source name"}); joints the source has and the corpus lacks are a one-line error naming them.
"""

from __future__ import annotations

import glob
import hashlib
import json
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from chaoperform.errors import InputError
from chaoperform.motion.io import load_motion
from chaoperform.motion.motion import Motion
from chaoperform.motion.skeleton import Skeleton

SUFFIXES = (".bvh", ".poses.json")


@dataclass
class Genre:
    """One style of the corpus: a name, a mixing weight and its files (paths as given)."""

    name: str
    files: list[str]
    weight: float = 1.0


@dataclass
class Corpus:
    """Loaded corpus: genres, and per file (in genre order) its motion matched to ``skeleton``."""

    genres: list[Genre]
    skeleton: Skeleton
    motions: list[Motion] = field(default_factory=list)

    @property
    def files(self) -> list[str]:
        return [f for g in self.genres for f in g.files]

    @property
    def file_genres(self) -> list[int]:
        return [i for i, g in enumerate(self.genres) for _ in g.files]


def _is_motion_file(path: Path) -> bool:
    return path.is_file() and path.name.lower().endswith(SUFFIXES)


def expand(pattern: str) -> list[str]:
    """Files named by one path, folder (searched recursively) or glob, sorted; paths as given."""
    if any(c in pattern for c in "*?["):
        found = sorted(p for p in glob.glob(pattern, recursive=True) if _is_motion_file(Path(p)))
    elif Path(pattern).is_dir():
        found = sorted(str(p) for p in Path(pattern).rglob("*") if _is_motion_file(p))
    elif Path(pattern).is_file():
        found = [pattern]
    else:
        raise InputError(pattern, None, "no such file or folder (--corpus takes .bvh/.poses.json files, folders, globs)")
    if not found:
        raise InputError(pattern, None, "matches no .bvh or .poses.json file: the corpus is empty")
    return found


def parse_genres(groups: list[list[str]], mix: list[float] | None = None) -> list[Genre]:
    """Genres from ``--corpus`` groups (``[name=]path path ...``) and optional ``--mix`` weights."""
    if not groups:
        raise InputError("--corpus", None, "give at least one corpus file, folder or glob")
    if mix is not None and len(mix) != len(groups):
        raise InputError("--mix", None, f"give one weight per --corpus group ({len(groups)}), got {len(mix)}")
    weights = mix or [1.0] * len(groups)
    if any(not w >= 0 for w in weights) or sum(weights) <= 0:
        raise InputError("--mix", None, f"weights must be >= 0 and not all 0, got {weights}")
    genres = []
    for n, (group, weight) in enumerate(zip(groups, weights)):
        first = group[0]
        name, sep, rest = first.partition("=")
        if sep and name and not Path(first).exists():
            group = [rest, *group[1:]]
        else:
            name = f"genre{n + 1}" if len(groups) > 1 else "corpus"
        files = [f for pattern in group for f in expand(pattern)]
        genres.append(Genre(name, list(dict.fromkeys(files)), float(weight)))
    return genres


def read_joint_map(path: str | None) -> dict[str, str]:
    """The corpus-to-source joint-name map of a JSON file (empty without one)."""
    if path is None:
        return {}
    try:
        doc = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise InputError(path, None, "joint map not found") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise InputError(path, None, f"not a JSON joint map ({err})") from None
    if not isinstance(doc, dict) or not all(isinstance(k, str) and isinstance(v, str) for k, v in doc.items()):
        raise InputError(path, None, 'expected a JSON object {"corpus joint": "source joint", ...}')
    return doc


def match_skeleton(motion: Motion, target: Skeleton, joint_map: dict[str, str] | None = None) -> Motion:
    """``motion`` with its joints renamed by ``joint_map`` and reordered to ``target``'s joints."""
    names = [(joint_map or {}).get(n, n) for n in motion.skeleton.names]
    if tuple(names) == target.names and motion.skeleton.parents == target.parents:
        return motion if joint_map is None else replace(motion, skeleton=target)
    missing = [n for n in target.names if n not in names]
    if missing:
        shown = ", ".join(missing[:8]) + (f" and {len(missing) - 8} more" if len(missing) > 8 else "")
        raise InputError(motion.source, None, f"skeleton differs from the source: missing joints {shown} "
                         "(rename them with --joint-map FILE, a JSON object {\"corpus name\": \"source name\"})")
    order = [names.index(n) for n in target.names]
    target_parent = [None if p < 0 else target.names[p] for p in target.parents]
    corpus_parent = {n: None if p < 0 else names[p] for n, p in zip(names, motion.skeleton.parents)}
    moved = [n for n, parent in zip(target.names, target_parent) if corpus_parent[n] != parent]
    if moved:
        raise InputError(motion.source, None, f"skeleton differs from the source: joints {', '.join(moved[:8])} "
                         "hang from other parents; map the joints with --joint-map FILE")
    translations = motion.local_translations()[:, order]
    root = target.roots[0]
    return Motion(target, translations[:, root].copy(), motion.rotations[:, order], motion.frame_time,
                  motion.source, translations if motion.positions is not None else None)


def load_corpus(genres: list[Genre], skeleton: Skeleton | None = None, joint_map: dict[str, str] | None = None) -> Corpus:
    """Load every file and match it to ``skeleton`` (default: the first file's skeleton)."""
    motions: list[Motion] = []
    for path in (f for g in genres for f in g.files):
        motion = load_motion(path)
        if skeleton is None:
            renamed = [(joint_map or {}).get(n, n) for n in motion.skeleton.names]
            skeleton = replace(motion.skeleton, names=tuple(renamed))
        motions.append(match_skeleton(motion, skeleton, joint_map))
    assert skeleton is not None
    return Corpus(genres, skeleton, motions)


def content_hash(files: list[str], extra: dict) -> str:
    """sha256 of the files' bytes (in order) and of ``extra`` (parameters): the cache key."""
    digest = hashlib.sha256(json.dumps(extra, sort_keys=True).encode())
    for path in files:
        try:
            digest.update(hashlib.sha256(Path(path).read_bytes()).digest())
        except OSError as err:
            raise InputError(path, None, f"cannot read corpus file: {err.strerror}") from None
    return digest.hexdigest()


def frames_of(corpus: Corpus) -> tuple[np.ndarray, np.ndarray]:
    """Global frame index -> (file index, frame in file): two (F,) arrays."""
    lengths = [len(m) for m in corpus.motions]
    file_of = np.repeat(np.arange(len(lengths)), lengths)
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(int)
    return file_of, np.arange(len(file_of)) - starts[file_of]
