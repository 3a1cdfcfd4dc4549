"""Editing the variation itself: discard, cut, copy and paste phrases, bridge a chosen transition, fix a
phrase against re-smoothing, undo; every edit logged in the record.

Positions are places in ``record.postures`` (as `edit RECORD list all` shows them), given as N or A-B.
A discarded posture stays in the record with status "discarded" and is not played. Cut and copy put
postures on ``record.clipboard``; paste inserts the clipboard before position N (N = the number of
postures appends). A fixed posture (``fixed``) is kept as it stands when the record is smoothed
again: its insertions stay, the transitions inside a fixed phrase are not judged again.

``record.edits`` logs every edit (``Edit``: verb, args, UTC time, postures after it); ``record.undo``
holds the state before each edit not yet undone (``Snapshot``), so `undo` restores it.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import replace
from datetime import datetime, timezone

from chaoperform.corpus.smoother import Smoother
from chaoperform.corpus.smoothing import inserted_posture
from chaoperform.errors import InputError
from chaoperform.motion.skeleton import Skeleton
from chaoperform.record import Edit, Record, Snapshot


def positions(record: Record, tokens: list[str], what: str = "posture") -> list[int]:
    """Record positions named by tokens N or A-B (each within the record)."""
    if not tokens:
        raise InputError(what, None, "name the positions: N or A-B (see `edit RECORD list all`)")
    n = len(record.postures)
    chosen: list[int] = []
    for tok in tokens:
        lo, sep, hi = tok.partition("-")
        try:
            span = range(int(lo), int(hi if sep else lo) + 1)
        except ValueError:
            raise InputError(tok, None, "give posture positions as N or A-B (see `edit RECORD list all`)") from None
        if not span or span.start < 0 or span.stop > n:
            raise InputError(tok, None, f"positions run from 0 to {n - 1}")
        chosen += list(span)
    return sorted(set(chosen))


def logged(record: Record, verb: str, args: list[str], change: Callable[[Record], str]) -> str:
    """Apply ``change`` (which returns a message) to ``record``, logging it and keeping its undo state."""
    before = Snapshot(copy.deepcopy(record.postures), copy.deepcopy(record.clipboard))
    message = change(record)
    if not record.playable_postures():
        record.postures, record.clipboard = before.postures, before.clipboard
        raise InputError(verb, None, "the edit would leave nothing to play")
    record.undo.append(before)
    record.edits.append(Edit(verb, list(args), _now(), len(record.postures)))
    return message


def undo(record: Record) -> str:
    """Restore the state before the last edit not yet undone, and log the undo."""
    if not record.undo:
        raise InputError("undo", None, "nothing to undo")
    before = record.undo.pop()
    record.postures, record.clipboard = before.postures, before.clipboard
    at = next(n for n in range(len(record.edits) - 1, -1, -1)
              if record.edits[n].verb != "undo" and not record.edits[n].undone)
    undone = record.edits[at] = replace(record.edits[at], undone=True)
    record.edits.append(Edit("undo", [undone.verb, *undone.args], _now(), len(record.postures)))
    return f"undid {undone.verb} {' '.join(undone.args)}".rstrip()


def discard(record: Record, chosen: list[int]) -> str:
    for i in chosen:
        record.postures[i].status = "discarded"
    return f"discarded {len(chosen)} posture(s)"


def cut(record: Record, chosen: list[int]) -> str:
    record.clipboard = [record.postures[i] for i in chosen]
    record.postures = [p for i, p in enumerate(record.postures) if i not in set(chosen)]
    return f"cut {len(chosen)} posture(s) to the clipboard"


def copy_phrase(record: Record, chosen: list[int]) -> str:
    record.clipboard = [copy.deepcopy(record.postures[i]) for i in chosen]
    return f"copied {len(chosen)} posture(s) to the clipboard"


def paste(record: Record, at: int) -> str:
    clip = record.clipboard
    if not clip:
        raise InputError("paste", None, "the clipboard is empty: cut or copy a phrase first")
    if not 0 <= at <= len(record.postures):
        raise InputError("paste", None, f"position must be 0..{len(record.postures)}")
    record.postures[at:at] = copy.deepcopy(clip)
    return f"pasted {len(clip)} posture(s) at {at}"


def fix(record: Record, chosen: list[int]) -> str:
    for i in chosen:
        record.postures[i].fixed = True
    return f"fixed {len(chosen)} posture(s): re-smoothing keeps them"


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


def bridge(record: Record, at: int, smoother: Smoother, skeleton: Skeleton, with_translations: bool) -> str:
    """Bridge the transition from the keyframe at ``at`` to the next played posture through the corpus."""
    postures = record.postures
    nxt = next((i for i in range(at + 1, len(postures)) if postures[i].played), None)
    if nxt is None:
        raise InputError("bridge", None, f"no posture is played after position {at}")
    a, b = postures[at].source_index, postures[nxt].source_index
    if a is None or b is None:
        raise InputError("bridge", None, f"positions {at} and {nxt} must both be keyframes of the source "
                         "(discard the inserted postures between them first)")
    tr = smoother.transition(a, b, force=True)
    if tr.unresolved is not None:
        raise InputError("bridge", None, f"cannot bridge {at} -> {nxt}: {tr.unresolved}")
    if not tr.postures:
        raise InputError("bridge", None, f"{at} -> {nxt} is one corpus succession already: nothing to insert")
    entries = [inserted_posture(bp, None, skeleton, with_translations) for bp in tr.postures]
    postures[nxt:nxt] = entries
    postures[nxt + len(entries)].abrupt = None
    return f"bridged {at} -> {nxt} with {len(entries)} corpus posture(s)"
