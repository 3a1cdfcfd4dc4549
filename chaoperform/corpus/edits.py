"""A choreographer's control over each insertion: list, approve, discard, replace (by record position)."""

from __future__ import annotations

import numpy as np

from chaoperform.corpus.placement import Placement
from chaoperform.corpus.smoothing import posture_json
from chaoperform.corpus.sources import match_skeleton, read_joint_map
from chaoperform.errors import InputError
from chaoperform.motion.io import load_motion
from chaoperform.motion.motion import Motion


def insertions(record: dict) -> list[int]:
    """Positions (in record["postures"]) of every inserted posture."""
    return [i for i, p in enumerate(record["postures"]) if p.get("inserted")]


def select(record: dict, tokens: list[str]) -> list[int]:
    """Positions named by tokens: N, A-B, "all" or "pending"; each must be an inserted posture."""
    ins = insertions(record)
    chosen: list[int] = []
    for tok in tokens:
        if tok == "all":
            chosen += ins
        elif tok == "pending":
            chosen += [i for i in ins if record["postures"][i].get("status") == "pending"]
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


def set_status(record: dict, positions: list[int], status: str) -> None:
    for i in positions:
        record["postures"][i]["status"] = status


def framing(record: dict, position: int) -> tuple[int, int, float]:
    """Source keyframes before and after an inserted posture, and its fraction of the way between."""
    postures = record["postures"]
    before = next(i for i in range(position, -1, -1) if postures[i].get("source_index") is not None)
    after = next(i for i in range(position, len(postures)) if postures[i].get("source_index") is not None)
    return postures[before]["source_index"], postures[after]["source_index"], (position - before) / (after - before)


def replace_posture(record: dict, position: int, file: str, frame: int, source: Motion) -> None:
    """Put corpus frame ``frame`` of ``file`` in place of the inserted posture at ``position``."""
    if position not in insertions(record):
        raise InputError(str(position), None, "not an inserted posture (see `edit RECORD list`)")
    joint_map = read_joint_map(record.get("smoothing", {}).get("joint_map"))
    corpus = match_skeleton(load_motion(file), source.skeleton, joint_map)
    if not 0 <= frame < len(corpus):
        raise InputError(file, "frame", f"{frame} is out of range: the file has frames 0..{len(corpus) - 1}")
    prev, nxt, frac = framing(record, position)
    place = Placement(source, np.asarray(record["source"]["keyframe_frames"]))
    rot, trans = place.place(corpus.rotations[frame], corpus.local_translations()[frame], prev, nxt, frac)
    entry = record["postures"][position]
    entry["replaced"] = {"corpus": entry.get("corpus") or entry.get("nearest"), "method": entry["method"]}
    entry.update(corpus={"file": file, "frame": int(frame)}, status="replaced")
    for stale in ("state", "nearest", "joints", "synthesised"):
        entry.pop(stale, None)
    entry["posture"] = posture_json(source.skeleton, rot, trans, source.positions is not None)


def listing(record: dict, every: bool = False) -> list[str]:
    """One line per inserted posture and per transition left abrupt (``every``: per posture)."""
    lines = []
    for i, p in enumerate(record["postures"]):
        mark = " fixed" if p.get("fixed") else ""
        if p.get("inserted"):
            c = p.get("corpus") or p["nearest"]
            origin = f"{c['file']}:{c['frame']}" + ("" if "corpus" in p else " (nearest; per-joint sources)")
            lines.append(f"{i:5d}  {p['status']:<9} {p['method']:<9} {origin}"
                         + (f"  (transition {p['transition']})" if "transition" in p else "") + mark)
        elif "abrupt" in p:
            lines.append(f"{i:5d}  ABRUPT    {p['abrupt']['fallback'] or '':<9} {p['abrupt']['reason']}"
                         + f"  (keyframe {p['source_index']})" + mark)
        elif every:
            lines.append(f"{i:5d}  {p.get('status', 'played'):<9} keyframe  {p['source_index']}" + mark)
    return lines
