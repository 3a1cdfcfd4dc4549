"""Editing the variation itself: discard, cut, copy and paste phrases, bridge a chosen transition, fix a
phrase against re-smoothing, undo; every edit logged in the record.

Positions are places in ``record["postures"]`` (as `edit RECORD list all` shows them), given as N or A-B.
A discarded posture stays in the record with status "discarded" and is not played. Cut and copy put
entries on ``record["clipboard"]``; paste inserts the clipboard before position N (N = the number of
postures appends). A fixed posture ("fixed": true) is kept as it stands when the record is smoothed
again: its insertions stay, the transitions inside a fixed phrase are not judged again.

``record["edits"]`` lists every edit as {"verb", "args", "time" (UTC, ISO 8601), "postures" (count
after)}; ``record["undo"]`` holds the state before each edit not yet undone, so `undo` restores it.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from datetime import datetime, timezone

from chaoperform.corpus.smoother import Smoother
from chaoperform.corpus.smoothing import inserted_entry
from chaoperform.errors import InputError
from chaoperform.motion.skeleton import Skeleton

UNDO_FIELDS = ("postures", "clipboard")


def positions(record: dict, tokens: list[str], what: str = "posture") -> list[int]:
    """Record positions named by tokens N or A-B (each within the record)."""
    if not tokens:
        raise InputError(what, None, "name the positions: N or A-B (see `edit RECORD list all`)")
    n = len(record["postures"])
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


def logged(record: dict, verb: str, args: list[str], change: Callable[[dict], str]) -> str:
    """Apply ``change`` (which returns a message) to ``record``, logging it and keeping its undo state."""
    before = {k: copy.deepcopy(record.get(k, [])) for k in UNDO_FIELDS}
    message = change(record)
    if not any(p.get("status") != "discarded" for p in record["postures"]):
        for k, v in before.items():
            record[k] = v
        raise InputError(verb, None, "the edit would leave nothing to play")
    record.setdefault("undo", []).append(before)
    record.setdefault("edits", []).append({"verb": verb, "args": list(args), "time": _now(),
                                            "postures": len(record["postures"])})
    return message


def undo(record: dict) -> str:
    """Restore the state before the last edit not yet undone, and log the undo."""
    stack = record.get("undo") or []
    if not stack:
        raise InputError("undo", None, "nothing to undo")
    before = stack.pop()
    for k in UNDO_FIELDS:
        record[k] = before[k]
    undone = next(e for e in reversed(record["edits"]) if e["verb"] != "undo" and not e.get("undone"))
    undone["undone"] = True
    record["edits"].append({"verb": "undo", "args": [undone["verb"], *undone["args"]], "time": _now(),
                            "postures": len(record["postures"])})
    return f"undid {undone['verb']} {' '.join(undone['args'])}".rstrip()


def discard(record: dict, chosen: list[int]) -> str:
    for i in chosen:
        record["postures"][i]["status"] = "discarded"
    return f"discarded {len(chosen)} posture(s)"


def cut(record: dict, chosen: list[int]) -> str:
    record["clipboard"] = [record["postures"][i] for i in chosen]
    record["postures"] = [p for i, p in enumerate(record["postures"]) if i not in set(chosen)]
    return f"cut {len(chosen)} posture(s) to the clipboard"


def copy_phrase(record: dict, chosen: list[int]) -> str:
    record["clipboard"] = [copy.deepcopy(record["postures"][i]) for i in chosen]
    return f"copied {len(chosen)} posture(s) to the clipboard"


def paste(record: dict, at: int) -> str:
    clip = record.get("clipboard") or []
    if not clip:
        raise InputError("paste", None, "the clipboard is empty: cut or copy a phrase first")
    if not 0 <= at <= len(record["postures"]):
        raise InputError("paste", None, f"position must be 0..{len(record['postures'])}")
    record["postures"][at:at] = copy.deepcopy(clip)
    return f"pasted {len(clip)} posture(s) at {at}"


def fix(record: dict, chosen: list[int]) -> str:
    for i in chosen:
        record["postures"][i]["fixed"] = True
    return f"fixed {len(chosen)} posture(s): re-smoothing keeps them"


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


def bridge(record: dict, at: int, smoother: Smoother, skeleton: Skeleton, with_translations: bool) -> str:
    """Bridge the transition from the keyframe at ``at`` to the next played posture through the corpus."""
    postures = record["postures"]
    nxt = next((i for i in range(at + 1, len(postures)) if postures[i].get("status") != "discarded"), None)
    if nxt is None:
        raise InputError("bridge", None, f"no posture is played after position {at}")
    a, b = postures[at].get("source_index"), postures[nxt].get("source_index")
    if a is None or b is None:
        raise InputError("bridge", None, f"positions {at} and {nxt} must both be keyframes of the source "
                         "(discard the inserted postures between them first)")
    tr = smoother.transition(int(a), int(b), force=True)
    if tr.unresolved is not None:
        raise InputError("bridge", None, f"cannot bridge {at} -> {nxt}: {tr.unresolved}")
    if not tr.postures:
        raise InputError("bridge", None, f"{at} -> {nxt} is one corpus succession already: nothing to insert")
    entries = [inserted_entry(bp, None, skeleton, with_translations) for bp in tr.postures]
    postures[nxt:nxt] = entries
    postures[nxt + len(entries)].pop("abrupt", None)
    return f"bridged {at} -> {nxt} with {len(entries)} corpus posture(s)"
