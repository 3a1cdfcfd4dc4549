"""A choreographer's control over each insertion: list, approve, discard, replace (by record position)."""

from __future__ import annotations

import numpy as np

from chaoperform.corpus.placement import Placement
from chaoperform.corpus.smoothing import placed_posture
from chaoperform.corpus.sources import match_skeleton, read_joint_map
from chaoperform.errors import InputError
from chaoperform.motion.io import load_motion
from chaoperform.motion.motion import Motion
from chaoperform.record import CorpusFrame, Record


def insertions(record: Record) -> list[int]:
    """Positions (in record.postures) of every inserted posture."""
    return [i for i, p in enumerate(record.postures) if p.inserted]


def select(record: Record, tokens: list[str]) -> list[int]:
    """Positions named by tokens: N, A-B, "all" or "pending"; each must be an inserted posture."""
    ins = insertions(record)
    chosen: list[int] = []
    for tok in tokens:
        if tok == "all":
            chosen += ins
        elif tok == "pending":
            chosen += [i for i in ins if record.postures[i].status == "pending"]
        else:
            lo, sep, hi = tok.partition("-")
            try:
                span = range(int(lo), int(hi if sep else lo) + 1)
            except ValueError:
                raise InputError(tok, None, "give posture positions as N or A-B (see `edit RECORD list`), all or pending") from None
            bad = [i for i in span if i not in ins]
            if bad:
                raise InputError(tok, None, f"position {bad[0]} is not an inserted posture (see `edit RECORD list`)")
            chosen += list(span)
    return sorted(set(chosen))


def set_status(record: Record, positions: list[int], status: str) -> None:
    for i in positions:
        record.postures[i].status = status


def framing(record: Record, position: int) -> tuple[int, int, float]:
    """Source keyframes before and after an inserted posture, and its fraction of the way between."""
    postures = record.postures
    before = next(i for i in range(position, -1, -1) if postures[i].is_keyframe)
    after = next(i for i in range(position, len(postures)) if postures[i].is_keyframe)
    return postures[before].source_index, postures[after].source_index, (position - before) / (after - before)


def replace_posture(record: Record, position: int, file: str, frame: int, source: Motion) -> None:
    """Put corpus frame ``frame`` of ``file`` in place of the inserted posture at ``position``."""
    if position not in insertions(record):
        raise InputError(str(position), None, "not an inserted posture (see `edit RECORD list`)")
    joint_map = read_joint_map(record.smoothing.settings.joint_map if record.smoothing else None)
    corpus = match_skeleton(load_motion(file), source.skeleton, joint_map)
    if not 0 <= frame < len(corpus):
        raise InputError(file, "frame", f"{frame} is out of range: the file has frames 0..{len(corpus) - 1}")
    prev, nxt, frac = framing(record, position)
    place = Placement(source, np.asarray(record.source.keyframe_frames))
    rot, trans = place.place(corpus.rotations[frame], corpus.local_translations()[frame], prev, nxt, frac)
    entry = record.postures[position]
    earlier = vars(entry.corpus).copy() if entry.corpus is not None else entry.nearest
    entry.replaced = {"corpus": earlier, "method": entry.method}
    entry.corpus, entry.status = CorpusFrame(file, int(frame)), "replaced"
    entry.state = entry.nearest = entry.joints = entry.synthesised = None
    entry.posture = placed_posture(source.skeleton, rot, trans, source.positions is not None)


def listing(record: Record, every: bool = False) -> list[str]:
    """One line per inserted posture and per transition left abrupt (``every``: per posture)."""
    lines = []
    for i, p in enumerate(record.postures):
        mark = " fixed" if p.fixed else ""
        if p.inserted:
            c = p.origin
            origin = ("?" if c is None else f"{c.file}:{c.frame}") + (
                "" if p.corpus is not None else " (nearest; per-joint sources)")
            lines.append(f"{i:5d}  {p.status:<9} {p.method:<9} {origin}"
                         + (f"  (transition {p.transition})" if p.transition is not None else "") + mark)
        elif p.abrupt is not None:
            lines.append(f"{i:5d}  ABRUPT    {p.abrupt.fallback or '':<9} {p.abrupt.reason}"
                         + f"  (keyframe {p.source_index})" + mark)
        elif every:
            lines.append(f"{i:5d}  {p.status or 'played':<9} keyframe  {p.source_index}" + mark)
    return lines
